"""The runner: grindfmu run (JSON contract, CSV inputs, errors), the experiments report."""
import json

import pytest

from build_tools.cli import main
from build_tools.errors import DataError
from build_tools.experiments import SimulationSettings, run_case
from build_tools.report import FIGURES, run_experiments
from build_tools.signals import case_from_csv
from build_tools.tables import read_table

JSON_KEYS = {"case", "tracker", "pressure_overshoot_pct", "force_overshoot_pct", "rise_time_s",
             "settling_time_s", "steady_state_force_error_N", "max_abs_force_error_N", "rms_force_error_N",
             "rms_pressure_error_bar", "control_energy_V2s", "sim_time_s", "wall_time_s"}


@pytest.mark.integration
def test_run_json_is_one_object_on_the_last_line_with_the_documented_keys(tmp_path, capsys):
    assert main(["run", "--case", "disturbance", "--tracker", "pid", "--out", str(tmp_path), "--json"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    result = json.loads(last)
    assert set(result) == JSON_KEYS | {"disturbance_peak_deviation_N", "disturbance_recovery_time_s"}
    assert result["case"] == "disturbance" and result["tracker"] == "pid"
    assert result["pressure_overshoot_pct"] > 5.0
    assert (tmp_path / "disturbance_pid.csv").read_text().startswith("time,")
    assert (tmp_path / "disturbance_pid.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.integration
def test_fmu_and_python_engines_give_identical_series(tmp_path):
    fmu = run_case("chirp", "psmc", SimulationSettings(stop_time=1.0, engine="fmu", fmu_dir=tmp_path))
    py = run_case("chirp", "psmc", SimulationSettings(stop_time=1.0, engine="python"))
    for name in ("force", "pressure", "voltage", "pressure_ref"):
        assert fmu.series[name] == py.series[name]


def test_inputs_from_a_csv_file_are_interpolated_onto_the_step(tmp_path):
    path = tmp_path / "in.csv"
    path.write_text("time,force_ref,valve_disturbance,comment\n0,0,0,1\n0.1,20,0,2\n0.3,20,100,3\n")
    case = case_from_csv(path)
    assert case.stop_time == pytest.approx(0.3)
    assert case.signals(0.05)["force_ref"] == pytest.approx(10.0)
    assert case.signals(0.2)["valve_disturbance"] == pytest.approx(50.0)
    assert case.signals(1.0)["force_ref"] == pytest.approx(20.0)  # holds after the last sample
    result = run_case(case, "psmc", SimulationSettings(engine="python"))
    assert len(result.series["time"]) == 301
    assert result.series["force_ref"][100] == pytest.approx(20.0)


@pytest.mark.parametrize("text, match", [
    ("", "the file is empty"),
    ("force_ref\n1\n", "missing column 'time'"),
    ("time,force_ref\n0,1\n0.1,nan\n", "line 3: nan in column 'force_ref' is not finite"),
    ("time,force_ref\n0,1\n0.2,1\n0.1,1\n", "line 4: time 0.1 s does not increase"),
    ("time,force_ref\n0,1\n0.1,abc\n", "'abc' in column 'force_ref' is not a number"),
    ("time,speed\n0,1\n0.1,2\n", "no experiment input column"),
])
def test_a_corrupt_csv_gives_one_line_naming_the_problem(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataError, match=match):
        case_from_csv(path)


def test_the_command_line_reports_bad_input_in_one_line_with_exit_code_2(tmp_path, capsys):
    assert main(["run", "--input", str(tmp_path / "missing.csv"), "--engine", "python"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such file" in err[0]
    with pytest.raises(DataError):
        read_table(tmp_path / "missing.csv")


def test_experiments_report_has_the_table_the_figures_and_the_findings(tmp_path):
    report = run_experiments(tmp_path, settings=SimulationSettings(engine="python"), progress=False,
                             identification=False)
    text = report.read_text()
    assert text.count("| step | ") == 4  # 3 trackers + the PSMC with the trim
    assert text.count("| multisine | ") == 4 + 4 + 2  # the same, + 2 planners x trim off/on, + 2 lag budgets
    assert "## Cases 3–4 with the dRNN-PI planner" in text and "Lag budget" in text
    for figure in FIGURES.values():
        assert f"]({figure})" in text
        assert (tmp_path / figure).read_bytes()[:4] == b"\x89PNG"
    assert "## Findings" in text and "PSMC with the force trim on" in text
    assert (tmp_path / "chirp_pd.csv").exists()


