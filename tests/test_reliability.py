"""Bad inputs, misuse of the call sequence and bad parameters never crash the host or emit an unsafe voltage."""
import math

import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from build_tools.cosim import Component
from build_tools.files import atomic_path, write_text
from fmu_src.interface import CONTROLLER, PLANT
from fmu_src.slaves.controller import GrindingController
from fmu_src.slaves.plant import PneumaticPlant

OK, DISCARD = 0, 2


# ------------------------------------------------------------------ in-process slaves
def started(cls, **values):
    slave = cls(instance_name="test", resources="/nonexistent")
    for name, value in values.items():
        setattr(slave, name, value)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def vr(spec, name):
    return spec.value_reference(name)


def messages(slave):
    return [(m.status.name, m.msg) for m in slave.log_queue]


def step_controller(c, pressure, force_ref=40.0, t=0.0, h=1e-3):
    c.set_real([vr(CONTROLLER, "force_ref"), vr(CONTROLLER, "pressure")], [force_ref, pressure])
    return c.do_step(t, h)


@pytest.mark.parametrize("name", ["pressure", "force", "angle", "force_ref"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sensor_input_is_refused_naming_it_and_the_voltage_holds(name, bad):
    c = started(GrindingController, pressure=1.0)
    for k in range(20):
        assert step_controller(c, 1.0 + 0.01 * k, t=k * 1e-3)
    held = c.voltage
    c.set_real([vr(CONTROLLER, name)], [bad])
    assert c.do_step(0.02, 1e-3) is False
    assert c.voltage == held and 0.0 <= held <= 10.0
    assert any(s == "error" and f"input {name} = {bad}" in m for s, m in messages(c))
    c.set_real([vr(CONTROLLER, name)], [{"pressure": 1.2, "force": 0.0, "angle": 0.0, "force_ref": 40.0}[name]])
    assert step_controller(c, 1.2, t=0.021)  # usable again without a reset
    assert math.isfinite(c.voltage)


def test_negative_force_ref_and_out_of_range_pressure_are_clamped_with_one_warning():
    c = started(GrindingController, pressure=1.0)
    for k in range(5):
        assert step_controller(c, 9.0, force_ref=-5.0, t=k * 1e-3)
    warnings = [m for s, m in messages(c) if s == "warning"]
    assert len(warnings) == 2  # once per episode, not once per step
    assert any("force_ref = -5.0 N is negative" in w for w in warnings)
    assert any("pressure = 9.0 bar is outside the valve range" in w for w in warnings)
    ref = started(GrindingController, pressure=1.0)
    for k in range(5):
        step_controller(ref, 6.5, force_ref=0.0, t=k * 1e-3)
    assert c.voltage == ref.voltage  # exactly what the clamped values give


def test_an_angle_beyond_pi_is_refused_as_a_likely_unit_mistake():
    c = started(GrindingController, pressure=1.0)
    c.set_real([vr(CONTROLLER, "angle")], [90.0])
    assert step_controller(c, 1.0) is False
    assert any("angle = 90.0 rad is outside [-pi, pi]" in m for _, m in messages(c))


@pytest.mark.parametrize("values, match", [
    ({"T": 0.0}, "parameter T = 0.0 is below its minimum"),
    ({"lambda": -0.01}, "parameter lambda = -0.01 is below its minimum"),
    ({"kp": -1.0}, "parameter kp = -1.0 is below its minimum"),
    ({"u_min": 6.0, "u_max": 5.0}, "u_min = 6.0 must be below u_max = 5.0"),
    ({"m0": 0.0}, "parameter m0 = 0.0 is below its minimum"),
    ({"tracker": 7}, "parameter tracker = 7 is not one of"),
    ({"F": math.nan}, "parameter F = nan is not finite"),
])
def test_nonsense_controller_parameters_are_rejected_at_initialization_naming_them(values, match):
    c = started(GrindingController, **values)
    assert any(s == "error" and match in m for s, m in messages(c)), messages(c)
    assert c.voltage == 0.0  # the safe state: u_min, the valve vents
    assert c.do_step(0.0, 1e-3) is False


@pytest.mark.parametrize("values, match", [
    ({"m_l": -1.0}, "parameter m_l = -1.0 is below its minimum"),
    ({"internal_step": 0.0}, "parameter internal_step = 0.0 is below its minimum"),
    ({"contact_mode": 3}, "contact_mode = 3"),
])
def test_nonsense_plant_parameters_are_rejected_at_initialization_naming_them(values, match):
    p = started(PneumaticPlant, **values)
    assert any(s == "error" and match in m for s, m in messages(p)), messages(p)
    assert p.do_step(0.0, 1e-3) is False


@pytest.mark.parametrize("h", [0.0, -1e-3, 1.5e-3, 1e-9])
def test_controller_refuses_step_sizes_that_are_not_positive_multiples_of_T(h):
    c = started(GrindingController, pressure=1.0)
    assert step_controller(c, 1.0, h=h) is False
    assert any("communication step" in m for _, m in messages(c))


def test_controller_runs_n_samples_for_a_step_of_n_periods():
    one, two = started(GrindingController, pressure=1.0), started(GrindingController, pressure=1.0)
    step_controller(one, 1.0, t=0.0)
    step_controller(one, 1.0, t=1e-3)
    assert step_controller(two, 1.0, h=2e-3 * (1 + 1e-12))  # libcosim-style rounding is accepted
    assert two.voltage == one.voltage


@pytest.mark.parametrize("h", [1e-5, 3.7e-4, 0.0123, 0.1])
def test_plant_takes_any_positive_step(h):
    p = started(PneumaticPlant)
    p.set_real([vr(PLANT, "voltage")], [3.0])
    assert p.do_step(0.0, h)
    assert all(math.isfinite(x) for x in p.get_real([vr(PLANT, n) for n in PLANT.names("output")]))


@pytest.mark.parametrize("name", PLANT.names("input"))
def test_plant_refuses_non_finite_inputs_and_keeps_its_outputs(name):
    p = started(PneumaticPlant)
    p.do_step(0.0, 1e-3)
    before = p.get_real([vr(PLANT, n) for n in PLANT.names("output")])
    p.set_real([vr(PLANT, name)], [math.nan])
    assert p.do_step(1e-3, 1e-3) is False
    assert p.get_real([vr(PLANT, n) for n in PLANT.names("output")]) == before
    assert any(f"input {name} = nan" in m for _, m in messages(p))


def test_misuse_of_the_call_sequence_is_logged_and_ignored():
    c = GrindingController(instance_name="test", resources="/nonexistent")
    assert c.do_step(0.0, 1e-3) is False  # before initialization
    assert any("exitInitializationMode was not called" in m for _, m in messages(c))
    c.enter_initialization_mode()
    c.exit_initialization_mode()
    c.set_real([vr(CONTROLLER, "voltage")], [99.0])          # an output
    c.set_real([vr(CONTROLLER, "T")], [0.5])                 # a fixed parameter after initialization
    c.set_integer([vr(CONTROLLER, "pressure")], [1])         # the wrong type
    c.set_real([10_000], [1.0])                              # no such variable
    assert c.get_real([vr(CONTROLLER, "voltage")]) == [0.0] and c.T == 0.001
    assert math.isnan(c.get_real([vr(CONTROLLER, "tracker")])[0])
    text = " | ".join(m for _, m in messages(c))
    for expected in ("output voltage cannot be set", "fixed parameter T cannot be set after initialization",
                     "is not a settable Integer variable", "value reference 10000"):
        assert expected in text


def test_a_tunable_parameter_changed_during_the_run_takes_effect_at_the_next_step():
    a, b = started(GrindingController, pressure=1.0, tracker=1), started(GrindingController, pressure=1.0, tracker=1)
    step_controller(a, 1.0)
    step_controller(b, 1.0)
    b.set_real([vr(CONTROLLER, "pid_kp")], [1.0])
    step_controller(a, 1.0, t=1e-3)
    step_controller(b, 1.0, t=1e-3)
    error = a.pressure_ref - 1.0
    assert a.voltage - b.voltage == pytest.approx(5.0 * error, rel=1e-9)  # (6 - 1) V/bar times the error


def test_a_corrupt_serialized_state_is_refused_and_the_state_kept():
    c = started(GrindingController, pressure=1.0)
    step_controller(c, 1.0)
    before = c._get_fmu_state()
    c._set_fmu_state(GrindingController._fmu_state_from_bytes(b"{garbage"))
    assert c._get_fmu_state() == before
    assert any("setFMUstate: the state cannot be restored" in m for _, m in messages(c))


# --------------------------------------------------------------- atomic files
def test_a_failed_write_leaves_neither_a_partial_file_nor_a_temporary(tmp_path):
    target = tmp_path / "result.csv"
    write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["result.csv"]


# ------------------------------------------------------------ fuzzing the FMUs
INPUT = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0]))
STEP = st.sampled_from([1e-3, 1e-3, 1e-3, 2e-3, 5e-4, 0.0, -1e-3, 1.7e-3, 0.05])


