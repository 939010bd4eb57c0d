"""Pressure trackers: both PSMCs against independent derivations, their sliding behaviour, PID and PD."""
import math
import random

import pytest

from grindfmu.fmu_src.controller.trackers import PD, PID, PSMC, ClassicPSMC, TrackerParams, make_tracker
from grindfmu.fmu_src.plant.model import LOAD_CELL, PlantParams, PneumaticPlantModel


def _bisect_tau(s, F):
    """tau = F sgn(s(tau)) for a strictly decreasing s, by bisection on [-F, F] (to the last bit)."""
    if s(F) >= 0:
        return F
    if s(-F) <= 0:
        return -F
    lo, hi = -F, F
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if s(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def reference_classic_psmc(params: TrackerParams):
    """Classic PSMC solved from the paper's eqs. (13)-(16) by bisection, not from the closed form.

    Backward Euler gives a_k as an affine, increasing function of tau; the sliding
    surface s(tau) = sigma - da/dt - lambda d2a/dt2 is then strictly decreasing in
    tau, and tau = F sgn(s(tau)) is solved by bisection on [-F, F].
    """
    P = params
    T, lam, kp, ki, kd, F = P.T, P.classic_lambda, P.classic_kp, P.classic_ki, P.classic_kd, P.classic_F
    state = {}

    def step(p_ref, p):
        e = p_ref - p
        if not state:
            state.update(e=e, a1=p / P.valve_gain / ki, a2=p / P.valve_gain / ki)
        a1, a2 = state["a1"], state["a2"]
        sigma = e + lam * (e - state["e"]) / T

        def a_of(tau):  # tau = kp da + ki a + kd d2a, solved for a
            return (T * T * tau + (2 * kd + kp * T) * a1 - kd * a2) / (kd + kp * T + ki * T * T)

        tau = _bisect_tau(lambda tau: sigma - (a_of(tau) - a1) / T - lam * (a_of(tau) - 2 * a1 + a2) / (T * T), F)
        state.update(e=e, a2=a1, a1=a_of(tau))
        return min(max(tau, P.u_min), P.u_max)

    return step


def reference_psmc(params: TrackerParams):
    """The 2-DOF PSMC from its continuous laws, discretized term by term and solved by bisection.

    Proxy p_p = p + da/dt; the coupling force is the PID on the proxy error plus the
    feedforward's lead: tau = kp da + ki a + kd (dp_p - dp) + (tau_lead/G) dp_p; the
    sliding surface is (r - p_p) + lambda (dr - dp_p); voltage p_p/G + tau.
    """
    P = params
    T, lam, G, F, R = P.T, P.lambda_, P.valve_gain, P.F, P.rate_limit
    state = {}

    def step(p_ref, p):
        if not state:
            state.update(r=p, p=p, pp=p, a1=0.0)
        r = state["r"] + min(max(p_ref - state["r"], -R * T), R * T)
        dr = (r - state["r"]) / T

        def proxy_of(tau):  # solve the coupling force for a_k: linear, increasing in tau
            lo, hi = -1e3, 1e3
            for _ in range(64):
                a = 0.5 * (lo + hi)
                pp = p + (a - state["a1"]) / T
                force = (P.kp * (pp - p) + P.ki * a + P.kd * ((pp - state["pp"]) - (p - state["p"])) / T
                         + P.tau_lead / G * (pp - state["pp"]) / T)
                lo, hi = (a, hi) if force < tau else (lo, a)
            a = 0.5 * (lo + hi)
            return a, p + (a - state["a1"]) / T

        def surface(tau):
            _, pp = proxy_of(tau)
            return (r - pp) + lam * (dr - (pp - state["pp"]) / T)

        tau = _bisect_tau(surface, F)
        a, pp = proxy_of(tau)
        state.update(r=r, p=p, pp=pp, a1=a)
        return min(max(pp / G + tau, P.u_min), P.u_max)

    return step


def _drive(tracker, ref, n=3000, seed=7):
    """A first-order valve stand-in driven through random large steps; returns (tracker, reference) voltages."""
    rng = random.Random(seed)
    p, p_ref, out = 1.0, 1.0, []
    for k in range(n):
        if k % 300 == 0:
            p_ref = rng.uniform(0.2, 4.0)  # large steps drive it into saturation
        p += 0.05 * (0.6 * tracker.voltage - p) + rng.gauss(0.0, 0.002)
        out.append((tracker.step(p_ref, p), ref(p_ref, p)))
    return out


def test_classic_psmc_matches_an_independent_step_by_step_derivation():
    params = TrackerParams(classic_F=3.0)
    pairs = _drive(ClassicPSMC(params), reference_classic_psmc(params))
    assert all(u == pytest.approx(v, abs=1e-9) for u, v in pairs)
    saturated = sum(u in (params.classic_F, params.u_min) for u, _ in pairs)
    assert 200 < saturated < 2800  # the comparison covered both phases


def test_two_dof_psmc_matches_its_continuous_laws_solved_by_bisection():
    # gains under which this stand-in plant visits both phases (the defaults keep it at the bound)
    params = TrackerParams(F=1.0, rate_limit=30.0, kp=3.0, ki=30.0, kd=0.02, tau_lead=0.04)
    tracker = PSMC(params)
    pairs, bounded = [], 0
    ref = reference_psmc(params)
    rng = random.Random(3)
    p, p_ref = 1.0, 1.0
    for k in range(2000):
        if k % 250 == 0:
            p_ref = rng.uniform(0.5, 4.0)
        p += 0.05 * (0.6 * tracker.voltage - p) + rng.gauss(0.0, 0.002)
        u, v = tracker.step(p_ref, p), ref(p_ref, p)
        pairs.append((u, v))
        bounded += abs(u - (p + (tracker.a1 - tracker.a2) / params.T) / params.valve_gain) > 0.999 * params.F
    assert all(u == pytest.approx(v, abs=1e-6) for u, v in pairs)
    assert 50 < bounded < 1900  # both the bounded and the sliding phase were compared


def _step_response(tracker, step_bar=1.5, n=1500, delay=50, spike=0.0):
    """A tracker on the real valve (load-cell fixture), a pressure step at sample ``delay``.

    ``spike`` adds a one-sample excess to the reference at the step (as a rate-dependent
    planner makes at a force step).
    """
    plant = PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    p0 = plant.pressure
    volts, proxy, errors = [], [], []
    for k in range(n):
        p_ref = p0 + (step_bar if k >= delay else 0.0) + (spike if k == delay else 0.0)
        u = tracker.step(p_ref, plant.pressure)
        volts.append(u)
        proxy.append(tracker.proxy_error)
        errors.append(p_ref - plant.pressure)
        plant.step(tracker.params.T, u)
    return volts, proxy, errors


def test_classic_psmc_voltage_is_bounded_by_F_during_a_large_step():
    params = TrackerParams(classic_F=4.0, classic_lambda=0.01)  # a fast proxy: the valve cannot follow at first
    volts, _, _ = _step_response(ClassicPSMC(params))
    assert max(volts) == pytest.approx(4.0, abs=1e-12)  # it did saturate ...
    assert sum(v == params.classic_F for v in volts) >= 10  # ... for a while
    assert max(volts) <= params.classic_F                   # ... and never beyond F


@pytest.mark.parametrize("cls", [ClassicPSMC, PSMC])
def test_psmc_proxy_error_decays_like_exp_minus_t_over_lambda_in_the_sliding_phase(cls):
    params = TrackerParams(classic_F=4.0, classic_lambda=0.01, F=1.0, lambda_=0.01, rate_limit=1e4)
    tracker, plant = cls(params), PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    p_ref = plant.pressure + 1.5
    proxy, bound = [], []
    for _k in range(400):
        a_prev = tracker.a1
        u = tracker.step(p_ref, plant.pressure)
        if cls is PSMC:  # tau = u - p_p / G at the bound F
            p_p = plant.pressure + (tracker.a1 - a_prev) / params.T
            bound.append(abs(u - p_p / params.valve_gain) >= params.F * (1 - 1e-12))
        else:
            bound.append(u == params.classic_F)
        proxy.append(tracker.proxy_error)
        plant.step(params.T, u)
    last = max(k for k, b in enumerate(bound) if b)  # the bound was active at first ...
    assert last >= 5
    sliding = range(last + 2, last + 100)  # ... then the proxy slides
    lam = params.classic_lambda if cls is ClassicPSMC else params.lambda_
    expected = lam / (lam + params.T)
    assert all(proxy[k] / proxy[k - 1] == pytest.approx(expected, rel=1e-6) for k in sliding)
    # backward Euler of exp(-T/lambda): within 0.5 % at T/lambda = 0.1
    assert expected == pytest.approx(math.exp(-params.T / lam), rel=1e-2)


@pytest.mark.parametrize("cls", [PSMC, ClassicPSMC])
def test_psmc_tracks_a_large_step_without_overshoot(cls):
    _, _, errors = _step_response(cls(TrackerParams()))
    assert min(errors) > -0.005  # never more than 5 mbar past a 1.5 bar step
    assert abs(errors[-1]) < 0.01


def test_two_dof_psmc_rises_at_least_twice_as_fast_as_the_classic_psmc():
    rise = {}
    for cls in (PSMC, ClassicPSMC):
        _, _, errors = _step_response(cls(TrackerParams()))
        k10 = next(k for k in range(50, len(errors)) if errors[k] < 0.9 * 1.5)
        k90 = next(k for k in range(50, len(errors)) if errors[k] < 0.1 * 1.5)
        rise[cls] = k90 - k10
    assert rise[PSMC] < 0.5 * rise[ClassicPSMC]


def test_two_dof_psmc_voltage_never_departs_from_the_proxys_holding_voltage_by_more_than_F():
    params = TrackerParams()
    tracker, plant = PSMC(params), PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    rng = random.Random(1)
    p_ref, hit = plant.pressure, 0
    for k in range(3000):
        if k % 200 == 0:
            p_ref = rng.uniform(0.5, 5.0)
        a_prev = tracker.a1
        u = tracker.step(p_ref, plant.pressure)
        proxy = plant.pressure + (tracker.a1 - a_prev) / params.T
        deviation = abs(u - proxy / params.valve_gain)
        assert deviation <= params.F + 1e-9 or u in (params.u_min, params.u_max)
        hit += deviation > 0.99 * params.F
        plant.step(params.T, u)
    assert hit > 10  # the bound was reached


@pytest.mark.parametrize("spike", [0.0, 1.5])
def test_two_dof_psmc_has_no_voltage_kick_at_a_reference_step_even_with_a_one_sample_spike(spike):
    volts, _, _ = _step_response(PSMC(TrackerParams()), spike=spike)
    window = volts[50:61]
    drops = [max(window[:j + 1]) - window[j] for j in range(len(window))]
    assert max(drops) <= 0.5  # no sample of the first 10 ms falls back: no spike, up or down
    assert window[-1] - volts[49] > 1.0  # but the voltage did move at once


def test_classic_psmc_with_small_errors_is_the_pid_with_the_same_gains():
    params = TrackerParams(classic_kp=3.0, classic_ki=30.0, classic_kd=0.02, pid_kp=3.0, pid_ki=30.0, pid_kd=0.02)
    psmc, pid = ClassicPSMC(params), PID(params)
    p = 1.0
    for k in range(2000):
        p_ref = 1.0 + 0.02 * math.sin(2 * math.pi * k / 700) + (0.01 if k > 500 else 0.0)
        u_psmc, u_pid = psmc.step(p_ref, p), pid.step(p_ref, p)
        assert u_psmc == pytest.approx(u_pid, abs=1e-9)
        assert abs(u_psmc) < params.classic_F
        p += 0.05 * (0.6 * u_psmc - p)


def test_two_dof_psmc_proxy_ignores_pressure_noise_while_sliding():
    """In the sliding phase the proxy depends on the reference only; noise reaches u through the PID alone."""
    params = TrackerParams(kp=0.0, ki=0.0, kd=0.0)  # no PID: the voltage is the feedforward of the proxy
    clean, noisy = PSMC(params), PSMC(params)
    rng = random.Random(5)
    for k in range(400):
        p_ref = 2.0 + 0.3 * math.sin(k / 40.0)
        u_clean = clean.step(p_ref, 2.0)
        u_noisy = noisy.step(p_ref, 2.0 + rng.gauss(0.0, 0.005))
        if k > 5:
            assert u_noisy == pytest.approx(u_clean, abs=1e-9)


@pytest.mark.parametrize("cls", [PSMC, PID, PD, ClassicPSMC])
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
    pd = PD(TrackerParams(pd_kp=0.0, pd_kd=0.0))
    pd.step(1.0, 1.0)
    assert pd.step(3.0, 1.0) == pytest.approx(3.0 / 0.6)


@pytest.mark.parametrize("cls", [PSMC, PID, PD, ClassicPSMC])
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
    ({"tracker": 3, "classic_ki": 0.0}, "classic_ki"),
    ({"kp": 0.0, "ki": 0.0, "kd": 0.0, "tau_lead": 0.0}, "tied to nothing"),
])
def test_make_tracker_rejects_bad_parameters_by_name(changes, match):
    with pytest.raises(ValueError, match=match):
        make_tracker(TrackerParams(**changes))


