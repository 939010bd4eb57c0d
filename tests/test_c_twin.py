"""The C-source twins of the FMUs: equal to the Python FMUs at every step, valid, total, native, rebuildable."""
import ctypes
import json
import math
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from lxml import etree

from build_tools.c_export import build_all_c, build_c_fmu, gcc_command, pack_fmu, shipped_planner
from build_tools.cases import CASES, get_case
from build_tools.cli import main
from build_tools.cosim import Component, cosimulate
from build_tools.export import build_fmu
from fmu_src.controller import GrindingControllerModel
from fmu_src.hysteresis import PIModel, RBFPIModel
from fmu_src.interface import SPECS
from fmu_src.planner import PlannerParams
from fmu_src.trackers import TrackerParams
from loop_helpers import drnn_planner, state_round_trip
from modeldescription import fmu_problems

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
MASTER_C = ROOT / "examples" / "c_master" / "master.c"
H = 1e-3
OK, ERROR = 0, 3
#: agreement demanded of the C twin: |dV| <= 1e-9 V; plant outputs within 1e-9 relative,
#: plus an absolute floor of 1e-12 (bar, N or m) for values near zero
VOLTAGE_TOLERANCE = 1e-9
RELATIVE_TOLERANCE, ABSOLUTE_FLOOR = 1e-9, 1e-12
CONTROLLER_IN = ("force_ref", "pressure", "angle", "force")
CONTROLLER_OUT = ("voltage", "pressure_ref", "cylinder_force_ref")
PLANT_IN = ("voltage", "angle", "surface_offset", "disturbance_force", "valve_disturbance")
PLANT_OUT = ("pressure", "force", "position", "cylinder_force")


PLANNER = {"planner_model": "planner.json"}
#: the dRNN-PI every controller FMU ships (build_tools/data), selected at run time in both twins
SHIPPED_MODEL, SHIPPED_NAME = shipped_planner("GrindingController")
PLANNERS = ["static", "drnn"] + (["shipped"] if SHIPPED_MODEL is not None else [])


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory):
    """Both default C FMUs: model name -> path."""
    return build_all_c(tmp_path_factory.mktemp("c_fmus"))


@pytest.fixture(scope="module")
def c_loop(c_fmus):
    return {"controller": c_fmus["GrindingController"], "plant": c_fmus["PneumaticPlant"]}


@pytest.fixture(scope="module")
def drnn_controllers(tmp_path_factory):
    """The dRNN-PI controller as a Python FMU and as a C FMU, both planning with it by default."""
    model = drnn_planner()
    py = build_fmu("GrindingController", tmp_path_factory.mktemp("py_drnn"), start_values=PLANNER,
                   resources={"planner.json": json.dumps(model.to_dict()).encode()})
    c = build_c_fmu("GrindingController", tmp_path_factory.mktemp("c_drnn"), start_values=PLANNER,
                    planner=model.to_dict())
    return {"python": py, "c": c}


#: the Python dRNN controller runs in its own process: loading a second Python controller FMU here
#: would add its modules to this process (tests/test_fmus.py counts them)
PYTHON_LOOP = r"""
import json, sys
from build_tools.cases import CASES
from build_tools.cosim import cosimulate
fmus = {"controller": sys.argv[1], "plant": sys.argv[2]}
json.dump({name: cosimulate(fmus, case.signals, case.stop_time) for name, case in CASES.items()}, sys.stdout)
"""


@pytest.fixture(scope="module")
def python_runs(loop_fmus, drnn_controllers):
    """Python controller + Python plant under the fmpy master: (planner, case) -> series."""
    drnn = subprocess.run([sys.executable, "-c", PYTHON_LOOP, str(drnn_controllers["python"]),
                           str(loop_fmus["plant"])], capture_output=True, text=True, cwd=ROOT)
    assert drnn.returncode == 0, drnn.stderr[-2000:]
    runs = {("drnn", name): run for name, run in json.loads(drnn.stdout).items()}
    for name, case in CASES.items():
        runs["static", name] = cosimulate(loop_fmus, case.signals, case.stop_time)
        if SHIPPED_MODEL is not None:
            runs["shipped", name] = cosimulate(loop_fmus, case.signals, case.stop_time,
                                               start_values={"controller": {"planner_model": SHIPPED_NAME}})
    return runs


