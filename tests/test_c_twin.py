"""The C-source twins of the FMUs: equal to the Python FMUs at every step, valid, total, native, rebuildable."""
import json
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmi_harness import OK, H, Slave, binary_in, documented_zig_command, unzip
from fmpy import extract, read_model_description
from loop_helpers import check_round_trip_with_every_option, drnn_planner, state_round_trip
from lxml import etree

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.engines import PythonEngine
from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.cosim.native import compile_master, run_master
from grindfmu.build_tools.experiments.cases import CASES, get_case
from grindfmu.build_tools.export.c_fmu import build_c_fmu, gcc_command
from grindfmu.build_tools.export.python_fmu import build_fmu
from grindfmu.build_tools.export.sources import pack_fmu, run_compiler
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, PIModel, RBFPIModel
from grindfmu.fmu_src.controller.model import GrindingControllerModel
from grindfmu.fmu_src.controller.planner_files import SHIPPED
from grindfmu.fmu_src.registry import MODELS
from grindfmu.modeldescription import fmu_problems

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
#: agreement demanded of the C twin: |dV| <= 1e-9 V; plant outputs within 1e-9 relative,
#: plus an absolute floor of 1e-12 (bar, N or m) for values near zero
VOLTAGE_TOLERANCE = 1e-9
RELATIVE_TOLERANCE, ABSOLUTE_FLOOR = 1e-9, 1e-12
CONTROLLER_IN = ("force_ref", "pressure", "angle", "force")
CONTROLLER_OUT = ("voltage", "pressure_ref", "cylinder_force_ref")
PLANT_IN = ("voltage", "angle", "surface_offset", "disturbance_force", "valve_disturbance")
PLANT_OUT = ("pressure", "force", "position", "cylinder_force")


PLANNER = {"planner_model": "planner.json"}
#: the dRNN-PI every controller FMU ships and plans with by default
SHIPPED_NAME = SHIPPED.name
#: the controllers compared: the default FMU at its start values (the shipped dRNN-PI, the shaper, the trim), in
#: the paper's configuration, with the static line; and an FMU built with a small dRNN-PI of its own
START = {"shipped": None, "paper": {"paper_configuration": True}, "static": {"planner_model": ""}, "drnn": None}
PLANNERS = list(START)


def baked(model) -> dict:
    """The build options of a controller C twin that bakes ``model`` and selects it."""
    return {"start_values": PLANNER, "resources": {PLANNER["planner_model"]: json.dumps(model.to_dict()).encode()}}


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def drnn_controllers(tmp_path_factory):
    """The dRNN-PI controller as a Python FMU and as a C FMU, both planning with it by default."""
    model = drnn_planner()
    py = build_fmu("controller", tmp_path_factory.mktemp("py_drnn"), start_values=PLANNER, platforms="host",
                   resources={"planner.json": json.dumps(model.to_dict()).encode()})
    c = build_c_fmu("controller", tmp_path_factory.mktemp("c_drnn"), platforms="host", **baked(model))
    return {"python": py, "c": c}


@pytest.fixture(scope="module")
def python_runs(tmp_path_factory):
    """The Python twins' closed loop, (planner, case) -> series: the plain-Python engine, the models the
    Python FMUs run (tests/test_runner.py checks that the two engines give the same series bit for bit)."""
    drnn = tmp_path_factory.mktemp("drnn") / "planner.json"
    drnn.write_text(json.dumps(drnn_planner().to_dict()))
    starts = {planner: dict(START[planner] or {}) for planner in PLANNERS}
    starts["drnn"]["planner_model"] = str(drnn)  # the FMUs of drnn_controllers bake it and select it by default
    engine = PythonEngine()
    return {(planner, name): engine.simulate(case.signals, case.stop_time, {"controller": start})
            for planner, start in starts.items() for name, case in CASES.items()}


