"""The Python side of the embedded-Python FMU runtime: a slave whose variables live in C.

``fmu_src/runtime/backend_python.c`` makes one slave per FMU instance. The C framework
(``fmu_src/runtime/framework.c``) owns the FMI state machine, the argument checks,
the logging and the values of every variable; the slave gets memoryviews on those
value arrays and is called at these points only:

==========================  ===============================================================
FMI call                    slave method
==========================  ===============================================================
fmi2Instantiate             ``SpecSlave(reals, integers, booleans, strings, call, resources,
                            instance_name)``
fmi2ExitInitializationMode  :meth:`SpecSlave.start`: check the parameters, build the model,
                            write the initial outputs
fmi2DoStep                  :meth:`SpecSlave.apply_params` if a tunable parameter changed,
                            then :meth:`SpecSlave.do_step` (``t, h`` in :attr:`SpecSlave.call`),
                            which returns an FMI status
fmi2Reset                   :meth:`SpecSlave.reset`
fmi2Get/SetFMUstate         :meth:`SpecSlave.get_state` (bytes), :meth:`SpecSlave.set_state`
fmi2DeSerializeFMUstate     :meth:`SpecSlave.check_state`
fmi2FreeInstance            :meth:`SpecSlave.close`
==========================  ===============================================================

fmi2Get/Set* never enter Python. A method that raises makes the FMI call return
fmi2Error; the runtime logs the traceback, or only the message of a
:class:`ModelError` (an error the model expects: a bad parameter or resource).
Messages for the FMI logger go into :attr:`SpecSlave.messages` as ``(status, text)``;
the runtime passes them on after every call.

The slots of the value arrays are the spec's (:meth:`fmu_src.interface.ModelSpec.slots`),
so a value is found by name without any table kept here.
"""
from __future__ import annotations

import json
import os

from ..interface import ModelSpec

#: FMI 2.0 statuses (fmi2Status)
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
#: bytes per String value in the runtime's store, its terminating NUL included (framework.h)
STRING_LENGTH = 256
#: version tag of the slave's part of a serialized FMU state
STATE_FORMAT = "grindfmu-slave-state-1"


class ModelError(ValueError):
    """An error the model expects (a bad parameter, a missing resource); the runtime logs its message alone."""

    fmi_expected = True


