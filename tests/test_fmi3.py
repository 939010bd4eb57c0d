"""FMI 3.0: both FMUs of both runtimes, valid, bit-identical to FMI 2.0, total, native, rebuildable from source."""
import ctypes
import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmi_harness import documented_zig_command, unzip
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.cosim.native import compile_master, run_master
from grindfmu.build_tools.experiments.cases import CASES, get_case
from grindfmu.build_tools.export.sources import pack_fmu, run_compiler
from grindfmu.fmu_src.registry import MODELS
from grindfmu.modeldescription import fmu_problems

pytestmark = pytest.mark.integration

OK, ERROR = 0, 3


@pytest.fixture(scope="module")
def fmi3(fmus3, c_fmus3):
    """runtime -> model -> FMI 3.0 FMU, for the embedded-Python runtime and the C twins."""
    return {"python": fmus3, "c": c_fmus3}


@pytest.fixture(scope="module")
def fmi2(fmus, c_fmus):
    return {"python": fmus, "c": c_fmus}


def loop(fmus):
    return {"controller": fmus["controller"], "plant": fmus["plant"]}


@pytest.mark.parametrize("runtime", ["python", "c"])
def test_fmpy_and_grindfmu_validate_the_fmi3_fmus_and_their_build_description(fmi3, runtime, capsys):
    for model, path in fmi3[runtime].items():
        result = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(path)], capture_output=True,
                                text=True)
        assert result.returncode == 0 and "No problems found" in result.stdout, result.stdout + result.stderr
        assert fmu_problems(path, spec=MODELS[model].spec) == []
        md = read_model_description(str(path))
        assert md.fmiVersion == "3.0" and md.coSimulation.needsExecutionTool is False
        units = {v.name: v.unit for v in md.modelVariables}
        assert units["pressure"] == "bar" and units["time"] == "s"
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            assert f"binaries/x86_64-linux/{MODELS[model].name}.so" in names and "sources/buildDescription.xml" in names
        sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        assert sources[:2] == ["framework.c", "fmi3_functions.c"]
    assert main(["validate", *map(str, fmi3[runtime].values())]) == 0
    assert capsys.readouterr().out.count("no problems found") == 2


def test_the_fmi3_description_declares_what_the_fmi2_one_does(fmi3, fmi2):
    for model in MODELS:
        three = read_model_description(str(fmi3["python"][model]))
        two = read_model_description(str(fmi2["python"][model]))
        spelled = {"Float64": "Real", "Enumeration": "Enumeration", "Boolean": "Boolean", "String": "String",
                   "Int32": "Integer"}

        def as_tuples(md, types):
            return [(v.name, v.valueReference, v.causality, v.variability, types.get(v.type, v.type), v.unit,
                     v.start) for v in md.modelVariables if v.causality != "independent"]
        assert as_tuples(three, spelled) == as_tuples(two, {})
        assert [v.name for v in three.modelVariables if v.causality == "independent"] == ["time"]
        assert [u.variable.name for u in three.outputs] == [u.variable.name for u in two.outputs]


@pytest.mark.parametrize("runtime", ["python", "c"])
def test_every_case_through_fmu3slave_gives_exactly_the_fmi2_series(fmi3, fmi2, runtime):
    for name, case in CASES.items():
        three = cosimulate(loop(fmi3[runtime]), case.signals, case.stop_time)
        two = cosimulate(loop(fmi2[runtime]), case.signals, case.stop_time)
        for column in ("voltage", "pressure", "force", "pressure_ref"):
            assert three[column] == two[column], (name, column)
    assert max(three["force"]) > 20.0  # the multisine ran


def test_ecos_runs_the_fmi3_fmus_as_their_fmi2_twins(fmi3, fmi2):
    from ecospy import EcosSimulation, EcosSimulationStructure

    def ecos(fmus):
        structure = EcosSimulationStructure()
        for name, path in loop(fmus).items():
            structure.add_model(name, str(path))
        for src, out, dst, inp in (("controller", "voltage", "plant", "voltage"),
                                   ("plant", "pressure", "controller", "pressure"),
                                   ("plant", "force", "controller", "force")):
            structure.make_real_connection(f"{src}::{out}", f"{dst}::{inp}")
        sim = EcosSimulation(structure=structure, step_size=1e-3)
        try:
            sim.init()
            sim.step()
            sim.set_real("controller::force_ref", 40.0)
            sim.step(1999)
            return sim.get_real("plant::force")
        finally:
            sim.terminate()
            sim.free()
    fmpy_force = cosimulate(loop(fmi2["python"]), get_case("step").signals, 2.0)["force"][-1]
    for runtime in ("python", "c"):
        assert ecos(fmi3[runtime]) == ecos(fmi2[runtime])
        assert abs(ecos(fmi3[runtime]) - fmpy_force) <= 0.1  # ecos is a Jacobi master: another stick point


