"""A fixed-step fmpy co-simulation master for the closed loop.

It loads the FMUs by path, connects them by variable name from
:mod:`build_tools.cosim.system`, and steps them in Gauss-Seidel order at a fixed
communication step: at each t_k the controller reads the plant's outputs at t_k
and steps; then the plant reads the controller's new voltage and steps to t_k+1.
The controller's voltage computed from p(t_k) therefore acts on the plant from
t_k on: one sample of computation delay, as on a real digital controller, and no
extra delay from the co-simulation (a Jacobi master, like libcosim, adds one step).

FMI 2.0 and FMI 3.0 FMUs are both accepted (fmpy's ``FMU2Slave`` and ``FMU3Slave``);
:class:`Component` hides the difference.
"""
from __future__ import annotations

import ctypes
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS, EXPERIMENT_INPUTS, STEP_ORDER
from grindfmu.build_tools.errors import SimulationError

#: fmpy's setter of each variable type, by FMI version
_SETTERS = {2: {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                "Boolean": "setBoolean", "String": "setString"},
            3: {"Float64": "setFloat64", "Int32": "setInt32", "Enumeration": "setInt64",
                "Boolean": "setBoolean", "String": "setString"}}


class Component:
    """One instantiated FMU (FMI 2.0 or 3.0) with its variables looked up by name."""

    def __init__(self, name: str, fmu_path: str | Path, *, logging_on: bool = False):
        self.name = name
        self.path = Path(fmu_path)
        if not self.path.exists():
            raise SimulationError(f"{name}: FMU {self.path} does not exist")
        self.description = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.fmi_version = 3 if self.description.fmiVersion.startswith("3") else 2
        self.unzipdir = extract(str(self.path))
        cls = FMU3Slave if self.fmi_version == 3 else FMU2Slave
        self.slave = cls(guid=self.description.guid, unzipDirectory=self.unzipdir,
                         modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        try:
            self.slave.instantiate(loggingOn=logging_on)
        except Exception as exc:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise SimulationError(f"{name}: cannot instantiate {self.path.name} ({exc}; see stderr)") from exc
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
            getattr(self.slave, _SETTERS[self.fmi_version][v.type])([v.valueReference], [value])

    def enter_initialization(self, start_time: float = 0.0, start_values: Mapping[str, object] | None = None) -> None:
        """Set up the experiment at ``start_time``, set ``start_values`` and enter initialization mode."""
        if self.fmi_version == 2:
            self.slave.setupExperiment(startTime=start_time)
            self.set(start_values or {})
            self.slave.enterInitializationMode()
        else:
            self.set(start_values or {})
            self.slave.enterInitializationMode(startTime=start_time)

    def get_state(self):
        return self.slave.getFMUstate() if self.fmi_version == 2 else self.slave.getFMUState()

    def set_state(self, state) -> None:
        (self.slave.setFMUstate if self.fmi_version == 2 else self.slave.setFMUState)(state)

    def serialize(self, state) -> bytes:
        return (self.slave.serializeFMUstate if self.fmi_version == 2 else self.slave.serializeFMUState)(state)

    def deserialize(self, blob: bytes):
        return (self.slave.deSerializeFMUstate if self.fmi_version == 2 else self.slave.deserializeFMUState)(blob)

    def free(self) -> None:
        try:
            self.slave.terminate()
        finally:
            self.slave.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def real_io(self, inputs: list[int], outputs: list[int]) -> RealIO:
        """Prepared calls that set ``inputs``, step and get ``outputs`` (value references)."""
        return RealIO(self, inputs, outputs)


class RealIO:
    """The per-step FMI calls of one instance with their ctypes arguments made once.

    fmpy's ``FMU2Slave.setReal``/``getReal`` build new ctypes arrays on every call; a
    co-simulation loop calls them thousands of times a second. These call the raw
    ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` of the FMU's library with arrays
    allocated here, and check each status as fmpy does (above fmi2Warning is an error).
    """

    def __init__(self, component: Component, inputs: list[int], outputs: list[int]):
        dll, self.name, v = component.slave.dll, component.name, component.fmi_version
        names = (("fmi2SetReal", "fmi2DoStep", "fmi2GetReal") if v == 2 else
                 ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64"))
        self._set, self._step, self._get = (dll[f] for f in names)
        self._names = names
        for function in (self._set, self._step, self._get):
            function.restype = ctypes.c_int
        self._instance = ctypes.c_void_p(component.slave.component)
        self._in_vrs = (fmi2ValueReference * len(inputs))(*inputs)  # fmi3ValueReference is the same uint32
        self._in = (fmi2Real * len(inputs))()
        self._n_in = ctypes.c_size_t(len(inputs))
        self._out_vrs = (fmi2ValueReference * len(outputs))(*outputs)
        self._out = (fmi2Real * len(outputs))()
        self._n_out = ctypes.c_size_t(len(outputs))
        if v == 2:
            self._set_args = (self._instance, self._in_vrs, self._n_in, self._in)
            self._get_args = (self._instance, self._out_vrs, self._n_out, self._out)
            self._flags = ()
        else:
            self._set_args = (self._instance, self._in_vrs, self._n_in, self._in, self._n_in)
            self._get_args = (self._instance, self._out_vrs, self._n_out, self._out, self._n_out)
            self._flags = tuple(ctypes.byref(x) for x in (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(),
                                                           fmi3Float64()))

    def set(self, values: list[float]) -> None:
        self._in[:] = values
        if self._set(*self._set_args) > 1:
            raise SimulationError(f"{self.name}: {self._names[0]} was refused; its message is on stderr")

    def step(self, t: float, h: float) -> None:
        if self._step(self._instance, ctypes.c_double(t), ctypes.c_double(h), 1, *self._flags) > 1:
            raise SimulationError(f"{self.name}: doStep at t = {t:g} s was refused; its message is on stderr")

    def get(self) -> list[float]:
        if self._get(*self._get_args) > 1:
            raise SimulationError(f"{self.name}: {self._names[2]} was refused; its message is on stderr")
        return self._out[:]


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
        self.components: dict[str, Component] = {}
        try:
            for name in STEP_ORDER:
                self.components[name] = Component(name, fmus[name])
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
            feeds = [(signal, comp.vr(var)) for signal, targets in EXPERIMENT_INPUTS.items()
                     for target, var in targets if target == name]
            links = [(c.source, comps[c.source].outputs.index(c.source_variable)) for c in CONNECTIONS
                     if c.target == name]
            in_vrs = [vr for _, vr in feeds] + [comp.vr(c.target_variable) for c in CONNECTIONS if c.target == name]
            self._plan.append((comp, [f for f, _ in feeds], links, comp.real_io(in_vrs, comp.output_vrs)))
        #: each component's outputs as last read (after initialization or its last step)
        self.latest: dict[str, list[float]] = {}

    def _set_inputs(self, entry, signals):
        comp, feed_names, links, io = entry
        latest = self.latest
        io.set([signals.get(f, 0.0) for f in feed_names] + [latest[src][i] for src, i in links])

    def _read_outputs(self, entry) -> list[float]:
        values = self.latest[entry[0].name] = entry[3].get()
        return values

    def initialize(self, signals: Mapping[str, float]) -> None:
        """Set up, initialize with the experiment inputs at t = 0, and let the outputs settle.

        The plant initializes first (its initial outputs depend only on its parameters
        and the experiment inputs); the controller then reads them.
        """
        for comp in self.components.values():
            comp.enter_initialization(0.0, self.start_values.get(comp.name, {}))
        for name in STEP_ORDER:
            self.latest[name] = [0.0] * len(self.components[name].outputs)
        for entry in reversed(self._plan):
            self._set_inputs(entry, signals)
            entry[0].slave.exitInitializationMode()
            self._read_outputs(entry)

    def reset(self, signals: Mapping[str, float],
              start_values: Mapping[str, Mapping[str, object]] | None = None) -> None:
        """fmi2Reset every component, then set the start values and initialize again.

        The next run starts exactly as on freshly instantiated FMUs, without
        extracting or instantiating them again. ``start_values`` replaces the ones
        given at construction (parameters not named go back to the FMU's defaults).
        """
        for comp in self.components.values():
            comp.slave.reset()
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
        row = [t] + [signals.get(name, 0.0) for name in EXPERIMENT_INPUTS]
        last = len(self._plan) - 1
        h = self.step_size
        for i, entry in enumerate(self._plan):
            self._set_inputs(entry, signals)
            if i == last:
                row += self.latest[entry[0].name]
                if advance_last:
                    entry[3].step(t, h)
                    self._read_outputs(entry)
            else:
                entry[3].step(t, h)
                row += self._read_outputs(entry)
        return row

    def run(self, signals: Callable[[float], Mapping[str, float]], start_step: int, stop_time: float,
            out: dict[str, list[float]]) -> None:
        """Step from step index ``start_step`` through ``stop_time``, appending rows to ``out``."""
        n = int(round(stop_time / self.step_size)) + 1
        series = [out.setdefault(c, []) for c in self.columns]
        for k in range(start_step, n):
            t = k * self.step_size
            row = self.step(t, signals(t), advance_last=k < n - 1)
            for col, value in zip(series, row):
                col.append(value)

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
