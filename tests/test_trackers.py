"""Pressure trackers: PSMC against an independent derivation, its sliding behaviour, PID and PD."""
import math
import random

import pytest

from fmu_src.plant import LOAD_CELL, PlantParams, PneumaticPlantModel
from fmu_src.trackers import PD, PID, PSMC, TrackerParams, make_tracker


def reference_psmc(params: TrackerParams):
    """PSMC solved from the paper's eqs. (13)-(16) by bisection, not from the closed form.

    Backward Euler gives a_k as an affine, increasing function of tau; the sliding
    surface s(tau) = sigma - da/dt - lambda d2a/dt2 is then strictly decreasing in
    tau, and tau = F sgn(s(tau)) is solved by bisection on [-F, F].
    """
    T, lam, kp, ki, kd, F = params.T, params.lambda_, params.kp, params.ki, params.kd, params.F
    state = {}

    def step(p_ref, p):
        e = p_ref - p
        if not state:
            state.update(e=e, a1=p / params.valve_gain / ki, a2=p / params.valve_gain / ki)
        a1, a2 = state["a1"], state["a2"]
        sigma = e + lam * (e - state["e"]) / T

        def a_of(tau):  # tau = kp da + ki a + kd d2a, solved for a
            return (T * T * tau + (2 * kd + kp * T) * a1 - kd * a2) / (kd + kp * T + ki * T * T)

        def s(tau):
            a = a_of(tau)
            return sigma - (a - a1) / T - lam * (a - 2 * a1 + a2) / (T * T)

        if s(F) >= 0:
            tau = F
        elif s(-F) <= 0:
            tau = -F
        else:
            lo, hi = -F, F
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if s(mid) > 0 else (lo, mid)
            tau = 0.5 * (lo + hi)
        state.update(e=e, a2=a1, a1=a_of(tau))
        return min(max(tau, params.u_min), params.u_max)

    return step


def test_psmc_matches_an_independent_step_by_step_derivation():
    params = TrackerParams(F=3.0)
    psmc, ref = PSMC(params), reference_psmc(params)
    rng = random.Random(7)
    p, p_ref = 1.0, 1.0
    saturated = 0
    for k in range(3000):
        if k % 300 == 0:
            p_ref = rng.uniform(0.2, 4.0)  # large steps drive it into saturation
        p += 0.05 * (0.6 * psmc.voltage - p) + rng.gauss(0.0, 0.002)
        u = psmc.step(p_ref, p)
        assert u == pytest.approx(ref(p_ref, p), abs=1e-9)
        saturated += u in (params.F, params.u_min)
    assert 200 < saturated < 2800  # the comparison covered both phases


def _step_response(params, step_bar=1.5, n=1500, delay=50):
    """PSMC on the real valve (load-cell fixture), a pressure step at sample ``delay``."""
    tracker, plant = PSMC(params), PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    p0 = plant.pressure
    volts, proxy, errors = [], [], []
    for k in range(n):
        p_ref = p0 + (step_bar if k >= delay else 0.0)
        u = tracker.step(p_ref, plant.pressure)
        volts.append(u)
        proxy.append(tracker.proxy_error)
        errors.append(p_ref - plant.pressure)
        plant.step(params.T, u)
    return volts, proxy, errors


def test_psmc_voltage_is_bounded_by_F_during_a_large_step():
    params = TrackerParams(F=4.0, lambda_=0.01)  # a fast proxy: the valve cannot follow at first
    volts, _, _ = _step_response(params)
    assert max(volts) == pytest.approx(4.0, abs=1e-12)  # it did saturate ...
    assert sum(v == params.F for v in volts) >= 10      # ... for a while
    assert max(volts) <= params.F                       # ... and never beyond F


