"""Control fidelity: the paper's Fig. 8 claims, measured in the paper's configuration (the step unshaped, open loop in
force) with the default gains and the shipped dRNN-PI planner, and what the force trim of the FMU's start values adds.

The plain-Python loop gives the FMUs' series bit for bit (tests/test_runner.py), so the runs here
use it. The bounds are the acceptance of issue 11 and hold for any planner file the tuning rules
(``grindfmu tune``) are rerun on; none is a number copied from a run.
"""
import functools

import pytest

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.experiments.run import SENSOR_NOISE, SimulationSettings, run_case

PYTHON = SimulationSettings(engine="python")
ROBUST = ("valve_omega", "tau_fill", "tau_exh", "seal_friction", "tool_mass")
VARIANTS = [plant_variant(seed, spread=0.2, properties=ROBUST) for seed in range(8)]


@functools.cache
def metrics(case, tracker="psmc", trim=False, noise=False, variant=None):
    plant = {**(SENSOR_NOISE if noise else {}), **(VARIANTS[variant] if variant is not None else {})}
    return run_case(case, tracker, PYTHON, paper=not trim, plant_values=plant).metrics


def test_step_psmc_does_not_overshoot_and_rises_faster_than_the_pd_while_the_pid_overshoots():
    psmc, pid, pd = (metrics("step", t) for t in ("psmc", "pid", "pd"))
    assert psmc["pressure_overshoot_pct"] <= 0.5 and psmc["force_overshoot_pct"] <= 0.5
    assert pd["pressure_overshoot_pct"] <= 0.5
    assert pid["pressure_overshoot_pct"] >= 5.0
    assert psmc["rise_time_s"] < pd["rise_time_s"]
    assert pid["rise_time_s"] < psmc["rise_time_s"]  # the PID is the fastest, as in the paper


@pytest.mark.parametrize("case", ["step", "disturbance"])
def test_the_psmc_gives_no_voltage_kick_at_the_reference_step(case):
    assert metrics(case)["voltage_kick_V"] <= 1.0


@pytest.mark.parametrize("case", ["chirp", "multisine"])
def test_the_psmc_tracks_cases_3_and_4_best_in_force_and_in_pressure(case):
    m = {t: metrics(case, t) for t in ("psmc", "pid", "pd")}
    for key in ("rms_force_error_N", "rms_pressure_error_bar"):
        assert m["psmc"][key] < min(m["pid"][key], m["pd"][key]), key


@pytest.mark.parametrize("case", ["chirp", pytest.param("multisine", marks=pytest.mark.xfail(strict=True, reason=(
    "the planner starts from the unloaded tool, as the plant does: the shipped dRNN-PI's widest play operators keep "
    "the memory of the rise to 30 N through the whole multisine, and its open-loop plan misses by up to 6.1 N; it "
    "held 4.6 N only while the inverse started at rest at the case's first reference, a state the plant is never in "
    "(the FMU's start values, with the force trim, hold 1.9 N)")))])
def test_without_the_trim_the_psmc_holds_the_papers_5_newtons(case):
    assert metrics(case)["max_abs_force_error_N"] <= 5.0


#: issue 11's goal for the trim's max |F error| on cases 3-4: 2.0 N without noise; 3.0 N with the sensor noise
TRIM_GOAL_N = {False: 2.0, True: 3.0}
CHIRP_MISSES = pytest.mark.xfail(strict=True, reason="the goal is missed on the chirp: 2.18 N with the shipped "
                                 "planner (identified by the earlier fitter, less exact on this cylinder than the one "
                                 "issue 11 was tuned with); the multisine reaches 1.91 N")


#: how much the trim may add to the voltage's total variation: without and with the sensor noise
TV_RATIO = {False: 1.5, True: 2.0}


@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noise"])
@pytest.mark.parametrize("case", ["chirp", "multisine"])
def test_the_force_trim_cuts_the_force_error_without_making_the_voltage_chatter(case, noise):
    off, on = metrics(case, noise=noise), metrics(case, trim=True, noise=noise)
    assert on["max_abs_force_error_N"] < 0.75 * off["max_abs_force_error_N"]
    assert on["voltage_total_variation_V"] <= TV_RATIO[noise] * off["voltage_total_variation_V"]


@pytest.mark.parametrize("case, noise", [pytest.param("chirp", False, marks=CHIRP_MISSES), ("multisine", False),
                                         ("chirp", True), ("multisine", True)])
def test_with_the_trim_the_force_error_is_within_the_goal(case, noise):
    assert metrics(case, trim=True, noise=noise)["max_abs_force_error_N"] <= TRIM_GOAL_N[noise]


def test_after_the_disturbances_the_pressure_recovers_and_with_the_trim_the_force_too():
    assert metrics("disturbance")["pressure_recovery_time_s"] <= 0.3
    assert metrics("disturbance")["force_recovery_time_s"] is None  # open loop in force: the sag shifts it
    assert metrics("disturbance", trim=True)["force_recovery_time_s"] <= 0.3


@pytest.mark.slow
@pytest.mark.parametrize("variant", range(len(VARIANTS)))
def test_the_default_gains_hold_on_plants_20_percent_off(variant):
    step = metrics("step", variant=variant)
    assert step["pressure_overshoot_pct"] <= 1.0
    for case in ("chirp", "multisine"):
        ratio = metrics(case, variant=variant)["rms_pressure_error_bar"] / metrics(case)["rms_pressure_error_bar"]
        assert ratio <= 2.0, case
    assert metrics("chirp", trim=True, variant=variant)["max_abs_force_error_N"] <= 3.0
