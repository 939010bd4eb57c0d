"""The planner's angle: the closed-form force balance in both twins, case 5 (tilt) and its ablation."""
import math

import pytest
from fmi_harness import OK, Slave

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.experiments.cases import TILT_MAX_RATE, TILT_WAYPOINTS, get_case, tilt_segments
from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
from grindfmu.fmu_src.controller.planner import ForcePlanner, PlannerParams

MG = (1.5 + 2.0) * 9.81  #: the default tool's weight [N]
F_HAT = 1.5  #: a friction estimate, so that its term is seen [N]
#: angles across the guard's closed interval, its ends and the doubles just inside them [rad]
ANGLES = [0.0, 0.4, -1.0, math.pi / 2, 2.5, -2.9, math.pi, -math.pi,
          math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0)]
#: the planner with its direction and lead terms silenced: the force balance alone
BALANCE = {"guide_friction": 0.0, "friction_estimate": F_HAT}


def closed_form(force_ref, angle, compensation=True):
    """SYSTEM.md section 4: F_p,ref = F_ref - m g cos(angle) + f_hat (cos = 1 without compensation)."""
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
            planner.step(f, a, f, 1e-3)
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
    on = run_case("tilt", "psmc", settings).metrics["max_abs_force_error_N"]
    off = run_case("tilt", "psmc", settings, controller_values={"angle_compensation": False}).metrics
    assert on <= 1.5
    assert off["max_abs_force_error_N"] >= 3.0 * on and off["max_abs_force_error_N"] >= 6.0


@pytest.mark.parametrize("seed", [1, 3])
def test_the_angle_compensation_lowers_the_tilt_error_on_plant_variants_it_was_not_tuned_on(seed):
    settings = SimulationSettings(engine="python")
    plant = plant_variant(seed, spread=0.2, properties=("valve_omega", "tau_fill", "tau_exh", "seal_friction",
                                                        "tool_mass"))
    on = run_case("tilt", "psmc", settings, plant_values=plant).metrics["max_abs_force_error_N"]
    off = run_case("tilt", "psmc", settings, plant_values=plant,
                   controller_values={"angle_compensation": False}).metrics["max_abs_force_error_N"]
    assert on <= 4.5 and off >= 1.5 * on


# --------------------------------------------------------------------------- the planner's other terms
T = 1e-3


def test_the_force_trim_is_a_pi_on_the_twice_low_passed_force_with_a_fading_integral():
    # planner.py's discrete equations, written out: two low-pass stages, weight 1/(1 + (e/b)^2)^2, tanh-saturated P
    P = PlannerParams(force_trim_gain=25.0, force_trim_kp=0.4, force_trim_band=5.0, force_filter_time=0.002,
                      trim_limit=0.3, guide_friction=0.0, lead_time=0.0)
    planner = ForcePlanner(P)
    forces = [38.0, 37.0, 39.5, 41.0] + [36.0] * 400
    c = T / (P.force_filter_time + T)
    f1 = f2 = forces[0]
    integral = 0.0
    for k, force in enumerate(forces):
        planner.step(40.0, 0.3, force, T)
        f1 += c * (force - f1)
        f2 += c * (f1 - f2)
        e = 40.0 - f2
        x = e / P.force_trim_band
        integral = min(max(integral + T * P.force_trim_gain * e / (1.0 + x * x) ** 2, -P.trim_limit), P.trim_limit)
        trim = integral + P.force_trim_kp * P.force_trim_band * math.tanh(x)
        assert planner.trim == pytest.approx(trim, rel=1e-12, abs=1e-15), k
        assert planner.cylinder_force_ref == pytest.approx(closed_form_no_f(40.0, 0.3) + trim, rel=1e-12)
    assert planner.integral == P.trim_limit  # the bound was reached


def closed_form_no_f(force_ref, angle):
    return force_ref - MG * math.cos(angle)


@pytest.mark.parametrize("force, direction", [(0.0, 1.0), (40.0, 0.0), (40.5, -0.6875), (45.0, -1.0)])
def test_the_guide_friction_starts_in_the_direction_the_reference_asks_of_the_measured_force(force, direction):
    # x0 = clamp((F_ref - F)/r, -1, 1) with r = 1 N, d = x (3 - x^2)/2: at 0.5 N above, d = -0.6875
    planner = ForcePlanner(PlannerParams(friction_band=1.0, guide_friction=2.0))
    planner.step(40.0, 0.0, force, T)
    assert planner.cylinder_force_ref == closed_form_no_f(40.0, 0.0) + 2.0 * direction


def test_the_guide_friction_turns_over_smoothly_while_the_reference_reverses_by_twice_the_band():
    planner = ForcePlanner(PlannerParams(friction_band=1.0, guide_friction=1.0, lead_time=0.0))
    planner.step(40.0, 0.0, 40.0, T)
    got = []
    for ref in (41.0, 42.0, 41.5, 41.0, 40.5, 40.0, 39.0):  # up by 2 N, then down by 3 N
        planner.step(ref, 0.0, 40.0, T)
        got.append(planner.cylinder_force_ref - closed_form_no_f(ref, 0.0))
    x = [1.0, 1.0, 0.5, 0.0, -0.5, -1.0, -1.0]
    assert got == pytest.approx([v * (1.5 - 0.5 * v * v) for v in x], abs=1e-12)


def test_the_lead_is_the_reference_rate_times_lead_time_bounded_by_lead_limit():
    planner = ForcePlanner(PlannerParams(guide_friction=0.0, lead_time=0.02, lead_limit=5.0))
    planner.step(40.0, 0.0, 40.0, T)
    for ref, lead in ((40.1, 2.0), (40.2, 2.0), (45.0, 5.0), (40.0, -5.0), (40.0, 0.0)):
        planner.step(ref, 0.0, 40.0, T)
        assert planner.cylinder_force_ref - closed_form_no_f(ref, 0.0) == pytest.approx(lead, abs=1e-9)


def test_a_restored_planner_with_the_trim_and_the_drnn_pi_plans_bit_for_bit_as_the_original():
    import json

    from grindfmu.fmu_src.controller.hysteresis import load_model
    from grindfmu.fmu_src.controller.planner_files import SHIPPED as DEFAULT_PLANNER
    planner = ForcePlanner(PlannerParams(force_trim_gain=25.0, force_trim_kp=0.4),
                           load_model(json.loads(DEFAULT_PLANNER.read_text())))

    def run(k0):
        return [planner.step(30.0 + 10.0 * math.sin(0.01 * k), 0.2, 28.0 + 9.0 * math.sin(0.01 * k - 0.3), T)
                for k in range(k0, k0 + 300)]
    run(0)
    saved = json.loads(json.dumps(planner.get_state()))  # plain data
    first = run(300)
    planner.set_state(saved)
    assert run(300) == first
    assert planner.integral != 0.0 and planner.started