# ------------------------------------------------------------------ replay helpers
def replay_controller(path, run, start_values=None):
    """The C controller alone, fed the inputs the Python controller got at every step of ``run``."""
    comp = Component("controller", path)
    try:
        s = comp.slave
        in_vrs, out_vrs = [comp.vr(n) for n in CONTROLLER_IN], [comp.vr(n) for n in CONTROLLER_OUT]
        rows = [list(r) for r in zip(*(run[n] for n in CONTROLLER_IN))]
        s.setupExperiment(startTime=0.0)
        comp.set(start_values or {})
        s.enterInitializationMode()
        s.setReal(in_vrs, rows[0])
        s.exitInitializationMode()
        out = {n: [] for n in CONTROLLER_OUT}
        for k, row in enumerate(rows):
            s.setReal(in_vrs, row)
            s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            for n, value in zip(CONTROLLER_OUT, s.getReal(out_vrs)):
                out[n].append(value)
        return out
    finally:
        comp.free()


def replay_plant(path, run):
    """The C plant alone, fed the voltage and experiment inputs of every step of ``run``.

    Returns its outputs after initialization and after each step, aligned with the rows of ``run``.
    """
    comp = Component("plant", path)
    try:
        s = comp.slave
        in_vrs, out_vrs = [comp.vr(n) for n in PLANT_IN], [comp.vr(n) for n in PLANT_OUT]
        rows = [list(r) for r in zip(*(run[n] for n in PLANT_IN))]
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal(in_vrs, [0.0] + rows[0][1:])  # the master's voltage before the controller's first output
        s.exitInitializationMode()
        out = {n: [v] for n, v in zip(PLANT_OUT, s.getReal(out_vrs))}
        for k, row in enumerate(rows[:-1]):
            s.setReal(in_vrs, row)
            s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            for n, value in zip(PLANT_OUT, s.getReal(out_vrs)):
                out[n].append(value)
        return out
    finally:
        comp.free()


def relative_error(a, b):
    """Largest |a - b| / (|b| + floor / tolerance) over two series (<= 1e-9 passes the twin)."""
    return max(abs(x - y) / (abs(y) + ABSOLUTE_FLOOR / RELATIVE_TOLERANCE) for x, y in zip(a, b))


# ------------------------------------------------------------------ equivalence
@pytest.mark.parametrize("planner", PLANNERS)
def test_c_controller_voltage_matches_the_python_controller_at_every_step_of_the_four_cases(
        planner, c_fmus, drnn_controllers, python_runs):
    path = drnn_controllers["c"] if planner == "drnn" else c_fmus["GrindingController"]
    start_values = {"planner_model": SHIPPED_NAME} if planner == "shipped" else None
    for name in CASES:
        run = python_runs[planner, name]
        got = replay_controller(path, run, start_values)
        assert len(got["voltage"]) == len(run["voltage"])
        worst = max(abs(a - b) for a, b in zip(got["voltage"], run["voltage"]))
        assert worst <= VOLTAGE_TOLERANCE, (planner, name, worst)
        for n in ("pressure_ref", "cylinder_force_ref"):
            assert relative_error(got[n], run[n]) <= RELATIVE_TOLERANCE, (planner, name, n)
    # the dRNN planner was live: it plans differently from the static line
    if planner != "static":
        static = python_runs["static", "multisine"]["pressure_ref"]
        assert max(abs(a - b) for a, b in zip(run["pressure_ref"], static)) > 1e-3


