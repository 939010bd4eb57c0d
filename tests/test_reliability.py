"""Bad inputs, misuse of the call sequence and bad parameters never crash the host or emit an unsafe voltage.

Every test runs on both runtimes of the FMUs, the embedded-Python one and the C twins:
one framework decides the statuses, so they behave alike (docs/reliability.md).
"""
import ctypes
import math
from pathlib import Path

import pytest
from fmi_harness import ERROR, OK, WARNING, H, Slave
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grindfmu.build_tools.files import atomic_path, write_text
from grindfmu.fmu_src.controller.interface import CONTROLLER
from grindfmu.fmu_src.plant.interface import PLANT

pytestmark = pytest.mark.integration

CONTROLLER_IN = CONTROLLER.names("input")
PLANT_IN, PLANT_OUT = PLANT.names("input"), PLANT.names("output")


def make(slaves, path, name="test"):
    s = Slave(path, name=name)
    slaves.append(s)
    return s


# ------------------------------------------------------------------ the controller
@pytest.mark.parametrize("name", CONTROLLER_IN)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_controller_input_is_an_error_naming_it_the_voltage_holds_and_the_next_step_continues(
        runtime_fmus, slaves, name, bad):
    c = make(slaves, runtime_fmus["controller"])
    assert c.start(pressure=1.0) == OK
    for k in range(20):
        c.set(force_ref=40.0, pressure=1.0 + 0.01 * k)
        assert c.step(k * H) == OK
    held = c.get("voltage")
    c.set(**{name: bad})
    assert c.step(0.02) == ERROR
    assert c.get("voltage") == held and 0.0 <= held <= 10.0
    assert any(f"input {name} = {bad}" in m and f"voltage held at {held!r} V" in m for m in c.errors())
    c.set(**{name: {"pressure": 1.2, "force": 0.0, "angle": 0.0, "force_ref": 40.0}[name]})
    c.set(force_ref=40.0, pressure=1.2)
    assert c.step(0.021) == OK and math.isfinite(c.get("voltage"))


