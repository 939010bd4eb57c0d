"""Benchmark: per-step costs of the FMUs, their loops and the plain models, measured side by side.

Each configuration runs the 40 N step ``repeats`` times, interleaved with the
others, and the median wall time is reported; ratios are taken between medians of
the same run, so a shared, noisy machine shifts them far less than absolute times.
Nothing here is a test: it prints numbers.

The rows, all in microseconds per communication step:

* the Python-backed FMUs (the embedded-Python runtime) under the fmpy master
  (:class:`build_tools.cosim.master.ClosedLoop`, raw FMI calls with arrays made once), as a
  closed loop and each FMU alone (set inputs, doStep, get outputs);
* the same FMUs in the native C master (:mod:`build_tools.cosim.native`), a host with no
  Python of its own: the loop, and the controller's calls alone;
* the models themselves in plain Python, and the plain-Python closed loop;
* the C twins under fmpy and in the native master (when gcc can build them);
* the FMI 3.0 builds of both runtimes, the loop under fmpy and in the native master.
"""
from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.cosim.master import ClosedLoop, Component
from grindfmu.build_tools.cosim.native import compile_master, run_master, unzip_fmus
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.cache import RUNTIMES, fmus_for
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.model import GrindingControllerModel
from grindfmu.fmu_src.plant.model import PneumaticPlantModel

CONTROLLER_IN, CONTROLLER_OUT = ("force_ref", "pressure", "angle", "force"), ("voltage", "pressure_ref",
                                                                             "cylinder_force_ref")
PLANT_IN, PLANT_OUT = ("voltage",), ("pressure", "force", "position", "cylinder_force")

LABELS = {
    "fmu_loop_us": "FMU closed loop (fmpy master, both Python FMUs)",
    "python_loop_us": "plain-Python closed loop (no FMU)",
    "controller_fmu_us": "controller FMU alone (fmpy)",
    "plant_fmu_us": "plant FMU alone (fmpy)",
    "controller_model_us": "controller model, plain Python",
    "plant_model_us": "plant model, plain Python",
    "native_loop_us": "FMU closed loop in the native C master",
    "native_controller_fmu_us": "controller FMU alone in the native C master",
}
#: rows of the C-source twins (present when gcc could build them)
C_LABELS = {
    "c_fmu_loop_us": "C FMU closed loop (fmpy master)",
    "c_controller_fmu_us": "C controller FMU alone (fmpy)",
    "c_plant_fmu_us": "C plant FMU alone (fmpy)",
    "c_native_loop_us": "C FMU closed loop in the native C master",
}
#: the same FMUs as FMI 3.0 (present with the C twins)
FMI3_LABELS = {
    "fmi3_fmu_loop_us": "FMI 3.0: FMU closed loop (fmpy master, Python FMUs)",
    "fmi3_native_loop_us": "FMI 3.0: FMU closed loop in the native C master",
    "fmi3_c_fmu_loop_us": "FMI 3.0: C FMU closed loop (fmpy master)",
}


def _timed_alone(path: Path, name: str, inputs: dict[str, list[float]], outputs: tuple[str, ...],
                 step: float) -> float:
    """Wall time of stepping one FMU through recorded inputs (set-up excluded) [s]."""
    comp = Component(name, path)
    try:
        comp.enter_initialization(0.0)
        io = comp.real_io([comp.vr(n) for n in inputs], [comp.vr(n) for n in outputs])
        rows = [list(r) for r in zip(*inputs.values())]
        io.set(rows[0])
        comp.slave.exitInitializationMode()
        t0 = time.perf_counter()
        for k, row in enumerate(rows):
            io.set(row)
            io.step(k * step, step)
            io.get()
        return time.perf_counter() - t0
    finally:
        comp.free()


def _timed_loop(fmus, signals, stop_time: float, step: float) -> tuple[float, float]:
    """Set-up time and stepping time of the FMU closed loop [s]."""
    t0 = time.perf_counter()
    loop = ClosedLoop(fmus, step=step)
    try:
        loop.initialize(signals(0.0))
        t1 = time.perf_counter()
        loop.run(signals, 0, stop_time, {})
        return t1 - t0, time.perf_counter() - t1
    finally:
        loop.free()


