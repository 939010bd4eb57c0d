"""Experiment 1 in the report: its commands run as written, the regret of the search on generated cylinders, and
the bench's loops widen with frequency as the line's lag makes them."""
import shlex

import pytest

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.report.identification_report import (
    REGRET_GOAL,
    case_error,
    experiment1_commands,
    loop_widths,
    robustness,
)
from grindfmu.fmu_src.controller.hysteresis import load_model
from grindfmu.fmu_src.plant.model import PlantParams

#: the smaller family of the suite: 4 of the report's 8 generated cylinders x its 2 training seeds, full-size
#: records (the regret is a property of the records the report uses); about two minutes on this machine
SMALL_FAMILY = {"variants": range(4), "seeds": (0, 1)}


@pytest.mark.slow
def test_experiment1_commands_run_as_written_in_an_empty_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    commands = experiment1_commands(seed=0)
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "grindfmu"
        assert main(argv[1:]) == 0, command
    for name in ("train.csv", "chirp.csv", "multisine.csv"):
        assert (tmp_path / name).stat().st_size > 100_000
    for kind in ("pi", "rbf-pi", "drnn-pi"):
        assert load_model(tmp_path / f"{kind}.json").to_dict()["model"] == kind
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "chirp_drnn-pi.png", "multisine_drnn-pi.png", "train_drnn-pi.png"]


@pytest.fixture(scope="module")
def family():
    return robustness(progress=False, **SMALL_FAMILY)


@pytest.mark.slow
def test_the_rbf_pi_search_s_regret_is_within_5_percent_on_every_generated_cylinder(family):
    """Issue 23: the chosen settings' error on the cases within 5 % of the best candidate's."""
    assert len(family["runs"]) == 8
    for run in family["runs"]:
        assert 1.0 <= run["regret"]["rbf-pi"] <= REGRET_GOAL, (run["variant"], run["seed"])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 23's goal for the dRNN-PI is not met: on variant 1 (seed 1) and "
                   "variant 2 (seed 0) the validation prefers a lighter ridge of its correction within 0.5 % of the "
                   "score, 7 % worse on the cases (regret 1.077 and 1.066)")
def test_the_drnn_pi_search_s_regret_is_within_5_percent_on_every_generated_cylinder(family):
    for i, run in enumerate(family["runs"]):
        best = min(run["oracle_bar"].values())
        drnn = case_error({c: run["rmse"][c]["drnn-pi"] for c in ("case1", "case2")})
        assert run["regret"]["drnn-pi"] <= REGRET_GOAL, (run["variant"], run["seed"])
        assert drnn <= REGRET_GOAL * best, (run["variant"], run["seed"])  # the best candidate of either model
        assert drnn <= REGRET_GOAL * family["fixed"]["case_error_bar"][i], (run["variant"], run["seed"])


@pytest.mark.slow
def test_the_drnn_pi_is_within_5_percent_of_the_rbf_pi_on_every_generated_cylinder(family):
    for run in family["runs"]:
        drnn, rbf = (case_error({c: run["rmse"][c][k] for c in ("case1", "case2")}) for k in ("drnn-pi", "rbf-pi"))
        assert drnn <= REGRET_GOAL * rbf, (run["variant"], run["seed"])
        for case in ("case1", "case2"):
            assert run["rmse"][case]["rbf-pi"] <= run["rmse"][case]["pi"]  # the rate-dependent baseline beats the PI


def test_the_bench_loops_widen_with_frequency_as_the_line_s_lag_makes_them():
    """Measured from simulation: the loop is wider at every higher frequency, and over Case 2's band it grows as a
    first-order lag between the line's filling and exhausting time constants would make it grow, a lag that is
    an instantaneous function of the rate to better than 1 % there."""
    widths = loop_widths()
    force = [row["force_width_N"] for row in widths["rows"]]
    pressure = [row["pressure_width_bar"] for row in widths["rows"]]
    assert all(b > a > 0.0 for a, b in zip(force, force[1:])) and all(b > a > 0.0 for a, b in zip(pressure,
                                                                                                  pressure[1:]))
    P = PlantParams()
    assert P.tau_fill <= widths["lag_s"] <= P.tau_exh
    assert widths["memory_share"] < 0.01