@pytest.mark.parametrize("runtime", ["python", "c"])
def test_the_native_master_runs_the_fmi3_fmus_without_python_as_fmpy(fmi3, fmi2, runtime, tmp_path):
    folders = {m: unzip(p, tmp_path / m) for m, p in fmi3[runtime].items()}
    run = run_master(compile_master(tmp_path), folders["controller"], folders["plant"])
    assert "FMI 3.0 and 3.0" in run.stdout and run.libpython_loaded == (runtime == "python")
    assert run.force == cosimulate(loop(fmi3[runtime]), get_case("step").signals, 2.0)["force"][-1]


@pytest.mark.slow
@pytest.mark.parametrize("runtime", ["python", "c"])
def test_an_fmi3_fmu_rebuilt_from_its_sources_runs_identically(fmi3, runtime, tmp_path):
    from fmpy.build import build_platform_binary
    rebuilt = {}
    for model, fmu in fmi3[runtime].items():
        folder = unzip(fmu, tmp_path / "zig" / model)
        readme = (folder / "sources" / "README.txt").read_text()
        binary = folder / "binaries" / "x86_64-linux" / f"{MODELS[model].name}.so"
        original = binary.read_bytes()
        binary.unlink()
        run_compiler(documented_zig_command(readme, "x86_64-linux"), folder, model)
        assert binary.read_bytes() == original  # the documented command is the one the builder ran
        tool = unzip(fmu, tmp_path / "fmpy" / model)  # and a tool that compiles from buildDescription.xml
        (tool / "binaries" / "x86_64-linux" / f"{MODELS[model].name}.so").unlink()
        (tmp_path / "cmake" / model).mkdir(parents=True)
        build_platform_binary(str(tool), build_dir=str(tmp_path / "cmake" / model))
        entries = {str(p.relative_to(tool)): p.read_bytes() for p in tool.rglob("*") if p.is_file()}
        rebuilt[model] = pack_fmu(entries, tmp_path / "rebuilt" / Path(fmu).name)
    signals = get_case("step").signals
    assert cosimulate(loop(rebuilt), signals, 2.0) == cosimulate(loop(fmi3[runtime]), signals, 2.0)


def test_run_and_ssp_take_fmi3_fmus(tmp_path, capsys):
    from fmpy.ssp.ssd import read_ssd
    assert main(["run", "--case", "step", "--stop", "0.3", "--fmi-version", "3", "--out", str(tmp_path), "--json"]) == 0
    three = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(["run", "--case", "step", "--stop", "0.3", "--out", str(tmp_path), "--json"]) == 0
    two = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    del three["wall_time_s"], two["wall_time_s"]
    assert three == two
    assert main(["ssp", "--fmi-version", "3", "--out",
                 str(tmp_path / "loop.ssp")]) == 0
    ssd = read_ssd(str(tmp_path / "loop.ssp"))
    assert sorted(e.name for e in ssd.system.elements) == ["controller", "plant"]
    with zipfile.ZipFile(tmp_path / "loop.ssp") as z:
        inner = zipfile.ZipFile(io.BytesIO(z.read("resources/GrindingController.fmu")))
    assert b'fmiVersion="3.0"' in inner.read("modelDescription.xml")


