"""Parameter declarations shared by the physics classes and the FMU interface specs.

A parameter is a dataclass field whose metadata carries its unit, description and
bounds. The interface specs (:mod:`fmu_src.interface`) read these fields, so a
parameter's name, default, unit and bounds are written exactly once.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

#: Python keywords cannot be field names; their FMI names are given here.
FMI_NAME_OF_FIELD = {"lambda_": "lambda"}


class ParameterError(ValueError):
    """A parameter value that is unknown, of the wrong type, out of its bounds or inconsistent.

    The message names every parameter at fault. The FMUs' runtime logs it as it is
    (no traceback): it is an error the model expects.
    """

    fmi_expected = True


def param(default: Any, unit: str | None, description: str, *,
          min: float | None = None, max: float | None = None,
          tunable: bool = False, enum: tuple[str, ...] | None = None) -> Any:
    """Declare a parameter field.

    Parameters
    ----------
    default : float, int, bool or str
        Default value, which becomes the FMI ``start`` value.
    unit : str or None
        FMI unit name (see :data:`fmu_src.interface.UNITS`), ``None`` if dimensionless.
    description : str
        One line for the modelDescription and the docs.
    min, max : float, optional
        Inclusive bounds; they are written to the XML and checked at initialization.
    tunable : bool
        Whether a master may change it during the simulation.
    enum : tuple of str, optional
        For integer choices: the name of each value, from 0 upward.
    """
    return dataclasses.field(default=default, metadata={
        "unit": unit, "description": description, "min": min, "max": max,
        "tunable": tunable, "enum": enum})


def fmi_name(field_name: str) -> str:
    """FMI variable name of a parameter field."""
    return FMI_NAME_OF_FIELD.get(field_name, field_name)


def check_bounds(params: Any) -> list[str]:
    """Return one message per parameter outside its declared bounds or not finite.

    Parameters
    ----------
    params : dataclass instance
        Any parameter set declared with :func:`param`.

    Returns
    -------
    list of str
        Messages naming the parameter, its value and the violated bound; empty if all hold.
    """
    problems = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        name = fmi_name(f.name)
        if not math.isfinite(value):
            problems.append(f"parameter {name} = {value} is not finite")
            continue
        lo, hi = f.metadata.get("min"), f.metadata.get("max")
        if lo is not None and value < lo:
            problems.append(f"parameter {name} = {value} is below its minimum {lo}")
        if hi is not None and value > hi:
            problems.append(f"parameter {name} = {value} is above its maximum {hi}")
    return problems
