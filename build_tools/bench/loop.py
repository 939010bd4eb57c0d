"""Benchmark: per-step costs of the FMUs, their loops and the plain models, measured side by side.

Each configuration (a :class:`Row`) runs the 40 N step ``repeats`` times, interleaved
with the others, and the median wall time is reported; ratios are taken between
medians of the same run, so a shared, noisy machine shifts them far less than absolute
times. Nothing here is a test: it prints numbers.

The rows, all in microseconds per communication step, for each set of FMUs of
:data:`FMU_SETS` (the Python-backed FMUs and the C twins, FMI 2.0 and 3.0):

* the closed loop under the fmpy master (:class:`build_tools.cosim.engines.FmuEngine`,
  raw FMI calls with arrays made once), and each FMU alone (set inputs, doStep, get outputs);
* the closed loop in the native C master (:mod:`build_tools.cosim.native`), a host with
  no Python of its own, and the controller's calls alone there;
* the models themselves in plain Python, and the plain-Python closed loop
  (:class:`build_tools.cosim.engines.PythonEngine`);
* in instructions, not microseconds: the worst ``doStep`` of the C twins on the bench's run
  (valgrind, :mod:`build_tools.bench.determinism`), counted once (a count does not vary).
"""
from __future__ import annotations

import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.bench import determinism
from grindfmu.build_tools.cosim.engines import FmuEngine, PythonEngine
from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.cosim.native import compile_master, run_master, unzip_fmus
from grindfmu.build_tools.cosim.system import CONNECTIONS, CONTROLLER, EXPERIMENT_INPUTS, PLANT
from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.fmus import fmus_for
from grindfmu.fmu_src.registry import MODELS

#: key prefix -> (runtime, FMI version, label) of each set of FMUs measured
FMU_SETS = {"": ("python", 2, "Python FMUs"), "c_": ("c", 2, "C twins"),
            "fmi3_": ("python", 3, "FMI 3.0, Python FMUs"), "fmi3_c_": ("c", 3, "FMI 3.0, C twins")}


@dataclass(frozen=True)
class Row:
    """One configuration: its result key, its label, the FMU set it needs ("" for none) and what it times.

    ``measure(bench)`` returns the wall time of one run in seconds per communication step, which
    the result reports in microseconds (``scale``), or another figure reported as it is
    (``scale`` 1), the label naming its unit. ``tool``: a program the row needs on PATH.
    """

    key: str
    label: str
    fmu_set: str | None
    measure: Callable[[_Bench], float]
    scale: float = 1e6
    tool: str | None = None


