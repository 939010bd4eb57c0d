"""The embedded-Python runtime (fmu_src/runtime/backend_python.c): errors, memory, threads and hosts without Python."""
import gc
import os
import re
import shlex
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from fmi_harness import ERROR, OK, H, Slave, binary_in, documented_zig_command, unzip
from fmpy import read_model_description

from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.cosim.native import compile_master, run_master
from grindfmu.build_tools.errors import SimulationError
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.python_fmu import build_fmu, gcc_command
from grindfmu.build_tools.export.sources import pack_fmu, run_compiler
from grindfmu.fmu_src.registry import MODELS

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
FAULT = "GRINDFMU_TEST_FAULT"

#: a controller slave that raises in the entry points named in $GRINDFMU_TEST_FAULT (comma-separated)
FAULTY = b'''"""The controller slave with faults injected by name (tests only)."""
import os

from .controller.slave import GrindingController


def _wants(name):
    return name in os.environ.get("GRINDFMU_TEST_FAULT", "").split(",")


def _fault(name):
    if _wants(name):
        raise RuntimeError(f"injected fault in {name}")


class FaultyController(GrindingController):
    def __init__(self, *args):
        _fault("__init__")
        super().__init__(*args)

    def start(self):
        _fault("start")
        super().start()

    def apply_params(self):
        _fault("apply_params")
        super().apply_params()

    def do_step(self):
        _fault("do_step")
        if _wants("percent"):
            raise RuntimeError("%" * 3000)
        status = super().do_step()
        if _wants("bad_message"):
            self.messages.append(("not a status", "text"))
        return 7 if _wants("bad_status") else status

    def safe_outputs(self):
        _fault("safe_outputs")
        super().safe_outputs()

    def reset(self):
        _fault("reset")
        super().reset()

    def get_state(self):
        _fault("get_state")
        return "not bytes" if _wants("state_type") else super().get_state()

    def set_state(self, blob):
        _fault("set_state")
        super().set_state(blob)

    def check_state(self, blob):
        _fault("check_state")
        return super().check_state(blob)

    def close(self):
        _fault("close")
        super().close()
'''


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    return build_fmu("controller", tmp_path_factory.mktemp("faulty"), platforms="host",
                     slave=("faulty", "FaultyController"), modules={"faulty.py": FAULTY})


@pytest.fixture
def fault(monkeypatch):
    def inject(*names):
        monkeypatch.setenv(FAULT, ",".join(names))
    yield inject
    monkeypatch.delenv(FAULT, raising=False)


def traceback_of(slave, entry):
    return [m for m in slave.errors() if "Traceback (most recent call last)" in m
            and f"RuntimeError: injected fault in {entry}" in m]


def running(path, name="c"):
    s = Slave(path, name=name)
    assert s.start(pressure=1.0) == OK
    s.set(force_ref=40.0, pressure=1.0)
    assert s.step(0.0) == OK
    return s


def free_and_collect(slave):
    slave.free()
    gc.collect()


# ------------------------------------------------------------------ an exception in every entry point
def test_an_exception_at_instantiation_returns_null_with_the_traceback_in_the_log(faulty, fault, capfd):
    fault("__init__")
    with pytest.raises(SimulationError, match="(?s)cannot instantiate .*injected fault in __init__"):
        Slave(faulty)
    gc.collect()
    err = capfd.readouterr().err
    assert "instance test cannot be instantiated: Traceback" in err and "injected fault in __init__" in err


@pytest.mark.parametrize("entries", [("start",), ("start", "safe_outputs")])
def test_an_exception_at_initialization_is_an_error_and_the_instance_fails_safe(faulty, fault, entries):
    s = Slave(faulty)
    fault(*entries)
    assert s.start(pressure=1.0) == ERROR
    assert traceback_of(s, "start") and all(m.startswith("initialization failed: ") for m in traceback_of(s, "start"))
    if "safe_outputs" in entries:
        assert any(m.startswith("safe outputs: ") for m in traceback_of(s, "safe_outputs"))
    else:
        assert s.get("voltage") == 0.0
    assert s.step() == ERROR  # every step refused
    fault()
    assert s.call("reset") == OK and s.start(pressure=1.0) == OK and s.step() == OK  # reset, and it runs again
    free_and_collect(s)


