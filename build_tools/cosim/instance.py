"""One instantiated FMU under fmpy, its variables by name: the one fmpy wrapper of grindfmu.

:class:`FmuInstance` wraps fmpy's ``FMU2Slave`` or ``FMU3Slave`` (whichever the FMU's
``fmiVersion`` asks for) in fmpy's style: variables are looked up by name in the model
description (:func:`fmpy.read_model_description`), values go in and out as Python
numbers, and every log message of the FMU is kept in :attr:`FmuInstance.messages`.
The fmpy master (:mod:`build_tools.cosim.master`), the examples and the tests all use it.

Every FMI call returns the FMU's status (``OK`` ... ``FATAL``) instead of raising, so a
caller can test a refusal as easily as a success; :meth:`FmuInstance.check` turns a
refusal into a :class:`~build_tools.errors.SimulationError` that carries the FMU's own
message. :meth:`FmuInstance.real_io` prepares the per-step calls of a co-simulation loop,
with their ctypes arrays made once: fmpy's ``setReal``/``getReal`` build new ones on
every call.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

from grindfmu.build_tools.errors import SimulationError

#: FMI statuses (the same numbers in FMI 2.0 and 3.0)
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

#: fmpy's setter and getter of each variable type, by FMI version
_ACCESS = {2: {"Real": ("setReal", "getReal"), "Integer": ("setInteger", "getInteger"),
               "Enumeration": ("setInteger", "getInteger"), "Boolean": ("setBoolean", "getBoolean"),
               "String": ("setString", "getString")},
           3: {"Float64": ("setFloat64", "getFloat64"), "Int32": ("setInt32", "getInt32"),
               "Enumeration": ("setInt64", "getInt64"), "Boolean": ("setBoolean", "getBoolean"),
               "String": ("setString", "getString")}}
#: the FMU-state calls, by FMI version (fmpy spells them differently)
_STATE_CALLS = {2: ("getFMUstate", "setFMUstate", "freeFMUstate", "serializeFMUstate", "deSerializeFMUstate"),
                3: ("getFMUState", "setFMUState", "freeFMUState", "serializeFMUState", "deserializeFMUState")}


class FmuInstance:
    """One instance of an FMU (FMI 2.0 or 3.0 co-simulation), its variables by name.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    name : str
        The instance name given to the FMU.
    logging_on : bool
        Ask the FMU for its warnings and information too (errors always reach the log).
    echo : bool
        Also print every log message on stderr (as fmpy's default logger does).
    unzipdir : path, optional
        An extracted copy of the FMU to use (kept on :meth:`free`); by default the FMU is
        extracted into a temporary folder, removed on :meth:`free`.

    Raises
    ------
    SimulationError
        If the FMU does not exist or does not instantiate (with its message).
    """

    def __init__(self, path: str | Path, name: str = "instance", *, logging_on: bool = False, echo: bool = False,
                 unzipdir: str | Path | None = None):
        self.name = name
        self.path = Path(path)
        if not self.path.exists():
            raise SimulationError(f"{name}: FMU {self.path} does not exist")
        self.description = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.fmi_version = 3 if self.description.fmiVersion.startswith("3") else 2
        #: every message the FMU logged: (status, text)
        self.messages: list[tuple[int, str]] = []
        self._echo = echo
        self._own_dir = unzipdir is None
        self.unzipdir = extract(str(self.path)) if unzipdir is None else str(unzipdir)
        cls = FMU3Slave if self.fmi_version == 3 else FMU2Slave
        cwd = os.getcwd()
        try:
            self.fmu = cls(guid=self.description.guid, unzipDirectory=self.unzipdir,
                           modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        except Exception as exc:  # fmpy raises a bare Exception when the binary does not load
            os.chdir(cwd)  # fmpy loads from the binary's folder and does not come back when that fails
            self._remove_dir()
            why = " ".join(str(exc).replace(str(self.unzipdir).rstrip("/") + "/", "").split())
            raise SimulationError(f"{name}: cannot load the binary of {self.path.name}: {why} "
                                  "(grindfmu validate checks the binaries)") from None
        try:
            if self.fmi_version == 2:
                #: the FMI 2.0 callbacks given to the FMU (kept alive with the instance)
                self.callbacks = fmi2CallbackFunctions()
                self.callbacks.logger = fmi2CallbackLoggerTYPE(
                    lambda env, instance, status, category, message: self._log(status, message))
                self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
                self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
                self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
            else:
                self.fmu.instantiate(loggingOn=logging_on,
                                     logMessage=lambda env, status, category, message: self._log(status, message))
        except Exception as exc:
            self._remove_dir()
            why = self.last_error() or f"{exc}"
            raise SimulationError(f"{name}: cannot instantiate {self.path.name}: {why}") from None
        self.outputs = [v.name for v in self.description.modelVariables if v.causality == "output"]

    # ------------------------------------------------------------ the log
    def _log(self, status: int, message: bytes) -> None:
        text = message.decode("utf-8", "replace")
        if self.fmi_version == 2:
            text = text.replace("%%", "%")  # an FMI 2.0 message is a printf format
        self.messages.append((int(status), text))
        if self._echo:
            print(f"[{self.name}] {text}", file=sys.stderr)

    def errors(self) -> list[str]:
        """The messages logged with status Error or Fatal, oldest first."""
        return [text for status, text in self.messages if status >= ERROR]

    def last_error(self) -> str:
        """The latest Error or Fatal message, or ``""``."""
        errors = self.errors()
        return errors[-1] if errors else ""

    def check(self, status: int, what: str) -> int:
        """``status`` if it is OK or Warning; else SimulationError naming ``what`` with the FMU's message."""
        if status > WARNING:
            raise SimulationError(f"{self.name}: {what} was refused: {self.last_error() or f'status {status}'}")
        return status

    def call(self, method: str, *args, **kwargs):
        """Call a method of fmpy's slave; its result, OK for none, or the FMI status it raised with."""
        try:
            result = getattr(self.fmu, method)(*args, **kwargs)
        except FMICallException as exc:
            return exc.status
        return OK if result is None else result

    # ------------------------------------------------------------ variables by name
    def variable(self, name: str):
        """The model description's variable ``name`` (SimulationError naming it otherwise)."""
        try:
            return self.variables[name]
        except KeyError:
            raise SimulationError(f"{self.name} has no variable {name!r}") from None

    def vr(self, name: str) -> int:
        """The value reference of a variable."""
        return self.variable(name).valueReference

    def set(self, values: Mapping[str, object] | None = None, **more: object) -> int:
        """Set variables by name, each with the setter of its type; the worst status."""
        status = OK
        for name, value in {**(values or {}), **more}.items():
            v = self.variable(name)
            status = max(status, self.call(_ACCESS[self.fmi_version][v.type][0], [v.valueReference], [value]))
        return status

    def get(self, name: str):
        """The current value of a variable, by the getter of its type."""
        v = self.variable(name)
        return getattr(self.fmu, _ACCESS[self.fmi_version][v.type][1])([v.valueReference])[0]

    def get_reals(self, names: Sequence[str]) -> list[float]:
        """The current values of Real (Float64) variables."""
        return list(getattr(self.fmu, _ACCESS[self.fmi_version]["Float64" if self.fmi_version == 3 else "Real"][1])(
            [self.vr(n) for n in names]))

    # ------------------------------------------------------------ the lifecycle
    def enter_initialization(self, start_values: Mapping[str, object] | None = None, start_time: float = 0.0,
                             **more: object) -> int:
        """Set up the experiment at ``start_time``, set the start values and enter initialization mode."""
        start_values = {**(start_values or {}), **more}
        if self.fmi_version == 2:
            status = self.call("setupExperiment", startTime=start_time)
            if status > WARNING:
                return status
            status = max(status, self.set(start_values))
            return status if status > WARNING else max(status, self.call("enterInitializationMode"))
        status = self.set(start_values)
        return status if status > WARNING else max(status, self.call("enterInitializationMode", startTime=start_time))

    def exit_initialization(self) -> int:
        return self.call("exitInitializationMode")

    def start(self, start_values: Mapping[str, object] | None = None, start_time: float = 0.0, **more) -> int:
        """Initialize with these start values: enter and exit initialization mode; the worst status."""
        status = self.enter_initialization({**(start_values or {}), **more}, start_time)
        return status if status > WARNING else max(status, self.exit_initialization())

    def step(self, t: float = 0.0, h: float | None = None) -> int:
        """One ``doStep`` from ``t`` over ``h``: by default the step of the FMU's default experiment; its status."""
        result = self.call("doStep", t, self.default_step if h is None else h)
        # fmpy's FMI 3.0 doStep returns its output arguments (eventHandlingNeeded, ...) and raises on an error
        return OK if isinstance(result, tuple) else result

    @property
    def default_step(self) -> float:
        """The communication step of the FMU's default experiment [s] (1 ms if it declares none)."""
        experiment = self.description.defaultExperiment
        return float(experiment.stepSize) if experiment is not None and experiment.stepSize else 1e-3

    def reset(self) -> int:
        return self.call("reset")

    def terminate(self) -> int:
        return self.call("terminate")

    def get_state(self):
        return self.call(_STATE_CALLS[self.fmi_version][0])

    def set_state(self, state) -> int:
        return self.call(_STATE_CALLS[self.fmi_version][1], state)

    def free_state(self, state) -> int:
        return self.call(_STATE_CALLS[self.fmi_version][2], state)

    def serialize(self, state) -> bytes:
        return self.call(_STATE_CALLS[self.fmi_version][3], state)

    def deserialize(self, blob: bytes):
        return self.call(_STATE_CALLS[self.fmi_version][4], blob)

    def free(self) -> None:
        """Terminate (if it can be), free the instance and remove the folder it was extracted into."""
        try:
            self.call("terminate")
        finally:
            self.fmu.freeInstance()
            self._remove_dir()

    def _remove_dir(self) -> None:
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def real_io(self, inputs: Sequence[str], outputs: Sequence[str]) -> RealIO:
        """Prepared calls that set the Real ``inputs``, step and get the Real ``outputs`` (names)."""
        return RealIO(self, [self.vr(n) for n in inputs], [self.vr(n) for n in outputs])


class RealIO:
    """The per-step FMI calls of one instance with their ctypes arguments made once.

    A co-simulation loop calls these thousands of times a second; they call the raw
    ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` (or FMI 3.0's ``Float64`` ones) of the
    FMU's library with arrays allocated here, and raise :class:`SimulationError` with the
    FMU's message when a call returns more than Warning.
    """

    def __init__(self, instance: FmuInstance, in_vrs: Sequence[int], out_vrs: Sequence[int]):
        self.instance = instance
        dll, v = instance.fmu.dll, instance.fmi_version
        names = (("fmi2SetReal", "fmi2DoStep", "fmi2GetReal") if v == 2 else
                 ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64"))
        self._set, self._step, self._get = (dll[f] for f in names)
        self._names = names
        for function in (self._set, self._step, self._get):
            function.restype = ctypes.c_int
        handle = ctypes.c_void_p(instance.fmu.component)
        self._handle = handle
        self._in = (fmi2Real * len(in_vrs))()  # fmi3Float64 and fmi3ValueReference are the same C types
        self._out = (fmi2Real * len(out_vrs))()
        in_ref = (fmi2ValueReference * len(in_vrs))(*in_vrs)
        out_ref = (fmi2ValueReference * len(out_vrs))(*out_vrs)
        n_in, n_out = ctypes.c_size_t(len(in_vrs)), ctypes.c_size_t(len(out_vrs))
        if v == 2:
            self._set_args = (handle, in_ref, n_in, self._in)
            self._get_args = (handle, out_ref, n_out, self._out)
            self._flags = ()
        else:
            self._set_args = (handle, in_ref, n_in, self._in, n_in)
            self._get_args = (handle, out_ref, n_out, self._out, n_out)
            self._flags = tuple(ctypes.byref(x) for x in (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(),
                                                           fmi3Float64()))

    def _refused(self, what: str) -> SimulationError:
        inst = self.instance
        return SimulationError(f"{inst.name}: {what} was refused: {inst.last_error() or 'no message'}")

    def set(self, values: Sequence[float]) -> None:
        self._in[:] = values
        if self._set(*self._set_args) > WARNING:
            raise self._refused(self._names[0])

    def step(self, t: float, h: float) -> None:
        if self._step(self._handle, ctypes.c_double(t), ctypes.c_double(h), 1, *self._flags) > WARNING:
            raise self._refused(f"doStep at t = {t:g} s")

    def get(self) -> list[float]:
        if self._get(*self._get_args) > WARNING:
            raise self._refused(self._names[2])
        return self._out[:]