@pytest.mark.parametrize("planner", ["static", "drnn"])
def test_c_plant_outputs_match_the_python_plant_at_every_step_of_the_four_cases(planner, c_fmus, python_runs):
    for name in CASES:
        run = python_runs[planner, name]
        got = replay_plant(c_fmus["PneumaticPlant"], run)
        for n in PLANT_OUT:
            assert len(got[n]) == len(run[n])
            assert relative_error(got[n], run[n]) <= RELATIVE_TOLERANCE, (planner, name, n)


def test_the_all_c_closed_loop_reproduces_the_python_closed_loop_under_the_same_master(c_loop, python_runs):
    for name, case in CASES.items():
        c_run = cosimulate(c_loop, case.signals, case.stop_time)
        py_run = python_runs["static", name]
        assert max(abs(a - b) for a, b in zip(c_run["voltage"], py_run["voltage"])) <= VOLTAGE_TOLERANCE
        for n in PLANT_OUT:
            assert relative_error(c_run[n], py_run[n]) <= RELATIVE_TOLERANCE, (name, n)


@pytest.mark.parametrize("tracker", ["psmc", "pid", "pd", "classic_psmc"])
def test_the_c_loop_equals_the_python_loop_with_trim_sensor_noise_and_a_plant_variant(tracker, c_loop, loop_fmus):
    from build_tools.plant_variants import plant_variant
    from fmu_src.trackers import tracker_index
    controller = {"tracker": tracker_index(tracker), "force_trim_kp": 0.5, "force_trim_gain": 20.0,
                  "planner_model": SHIPPED_NAME or ""}
    plant = {"sensor_noise": 1, "noise_seed": 7, **plant_variant(3, spread=0.2)}
    case = get_case("disturbance" if tracker in ("pid", "classic_psmc") else "chirp")
    start = {"controller": controller, "plant": plant}
    c_run = cosimulate(c_loop, case.signals, 1.6, start_values=start)
    py_run = cosimulate(loop_fmus, case.signals, 1.6, start_values=start)
    assert c_run == py_run  # every column, bit for bit
    quiet = cosimulate(c_loop, case.signals, 0.2, start_values={"controller": controller})
    assert quiet["pressure"] != c_run["pressure"][:len(quiet["pressure"])]  # the noise was on


@pytest.mark.parametrize("model", [
    PIModel(w0=1.0 / 35.0, weights=[0.002, -0.001, 0.0005], thresholds=[0.0, 4.0, 12.0], bias=60.0 / 35.0),
    RBFPIModel(w0=1.0 / 35.0, thresholds=[3.0, 9.0], centers=[-100.0, 0.0, 100.0], width=80.0,
               W=[[0.001, -0.002, 0.0005], [0.0, 0.001, -0.001]], c=[0.002, 0.001], bias=60.0 / 35.0,
               sample_period=1e-3),
], ids=["pi", "rbf-pi"])
def test_baked_pi_and_rbf_pi_planners_plan_as_the_python_models(model, tmp_path, python_runs):
    path = build_c_fmu("GrindingController", tmp_path, start_values=PLANNER, planner=model.to_dict())
    run = {n: v[:3000] for n, v in python_runs["static", "multisine"].items()}
    got = replay_controller(path, run)
    reference = GrindingControllerModel(inverse=type(model).from_dict(model.to_dict()))
    expected = [reference.step(*u) for u in zip(*(run[n] for n in CONTROLLER_IN))]
    assert got["voltage"] == expected


# ------------------------------------------------------------------ the model description
@pytest.mark.parametrize("model", ["GrindingController", "PneumaticPlant"])
def test_fmpy_validate_and_grindfmu_validate_pass_for_the_c_fmus(model, c_fmus, drnn_controllers, capsys):
    paths = [c_fmus[model]] + ([drnn_controllers["c"]] if model == "GrindingController" else [])
    for path in paths:
        result = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(path)],
                                capture_output=True, text=True)
        assert result.returncode == 0 and "No problems found" in result.stdout, result.stdout + result.stderr
        assert fmu_problems(path, spec=SPECS[model]) == []
    assert main(["validate", *map(str, paths)]) == 0
    assert "no problems found" in capsys.readouterr().out


