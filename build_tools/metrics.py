"""Tracking metrics of Experiment 2, defined once for the runner, the reports and the tests.

Definitions (``t`` in s; signals sampled at the communication step):

* **final value** of a signal: its mean over the last 10 % of the run;
* the **step metrics** (overshoot, rise, settling) of a case with disturbances use
  only the samples before the first disturbance;
* **overshoot** [%]: ``max(0, (peak - final) / (final - initial)) * 100``, where
  the peak is the extreme after the step in the step's direction and the initial
  value is the sample at ``t = 0`` (MATLAB ``stepinfo`` convention, taken relative
  to the response's own final value, so a steady offset is not counted);
* **rise time** [s]: from the first crossing of 10 % to the first crossing of
  90 % of the change from the initial to the final value;
* **settling time** [s]: the last time the signal is outside a band of
  +-2 % of the change around the final value (0 if it never leaves);
* **steady-state force error** [N]: final force reference minus final force;
* **max / RMS force error** [N] and **RMS pressure error** [bar]: of
  ``reference - measured`` for ``t >= skip`` (default 0.5 s, past the start-up);
* **control energy** [V^2 s]: trapezoidal integral of ``voltage^2`` over the run;
* **disturbance peak deviation** [N]: the largest ``|force - F_pre|`` from a
  disturbance's start until 0.5 s after its end, with ``F_pre`` the mean force over
  the 0.1 s before it; **recovery time** [s]: from the disturbance's end to the
  last time ``|force - F_pre|`` exceeds 1 N within that window.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

FINAL_FRACTION = 0.1
SETTLING_BAND = 0.02
RECOVERY_BAND_N = 1.0
RECOVERY_WINDOW_S = 0.5
PRE_WINDOW_S = 0.1
DEFAULT_SKIP_S = 0.5


def final_value(y: Sequence[float]) -> float:
    """Mean over the last 10 % of the samples."""
    y = np.asarray(y, dtype=float)
    n = max(1, int(round(FINAL_FRACTION * len(y))))
    return float(np.mean(y[-n:]))


def overshoot_pct(t: Sequence[float], y: Sequence[float], t_step: float = 0.0) -> float:
    """Overshoot of a step response relative to its own final value [%]."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    y0, yf = y[0], final_value(y)
    change = yf - y0
    if change == 0.0:
        return 0.0
    after = y[t > t_step]
    peak = after.max() if change > 0 else after.min()
    return float(max(0.0, (peak - yf) / change) * 100.0)


def rise_time(t: Sequence[float], y: Sequence[float]) -> float:
    """Time from 10 % to 90 % of the change to the final value [s] (nan if never reached)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    y0, yf = y[0], final_value(y)
    change = yf - y0
    if change == 0.0:
        return 0.0
    progress = (y - y0) / change
    i10, i90 = np.argmax(progress >= 0.1), np.argmax(progress >= 0.9)
    if progress[i90] < 0.9 or progress[i10] < 0.1:
        return float("nan")
    return float(t[i90] - t[i10])


def settling_time(t: Sequence[float], y: Sequence[float], t_step: float = 0.0) -> float:
    """Last time outside +-2 % of the change around the final value, after the step [s]."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    y0, yf = y[0], final_value(y)
    band = SETTLING_BAND * abs(yf - y0)
    outside = np.nonzero(np.abs(y - yf) > band)[0]
    if len(outside) == 0:
        return 0.0
    return float(max(0.0, t[outside[-1]] - t_step))


def rms(x: np.ndarray) -> float:
    """Root mean square (nan for no samples)."""
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def control_energy(t: Sequence[float], u: Sequence[float]) -> float:
    """Trapezoidal integral of u^2 dt [V^2 s]."""
    return float(np.trapezoid(np.square(np.asarray(u, dtype=float)), np.asarray(t, dtype=float)))


def disturbance_response(t: Sequence[float], force: Sequence[float],
                         start: float, end: float) -> tuple[float, float]:
    """Peak deviation [N] and recovery time [s] of the force for one disturbance window."""
    t, f = np.asarray(t, dtype=float), np.asarray(force, dtype=float)
    pre = f[(t >= start - PRE_WINDOW_S) & (t < start)]
    f_pre = float(np.mean(pre)) if len(pre) else float(f[0])
    window = (t >= start) & (t <= end + RECOVERY_WINDOW_S)
    deviation = np.abs(f[window] - f_pre)
    peak = float(deviation.max()) if len(deviation) else 0.0
    outside = t[window][deviation > RECOVERY_BAND_N]
    recovery = float(max(0.0, outside[-1] - end)) if len(outside) else 0.0
    return peak, recovery


def tracking_metrics(series: Mapping[str, Sequence[float]], *, is_step: bool,
                     disturbances: Sequence[tuple[float, float]] = (),
                     skip: float = DEFAULT_SKIP_S) -> dict[str, float]:
    """All metrics of one run.

    Parameters
    ----------
    series : mapping
        ``time``, ``force_ref``, ``force``, ``pressure_ref``, ``pressure`` and ``voltage``.
    is_step : bool
        Whether the overshoot, rise and settling metrics apply (step cases).
    disturbances : sequence of (start, end)
        Disturbance windows [s]; the worst peak and recovery over them are reported.
    skip : float
        Start-up time left out of the max/RMS errors [s].

    Returns
    -------
    dict
        The keys of ``grindfmu run --json`` that describe the response (see the module doc).
    """
    t = np.asarray(series["time"], dtype=float)
    f, fr = np.asarray(series["force"], dtype=float), np.asarray(series["force_ref"], dtype=float)
    p, pr = np.asarray(series["pressure"], dtype=float), np.asarray(series["pressure_ref"], dtype=float)
    late = t >= skip
    nan = float("nan")
    # the step response is judged before the first disturbance
    s = t < min(a for a, _ in disturbances) if disturbances else slice(None)
    out = {
        "pressure_overshoot_pct": overshoot_pct(t[s], p[s]) if is_step else nan,
        "force_overshoot_pct": overshoot_pct(t[s], f[s]) if is_step else nan,
        "rise_time_s": rise_time(t[s], f[s]) if is_step else nan,
        "settling_time_s": settling_time(t[s], f[s]) if is_step else nan,
        "steady_state_force_error_N": final_value(fr) - final_value(f),
        "max_abs_force_error_N": float(np.max(np.abs(fr[late] - f[late]))) if late.any() else nan,
        "rms_force_error_N": rms(fr[late] - f[late]),
        "rms_pressure_error_bar": rms(pr[late] - p[late]),
        "control_energy_V2s": control_energy(t, series["voltage"]),
    }
    if disturbances:
        responses = [disturbance_response(t, f, a, b) for a, b in disturbances]
        out["disturbance_peak_deviation_N"] = max(r[0] for r in responses)
        out["disturbance_recovery_time_s"] = max(r[1] for r in responses)
    return out
