"""Plain-Python closed loop of planner + tracker + plant on the 40 N step (no FMU)."""
import pytest

from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.experiments.metrics import overshoot_pct
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.model import GrindingControllerModel
from grindfmu.fmu_src.controller.trackers import TrackerParams, tracker_index


@pytest.fixture(scope="module")
def step_runs():
    """The static line in the paper's configuration (the step unshaped, open loop in force), PSMC and PID."""
    from grindfmu.fmu_src.controller.planner import PlannerParams
    case = get_case("step")
    paper = PlannerParams(paper_configuration=True)
    return {name: run_closed_loop(case.signals, case.stop_time, controller=GrindingControllerModel(
        TrackerParams(tracker=tracker_index(name)), paper)) for name in ("psmc", "pid")}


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
    """The trim is on at the start values; it brings the static line's 36 N to the reference."""
    case = get_case("step")
    s = run_closed_loop(case.signals, 3.0, controller=GrindingControllerModel())
    assert s["force"][-1] == pytest.approx(40.0, abs=0.3)


def test_series_are_sampled_at_the_step_with_the_plant_starting_in_equilibrium(step_runs):
    s = step_runs["psmc"]
    assert len(s["time"]) == 2001
    assert s["time"][1] == pytest.approx(1e-3)
    assert s["force"][0] == 0.0
    assert s["voltage"][0] == pytest.approx(s["pressure"][0] / 0.6, abs=1e-9)


def test_neither_the_shaped_reference_nor_the_trim_band_let_a_step_wind_the_trim_up():
    """The integral holds the lag behind the shaped reference, and fades out for errors far beyond the band: a
    40 N step does not overshoot through it. Unshaped (a shaper far faster than the plant), the band alone keeps
    the overshoot small; without it either, the trim winds up and the force overshoots by a third."""
    from grindfmu.fmu_src.controller.planner import PlannerParams
    case = get_case("step")
    unshaped = {"force_rate_limit": 1e9, "force_time_constant": 1e-6}

    def peak(**values):
        s = run_closed_loop(case.signals, 3.0, controller=GrindingControllerModel(planner_params=PlannerParams(
            **values)))
        assert s["force"][-1] == pytest.approx(40.0, abs=0.3)
        return max(s["force"])
    assert peak() <= 40.4 and peak(force_trim_band=1e9) <= 40.4  # shaped: 1 % at most, whatever the band
    assert peak(**unshaped) < 41.0 < 45.0 < peak(**unshaped, force_trim_band=1e9)