@pytest.mark.parametrize("model", ["GrindingController", "PneumaticPlant"])
def test_the_model_description_comes_from_the_same_spec_as_the_python_fmu(model, c_fmus, fmus):
    c_md, py_md = read_model_description(str(c_fmus[model])), read_model_description(str(fmus[model]))
    as_tuples = lambda md: [(v.name, v.valueReference, v.causality, v.variability, v.type, v.unit, v.start)
                            for v in md.modelVariables]
    assert as_tuples(c_md) == as_tuples(py_md)
    assert [(v.name, i) for i, v in enumerate(SPECS[model].variables)] == [
        (v.name, v.valueReference) for v in c_md.modelVariables]
    with zipfile.ZipFile(c_fmus[model]) as z:
        names = set(z.namelist())
        root = etree.fromstring(z.read("modelDescription.xml"))
        config = z.read("sources/config.h").decode()
    cs = root.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    assert cs.get("canGetAndSetFMUstate") == cs.get("canSerializeFMUstate") == "true"
    sources = [f.get("name") for f in cs.findall("SourceFiles/File")]
    assert sources and all(f"sources/{s}" in names for s in sources)
    assert f"binaries/linux64/{model}.so" in names and "sources/README.txt" in names
    # the value references in C are generated from the spec, not written by hand
    for vr, v in enumerate(SPECS[model].variables):
        assert f"#define VR_{v.name} {vr}u" in config
    assert f'#define MODEL_GUID "{root.get("guid")}"' in config


def test_grindfmu_build_runtime_c_writes_the_same_bytes_as_build_c_fmu(c_fmus, tmp_path, capsys):
    assert main(["build", "--runtime", "c", "--out", str(tmp_path)]) == 0
    assert "validation problems" not in capsys.readouterr().out
    for model, path in c_fmus.items():
        assert (tmp_path / f"{model}.fmu").read_bytes() == Path(path).read_bytes()


# ------------------------------------------------------------------ FMU state
@pytest.mark.parametrize("serialized", [False, True])
def test_fmu_state_round_trip_is_bit_identical(c_loop, drnn_controllers, serialized):
    for loop_fmus, case in ((c_loop, get_case("disturbance")),
                            ({"controller": drnn_controllers["c"], "plant": c_loop["plant"]}, get_case("multisine"))):
        _, first, second = state_round_trip(loop_fmus, case, 1.6, serialized=serialized)
        assert first == second
        assert max(first["force"]) - min(first["force"]) > 5.0  # the window was eventful


class Slave:
    """One C FMU instance with every log message captured, statuses returned rather than raised."""

    def __init__(self, fmu_path, *, unzipdir=None, name="test", logging_on=True):
        self.md = read_model_description(str(fmu_path))
        self.spec = SPECS[self.md.modelName]
        self.own_dir = unzipdir is None
        self.unzipdir = extract(str(fmu_path)) if unzipdir is None else unzipdir
        self.messages = []

        def log(component, instance, status, category, message):
            self.messages.append((status, message.decode().replace("%%", "%")))
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)

    def vr(self, name):
        return self.spec.value_reference(name)

    def call(self, method, *args):
        """The status of an FMI call (fmpy raises on error; the value if it returns one)."""
        try:
            result = getattr(self.fmu, method)(*args)
        except FMICallException as exc:
            return exc.status
        return OK if result is None else result

    def start(self, **values):
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in values.items():
            setter = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                      "Boolean": "setBoolean", "String": "setString"}[self.spec.variable(name).type]
            getattr(self.fmu, setter)([self.vr(name)], [value])
        self.fmu.enterInitializationMode()
        return self.call("exitInitializationMode")

    def set(self, **values):
        return self.call("setReal", [self.vr(n) for n in values], list(values.values()))

    def get(self, name):
        return self.fmu.getReal([self.vr(name)])[0]

    def step(self, t=0.0, h=H):
        return self.call("doStep", t, h)

    def errors(self):
        return [m for s, m in self.messages if s == ERROR]

    def free(self):
        self.fmu.freeInstance()
        if self.own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


