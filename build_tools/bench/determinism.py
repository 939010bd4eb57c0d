"""HIL determinism of the C twins, measured: what every ``doStep`` costs, and that none allocates or calls the OS.

A HIL target runs the controller in a fixed-period task: what matters there is the worst
``doStep``, not the mean, and a step must neither allocate (a heap lock, fragmentation)
nor enter the kernel. For each experiment case, run for :data:`STOP_TIME` in the native
C master (:mod:`build_tools.cosim.native`, option ``profile``: no clock read in its loop),
this module measures the C twins

* the instructions of every ``doStep`` of each FMU, counted by valgrind's callgrind
  (collection only inside ``fmi2DoStep``/``fmi3DoStep``, one dump after each call): the
  mean and the worst per FMU; instruction counts, unlike times, do not depend on the
  machine's load;
* the heap allocations between the first and the last ``doStep`` (``set``/``get`` included),
  counted by ``alloc_counter.c`` beside this file, preloaded with ``LD_PRELOAD``;
* the system calls between the first and the last ``doStep``, from ``strace -f`` between the
  two marker lines the master writes around its loop.

Linux only (valgrind, strace and LD_PRELOAD are).
"""
from __future__ import annotations

import dataclasses
import shlex
import shutil
import statistics
import subprocess
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.cosim.native import (
    BARE_ENVIRONMENT,
    compile_master,
    master_command,
    unzip_fmus,
    write_inputs,
)
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.errors import BuildError, SimulationError
from grindfmu.build_tools.experiments.cases import CASES, get_case
from grindfmu.build_tools.export.fmus import fmus_for
from grindfmu.build_tools.export.sources import run_compiler

#: simulated time of each case [s]
STOP_TIME = 20.0
#: the allocation counter, preloaded into the master
COUNTER_SOURCE = Path(__file__).parent / "alloc_counter.c"
#: the lines the master writes around its loop in profile mode (build_tools/cosim/native_master.c)
MARKERS = ("master: first doStep", "master: last doStep done")


@dataclasses.dataclass(frozen=True)
class StepCost:
    """The instructions of every ``doStep`` of one FMU over one run."""

    counts: tuple[int, ...]

    @property
    def mean(self) -> float:
        return statistics.fmean(self.counts)

    @property
    def worst(self) -> int:
        return max(self.counts)

    @property
    def ratio(self) -> float:
        """worst / mean"""
        return self.worst / self.mean


@dataclasses.dataclass(frozen=True)
class CaseDeterminism:
    """What one case's run measured."""

    case: str
    stop_time: float
    costs: dict[str, StepCost]       #: component -> its doSteps' instructions
    allocations: int                 #: heap allocations between the first and the last doStep
    system_calls: tuple[str, ...]    #: strace's lines between the first and the last doStep


def _tool(name: str, install: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise BuildError(f"measuring the doSteps needs {name} (apt-get install {install})")
    return path


def compile_counter(folder: str | Path) -> Path:
    """Compile :data:`COUNTER_SOURCE` into ``folder/alloc_counter.so`` with zig cc."""
    run_compiler(f"python -m ziglang cc -target x86_64-linux-gnu.2.17 -std=c99 -O2 -shared -fPIC "
                 f"-o alloc_counter.so {shlex.quote(str(COUNTER_SOURCE))}", folder, "the allocation counter")
    return Path(folder) / "alloc_counter.so"


def _run(command: list[str], what: str, env: Mapping[str, str] | None = None) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, env=dict(env or BARE_ENVIRONMENT))
    if result.returncode != 0:
        raise SimulationError(f"{what} failed: {(result.stderr or result.stdout).strip()[-2000:]}")
    return result


