"""Lag budget of open-loop force tracking: where the delay between force_ref and force comes from.

A delay ``tau`` on a reference that changes at rate ``r`` costs about
``tau * r`` of tracking error. The budget splits the total delay at the
signals the FMUs expose:
- **pressure loop:** from the planned pressure ``pressure_ref`` to the measured ``pressure``
  (valve and tracker);
- **cylinder and load:** from the measured pressure, as the force it would give statically
  (``A p - F_0 + m g``), to the contact force (line, friction and pad).

Each delay is the lag that maximizes the cross-correlation of the two
(mean-removed) signals after the start-up, searched over 0 to 200 ms.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from grindfmu.fmu_src.controller.planner import PlannerParams

MAX_LAG_S = 0.2


def delay(t: np.ndarray, source: np.ndarray, target: np.ndarray, *, max_lag: float = MAX_LAG_S) -> float:
    """Delay of ``target`` behind ``source`` [s], from the peak of their cross-correlation."""
    dt = float(t[1] - t[0])
    a, b = source - source.mean(), target - target.mean()
    lags = range(0, int(round(max_lag / dt)) + 1)
    scores = [float(np.dot(a[: len(a) - k], b[k:])) for k in lags]
    return float(np.argmax(scores) * dt)


def lag_budget(series: Mapping[str, Sequence[float]], *, skip: float = 0.5,
               params: PlannerParams | None = None) -> dict[str, float]:
    """Delays [s] of the pressure loop, the cylinder and load and the whole, with the error they imply.

    Returns
    -------
    dict
        ``pressure_loop_s``, ``cylinder_load_s``, ``total_s``, ``peak_rate_N_per_s`` (of
        force_ref) and ``implied_error_N`` (total delay times peak rate).
    """
    params = params or PlannerParams()
    t = np.asarray(series["time"], dtype=float)
    keep = t >= skip
    t = t[keep]
    get = {k: np.asarray(series[k], dtype=float)[keep] for k in ("force_ref", "pressure_ref", "pressure", "force")}
    static_force = params.area * 1e5 * get["pressure"] - params.f_0 + params.mass * params.g
    out = {
        "pressure_loop_s": delay(t, get["pressure_ref"], get["pressure"]),
        "cylinder_load_s": delay(t, static_force, get["force"]),
        "total_s": delay(t, get["force_ref"], get["force"]),
        "peak_rate_N_per_s": float(np.max(np.abs(np.diff(get["force_ref"]))) / (t[1] - t[0])),
    }
    out["implied_error_N"] = out["total_s"] * out["peak_rate_N_per_s"]
    return out
