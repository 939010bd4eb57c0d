"""Numeric CSV tables with a ``time`` column, read with one-line errors for every fault."""
from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grindfmu.build_tools.errors import DataError


def read_table(path: str | os.PathLike, columns: Sequence[str] | None = None, *,
               what: str = "data") -> dict[str, np.ndarray]:
    """Read a CSV with a header row; ``time`` is always read and must increase strictly.

    Parameters
    ----------
    path : path
        CSV file with one header row of column names.
    columns : sequence of str, optional
        Columns to return besides ``time``; all of the file's columns if None.
    what : str
        What the file holds, for the messages ("bench data", "inputs").

    Returns
    -------
    dict of str to numpy.ndarray
        ``time`` and each column, as float arrays of equal length.

    Raises
    ------
    DataError
        With a one-line message naming the file and the fault: the file is
        missing or unreadable, it is empty or has no data rows, a column is
        missing, a row is short, a value is not a number or is NaN/inf, or time
        does not strictly increase.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{what} {path}: no such file")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"{what} {path}: cannot read it ({_one_line(exc)})") from None
    # (line number, row) of the non-blank lines
    lines = [(i, r) for i, r in enumerate(rows, start=1) if r and any(c.strip() for c in r)]
    if not lines:
        raise DataError(f"{what} {path}: the file is empty")
    header = [c.strip() for c in lines[0][1]]
    wanted = ["time"] + [c for c in (header if columns is None else columns) if c != "time"]
    missing = [c for c in wanted if c not in header]
    if missing:
        raise DataError(f"{what} {path}: missing column " + ", ".join(repr(c) for c in missing)
                        + " (has " + ", ".join(header) + ")")
    body = lines[1:]
    if not body:
        raise DataError(f"{what} {path}: no data rows below the header")
    index = {c: header.index(c) for c in wanted}
    data = {c: np.empty(len(body)) for c in wanted}
    for k, (line, row) in enumerate(body):
        for c, j in index.items():
            if j >= len(row) or not row[j].strip():
                raise DataError(f"{what} {path}, line {line}: no value in column {c!r}")
            try:
                x = float(row[j])
            except ValueError:
                raise DataError(f"{what} {path}, line {line}: {row[j]!r} in column {c!r} "
                                "is not a number") from None
            if not math.isfinite(x):
                raise DataError(f"{what} {path}, line {line}: {x} in column {c!r} is not finite")
            data[c][k] = x
    t = data["time"]
    bad = np.nonzero(np.diff(t) <= 0.0)[0]
    if len(bad):
        i = int(bad[0])
        raise DataError(f"{what} {path}, line {body[i + 1][0]}: time {float(t[i + 1])!r} s "
                        f"does not increase (previous {float(t[i])!r} s)")
    return {c: data[c] for c in wanted}




def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
