"""FMU parameters by FMI name: qualified names, one value checked, and plant-parameter files.

Sweep files (:mod:`build_tools.sweep.file`) and ``grindfmu run --set NAME=VALUE`` both
name parameters the same way: ``component.name`` with a component of
:data:`fmu_src.registry.MODELS` (``controller``, ``plant``), or the bare FMI name where
only one FMU has it. Each value is checked against the interface spec on its own: its
type (:meth:`fmu_src.interface.Variable.convert`), its enumeration items, its declared
``min``/``max`` and, for ``--set``, its unit. A whole set of values is checked together,
with the relations between them, by the registry's one parameter path
(:meth:`fmu_src.registry.ModelEntry.params`) when it runs.
"""
from __future__ import annotations

import json
import math
import os
from typing import Any

from grindfmu.build_tools.errors import DataError
from grindfmu.fmu_src.interface import Variable
from grindfmu.fmu_src.registry import MODELS


def fail(where: str, message: str):
    """Raise the one-line :class:`DataError` ``where: message``."""
    raise DataError(f"{where}: {message}")


def parameters() -> dict[str, tuple[str, Variable]]:
    """Every settable FMU parameter: ``component.name`` -> (component, variable)."""
    return {f"{component}.{v.name}": (component, v) for component, entry in MODELS.items()
            for v in entry.spec.variables if v.causality == "parameter"}


def resolve_name(name: str, where: str) -> str:
    """The qualified ``component.name`` of a parameter name (DataError if unknown or ambiguous)."""
    known = parameters()
    if name in known:
        return name
    matches = [q for q, (_, v) in known.items() if v.name == name]
    if len(matches) == 1:
        return matches[0]
    if matches:
        fail(where, f"{name} is a parameter of both FMUs; write {' or '.join(sorted(matches))}")
    fail(where, f"unknown parameter {name!r}: not a parameter of "
                + " or ".join(f"{e.name} ({c})" for c, e in MODELS.items()) + " (see grindfmu info FMU)")


def finite_number(value, where: str, key: str) -> float:
    """``value`` as a float (DataError unless it is a finite int or float, not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        fail(where, f"{key} = {value!r} is not a finite number")
    return float(value)


def in_bounds(x: float, v: Variable, where: str, key: str) -> None:
    """DataError if ``x`` is outside the variable's declared ``[min, max]``."""
    if v.min is not None and x < v.min:
        fail(where, f"{key} = {x:g} is below the parameter's minimum {v.min:g}")
    if v.max is not None and x > v.max:
        fail(where, f"{key} = {x:g} is above the parameter's maximum {v.max:g}")


def convert(value, v: Variable, where: str, key: str = "value") -> Any:
    """A value (TOML/JSON-typed) converted to the variable's type and checked against its bounds."""
    try:
        x = v.convert(value)
    except ValueError:
        wanted = {"String": "a string", "Boolean": "true or false", "Integer": "an integer",
                  "Real": "a finite number"}.get(v.type, "one of " + ", ".join(v.enum or ()))
        fail(where, f"{key} = {value!r} is not {wanted}")
    if v.type == "Real" and not math.isfinite(x):
        fail(where, f"{key} = {value!r} is not a finite number")
    if v.type == "Enumeration" and not 0 <= x < len(v.enum):
        fail(where, f"{key} = {value!r} is not one of " + ", ".join(f"{k} ({item})" for k, item in enumerate(v.enum)))
    if v.type in ("Real", "Integer"):
        in_bounds(x, v, where, key)
    return x


def _typed(text: str, v: Variable, where: str) -> Any:
    """The text of a ``--set`` value in the variable's type; a Real may end in its unit (``T=0.002s``)."""
    if v.type == "String":
        return text
    if v.type == "Boolean":
        if text.lower() not in ("true", "false", "1", "0"):
            fail(where, f"value {text!r} is not true or false")
        return text.lower() in ("true", "1")
    if v.type == "Enumeration" and not text.lstrip("-").isdigit():
        return text
    if v.type in ("Integer", "Enumeration"):
        try:
            return int(text)
        except ValueError:
            fail(where, f"value {text!r} is not an integer")
    number, unit = text, ""
    for i in range(len(text), 0, -1):  # the longest numeric prefix; the rest is a unit
        try:
            float(text[:i])
        except ValueError:
            continue
        number, unit = text[:i], text[i:].strip()
        break
    else:
        fail(where, f"value {text!r} is not a number")
    if unit and unit != (v.unit or ""):
        fail(where, f"value {text!r} is in {unit!r}, but {v.name} is declared in "
                    + (f"{v.unit!r}" if v.unit else "no unit") + " (give the number in that unit)")
    return float(number)


def parse_assignment(text: str) -> tuple[str, str, Any]:
    """``NAME=VALUE`` of ``grindfmu run --set``: (component, FMI name, checked value); DataError otherwise."""
    where = f"--set {text}"
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        fail(where, "expected NAME=VALUE, e.g. --set kp=12 or --set plant.m_l=2.5")
    qualified = resolve_name(name, where)
    component, v = parameters()[qualified]
    return component, v.name, convert(_typed(value, v, where), v, where, v.name)


def read_plant_params(path: str | os.PathLike) -> dict[str, float]:
    """Plant parameters from a JSON object file (``--plant-params``), checked as the plant FMU checks them.

    Raises
    ------
    DataError
        If the file is missing, is not a JSON object of numbers, or names an unknown
        or out-of-bounds parameter.
    """
    try:
        with open(path, encoding="utf-8") as f:
            values = json.load(f)
    except OSError as exc:
        raise DataError(f"plant parameters {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise DataError(f"plant parameters {path}: not JSON ({exc})") from None
    if not isinstance(values, dict):
        raise DataError(f"plant parameters {path}: expected a JSON object of name: value")
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DataError(f"plant parameters {path}: {name} = {value!r} is not a finite number")
    try:
        MODELS["plant"].params(values)
    except ValueError as exc:
        raise DataError(f"plant parameters {path}: {exc}") from None
    return values