@pytest.fixture
def slaves():
    made = []
    yield made
    for s in made:
        s.free()


def test_a_corrupt_serialized_state_is_refused_and_the_current_state_kept(c_fmus, slaves):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
    c.start(pressure=1.0)
    for k in range(10):
        c.set(force_ref=40.0, pressure=1.0 + 0.01 * k)
        assert c.step(k * H) == OK
    blob = bytearray(c.fmu.serializeFMUstate(c.fmu.getFMUstate()))
    for corrupt in (bytes(blob[:-1]), bytes(blob[:100]) + bytes([blob[100] ^ 1]) + bytes(blob[101:]), b"x" * len(blob)):
        assert c.call("deSerializeFMUstate", corrupt) == ERROR
    assert any("fmi2DeSerializeFMUstate: the serialized state is refused" in m and "keeps its current state" in m
               for m in c.errors())
    before = c.get("voltage")
    c.set(force_ref=40.0, pressure=1.1)
    assert c.step(10 * H) == OK and c.get("voltage") != before  # still running from its own state


# ------------------------------------------------------------------ discipline
def test_controllers_with_different_parameters_share_one_library_and_keep_their_own_state(c_fmus, slaves):
    unzipdir = extract(str(c_fmus["GrindingController"]))
    setups = {"a": ({}, TrackerParams(), PlannerParams()),                                  # PSMC
              "b": ({"kp": 5.0, "tracker": 1}, TrackerParams(kp=5.0, tracker=1), PlannerParams()),  # PID
              "c": ({"tracker": 2, "force_trim_gain": 5.0}, TrackerParams(tracker=2),           # PD, trim
                    PlannerParams(force_trim_gain=5.0))}
    try:
        made = {name: Slave(c_fmus["GrindingController"], unzipdir=unzipdir, name=name) for name in setups}
        slaves.extend(made.values())
        assert len({s.fmu.dll._handle for s in made.values()}) == 1  # one dlopen: global state would be shared
        for name, s in made.items():
            assert s.start(pressure=0.733, **setups[name][0]) == OK
        inputs = list(zip(*(cosim_inputs(get_case("step"))[n] for n in CONTROLLER_IN)))[:400]
        volts = {name: [] for name in setups}
        for k, u in enumerate(inputs):
            for name, s in made.items():  # interleaved, sample by sample
                s.set(**dict(zip(CONTROLLER_IN, u)))
                assert s.step(k * H) == OK
                volts[name].append(s.get("voltage"))
    finally:
        for s in slaves:
            s.free()
        slaves.clear()
        shutil.rmtree(unzipdir, ignore_errors=True)
    for name, (_, tracker, planner) in setups.items():
        model = GrindingControllerModel(tracker, planner)
        assert volts[name] == [model.step(*u) for u in inputs], name
    assert max(abs(x - y) for x, y in zip(volts["a"], volts["b"])) > 0.1


_CLOSED_LOOP_CACHE = {}


def cosim_inputs(case):
    """The plain-Python closed loop's series of a case (bit-identical to the FMU loop), cached."""
    from fmu_src.closed_loop import run_closed_loop
    if case.name not in _CLOSED_LOOP_CACHE:
        _CLOSED_LOOP_CACHE[case.name] = run_closed_loop(case.signals, 0.5)
    return _CLOSED_LOOP_CACHE[case.name]


@pytest.mark.parametrize("model", ["GrindingController", "PneumaticPlant"])
def test_the_binaries_have_no_writable_globals_and_do_not_link_libpython(model, c_fmus, tmp_path):
    with zipfile.ZipFile(c_fmus[model]) as z:
        binary = tmp_path / f"{model}.so"
        binary.write_bytes(z.read(f"binaries/linux64/{model}.so"))
    assert "libpython" not in subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    table = subprocess.run(["nm", "-f", "sysv", str(binary)], capture_output=True, text=True).stdout
    writable = {line.split("|")[0].strip() for line in table.splitlines()
                if line.count("|") >= 6 and line.split("|")[-1].strip() in (".data", ".bss")}
    assert writable <= {"completed.0", "__dso_handle", "__TMC_END__"}, writable  # the C runtime's own
    exported = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True).stdout
    functions = [line.split()[-1] for line in exported.splitlines() if " T " in line]
    assert len(functions) == 34 and all(f.startswith("fmi2") for f in functions)  # the FMI functions only