@pytest.mark.integration
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sequence=st.lists(st.tuples(st.lists(INPUT, min_size=9, max_size=9), STEP), min_size=1, max_size=30))
def test_fuzzed_inputs_and_steps_never_crash_and_ok_outputs_stay_in_bounds(fmus, sequence):
    comps = {"c": Component("c", fmus["GrindingController"]), "p": Component("p", fmus["PneumaticPlant"])}
    try:
        for comp in comps.values():
            comp.slave.setupExperiment(startTime=0.0)
            comp.slave.enterInitializationMode()
            comp.slave.exitInitializationMode()
        bounds = {(k, v.name): (v.min, v.max) for k, spec in (("c", CONTROLLER), ("p", PLANT))
                  for v in spec.variables if v.causality == "output"}
        t = 0.0
        for values, h in sequence:
            for key, spec, chunk in (("c", CONTROLLER, values[:4]), ("p", PLANT, values[4:])):
                comp = comps[key]
                comp.slave.setReal([comp.vr(n) for n in spec.names("input")], chunk)
                try:
                    comp.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                    status = OK
                except FMICallException as exc:
                    status = exc.status
                assert status in (OK, DISCARD)
                if status == OK:
                    outs = dict(zip(spec.names("output"), comp.slave.getReal(comp.output_vrs)))
                    for name, value in outs.items():
                        assert math.isfinite(value), (key, name, value)
                        lo, hi = bounds[(key, name)]
                        assert (lo is None or value >= lo) and (hi is None or value <= hi), (name, value)
            t += abs(h)
    finally:
        for comp in comps.values():
            comp.free()