def test_psmc_proxy_error_decays_like_exp_minus_t_over_lambda_in_the_sliding_phase():
    params = TrackerParams(F=4.0, lambda_=0.01)
    volts, proxy, _ = _step_response(params)
    last_saturated = max(k for k, v in enumerate(volts) if v == params.F)
    sliding = range(last_saturated + 2, last_saturated + 120)
    ratios = [proxy[k] / proxy[k - 1] for k in sliding]
    expected = params.lambda_ / (params.lambda_ + params.T)
    assert all(r == pytest.approx(expected, rel=1e-6) for r in ratios)
    # backward Euler of exp(-T/lambda): within 0.5 % at T/lambda = 0.1
    assert expected == pytest.approx(math.exp(-params.T / params.lambda_), rel=1e-2)


def test_psmc_tracks_a_large_step_without_overshoot():
    _, _, errors = _step_response(TrackerParams())
    assert min(errors) > -0.005  # never more than 5 mbar past a 1 bar step
    assert abs(errors[-1]) < 0.01


def test_psmc_with_small_errors_is_the_pid_with_the_same_gains():
    params = TrackerParams(kp=3.0, ki=30.0, kd=0.02, pid_kp=3.0, pid_ki=30.0, pid_kd=0.02)
    psmc, pid = PSMC(params), PID(params)
    p = 1.0
    for k in range(2000):
        p_ref = 1.0 + 0.02 * math.sin(2 * math.pi * k / 700) + (0.01 if k > 500 else 0.0)
        u_psmc, u_pid = psmc.step(p_ref, p), pid.step(p_ref, p)
        assert u_psmc == pytest.approx(u_pid, abs=1e-9)
        assert abs(u_psmc) < params.F
        p += 0.05 * (0.6 * u_psmc - p)


@pytest.mark.parametrize("cls", [PSMC, PID, PD])
def test_start_is_bumpless_at_the_holding_voltage(cls):
    tracker = cls(TrackerParams())
    assert tracker.step(1.5, 1.5) == pytest.approx(1.5 / 0.6, abs=1e-12)
    assert tracker.step(1.5, 1.5) == pytest.approx(1.5 / 0.6, abs=1e-12)


def test_pid_anti_windup_limits_the_overshoot_after_saturation():
    """A long saturation must not wind the integral up (compare with a plain integral)."""
    params = TrackerParams()
    pid = PID(params)
    plant = PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    for k in range(2000):
        p_ref = 6.2 if k < 1000 else 2.0  # 6.2 bar needs 10.3 V: saturated
        u = pid.step(p_ref, plant.pressure)
        plant.step(params.T, u)
        if k == 999:
            integral_when_saturated = pid.integral
    assert pid.params.pid_ki * integral_when_saturated <= params.u_max + 1e-9
    assert abs(plant.pressure - 2.0) < 0.01


def test_pd_feeds_the_holding_voltage_forward():
    pd = PD(TrackerParams(kp=0.0, kd=0.0))
    pd.step(1.0, 1.0)
    assert pd.step(3.0, 1.0) == pytest.approx(3.0 / 0.6)


@pytest.mark.parametrize("cls", [PSMC, PID, PD])
def test_state_round_trip_is_bit_identical(cls):
    tracker = cls(TrackerParams())
    inputs = [(1.0 + 0.5 * math.sin(k / 30), 1.0 + 0.4 * math.sin(k / 31)) for k in range(400)]
    for pr, p in inputs[:200]:
        tracker.step(pr, p)
    saved = tracker.get_state()
    first = [tracker.step(pr, p) for pr, p in inputs[200:]]
    tracker.set_state(saved)
    assert [tracker.step(pr, p) for pr, p in inputs[200:]] == first


@pytest.mark.parametrize("changes, match", [
    ({"tracker": 5}, "tracker = 5"),
    ({"u_min": 5.0, "u_max": 1.0}, "u_min"),
    ({"ki": 0.0}, "ki"),
])
def test_make_tracker_rejects_bad_parameters_by_name(changes, match):
    with pytest.raises(ValueError, match=match):
        make_tracker(TrackerParams(**changes))
