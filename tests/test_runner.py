"""The runner: grindfmu run (JSON contract, CSV inputs, errors), the experiments report."""
import json

import pytest

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.parameters import read_plant_params
from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.errors import DataError
from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
from grindfmu.build_tools.experiments.signals import case_from_csv
from grindfmu.build_tools.report.experiments_report import (
    FIGURES,
    NOISE_FIGURE,
    TILT_FIGURE,
    TRIM_FIGURE,
    run_experiments,
)
from grindfmu.build_tools.tables import read_table

JSON_KEYS = {"case", "tracker", "planner", "paper_configuration", "sensor_noise", "engine", "step_s", "parameters",
             "pressure_overshoot_pct", "force_overshoot_pct",
             "rise_time_s", "settling_time_s", "voltage_kick_V", "steady_state_force_error_N",
             "max_abs_force_error_N", "rms_force_error_N", "rms_pressure_error_bar", "control_energy_V2s",
             "voltage_total_variation_V", "voltage_reversals_per_s", "sim_time_s", "wall_time_s"}
DISTURBANCE_KEYS = {"disturbance_peak_deviation_N", "pressure_recovery_time_s",
                    "force_recovery_time_s"}


@pytest.mark.integration
def test_run_json_is_one_object_on_the_last_line_with_the_documented_keys(tmp_path, capsys):
    assert main(["run", "--case", "disturbance", "--tracker", "pid", "--paper", "--out", str(tmp_path), "--json"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    result = json.loads(last)
    assert set(result) == JSON_KEYS | DISTURBANCE_KEYS
    assert result["case"] == "disturbance" and result["tracker"] == "pid" and result["engine"] == "fmu"
    assert result["planner"] == "drnn_pi" and result["paper_configuration"] is True
    assert result["pressure_overshoot_pct"] > 5.0  # the paper's PID overshoots the unshaped step
    assert result["force_recovery_time_s"] is None  # open loop in force: the sag leaves it off for good
    assert (tmp_path / "disturbance_fmu_pid_drnn_pi_paper.csv").read_text().startswith("time,")
    assert (tmp_path / "disturbance_fmu_pid_drnn_pi_paper.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.integration
def test_run_s_defaults_are_the_fmu_s_start_values_and_a_prebuilt_fmu_s_own(tmp_path, capsys):
    """Without options run takes every parameter from the FMU: the shipped dRNN-PI, the reference shaped, the force
    trim on; and from a prebuilt FMU its own start values (here one built with another planner)."""
    from grindfmu.build_tools.export.fmus import build_all
    from grindfmu.fmu_src.controller.planner_files import SHIPPED, given_planner
    from grindfmu.fmu_src.registry import MODELS
    starts = MODELS["controller"].start_values()
    assert starts["planner_model"] == SHIPPED.name and starts["paper_configuration"] is False
    args = ["run", "--case", "step", "--stop", "2", "--out", str(tmp_path), "--json", "--quiet"]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["planner"] == "drnn_pi" and result["paper_configuration"] is False and result["tracker"] == "psmc"
    assert result["steady_state_force_error_N"] == pytest.approx(0.0, abs=0.5)  # the trim: at the reference
    prebuilt = tmp_path / "fmus"
    build_all(prebuilt, runtime="c", fmi_version=2, options={"controller": given_planner(SHIPPED)}, platforms="host")
    assert main(args + ["--fmu-dir", str(prebuilt)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["planner"] == "planner"


@pytest.mark.integration
def test_fmu_and_python_engines_give_identical_series_with_trim_noise_and_a_plant_variant(tmp_path):
    path = tmp_path / "variant.json"
    path.write_text(json.dumps({**plant_variant(2, spread=0.2), "sensor_noise": 1}))
    runs = {}
    for engine in ("fmu", "python"):
        settings = SimulationSettings(stop_time=1.0, engine=engine)
        runs[engine] = run_case("chirp", "psmc", settings, plant_values=read_plant_params(path))
    for name in ("force", "pressure", "voltage", "pressure_ref", "position"):
        assert runs["fmu"].series[name] == runs["python"].series[name]
    nominal = run_case("chirp", "psmc", SimulationSettings(stop_time=1.0, engine="python"))
    assert nominal.series["position"] != runs["python"].series["position"]  # the variant was used


def test_run_takes_plant_parameters_and_sensor_noise_and_refuses_a_bad_file_in_one_line(tmp_path, capsys):
    path = tmp_path / "plant.json"
    path.write_text(json.dumps({"m_l": 2.4}))
    args = ["run", "--case", "step", "--stop", "0.3", "--engine", "python", "--out", str(tmp_path), "--json"]
    assert main(args) == 0
    plain = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(args + ["--plant-params", str(path), "--sensor-noise"]) == 0
    heavy = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert heavy["steady_state_force_error_N"] != plain["steady_state_force_error_N"]
    path.write_text(json.dumps({"m_l": -1.0}))
    assert main(args + ["--plant-params", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "m_l = -1.0 is below its minimum" in err[0]


def test_inputs_from_a_csv_file_are_interpolated_onto_the_step(tmp_path):
    path = tmp_path / "in.csv"
    path.write_text("time,force_ref,valve_disturbance\n0,0,0\n0.1,20,0\n0.3,20,100\n")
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
    ("time,speed\n0,1\n0.1,2\n", "unknown column .speed."),
    ("time\n0\n0.1\n", "no experiment input column"),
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


@pytest.mark.slow
def test_experiments_report_has_the_claims_table_the_ablation_the_trim_the_robustness_and_the_figures(tmp_path):
    report = run_experiments(tmp_path, settings=SimulationSettings(engine="python"), progress=False,
                             identification=False, variants=1)
    text = report.read_text()
    claims = text.split("## The paper's claims (Fig. 8)")[1].split("## Metrics")[0]
    rows = [line for line in claims.splitlines() if line.startswith("| 8")]
    assert len(rows) == 14 and all(line.count("|") == 6 for line in rows)  # claim, 3 trackers, verdict
    assert all(" | reproduced |" in line or "| not reproduced, because " in line for line in rows)
    assert text.count("| step | ") == 4 + 2 + 1 + 3  # 4 trackers, the planner ablation, the trim, 3 with noise
    assert "| step | PSMC, static |" in text and "| chirp | PSMC, trim on, noise |" in text
    assert "## Robustness: 1 plant variants" in text and "Lag budget" in text
    tilt = text.split("## Case 5: the robot tilts the tool")[1].split("## ")[0]
    assert "| tilt | PSMC, angle compensation off |" in tilt and "| tilt | PD |" in tilt
    for figure in list(FIGURES.values()) + [TRIM_FIGURE, NOISE_FIGURE, TILT_FIGURE]:
        assert f"]({figure})" in text
        assert (tmp_path / figure).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "chirp_pd.csv").exists() and (tmp_path / "chirp_psmc_trim_noise.csv").exists()
    assert "`paper_configuration = true`" in text  # the claims' configuration is named




def test_runs_that_differ_in_engine_planner_configuration_noise_or_set_values_never_share_a_file(tmp_path, capsys):
    """Each name carries the engine and the planner file's own stem; a planner file given by its path adds a digest
    of its bytes, so that one named like the shipped one (or like another) does not take its name."""
    import shutil

    from grindfmu.fmu_src.controller.planner_files import SHIPPED
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    own = shutil.copyfile(SHIPPED, tmp_path / "a" / SHIPPED.name)  # a file named as the shipped one
    other = tmp_path / "b" / SHIPPED.name
    other.write_text(json.dumps({**json.loads(SHIPPED.read_text()), "bias": 1.7}))
    out = tmp_path / "out"
    base = ["run", "--case", "step", "--stop", "0.05", "--out", str(out), "--quiet"]
    for extra in (["--engine", "python"], ["--engine", "fmu"], ["--engine", "python", "--planner", "static"],
                  ["--engine", "python", "--paper"], ["--engine", "python", "--sensor-noise"],
                  ["--engine", "python", "--set", "kp=12"], ["--engine", "python", "--set", "kp=13"],
                  ["--engine", "python", "--planner", str(own)], ["--engine", "python", "--planner", str(other)]):
        assert main(base + extra) == 0
    names = sorted(p.name for p in out.glob("*.csv"))
    assert len(names) == 9, names
    assert {"step_python_psmc_drnn_pi.csv", "step_fmu_psmc_drnn_pi.csv", "step_python_psmc_static.csv",
            "step_python_psmc_drnn_pi_paper.csv", "step_python_psmc_drnn_pi_noise.csv"} <= set(names)
    assert len([n for n in names if n.startswith("step_python_psmc_drnn_pi-")]) == 2  # the two files, by digest
    assert "Case 1" in capsys.readouterr().out  # the printed title names the case, the tracker and the planner
