"""A fixed-step fmpy co-simulation master for the closed loop.

It loads the FMUs by path, connects them by variable name from
:mod:`build_tools.cosim.system`, and steps them in Gauss-Seidel order at a fixed
communication step: at each t_k the controller reads the plant's outputs at t_k
and steps; then the plant reads the controller's new voltage and steps to t_k+1.
The controller's voltage computed from p(t_k) therefore acts on the plant from
t_k on: one sample of computation delay, as on a real digital controller, and no
extra delay from the co-simulation (a Jacobi master, like libcosim, adds one step).

FMI 2.0 and FMI 3.0 FMUs are both accepted (fmpy's ``FMU2Slave`` and ``FMU3Slave``);
:class:`~build_tools.cosim.instance.FmuInstance` hides the difference.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS, EXPERIMENT_INPUTS, STEP_ORDER
from grindfmu.build_tools.errors import SimulationError


class ClosedLoop:
    """The connected FMUs of :mod:`build_tools.cosim.system`, stepped one communication step at a time.

    Parameters
    ----------
    fmus : mapping
        Component name (``controller``, ``plant``) -> FMU path.
    step : float
        Communication step [s].
    start_values : mapping, optional
        Component name -> {variable: value}, set before initialization.
    """

    def __init__(self, fmus: Mapping[str, str | Path], *, step: float = 1e-3,
                 start_values: Mapping[str, Mapping[str, object]] | None = None):
        missing = set(COMPONENTS) - set(fmus)
        if missing:
            raise SimulationError(f"no FMU given for {', '.join(sorted(missing))}")
        if not step > 0.0:
            raise SimulationError(f"communication step {step} must be positive")
        self.step_size = step
        self.start_values = start_values or {}
        self.components: dict[str, FmuInstance] = {}
        try:
            for name in STEP_ORDER:
                self.components[name] = FmuInstance(fmus[name], name)
        except Exception:
            self.free()
            raise
        comps = self.components
        shared = set.intersection(*(set(c.outputs) for c in comps.values()))
        #: column names of a row: time, the experiment inputs, then each component's outputs
        self.columns = ["time", *EXPERIMENT_INPUTS] + [
            f"{name}.{o}" if o in shared else o for name in STEP_ORDER for o in comps[name].outputs]
        self._plan = []
        for name in STEP_ORDER:
            comp = comps[name]
            feeds = [(signal, var) for signal, targets in EXPERIMENT_INPUTS.items()
                     for target, var in targets if target == name]
            links = [(c.source, comps[c.source].outputs.index(c.source_variable)) for c in CONNECTIONS
                     if c.target == name]
            inputs = [var for _, var in feeds] + [c.target_variable for c in CONNECTIONS if c.target == name]
            self._plan.append((comp, [f for f, _ in feeds], links, comp.real_io(inputs, comp.outputs)))
        self._inputs = tuple(EXPERIMENT_INPUTS)
        #: each component's outputs as last read (after initialization or its last step)
        self.latest: dict[str, list[float]] = {}

    def _set_inputs(self, entry, get) -> None:
        comp, feed_names, links, io = entry
        latest = self.latest
        io.set([get(f, 0.0) for f in feed_names] + [latest[src][i] for src, i in links])

    def _read_outputs(self, entry) -> list[float]:
        values = self.latest[entry[0].name] = entry[3].get()
        return values

    def initialize(self, signals: Mapping[str, float]) -> None:
        """Set up, initialize with the experiment inputs at t = 0, and let the outputs settle.

        The plant initializes first (its initial outputs depend only on its parameters
        and the experiment inputs); the controller then reads them.
        """
        for comp in self.components.values():
            comp.check(comp.enter_initialization(self.start_values.get(comp.name, {})), "initialization")
        for name in STEP_ORDER:
            self.latest[name] = [0.0] * len(self.components[name].outputs)
        for entry in reversed(self._plan):
            self._set_inputs(entry, signals.get)
            entry[0].check(entry[0].exit_initialization(), "exitInitializationMode")
            self._read_outputs(entry)

    def reset(self, signals: Mapping[str, float],
              start_values: Mapping[str, Mapping[str, object]] | None = None) -> None:
        """fmi2Reset every component, then set the start values and initialize again.

        The next run starts exactly as on freshly instantiated FMUs, without
        extracting or instantiating them again. ``start_values`` replaces the ones
        given at construction (parameters not named go back to the FMU's defaults).
        """
        for comp in self.components.values():
            comp.check(comp.reset(), "reset")
        if start_values is not None:
            self.start_values = start_values
        self.initialize(signals)

    def step(self, t: float, signals: Mapping[str, float], *, advance_last: bool = True) -> list[float]:
        """One Gauss-Seidel communication step from ``t``; returns the row recorded at ``t``.

        Each component reads its inputs, then steps. A row holds the plant's outputs at
        ``t`` and the controller's outputs computed at ``t`` (the voltage applied over
        ``[t, t + step)``). With ``advance_last=False`` the last component records but
        does not step (the final row of a run).
        """
        get = signals.get
        row = [t, *[get(name, 0.0) for name in self._inputs]]
        latest, h, last = self.latest, self.step_size, self._plan[-1]
        for entry in self._plan:
            comp, feed_names, links, io = entry
            io.set([get(f, 0.0) for f in feed_names] + [latest[src][i] for src, i in links])
            if entry is last:
                row += latest[comp.name]
                if not advance_last:
                    break
            io.step(t, h)
            values = latest[comp.name] = io.get()
            if entry is not last:
                row += values
        return row

    def run(self, signals: Callable[[float], Mapping[str, float]], start_step: int, stop_time: float,
            out: dict[str, list[float]]) -> None:
        """Step from step index ``start_step`` through ``stop_time``, appending rows to ``out``."""
        n = int(round(stop_time / self.step_size)) + 1
        step, h = self.step, self.step_size
        rows = [step(k * h, signals(k * h), advance_last=k < n - 1) for k in range(start_step, n)]
        for column, values in zip(self.columns, zip(*rows)):
            out.setdefault(column, []).extend(values)

    def get_state(self) -> dict:
        """fmi2GetFMUstate of every component, with the master's copy of their outputs."""
        return {"fmus": {name: c.get_state() for name, c in self.components.items()},
                "latest": {name: list(v) for name, v in self.latest.items()}}

    def set_state(self, state: Mapping) -> None:
        """fmi2SetFMUstate of every component, and the master's copy of their outputs."""
        for name, s in state["fmus"].items():
            self.components[name].set_state(s)
        self.latest = {name: list(v) for name, v in state["latest"].items()}

    def free(self) -> None:
        """Terminate and free every instance, and remove the extracted FMUs."""
        for comp in self.components.values():
            comp.free()
        self.components = {}


def cosimulate(fmus: Mapping[str, str | Path], signals: Callable[[float], Mapping[str, float]],
               stop_time: float, *, step: float = 1e-3,
               start_values: Mapping[str, Mapping[str, object]] | None = None) -> dict[str, list[float]]:
    """Run the closed loop from t = 0 to ``stop_time``.

    Parameters
    ----------
    fmus : mapping
        Component name (``controller``, ``plant``) -> FMU path.
    signals : callable
        ``signals(t)`` -> experiment inputs (see :data:`build_tools.cosim.system.EXPERIMENT_INPUTS`).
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
    loop = ClosedLoop(fmus, step=step, start_values=start_values)
    try:
        loop.initialize(signals(0.0))
        out: dict[str, list[float]] = {}
        loop.run(signals, 0, stop_time, out)
        return out
    finally:
        loop.free()
