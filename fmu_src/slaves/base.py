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
import math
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


#: FMI type of a get/set call -> the spec types it may address
_CALL_TYPES = {"Real": ("Real",), "Integer": ("Integer", "Enumeration"), "Boolean": ("Boolean",),
               "String": ("String",)}
_DEFAULTS = {"Real": float("nan"), "Integer": 0, "Boolean": False, "String": ""}


class SpecSlave(Fmi2Slave):
    """A pythonfmu slave whose variables come from :attr:`spec`.

    No FMI entry point raises after instantiation: pythonfmu 0.7.0 turns an
    exception into fmi2Fatal and then frees the slave's Python objects twice, which
    crashes the host later. Misuse is logged with a message naming the variable
    (status error, category logStatusError, and on stderr) and is otherwise
    ignored; a refused step returns fmi2Discard, the only non-OK status pythonfmu
    lets ``do_step`` return.

    Rules for setting a value: inputs at any time; parameters before the end of
    initialization; ``tunable`` parameters also later (taken over at the next step);
    outputs never.
    """

    spec: ModelSpec
    author = "grindfmu"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = self.spec.model_name
        self.description = self.spec.description
        self.model = None
        self.failure = None
        self.params_changed = False
        self._by_vr = self.spec.variables
        self._inputs = self.spec.names("input")
        self._input_set = frozenset(self._inputs)
        self._real_names = {vr: v.name for vr, v in enumerate(self._by_vr) if v.type == "Real"}
        self._warned: set[str] = set()
        try:
            starts = self._read_start_values()
            for v in self.spec.variables:
                setattr(self, v.name, _PY_TYPES[v.type](starts.get(v.name, v.start)))
        except Exception as exc:
            self.report(f"{self.spec.model_name} instance {self.instance_name!r} cannot be instantiated: {exc}",
                        Fmi2Status.fatal)
            raise
        for v in self.spec.variables:
            self.register_variable(_FMI_TYPES[v.type](
                v.name, causality=Fmi2Causality[v.causality], variability=Fmi2Variability[v.variability],
                description=v.description, **({"initial": Fmi2Initial[v.initial]} if v.initial else {})))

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

    def warn_once(self, key: str, message: str) -> None:
        """Log a warning the first time ``key`` occurs since it last cleared."""
        if key not in self._warned:
            self._warned.add(key)
            self.report(message, Fmi2Status.warning)

    def clear_warning(self, key: str) -> None:
        self._warned.discard(key)

    def non_finite_input(self) -> tuple[str, float] | None:
        """The first input that is NaN or infinite, with its value."""
        for name in self._inputs:
            value = getattr(self, name)
            if value - value != 0.0:  # NaN or +-inf, without a function call per input
                return name, value
        return None

    # ------------------------------------------------------- get and set
    def _get(self, vrs, call_type: str) -> list:
        out = []
        for vr in vrs:
            v = self._by_vr[vr] if 0 <= vr < len(self._by_vr) else None
            if v is None or v.type not in _CALL_TYPES[call_type]:
                self.report(f"get{call_type}: value reference {vr} is not a{'n' if call_type[0] in 'IE' else ''} "
                            f"{call_type} variable of {self.spec.model_name}")
                out.append(_DEFAULTS[call_type])
            else:
                out.append(getattr(self, v.name))
        return out

    def _refusal(self, v, vr: int, call_type: str) -> str | None:
        if v is None or v.type not in _CALL_TYPES[call_type]:
            return f"value reference {vr} is not a settable {call_type} variable of {self.spec.model_name}"
        if v.causality == "input":
            return None
        if v.causality != "parameter":
            return f"{v.causality} {v.name} cannot be set"
        if self.model is not None and v.variability != "tunable":
            return f"{v.variability} parameter {v.name} cannot be set after initialization"
        return None

    def _set(self, vrs, values, call_type: str) -> None:
        convert = _PY_TYPES[call_type]
        for vr, value in zip(vrs, values):
            v = self._by_vr[vr] if 0 <= vr < len(self._by_vr) else None
            problem = self._refusal(v, vr, call_type)
            if problem is not None:
                self.report(f"set{call_type}: {problem}; ignored")
                continue
            setattr(self, v.name, convert(value))
            if v.causality == "parameter" and self.model is not None:
                self.params_changed = True

    def get_real(self, vrs):
        names = self._real_names
        try:
            return [getattr(self, names[vr]) for vr in vrs]  # the per-step path
        except KeyError:
            return self._get(vrs, "Real")

    def set_real(self, vrs, values):
        names, inputs = self._real_names, self._input_set
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name in inputs:  # the per-step path
                setattr(self, name, value)
            else:
                self._set([vr], [value], "Real")

    def get_integer(self, vrs):
        return self._get(vrs, "Integer")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def get_string(self, vrs):
        return self._get(vrs, "String")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String")

    # --------------------------------------------------------- FMI call hooks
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
                self.apply_params()  # a bad value raises: every step is refused until it is fixed
                self.params_changed = False
            return self.advance(current_time, step_size)
        except InitializationError as exc:
            self.report(f"doStep at t = {current_time}: {exc}", Fmi2Status.error)
            return False
        except Exception as exc:  # a bug must not take the host down
            self.fail(f"doStep at t = {current_time} failed: {type(exc).__name__}: {exc}")
            return False

    def refuse_step(self, current_time: float, step_size: float) -> str | None:
        """Why this step cannot be taken (a bad step size or a non-finite input), or None."""
        if not 0.0 < step_size < math.inf:
            return f"communication step {step_size} s must be positive and finite"
        bad = self.non_finite_input()
        if bad is not None:
            return f"input {bad[0]} = {bad[1]} is not finite; the outputs hold their last values"
        return None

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
                "failure": self.failure,
                "model": None if self.model is None else self.model.get_state()}

    def _set_fmu_state(self, state):
        try:
            if "invalid" in state:
                raise ValueError(state["invalid"])
            saved = {v.name: getattr(self, v.name) for v in self.spec.variables}
            for name, value in state["values"].items():
                setattr(self, name, value)
            try:
                if state["model"] is not None:
                    if self.model is None:
                        self.start()
                    self.apply_params()
                    self.model.set_state(state["model"])
                self.failure = state.get("failure")
            except Exception:
                for name, value in saved.items():
                    setattr(self, name, value)
                raise
            self.params_changed = False
        except Exception as exc:
            self.report(f"setFMUstate: the state cannot be restored ({type(exc).__name__}: {exc}); "
                        "the instance keeps its current state")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        try:
            value = json.loads(state.decode("utf-8"))
            if not isinstance(value, dict) or "values" not in value:
                raise ValueError("not a serialized grindfmu state")
            return value
        except Exception as exc:
            return {"invalid": f"deserialization failed: {exc}"}
