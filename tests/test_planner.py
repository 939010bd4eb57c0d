"""The planner: the force balance at the robot's angle in both twins (case 5 and its ablation), the reference
shaper, the start from the plant's state, the lead, the guide friction and the force trim."""
import math

import pytest
from fmi_harness import OK, Slave

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.experiments.cases import TILT_MAX_RATE, TILT_WAYPOINTS, get_case, tilt_segments
from grindfmu.build_tools.experiments.metrics import DEFAULT_SKIP_S
from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
from grindfmu.fmu_src.controller.planner import CREEP, ForcePlanner, PlannerParams, follow

MG = (1.5 + 2.0) * 9.81  #: the default tool's weight [N]
F_HAT = 1.5  #: a friction estimate, so that its term is seen [N]
#: angles across the guard's closed interval, its ends and the doubles just inside them [rad]
ANGLES = [0.0, 0.4, -1.0, math.pi / 2, 2.5, -2.9, math.pi, -math.pi,
          math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0)]
#: the planner with its direction and lead terms silenced: the force balance alone
BALANCE = {"guide_friction": 0.0, "friction_estimate": F_HAT}


def closed_form(force_ref, angle, compensation=True):
    """The planner's force balance: F_p,ref = F_ref - m g cos(angle) + f_hat (cos = 1 without compensation)."""
    return force_ref - MG * (math.cos(angle) if compensation else 1.0) + F_HAT


def planned(step, angle, samples=3):
    """The cylinder force a planner plans after ``samples`` samples of 40 N at ``angle``."""
    out = None
    for _ in range(samples):
        out = step(40.0, angle)
    return out


@pytest.mark.parametrize("compensation", [True, False])
def test_the_planned_cylinder_force_is_the_closed_form_at_every_angle_up_to_plus_minus_pi(compensation):
    planner = ForcePlanner(PlannerParams(angle_compensation=compensation, **BALANCE))
    got = []
    for angle in ANGLES:
        planner.reset()

        def step(f, a):
            planner.step(f, a, f, 1.0, 1e-3)
            return planner.cylinder_force_ref
        got.append(planned(step, angle))
        assert got[-1] == closed_form(40.0, angle, compensation), angle
    # at pi the tool points up: the cylinder carries the weight, 2 m g more than pointing down
    assert (max(got) - min(got) == pytest.approx(2 * MG, rel=1e-12)) if compensation else len(set(got)) == 1


@pytest.mark.integration
@pytest.mark.parametrize("compensation", [True, False])
def test_both_fmu_twins_plan_the_closed_form_cylinder_force_at_every_angle(runtime_fmus, compensation):
    s = Slave(runtime_fmus["controller"])
    try:
        assert s.start(pressure=1.0, angle_compensation=compensation, **BALANCE) == OK
        for angle in ANGLES:  # the plan follows the angle sample by sample (no memory in the balance)
            def step(f, a):
                s.set(force_ref=f, pressure=1.0, angle=a, force=f)
                assert s.step() == OK, s.errors()
                return s.get("cylinder_force_ref")
            assert planned(step, angle) == closed_form(40.0, angle, compensation), angle
    finally:
        s.free()


def test_the_tilt_profile_passes_its_waypoints_smoothly_within_90_deg_per_s():
    case = get_case("tilt")
    segments = tilt_segments()
    ends = [segments[0][2]] + [s[3] for s in segments]
    assert [e for e in ends if any(e == w for w in TILT_WAYPOINTS)] == list(TILT_WAYPOINTS)  # via points between
    h = 1e-4
    t = [k * h for k in range(int(case.stop_time / h) + 1)]
    angle = [case.signals(x)["angle"] for x in t]
    rate = [(b - a) / h for a, b in zip(angle, angle[1:])]
    assert max(abs(r) for r in rate) == pytest.approx(TILT_MAX_RATE, rel=1e-3)  # up to 90 deg/s, not beyond
    assert max(abs(b - a) for a, b in zip(rate, rate[1:])) < 0.01  # no jump in the rate: |acceleration| < 100 rad/s2
    assert angle[int(0.5 / h)] == 0.0 and case.signals(case.stop_time)["angle"] == TILT_WAYPOINTS[-1]
    assert case.signals(3.0)["force_ref"] == 40.0
    # seeded: the same seed gives the same motion, another seed another one
    assert tilt_segments(0) == segments != tilt_segments(1)