class _Bench:
    """What the rows share in one benchmark: the case, the recorded inputs, the FMUs, the native master."""

    def __init__(self, fmus: dict, folder: Path, stop_time: float, step: float):
        self.case, self.stop_time, self.step = get_case("step"), stop_time, step
        self.reference = PythonEngine(step=step).simulate(self.case.signals, stop_time)
        self.n = len(self.reference["time"])
        self.fmus = fmus
        self.master = compile_master(folder)
        self.native = {prefix: unzip_fmus(paths, folder / (prefix or "python")) for prefix, paths in fmus.items()}
        self.instructions: float | None = None

    def inputs_of(self, component: str) -> dict[str, list[float]]:
        """The recorded inputs of one component (from the plain loop), by input name."""
        fed = {c.target_variable: c.source_variable for c in CONNECTIONS if c.target == component}
        own = {var: signal for signal, targets in EXPERIMENT_INPUTS.items() for c, var in targets if c == component}
        return {name: self.reference[fed.get(name) or own[name]] for name in MODELS[component].spec.names("input")}

    def loop(self, prefix: str) -> float:
        with FmuEngine(self.fmus[prefix], step=self.step) as engine:
            engine.simulate(self.case.signals, self.stop_time)
            return engine.stepping_s / self.n

    def alone(self, prefix: str, component: str) -> float:
        inputs = self.inputs_of(component)
        inst = FmuInstance(self.fmus[prefix][component], component)
        try:
            rows = [list(r) for r in zip(*inputs.values())]
            io = inst.real_io(list(inputs), inst.outputs)
            inst.check(inst.enter_initialization(), "initialization")
            io.set(rows[0])
            inst.check(inst.exit_initialization(), "exitInitializationMode")
            t0 = time.perf_counter()
            for k, row in enumerate(rows):
                io.set(row)
                io.step(k * self.step, self.step)
                io.get()
            return (time.perf_counter() - t0) / self.n
        finally:
            inst.free()

    def model(self, component: str) -> float:
        inputs = list(zip(*self.inputs_of(component).values()))
        model = MODELS[component].model()
        t0 = time.perf_counter()
        if component == PLANT:
            model.reset(0.0, 0.0)
            for row in inputs:
                model.step(self.step, *row)
        else:
            for row in inputs:
                model.step(*row)
        return (time.perf_counter() - t0) / self.n

    def python_loop(self) -> float:
        engine = PythonEngine(step=self.step)
        engine.simulate(self.case.signals, self.stop_time)
        return engine.stepping_s / self.n

    def worst_do_step(self) -> float:
        """The instructions of the C twins' worst doStep on the bench's run (measured at the first call)."""
        if self.instructions is None:
            run, = determinism.measure([self.case.name], stop_time=self.stop_time, step=self.step, fmus=self.fmus["c_"])
            self.instructions = float(max(cost.worst for cost in run.costs.values()))
        return self.instructions

    def native_run(self, prefix: str, what: str) -> float:
        dirs = self.native[prefix]
        run = run_master(self.master, dirs[CONTROLLER], dirs[PLANT], stop_time=self.stop_time, step=self.step)
        return (run.loop_us if what == "loop" else run.controller_us) * 1e-6


def _rows() -> list[Row]:
    rows = [Row("python_loop_us", "plain-Python closed loop (no FMU)", None, _Bench.python_loop)]
    rows += [Row(f"{c}_model_us", f"{c} model, plain Python", None, lambda b, c=c: b.model(c)) for c in MODELS]
    for prefix, (_, _, label) in FMU_SETS.items():
        rows.append(Row(f"{prefix}fmu_loop_us", f"{label}: closed loop (fmpy master)", prefix,
                        lambda b, p=prefix: b.loop(p)))
        if not prefix.startswith("fmi3"):
            rows += [Row(f"{prefix}{c}_fmu_us", f"{label}: {c} FMU alone (fmpy)", prefix,
                         lambda b, p=prefix, c=c: b.alone(p, c)) for c in MODELS]
        if prefix != "fmi3_c_":
            rows.append(Row(f"{prefix}native_loop_us", f"{label}: closed loop in the native C master", prefix,
                            lambda b, p=prefix: b.native_run(p, "loop")))
    rows.append(Row("native_controller_fmu_us", "Python FMUs: controller FMU alone in the native C master", "",
                    lambda b: b.native_run("", "controller")))
    rows.append(Row("doStep_instructions_max", "C twins: worst doStep, native master [instructions]", "c_",
                    _Bench.worst_do_step, scale=1.0, tool="valgrind"))
    # the two rows of each goal ratio are timed one right after the other in every round, so that a change
    # of load on a shared machine falls on both (sorted is stable: the other rows keep their order)
    paired = ("python_loop_us", "fmu_loop_us", f"{CONTROLLER}_model_us", "native_controller_fmu_us")
    return sorted(rows, key=lambda row: paired.index(row.key) if row.key in paired else len(paired))


#: every configuration, in the order of the table
ROWS = _rows()
#: key -> label of every row
LABELS = {row.key: row.label for row in ROWS}


