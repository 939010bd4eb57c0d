"""Every lifecycle a host can impose on the embedded-Python runtime (fmu_src/runtime/README.md, "Lifecycles").

The hosts are small C and C++ programs (tests/hosts/), compiled here with gcc and g++:
``embedded_python_host`` and ``static_destructor_host`` link libpython and run an interpreter of their own,
``native_host`` has no Python at all, so the FMU's runtime starts one itself. Each runs the controller's
40 N step for a few samples and prints what every call returned; the tests read that and the exit status.
"""
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from fmi_harness import unzip

from grindfmu.build_tools.cosim.native import BARE_ENVIRONMENT
from grindfmu.build_tools.export.python_fmu import build_fmu
from grindfmu.build_tools.export.sources import FMI_HEADER_DIR

pytestmark = pytest.mark.integration

HOSTS = Path(__file__).parent / "hosts"
OK, ERROR = 0, 3
#: what the runtime logs for a call that needs the interpreter after the host finalized it
FINALIZED = "the Python interpreter of this process has been finalized"
#: resident memory a host may gain over 90 more host threads after the first 10 [kB]
THREAD_GROWTH_KB = 64
#: ... and over the 150 dlopen cycles after the first 100: each instance leaves garbage that Python's collector frees
#: in its own time, and the allocator's arenas settle over the first hundred cycles (680 kB at 100, 870 kB at 400,
#: measured); after that a cycle costs some 0.6 kB. A library that kept its bootstrap for every load grew by 3.6 kB a
#: cycle, 540 kB over these 150
CYCLE_GROWTH_KB = 192