def test_a_bad_tunable_value_refuses_every_step_until_it_is_fixed():
    c = started(GrindingController, pressure=1.0)
    assert step_controller(c, 1.0)
    c.set_real([vr(CONTROLLER, "kp")], [-1.0])
    assert step_controller(c, 1.0, t=1e-3) is False
    assert step_controller(c, 1.0, t=1e-3) is False
    assert any("parameter kp = -1.0 is below its minimum" in m for _, m in messages(c))
    c.set_real([vr(CONTROLLER, "kp")], [4.0])
    assert step_controller(c, 1.0, t=1e-3)
    assert c.model.tracker.params.kp == 4.0


@pytest.mark.parametrize("h", [math.inf, math.nan])
def test_a_non_finite_step_is_refused_and_the_instance_stays_usable(h):
    c, p = started(GrindingController, pressure=1.0), started(PneumaticPlant)
    assert step_controller(c, 1.0, h=h) is False and p.do_step(0.0, h) is False
    assert any("must be positive and finite" in m for _, m in messages(c))
    assert step_controller(c, 1.0) and p.do_step(0.0, 1e-3)


def test_a_diverging_plant_step_leaves_the_whole_state_as_it_was():
    p = started(PneumaticPlant)
    p.set_real([vr(PLANT, "surface_offset")], [0.001])
    assert p.do_step(0.0, 1e-3)
    before = p._get_fmu_state()
    p.set_real([vr(PLANT, "surface_offset"), vr(PLANT, "disturbance_force")], [0.002, 1e12])
    assert p.do_step(1e-3, 1e-3) is False
    after = p._get_fmu_state()
    assert after["model"] == before["model"]  # surface and its rate included