# ------------------------------------------------------------------ bad inputs and misuse
@pytest.mark.parametrize("name", CONTROLLER_IN)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_controller_input_is_an_error_naming_it_the_voltage_holds_and_the_next_step_continues(
        c_fmus, slaves, name, bad):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
    assert c.start(pressure=1.0) == OK
    for k in range(20):
        c.set(force_ref=40.0, pressure=1.0 + 0.01 * k)
        assert c.step(k * H) == OK
    held = c.get("voltage")
    c.set(**{name: bad})
    assert c.step(0.02) == ERROR  # the Python twin returns fmi2Discard here
    assert c.get("voltage") == held and 0.0 <= held <= 10.0
    assert any(f"input {name} = {bad}" in m and f"voltage held at {held!r} V" in m for m in c.errors())
    c.set(**{name: {"pressure": 1.2, "force": 0.0, "angle": 0.0, "force_ref": 40.0}[name]})
    c.set(force_ref=40.0, pressure=1.2)
    assert c.step(0.021) == OK and math.isfinite(c.get("voltage"))


def test_controller_refusals_and_clamps_follow_the_python_rules(c_fmus, slaves):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
    assert c.step() == ERROR  # before initialization
    assert any("doStep at t = 0.0 refused: exitInitializationMode was not called" in m for m in c.errors())
    assert c.start(pressure=1.0) == OK
    assert c.get("voltage") == pytest.approx(1.0 / 0.6)  # the holding voltage, before the first step
    for h in (0.0, -1e-3, 1.5e-3, 1e-9, math.nan, math.inf):
        assert c.step(h=h) == ERROR
    assert sum("communication step" in m for m in c.errors()) == 6
    assert c.set(angle=90.0) == OK and c.step() == ERROR
    assert any("input angle = 90.0 rad is outside [-pi, pi] (degrees given for radians?)" in m for m in c.errors())
    c.set(angle=0.0)
    for k in range(5):  # clamped, with one warning per episode
        c.set(force_ref=-5.0, pressure=9.0)
        assert c.step(k * H) == OK
    warnings = [m for s, m in c.messages if s == 1]
    assert len(warnings) == 2
    assert any("force_ref = -5.0 N is negative" in w for w in warnings)
    assert any("pressure = 9.0 bar is outside the valve range [0.0, 6.5] bar" in w for w in warnings)
    # a step of 2 T (with libcosim-style rounding) runs two samples
    one, two = Slave(c_fmus["GrindingController"], name="one"), Slave(c_fmus["GrindingController"], name="two")
    slaves.extend([one, two])
    for s in (one, two):
        s.start(pressure=1.0)
        s.set(force_ref=40.0, pressure=1.0)
    assert one.step(0.0) == OK and one.step(H) == OK
    assert two.step(0.0, 2e-3 * (1 + 1e-12)) == OK
    assert two.get("voltage") == one.get("voltage")


def test_misuse_of_variables_is_an_error_naming_the_variable_and_is_ignored(c_fmus, slaves):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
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


def test_a_tunable_parameter_takes_effect_at_the_next_step_and_a_bad_one_is_refused_naming_it(c_fmus, slaves):
    a, b = Slave(c_fmus["GrindingController"], name="a"), Slave(c_fmus["GrindingController"], name="b")
    slaves.extend([a, b])
    for s in (a, b):
        s.start(pressure=1.0)
        s.set(force_ref=40.0, pressure=1.0)
        s.step(0.0)
    assert b.set(kp=6.0) == OK
    assert a.step(H) == OK and b.step(H) == OK
    assert a.get("voltage") != b.get("voltage")
    assert b.set(kp=-1.0) == OK and b.step(2 * H) == ERROR
    assert any("doStep at t = 0.002: parameter kp = -1.0 is below its minimum 0.0" in m for m in b.errors())
    assert b.step(2 * H) == ERROR  # refused until the value is fixed, as the Python twin
    assert b.set(kp=6.0) == OK and b.step(2 * H) == OK