# ------------------------------------------------------------------ every function of the standard
def fmi3_calls(fmu, vr, time_vr):
    """(label, function, call) for the fmi3* functions of the standard, called in step mode with C arguments."""
    instance = ctypes.c_void_p(fmu.component)

    def fn(name):
        function = fmu.dll[name]  # a fresh function pointer, without fmpy's argument types
        function.restype = ctypes.c_int
        return function
    one, two = ctypes.c_size_t(1), ctypes.c_size_t(2)
    refs = {name: (ctypes.c_uint32 * 1)(value) for name, value in vr.items()}
    vrs, tvr = refs["pressure"], (ctypes.c_uint32 * 1)(time_vr)
    d, u64, i32 = (ctypes.c_double * 4)(), (ctypes.c_uint64 * 4)(), (ctypes.c_int32 * 4)()
    i64, b, p, size = (ctypes.c_int64 * 1)(1), (ctypes.c_bool * 4)(), (ctypes.c_void_p * 4)(), (ctypes.c_size_t * 4)()
    s = (ctypes.c_char_p * 1)()
    flag, n, state = ctypes.c_bool(), ctypes.c_size_t(), ctypes.c_void_p()
    t = ctypes.c_double(0.1)
    calls = [
        ("fmi3GetFloat64", "fmi3GetFloat64", (vrs, one, d, one)),
        ("fmi3GetFloat64 of time", "fmi3GetFloat64", (tvr, one, d, one)),
        ("fmi3SetFloat64 of time", "fmi3SetFloat64", (tvr, one, d, one)),
        ("fmi3GetFloat64 with nValues 2", "fmi3GetFloat64", (vrs, one, d, two)),
        ("fmi3GetInt64", "fmi3GetInt64", (refs["enumeration"], one, i64, one)),
        ("fmi3SetInt64 of a fixed parameter", "fmi3SetInt64", (refs["enumeration"], one, i64, one)),
        ("fmi3GetString", "fmi3GetString", (refs["string"], one, s, one)),
        ("fmi3SetString of a fixed parameter", "fmi3SetString", (refs["string"], one, s, one)),
    ]
    for name, buffer in (("Float32", (ctypes.c_float * 4)()), ("Int8", (ctypes.c_int8 * 4)()),
                         ("UInt8", (ctypes.c_uint8 * 4)()), ("Int16", (ctypes.c_int16 * 4)()),
                         ("UInt16", (ctypes.c_uint16 * 4)()), ("Int32", i32), ("UInt32", (ctypes.c_uint32 * 4)()),
                         ("UInt64", u64), ("Boolean", b)):
        calls += [(f"fmi3Get{name}", f"fmi3Get{name}", (vrs, one, buffer, one)),
                  (f"fmi3Set{name}", f"fmi3Set{name}", (vrs, one, buffer, one))]
    calls += [
        ("fmi3GetBinary", "fmi3GetBinary", (vrs, one, size, p, one)),
        ("fmi3SetBinary", "fmi3SetBinary", (vrs, one, size, p, one)),
        ("fmi3GetClock", "fmi3GetClock", (vrs, one, b)),
        ("fmi3SetClock", "fmi3SetClock", (vrs, one, b)),
        ("fmi3GetNumberOfVariableDependencies", "fmi3GetNumberOfVariableDependencies",
         (ctypes.c_uint32(vr["pressure"]), ctypes.byref(n))),
        ("fmi3GetVariableDependencies", "fmi3GetVariableDependencies",
         (ctypes.c_uint32(vr["pressure"]), size, vrs, size, i32, one)),
        ("fmi3GetDirectionalDerivative", "fmi3GetDirectionalDerivative", (vrs, one, vrs, one, d, one, d, one)),
        ("fmi3GetAdjointDerivative", "fmi3GetAdjointDerivative", (vrs, one, vrs, one, d, one, d, one)),
        ("fmi3GetIntervalDecimal", "fmi3GetIntervalDecimal", (vrs, one, d, i32)),
        ("fmi3GetIntervalFraction", "fmi3GetIntervalFraction", (vrs, one, u64, u64, i32)),
        ("fmi3GetShiftDecimal", "fmi3GetShiftDecimal", (vrs, one, d)),
        ("fmi3GetShiftFraction", "fmi3GetShiftFraction", (vrs, one, u64, u64)),
        ("fmi3SetIntervalDecimal", "fmi3SetIntervalDecimal", (vrs, one, d)),
        ("fmi3SetIntervalFraction", "fmi3SetIntervalFraction", (vrs, one, u64, u64)),
        ("fmi3SetShiftDecimal", "fmi3SetShiftDecimal", (vrs, one, d)),
        ("fmi3SetShiftFraction", "fmi3SetShiftFraction", (vrs, one, u64, u64)),
        ("fmi3EvaluateDiscreteStates", "fmi3EvaluateDiscreteStates", ()),
        ("fmi3UpdateDiscreteStates", "fmi3UpdateDiscreteStates", (*[ctypes.byref(flag)] * 5, ctypes.byref(t))),
        ("fmi3EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode", ()),
        ("fmi3CompletedIntegratorStep", "fmi3CompletedIntegratorStep",
         (ctypes.c_bool(True), ctypes.byref(flag), ctypes.byref(flag))),
        ("fmi3SetTime", "fmi3SetTime", (t,)),
        ("fmi3SetContinuousStates", "fmi3SetContinuousStates", (d, one)),
        ("fmi3GetContinuousStateDerivatives", "fmi3GetContinuousStateDerivatives", (d, one)),
        ("fmi3GetEventIndicators", "fmi3GetEventIndicators", (d, one)),
        ("fmi3GetContinuousStates", "fmi3GetContinuousStates", (d, one)),
        ("fmi3GetNominalsOfContinuousStates", "fmi3GetNominalsOfContinuousStates", (d, one)),
        ("fmi3GetNumberOfEventIndicators", "fmi3GetNumberOfEventIndicators", (ctypes.byref(n),)),
        ("fmi3GetNumberOfContinuousStates", "fmi3GetNumberOfContinuousStates", (ctypes.byref(n),)),
        ("fmi3EnterStepMode", "fmi3EnterStepMode", ()),
        ("fmi3GetOutputDerivatives", "fmi3GetOutputDerivatives", (vrs, one, i32, d, one)),
        ("fmi3ActivateModelPartition", "fmi3ActivateModelPartition", (ctypes.c_uint32(vr["pressure"]), t)),
        ("fmi3EnterEventMode", "fmi3EnterEventMode", ()),
        ("fmi3EnterConfigurationMode in step mode", "fmi3EnterConfigurationMode", ()),
        ("fmi3ExitConfigurationMode in step mode", "fmi3ExitConfigurationMode", ()),
        ("fmi3SetDebugLogging with a bad category", "fmi3SetDebugLogging",
         (ctypes.c_bool(True), one, (ctypes.c_char_p * 1)(b"logNothing"))),
        ("fmi3GetFMUState", "fmi3GetFMUState", (ctypes.byref(state),)),
        ("fmi3SerializedFMUStateSize", "fmi3SerializedFMUStateSize", (state, ctypes.byref(n))),
        ("fmi3DeserializeFMUState of garbage", "fmi3DeserializeFMUState",
         (ctypes.c_char_p(b"garbage"), ctypes.c_size_t(7), ctypes.byref(ctypes.c_void_p()))),
        ("fmi3SetFMUState", "fmi3SetFMUState", (state,)),
        ("fmi3FreeFMUState", "fmi3FreeFMUState", (ctypes.byref(state),)),
    ]
    return [(label, name, lambda name=name, args=args: fn(name)(instance, *args)) for label, name, args in calls]