def test_an_exception_in_do_step_is_an_error_the_voltage_goes_safe_and_steps_wait_for_a_reset(faulty, fault):
    s = running(faulty)
    state = s.fmu.getFMUstate()
    fault("do_step")
    assert s.step(H) == ERROR
    assert any(m.startswith("doStep at t = 0.001 failed: Traceback") for m in traceback_of(s, "do_step"))
    assert s.get("voltage") == 0.0  # gets are allowed after an error
    fault()
    assert s.step(2 * H) == ERROR and "refused" in s.errors()[-1]
    assert s.call("setFMUstate", state) == OK and s.step(H) == OK  # a state from before the error restores it
    free_and_collect(s)


def test_an_exception_taking_over_a_tunable_parameter_refuses_the_step(faulty, fault):
    s = running(faulty)
    fault("apply_params")
    s.set(kp=4.0)
    assert s.step(H) == ERROR
    assert any(m.startswith("doStep at t = 0.001: Traceback") for m in traceback_of(s, "apply_params"))
    fault()
    assert s.step(H) == OK
    free_and_collect(s)


def test_exceptions_in_reset_and_the_fmu_state_calls_are_errors_and_the_state_is_kept(faulty, fault):
    s = running(faulty)
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    s.set(force_ref=20.0)
    assert s.step(H) == OK
    now = (s.get("voltage"), s.get("force_ref"))
    for entry, call in (("get_state", lambda: s.call("getFMUstate")),
                        ("set_state", lambda: s.call("setFMUstate", state)),
                        ("check_state", lambda: s.call("deSerializeFMUstate", blob)),
                        ("reset", lambda: s.call("reset"))):
        fault(entry)
        assert call() == ERROR, entry
        assert traceback_of(s, entry), entry
        fault()
        if entry != "reset":  # a refused restore leaves the values as they were, not the state's
            assert (s.get("voltage"), s.get("force_ref")) == now, entry
    assert s.call("reset") == OK and s.start(pressure=1.0) == OK and s.step() == OK
    free_and_collect(s)


def test_a_slave_that_answers_what_the_runtime_cannot_take_is_refused_naming_what(faulty, fault):
    s = running(faulty)
    fault("bad_message")
    assert s.step(H) == OK  # the step itself went well; the message is reported
    assert s.errors()[-1] == "the Python slave logged a message that is not (status, text)"
    fault("state_type")
    assert s.call("getFMUstate") == ERROR
    assert s.errors()[-1] == "saving the FMU state: get_state did not return bytes"
    fault("bad_status")
    assert s.step(2 * H) == ERROR
    assert s.errors()[-1] == "doStep at t = 0.002 failed: do_step returned 7, not a status 0 (OK) to 3 (Error)"
    assert s.get("voltage") == 0.0  # failed: the valve vents, and steps wait for a reset
    fault()
    assert s.step(3 * H) == ERROR and "refused: doStep at t = 0.002 failed" in s.errors()[-1]
    assert s.call("reset") == OK and s.start(pressure=1.0) == OK and s.step() == OK
    fault("percent")  # 3000 '%' after 0.5 kB of traceback: FMI 2.0's logger takes the message as a format
    assert s.step(H) == ERROR
    assert s.errors()[-1].endswith("RuntimeError: " + "%" * 3000)
    free_and_collect(s)


def test_an_exception_in_close_keeps_the_memory_and_the_host_survives_collection(faulty, fault):
    s = running(faulty)
    messages = s.messages
    fault("close")
    free_and_collect(s)
    assert any("freeing the instance: Traceback" in m and "memory is kept" in m for _, m in messages)
    fault()
    again = running(faulty, "again")  # the process goes on
    free_and_collect(again)


# ------------------------------------------------------------------ states, resources, isolation
def test_garbage_and_truncated_serialized_states_are_errors_in_the_python_runtime(fmus):
    s = running(fmus["controller"])
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    assert b"grindfmu-slave-state-1" in blob  # the slave's part rides inside
    for bad in (blob[:-9], blob[:200], os.urandom(len(blob)), b"GRINDFMU" + bytes(len(blob) - 8)):
        assert s.call("deSerializeFMUstate", bad) == ERROR
    assert s.call("deSerializeFMUstate", blob) != ERROR
    free_and_collect(s)


def test_a_missing_planner_file_is_an_error_at_initialization(fmus, capfd):
    s = Slave(fmus["controller"])
    assert s.start(planner_model="missing.json") == ERROR
    err = capfd.readouterr().err
    assert "initialization failed: parameter planner_model = 'missing.json'" in err and "No such file" in err
    free_and_collect(s)