# ------------------------------------------------------------------ replay helpers
def _replay(component, path, run, inputs, outputs, start_values=None, *, plant=False):
    """One C FMU alone, fed the inputs of every step of ``run`` (see replay_controller, replay_plant)."""
    comp = FmuInstance(path, component)
    try:
        io = comp.real_io(inputs, outputs)
        rows = [list(r) for r in zip(*(run[n] for n in inputs))]
        comp.check(comp.enter_initialization(start_values), "initialization")
        # the plant sees the master's voltage before the controller's first output: 0 V
        io.set([0.0] + rows[0][1:] if plant else rows[0])
        comp.check(comp.exit_initialization(), "exitInitializationMode")
        out = {n: [v] for n, v in zip(outputs, io.get())} if plant else {n: [] for n in outputs}
        for k, row in enumerate(rows[:-1] if plant else rows):
            io.set(row)
            io.step(k * H, H)
            for n, value in zip(outputs, io.get()):
                out[n].append(value)
        return out
    finally:
        comp.free()


def replay_controller(path, run, start_values=None):
    """The C controller alone, fed the inputs the Python controller got at every step of ``run``."""
    return _replay("controller", path, run, CONTROLLER_IN, CONTROLLER_OUT, start_values)


def replay_plant(path, run):
    """The C plant alone, fed the voltage and experiment inputs of every step of ``run``.

    Returns its outputs after initialization and after each step, aligned with the rows of ``run``.
    """
    return _replay("plant", path, run, PLANT_IN, PLANT_OUT, plant=True)


def relative_error(a, b):
    """Largest |a - b| / (|b| + floor / tolerance) over two series (<= 1e-9 passes the twin)."""
    return max(abs(x - y) / (abs(y) + ABSOLUTE_FLOOR / RELATIVE_TOLERANCE) for x, y in zip(a, b))


# ------------------------------------------------------------------ equivalence
@pytest.mark.parametrize("planner", PLANNERS)
def test_c_controller_voltage_matches_the_python_controller_at_every_step_of_every_case(
        planner, c_fmus, drnn_controllers, python_runs):
    path = drnn_controllers["c"] if planner == "drnn" else c_fmus["controller"]
    start_values = START[planner]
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
def test_c_plant_outputs_match_the_python_plant_at_every_step_of_every_case(planner, c_fmus, python_runs):
    for name in CASES:
        run = python_runs[planner, name]
        got = replay_plant(c_fmus["plant"], run)
        for n in PLANT_OUT:
            assert len(got[n]) == len(run[n])
            assert relative_error(got[n], run[n]) <= RELATIVE_TOLERANCE, (planner, name, n)


def test_the_all_c_closed_loop_reproduces_the_python_closed_loop_under_the_same_master(c_loop, python_runs):
    for name, case in CASES.items():
        c_run = cosimulate(c_loop, case.signals, case.stop_time)
        py_run = python_runs["shipped", name]
        assert max(abs(a - b) for a, b in zip(c_run["voltage"], py_run["voltage"])) <= VOLTAGE_TOLERANCE
        for n in PLANT_OUT:
            assert relative_error(c_run[n], py_run[n]) <= RELATIVE_TOLERANCE, (name, n)


@pytest.mark.parametrize("tracker", ["psmc", "pid", "pd", "classic_psmc"])
def test_the_c_loop_equals_the_python_loop_with_trim_sensor_noise_and_a_plant_variant(tracker, c_loop, loop_fmus):
    from grindfmu.build_tools.cosim.variants import plant_variant
    from grindfmu.fmu_src.controller.trackers import tracker_index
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
    DRNNPIModel.from_dict({**drnn_planner().to_dict(), "centers": [-100.0, 0.0, 100.0], "width": 80.0,
                           "V": [[0.001, -0.002, 0.0005], [0.0, 0.001, -0.001]]}),
], ids=["pi", "rbf-pi", "drnn-pi-with-rbf-part"])
def test_baked_pi_rbf_pi_and_superset_drnn_pi_planners_plan_as_the_python_models(model, tmp_path, python_runs):
    path = build_c_fmu("controller", tmp_path, platforms="host", **baked(model))
    run = {n: v[:3000] for n, v in python_runs["static", "multisine"].items()}
    got = replay_controller(path, run)
    reference = GrindingControllerModel(inverse=type(model).from_dict(model.to_dict()))
    expected = [reference.step(*u) for u in zip(*(run[n] for n in CONTROLLER_IN))]
    assert got["voltage"] == expected


