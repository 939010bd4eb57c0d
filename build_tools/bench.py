"""Benchmark: per-step costs of the FMU closed loop and the plain-Python loop, measured side by side.

Each configuration runs the step case ``repeats`` times, interleaved with the
others, and the median wall time is reported; ratios are taken between medians
of the same run, so a shared, noisy machine shifts them far less than absolute
times. Nothing here is a test: it prints numbers.

The C-source twins (:mod:`build_tools.c_export`) are measured the same way, each
FMU alone and the all-C loop under the same fmpy master, when gcc can build them
(into ``<fmu_dir>/c``); without gcc their rows are left out.
"""
from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Callable

from fmu_src.closed_loop import run_closed_loop
from fmu_src.controller import GrindingControllerModel
from fmu_src.plant import PneumaticPlantModel

from .cases import get_case
from .cosim import ClosedLoop, Component
from .errors import BuildError
from .export import ensure_fmus
from .system import CONTROLLER, PLANT


def _timed_alone(path: Path, name: str, inputs: dict[str, list[float]], outputs: list[str],
                 step: float) -> float:
    """Wall time of stepping one FMU through recorded inputs (set-up excluded) [s]."""
    comp = Component(name, path)
    try:
        s = comp.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        in_vrs = [comp.vr(n) for n in inputs]
        out_vrs = [comp.vr(n) for n in outputs]
        rows = [list(r) for r in zip(*inputs.values())]
        s.setReal(in_vrs, rows[0])
        s.exitInitializationMode()
        t0 = time.perf_counter()
        for k, row in enumerate(rows):
            s.setReal(in_vrs, row)
            s.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
            s.getReal(out_vrs)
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


def benchmark(fmu_dir: str | Path = "out/fmus", *, stop_time: float = 2.0, step: float = 1e-3,
              repeats: int = 5) -> dict[str, float]:
    """Measure the per-step costs on the 40 N step.

    Returns
    -------
    dict
        Microseconds per communication step of: ``fmu_loop``, ``python_loop``,
        ``controller_fmu``, ``plant_fmu``, ``controller_model``, ``plant_model``; and
        ``fmi_overhead`` (fmu_loop / python_loop), ``real_time_factor``
        (simulated time / stepping wall time of the FMU loop) and ``setup_ms``
        (extracting, instantiating and initializing both FMUs, not in the per-step figures).
        With the C twins (see :data:`C_LABELS`): ``c_controller_fmu``, ``c_plant_fmu``,
        ``c_fmu_loop`` [us per step], ``c_real_time_factor`` (of the all-C loop), and the
        Python / C cost ratios ``controller_fmu_ratio``, ``plant_fmu_ratio``, ``fmu_loop_ratio``.
        Without gcc, ``c_twin_missing`` holds the reason instead.
    """
    from .c_export import ensure_c_fmus  # imported here: bench works without the C twin too

    fmus = ensure_fmus(fmu_dir)
    try:
        c_fmus = ensure_c_fmus(Path(fmu_dir) / "c")
    except BuildError as exc:
        c_fmus, c_missing = None, str(exc)
    case = get_case("step")
    loop_fmus = {CONTROLLER: fmus["GrindingController"], PLANT: fmus["PneumaticPlant"]}
    reference = run_closed_loop(case.signals, stop_time, step=step)
    n = len(reference["time"])
    controller_inputs = {k: reference[k] for k in ("force_ref", "pressure", "angle", "force")}
    plant_inputs = {"voltage": reference["voltage"]}

    def controller_model():
        m = GrindingControllerModel()
        for row in zip(*controller_inputs.values()):
            m.step(*row)

    def plant_model():
        p = PneumaticPlantModel()
        for u in reference["voltage"]:
            p.step(step, u)

    times: dict[str, list[float]] = {k: [] for k in LABELS}
    if c_fmus is not None:
        times.update({k: [] for k in C_LABELS})
        c_loop_fmus = {CONTROLLER: c_fmus["GrindingController"], PLANT: c_fmus["PneumaticPlant"]}
    setup = []
    for _ in range(repeats):
        t_setup, t_loop = _timed_loop(loop_fmus, case.signals, stop_time, step)
        setup.append(t_setup)
        times["fmu_loop"].append(t_loop)
        times["python_loop"].append(_timed(lambda: run_closed_loop(case.signals, stop_time, step=step)))
        times["controller_fmu"].append(_timed_alone(
            fmus["GrindingController"], CONTROLLER, controller_inputs,
            ["voltage", "pressure_ref", "cylinder_force_ref"], step))
        times["plant_fmu"].append(_timed_alone(
            fmus["PneumaticPlant"], PLANT, plant_inputs, ["pressure", "force", "position", "cylinder_force"], step))
        times["controller_model"].append(_timed(controller_model))
        times["plant_model"].append(_timed(plant_model))
        if c_fmus is not None:
            times["c_fmu_loop"].append(_timed_loop(c_loop_fmus, case.signals, stop_time, step)[1])
            times["c_controller_fmu"].append(_timed_alone(
                c_fmus["GrindingController"], CONTROLLER, controller_inputs,
                ["voltage", "pressure_ref", "cylinder_force_ref"], step))
            times["c_plant_fmu"].append(_timed_alone(
                c_fmus["PneumaticPlant"], PLANT, plant_inputs, ["pressure", "force", "position", "cylinder_force"],
                step))
    us = {name: statistics.median(v) / n * 1e6 for name, v in times.items()}
    us["fmi_overhead"] = us["fmu_loop"] / us["python_loop"]
    us["real_time_factor"] = step * 1e6 / us["fmu_loop"]
    us["setup_ms"] = statistics.median(setup) * 1e3
    if c_fmus is not None:
        us["c_real_time_factor"] = step * 1e6 / us["c_fmu_loop"]
        us["controller_fmu_ratio"] = us["controller_fmu"] / us["c_controller_fmu"]
        us["plant_fmu_ratio"] = us["plant_fmu"] / us["c_plant_fmu"]
        us["fmu_loop_ratio"] = us["fmu_loop"] / us["c_fmu_loop"]
    else:
        us["c_twin_missing"] = c_missing
    return us