class SpecSlave:
    """A slave whose variables come from :attr:`spec` and live in the runtime's arrays.

    Parameters
    ----------
    reals, integers, booleans, strings, call : memoryview
        The instance's Real values (C doubles), Integer and Enumeration values (C ints),
        Boolean values (C ints), String values (``STRING_LENGTH`` bytes each,
        NUL-terminated) and the ``t, h`` of the running doStep (two doubles).
    resources : str
        The FMU's resources folder.
    instance_name : str
        The instance name the master gave.
    """

    spec: ModelSpec  #: the model's interface spec (``entry.spec`` of its :mod:`fmu_src.registry` entry)

    def __init__(self, reals, integers, booleans, strings, call, resources: str, instance_name: str):
        self.messages: list[tuple[int, str]] = []
        self._bases = (reals, integers, booleans, strings, call)
        self.r, self.i, self.b = reals.cast("d"), integers.cast("i"), booleans.cast("i")
        self.s, self.call = strings, call.cast("d")
        self.resources = resources
        self.instance_name = instance_name
        self.slots = self.spec.slots()
        sizes = self.spec.store_sizes()
        for name, view, size in (("Real", self.r, sizes["R"]), ("Integer", self.i, sizes["I"]),
                                 ("Boolean", self.b, sizes["B"]), ("String", self.s, sizes["S"] * STRING_LENGTH)):
            if len(view) < size:
                raise ModelError(f"the runtime's {name} store has {len(view)} slots, the spec needs {size}")
        self._input_slots = tuple((name, self.slots[name][1]) for name in self.spec.names("input"))
        self._parameter_names = self.spec.names("parameter")
        self._resources: dict[str, bytes] = {}
        self.model = None
        self._warned: set[str] = set()

    # ------------------------------------------------------------ values by name
    def value(self, name: str):
        """The current value of a variable, as a Python float, int, bool or str."""
        store, k = self.slots[name]
        if store == "R":
            return self.r[k]
        if store == "I":
            return self.i[k]
        if store == "B":
            return bool(self.b[k])
        raw = bytes(self.s[k * STRING_LENGTH:(k + 1) * STRING_LENGTH])
        return raw.split(b"\0", 1)[0].decode("utf-8", "replace")

    def parameters(self) -> dict:
        """Every parameter's current value by FMI name (for ``entry.params`` and ``entry.model``)."""
        return {name: self.value(name) for name in self._parameter_names}

    def open_resource(self, name: str) -> bytes:
        """A resource file of the FMU by name (or by its absolute path), read once per instance.

        Raises
        ------
        ModelError
            If the file cannot be read.
        """
        if name not in self._resources:
            try:
                with open(os.path.join(self.resources, name), "rb") as f:
                    self._resources[name] = f.read()
            except OSError as exc:
                raise ModelError(f"resource {name!r}: {exc.strerror or exc}") from None
        return self._resources[name]

    # ------------------------------------------------------------ logging
    def log(self, status: int, text: str) -> None:
        """Queue a message for the FMI logger."""
        self.messages.append((status, text))

    def warn_once(self, key: str, text: str) -> None:
        """Log a warning the first time ``key`` occurs since it last cleared."""
        if key not in self._warned:
            self._warned.add(key)
            self.log(WARNING, text)

    def clear_warning(self, key: str) -> None:
        self._warned.discard(key)

    def refuse_step(self, step_size: float) -> str | None:
        """Why a step cannot be taken (a bad step size or a non-finite input), or None.

        The messages are the C twins' (``fw_refuse_step``).
        """
        if not 0.0 < step_size < float("inf"):
            return f"communication step {step_size!r} s must be positive and finite"
        r = self.r
        for name, k in self._input_slots:
            value = r[k]
            if value - value != 0.0:  # NaN or +-inf
                return f"input {name} = {value!r} is not finite; the outputs hold their last values"
        return None

    # ------------------------------------------------------------ the runtime's calls
    def start(self) -> None:
        """fmi2ExitInitializationMode: build the model from the parameters and write the initial outputs."""
        self.model = None
        self.model = self.build()
        self.bind()
        self.initial_outputs()

    def bind(self) -> None:
        """Cache what :meth:`do_step` needs from a new model or new parameters (nothing by default)."""

    def build(self):
        """A new model from the current parameters (ModelError naming a bad one)."""
        raise NotImplementedError

    def initial_outputs(self) -> None:
        """Write the outputs before the first step."""
        raise NotImplementedError

    def apply_params(self) -> None:
        """Take over changed tunable parameters (ModelError naming a bad one: the step is refused)."""
        raise NotImplementedError

    def do_step(self) -> int:
        """One communication step from ``t`` over ``h`` (:attr:`call`); returns an FMI status."""
        raise NotImplementedError

    def safe_outputs(self) -> None:
        """Put the outputs in their safe state (after a failure)."""

    def reset(self) -> None:
        """fmi2Reset: forget the model; the runtime has set every value to its start value."""
        self.model = None
        self._warned.clear()

    def get_state(self) -> bytes:
        """The model's internal state as bytes (the runtime keeps the values itself)."""
        model = None if self.model is None else self.model.get_state()
        return json.dumps({"format": STATE_FORMAT, "model": model}).encode()

    def check_state(self, blob: bytes) -> dict:
        """The decoded state, or ModelError if ``blob`` is not one :meth:`get_state` made."""
        try:
            state = json.loads(blob.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise ModelError(f"not a serialized slave state ({exc})") from None
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT or "model" not in state \
                or not (state["model"] is None or isinstance(state["model"], dict)):
            raise ModelError("not a serialized slave state of this runtime")
        return state

    def set_state(self, blob: bytes) -> None:
        """Restore a state of :meth:`get_state`; the runtime has restored the values.

        A new model is built from the restored parameters and takes the state, so a
        state that cannot be restored leaves the current model untouched.
        """
        state = self.check_state(blob)
        if state["model"] is None:
            self.model = None
            return
        model = self.build()
        model.set_state(state["model"])
        self.model = model
        self.bind()

    def close(self) -> None:
        """fmi2FreeInstance: release the views on the instance's memory, which the runtime frees next.

        Afterwards any access to a value raises ValueError instead of touching freed memory.
        """
        for view in (self.r, self.i, self.b, self.call) + self._bases:
            view.release()
        self.model = None