# ------------------------------------------------------------------ the model description
@pytest.mark.parametrize("model", list(MODELS))
def test_fmpy_validate_and_grindfmu_validate_pass_for_the_c_fmus(model, c_fmus, drnn_controllers, capsys):
    paths = [c_fmus[model]] + ([drnn_controllers["c"]] if model == "controller" else [])
    for path in paths:
        result = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(path)],
                                capture_output=True, text=True)
        assert result.returncode == 0 and "No problems found" in result.stdout, result.stdout + result.stderr
        assert fmu_problems(path, spec=MODELS[model].spec) == []
    assert main(["validate", *map(str, paths)]) == 0
    assert "no problems found" in capsys.readouterr().out


@pytest.mark.parametrize("model", list(MODELS))
def test_the_model_description_comes_from_the_same_spec_as_the_python_fmu(model, c_fmus, fmus):
    c_md, py_md = read_model_description(str(c_fmus[model])), read_model_description(str(fmus[model]))

    def as_tuples(md):
        return [(v.name, v.valueReference, v.causality, v.variability, v.type, v.unit, v.start)
                for v in md.modelVariables]
    assert as_tuples(c_md) == as_tuples(py_md)
    assert [(v.name, i) for i, v in enumerate(MODELS[model].spec.variables)] == [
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
    assert f"binaries/linux64/{MODELS[model].name}.so" in names and "sources/README.txt" in names
    # the value references in C are generated from the spec, not written by hand
    for vr, v in enumerate(MODELS[model].spec.variables):
        assert f"#define VR_{v.name} {vr}u" in config
    assert f'#define MODEL_GUID "{root.get("guid")}"' in config


def test_grindfmu_build_runtime_c_writes_the_same_bytes_as_build_c_fmu(c_fmus, tmp_path, capsys):
    assert main(["build", "--runtime", "c", "--platforms", "host", "--out", str(tmp_path)]) == 0
    assert "validation problems" not in capsys.readouterr().out
    for path in c_fmus.values():
        assert (tmp_path / Path(path).name).read_bytes() == Path(path).read_bytes()


# ------------------------------------------------------------------ FMU state
@pytest.mark.parametrize("serialized", [False, True])
def test_fmu_state_round_trip_is_bit_identical(c_loop, drnn_controllers, serialized):
    for loop_fmus, case in ((c_loop, get_case("disturbance")),
                            ({"controller": drnn_controllers["c"], "plant": c_loop["plant"]}, get_case("multisine"))):
        _, first, second = state_round_trip(loop_fmus, case, 1.6, serialized=serialized)
        assert first == second
        assert max(first["force"]) - min(first["force"]) > 5.0  # the window was eventful


@pytest.mark.parametrize("serialized", [False, True])
def test_fmu_state_round_trip_is_bit_identical_with_the_trim_the_drnn_planner_and_sensor_noise_on(c_loop,
                                                                                                 serialized):
    check_round_trip_with_every_option(c_loop, serialized=serialized)


# ------------------------------------------------------------------ discipline
def test_controllers_with_different_parameters_share_one_library_and_keep_their_own_state(c_fmus, slaves):
    unzipdir = extract(str(c_fmus["controller"]))
    setups = {"a": {},                                             # the start values: PSMC, dRNN-PI, trim
              "b": {"kp": 5.0, "tracker": 1, "planner_model": ""},       # PID, static line
              "c": {"tracker": 2, "force_trim_gain": 5.0, "paper_configuration": True}}  # PD, the paper's
    try:
        made = {name: Slave(c_fmus["controller"], unzipdir=unzipdir, name=name) for name in setups}
        slaves.extend(made.values())
        assert len({s.fmu.dll._handle for s in made.values()}) == 1  # one dlopen: global state would be shared
        for name, s in made.items():
            assert s.start(pressure=0.733, **setups[name]) == OK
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
    for name, values in setups.items():
        model = MODELS["controller"].model(values)
        assert volts[name] == [model.step(*u) for u in inputs], name
    assert max(abs(x - y) for x, y in zip(volts["a"], volts["b"])) > 0.1


_CLOSED_LOOP_CACHE = {}


def cosim_inputs(case):
    """The plain-Python closed loop's series of a case (bit-identical to the FMU loop), cached."""
    from grindfmu.fmu_src.closed_loop import run_closed_loop
    if case.name not in _CLOSED_LOOP_CACHE:
        _CLOSED_LOOP_CACHE[case.name] = run_closed_loop(case.signals, 0.5)
    return _CLOSED_LOOP_CACHE[case.name]


@pytest.mark.parametrize("model", list(MODELS))
def test_the_binaries_have_no_writable_globals_and_do_not_link_libpython(model, c_fmus, tmp_path):
    binary, ldd = binary_in(c_fmus[model], MODELS[model].name, tmp_path)
    assert "libpython" not in ldd
    table = subprocess.run(["nm", "-f", "sysv", str(binary)], capture_output=True, text=True).stdout
    writable = {line.split("|")[0].strip() for line in table.splitlines()
                if line.count("|") >= 6 and line.split("|")[-1].strip() in (".data", ".bss")}
    assert writable <= {"completed.0", "__dso_handle", "__TMC_END__"}, writable  # the C runtime's own
    exported = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True).stdout
    functions = [line.split()[-1] for line in exported.splitlines() if " T " in line]
    assert len(functions) == 34 and all(f.startswith("fmi2") for f in functions)  # the FMI functions only


