"""The built FMUs: validation, units, isolation, reload, full state, stdlib-only bundles, errors."""
import ast
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from loop_helpers import check_round_trip_with_every_option, drnn_planner, state_round_trip

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.errors import SimulationError
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.python_fmu import build_fmu
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.planner import ForcePlanner, PlannerParams
from grindfmu.fmu_src.registry import MODELS

pytestmark = pytest.mark.integration
FMPY = [sys.executable, "-m", "fmpy.cli"]


@pytest.mark.parametrize("model", list(MODELS))
def test_fmpy_validate_reports_no_problems(fmus, model):
    result = subprocess.run(FMPY + ["validate", str(fmus[model])], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "No problems found" in result.stdout


def test_grindfmu_validate_passes_and_fails_on_a_broken_fmu(fmus, tmp_path, capsys):
    assert main(["validate", str(fmus["controller"]), str(fmus["plant"])]) == 0
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmus["plant"]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="output"', b'causality="outptu"', 1)
            dst.writestr(item, data)
    assert main(["validate", str(broken)]) == 1
    assert "outptu" in capsys.readouterr().out


def test_units_appear_in_fmpy_info(fmus):
    result = subprocess.run(FMPY + ["info", str(fmus["plant"])], capture_output=True, text=True)
    lines = {line.split()[0]: line for line in result.stdout.splitlines() if line.strip()}
    assert " bar " in lines["pressure"] + " "
    assert " N " in lines["force"] + " "
    assert " rad " in lines["angle"] + " "
    md = read_model_description(str(fmus["controller"]))
    assert {v.name: v.unit for v in md.modelVariables}["voltage"] == "V"
    assert any(u.name == "rad" and [d.name for d in u.displayUnits] == ["deg"] for u in md.unitDefinitions)


def test_model_description_matches_the_spec_the_slave_registers(fmus):
    for model, path in fmus.items():
        md = read_model_description(str(path))
        assert [(v.name, v.valueReference, v.causality) for v in md.modelVariables] == [
            (v.name, i, v.causality) for i, v in enumerate(MODELS[model].spec.variables)]
        assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == 0.001


def test_builds_are_reproducible(fmus, tmp_path):
    again = build_fmu("plant", tmp_path, platforms="host")
    assert again.read_bytes() == Path(fmus["plant"]).read_bytes()


def _drive(controllers, plant, steps):
    """Step one plant from the first controller; feed every controller the same inputs."""
    voltages = [[] for _ in controllers]
    for comp in controllers + [plant]:
        comp.check(comp.enter_initialization(), "initialization")
    plant.check(plant.exit_initialization(), "exitInitializationMode")
    for c in controllers:
        c.set(force_ref=0.0, pressure=plant.get("pressure"))
        c.check(c.exit_initialization(), "exitInitializationMode")
    inputs = []
    for k in range(steps):
        p, f = plant.get_reals(["pressure", "force"])
        force_ref = 40.0 if k > 0 else 0.0
        inputs.append((force_ref, p, 0.0, f))
        for c, vs in zip(controllers, voltages):
            c.set(dict(zip(("force_ref", "pressure", "angle", "force"), inputs[-1])))
            c.check(c.step(k * 1e-3, 1e-3), "doStep")
            vs.append(c.get("voltage"))
        plant.set(voltage=voltages[0][-1])
        plant.check(plant.step(k * 1e-3, 1e-3), "doStep")
    return inputs, voltages


def _package_of(fmu):
    """The content-unique name of the package an FMU bundles (from its generated config.h)."""
    with zipfile.ZipFile(fmu) as z:
        return re.search(r'#define PY_PACKAGE "([^"]+)"', z.read("sources/config.h").decode()).group(1)


def test_two_controllers_and_a_plant_in_one_process_each_return_their_own_outputs(fmus, tmp_path):
    other = build_fmu("controller", tmp_path, start_values={"kp": 5.0}, platforms="host")
    comps = [FmuInstance(fmus["controller"], "a"), FmuInstance(other, "b"), FmuInstance(fmus["plant"], "plant")]
    try:
        inputs, (va, vb) = _drive(comps[:2], comps[2], 400)
    finally:
        for c in comps:
            c.free()
    packages = {_package_of(fmus["controller"]), _package_of(other)}
    assert len(packages) == 2 and packages <= set(sys.modules)  # each controller FMU runs its own copy
    for values, volts in (({}, va), ({"kp": 5.0}, vb)):
        model = MODELS["controller"].model(values)  # the FMU's model at its start values (the shipped planner)
        expected = [model.step(*u) for u in inputs]
        assert volts == expected
    assert max(abs(x - y) for x, y in zip(va, vb)) > 0.1
    # the plant followed controller a: its pressure matches the plain-Python closed loop
    reference = run_closed_loop(get_case("step").signals, 0.399, controller=MODELS["controller"].model(),
                                plant=MODELS["plant"].model())
    assert [u[1] for u in inputs] == reference["pressure"]


def test_three_rounds_of_instantiate_simulate_free_give_identical_results(loop_fmus):
    signals = get_case("step").signals
    runs = [cosimulate(loop_fmus, signals, 0.1) for _ in range(3)]
    assert runs[0] == runs[1] == runs[2]
    assert runs[0]["force"][-1] > 1.0  # it did something


@pytest.mark.parametrize("serialized", [False, True])
def test_fmu_state_round_trip_is_bit_identical(loop_fmus, serialized):
    # the disturbance case's inputs change after 0.5 s, so a lost state would show
    _, first, second = state_round_trip(loop_fmus, get_case("disturbance"), 1.6, serialized=serialized)
    assert first == second
    assert max(first["force"]) - min(first["force"]) > 10.0  # the disturbances happened in the window


@pytest.mark.parametrize("serialized", [False, True])
def test_fmu_state_round_trip_is_bit_identical_with_the_trim_the_drnn_planner_and_sensor_noise_on(loop_fmus,
                                                                                                 serialized):
    check_round_trip_with_every_option(loop_fmus, serialized=serialized)


def _imports(source: str):
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], 0
        elif isinstance(node, ast.ImportFrom):
            yield (node.module or "").split(".")[0], node.level


