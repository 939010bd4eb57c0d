"""A fixed-step fmpy co-simulation master for the closed loop.

It loads the FMUs by path, connects them by variable name from
:mod:`build_tools.system`, and steps them in Gauss-Seidel order at a fixed
communication step: at each t_k the controller reads the plant's outputs at t_k
and steps; then the plant reads the controller's new voltage and steps to t_k+1.
The controller's voltage computed from p(t_k) therefore acts on the plant from
t_k on: one sample of computation delay, as on a real digital controller, and no
extra delay from the co-simulation (a Jacobi master, like libcosim, adds one step).
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable, Mapping

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from .errors import SimulationError
from .system import COMPONENTS, CONNECTIONS, EXPERIMENT_INPUTS, STEP_ORDER

_SETTERS = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
            "Boolean": "setBoolean", "String": "setString"}


class Component:
    """One instantiated FMU with its variables looked up by name."""

    def __init__(self, name: str, fmu_path: str | Path, *, logger=None):
        self.name = name
        self.path = Path(fmu_path)
        if not self.path.exists():
            raise SimulationError(f"{name}: FMU {self.path} does not exist")
        self.description = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.unzipdir = extract(str(self.path))
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.unzipdir,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(loggingOn=logger is not None, callbacks=None)
        self.outputs = [v.name for v in self.description.modelVariables if v.causality == "output"]
        self.output_vrs = [self.variables[n].valueReference for n in self.outputs]

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise SimulationError(f"{self.name} has no variable {name!r}") from None

    def set(self, values: Mapping[str, object]) -> None:
        """Set variables by name, with the setter of each one's type."""
        for name, value in values.items():
            if name not in self.variables:
                raise SimulationError(f"{self.name} has no variable {name!r}")
            v = self.variables[name]
            getattr(self.slave, _SETTERS[v.type])([v.valueReference], [value])

    def free(self) -> None:
        try:
            self.slave.terminate()
        finally:
            self.slave.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def cosimulate(fmus: Mapping[str, str | Path], signals: Callable[[float], Mapping[str, float]],
               stop_time: float, *, step: float = 1e-3,
               start_values: Mapping[str, Mapping[str, object]] | None = None) -> dict[str, list[float]]:
    """Run the closed loop from t = 0 to ``stop_time``.

    Parameters
    ----------
    fmus : mapping
        Component name (``controller``, ``plant``) -> FMU path.
    signals : callable
        ``signals(t)`` -> experiment inputs (see :data:`build_tools.system.EXPERIMENT_INPUTS`).
    stop_time : float
        End time [s].
    step : float
        Communication step [s].
    start_values : mapping, optional
        Component name -> {variable: value}, set before initialization.

    Returns
    -------
    dict of list of float
        ``time``, the experiment inputs and every output of both FMUs, one row per step.
        Names: the output's own name, or ``component.name`` if both FMUs have it.
    """
    missing = set(COMPONENTS) - set(fmus)
    if missing:
        raise SimulationError(f"no FMU given for {', '.join(sorted(missing))}")
    comps: dict[str, Component] = {}
    try:
        for name in COMPONENTS:
            comps[name] = Component(name, fmus[name])
        return _run(comps, signals, stop_time, step, start_values or {})
    finally:
        for comp in comps.values():
            comp.free()


def _run(comps, signals, stop_time, step, start_values):
    n = int(round(stop_time / step)) + 1
    first = signals(0.0)
    feeds = {name: [] for name in comps}      # component -> [(experiment input, vr)]
    for signal, targets in EXPERIMENT_INPUTS.items():
        for comp, var in targets:
            feeds[comp].append((signal, comps[comp].vr(var)))
    links = {name: [] for name in comps}      # target component -> [(source comp, source vr, target vr)]
    for c in CONNECTIONS:
        links[c.target].append((comps[c.source], comps[c.source].vr(c.source_variable),
                                comps[c.target].vr(c.target_variable)))
    for comp in comps.values():
        comp.slave.setupExperiment(startTime=0.0)
        comp.set(start_values.get(comp.name, {}))
        comp.slave.enterInitializationMode()
    # initialization in step order: experiment inputs, then the upstream outputs
    for name in reversed(STEP_ORDER):
        comp = comps[name]
        comp.slave.setReal([vr for _, vr in feeds[name]], [first.get(s, 0.0) for s, _ in feeds[name]])
    for name in reversed(STEP_ORDER):
        comps[name].slave.exitInitializationMode()
    shared = set(comps["controller"].outputs) & set(comps["plant"].outputs)
    columns = ["time", *EXPERIMENT_INPUTS]
    for name in STEP_ORDER:
        columns += [f"{name}.{o}" if o in shared else o for o in comps[name].outputs]
    out = {c: [] for c in columns}
    plan = []
    for name in STEP_ORDER:
        comp = comps[name]
        in_vrs = [vr for _, vr in feeds[name]] + [t for _, _, t in links[name]]
        plan.append((comp.slave, [s for s, _ in feeds[name]], links[name], in_vrs, comp.output_vrs))
    series = list(out.values())
    for k in range(n):
        t = k * step
        s = signals(t)
        row = [t] + [s.get(name, 0.0) for name in EXPERIMENT_INPUTS]
        for slave, feed_names, link, in_vrs, out_vrs in plan:
            values = [s.get(f, 0.0) for f in feed_names] + [src.slave.getReal([vr])[0] for src, vr, _ in link]
            slave.setReal(in_vrs, values)
            row += slave.getReal(out_vrs) if slave is plan[-1][0] else []
            if slave is not plan[-1][0] or k < n - 1:
                slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            if slave is not plan[-1][0]:
                row += slave.getReal(out_vrs)
        for col, value in zip(series, row):
            col.append(value)
    return out
