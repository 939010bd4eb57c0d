"""What an interface spec is made of: variables, units, and the spec of one FMU.

Each model declares its spec beside it (``controller/interface.py``,
``plant/interface.py``) with the helpers here; :mod:`fmu_src.registry` collects
them. The slaves register their variables from the specs, :mod:`modeldescription`
writes modelDescription.xml from them, and the docs and tests read them.
Value references are the positions in :attr:`ModelSpec.variables`, in order,
and the slots of the runtime's value arrays follow from the same order; they are
never written by hand.

Parameters are not listed by hand: :func:`parameters_of` makes them from the
parameter dataclasses, so each is declared exactly once.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .parameters import ParameterError, fmi_name

BAR = 1e5  #: Pa per bar: the one home of the factor (the models and UNITS use it)

#: Units used by the FMUs: name -> SI base-unit exponents, plus ``factor`` (value in SI =
#: factor * value) and optional display units {name: (factor, offset)} where
#: display = factor * value + offset.
UNITS: dict[str, dict[str, Any]] = {
    "bar": {"kg": 1, "m": -1, "s": -2, "factor": BAR},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "m": {"m": 1},
    "m2": {"m": 2},
    "kg": {"kg": 1},
    "s": {"s": 1},
    "rad": {"rad": 1, "display": {"deg": (57.29577951308232, 0.0)}},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "bar/s": {"kg": 1, "m": -1, "s": -3, "factor": 1e5},
    "bar/s2": {"kg": 1, "m": -1, "s": -4, "factor": 1e5},
    "bar/V": {"m": -3, "s": 1, "A": 1, "factor": 1e5},
    "bar/(V.s2)": {"m": -3, "s": -1, "A": 1, "factor": 1e5},
    "V/bar": {"m": 3, "s": -1, "A": -1, "factor": 1e-5},
    "V/(bar.s)": {"m": 3, "s": -2, "A": -1, "factor": 1e-5},
    "V.s/bar": {"m": 3, "A": -1, "factor": 1e-5},
}


#: the value array of the runtime that holds each FMI type
STORE_OF_TYPE = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S"}


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 scalar variable.

    Attributes
    ----------
    name : str
        FMI name; also the slave attribute (or parameter field) it maps to.
    type : str
        ``Real``, ``Integer``, ``Boolean``, ``String`` or ``Enumeration``.
    causality, variability : str
        FMI 2.0 causality and variability.
    start : float, int, bool or str
        Start value.
    unit : str or None
        A key of :data:`UNITS`.
    description : str
        One line for the XML and the docs.
    initial : str or None
        FMI 2.0 ``initial`` attribute (None = the standard's default).
    min, max : float or None
        Declared bounds.
    enum : tuple of str or None
        Item names of an Enumeration, for the values 0, 1, 2, ...
    depends_on : tuple of str
        For outputs: inputs with direct feedthrough (none here: outputs change only in doStep).
    initial_depends_on : tuple of str or None
        For outputs with ``initial="calculated"``: the inputs and parameters their
        initial value is computed from.
    """

    name: str
    type: str
    causality: str
    variability: str
    start: Any
    unit: str | None
    description: str
    initial: str | None = None
    min: float | None = None
    max: float | None = None
    enum: tuple[str, ...] | None = None
    depends_on: tuple[str, ...] = ()
    initial_depends_on: tuple[str, ...] | None = None

    def convert(self, value: Any) -> Any:
        """``value`` in this variable's Python type: float, int, bool or str.

        An Enumeration takes its value or an item's name; a Real takes any int or float;
        nothing takes a bool but a Boolean. Bounds are not checked here
        (:func:`fmu_src.parameters.check_bounds` checks them on the parameter dataclass).

        Raises
        ------
        ParameterError
            Naming the variable and the value.
        """
        kind = self.type
        if kind == "Boolean":
            if isinstance(value, bool):
                return value
            wanted = "true or false"
        elif kind == "String":
            if isinstance(value, str):
                return value
            wanted = "a string"
        elif isinstance(value, bool):
            wanted = {"Real": "a number", "Integer": "an integer"}.get(kind, "one of " + ", ".join(self.enum or ()))
        elif kind == "Enumeration" and isinstance(value, str):
            if value in self.enum:
                return self.enum.index(value)
            wanted = "one of " + ", ".join(self.enum)
        elif kind == "Enumeration":  # its range is the parameter dataclass's to check, with the others
            if isinstance(value, int):
                return value
            wanted = "one of " + ", ".join(f"{k} ({item})" for k, item in enumerate(self.enum))
        elif kind == "Integer":
            if isinstance(value, int):
                return value
            wanted = "an integer"
        else:
            if isinstance(value, (int, float)):
                return float(value)
            wanted = "a number"
        raise ParameterError(f"{self.causality} {self.name} = {value!r} is not {wanted}")