def _timed(fn: Callable) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def benchmark(fmu_dir: str | Path | None = None, *, stop_time: float = 2.0, step: float = 1e-3,
              repeats: int = 5, progress: bool = False) -> dict:
    """Measure the per-step costs on the 40 N step (``progress``: a tqdm bar of the rounds on stderr).

    Returns
    -------
    dict
        The rows of :data:`LABELS` and :data:`C_LABELS` [us per step]; the ratios
        ``fmi_overhead_ratio`` (FMU loop under fmpy / plain-Python loop),
        ``native_overhead_ratio`` (the controller FMU in the native master / the
        controller model in plain Python) and the Python / C cost ratios
        ``controller_fmu_ratio``, ``plant_fmu_ratio``, ``fmu_loop_ratio``; the real-time
        factors ``real_time_factor`` (FMU loop under fmpy), ``native_real_time_factor``
        and ``c_real_time_factor``; ``setup_ms`` (extracting, instantiating and
        initializing both FMUs). Without gcc for the C twins, ``c_twin_missing`` holds
        the reason instead of their rows.
    """
    if not (stop_time > 0.0 and step > 0.0 and repeats >= 1):
        raise ValueError(f"stop time {stop_time}, step {step} and repeats {repeats} must be positive")

    fmus = fmus_for(fmu_dir)
    try:
        c_fmus, c_missing = fmus_for(runtime="c"), None
        fmi3 = {runtime: fmus_for(runtime=runtime, fmi_version=3) for runtime in RUNTIMES}
    except BuildError as exc:
        c_fmus, fmi3, c_missing = None, None, str(exc)
    case = get_case("step")
    loop_fmus = {CONTROLLER: fmus["GrindingController"], PLANT: fmus["PneumaticPlant"]}
    reference = run_closed_loop(case.signals, stop_time, step=step)
    n = len(reference["time"])
    controller_inputs = {k: reference[k] for k in CONTROLLER_IN}
    plant_inputs = {k: reference[k] for k in PLANT_IN}

    def controller_model():
        m = GrindingControllerModel()
        for row in zip(*controller_inputs.values()):
            m.step(*row)

    def plant_model():
        p = PneumaticPlantModel()
        for u in reference["voltage"]:
            p.step(step, u)

    keys = list(LABELS) + (list(C_LABELS) + list(FMI3_LABELS) if c_fmus is not None else [])
    times: dict[str, list[float]] = {k: [] for k in keys}
    setup = []
    with tempfile.TemporaryDirectory(prefix="grindfmu_bench_") as tmp:
        native = unzip_fmus(fmus, Path(tmp) / "python")
        master = compile_master(tmp)
        native_c = unzip_fmus(c_fmus, Path(tmp) / "c") if c_fmus is not None else None
        native_3 = unzip_fmus(fmi3["python"], Path(tmp) / "fmi3") if fmi3 is not None else None
        for _ in tqdm(range(repeats), desc="bench", unit="round", disable=not progress, leave=False):
            t_setup, t_loop = _timed_loop(loop_fmus, case.signals, stop_time, step)
            setup.append(t_setup)
            times["fmu_loop_us"].append(t_loop / n)
            times["python_loop_us"].append(_timed(lambda: run_closed_loop(case.signals, stop_time, step=step)) / n)
            times["controller_fmu_us"].append(_timed_alone(fmus["GrindingController"], CONTROLLER,
                                                           controller_inputs, CONTROLLER_OUT, step) / n)
            times["plant_fmu_us"].append(_timed_alone(fmus["PneumaticPlant"], PLANT, plant_inputs, PLANT_OUT,
                                                      step) / n)
            times["controller_model_us"].append(_timed(controller_model) / n)
            times["plant_model_us"].append(_timed(plant_model) / n)
            run = run_master(master, native["GrindingController"], native["PneumaticPlant"], stop_time=stop_time,
                             step=step)
            times["native_loop_us"].append(run.loop_us * 1e-6)
            times["native_controller_fmu_us"].append(run.controller_us * 1e-6)
            if c_fmus is not None:
                c_loop = {CONTROLLER: c_fmus["GrindingController"], PLANT: c_fmus["PneumaticPlant"]}
                times["c_fmu_loop_us"].append(_timed_loop(c_loop, case.signals, stop_time, step)[1] / n)
                times["c_controller_fmu_us"].append(_timed_alone(c_fmus["GrindingController"], CONTROLLER,
                                                                 controller_inputs, CONTROLLER_OUT, step) / n)
                times["c_plant_fmu_us"].append(_timed_alone(c_fmus["PneumaticPlant"], PLANT, plant_inputs,
                                                            PLANT_OUT, step) / n)
                times["c_native_loop_us"].append(run_master(master, native_c["GrindingController"],
                                                            native_c["PneumaticPlant"], stop_time=stop_time,
                                                            step=step).loop_us * 1e-6)
                for key, three in (("fmi3_fmu_loop_us", fmi3["python"]), ("fmi3_c_fmu_loop_us", fmi3["c"])):
                    three_loop = {CONTROLLER: three["GrindingController"], PLANT: three["PneumaticPlant"]}
                    times[key].append(_timed_loop(three_loop, case.signals, stop_time, step)[1] / n)
                times["fmi3_native_loop_us"].append(run_master(master, native_3["GrindingController"],
                                                               native_3["PneumaticPlant"], stop_time=stop_time,
                                                               step=step).loop_us * 1e-6)
    result: dict = {name: statistics.median(v) * 1e6 for name, v in times.items()}
    result["fmi_overhead_ratio"] = result["fmu_loop_us"] / result["python_loop_us"]
    result["native_overhead_ratio"] = result["native_controller_fmu_us"] / result["controller_model_us"]
    result["real_time_factor"] = step * 1e6 / result["fmu_loop_us"]
    result["native_real_time_factor"] = step * 1e6 / result["native_loop_us"]
    result["setup_ms"] = statistics.median(setup) * 1e3
    if c_fmus is not None:
        result["c_real_time_factor"] = step * 1e6 / result["c_fmu_loop_us"]
        result["controller_fmu_ratio"] = result["controller_fmu_us"] / result["c_controller_fmu_us"]
        result["plant_fmu_ratio"] = result["plant_fmu_us"] / result["c_plant_fmu_us"]
        result["fmu_loop_ratio"] = result["fmu_loop_us"] / result["c_fmu_loop_us"]
    else:
        result["c_twin_missing"] = c_missing
    return result


