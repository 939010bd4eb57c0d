"""Soak the FMU closed loop: a long run at 1 ms, watching memory, NaNs and the tracking error.

It co-simulates the controller and plant FMUs under fmpy on the multisine case
(repeated, so the loop never settles), for an hour of simulated time by default.
Rows are not stored; running statistics are kept instead, so any memory growth
is the FMUs' or the master's own. RSS is read from ``/proc/self/status`` after a
warm-up of 10 s of simulated time and at the end.

Run it with ``python -m grindfmu.examples.soak [seconds]``; CI runs 60 s of it.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from grindfmu.build_tools.cosim.master import ClosedLoop
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.fmus import fmus_for

WARM_UP_S = 10.0


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(show_plot: bool = False, *, duration: float = 3600.0, fmu_dir: str | Path | None = None,
         step: float = 1e-3, progress: bool = True) -> dict:
    """Run the soak.

    Parameters
    ----------
    show_plot : bool
        Unused (there is nothing to plot); kept for the examples' common signature.
    duration : float
        Simulated time [s].
    fmu_dir : path, optional
        Prebuilt FMUs (``grindfmu build --out DIR``); default: grindfmu's cache.
    step : float
        Communication step [s].
    progress : bool
        Print a progress line every 10 % of the run.

    Returns
    -------
    dict
        ``steps``, ``rss_growth_mb`` (end minus after the warm-up), ``nan_count`` (non-finite
        outputs), ``final_force_error_N`` (mean |force_ref - force| over the last simulated
        second), ``max_force_error_N`` (after the warm-up), ``real_time_factor``.
    """
    fmus = fmus_for(fmu_dir)
    base = get_case("multisine")
    period = base.stop_time

    def signals(t: float) -> dict:
        return base.signals(t % period)

    loop = ClosedLoop(fmus, step=step)
    n = int(round(duration / step))
    i_ref, i_force = loop.columns.index("force_ref"), loop.columns.index("force")
    nan_count, max_error, last_errors = 0, 0.0, []
    rss_start = None
    wall = time.perf_counter()
    try:
        loop.initialize(signals(0.0))
        for k in range(n):
            t = k * step
            row = loop.step(t, signals(t))
            nan_count += sum(1 for value in row if value - value != 0.0)
            error = abs(row[i_ref] - row[i_force])
            if t >= WARM_UP_S or duration <= WARM_UP_S:
                max_error = max(max_error, error)
            if t >= duration - 1.0:
                last_errors.append(error)
            if rss_start is None and (t >= WARM_UP_S or k == n - 1):
                rss_start = rss_mb()
            if progress and n >= 10 and k % (n // 10) == 0:
                print(f"  t = {t:8.1f} s  RSS {rss_mb():7.1f} MB  |F error| {error:6.2f} N", flush=True)
    finally:
        loop.free()
    wall = time.perf_counter() - wall
    result = {
        "steps": n,
        "rss_growth_mb": rss_mb() - rss_start,
        "nan_count": nan_count,
        "final_force_error_N": sum(last_errors) / max(1, len(last_errors)),
        "max_force_error_N": max_error,
        "real_time_factor": duration / wall,
    }
    return result


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3600.0
    out = main(duration=seconds)
    for key, value in out.items():
        print(f"{key:>22}: {value:.4g}" if isinstance(value, float) and math.isfinite(value) else f"{key:>22}: {value}")