def benchmark(fmu_dir: str | Path | None = None, *, stop_time: float = 2.0, step: float = 1e-3,
              repeats: int = 5, progress: bool = False) -> dict:
    """Measure the per-step costs on the 40 N step (``progress``: a tqdm bar of the rounds on stderr).

    Parameters
    ----------
    fmu_dir : path, optional
        Prebuilt Python-backed FMUs to time (never rebuilt); the other sets come from the cache.

    Returns
    -------
    dict
        The medians of every row of :data:`ROWS` [us per step]; the ratios
        ``fmi_overhead_ratio`` (FMU loop under fmpy / plain-Python loop),
        ``native_overhead_ratio`` (the controller FMU in the native master / the
        controller model in plain Python) and the Python / C cost ratios
        ``controller_fmu_ratio``, ``plant_fmu_ratio``, ``fmu_loop_ratio``; the real-time
        factors ``real_time_factor`` (FMU loop under fmpy), ``native_real_time_factor``
        and ``c_real_time_factor``; ``doStep_instructions_max``, the C twins' worst doStep in
        instructions (if valgrind is installed); ``repeats``. Without a compiler for the other
        sets, ``missing`` holds the reason instead of their rows.
    """
    if not (stop_time > 0.0 and step > 0.0 and repeats >= 1):
        raise ValueError(f"stop time {stop_time}, step {step} and repeats {repeats} must be positive")
    fmus = {"": fmus_for(fmu_dir)}
    missing = None
    try:
        for prefix, (runtime, version, _) in FMU_SETS.items():
            if prefix:
                fmus[prefix] = fmus_for(runtime=runtime, fmi_version=version)
    except BuildError as exc:
        fmus, missing = {"": fmus[""]}, str(exc)
    rows = [row for row in ROWS if (row.fmu_set is None or row.fmu_set in fmus)
            and (row.tool is None or shutil.which(row.tool))]
    times: dict[str, list[float]] = {row.key: [] for row in rows}
    with tempfile.TemporaryDirectory(prefix="grindfmu_bench_") as tmp:
        bench = _Bench(fmus, Path(tmp), stop_time, step)
        for _ in tqdm(range(repeats), desc="bench", unit="round", disable=not progress, leave=False):
            for row in rows:
                times[row.key].append(row.measure(bench))
    scales = {row.key: row.scale for row in rows}
    result: dict = {key: statistics.median(v) * scales[key] for key, v in times.items()}
    result["repeats"] = repeats
    result["fmi_overhead_ratio"] = result["fmu_loop_us"] / result["python_loop_us"]
    result["native_overhead_ratio"] = result["native_controller_fmu_us"] / result[f"{CONTROLLER}_model_us"]
    result["real_time_factor"] = step * 1e6 / result["fmu_loop_us"]
    result["native_real_time_factor"] = step * 1e6 / result["native_loop_us"]
    if missing is None:
        result["c_real_time_factor"] = step * 1e6 / result["c_fmu_loop_us"]
        for c in MODELS:
            result[f"{c}_fmu_ratio"] = result[f"{c}_fmu_us"] / result[f"c_{c}_fmu_us"]
        result["fmu_loop_ratio"] = result["fmu_loop_us"] / result["c_fmu_loop_us"]
    else:
        result["missing"] = missing
    return result


def format_benchmark(result: dict) -> str:
    """The benchmark as a table."""
    lines = [f"  {'per communication step (median of ' + str(result['repeats']) + ' runs)':<60} {'us':>8}"]
    lines += [f"  {label:<60} {result[key]:>8.2f}" for key, label in LABELS.items() if key in result]
    ratios = (("FMI overhead (FMU loop under fmpy / plain loop)", "fmi_overhead_ratio", "x"),
              ("native controller FMU / controller model", "native_overhead_ratio", "x"),
              *((f"Python / C cost, {c} FMU alone", f"{c}_fmu_ratio", "x") for c in MODELS),
              ("Python / C cost, closed loop", "fmu_loop_ratio", "x"),
              ("real-time factor of the FMU loop (fmpy)", "real_time_factor", ""),
              ("real-time factor of the FMU loop (native master)", "native_real_time_factor", ""),
              ("real-time factor of the all-C loop (fmpy)", "c_real_time_factor", ""))
    lines += [f"  {label:<60} {result[key]:>8.2f}{unit}" for label, key, unit in ratios if key in result]
    if "missing" in result:
        lines.append(f"  C twins and FMI 3.0 not measured: {result['missing']}")
    return "\n".join(lines)
