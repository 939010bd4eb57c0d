"""The tuning procedure's parts: the corner plants, the grid rule and the coordinate descent."""
import math

import pytest

from grindfmu.build_tools.experiments.tuning import (
    TUNING_PLANTS,
    Job,
    Score,
    _constraints,
    _grid_best,
    coordinate_descent,
    job,
)
from grindfmu.fmu_src.plant.model import PlantParams


def test_the_tuning_plants_are_the_design_plant_and_the_eight_corners_20_percent_off():
    assert TUNING_PLANTS[0] == {} and len(TUNING_PLANTS) == 9
    base = PlantParams()
    seen = set()
    for plant in TUNING_PLANTS[1:9]:
        omega = math.sqrt(plant["c"] / base.c)
        factors = (omega, plant["tau_fill"] / base.tau_fill, plant["tau_exh"] / base.tau_exh,
                   plant["f_c0"] / base.f_c0, plant["mu_c"] / base.mu_c, plant["m_l"] / base.m_l)
        assert all(f == pytest.approx(0.8) or f == pytest.approx(1.2) for f in factors)
        assert factors[1] == factors[2] and factors[3] == pytest.approx(factors[4]) == pytest.approx(factors[5])
        assert plant["a"] / plant["c"] == pytest.approx(base.valve_gain)  # the valve's static gain stays
        seen.add(tuple(round(f, 3) for f in factors))
    assert len(seen) == 8


def test_jobs_built_from_equal_dicts_are_equal_whatever_the_key_order():
    assert job("step", "pd", {"pd_kp": 1.0, "pd_kd": 0.1}) == job("step", "pd", {"pd_kd": 0.1, "pd_kp": 1.0})
    assert job("step", "pd", noise=True) != job("step", "pd")


class FakeRunner:
    """Metrics from a formula of the job's values instead of a simulation."""

    def __init__(self, metrics):
        self.metrics = metrics

    def __call__(self, jobs, desc=""):
        return [self.metrics(dict(j.controller_values)) for j in jobs]


def test_the_grid_rule_takes_the_fastest_candidate_the_constraint_accepts():
    runner = FakeRunner(lambda v: {"rise_time_s": 1.0 / (1.0 + v["k"]), "overshoot": v["k"] ** 2})
    best, metrics = _grid_best(runner, [{"k": float(k)} for k in range(10)], "pd",
                               lambda m: m["overshoot"] <= 20.0, "test")
    assert best == {"k": 4.0} and metrics["rise_time_s"] == pytest.approx(0.2)
    with pytest.raises(RuntimeError, match="no pd gains"):
        _grid_best(runner, [{"k": 9.0}], "pd", lambda m: m["overshoot"] <= 20.0, "test")


def test_coordinate_descent_reaches_the_feasible_minimum_of_a_separable_problem():
    grid = {"x": (0.0, 1.0, 2.0, 3.0), "y": (0.0, 1.0, 2.0, 3.0)}

    def score(p):  # minimum at (3, 0), but x + y <= 2 is required: the feasible optimum is (2, 0)
        violations = _constraints(sum=(p["x"] + p["y"] + 1.0, 3.0))
        return Score((p["x"] - 3.0) ** 2 + p["y"] ** 2, violations)

    best, s = coordinate_descent(score, grid, {"x": 0.0, "y": 3.0})
    assert best == {"x": 2.0, "y": 0.0} and s.feasible
    assert Score(5.0).key() < Score(0.0, {"a": 0.1}).key()  # any feasible point beats an infeasible one


def test_a_job_runs_the_plain_python_loop_and_adds_the_step_iae():
    m = Job("step", "pd", (("pd_kd", 0.1), ("pd_kp", 3.0))).run()
    assert m["pressure_iae"] > 0.0 and m["pressure_overshoot_pct"] >= 0.0