def test_controller_refusals_and_clamps(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    assert c.step() == ERROR  # before initialization
    assert any("doStep at t = 0.0 refused: exitInitializationMode was not called" in m for m in c.errors())
    assert c.start(pressure=1.0) == OK
    assert c.get("voltage") == pytest.approx(1.0 / 0.6)  # the holding voltage, before the first step
    for h in (0.0, -1e-3, 1.5e-3, 1e-9, math.nan, math.inf):
        assert c.step(h=h) == ERROR
    assert sum("communication step" in m for m in c.errors()) == 6
    assert sum("must be positive and finite" in m for m in c.errors()) == 4
    assert c.set(angle=90.0) == OK and c.step() == ERROR
    assert any("input angle = 90.0 rad is outside [-pi, pi] (degrees given for radians?)" in m for m in c.errors())
    c.set(angle=0.0)
    for k in range(5):  # clamped, with one warning per episode
        c.set(force_ref=-5.0, pressure=9.0)
        assert c.step(k * H) == OK
    warnings = [m for s, m in c.messages if s == WARNING]
    assert len(warnings) == 2
    assert any("force_ref = -5.0 N is negative" in w for w in warnings)
    assert any("pressure = 9.0 bar is outside the valve range [0.0, 6.5] bar" in w for w in warnings)
    clamped = c.get("voltage")
    same = make(slaves, runtime_fmus["controller"], "same")  # exactly what the clamped values give
    same.start(pressure=1.0)
    for k in range(5):
        same.set(force_ref=0.0, pressure=6.5)
        same.step(k * H)
    assert same.get("voltage") == clamped
    # a step of 2 T (with libcosim-style rounding) runs two samples
    one, two = (make(slaves, runtime_fmus["controller"], name) for name in ("one", "two"))
    for s in (one, two):
        s.start(pressure=1.0)
        s.set(force_ref=40.0, pressure=1.0)
    assert one.step(0.0) == OK and one.step(H) == OK
    assert two.step(0.0, 2e-3 * (1 + 1e-12)) == OK
    assert two.get("voltage") == one.get("voltage")


@pytest.mark.parametrize("angle, status", [
    (math.pi, OK), (-math.pi, OK), (math.nextafter(math.pi, 0.0), OK), (3.1, OK), (-3.1, OK),
    (math.nextafter(math.pi, 4.0), ERROR), (math.nextafter(-math.pi, -4.0), ERROR), (3.2, ERROR)])
def test_the_angle_guard_is_exactly_the_closed_interval_from_minus_pi_to_pi(runtime_fmus, slaves, angle, status):
    c = make(slaves, runtime_fmus["controller"])
    c.start(pressure=1.0)
    c.set(force_ref=40.0, pressure=1.0, angle=angle)
    assert c.step() == status
    assert (status == ERROR) == any("outside [-pi, pi]" in m for m in c.errors())


def test_misuse_of_variables_is_an_error_naming_the_variable_and_is_ignored(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    c.start()
    f = c.fmu
    assert c.call("setReal", [c.vr("voltage")], [99.0]) == ERROR          # an output
    assert c.call("setReal", [c.vr("T")], [0.5]) == ERROR                 # a fixed parameter after init
    assert c.call("setString", [c.vr("planner_model")], ["x.json"]) == ERROR
    assert c.call("setInteger", [c.vr("pressure")], [1]) == ERROR         # the wrong type
    assert c.call("setReal", [10_000], [1.0]) == ERROR                    # no such variable
    errors = "\n".join(c.errors())
    for text in ("output voltage (value reference 4) cannot be set", "fixed parameter T (value reference 9) "
                 "cannot be set after initialization", "fixed parameter planner_model",
                 "variable pressure (value reference 1) is a Real, not an Integer",
                 "value reference 10000 is not a variable of GrindingController"):
        assert text in errors
    assert f.getReal([c.vr("voltage")]) == [0.0] and f.getReal([c.vr("T")]) == [0.001]
    assert c.call("getReal", [c.vr("tracker")]) == ERROR
    assert c.call("setReal", [c.vr("kp"), c.vr("voltage")], [3.5, 1.0]) == ERROR  # the good one is still set
    assert f.getReal([c.vr("kp")]) == [3.5]


def test_a_tunable_parameter_takes_effect_at_the_next_step_and_a_bad_one_is_refused_until_fixed(runtime_fmus, slaves):
    a, b = make(slaves, runtime_fmus["controller"], "a"), make(slaves, runtime_fmus["controller"], "b")
    for s in (a, b):
        s.start(pressure=1.0, tracker=1, pid_kp=6.0, pid_ki=60.0, pid_kd=0.0)  # gains that stay below 10 V here
        s.set(force_ref=40.0, pressure=1.0)
        s.step(0.0)
    assert b.set(pid_kp=1.0) == OK
    assert a.step(H) == OK and b.step(H) == OK
    error = a.get("pressure_ref") - 1.0
    assert a.get("voltage") - b.get("voltage") == pytest.approx(5.0 * error, rel=1e-9)  # (6 - 1) V/bar x error
    assert b.set(kp=-1.0) == OK and b.step(2 * H) == ERROR
    assert any("doStep at t = 0.002: parameter kp = -1.0 is below its minimum 0.0" in m for m in b.errors())
    assert b.step(2 * H) == ERROR  # refused until the value is fixed
    assert b.set(kp=6.0) == OK and b.step(2 * H) == OK


@pytest.mark.parametrize("values, match", [
    ({"T": 0.0}, "parameter T = 0.0 is below its minimum 1e-06"),
    ({"lambda": -0.01}, "parameter lambda = -0.01 is below its minimum 1e-06"),
    ({"u_min": 6.0, "u_max": 5.0}, "u_min = 6.0 must be below u_max = 5.0"),
    ({"m0": 0.0}, "parameter m0 = 0.0 is below its minimum 1e-09"),
    ({"tracker": 7}, "parameter tracker = 7 is not one of 0 (psmc), 1 (pid), 2 (pd), 3 (classic_psmc)"),
    ({"F": math.nan}, "parameter F = nan is not finite"),
    ({"planner_model": "missing.json"}, "parameter planner_model = 'missing.json'"),
])
def test_a_bad_controller_parameter_is_an_error_at_initialization_naming_it(runtime_fmus, slaves, capfd, values,
                                                                            match):
    c = make(slaves, runtime_fmus["controller"])
    assert c.start(pressure=1.0, **values) == ERROR
    assert any(m.startswith("initialization failed: ") and match in m for m in c.errors()), c.errors()
    assert match in capfd.readouterr().err  # also visible with logging off
    assert c.get("voltage") == 0.0  # the safe state: the valve vents
    assert c.step() == ERROR and "refused: initialization failed" in c.errors()[-1]


# ------------------------------------------------------------------ the plant
@pytest.mark.parametrize("name", PLANT_IN)
def test_the_plant_refuses_a_non_finite_input_naming_it_and_keeps_its_outputs(runtime_fmus, slaves, name):
    p = make(slaves, runtime_fmus["plant"])
    assert p.start() == OK
    p.set(voltage=3.0)
    assert p.step() == OK
    before = [p.get(n) for n in PLANT_OUT]
    p.set(**{name: math.nan})
    assert p.step(H) == ERROR
    assert [p.get(n) for n in PLANT_OUT] == before
    assert any(f"input {name} = nan is not finite" in m for m in p.errors())


def test_the_plant_takes_any_positive_step_and_refuses_a_bad_parameter_naming_it(runtime_fmus, slaves):
    for h in (1e-5, 3.7e-4, 0.0123, 0.1):
        p = make(slaves, runtime_fmus["plant"], f"h{h}")
        p.start()
        p.set(voltage=3.0)
        assert p.step(0.0, h) == OK
        assert all(math.isfinite(p.get(n)) for n in PLANT_OUT)
    bad = make(slaves, runtime_fmus["plant"], "bad")
    assert bad.start(contact_mode=3, m_l=-1.0) == ERROR
    assert any("parameter m_l = -1.0 is below its minimum 0.0; parameter contact_mode = 3 is not 0" in m
               for m in bad.errors())
    assert bad.step() == ERROR and "refused: initialization failed" in bad.errors()[-1]


def test_a_diverging_plant_step_is_refused_and_leaves_the_whole_state_as_it_was(runtime_fmus, slaves):
    p = make(slaves, runtime_fmus["plant"])
    p.start()
    p.set(surface_offset=0.001)
    assert p.step() == OK
    before = p.fmu.serializeFMUstate(p.fmu.getFMUstate())
    p.set(surface_offset=0.002, disturbance_force=1e12)
    assert p.step(H, 0.05) == ERROR
    assert any("the plant state diverged in a 0.05 s step even with" in m for m in p.errors())
    p.set(surface_offset=0.001, disturbance_force=0.0)
    assert p.fmu.serializeFMUstate(p.fmu.getFMUstate()) == before  # the surface and its rate included


# ------------------------------------------------------------------ both FMUs
@pytest.mark.parametrize("h", [math.inf, math.nan])
def test_a_non_finite_step_is_refused_and_the_instance_stays_usable(runtime_fmus, slaves, h):
    c, p = make(slaves, runtime_fmus["controller"], "c"), make(slaves, runtime_fmus["plant"], "p")
    c.start(pressure=1.0)
    p.start()
    assert c.step(0.0, h) == ERROR and p.step(0.0, h) == ERROR
    assert any("must be positive and finite" in m for m in c.errors() + p.errors())
    assert c.step() == OK and p.step() == OK


def test_a_corrupt_serialized_state_is_refused_and_the_current_state_kept(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    c.start(pressure=1.0)
    for k in range(10):  # the pressure held while the planned one rises: the voltage rises off its floor
        c.set(force_ref=40.0, pressure=1.0)
        assert c.step(k * H) == OK
    blob = bytearray(c.fmu.serializeFMUstate(c.fmu.getFMUstate()))
    flipped = bytes(blob[:100]) + bytes([blob[100] ^ 1]) + bytes(blob[101:])
    corrupted = (bytes(blob[:-1]), bytes(blob[: len(blob) // 2]), flipped, b"x" * len(blob), b"", bytes(blob) + b"!")
    for corrupt in corrupted:
        before = len(c.errors())
        assert c.call("deSerializeFMUstate", corrupt) == ERROR
        assert len(c.errors()) > before
    assert any("fmi2DeSerializeFMUstate: the serialized state is refused" in m and "keeps its current state" in m
               for m in c.errors())
    before = c.get("voltage")
    c.set(force_ref=40.0, pressure=1.0)
    assert c.step(10 * H) == OK and c.get("voltage") != before  # still running from its own state


def test_null_and_foreign_arguments_are_errors_and_never_crash(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    lib = ctypes.CDLL(str(Path(c.unzipdir) / "binaries" / "linux64" / "GrindingController.so"))
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    lib.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    assert lib.fmi2DoStep(None, 0.0, H, 1) == ERROR
    assert lib.fmi2GetReal(None, None, 1, None) == ERROR
    lib.fmi2FreeInstance(None)  # a no-op
    component = c.fmu.component
    assert lib.fmi2GetReal(component, None, 1, None) == ERROR
    assert "fmi2GetReal is not allowed in state instantiated" in c.errors()[-1]
    c.start()
    assert lib.fmi2GetReal(component, None, 1, None) == ERROR
    assert "fmi2GetReal: argument vr is NULL" in c.errors()[-1]
    assert lib.fmi2Instantiate(b"x", 1, b"{not the guid}", b"", ctypes.byref(c.callbacks), 0, 0) is None
    assert "does not match the GUID" in c.messages[-1][1]
    assert lib.fmi2Instantiate(b"x", 1, c.description.guid.encode(), b"", None, 0, 0) is None
    assert lib.fmi2Instantiate(b"x", 0, c.description.guid.encode(), b"", ctypes.byref(c.callbacks), 0, 0) is None  # ME


# ------------------------------------------------------------------ fuzzing the FMUs
INPUT = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0]))
STEP = st.sampled_from([1e-3, 1e-3, 1e-3, 2e-3, 5e-4, 0.0, -1e-3, 1.7e-3, 0.05])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sequence=st.lists(st.tuples(st.lists(INPUT, min_size=9, max_size=9), STEP), min_size=1, max_size=30))
def test_fuzzed_inputs_and_steps_never_crash_and_ok_outputs_stay_in_bounds(runtime_fmus, sequence):
    slaves = {"c": Slave(runtime_fmus["controller"], name="c", logging_on=False),
              "p": Slave(runtime_fmus["plant"], name="p", logging_on=False)}
    try:
        for s in slaves.values():
            assert s.start() == OK
        t = 0.0
        for values, h in sequence:
            for key, spec, chunk in (("c", CONTROLLER, values[:4]), ("p", PLANT, values[4:])):
                s = slaves[key]
                s.set(**dict(zip(spec.names("input"), chunk)))
                status = s.step(t, h)
                assert status in (OK, ERROR)
                if status == OK:
                    for v in spec.variables:
                        if v.causality == "output":
                            value = s.get(v.name)
                            assert math.isfinite(value), (key, v.name, value)
                            assert (v.min is None or value >= v.min) and (v.max is None or value <= v.max)
            t += abs(h)
    finally:
        for s in slaves.values():
            s.free()


# ------------------------------------------------------------------ atomic files
def test_a_failed_write_leaves_neither_a_partial_file_nor_a_temporary(tmp_path):
    target = tmp_path / "result.csv"
    write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["result.csv"]