def test_the_pid_unwinds_at_saturation_and_recomputes_its_voltage_when_it_freezes_the_integral():
    # conditional integration: beyond u_max the integral stops only while the error pushes further
    from grindfmu.fmu_src.controller.trackers import make_tracker
    P = TrackerParams(tracker=1)
    kp, ki, kd, T = P.pid_kp, P.pid_ki, P.pid_kd, P.T
    pid = make_tracker(P)
    pid.step(1.0, 1.0)
    for e_prev, e, integral in ((-0.5, -0.5, 0.2), (1.0, 0.2, None)):
        if integral is None:  # just above u_max with the error still positive, falling fast
            integral = (10.02 - kp * e - kd * (e - e_prev) / T) / ki - T * e
        pid.set_state({**pid.get_state(), "e_prev": e_prev, "integral": integral, "offset": 0.0})
        u = pid.step(1.0 + e, 1.0)
        if e < 0.0:  # beyond u_max but unwinding: it integrates
            assert pid.integral == integral + T * e and u == 10.0
        else:  # frozen: the voltage is recomputed without the step's integration, inside the limits
            assert pid.integral == integral
            assert u == 0.0 + kp * e + ki * integral + kd * (e - e_prev) / T < 10.0


def test_an_unknown_tracker_name_is_a_value_error_listing_the_choices():
    from grindfmu.fmu_src.controller.trackers import tracker_index
    assert tracker_index("pd") == 2
    with pytest.raises(ValueError, match="psmc, pid, pd, classic_psmc"):
        tracker_index("lqr")


