"""Benchmark of fit time against the number of training samples, for each hysteresis model.

The training record is the seeded ``train`` excitation of the load-cell bench;
each size takes its first N samples. The fits run one after another in one
process, so their times compare side by side. It prints numbers; it tests nothing.
"""
from __future__ import annotations

import numpy as np

from .identify import KINDS, fit_model
from .recording import record

SIZES = (2500, 5000, 10000, 20000)


def fit_benchmark(sizes=SIZES, *, seed: int = 0) -> dict[str, dict[int, float]]:
    """Fit time [s] of each model kind for each number of samples."""
    rec = record("train", seed=seed, duration=max(sizes) / 1000.0 + 1.0)
    force, pressure = np.array(rec["cylinder_force"]), np.array(rec["pressure"])
    times: dict[str, dict[int, float]] = {kind: {} for kind in KINDS}
    for n in sizes:
        for kind in KINDS:
            options = {"seed": seed, "progress": False} if kind == "drnn-pi" else {}
            times[kind][n] = fit_model(kind, force[:n], pressure[:n], **options).fit_time
    return times


def format_fit_benchmark(times: dict[str, dict[int, float]]) -> str:
    """The fit times as a table, one row per model."""
    sizes = sorted(next(iter(times.values())))
    lines = ["  fit time [s]  " + "".join(f"{n:>10d}" for n in sizes) + "  samples"]
    for kind, row in times.items():
        lines.append(f"  {kind:<13} " + "".join(f"{row[n]:>10.2f}" for n in sizes))
    return "\n".join(lines)
