"""The engine seam: one protocol for running the closed loop, with or without FMUs.

``grindfmu run``, the experiments, the sweeps and the benchmark all run the closed loop
through an :class:`Engine`; none of them branches on how it is run.

* :class:`PythonEngine` steps the plain-Python models of ``fmu_src`` together
  (:func:`fmu_src.closed_loop.run_closed_loop`): no FMU, the reference of the co-simulation.
* :class:`FmuEngine` co-simulates the FMUs under the fmpy master
  (:class:`build_tools.cosim.master.ClosedLoop`). It instantiates them at its first run
  and resets them (``fmi2Reset``) for each next one, which gives exactly the results of
  fresh instances without extracting and instantiating them again.

Both start every parameter at the model's start value (its interface spec, or a prebuilt
FMU's own modelDescription.xml: :meth:`Engine.start_values`), set the
``start_values`` given per component over them, check them as the FMUs do (one message
naming every bad value), and return the same columns in the same order
(:data:`COLUMNS` first), bit for bit the same series.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

from grindfmu.build_tools.cosim.master import ClosedLoop
from grindfmu.build_tools.cosim.system import COMPONENTS, CONTROLLER, PLANT
from grindfmu.build_tools.errors import DataError, SimulationError
from grindfmu.fmu_src.closed_loop import INPUTS, OUTPUTS, run_closed_loop
from grindfmu.fmu_src.registry import MODELS

#: what every engine returns first, whichever ran: the time, the experiment inputs, the outputs
COLUMNS = ("time",) + INPUTS + OUTPUTS
#: engine name -> class (:func:`open_engine`)
ENGINES = ("fmu", "python")

Signals = Callable[[float], Mapping[str, float]]
StartValues = Mapping[str, Mapping[str, Any]]
Series = dict[str, list[float]]


class Engine(Protocol):
    """What runs the closed loop: :class:`PythonEngine` or :class:`FmuEngine`."""

    name: str
    step: float
    #: wall time of the last run's stepping alone, without instantiation and initialization [s]
    stepping_s: float

    def simulate(self, signals: Signals, stop_time: float, start_values: StartValues | None = None) -> Series:
        """Run from t = 0 to ``stop_time``; ``start_values``: component -> {parameter: value}."""

    def start_values(self) -> dict[str, dict[str, Any]]:
        """Component -> {parameter: start value}: what a run gets for every parameter it does not set."""

    def close(self) -> None:
        """Release what the engine holds (FMU instances); it can run again afterwards."""


def check_start_values(start_values: StartValues | None) -> dict[str, dict[str, Any]]:
    """Start values by component, each checked as its FMU checks them at initialization.

    Raises
    ------
    DataError
        Naming the component and every bad value (unknown, wrong type, out of bounds, inconsistent).
    """
    start_values = {c: dict(v) for c, v in (start_values or {}).items()}
    unknown = sorted(set(start_values) - set(MODELS))
    if unknown:
        raise DataError(f"unknown component {', '.join(unknown)}; choose one of {', '.join(MODELS)}")
    for component, values in start_values.items():
        try:
            MODELS[component].params(values)
        except ValueError as exc:
            raise DataError(f"{component}: {exc}") from None
    return start_values


def _typed(variable) -> Any:
    """The start value of an fmpy model variable in its Python type (fmpy keeps the XML's text)."""
    text = variable.start
    if variable.type == "String":
        return text
    if variable.type == "Boolean":
        return text in ("true", "1")
    if variable.type in ("Real", "Float64", "Float32"):
        return float(text)
    return int(text)


def fmu_start_values(path: str | Path) -> dict[str, Any]:
    """Every parameter's start value by name, as the FMU's modelDescription.xml declares it."""
    from fmpy import read_model_description
    return {v.name: _typed(v) for v in read_model_description(str(path)).modelVariables
            if v.causality == "parameter"}


def _ordered(series: Series) -> Series:
    return {**{k: series[k] for k in COLUMNS}, **series}


class _Context:
    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class PythonEngine(_Context):
    """The plain-Python closed loop: controller and plant models stepped together, no FMU.

    Parameters
    ----------
    step : float
        Communication step [s], a multiple of the controller period.
    """

    name = "python"

    def __init__(self, *, step: float = 1e-3):
        self.step = step
        self.stepping_s = 0.0
        #: component -> the model of the last run, in its state at the run's end
        self.models: dict[str, Any] = {}

    def simulate(self, signals: Signals, stop_time: float, start_values: StartValues | None = None) -> Series:
        start_values = check_start_values(start_values)
        try:
            models = {c: entry.model(start_values.get(c, {})) for c, entry in MODELS.items()}
        except ValueError as exc:
            raise DataError(str(exc)) from None
        t0 = time.perf_counter()
        series = run_closed_loop(signals, stop_time, step=self.step, controller=models[CONTROLLER],
                                 plant=models[PLANT])
        self.stepping_s = time.perf_counter() - t0
        self.models = models
        return _ordered(series)

    def planner(self) -> dict:
        """The controller's inverse model at the end of the last run, as a planner file holds it
        (``to_dict``: with ``planner_adaptation`` on, the adapted weights)."""
        return self.models[CONTROLLER].planner.inverse.to_dict()

    def start_values(self) -> dict[str, dict[str, Any]]:
        """The models' start values: their interface specs' (:meth:`fmu_src.registry.ModelEntry.start_values`)."""
        return {c: entry.start_values() for c, entry in MODELS.items()}

    def close(self) -> None:
        pass


class FmuEngine(_Context):
    """The FMUs under the fmpy master, instantiated once and reset for every further run.

    Parameters
    ----------
    fmus : mapping
        Component name -> FMU path (:func:`build_tools.export.fmus.fmus_for`).
    step : float
        Communication step [s].
    """

    name = "fmu"

    def __init__(self, fmus: Mapping[str, str | Path], *, step: float = 1e-3):
        missing = sorted(set(COMPONENTS) - set(fmus))
        if missing:
            raise SimulationError(f"no FMU given for {', '.join(missing)}")
        self.fmus = dict(fmus)
        self.step = step
        self.stepping_s = 0.0
        self.loop: ClosedLoop | None = None
        self._start_values: dict[str, dict[str, Any]] | None = None

    def simulate(self, signals: Signals, stop_time: float, start_values: StartValues | None = None) -> Series:
        start_values = check_start_values(start_values)
        try:
            if self.loop is None:
                self.loop = ClosedLoop(self.fmus, step=self.step, start_values=start_values)
                self.loop.initialize(signals(0.0))
            else:
                self.loop.reset(signals(0.0), start_values)
            out: Series = {}
            t0 = time.perf_counter()
            self.loop.run(signals, 0, stop_time, out)
            self.stepping_s = time.perf_counter() - t0
        except Exception:
            self.close()  # the next run gets fresh instances
            raise
        return _ordered(out)

    def start_values(self) -> dict[str, dict[str, Any]]:
        """The FMUs' own start values, from their modelDescription.xml (a prebuilt FMU may carry its own)."""
        if self._start_values is None:
            self._start_values = {c: fmu_start_values(self.fmus[c]) for c in COMPONENTS}
        return self._start_values

    def close(self) -> None:
        loop, self.loop = self.loop, None
        if loop is not None:
            loop.free()


def open_engine(name: str, *, step: float = 1e-3, fmus: Mapping[str, str | Path] | None = None) -> Engine:
    """An engine by name: ``python``, or ``fmu`` with the FMUs to run (component -> path)."""
    if name == "python":
        return PythonEngine(step=step)
    if name == "fmu":
        if fmus is None:
            raise SimulationError("the fmu engine needs the FMUs")
        return FmuEngine(fmus, step=step)
    raise DataError(f"unknown engine {name!r}; choose {' or '.join(ENGINES)}")