def test_instantiation_imports_the_model_code_once_per_process(fmus):
    first = Slave(fmus["controller"], name="first")
    package = next(m for m in sys.modules if m.startswith("_grindfmu_GrindingController_") and "." not in m)
    module = sys.modules[f"{package}.controller.slave"]
    second = Slave(fmus["controller"], name="second")
    assert sys.modules[f"{package}.controller.slave"] is module  # not executed again
    first.free()
    second.free()
    third = Slave(fmus["controller"], name="third")  # after the library was unloaded and loaded again
    assert sys.modules[f"{package}.controller.slave"] is module
    third.free()


RSS_CYCLES = r'''
import gc, sys
sys.path.insert(0, sys.argv[2])
from fmi_harness import Slave
def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
def cycle(k):
    s = Slave(sys.argv[1], name=f"c{k}", logging_on=False)
    s.start(pressure=1.0)
    for j in range(5):
        s.set(force_ref=40.0, pressure=1.0)
        s.step(j * 1e-3)
    s.fmu.getFMUstate()
    s.free()
for k in range(30):
    cycle(k)
gc.collect()
before = rss_mb()
for k in range(300):
    cycle(k)
gc.collect()
print(before, rss_mb())
'''


@pytest.mark.slow
def test_300_instantiate_and_free_cycles_grow_memory_by_less_than_10_MB(fmus):
    result = subprocess.run([sys.executable, "-c", RSS_CYCLES, str(fmus["controller"]),
                             str(Path(__file__).parent)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    before, after = map(float, result.stdout.split())
    assert after - before < 10.0, (before, after)


def test_two_threads_stepping_their_own_instances_give_exactly_the_sequential_results(loop_fmus):
    cases = [get_case("step"), get_case("multisine")]
    sequential = [cosimulate(loop_fmus, case.signals, 0.6) for case in cases]
    results = [None, None]

    def run(k):
        results[k] = cosimulate(loop_fmus, cases[k].signals, 0.6)
    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == sequential


# ------------------------------------------------------------------ hosts without Python
@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    folder = tmp_path_factory.mktemp("native")
    return {model: unzip(path, folder / model) for model, path in fmus.items()}


@pytest.fixture(scope="module")
def master(unzipped, tmp_path_factory):
    return compile_master(tmp_path_factory.mktemp("master"))


@pytest.fixture(scope="module")
def fmpy_force(loop_fmus):
    return cosimulate(loop_fmus, get_case("step").signals, 2.0)["force"][-1]


@pytest.mark.parametrize("thread", [False, True], ids=["main thread", "second thread"])
def test_the_native_c_master_runs_the_python_fmus_without_any_python_setup(master, unzipped, fmpy_force, thread):
    run = run_master(master, unzipped["controller"], unzipped["plant"], thread=thread)
    assert run.libpython_loaded  # by the FMUs' runtime, in a process that started without it
    assert "libpython" not in subprocess.run(["ldd", str(master)], capture_output=True, text=True).stdout
    assert abs(run.force - fmpy_force) <= 1e-9


def test_without_its_record_the_runtime_finds_a_system_libpython_by_name(master, loop_fmus, fmpy_force, tmp_path):
    if not Path("/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0").exists():
        pytest.skip("this machine has no system libpython3.11")  # pragma: no cover
    bare = {m: unzip(p, tmp_path / m) for m, p in loop_fmus.items()}
    for folder in bare.values():
        (folder / "resources" / "python_runtime.txt").unlink()
    assert abs(run_master(master, bare["controller"], bare["plant"]).force - fmpy_force) <= 1e-9


def test_a_library_that_is_not_python_is_skipped(master, unzipped, fmpy_force):
    env = {"PATH": "/usr/bin:/bin", "GRINDFMU_PYTHON_LIBRARY": "libm.so.6"}  # it falls back to the recorded one
    run = run_master(master, unzipped["controller"], unzipped["plant"], env=env)
    assert abs(run.force - fmpy_force) <= 1e-9


def test_a_python_older_than_3_10_is_skipped(master, unzipped, fmpy_force, tmp_path):
    """A library with every function the runtime resolves, whose Py_GetVersion says 3.9: it falls back."""
    names = re.findall(r"API\((\w+)\)", (ROOT / "fmu_src" / "runtime" / "backend_python.c").read_text())
    assert "Py_GetVersion" in names and len(names) > 40
    stub = tmp_path / "old_python.c"
    stub.write_text("".join(f"void {n}(void) {{}}\n" for n in names if n != "Py_GetVersion")
                    + 'const char *Py_GetVersion(void) { return "3.9.18 (a stub)"; }\n')
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(tmp_path / "libpython3.9.so"), str(stub)], check=True)
    env = {"PATH": "/usr/bin:/bin", "GRINDFMU_PYTHON_LIBRARY": str(tmp_path / "libpython3.9.so")}
    assert abs(run_master(master, unzipped["controller"], unzipped["plant"], env=env).force - fmpy_force) <= 1e-9