def test_with_its_angle_compensation_the_psmc_holds_40_N_through_the_tilt_within_1_5_N_and_3x_better_than_without():
    settings = SimulationSettings(engine="python")  # bit for bit the FMU loop (tests/test_runner.py)
    # open loop in force (the paper's configuration): the trim would take up the missing plan itself
    on = run_case("tilt", "psmc", settings, paper=True).metrics["max_abs_force_error_N"]
    off = run_case("tilt", "psmc", settings, paper=True, controller_values={"angle_compensation": False}).metrics
    assert on <= 1.5
    assert off["max_abs_force_error_N"] >= 3.0 * on and off["max_abs_force_error_N"] >= 6.0


@pytest.mark.parametrize("seed", [1, 3])
def test_the_angle_compensation_lowers_the_tilt_error_on_plant_variants_it_was_not_tuned_on(seed):
    settings = SimulationSettings(engine="python")
    plant = plant_variant(seed, spread=0.2, properties=("valve_omega", "tau_fill", "tau_exh", "seal_friction",
                                                        "tool_mass"))
    on = run_case("tilt", "psmc", settings, plant_values=plant, paper=True).metrics["max_abs_force_error_N"]
    off = run_case("tilt", "psmc", settings, plant_values=plant, paper=True,
                   controller_values={"angle_compensation": False}).metrics["max_abs_force_error_N"]
    assert on <= 4.5 and off >= 1.5 * on


# --------------------------------------------------------------------------- the reference shaper
T = 1e-3
R, TAU = PlannerParams().force_rate_limit, PlannerParams().force_time_constant
A = R / TAU  #: the shaper's bound on the acceleration [N/s^2]
NO_TRIM = {"force_trim_gain": 0.0, "force_trim_kp": 0.0}  #: the trim's gains at 0: the shaper alone


def shaped(references, start=0.0, rate_limit=R, tau=TAU):
    """The shaper's (value, rate) after each reference sample, from rest at ``start``."""
    y, v, prev, out = start, 0.0, start, []
    for r in references:
        y, v = follow(r, prev, (r - prev) / T, y, v, rate_limit, tau, T)
        prev = r
        out.append((y, v))
    return out


@pytest.mark.parametrize("height", [0.5, 40.0, 150.0, -30.0])
def test_the_shaper_takes_a_step_at_bounded_rate_and_acceleration_without_overshoot_and_lands_on_it(height):
    out = shaped([height] * 1000)
    y, v = zip(*out)
    assert max(abs(x) for x in v) <= R * (1 + 1e-12)
    dv = [b - a for a, b in zip((0.0,) + v, v)]
    assert max(abs(x) for x in dv) <= A * T * (1 + 1e-12)  # |acceleration| <= R / tau
    progress = [x / height for x in y]
    assert all(0.0 <= a <= b <= 1.0 for a, b in zip([0.0] + progress, progress))  # monotone, no overshoot
    assert y[-1] == height and v[-1] == 0.0  # landed exactly: the reference then passes unchanged
    # it approaches on a first-order law of time constant tau: the remaining distance shrinks by tau/(tau + T)
    creep = CREEP * R
    on_line = min(0.2 * abs(height), 0.9 * R * (TAU + T))  # below that distance the approach is slower than R
    tail = [height - x for x in y if 1.01 * creep * (TAU + T) < abs(height - x) < on_line]
    ratios = [b / a for a, b in zip(tail, tail[1:])]
    assert ratios and max(abs(q - TAU / (TAU + T)) for q in ratios) < 1e-9
    # and covers the last stretch at the creep speed: its rate steps by at most the creep as it lands
    landing = next(k for k in range(len(y)) if y[k] == height)
    assert 0.0 < abs(v[landing - 1]) <= creep * (1 + 1e-12)
    assert abs((y[landing] - y[landing - 1]) / T) <= creep * (1 + 1e-12)
    if abs(height) > 2.0 * R * (TAU + T):  # far enough to reach the rate bound (its speed-up covers R tau / 2)
        assert max(abs(x) for x in v) == pytest.approx(R)


def test_the_shaper_passes_a_reference_within_its_bounds_unchanged_from_the_first_sample():
    # from rest, as the follower starts: at most 38 N/s and 470 N/s^2
    reference = [3.0 * (1.0 - math.cos(2.0 * math.pi * 2.0 * k * T)) for k in range(3000)]
    assert [y for y, _ in shaped(reference)] == reference


