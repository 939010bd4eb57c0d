"""The spec-driven pythonfmu slave that both FMUs build on.

It registers one FMI variable per :class:`~fmu_src.interface.Variable`, in the
spec's order (so value references are spec positions), keeps every value as an
attribute of the same name, and saves the complete internal state, not only the
registered variables, for ``fmi2GetFMUstate``/``fmi2SerializeFMUstate``.

Instantiation errors (a missing or corrupt resource) are written to stderr and
to the FMI logger before they are raised, so they are visible even with logging off.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status, Fmi2Variability

from ..interface import ModelSpec
from ..parameters import check_bounds, fmi_name

#: resource file with start values that the build overrides (optional)
START_VALUES_FILE = "start_values.json"

#: Namespaces of executed slave scripts (see :func:`hold_slave_namespace`).
_SLAVE_NAMESPACES: list[dict] = []


def hold_slave_namespace(namespace: dict) -> None:
    """Keep one reference to the slave script's module namespace per execution of the script.

    pythonfmu 0.7.0's binary (``findClass``) re-executes the slave script on every
    ``fmi2Instantiate`` and then releases a *borrowed* reference to the module's
    ``__dict__``. After a few instantiations in one process the dict is freed and the
    host crashes. The generated script calls this once per execution, so the
    reference count stays balanced (one list slot per instantiation).
    """
    _SLAVE_NAMESPACES.append(namespace)


_FMI_TYPES = {"Real": Real, "Integer": Integer, "Enumeration": Integer, "Boolean": Boolean, "String": String}
_PY_TYPES = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool, "String": str}


class InitializationError(ValueError):
    """Parameters or resources that make no sense; the message names the culprit."""


class SpecSlave(Fmi2Slave):
    """A pythonfmu slave whose variables come from :attr:`spec`."""

    spec: ModelSpec
    author = "grindfmu"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = self.spec.model_name
        self.description = self.spec.description
        self.model = None
        self._inputs = frozenset(self.spec.names("input"))
        self.failure = None
        self.params_changed = False
        try:
            starts = self._read_start_values()
            for v in self.spec.variables:
                setattr(self, v.name, _PY_TYPES[v.type](starts.get(v.name, v.start)))
        except Exception as exc:
            self.report(f"{self.spec.model_name} instance {self.instance_name!r} cannot be instantiated: {exc}",
                        Fmi2Status.fatal)
            raise
        for v in self.spec.variables:
            self.register_variable(self._fmi_variable(v))
        self._real_names = {vr: v.name for vr, v in enumerate(self.spec.variables) if v.type == "Real"}

    # ---------------------------------------------------------------- set-up
    def _read_start_values(self) -> dict:
        path = os.path.join(self.resources or "", START_VALUES_FILE)
        if not os.path.exists(path):
            return {}
        with open(path, encoding="utf-8") as f:
            values = json.load(f)
        unknown = sorted(set(values) - {v.name for v in self.spec.variables})
        if unknown:
            raise InitializationError(f"{START_VALUES_FILE} names unknown variables: {', '.join(unknown)}")
        return values

    def _fmi_variable(self, v):
        kwargs = dict(causality=Fmi2Causality[v.causality], variability=Fmi2Variability[v.variability],
                      description=v.description)
        if v.initial is not None:
            kwargs["initial"] = Fmi2Initial[v.initial]
        if v.causality == "parameter" or v.causality == "input":
            convert, name = _PY_TYPES[v.type], v.name
            kwargs["setter"] = lambda value: self._set_value(name, convert(value))
        return _FMI_TYPES[v.type](v.name, **kwargs)

    # ------------------------------------------------- fast Real get/set paths
    # pythonfmu's generic get_real/set_real go through a getter and a setter closure
    # per variable with type checks; these run on every step, so they are direct.

    def get_real(self, vrs):
        names = self._real_names
        out = []
        for vr in vrs:
            name = names.get(vr)
            if name is None:
                self.report(f"getReal: value reference {vr} is not a Real variable of {self.spec.model_name}")
                out.append(float("nan"))
            else:
                out.append(getattr(self, name))
        return out

    def set_real(self, vrs, values):
        names, inputs = self._real_names, self._inputs
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name is None:
                self.report(f"setReal: value reference {vr} is not a settable Real variable "
                            f"of {self.spec.model_name}; ignored")
                continue
            setattr(self, name, value)
            if name not in inputs and self.model is not None:
                self.params_changed = True

    def _set_value(self, name: str, value) -> None:
        setattr(self, name, value)
        if self.model is not None and name not in self._inputs:
            self.params_changed = True

    def params_of(self, params_class):
        """A parameter dataclass filled from this slave's current values, checked.

        Raises
        ------
        InitializationError
            Naming every parameter that is out of its bounds or inconsistent.
        """
        params = params_class(**{f.name: getattr(self, fmi_name(f.name)) for f in dataclasses.fields(params_class)})
        problems = check_bounds(params) + params.problems()
        if problems:
            raise InitializationError("; ".join(problems))
        return params

    def report(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log through the FMI logger and, for errors, also on stderr."""
        self.log(message, status)
        if status >= Fmi2Status.error:
            print(f"[{self.spec.model_name}] {message}", file=sys.stderr, flush=True)

    # --------------------------------------------------------- FMI call hooks
    # pythonfmu 0.7.0 turns an exception in any call after instantiation into
    # fmi2Fatal and then frees the slave's Python objects twice, which crashes the
    # host later. So no hook below raises: errors are logged (and printed), the
    # outputs go to a safe state, and doStep refuses with fmi2Discard.

    def exit_initialization_mode(self):
        try:
            self.start()
            self.failure = None
        except Exception as exc:
            self.fail(f"initialization failed: {exc}")
        self.params_changed = False

    def fail(self, message: str) -> None:
        """Refuse every further step with ``message``; set the outputs to their safe values."""
        self.failure = message
        self.model = None
        self.safe_outputs()
        self.report(message, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure is not None or self.model is None:
            self.report(f"doStep at t = {current_time} refused: "
                        f"{self.failure or 'exitInitializationMode was not called'}", Fmi2Status.error)
            return False
        try:
            if self.params_changed:
                self.params_changed = False
                self.apply_params()
            return self.advance(current_time, step_size)
        except InitializationError as exc:
            self.report(f"doStep at t = {current_time}: {exc}", Fmi2Status.error)
            return False
        except Exception as exc:  # a bug must not take the host down
            self.fail(f"doStep at t = {current_time} failed: {type(exc).__name__}: {exc}")
            return False

    def start(self) -> None:
        """Build the model from the parameters and compute the initial outputs."""
        raise NotImplementedError

    def apply_params(self) -> None:
        """Take over changed tunable parameters."""
        raise NotImplementedError

    def advance(self, current_time: float, step_size: float) -> bool:
        """One communication step of the model; False (fmi2Discard) to refuse it."""
        raise NotImplementedError

    def safe_outputs(self) -> None:
        """Put the outputs in their safe state (used when the instance has failed)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def _get_fmu_state(self):
        return {"values": {v.name: getattr(self, v.name) for v in self.spec.variables},
                "model": None if self.model is None else self.model.get_state()}

    def _set_fmu_state(self, state):
        for name, value in state["values"].items():
            setattr(self, name, value)
        if state["model"] is not None:
            if self.model is None:
                self.start()
            self.apply_params()
            self.model.set_state(state["model"])
        self.params_changed = False
