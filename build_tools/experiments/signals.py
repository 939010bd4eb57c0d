"""Experiment inputs from a CSV file with a ``time`` column (the field's usual format).

Columns named after experiment inputs (``force_ref``, ``angle``,
``surface_offset``, ``disturbance_force``, ``valve_disturbance``) are read; any other
column is refused (a misspelt input would silently stay 0); missing inputs are 0.
Values between the file's samples are interpolated linearly; before the first sample
and after the last they hold.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from grindfmu.build_tools.cosim.system import EXPERIMENT_INPUTS
from grindfmu.build_tools.errors import DataError
from grindfmu.build_tools.experiments.cases import Case
from grindfmu.build_tools.tables import read_table


def case_from_csv(path: str | Path, *, step: float = 1e-3) -> Case:
    """A tracking case whose inputs come from a CSV file; it lasts as long as the file."""
    table = read_table(path, what="inputs")
    known = [name for name in EXPERIMENT_INPUTS if name in table]
    unknown = [name for name in table if name != "time" and name not in EXPERIMENT_INPUTS]
    if unknown:
        raise DataError(f"{path}: unknown column {', '.join(repr(n) for n in unknown)} (the inputs are "
                        f"{', '.join(EXPERIMENT_INPUTS)}; a typo would silently leave an input at 0)")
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
