"""Plain-Python closed loop of planner + tracker + plant on the 40 N step (no FMU)."""
import pytest

from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.experiments.metrics import overshoot_pct
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.model import GrindingControllerModel
from grindfmu.fmu_src.controller.trackers import TrackerParams, tracker_index


@pytest.fixture(scope="module")
def step_runs():
    case = get_case("step")
    return {name: run_closed_loop(case.signals, case.stop_time, controller=GrindingControllerModel(
        TrackerParams(tracker=tracker_index(name)))) for name in ("psmc", "pid")}


def test_psmc_does_not_overshoot_the_40N_step(step_runs):
    s = step_runs["psmc"]
    assert overshoot_pct(s["time"], s["pressure"]) <= 0.5
    assert s["pressure"][-1] == pytest.approx(s["pressure_ref"][-1], abs=0.005)


def test_pid_baseline_overshoots_the_40N_step(step_runs):
    s = step_runs["pid"]
    assert overshoot_pct(s["time"], s["pressure"]) >= 5.0


def test_open_loop_force_settles_a_few_newtons_short_because_of_friction(step_runs):
    """With only the pressure loop closed, seal and guide stiction leave an error (the design's prototype: ~35.4 N)."""
    force = step_runs["psmc"]["force"]
    assert 33.0 < force[-1] < 38.0
    assert max(force) <= 40.0


def test_force_trim_removes_the_friction_error():
    from grindfmu.fmu_src.controller.planner import PlannerParams
    case = get_case("step")
    s = run_closed_loop(case.signals, 3.0, controller=GrindingControllerModel(
        planner_params=PlannerParams(force_trim_gain=5.0)))
    assert s["force"][-1] == pytest.approx(40.0, abs=0.3)


def test_series_are_sampled_at_the_step_with_the_plant_starting_in_equilibrium(step_runs):
    s = step_runs["psmc"]
    assert len(s["time"]) == 2001
    assert s["time"][1] == pytest.approx(1e-3)
    assert s["force"][0] == 0.0
    assert s["voltage"][0] == pytest.approx(s["pressure"][0] / 0.6, abs=1e-9)


def test_the_force_trim_band_keeps_a_step_from_winding_it_up():
    """The integral fades out for errors far beyond the band, so a 40 N step does not overshoot through it."""
    from grindfmu.build_tools.experiments.run import FORCE_TRIM
    from grindfmu.fmu_src.controller.planner import PlannerParams
    case = get_case("step")
    runs = {band: run_closed_loop(case.signals, 3.0, controller=GrindingControllerModel(
        planner_params=PlannerParams(**{**FORCE_TRIM, "force_trim_band": band}))) for band in (5.0, 1e9)}
    assert max(runs[5.0]["force"]) < 41.0 < 45.0 < max(runs[1e9]["force"])
    assert runs[5.0]["force"][-1] == pytest.approx(40.0, abs=0.1)