@pytest.mark.parametrize("model", list(MODELS))
def test_bundled_python_imports_only_the_standard_library(fmus, model):
    with zipfile.ZipFile(fmus[model]) as z:
        files = {n: z.read(n).decode() for n in z.namelist() if n.endswith(".py")}
    allowed = set(sys.stdlib_module_names) | {"__future__"}
    offenders = {(name, mod) for name, src in files.items() for mod, level in _imports(src)
                 if level == 0 and mod not in allowed}
    assert offenders == set()  # and every import inside the package is relative
    assert any("hysteresis.py" in n for n in files) and any("plant/model.py" in n for n in files)
    assert all(n.startswith("resources/_grindfmu_") for n in files)


CORRUPT = r'''
import sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
d = extract(fmu)
slave = next(Path(d, "resources").glob("_grindfmu_*/controller/slave.py"))
slave.write_text("def broken(:\n")
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
try:
    s.instantiate(loggingOn=False)
except Exception as e:
    print("refused:", e)
'''


def test_a_corrupt_bundled_module_is_reported_on_stderr_with_logging_off(fmus):
    result = subprocess.run([sys.executable, "-c", CORRUPT, str(fmus["controller"])],
                            capture_output=True, text=True)
    assert result.returncode == 0  # the host survives
    assert "refused" in result.stdout
    assert "instance c cannot be instantiated" in result.stderr and "SyntaxError" in result.stderr


BAD_PARAMETER = r'''
import sys
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.cosim.master import cosimulate
try:
    cosimulate({"controller": sys.argv[1], "plant": sys.argv[2]}, get_case("step").signals, 0.01,
               start_values={"controller": {"lambda": 0.0}})
except Exception as e:
    print("refused:", e)
'''


def test_a_bad_parameter_is_rejected_at_initialization_naming_it_and_the_host_survives(fmus):
    result = subprocess.run([sys.executable, "-c", BAD_PARAMETER, str(fmus["controller"]),
                             str(fmus["plant"])], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "refused" in result.stdout
    assert "initialization failed: parameter lambda = 0.0 is below its minimum" in result.stderr


def test_state_round_trip_covers_the_drnn_planner_inside_the_fmu(fmus, tmp_path):
    import json
    model = drnn_planner()
    controller = build_fmu("controller", tmp_path, start_values={"planner_model": "planner.json"}, platforms="host",
                           resources={"planner.json": json.dumps(model.to_dict()).encode()})
    prefix, first, second = state_round_trip({"controller": controller, "plant": fmus["plant"]},
                                             get_case("multisine"), 1.0)
    assert first == second
    # the FMU really planned with the dRNN-PI: same plan as the model fed the same forces,
    # started as the planner starts it (at rest at the measured force, output the measured pressure)
    at_rest = ForcePlanner(PlannerParams()).cylinder_force_for(prefix["force"][0], prefix["angle"][0])
    model.rest_at(at_rest, prefix["pressure"][0])
    planned = [model.step(f) for f in prefix["cylinder_force_ref"] + first["cylinder_force_ref"]]
    assert planned == prefix["pressure_ref"] + first["pressure_ref"]


def test_a_missing_planner_resource_is_reported_naming_the_parameter(loop_fmus, capfd):
    with pytest.raises(SimulationError, match="exitInitializationMode was refused: .*planner_model = 'missing.json'"):
        cosimulate(loop_fmus, get_case("step").signals, 0.01,
                   start_values={"controller": {"planner_model": "missing.json"}})
    err = capfd.readouterr().err
    assert "planner_model = 'missing.json'" in err and "No such file" in err
