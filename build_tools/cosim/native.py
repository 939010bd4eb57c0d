"""The project's native C master (``native_master.c``): build it, run two FMUs in it, read its report.

It is the stand-in for a third-party native host: a C program that loads the two FMUs
(``dlopen``, ``LoadLibrary``) and runs the 40 N step, or any case's inputs, in the
Gauss-Seidel order of :mod:`build_tools.cosim.master`, with no Python of its own. The
benchmark measures the FMUs in it, and the tests run the Python-backed FMUs in it with an
empty environment. It is compiled with ``zig cc`` for this machine or for another platform
(:data:`MASTER_TARGETS`), and the other platforms' builds run here under their emulators
(:func:`emulator`: ``wine`` for Windows, ``qemu-aarch64`` for aarch64 Linux).
"""
from __future__ import annotations

import dataclasses
import os
import re
import shlex
import shutil
import struct
import subprocess
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from grindfmu.build_tools.cosim.system import EXPERIMENT_INPUTS
from grindfmu.build_tools.errors import BuildError, SimulationError
from grindfmu.build_tools.export.fmus import cache_root
from grindfmu.build_tools.export.sources import FMI_HEADER_DIR, PLATFORMS, host_platform, os_of, run_compiler

MASTER_SOURCE = Path(__file__).parent / "native_master.c"
#: the environment of a host that knows nothing of Python
BARE_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}
#: platform (FMI 3.0's name) -> the ``zig cc`` target of the master built for it
MASTER_TARGETS = PLATFORMS[3]
#: the columns of the master's series file (``series=FILE``): the controller's outputs, then the plant's
SERIES_COLUMNS = ("voltage", "pressure_ref", "cylinder_force_ref", "pressure", "force", "position", "cylinder_force")
#: where the aarch64 C library of Debian's libc6-arm64-cross is (qemu-aarch64 -L)
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"


@dataclasses.dataclass(frozen=True)
class NativeRun:
    """What the native master reports about one run."""

    force: float                #: final contact force [N]
    loop_us: float              #: cost of one communication step of the loop [us]
    controller_us: float        #: cost of the controller's set inputs, doStep, get outputs [us]
    libpython_loaded: bool      #: whether libpython was mapped into the process at the end
    stdout: str
    stderr: str = ""            #: the FMUs' log messages


def compile_master(folder: str | Path, fmi_headers: str | Path = FMI_HEADER_DIR, platform: str | None = None) -> Path:
    """Compile the native master with ``zig cc`` into ``folder/master`` (``master.exe`` for Windows).

    Parameters
    ----------
    fmi_headers : path
        The folder of the FMI 2.0 and 3.0 headers.
    platform : str, optional
        The platform it runs on, by FMI 3.0's name (:data:`MASTER_TARGETS`); this machine's if None.
    """
    platform = platform or host_platform(3)
    if platform not in MASTER_TARGETS:
        raise BuildError(f"no native master for {platform}; choose one of {', '.join(MASTER_TARGETS)}")
    windows = os_of(platform) == "windows"
    master = Path(folder) / ("master.exe" if windows else "master")
    master.parent.mkdir(parents=True, exist_ok=True)
    libraries = "-lm -lpthread" if windows else "-ldl -lm -lpthread"
    command = (f"python -m ziglang cc -target {MASTER_TARGETS[platform]} -std=c99 -O2 -Wall -Wextra "
               f"-I {shlex.quote(str(fmi_headers))} -o {master.name} {shlex.quote(str(MASTER_SOURCE))} {libraries}")
    run_compiler(command, master.parent, f"the native master for {platform}")
    return master


def emulator(platform: str | None) -> tuple[str, ...]:
    """The command prefix that runs a program of ``platform`` here: none for this machine's, ``wine`` for
    Windows, ``qemu-aarch64`` with Debian's aarch64 C library for aarch64 Linux (BuildError if missing)."""
    if platform is None or platform == host_platform(3):
        return ()
    tools = {"x86_64-windows": (("wine",), "wine (apt-get install wine64)"),
             "aarch64-linux": (("qemu-aarch64", "-L", AARCH64_SYSROOT),
                               "qemu-aarch64 and an aarch64 C library (apt-get install qemu-user libc6-arm64-cross)")}
    if platform not in tools:
        raise BuildError(f"{platform} programs cannot run on this machine")
    command, install = tools[platform]
    if shutil.which(command[0]) is None or (platform == "aarch64-linux" and not Path(AARCH64_SYSROOT).is_dir()):
        raise BuildError(f"running {platform} programs here needs {install}")
    return command


