"""Markdown tables of an interface spec's variables, for the docs (docs/generate.py)."""
from __future__ import annotations

from grindfmu.fmu_src.interface import ModelSpec, Variable
from grindfmu.modeldescription.fmi2 import has_start, literal

_HEADER = ("name", "causality", "unit", "start", "min", "max", "description")


def _start(v: Variable) -> str:
    if not has_start(v):
        return "calculated"
    if v.type == "Enumeration":
        return f"`{v.enum[v.start]}`"
    if v.type == "String":
        return f'`"{v.start}"`'
    return literal(v.start, v.type)


def _description(v: Variable) -> str:
    text = v.description
    if v.enum:
        text += " (" + ", ".join(f"{i} = `{item}`" for i, item in enumerate(v.enum)) + ")"
    return text.replace("|", "\\|")


def ports_markdown(spec: ModelSpec, *, causality: str | tuple[str, ...] | None = None) -> str:
    """A Markdown table of a spec's variables: name, causality, unit, start, min, max, description.

    Parameters
    ----------
    spec : ModelSpec
        The interface spec.
    causality : str or tuple of str, optional
        Only variables of this causality (or these causalities), e.g. ``("input", "output")`` for
        the ports or ``"parameter"`` for the parameters; every variable if omitted.

    Returns
    -------
    str
        The table, in value-reference order, ending with a newline. Outputs whose start is
        computed at initialization show ``calculated``; Enumerations show item names.

    Examples
    --------
    >>> from fmu_src.interface import PLANT
    >>> print(ports_markdown(PLANT, causality="input").splitlines()[2])
    | `voltage` | input | V | 0.0 |  |  | valve command voltage (saturated to u_min..u_max) |
    """
    wanted = (causality,) if isinstance(causality, str) else causality
    rows = [_HEADER, ("---",) * len(_HEADER)]
    for v in spec.variables:
        if wanted is not None and v.causality not in wanted:
            continue
        rows.append((f"`{v.name}`", v.causality, v.unit or "", _start(v),
                     "" if v.min is None else literal(v.min, v.type),
                     "" if v.max is None else literal(v.max, v.type), _description(v)))
    return "".join("| " + " | ".join(row) + " |\n" for row in rows)
