"""grindfmu record / identify / build --planner, end to end, and their one-line errors."""
import json
import math
import zipfile

import numpy as np
import pytest

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.identification.evaluators import rmse
from grindfmu.build_tools.identification.recording import read_bench_csv
from grindfmu.build_tools.identification.search import candidates
from grindfmu.build_tools.identification.training_record import FOLD_BLOCK, FOLDS
from grindfmu.fmu_src.controller.hysteresis import load_model
from grindfmu.fmu_src.controller.planner_files import GIVEN as PLANNER_RESOURCE
from grindfmu.fmu_src.controller.planner_files import SHIPPED as DEFAULT_PLANNER

#: the keys identify --json had before the search; they stay
OLD_KEYS = {"model", "train_rmse_bar", "validate_rmse_bar", "fit_time_s"}


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    assert main(["record", "--signal", "train", "--duration", "6", "--out", str(d / "train.csv")]) == 0
    assert main(["record", "--signal", "multisine", "--duration", "3", "--out", str(d / "ms.csv")]) == 0
    assert main(["record", "--signal", "chirp", "--duration", "2", "--out", str(d / "chirp.csv")]) == 0
    return d


def test_record_writes_the_bench_columns_at_1ms(bench):
    lines = (bench / "train.csv").read_text().splitlines()
    assert lines[0] == "time,voltage,pressure,force,cylinder_force"
    assert len(lines) == 1 + 6001


def _last_json(text):
    return json.loads(text.strip().splitlines()[-1])


def test_identify_searches_prints_rmse_per_file_and_reports_the_search_as_json(bench, tmp_path, capsys):
    out = tmp_path / "rbf.json"
    assert main(["identify", str(bench / "train.csv"), "--model", "rbf-pi", "--out", str(out),
                 "--validate", str(bench / "ms.csv"), str(bench / "chirp.csv"), "--json", "--quiet"]) == 0
    captured = capsys.readouterr()
    text = captured.out
    result = _last_json(text)
    assert OLD_KEYS <= set(result)
    assert result["model"] == "rbf-pi" and 0.0 < result["train_rmse_bar"] < 0.5 and result["fit_time_s"] > 0.0
    # validate_rmse_bar maps each validation file to its RMSE, as rmse() computes it for the saved model
    model = load_model(out)
    expected = {}
    for name in ("ms.csv", "chirp.csv"):
        d = read_bench_csv(bench / name, ["cylinder_force", "pressure"])
        expected[name] = rmse(model, d["cylinder_force"], d["pressure"])
    assert result["validate_rmse_bar"] == pytest.approx(expected, rel=1e-12)
    # the search: every candidate with its held-out score, the chosen settings among them and the best score
    scores = [c["validation_score_bar"] for c in result["candidates"]]
    assert len(scores) == len(candidates("rbf-pi")) and result["holdout_score_bar"] == min(scores)
    best = result["candidates"][scores.index(min(scores))]
    assert result["settings"] == best["settings"] and result["holdout"] == {"folds": FOLDS, "block_s": FOLD_BLOCK}
    assert result["holdout_rmse_bar"] == best["validation_rmse_bar"] > result["train_rmse_bar"]
    assert {"n_operators", "span", "n_centers", "rate_quantile", "ridge"} <= set(result["settings"])
    # the regret on the validation files: the chosen candidate's error there over the best candidate's
    regret = result["regret"]["validate"]
    errors = [math.sqrt(c["validate_rmse_bar"]["ms.csv"] * c["validate_rmse_bar"]["chirp.csv"])
              for c in result["candidates"]]
    assert regret["oracle_bar"] == pytest.approx(min(errors), rel=1e-12)
    assert regret["ratio"] == pytest.approx(errors[scores.index(min(scores))] / min(errors), rel=1e-12)
    assert f"regret on ms.csv, chirp.csv: {regret['ratio']:.3f}" in text
    assert f"held-out RMSE on train.csv: {result['holdout_rmse_bar']:.4f} bar" in text
    assert "after the first 0.5 s" in text and "5-fold validation" in text
    # 6 s of training do not reach the chirp's force range: a warning on stderr, with the share
    chirp = result["coverage"]["chirp.csv"]
    assert chirp["outside_force_range"] > 0.01
    assert f"warning: chirp.csv: {100 * chirp['outside_force_range']:.1f} % of its samples lie outside" in captured.err