def test_a_pythonhome_without_a_standard_library_fails_the_instantiation_naming_it(master, unzipped):
    env = {"PATH": "/usr/bin:/bin", "PYTHONHOME": "/nonexistent"}
    with pytest.raises(SimulationError, match=r"cannot be instantiated: the standard library of Python 3\.\d+ \(\S+\) "
                                              r"is not where it should be \(/nonexistent/lib/python3\.\d+/os\.py\); "
                                              "set PYTHONHOME to that Python's prefix"):
        run_master(master, unzipped["controller"], unzipped["plant"], env=env)


def test_a_python_fmu_rebuilt_from_its_sources_with_the_documented_commands_is_byte_identical_or_runs_the_same(
        fmus, master, fmpy_force, tmp_path):
    gcc_built = {}
    for model, fmu in fmus.items():
        folder = unzip(fmu, tmp_path / model)
        readme = (folder / "sources" / "README.txt").read_text()
        commands = [line.strip() for line in readme.splitlines() if line.strip().startswith("gcc ")]
        assert commands == [gcc_command(model)]
        binary = folder / "binaries" / "linux64" / f"{MODELS[model].name}.so"
        original = binary.read_bytes()
        binary.unlink()
        run_compiler(documented_zig_command(readme, "linux64"), folder, model)
        assert binary.read_bytes() == original
        entries = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
        assert pack_fmu(entries, tmp_path / "rebuilt" / Path(fmu).name).read_bytes() == Path(fmu).read_bytes()
        gcc_built[model] = unzip(fmu, tmp_path / "gcc" / model)  # the importer's own compiler
        (gcc_built[model] / "binaries" / "linux64" / binary.name).unlink()
        subprocess.run(shlex.split(commands[0]), cwd=gcc_built[model], check=True)
    assert abs(run_master(master, gcc_built["controller"], gcc_built["plant"]).force - fmpy_force) <= 1e-9


@pytest.mark.parametrize("model", list(MODELS))
def test_the_binary_links_no_libpython_exports_only_fmi2_and_needs_no_execution_tool(fmus, model, tmp_path):
    binary, ldd = binary_in(fmus[model], MODELS[model].name, tmp_path)
    assert "libpython" not in ldd
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(binary)], capture_output=True, text=True).stdout
    assert not re.search(r"\bPy", undefined)  # every CPython function is looked up at run time
    exported = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True).stdout
    functions = [line.split()[-1] for line in exported.splitlines() if " T " in line]
    assert len(functions) == 34 and all(f.startswith("fmi2") for f in functions)
    cs = read_model_description(str(fmus[model])).coSimulation
    assert cs.needsExecutionTool is False and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate


# ------------------------------------------------------------------ other masters
# (libcosim runs them from the SSP package: tests/test_ssp.py)
def _loop_connections():
    return (("controller", "voltage", "plant", "voltage"), ("plant", "pressure", "controller", "pressure"),
            ("plant", "force", "controller", "force"))


def test_ecos_runs_the_python_fmus_to_the_fmpy_steady_state(loop_fmus, fmpy_force):
    from ecospy import EcosSimulation, EcosSimulationStructure
    structure = EcosSimulationStructure()
    for name, path in loop_fmus.items():
        structure.add_model(name, str(path))
    for src, out, dst, inp in _loop_connections():
        structure.make_real_connection(f"{src}::{out}", f"{dst}::{inp}")
    sim = EcosSimulation(structure=structure, step_size=1e-3)
    try:
        sim.init()
        sim.step()  # force_ref = 0 at t = 0, 40 N after (the case's step)
        sim.set_real("controller::force_ref", 40.0)
        sim.step(1999)
        force = sim.get_real("plant::force")
    finally:
        sim.terminate()
        sim.free()
    assert abs(force - fmpy_force) <= 0.1  # ecos steps in parallel (Jacobi): the seal sticks some 10 mN apart