def test_the_pd_is_the_holding_voltage_of_the_reference_plus_its_proportional_and_derivative_terms():
    from grindfmu.fmu_src.controller.trackers import make_tracker
    P = TrackerParams(tracker=2)
    pd = make_tracker(P)
    e_prev = None
    for p_ref, p in ((2.0, 1.9), (2.0, 1.95), (2.1, 2.05), (1.5, 1.7)):
        u = pd.step(p_ref, p)
        e = p_ref - p
        expected = p_ref / P.valve_gain + P.pd_kp * e + (0.0 if e_prev is None else P.pd_kd * (e - e_prev) / P.T)
        assert u == pytest.approx(min(max(expected, P.u_min), P.u_max), rel=1e-12), (p_ref, p)
        e_prev = e


def test_the_default_trackers_have_no_problems_and_a_psmc_tied_to_nothing_has_one():
    for tracker in range(4):
        assert TrackerParams(tracker=tracker).problems() == []
    assert TrackerParams(tracker=1, kp=0.0, ki=0.0, kd=0.0, tau_lead=0.0).problems() == []  # the PID has its own
    tied = TrackerParams(kp=0.0, ki=0.0, kd=0.0, tau_lead=0.0).problems()
    assert len(tied) == 1 and "tied to nothing" in tied[0]
    assert "u_min = 5.0 must be below u_max = 5.0" in TrackerParams(u_min=5.0, u_max=5.0).problems()[0]