def test_the_drnn_controller_takes_its_baked_planner_or_the_static_line(drnn_controllers, c_fmus, slaves):
    static = Slave(c_fmus["controller"], name="static")
    drnn = Slave(drnn_controllers["c"], name="drnn")
    blank = Slave(drnn_controllers["c"], name="blank")
    slaves.extend([static, drnn, blank])
    for s in (static, drnn, blank):  # a run that starts at 30 N with a tool at rest at 12 N
        assert s.start(force_ref=30.0, pressure=1.0, force=12.0, **({} if s is drnn else {"planner_model": ""})) == OK
        s.set(force_ref=30.0, pressure=1.0, force=12.0)
        for k in range(30):
            assert s.step(k * H) == OK
    assert blank.get("pressure_ref") == static.get("pressure_ref") != drnn.get("pressure_ref")
    with zipfile.ZipFile(drnn_controllers["c"]) as z:
        assert json.loads(z.read("sources/planner.json")) == drnn_planner().to_dict()
        assert "#define PLANNER_MODEL PLANNER_DRNN_PI" in z.read("sources/planner_data.h").decode()


# ------------------------------------------------------------------ no Python needed
def test_the_native_c_master_runs_the_step_without_python_and_matches_fmpy(c_fmus, c_loop, python_runs, tmp_path):
    controller = unzip(c_fmus["controller"], tmp_path / "GrindingController")
    plant = unzip(c_fmus["plant"], tmp_path / "PneumaticPlant")
    master = compile_master(tmp_path)
    for binary in (master, controller / "binaries/linux64/GrindingController.so",
                   plant / "binaries/linux64/PneumaticPlant.so"):
        assert "libpython" not in subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    run = run_master(master, controller, plant)
    assert not run.libpython_loaded
    fmpy_c = cosimulate(c_loop, get_case("step").signals, 2.0)["force"][-1]
    fmpy_python = python_runs["shipped", "step"]["force"][-1]
    assert abs(run.force - fmpy_c) <= 1e-9 and abs(run.force - fmpy_python) <= 1e-9
    assert abs(run.force - 40.0) <= 0.5  # the start values: settled at the step's 40 N


def test_an_fmu_rebuilt_from_its_sources_with_the_documented_commands_runs_identically(c_fmus, c_loop, tmp_path):
    rebuilt = {}
    for model, fmu in c_fmus.items():
        folder = unzip(fmu, tmp_path / model)
        readme = (folder / "sources" / "README.txt").read_text()
        commands = [line.strip() for line in readme.splitlines() if line.strip().startswith("gcc ")]
        assert commands == [gcc_command(model)]  # one line for the importer's own compiler
        binary = folder / "binaries" / "linux64" / f"{MODELS[model].name}.so"
        original = binary.read_bytes()
        binary.unlink()
        run_compiler(documented_zig_command(readme, "linux64"), folder, model)  # the one the builder ran
        assert binary.read_bytes() == original  # a deterministic build
        binary.unlink()
        subprocess.run(shlex.split(commands[0]), cwd=folder, check=True)
        entries = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
        rebuilt[model] = pack_fmu(entries, tmp_path / "rebuilt" / f"{model}.fmu")
    signals = get_case("step").signals
    again = cosimulate({"controller": rebuilt["controller"], "plant": rebuilt["plant"]}, signals, 2.0)
    assert again == cosimulate(c_loop, signals, 2.0)