def test_the_shaper_passes_the_chirp_and_the_multisine_unchanged_once_on_them():
    """Cases 3-4 stay within the bounds (their rate within R, their acceleration within R/tau), so after the
    start from the unloaded tool (0 N) the planner's shaped reference is the case's reference, sample for sample:
    the shaper leaves their tracking as it was."""
    for name in ("chirp", "multisine"):
        case = get_case(name)
        r = [case.force_ref(k * T) for k in range(int(case.stop_time / T) + 1)]
        rate = [(b - a) / T for a, b in zip(r, r[1:])]
        assert max(map(abs, rate)) <= 0.5 * R and max(abs(b - a) / T for a, b in zip(rate, rate[1:])) <= 0.5 * A
        planner = ForcePlanner(PlannerParams())
        got = []
        for f in r:
            planner.step(f, 0.0, 0.0, 0.7333, T)
            got.append(planner.shaped)
        k = next(k for k in range(len(r)) if got[k] == r[k])
        assert k * T < DEFAULT_SKIP_S and got[k:] == r[k:], name  # on them within the start-up the metrics skip


def test_a_step_is_shaped_the_same_whichever_sample_it_arrives_on():
    """The shaper starts at the measured force, as if the reference had been there: a reference already at 40 N
    on the first sample is the step of a reference that jumps there later."""
    runs = {}
    for k0 in (0, 1, 37):
        planner = ForcePlanner(PlannerParams())
        plan = []
        for k in range(400):
            planner.step(40.0 if k >= k0 else 0.0, 0.0, 0.0, 0.7333, T)
            plan.append((planner.shaped, planner.planned, planner.cylinder_force_ref, planner.pressure_ref))
        runs[k0] = plan[k0:k0 + 300]
    assert runs[0] == runs[1] == runs[37]


def test_the_planned_force_of_a_step_rises_at_a_bounded_rate_to_the_plan_of_its_final_value_without_passing_it():
    planner = ForcePlanner(PlannerParams(**NO_TRIM))
    plan = []
    for _ in range(600):
        planner.step(40.0, 0.0, 0.0, 0.7333, T)
        plan.append(planner.cylinder_force_ref)
    rates = [(b - a) / T for a, b in zip(plan, plan[1:])]
    assert max(rates) <= R * (1 + 1e-9) and min(rates) >= 0.0  # the inverse never sees an infinite rate
    assert plan[-1] == max(plan) == closed_form_no_f(40.0, 0.0) + PlannerParams().guide_friction


# --------------------------------------------------------------------------- the start and the other terms
def test_the_planner_starts_from_the_plant_state_its_first_plan_is_the_measured_pressure():
    import json

    from grindfmu.fmu_src.controller.hysteresis import load_model
    from grindfmu.fmu_src.controller.planner_files import SHIPPED
    for force, pressure, reference in ((0.0, 0.7333, 0.0), (0.0, 0.7333, 40.0), (12.0, 1.1, 12.0), (5.0, 0.9, 30.0)):
        planner = ForcePlanner(PlannerParams(), load_model(json.loads(SHIPPED.read_text())))
        planner.step(reference, 0.0, force, pressure, T)
        assert planner.shaped == pytest.approx(force, abs=A * T * T * (1 + 1e-9))  # one sample's move at most
        if reference == force:
            assert planner.pressure_ref == pytest.approx(pressure, abs=1e-12)


def closed_form_no_f(force_ref, angle):
    return force_ref - MG * math.cos(angle)


def test_the_force_trim_is_a_pi_on_the_twice_low_passed_error_with_a_fading_integral_and_a_dead_band():
    # planner.py's discrete equations, written out: two low-pass stages of s - F, weight (1 - (d/e)^2)/(1 + (e/b)^2)^2
    # for |e| > d, a tanh-saturated P; the reference at rest at the measured force, so s = 40 N throughout
    P = PlannerParams(force_trim_gain=25.0, force_trim_kp=0.4, force_trim_band=5.0, force_trim_deadband=0.25,
                      force_filter_time=0.002, trim_limit=0.3, guide_friction=0.0, lead_time=0.0)
    planner = ForcePlanner(P)
    forces = [40.0, 38.0, 37.0, 39.5, 41.0, 40.1] + [39.9] * 50 + [36.0] * 400
    c = T / (P.force_filter_time + T)
    e1 = e = integral = 0.0
    held = 0
    for k, force in enumerate(forces):
        planner.step(40.0, 0.3, force, 1.0, T)
        e1 += c * (40.0 - force - e1)
        e += c * (e1 - e)
        x = e / P.force_trim_band
        if abs(e) > P.force_trim_deadband:
            weight = (1.0 - (P.force_trim_deadband / e) ** 2) / (1.0 + x * x) ** 2
            integral = min(max(integral + T * P.force_trim_gain * weight * e, -P.trim_limit), P.trim_limit)
        else:
            held += 1
        trim = integral + P.force_trim_kp * P.force_trim_band * math.tanh(x)
        assert planner.trim == pytest.approx(trim, rel=1e-12, abs=1e-15), k
        assert planner.cylinder_force_ref == pytest.approx(closed_form_no_f(40.0, 0.3) + trim, rel=1e-12)
    assert planner.integral == P.trim_limit and held > 40  # the bound was reached; the dead band held it
    off = ForcePlanner(PlannerParams(**{**vars(P), "paper_configuration": True}))
    for force in forces:
        off.step(40.0, 0.3, force, 1.0, T)
        assert off.trim == 0.0 and off.cylinder_force_ref == closed_form_no_f(40.0, 0.3)


