"""Experiment inputs from a CSV file with a ``time`` column (the field's usual format).

Columns named after experiment inputs (``force_ref``, ``angle``,
``surface_offset``, ``disturbance_force``, ``valve_disturbance``) are read; other
columns are ignored; missing inputs are 0. Values between the file's samples are
interpolated linearly; before the first sample and after the last they hold.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .cases import Case
from .errors import DataError
from .system import EXPERIMENT_INPUTS


def read_table(path: str | Path, *, required: tuple[str, ...] = ("time",)) -> dict[str, np.ndarray]:
    """Read a numeric CSV with a header row; every problem is a one-line :class:`DataError`.

    Checks: the file exists and is not empty, ``required`` columns are present, every
    value is a finite number, and ``time`` (when present) increases strictly.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise DataError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read it ({exc})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise DataError(f"{path}: no data rows")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise DataError(f"{path}: missing column {', '.join(missing)} (it has {', '.join(header)})")
    columns: dict[str, list[float]] = {h: [] for h in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise DataError(f"{path}, line {line}: {len(row)} fields, the header has {len(header)}")
        for name, text in zip(header, row):
            try:
                value = float(text)
            except ValueError:
                raise DataError(f"{path}, line {line}: {name} = {text!r} is not a number") from None
            if not math.isfinite(value):
                raise DataError(f"{path}, line {line}: {name} = {text} is not finite")
            columns[name].append(value)
    table = {name: np.asarray(values) for name, values in columns.items()}
    if "time" in table:
        bad = np.nonzero(np.diff(table["time"]) <= 0.0)[0]
        if len(bad):
            raise DataError(f"{path}, line {bad[0] + 3}: time does not increase "
                            f"({table['time'][bad[0]]} then {table['time'][bad[0] + 1]})")
    return table


def case_from_csv(path: str | Path, *, step: float = 1e-3) -> Case:
    """A tracking case whose inputs come from a CSV file; it lasts as long as the file."""
    table = read_table(path)
    known = [name for name in EXPERIMENT_INPUTS if name in table]
    if not known:
        raise DataError(f"{path}: no experiment input column (expected any of {', '.join(EXPERIMENT_INPUTS)})")
    stop = float(table["time"][-1])
    grid = np.arange(0.0, stop + 0.5 * step, step)
    sampled = {name: np.interp(grid, table["time"], table[name]).tolist() for name in known}
    last = len(grid) - 1

    def signals(t: float) -> dict[str, float]:
        k = min(max(int(round(t / step)), 0), last)
        return {name: values[k] for name, values in sampled.items()}

    force = sampled.get("force_ref", [0.0])
    return Case(name="csv", title=f"inputs from {Path(path).name}", stop_time=stop,
                force_ref=lambda t: force[min(max(int(round(t / step)), 0), len(force) - 1)],
                signals_function=signals)