def _compile(compiler, source, target, *, python):
    flags = ["-O1", "-Wall", "-Wextra", "-Werror", "-I", str(FMI_HEADER_DIR)]
    libraries = ["-ldl", "-lpthread"]
    if python:
        libdir = sysconfig.get_config_var("LIBDIR")
        flags += ["-I", sysconfig.get_paths()["include"]]
        libraries = [f"-L{libdir}", f"-lpython{sysconfig.get_python_version()}", f"-Wl,-rpath,{libdir}", *libraries]
    command = [compiler, *(["-std=c99"] if compiler == "gcc" else []), *flags, "-o", str(target), str(source),
               *libraries, "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return target


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hosts")
    return {"embedded": _compile("gcc", HOSTS / "embedded_python_host.c", folder / "embedded", python=True),
            "static": _compile("g++", HOSTS / "static_destructor_host.cpp", folder / "static", python=True),
            "native": _compile("gcc", HOSTS / "native_host.c", folder / "native", python=False)}


@pytest.fixture(scope="module")
def controller(fmus, tmp_path_factory):
    """The Python-backed controller FMU, unzipped."""
    return unzip(fmus["controller"], tmp_path_factory.mktemp("controller") / "GrindingController")


#: the environment of the hosts with an interpreter of their own: where its standard library is
WITH_PYTHON = {**BARE_ENVIRONMENT, "PYTHONHOME": sys.base_prefix}


def run(*command, env=BARE_ENVIRONMENT, timeout=120):
    return subprocess.run([str(c) for c in command], capture_output=True, text=True, timeout=timeout, env=env)


def printed(result, label):
    """The numbers the host printed after ``label``."""
    return [float(m) for m in re.findall(rf"^{label} (\S+)$", result.stdout, re.M)]


def statuses(result):
    return dict(re.findall(r"^(doStep|setReal|getReal|getFMUstate|reset|terminate) (\d+)$", result.stdout, re.M))


@pytest.fixture(scope="module")
def reference(hosts, controller):
    """The voltage after the hosts' 50 samples, in a plain run of the native host."""
    result = run(hosts["native"], "atexit", controller)
    assert result.returncode == 0, result.stderr[-3000:]
    return printed(result, "voltage")[0]


# ------------------------------------------------------------------ the host's interpreter is finalized
@pytest.mark.parametrize("mode", ["finalize", "atexit", "py_exit"])
def test_after_the_host_finalized_its_python_every_call_is_an_error_and_terminate_and_free_are_clean(
        hosts, controller, reference, mode):
    result = run(hosts["embedded"], controller, mode, env=WITH_PYTHON)
    assert result.returncode == 0, (result.returncode, result.stderr[-3000:])
    assert printed(result, "voltage") == [reference]  # the host's interpreter ran the model before
    assert statuses(result) == {"doStep": str(ERROR), "setReal": str(ERROR), "getReal": str(ERROR),
                                "getFMUstate": str(ERROR), "reset": str(ERROR), "terminate": str(OK)}
    assert "freed" in result.stdout.splitlines()
    for function in ("fmi2DoStep", "fmi2SetReal", "fmi2GetReal", "fmi2GetFMUstate", "fmi2Reset"):
        assert f"{function}: {FINALIZED}" in result.stderr, function
    # two new instances, each refused (the first refusal must not keep the runtime's load lock: a hang)
    assert result.stdout.splitlines()[-2:] == ["instantiate refused"] * 2
    assert result.stderr.count(f"GrindingController cannot be instantiated: {FINALIZED}") == 2 * 2  # logger, stderr


def test_a_host_that_starts_a_new_interpreter_instantiates_in_it_and_the_old_instance_stays_refused(
        hosts, controller, reference):
    result = run(hosts["embedded"], controller, "reinitialize", env=WITH_PYTHON)
    assert result.returncode == 0, (result.returncode, result.stderr[-3000:])
    assert statuses(result) == {"doStep": str(ERROR)} and f"fmi2DoStep: {FINALIZED}" in result.stderr
    assert printed(result, "voltage") == [reference, reference]  # before, and in the new interpreter


def test_a_cpp_static_destructor_frees_a_python_backed_instance_after_py_exit_and_the_host_exits_0(
        hosts, controller, reference):
    result = run(hosts["static"], controller, env=WITH_PYTHON)
    assert result.returncode == 0, (result.returncode, result.stderr[-3000:])
    assert printed(result, "voltage") == [reference]
    assert "destructor: terminate 0, freed" in result.stdout


@pytest.mark.parametrize("host", ["embedded", "native"])
def test_a_host_that_never_frees_its_instance_exits_cleanly(hosts, controller, reference, host):
    if host == "embedded":
        result = run(hosts[host], controller, "never_free", env=WITH_PYTHON)
    else:
        result = run(hosts[host], "never_free", controller)
    assert result.returncode == 0, (result.returncode, result.stderr[-3000:])
    assert printed(result, "voltage") == [reference]


def test_a_native_host_frees_from_atexit_in_the_interpreter_the_runtime_started(hosts, controller, reference):
    result = run(hosts["native"], "atexit", controller)
    assert result.returncode == 0 and "atexit: terminate 0, freed" in result.stdout, result.stderr[-3000:]


SCRIPT_WITHOUT_FREE = r'''
import sys
sys.path.insert(0, sys.argv[2])
from fmi_harness import Slave
s = Slave(sys.argv[1])
assert s.start(force_ref=40.0, pressure=1.0) == 0 and s.step() == 0
raise RuntimeError("the script fails, and its instance is never freed")
'''


def test_an_fmpy_script_that_fails_without_freeing_exits_with_its_own_error(fmus):
    result = subprocess.run([sys.executable, "-c", SCRIPT_WITHOUT_FREE, str(fmus["controller"]),
                             str(Path(__file__).parent)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, (result.returncode, result.stderr[-3000:])  # not a signal
    assert result.stderr.rstrip().endswith("RuntimeError: the script fails, and its instance is never freed")


# ------------------------------------------------------------------ dlclose, fork, threads
def test_250_dlclose_and_dlopen_cycles_give_the_same_results_and_do_not_leak(hosts, controller, reference):
    result = run(hosts["native"], "cycles", controller, 250, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert printed(result, "voltage") == [reference] * 250
    (after_100,), (after_250,) = printed(result, "rss100"), printed(result, "rss")
    assert after_250 - after_100 <= CYCLE_GROWTH_KB, (after_100, after_250)


@pytest.mark.parametrize("mode", ["fork", "fork_busy"])
def test_a_forked_child_steps_its_copy_of_the_instance_as_the_parent_does(hosts, controller, mode):
    """fork_busy forks while a second host thread is inside the FMU (it may hold the GIL)."""
    result = run(hosts["native"], mode, controller, timeout=60)
    assert result.returncode == 0, result.stderr[-3000:]
    assert printed(result, "child status") == [0.0]
    assert printed(result, "child voltage") == printed(result, "parent voltage") != []


FORK_SCRIPT = r'''
import multiprocessing, sys
sys.path.insert(0, sys.argv[2])
from fmi_harness import Slave
def steps(s, first, n):
    for k in range(first, first + n):
        s.set(force_ref=40.0, pressure=1.0 + 0.001 * k)
        assert s.step(k * 1e-3) == 0
    return s.get("voltage")
def child(s, queue):
    queue.put(steps(s, 50, 50))
if __name__ == "__main__":
    context = multiprocessing.get_context("fork")
    s = Slave(sys.argv[1])
    s.start(force_ref=40.0, pressure=1.0)
    steps(s, 0, 50)
    queue = context.Queue()
    p = context.Process(target=child, args=(s, queue))
    p.start()
    print(queue.get(timeout=60), steps(s, 50, 50), p.join(60) or p.exitcode)
'''


def test_a_multiprocessing_fork_of_an_fmpy_host_steps_the_instance_in_the_child(fmus):
    result = subprocess.run([sys.executable, "-c", FORK_SCRIPT, str(fmus["controller"]),
                             str(Path(__file__).parent)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    child, parent, exitcode = result.stdout.split()
    assert child == parent and exitcode == "0"


UNLOAD_THEN_FORK_SCRIPT = r'''
import os, sys
sys.path.insert(0, sys.argv[2])
from fmi_harness import Slave
s = Slave(sys.argv[1])
s.start(force_ref=40.0, pressure=1.0)
assert s.step(0.0) == 0
s.free()  # fmi2FreeInstance and fmpy's dlclose of the library
pid = os.fork()  # runs every fork hook still registered
if pid == 0:
    os._exit(7)
print(os.waitpid(pid, 0)[1] >> 8)
'''


def test_a_host_that_forks_after_unloading_the_fmu_runs_no_hook_of_the_unloaded_library(fmus):
    """The runtime's fork hooks go with the library (ecos's fmilib forks after fmpy freed an FMU)."""
    result = subprocess.run([sys.executable, "-c", UNLOAD_THEN_FORK_SCRIPT, str(fmus["controller"]),
                             str(Path(__file__).parent)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, (result.returncode, result.stderr[-3000:])  # -11: a hook in unmapped memory
    assert result.stdout.split() == ["7"]


def test_host_threads_that_exit_holding_kept_thread_states_leave_the_others_going(hosts, controller):
    result = run(hosts["native"], "thread_exit", controller)
    assert result.returncode == 0, result.stderr[-3000:]
    sequential = run(hosts["native"], "sequential", controller)
    assert printed(result, "voltage") == printed(sequential, "voltage") != []
    (after_10,), (after_100,) = printed(result, "rss10"), printed(result, "rss")
    assert after_100 - after_10 <= THREAD_GROWTH_KB, (after_10, after_100)  # the exited threads' states go


# ------------------------------------------------------------------ two builds, two Python minors
@pytest.fixture(scope="module")
def other_minor(tmp_path_factory):
    """A second controller build (its own package) that records another Python minor, one not on this machine."""
    folder = tmp_path_factory.mktemp("other_minor")
    fmu = build_fmu("controller", folder, modules={"other_build.py": b'"""Another build of the FMU."""\n'})
    unzipped = unzip(fmu, folder / "GrindingController")
    (unzipped / "resources" / "python_runtime.txt").write_text(
        "version=3.13\nlibrary=/nonexistent/lib/libpython3.13.so.1.0\nhome=/nonexistent\n")
    return unzipped


@pytest.mark.parametrize("first", ["recorded minor first", "other minor first"])
def test_two_fmus_built_by_different_python_minors_run_in_the_one_interpreter_of_the_process(
        hosts, controller, other_minor, reference, first):
    order = (controller, other_minor) if first == "recorded minor first" else (other_minor, controller)
    result = run(hosts["native"], "two", *order)
    assert result.returncode == 0, result.stderr[-3000:]
    assert printed(result, "voltage") == printed(result, "second voltage") == [reference]
    assert printed(result, "libpythons") == [1.0]  # the first FMU's Python; the second joins it