def test_the_trim_does_not_integrate_the_lag_behind_a_shaped_reference_that_still_moves_but_does_its_excess():
    P = PlannerParams(guide_friction=0.0, lead_time=0.0, force_trim_kp=0.0)
    behind, ahead = ForcePlanner(P), ForcePlanner(P)
    for k in range(60):  # a 40 N step, the force 3 N behind or ahead of the shaped reference
        behind.step(40.0, 0.0, max(behind.shaped - 3.0, 0.0), 0.7333, T)
        ahead.step(40.0, 0.0, ahead.shaped + 3.0 if k else 0.0, 0.7333, T)
    assert behind.shaped < 40.0 and behind.integral == 0.0
    assert ahead.integral < -0.5


def test_the_guide_friction_starts_with_no_direction_and_turns_over_smoothly_while_the_reference_reverses():
    # a reference within the shaper's bounds passes unchanged, so the play works on it: x = (s - y)/r, r = 1 N
    planner = ForcePlanner(PlannerParams(friction_band=1.0, guide_friction=1.0, lead_time=0.0, **NO_TRIM))
    reference = [40.0 + 3.0 * (1.0 - math.cos(2.0 * math.pi * k * T)) for k in range(1500)]  # from rest at 40 N
    y, got, want = 40.0, [], []
    for ref in reference:
        planner.step(ref, 0.0, 40.0, 1.0, T)
        y = max(ref - 1.0, min(ref + 1.0, y))
        x = ref - y
        got.append(planner.cylinder_force_ref - closed_form_no_f(ref, 0.0))
        want.append(x * (1.5 - 0.5 * x * x))
    assert got == pytest.approx(want, abs=1e-12)
    assert got[0] == pytest.approx(0.0, abs=0.02) and max(got) == pytest.approx(1.0) and min(got) == pytest.approx(-1.0)


def test_the_lead_is_the_reference_rate_times_lead_time_bounded_by_lead_limit():
    planner = ForcePlanner(PlannerParams(guide_friction=0.0, lead_time=0.02, lead_limit=5.0, **NO_TRIM))
    for rate, lead in ((100.0, 2.0), (400.0, 5.0), (-100.0, -2.0)):  # ramps within the shaper's bounds
        planner.reset()
        for k in range(400):
            ref = 40.0 + rate * k * T
            planner.step(ref, 0.0, 40.0, 1.0, T)
        assert planner.planned - ref == pytest.approx(lead, abs=1e-9)  # on the shifted reference by then
        assert planner.cylinder_force_ref - closed_form_no_f(ref, 0.0) == pytest.approx(lead, abs=1e-9)


def test_a_restored_planner_with_the_trim_and_the_drnn_pi_plans_bit_for_bit_as_the_original():
    import json

    from grindfmu.fmu_src.controller.hysteresis import load_model
    from grindfmu.fmu_src.controller.planner_files import SHIPPED as DEFAULT_PLANNER
    planner = ForcePlanner(PlannerParams(), load_model(json.loads(DEFAULT_PLANNER.read_text())))

    def run(k0):
        return [planner.step(30.0 + 10.0 * math.sin(0.01 * k), 0.2, 28.0 + 9.0 * math.sin(0.01 * k - 0.3), 1.2, T)
                for k in range(k0, k0 + 300)]
    run(0)
    saved = json.loads(json.dumps(planner.get_state()))  # plain data
    first = run(300)
    planner.set_state(saved)
    assert run(300) == first
    assert planner.integral != 0.0 and planner.started and planner.shaped_rate != 0.0