def emulator_environment(platform: str | None, env: Mapping[str, str]) -> dict[str, str]:
    """``env`` with what the emulator of ``platform`` needs: wine's prefix (in grindfmu's cache unless
    ``$WINEPREFIX`` is set), its debug output off, and no Mono or Gecko installer."""
    env = dict(env)
    if platform is not None and os_of(platform) == "windows":
        env.setdefault("WINEPREFIX", os.environ.get("WINEPREFIX") or str(cache_root() / "wine"))
        env.setdefault("WINEDEBUG", "-all")
        env.setdefault("WINEDLLOVERRIDES", "mscoree,mshtml=")
        env.setdefault("HOME", os.environ.get("HOME", "/tmp"))
    return env


def write_inputs(path: str | Path, signals: Callable[[float], Mapping[str, float]], stop_time: float,
                 step: float) -> Path:
    """The master's input file (``input=FILE``): the experiment inputs at every communication point,
    as the 16 hex digits of their IEEE-754 bits (exact in any C library), the times of
    :meth:`build_tools.cosim.master.ClosedLoop.run`."""
    n = int(round(stop_time / step)) + 1
    lines = [" ".join(EXPERIMENT_INPUTS)]
    for k in range(n):
        values = signals(k * step)
        lines.append(" ".join(struct.pack(">d", float(values.get(name, 0.0))).hex() for name in EXPERIMENT_INPUTS))
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def read_series(path: str | Path) -> dict[str, list[float]]:
    """The master's series file (``series=FILE``), column name -> values."""
    lines = Path(path).read_text().split("\n")
    if tuple(lines[0].split()) != SERIES_COLUMNS:
        raise SimulationError(f"{path} is not a series of the native master")
    rows = [[struct.unpack(">d", bytes.fromhex(word))[0] for word in line.split()] for line in lines[1:] if line]
    return {name: [row[j] for row in rows] for j, name in enumerate(SERIES_COLUMNS)}


def unzip_fmus(fmus: Mapping[str, str | Path], folder: str | Path) -> dict[str, Path]:
    """Extract each FMU into ``folder/<name>``; returns name -> folder."""
    out = {}
    for name, path in fmus.items():
        target = Path(folder) / name
        with zipfile.ZipFile(path) as z:
            z.extractall(target)
        out[name] = target
    return out


def master_command(master: str | Path, controller: str | Path, plant: str | Path, *, stop_time: float = 2.0,
                   step: float = 1e-3, thread: bool = False, inputs: str | Path | None = None,
                   series: str | Path | None = None, profile: bool = False, platform: str | None = None) -> list[str]:
    """The command line of a run of the native master (see :func:`run_master`), its emulator first."""
    options = [*(["thread"] if thread else []), *(["profile"] if profile else []),
               *([f"input={inputs}"] if inputs is not None else []),
               *([f"series={series}"] if series is not None else [])]
    return [*emulator(platform), str(master), str(controller), str(plant), repr(stop_time), repr(step), *options]


def run_master(master: str | Path, controller: str | Path, plant: str | Path, *, stop_time: float = 2.0,
               step: float = 1e-3, thread: bool = False, env: Mapping[str, str] | None = None,
               timeout: float = 300.0, inputs: str | Path | None = None, series: str | Path | None = None,
               platform: str | None = None, prefix: Sequence[str] = ()) -> NativeRun:
    """Run the 40 N step (or the inputs of a file) of two unzipped FMUs in the native master.

    Parameters
    ----------
    thread : bool
        Run the loop in a second host thread, one the FMUs have never seen.
    env : mapping, optional
        The process environment; :data:`BARE_ENVIRONMENT` if omitted.
    inputs : path, optional
        An input file (:func:`write_inputs`) instead of the 40 N step.
    series : path, optional
        Where the master writes every step's outputs (:func:`read_series`).
    platform : str, optional
        The platform ``master`` was compiled for (:func:`compile_master`); run under its :func:`emulator`.
    prefix : sequence of str
        A command the run goes under (``strace``, ``valgrind``, ...).
    """
    command = master_command(master, controller, plant, stop_time=stop_time, step=step, thread=thread,
                             inputs=inputs, series=series, platform=platform)
    result = subprocess.run([*prefix, *command], capture_output=True, text=True, timeout=timeout,
                            env=emulator_environment(platform, BARE_ENVIRONMENT if env is None else env))
    if result.returncode != 0:
        raise SimulationError(f"the native master failed: {(result.stderr or result.stdout).strip()[-2000:]}")

    def number(label: str) -> float:
        return float(re.search(rf"^{label} = (\S+)", result.stdout, re.M).group(1))
    return NativeRun(force=number("force"), loop_us=number("us per step"),
                     controller_us=number("controller us per step"),
                     libpython_loaded="libpython: loaded" in result.stdout, stdout=result.stdout,
                     stderr=result.stderr)