def instruction_counts(command: list[str], fmi_version: int, n_steps: int, out: Path) -> dict[str, StepCost]:
    """Run the master's ``command`` under callgrind; the instructions of each doStep of each FMU.

    The loop steps the controller, then the plant (not at the last row): the dumps alternate,
    ``2 n - 1`` of them for ``n`` communication points.
    """
    function = f"fmi{fmi_version}DoStep"
    _run([_tool("valgrind", "valgrind"), "--tool=callgrind", f"--callgrind-out-file={out}", "--combine-dumps=yes",
          "--dump-instr=no", "--collect-atstart=no", f"--toggle-collect={function}", f"--dump-after={function}",
          *command], "valgrind")
    counts, trigger = [], ""
    with open(out) as f:
        for line in f:
            if line.startswith("desc: Trigger:"):
                trigger = line
            elif line.startswith("totals:") and "--dump-after" in trigger:
                counts.append(int(line.split()[1]))
    out.unlink()
    if len(counts) != 2 * n_steps - 1:
        raise SimulationError(f"callgrind dumped {len(counts)} doSteps, not the {2 * n_steps - 1} of the loop")
    return {CONTROLLER: StepCost(tuple(counts[0::2])), PLANT: StepCost(tuple(counts[1::2]))}


def allocations(command: list[str], counter: Path, env: Mapping[str, str] | None = None) -> int:
    """The heap allocations between the first and the last doStep of the master's ``command``
    (``env``: more environment variables of the run)."""
    result = _run(command, "the master with the allocation counter",
                  {**BARE_ENVIRONMENT, **(env or {}), "LD_PRELOAD": str(counter)})
    for line in result.stdout.splitlines():
        if line.startswith("allocations in the loop = "):
            return int(line.split("=")[1])
    raise SimulationError("the master did not find the allocation counter")


def system_calls(command: list[str], out: Path) -> tuple[str, ...]:
    """strace's lines between the master's two markers: the system calls of the loop."""
    _run([_tool("strace", "strace"), "-f", "-qq", "-o", str(out), *command], "strace")
    lines = out.read_text().splitlines()
    out.unlink()
    starts = [i for i, line in enumerate(lines) if MARKERS[0] in line]
    ends = [i for i, line in enumerate(lines) if MARKERS[1] in line]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise SimulationError("strace did not record the master's two markers")
    return tuple(lines[starts[0] + 1:ends[0]])


def measure(cases: Iterable[str] = tuple(CASES), *, stop_time: float = STOP_TIME, step: float = 1e-3,
            fmi_version: int = 2, fmus: Mapping[str, Path] | None = None, progress: bool = False
            ) -> list[CaseDeterminism]:
    """Measure the C twins' doSteps on each case (see the module's docstring).

    Parameters
    ----------
    cases : iterable of str
        Experiment cases (:data:`build_tools.experiments.cases.CASES`), each run for ``stop_time``.
    fmus : mapping, optional
        The C twins (component -> FMU); grindfmu's cache if omitted.
    progress : bool
        A tqdm bar of the cases on stderr.
    """
    cases = [get_case(name).name for name in cases]
    fmus = fmus or fmus_for(runtime="c", fmi_version=fmi_version)
    n_steps = int(round(stop_time / step)) + 1
    results = []
    with tempfile.TemporaryDirectory(prefix="grindfmu_hil_") as tmp:
        folder = Path(tmp)
        master = compile_master(folder / "master")
        counter = compile_counter(folder)
        dirs = unzip_fmus(fmus, folder / "fmus")
        for name in tqdm(cases, desc="doSteps", unit="case", disable=not progress, leave=False):
            inputs = write_inputs(folder / f"{name}.in", get_case(name).signals, stop_time, step)
            command = master_command(master, dirs[CONTROLLER], dirs[PLANT], stop_time=stop_time, step=step,
                                     inputs=inputs, profile=True)
            results.append(CaseDeterminism(name, stop_time,
                                           instruction_counts(command, fmi_version, n_steps, folder / "callgrind"),
                                           allocations(command, counter), system_calls(command, folder / "strace")))
    return results


def format_determinism(results: list[CaseDeterminism]) -> str:
    """The measurements as a table, one row per case and FMU."""
    lines = [f"  {'case':<12} {'FMU':<11} {'doSteps':>8} {'mean':>9} {'worst':>8} {'worst/mean':>10} "
             f"{'allocations':>11} {'system calls':>12}"]
    for r in results:
        for component, cost in r.costs.items():
            lines.append(f"  {r.case:<12} {component:<11} {len(cost.counts):>8} {cost.mean:>9.1f} {cost.worst:>8} "
                         f"{cost.ratio:>10.3f} {r.allocations:>11} {len(r.system_calls):>12}")
    return "\n".join(lines)
