"""Benchmark of fit time against the number of training samples, for each hysteresis model with its search.

The training record is the seeded ``train`` excitation of the load-cell bench;
each size takes its first N samples. Every fit is :func:`~build_tools.identification.search.search_model`,
the hyperparameter search by K-fold validation and the refit on the whole
record, as ``grindfmu identify`` runs it. The fits run one after another in one
process, so their times compare side by side, and each prints a line as it
finishes. It prints numbers; it tests nothing.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from grindfmu.build_tools.identification.fitters import KINDS
from grindfmu.build_tools.identification.recording import record
from grindfmu.build_tools.identification.search import search_model

SIZES = (6000, 10000, 20000, 30000)  #: training samples (5.5 s at least: 5 folds of 1 s past the skip); 30000: 30 s
GOAL = {"drnn-pi": (20000, 60.0)}  #: the fit-time goal: (samples, s), see issue 12


def fit_benchmark(sizes=SIZES, *, seed: int = 0, report: Callable[[str], None] | None = print
                  ) -> dict[str, dict[int, float]]:
    """Fit time [s] of each model kind, search included, for each number of samples.

    Parameters
    ----------
    sizes : sequence of int
        Numbers of training samples.
    seed : int
        Seed of the training excitation.
    report : callable, optional
        Called with one line per finished fit (None: silent).
    """
    rec = record("train", seed=seed, duration=max(sizes) / 1000.0 + 1.0)
    force, pressure = np.array(rec["cylinder_force"]), np.array(rec["pressure"])
    times: dict[str, dict[int, float]] = {kind: {} for kind in KINDS}
    for n in sizes:
        for kind in KINDS:
            fit = search_model(kind, force[:n], pressure[:n], progress=False)
            times[kind][n] = fit.fit_time
            if report is not None:
                report(f"  {kind:<8} {n:>6d} samples: {fit.fit_time:6.2f} s, {len(fit.search)} candidates, "
                       f"chosen {_brief(fit.settings)}")
    return times


def _brief(settings: dict) -> str:
    keys = ("n_operators", "span", "n_centers", "ridge", "ridge_hidden", "n_hidden")
    return ", ".join(f"{k} {settings[k]:g}" for k in keys if k in settings)


def format_fit_benchmark(times: dict[str, dict[int, float]]) -> str:
    """The fit times as a table, one row per model, and the goal."""
    sizes = sorted(next(iter(times.values())))
    lines = ["  fit time [s]  " + "".join(f"{n:>10d}" for n in sizes) + "  samples"]
    for kind, row in times.items():
        lines.append(f"  {kind:<13} " + "".join(f"{row[n]:>10.2f}" for n in sizes))
    for kind, (n, limit) in GOAL.items():
        if n in times.get(kind, {}):
            t = times[kind][n]
            lines.append(f"  goal: {kind} with its search on {n} samples in <= {limit:g} s: {t:.1f} s, "
                         + ("met" if t <= limit else "NOT met"))
    return "\n".join(lines)
