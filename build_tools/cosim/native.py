"""The project's native C master (``native_master.c``): build it, run two FMUs in it, read its report.

It is the stand-in for a third-party native host: a C program that ``dlopen``s the
two FMUs and runs the 40 N step in the Gauss-Seidel order of :mod:`build_tools.cosim.master`,
with no Python of its own. The benchmark measures the FMUs in it, and the tests run
the Python-backed FMUs in it with an empty environment.
"""
from __future__ import annotations

import dataclasses
import re
import subprocess
import zipfile
from collections.abc import Mapping
from pathlib import Path

from grindfmu.build_tools.errors import BuildError, SimulationError
from grindfmu.build_tools.export.sources import FMI_HEADER_DIR

MASTER_SOURCE = Path(__file__).parent / "native_master.c"
#: the environment of a host that knows nothing of Python
BARE_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}


@dataclasses.dataclass(frozen=True)
class NativeRun:
    """What the native master reports about one run."""

    force: float                #: final contact force [N]
    loop_us: float              #: cost of one communication step of the loop [us]
    controller_us: float        #: cost of the controller's set inputs, doStep, get outputs [us]
    libpython_loaded: bool      #: whether libpython was mapped into the process at the end
    stdout: str


def compile_master(folder: str | Path, fmi_headers: str | Path = FMI_HEADER_DIR) -> Path:
    """Compile the native master into ``folder/master``, with the FMI 2.0 and 3.0 headers in ``fmi_headers``."""
    master = Path(folder) / "master"
    master.parent.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(fmi_headers), "-o", str(master),
                             str(MASTER_SOURCE), "-ldl", "-lm", "-lpthread"], capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"gcc could not build the native master:\n{result.stderr.strip()}")
    return master


def unzip_fmus(fmus: Mapping[str, str | Path], folder: str | Path) -> dict[str, Path]:
    """Extract each FMU into ``folder/<name>``; returns name -> folder."""
    out = {}
    for name, path in fmus.items():
        target = Path(folder) / name
        with zipfile.ZipFile(path) as z:
            z.extractall(target)
        out[name] = target
    return out


def run_master(master: str | Path, controller: str | Path, plant: str | Path, *, stop_time: float = 2.0,
               step: float = 1e-3, thread: bool = False, env: Mapping[str, str] | None = None,
               timeout: float = 300.0) -> NativeRun:
    """Run the 40 N step of two unzipped FMUs in the native master.

    Parameters
    ----------
    thread : bool
        Run the loop in a second host thread, one the FMUs have never seen.
    env : mapping, optional
        The process environment; :data:`BARE_ENVIRONMENT` if omitted.
    """
    result = subprocess.run([str(master), str(controller), str(plant), repr(stop_time), repr(step),
                             *(["thread"] if thread else [])], capture_output=True, text=True, timeout=timeout,
                            env=dict(BARE_ENVIRONMENT if env is None else env))
    if result.returncode != 0:
        raise SimulationError(f"the native master failed: {(result.stderr or result.stdout).strip()[-2000:]}")

    def number(label: str) -> float:
        return float(re.search(rf"^{label} = (\S+)", result.stdout, re.M).group(1))
    return NativeRun(force=number("force"), loop_us=number("us per step"),
                     controller_us=number("controller us per step"),
                     libpython_loaded="libpython: loaded" in result.stdout, stdout=result.stdout)