LABELS = {
    "fmu_loop": "FMU closed loop (fmpy FMU2Slave, both FMUs)",
    "python_loop": "plain-Python closed loop (no FMU)",
    "controller_fmu": "controller FMU alone",
    "plant_fmu": "plant FMU alone",
    "controller_model": "controller model, plain Python",
    "plant_model": "plant model, plain Python",
}

#: rows of the C-source twins (present when gcc could build them)
C_LABELS = {
    "c_fmu_loop": "C FMU closed loop (fmpy FMU2Slave, both C FMUs)",
    "c_controller_fmu": "C controller FMU alone",
    "c_plant_fmu": "C plant FMU alone",
}


def format_benchmark(result: dict[str, float]) -> str:
    """The benchmark as a table."""
    lines = [f"  {'per communication step':<48} {'us':>8}"]
    for key, label in LABELS.items():
        lines.append(f"  {label:<48} {result[key]:>8.1f}")
    lines.append(f"  {'FMI overhead (FMU loop / plain loop)':<48} {result['fmi_overhead']:>8.2f}x")
    lines.append(f"  {'real-time factor of the FMU loop':<48} {result['real_time_factor']:>8.1f}")
    lines.append(f"  {'set-up of both FMUs (once per run) [ms]':<48} {result['setup_ms']:>8.1f}")
    if "c_fmu_loop" in result:
        lines.append("  C-source twins")
        for key, label in C_LABELS.items():
            lines.append(f"  {label:<48} {result[key]:>8.1f}")
        lines.append(f"  {'Python / C cost, controller FMU alone':<48} {result['controller_fmu_ratio']:>8.1f}x")
        lines.append(f"  {'Python / C cost, plant FMU alone':<48} {result['plant_fmu_ratio']:>8.1f}x")
        lines.append(f"  {'Python / C cost, closed loop':<48} {result['fmu_loop_ratio']:>8.1f}x")
        lines.append(f"  {'real-time factor of the all-C loop':<48} {result['c_real_time_factor']:>8.1f}")
    elif "c_twin_missing" in result:
        lines.append(f"  C-source twins not measured: {result['c_twin_missing']}")
    return "\n".join(lines)