@pytest.mark.parametrize("values, match", [
    ({"T": 0.0}, "parameter T = 0.0 is below its minimum 1e-06"),
    ({"lambda": -0.01}, "parameter lambda = -0.01 is below its minimum 1e-06"),
    ({"u_min": 6.0, "u_max": 5.0}, "u_min = 6.0 must be below u_max = 5.0"),
    ({"m0": 0.0}, "parameter m0 = 0.0 is below its minimum 1e-09"),
    ({"tracker": 7}, "parameter tracker = 7 is not one of 0 (psmc), 1 (pid), 2 (pd), 3 (classic_psmc)"),
    ({"F": math.nan}, "parameter F = nan is not finite"),
    ({"planner_model": "missing.json"}, "parameter planner_model = 'missing.json': no planner model"),
])
def test_a_bad_controller_parameter_is_an_error_at_initialization_naming_it(c_fmus, slaves, capfd, values, match):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
    assert c.start(pressure=1.0, **values) == ERROR
    assert any(m.startswith("initialization failed: ") and match in m for m in c.errors()), c.errors()
    assert match in capfd.readouterr().err  # also visible with logging off
    assert c.get("voltage") == 0.0  # the safe state: the valve vents
    assert c.step() == ERROR and "refused: initialization failed" in c.errors()[-1]


def test_the_drnn_controller_takes_its_baked_planner_or_the_static_line(drnn_controllers, c_fmus, slaves):
    static = Slave(c_fmus["GrindingController"], name="static")
    drnn = Slave(drnn_controllers["c"], name="drnn")
    blank = Slave(drnn_controllers["c"], name="blank")
    slaves.extend([static, drnn, blank])
    static.start(force_ref=30.0, pressure=1.0)
    drnn.start(force_ref=30.0, pressure=1.0)
    blank.start(force_ref=30.0, pressure=1.0, planner_model="")
    assert blank.get("pressure_ref") == static.get("pressure_ref") != drnn.get("pressure_ref")
    with zipfile.ZipFile(drnn_controllers["c"]) as z:
        assert json.loads(z.read("sources/planner.json")) == drnn_planner().to_dict()
        assert "#define PLANNER_MODEL PLANNER_DRNN_PI" in z.read("sources/planner_data.h").decode()


@pytest.mark.parametrize("name", PLANT_IN)
def test_the_plant_refuses_a_non_finite_input_naming_it_and_keeps_its_outputs(c_fmus, slaves, name):
    p = Slave(c_fmus["PneumaticPlant"])
    slaves.append(p)
    assert p.start() == OK
    p.set(voltage=3.0)
    assert p.step() == OK
    before = [p.get(n) for n in PLANT_OUT]
    p.set(**{name: math.nan})
    assert p.step(H) == ERROR
    assert [p.get(n) for n in PLANT_OUT] == before
    assert any(f"input {name} = nan is not finite" in m for m in p.errors())


def test_the_plant_takes_any_positive_step_and_refuses_a_bad_parameter_naming_it(c_fmus, slaves):
    for h in (1e-5, 3.7e-4, 0.0123, 0.1):
        p = Slave(c_fmus["PneumaticPlant"], name=f"h{h}")
        slaves.append(p)
        p.start()
        p.set(voltage=3.0)
        assert p.step(0.0, h) == OK
        assert all(math.isfinite(p.get(n)) for n in PLANT_OUT)
    bad = Slave(c_fmus["PneumaticPlant"], name="bad")
    slaves.append(bad)
    assert bad.start(contact_mode=3, m_l=-1.0) == ERROR
    assert any("parameter m_l = -1.0 is below its minimum 0.0; parameter contact_mode = 3 is not 0" in m
               for m in bad.errors())
    diverging = Slave(c_fmus["PneumaticPlant"], name="diverging")
    slaves.append(diverging)
    diverging.start()
    diverging.set(disturbance_force=1e6)
    assert diverging.step(0.0, 0.05) == ERROR
    assert any("the plant state diverged in a 0.05 s step even with 51200 substeps" in m for m in diverging.errors())


