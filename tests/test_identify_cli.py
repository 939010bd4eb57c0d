"""grindfmu record / identify / build --planner, end to end, and their one-line errors."""
import json
import zipfile

import pytest

from build_tools.cli import main
from build_tools.export import DEFAULT_PLANNER, PLANNER_RESOURCE
from fmu_src.hysteresis import load_model


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    assert main(["record", "--signal", "train", "--duration", "4", "--out", str(d / "train.csv")]) == 0
    assert main(["record", "--signal", "multisine", "--duration", "3", "--out", str(d / "ms.csv")]) == 0
    return d


def test_record_writes_the_bench_columns_at_1ms(bench):
    lines = (bench / "train.csv").read_text().splitlines()
    assert lines[0] == "time,voltage,pressure,force,cylinder_force"
    assert len(lines) == 1 + 4001


def test_identify_prints_rmse_per_file_and_json_on_the_last_line(bench, tmp_path, capsys):
    out = tmp_path / "pi.json"
    assert main(["identify", str(bench / "train.csv"), "--model", "pi", "--out", str(out),
                 "--validate", str(bench / "ms.csv"), "--json"]) == 0
    text = capsys.readouterr().out
    result = json.loads(text.strip().splitlines()[-1])
    assert set(result) == {"model", "train_rmse_bar", "validate_rmse_bar", "fit_time_s"}
    assert result["model"] == "pi" and set(result["validate_rmse_bar"]) == {"ms.csv"}
    assert 0.0 < result["train_rmse_bar"] < 0.5
    assert "after the first 0.5 s" in text
    assert load_model(out).to_dict()["model"] == "pi"  # the stdlib evaluator loads it


@pytest.mark.parametrize("text, match", [
    ("", "empty|no data"),
    ("time,pressure\n0,1\n0.001,1\n", "cylinder_force"),
    ("time,pressure,cylinder_force\n0,1,2\n0.001,nan,2\n", "nan|NaN|finite"),
    ("time,pressure,cylinder_force\n0,1,2\n0.002,1,2\n0.001,1,2\n", "time"),
])
def test_a_corrupt_bench_csv_gives_one_line_and_exit_code_2(tmp_path, capsys, text, match):
    import re
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    assert main(["identify", str(bad), "--model", "pi", "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0])
    assert not (tmp_path / "p.json").exists()


@pytest.mark.integration
def test_build_ships_the_default_drnn_pi_and_selects_a_given_planner(tmp_path):
    assert main(["build", "--out", str(tmp_path / "default")]) == 0
    with zipfile.ZipFile(tmp_path / "default" / "GrindingController.fmu") as z:
        assert z.read(f"resources/{DEFAULT_PLANNER.name}") == DEFAULT_PLANNER.read_bytes()
    assert main(["build", "--out", str(tmp_path / "chosen"), "--planner", str(DEFAULT_PLANNER)]) == 0
    from fmpy import read_model_description
    md = read_model_description(str(tmp_path / "chosen" / "GrindingController.fmu"))
    assert {v.name: v.start for v in md.modelVariables}["planner_model"] == PLANNER_RESOURCE
    bad = tmp_path / "bad.json"
    bad.write_text('{"model": "nope"}')
    assert main(["build", "--out", str(tmp_path / "bad"), "--planner", str(bad)]) == 2


def test_the_default_planner_loads_and_is_a_drnn_pi():
    model = load_model(DEFAULT_PLANNER)
    assert model.to_dict()["model"] == "drnn-pi"