def format_benchmark(result: dict) -> str:
    """The benchmark as a table."""
    lines = [f"  {'per communication step':<52} {'us':>8}"]
    lines += [f"  {label:<52} {result[key]:>8.2f}" for key, label in LABELS.items()]
    rows = (("FMI overhead (FMU loop under fmpy / plain loop)", "fmi_overhead_ratio", "x"),
            ("native controller FMU / controller model", "native_overhead_ratio", "x"),
            ("real-time factor of the FMU loop (fmpy)", "real_time_factor", ""),
            ("real-time factor of the FMU loop (native master)", "native_real_time_factor", ""),
            ("set-up of both FMUs (once per run) [ms]", "setup_ms", ""))
    lines += [f"  {label:<52} {result[key]:>8.2f}{unit}" for label, key, unit in rows]
    if "c_fmu_loop_us" in result:
        lines.append("  C-source twins")
        lines += [f"  {label:<52} {result[key]:>8.2f}" for key, label in C_LABELS.items()]
        for label, key in (("Python / C cost, controller FMU alone", "controller_fmu_ratio"),
                           ("Python / C cost, plant FMU alone", "plant_fmu_ratio"),
                           ("Python / C cost, closed loop", "fmu_loop_ratio")):
            lines.append(f"  {label:<52} {result[key]:>8.2f}x")
        lines.append(f"  {'real-time factor of the all-C loop (fmpy)':<52} {result['c_real_time_factor']:>8.1f}")
        lines.append("  FMI 3.0 (the same FMUs, the other front end)")
        lines += [f"  {label:<52} {result[key]:>8.2f}" for key, label in FMI3_LABELS.items()]
    elif "c_twin_missing" in result:
        lines.append(f"  C-source twins not measured: {result['c_twin_missing']}")
    return "\n".join(lines)