def test_null_and_foreign_arguments_are_errors_and_never_crash(c_fmus, slaves):
    c = Slave(c_fmus["GrindingController"])
    slaves.append(c)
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
    assert lib.fmi2Instantiate(b"x", 1, c.md.guid.encode(), b"", None, 0, 0) is None
    assert lib.fmi2Instantiate(b"x", 0, c.md.guid.encode(), b"", ctypes.byref(c.callbacks), 0, 0) is None  # ME


# ------------------------------------------------------------------ no Python needed
def _unzip(fmu, folder):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def test_the_native_c_master_runs_the_step_without_python_and_matches_fmpy(c_fmus, c_loop, python_runs, tmp_path):
    controller = _unzip(c_fmus["GrindingController"], tmp_path / "GrindingController")
    plant = _unzip(c_fmus["PneumaticPlant"], tmp_path / "PneumaticPlant")
    master = tmp_path / "master"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(controller / "sources"),
                    "-o", str(master), str(MASTER_C), "-ldl", "-lm"], check=True)
    for binary in (master, controller / "binaries/linux64/GrindingController.so",
                   plant / "binaries/linux64/PneumaticPlant.so"):
        assert "libpython" not in subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    result = subprocess.run([str(master), str(controller), str(plant), "2.0", "0.001"], capture_output=True,
                            text=True, env={"PATH": "/usr/bin:/bin"}, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "libpython: not loaded" in result.stdout
    force = float(re.search(r"^force = (\S+) N$", result.stdout, re.M).group(1))
    fmpy_c = cosimulate(c_loop, get_case("step").signals, 2.0)["force"][-1]
    fmpy_python = python_runs["static", "step"]["force"][-1]
    assert abs(force - fmpy_c) <= 1e-9 and abs(force - fmpy_python) <= 1e-9
    assert 30.0 < force < 40.0


def test_an_fmu_rebuilt_from_its_sources_with_the_documented_command_runs_identically(c_fmus, c_loop, tmp_path):
    rebuilt = {}
    for model, fmu in c_fmus.items():
        folder = _unzip(fmu, tmp_path / model)
        readme = (folder / "sources" / "README.txt").read_text()
        commands = [line.strip() for line in readme.splitlines() if line.strip().startswith("gcc ")]
        assert commands == [gcc_command(model)]  # one line, the one the builder ran
        binary = folder / "binaries" / "linux64" / f"{model}.so"
        original = binary.read_bytes()
        binary.unlink()
        subprocess.run(shlex.split(commands[0]), cwd=folder, check=True)
        assert binary.read_bytes() == original  # a deterministic build
        entries = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
        rebuilt[model] = pack_fmu(entries, tmp_path / "rebuilt" / f"{model}.fmu")
    signals = get_case("step").signals
    again = cosimulate({"controller": rebuilt["GrindingController"], "plant": rebuilt["PneumaticPlant"]}, signals, 2.0)
    assert again == cosimulate(c_loop, signals, 2.0)


def test_bench_reports_the_c_twin_rows(fmus):
    from build_tools.bench import C_LABELS, benchmark, format_benchmark
    result = benchmark(next(iter(fmus.values())).parent, stop_time=0.05, repeats=1)
    assert all(result[k] > 0 for k in C_LABELS)
    assert result["controller_fmu_ratio"] == pytest.approx(result["controller_fmu"] / result["c_controller_fmu"])
    assert "real-time factor of the all-C loop" in format_benchmark(result)