def test_identify_no_search_fits_the_defaults_and_keeps_the_keys(bench, tmp_path, capsys):
    assert main(["identify", str(bench / "train.csv"), "--model", "pi", "--out", str(tmp_path / "pi.json"),
                 "--validate", str(bench / "ms.csv"), "--json", "--no-search"]) == 0
    result = _last_json(capsys.readouterr().out)
    assert OLD_KEYS <= set(result) and result["candidates"] == [] and result["holdout_score_bar"] is None
    assert result["regret"] is None and result["holdout"] is None
    assert set(result["validate_rmse_bar"]) == {"ms.csv"} and result["settings"]["n_operators"] == 32
    assert load_model(tmp_path / "pi.json").to_dict()["model"] == "pi"  # the stdlib evaluator loads it


def test_identify_plot_writes_one_png_per_file(bench, tmp_path, capsys):
    plots = tmp_path / "plots"
    assert main(["identify", str(bench / "train.csv"), "--model", "pi", "--out", str(tmp_path / "pi.json"),
                 "--validate", str(bench / "ms.csv"), "--plot", str(plots)]) == 0
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["ms_pi.png", "train_pi.png"]
    for name in names:
        data = (plots / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000
    assert f"wrote {plots / 'ms_pi.png'}" in capsys.readouterr().out


def test_record_plant_params_drives_another_cylinder_within_its_range(tmp_path, capsys):
    params = tmp_path / "cylinder.json"
    params.write_text(json.dumps(plant_variant(3)))
    assert main(["record", "--signal", "multisine", "--duration", "2", "--plant-params", str(params),
                 "--out", str(tmp_path / "ms.csv")]) == 0
    assert main(["record", "--signal", "multisine", "--duration", "2", "--out", str(tmp_path / "design.csv")]) == 0
    other = read_bench_csv(tmp_path / "ms.csv", ["cylinder_force", "pressure"])
    design = read_bench_csv(tmp_path / "design.csv", ["cylinder_force", "pressure"])
    assert not np.allclose(other["cylinder_force"], design["cylinder_force"], atol=1.0)
    assert f"the cylinder of {params}" in capsys.readouterr().out
    bad = tmp_path / "bad.json"
    bad.write_text('{"bore": 1.0}')
    assert main(["record", "--signal", "chirp", "--plant-params", str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "PneumaticPlant has no parameter bore" in err[0]
    assert not (tmp_path / "x.csv").exists()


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


def test_a_record_too_short_for_the_search_gives_one_line_and_exit_code_2(tmp_path, capsys):
    assert main(["record", "--signal", "train", "--duration", "1", "--out", str(tmp_path / "t.csv")]) == 0
    assert main(["identify", str(tmp_path / "t.csv"), "--model", "pi", "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too few for 5 validation folds of 1 s blocks" in err[0]


@pytest.mark.integration
def test_build_ships_the_default_drnn_pi_and_selects_a_given_planner(tmp_path):
    assert main(["build", "--platforms", "host", "--out", str(tmp_path / "default")]) == 0
    with zipfile.ZipFile(tmp_path / "default" / "GrindingController.fmu") as z:
        assert z.read(f"resources/{DEFAULT_PLANNER.name}") == DEFAULT_PLANNER.read_bytes()
    assert main(["build", "--platforms", "host", "--out", str(tmp_path / "chosen"),
                 "--planner", str(DEFAULT_PLANNER)]) == 0
    from fmpy import read_model_description
    md = read_model_description(str(tmp_path / "chosen" / "GrindingController.fmu"))
    assert {v.name: v.start for v in md.modelVariables}["planner_model"] == PLANNER_RESOURCE
    bad = tmp_path / "bad.json"
    bad.write_text('{"model": "nope"}')
    assert main(["build", "--platforms", "host", "--out", str(tmp_path / "bad"), "--planner", str(bad)]) == 2


def test_the_default_planner_loads_and_is_a_drnn_pi_with_its_rbf_part():
    model = load_model(DEFAULT_PLANNER)
    assert model.to_dict()["model"] == "drnn-pi"
    assert len(model.centers) > 0 and len(model.V) == len(model.thresholds)