OK_CALLS = {"fmi3GetFloat64", "fmi3GetFloat64 of time", "fmi3GetInt64", "fmi3GetFMUState",
            "fmi3SerializedFMUStateSize", "fmi3SetFMUState", "fmi3FreeFMUState"}


def standard_functions():
    """The names of the functions of the FMI 3.0 standard, from its header."""
    header = Path(sys.modules["fmpy"].__file__).parent / "c-code" / "fmi3FunctionTypes.h"
    return {word.replace("TYPE", "") for line in header.read_text().splitlines() if line.startswith("typedef")
            for word in line.replace("(", " ").split() if word.startswith("fmi3") and word.endswith("TYPE")}


@pytest.mark.parametrize("runtime", ["python", "c"])
@pytest.mark.parametrize("model", list(MODELS))
def test_every_fmi3_function_returns_ok_or_an_error_with_a_message_and_never_aborts(fmi3, runtime, model):
    path = fmi3[runtime][model]
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    messages = []

    def record(env, status, category, message):
        messages.append((status, message.decode()))
    log = fmi3LogMessageCallback(record)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="every")
    for name in ("fmi3InstantiateModelExchange", "fmi3InstantiateScheduledExecution"):
        function = fmu.dll[name]
        function.restype = ctypes.c_void_p
        args = [b"me", md.guid.encode(), (str(unzipdir) + "/resources/").encode(), ctypes.c_bool(False),
                ctypes.c_bool(False), None, log]
        assert function(*(args + ([None] * 3 if "Scheduled" in name else []))) is None
        assert "supports co-simulation only" in messages[-1][1]
    fmu.instantiate(logMessage=record)
    called = set()
    try:
        types = {v.type: v.valueReference for v in md.modelVariables if v.causality == "parameter"}
        vr = {v.name: v.valueReference for v in md.modelVariables}
        vr.update(enumeration=types["Enumeration"], string=types.get("String", vr["pressure"]))
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        for k in range(3):
            fmu.doStep(k * 1e-3, 1e-3)
        for label, name, call in fmi3_calls(fmu, vr, vr["time"]):
            before = len(messages)
            status = call()
            called.add(name)
            if label in OK_CALLS or (label == "fmi3GetString" and "String" in types):
                assert status == OK, (label, messages[before:])
            else:
                assert status == ERROR, (label, status)
                assert len(messages) > before and messages[-1][0] == ERROR, label
        assert fmu.getFloat64([vr["time"]])[0] == pytest.approx(3e-3)
        fmu.doStep(3e-3, 1e-3)  # still a working instance
        assert fmu.getFloat64([vr["time"]])[0] == pytest.approx(4e-3)
        fmu.reset()
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-3)  # reset: back to instantiated
        fmu.enterConfigurationMode()
        fmu.exitConfigurationMode()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1e-3)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    covered = called | {"fmi3GetVersion", "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
                        "fmi3InstantiateScheduledExecution", "fmi3FreeInstance", "fmi3EnterInitializationMode",
                        "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", "fmi3DoStep",
                        "fmi3SerializeFMUState"}
    assert standard_functions() <= covered, standard_functions() - covered
