"""C literals of Python values, for the headers generated from the specs and the models (standard library only)."""
from __future__ import annotations


def c_double(value: float) -> str:
    """A C double literal that reads back exactly (Python's repr is the shortest round-trip form).

    Raises
    ------
    ValueError
        For a value that is not finite.
    """
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{value!r} has no C literal here (values must be finite)")
    text = repr(value)
    return text if any(c in text for c in ".en") else text + ".0"


def c_string(text: str) -> str:
    """A C string literal (ValueError unless ``text`` is printable ASCII)."""
    if not text.isascii() or any(ord(c) < 32 for c in text):
        raise ValueError(f"string {text!r} must be printable ASCII to be a C literal")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def c_array(values) -> str:
    """``{a, b, ...}`` of doubles; ``{0.0}`` for none (C has no empty arrays)."""
    values = list(values) or [0.0]
    return "{" + ", ".join(c_double(v) for v in values) + "}"


def c_matrix(rows, cols: int) -> str:
    """A C initializer of a matrix of doubles, rows of ``cols`` (at least one row and one column)."""
    rows = [list(r) for r in rows] or [[0.0] * max(cols, 1)]
    return "{" + ", ".join(c_array(r if r else [0.0]) for r in rows) + "}"