@dataclass(frozen=True)
class ModelSpec:
    """Interface spec of one FMU: identity, default experiment and variables in value-reference order."""

    model_name: str
    description: str
    variables: tuple[Variable, ...]
    step_size: float = 0.001
    stop_time: float = 2.0

    def variable(self, name: str) -> Variable:
        """The variable called ``name`` (KeyError naming it otherwise)."""
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.model_name} has no variable {name!r}")

    def value_reference(self, name: str) -> int:
        """Value reference of ``name``: its position in :attr:`variables`."""
        return self.variables.index(self.variable(name))

    def names(self, causality: str) -> tuple[str, ...]:
        """Names of the variables of one causality, in order."""
        return tuple(v.name for v in self.variables if v.causality == causality)

    def slots(self) -> dict[str, tuple[str, int]]:
        """Each variable's place in the runtime's value arrays: name -> (store, index).

        The store is ``R`` (Real), ``I`` (Integer and Enumeration), ``B`` (Boolean) or
        ``S`` (String); the index counts the variables of that store in spec order.
        The C framework's generated ``config.h`` and the Python slaves both use this.
        """
        counters = {"R": 0, "I": 0, "B": 0, "S": 0}
        slots = {}
        for v in self.variables:
            store = STORE_OF_TYPE[v.type]
            slots[v.name] = (store, counters[store])
            counters[store] += 1
        return slots

    def store_sizes(self) -> dict[str, int]:
        """Number of variables in each store (``R``, ``I``, ``B``, ``S``)."""
        sizes = {"R": 0, "I": 0, "B": 0, "S": 0}
        for v in self.variables:
            sizes[STORE_OF_TYPE[v.type]] += 1
        return sizes


def parameters_of(params_class, exclude: tuple[str, ...] = ()) -> tuple[Variable, ...]:
    """Parameter variables declared by a parameter dataclass (see :func:`fmu_src.parameters.param`)."""
    out = []
    for f in dataclasses.fields(params_class):
        if f.name in exclude:
            continue
        meta = f.metadata
        if meta.get("enum"):
            vtype = "Enumeration"
        elif isinstance(f.default, bool):
            vtype = "Boolean"
        elif isinstance(f.default, int):
            vtype = "Integer"
        elif isinstance(f.default, str):
            vtype = "String"
        else:
            vtype = "Real"
        out.append(Variable(
            name=fmi_name(f.name), type=vtype, causality="parameter",
            variability="tunable" if meta.get("tunable") else "fixed",
            start=f.default, unit=meta.get("unit"), description=meta["description"],
            initial="exact", min=meta.get("min"), max=meta.get("max"), enum=meta.get("enum")))
    return tuple(out)


def input_variable(name, unit, start, description, **kw) -> Variable:
    """A continuous Real input."""
    return Variable(name, "Real", "input", "continuous", start, unit, description, **kw)


def output_variable(name, unit, start, description, initial_depends_on, **kw) -> Variable:
    """A Real output, calculated at initialization from ``initial_depends_on`` (``discrete=True``: discrete)."""
    return Variable(name, "Real", "output", "discrete" if kw.pop("discrete", False) else "continuous",
                    start, unit, description, initial="calculated",
                    initial_depends_on=initial_depends_on, **kw)


def model_spec(model_name: str, description: str, variables: tuple[Variable, ...]) -> ModelSpec:
    """A spec whose calculated outputs also depend, at initialization, on every parameter.

    The initial outputs are computed from the listed inputs and the model's
    parameters; listing all parameters is a safe superset of the exact set.
    """
    params = tuple(v.name for v in variables if v.causality == "parameter")
    variables = tuple(dataclasses.replace(v, initial_depends_on=v.initial_depends_on + params)
                      if v.initial_depends_on is not None else v for v in variables)
    return ModelSpec(model_name, description, variables)
