"""Tracking metrics of Experiment 2, defined once for the runner, the reports and the tests.

Definitions (``t`` in s; signals sampled at the communication step):

* **final value** of a signal: its mean over the last 10 % of the run;
* the **step metrics** (overshoot, rise, settling, kick) of a case with disturbances
  use only the samples before the first disturbance;
* **overshoot** [%]: ``max(0, (peak - final) / (final - initial)) * 100``, where
  the peak is the extreme after the step in the step's direction and the initial
  value is the sample at ``t = 0`` (MATLAB ``stepinfo`` convention, taken relative
  to the response's own final value, so a steady offset is not counted);
* **rise time** [s]: from the first crossing of 10 % to the first crossing of
  90 % of the change from the initial to the final value;
* **settling time** [s]: the last time the force is outside a band of +-2 % of the
  reference's change around the **reference** (not around the run's own final
  value), measured from the step; NaN (``null``) if the run ends outside the band;
* **voltage kick** [V]: the largest drop of the voltage from a sample in the first
  5 ms after the reference step to the sample 5 ms later, ``max(u_k - u_{k+5 ms})``;
  a one-sample spike at the step shows as a kick of about its height;
* **steady-state force error** [N]: final force reference minus final force;
* **max / RMS force error** [N] and **RMS pressure error** [bar]: of
  ``reference - measured`` for ``t >= skip`` (default 0.5 s, past the start-up);
* **control energy** [V^2 s]: trapezoidal integral of ``voltage^2`` over the run;
* **chatter**: the voltage's **total variation** ``sum |u_k - u_{k-1}|`` [V] and its
  **reversals per second** for ``t >= skip``; a reversal is a turn of the voltage
  by more than 0.1 V from its last extreme (a zig-zag filter, so that rounding-level
  wiggles do not count);
* **disturbance peak deviation** [N]: the largest ``|F - F_ref|`` from a
  disturbance's start until the next disturbance starts (or the run ends);
* **recovery times** [s], from the end of each disturbance window until the next
  disturbance starts (or the run ends): pressure, until ``|p - p_ref|`` stays within
  0.02 bar; force, until ``|F - F_ref|`` stays within 1 N. The worst window is
  reported; ``None`` (JSON ``null``, "not recovered" in tables) if any window ends
  outside the band. Recovery is judged against the reference, never against the
  force before the disturbance: a pressure sag resets the seal friction, so an
  open-loop plan ends a few newtons from where it was.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

FINAL_FRACTION = 0.1
SETTLING_BAND = 0.02
PRESSURE_RECOVERY_BAND_BAR = 0.02
FORCE_RECOVERY_BAND_N = 1.0
KICK_WINDOW_S = 0.005
REVERSAL_THRESHOLD_V = 0.1
DEFAULT_SKIP_S = 0.5
#: metric keys that are ``None`` when a disturbance was never recovered from
RECOVERY_KEYS = ("pressure_recovery_time_s", "force_recovery_time_s")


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


def settling_time(t: Sequence[float], y: Sequence[float], reference: Sequence[float],
                  t_step: float = 0.0) -> float:
    """Last time outside +-2 % of the reference's change around the reference, after the step [s].

    NaN if the last sample is outside the band (the response never settles).
    """
    t, y, ref = (np.asarray(a, dtype=float) for a in (t, y, reference))
    band = SETTLING_BAND * abs(final_value(ref) - ref[0])
    outside = np.nonzero(np.abs(y - ref) > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(y) - 1:
        return float("nan")
    return float(max(0.0, t[outside[-1]] - t_step))


def voltage_kick(t: Sequence[float], u: Sequence[float], reference: Sequence[float]) -> float:
    """Largest ``u_k - u_{k+5 ms}`` over the first 5 ms after the reference first changes [V].

    NaN if the reference never changes.
    """
    t, u, ref = (np.asarray(a, dtype=float) for a in (t, u, reference))
    changed = np.nonzero(ref != ref[0])[0]
    if len(changed) == 0 or len(t) < 2:
        return float("nan")
    k0, n = int(changed[0]), int(round(KICK_WINDOW_S / (t[1] - t[0])))
    ks = np.arange(k0, min(k0 + n + 1, len(u) - n))
    return float(np.max(u[ks] - u[ks + n])) if len(ks) else float("nan")


def total_variation(u: Sequence[float]) -> float:
    """Sum of the absolute changes from sample to sample [units of u]."""
    return float(np.sum(np.abs(np.diff(np.asarray(u, dtype=float)))))


def reversals(u: Sequence[float], threshold: float = REVERSAL_THRESHOLD_V) -> int:
    """Number of turns of ``u`` by more than ``threshold`` from its last extreme (zig-zag count)."""
    u = np.asarray(u, dtype=float)
    if len(u) == 0:
        return 0
    count, direction, extreme = 0, 0, u[0]
    for value in u[1:]:
        if direction == 0:
            if abs(value - extreme) > threshold:
                direction, extreme = (1 if value > extreme else -1), value
        elif direction * (value - extreme) > 0.0:
            extreme = value
        elif direction * (extreme - value) > threshold:
            count, direction, extreme = count + 1, -direction, value
    return count


def rms(x: np.ndarray) -> float:
    """Root mean square (nan for no samples)."""
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def control_energy(t: Sequence[float], u: Sequence[float]) -> float:
    """Trapezoidal integral of u^2 dt [V^2 s]."""
    return float(np.trapezoid(np.square(np.asarray(u, dtype=float)), np.asarray(t, dtype=float)))


def _intervals(t: np.ndarray, disturbances: Sequence[tuple[float, float]]):
    """(start, end, until) of each disturbance window: ``until`` is the next start or the run's end."""
    windows = sorted(disturbances)
    ends = [w[0] for w in windows[1:]] + [float(t[-1]) + 1.0]
    return [(a, b, nxt) for (a, b), nxt in zip(windows, ends)]


def recovery_time(t: Sequence[float], error: Sequence[float], start: float, end: float, until: float,
                  band: float) -> float | None:
    """Time from ``end`` until ``|error|`` stays within ``band`` (up to ``until``) [s]; None if never."""
    t, err = np.asarray(t, dtype=float), np.abs(np.asarray(error, dtype=float))
    window = (t >= end) & (t < until)
    if not window.any():
        return None
    outside = np.nonzero(err[window] > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == np.count_nonzero(window) - 1:
        return None
    return float(t[window][outside[-1]] - end)


def disturbance_metrics(series: Mapping[str, Sequence[float]],
                        disturbances: Sequence[tuple[float, float]]) -> dict[str, float | None]:
    """Peak deviation and recovery times over the disturbance windows (the worst window of each)."""
    t = np.asarray(series["time"], dtype=float)
    f_err = np.asarray(series["force_ref"], dtype=float) - np.asarray(series["force"], dtype=float)
    p_err = np.asarray(series["pressure_ref"], dtype=float) - np.asarray(series["pressure"], dtype=float)
    peaks, p_rec, f_rec = [], [], []
    for start, end, until in _intervals(t, disturbances):
        span = (t >= start) & (t < until)
        peaks.append(float(np.max(np.abs(f_err[span]))) if span.any() else 0.0)
        p_rec.append(recovery_time(t, p_err, start, end, until, PRESSURE_RECOVERY_BAND_BAR))
        f_rec.append(recovery_time(t, f_err, start, end, until, FORCE_RECOVERY_BAND_N))
    worst = lambda values: None if any(v is None for v in values) else max(values)  # noqa: E731
    return {"disturbance_peak_deviation_N": max(peaks), "pressure_recovery_time_s": worst(p_rec),
            "force_recovery_time_s": worst(f_rec)}


def tracking_metrics(series: Mapping[str, Sequence[float]], *, is_step: bool,
                     disturbances: Sequence[tuple[float, float]] = (),
                     skip: float = DEFAULT_SKIP_S) -> dict[str, float | None]:
    """All metrics of one run.

    Parameters
    ----------
    series : mapping
        ``time``, ``force_ref``, ``force``, ``pressure_ref``, ``pressure`` and ``voltage``.
    is_step : bool
        Whether the overshoot, rise, settling and kick metrics apply (step cases).
    disturbances : sequence of (start, end)
        Disturbance windows [s]; the worst peak and recovery over them are reported.
    skip : float
        Start-up time left out of the max/RMS errors and the chatter metrics [s].

    Returns
    -------
    dict
        The keys of ``grindfmu run --json`` that describe the response (see the module doc).
        Not applicable is NaN; never recovered is None.
    """
    t = np.asarray(series["time"], dtype=float)
    f, fr = np.asarray(series["force"], dtype=float), np.asarray(series["force_ref"], dtype=float)
    p, pr = np.asarray(series["pressure"], dtype=float), np.asarray(series["pressure_ref"], dtype=float)
    u = np.asarray(series["voltage"], dtype=float)
    late = t >= skip
    nan = float("nan")
    # the step response is judged before the first disturbance
    s = t < min(a for a, _ in disturbances) if disturbances else slice(None)
    duration = float(t[late][-1] - t[late][0]) if np.count_nonzero(late) > 1 else nan
    out = {
        "pressure_overshoot_pct": overshoot_pct(t[s], p[s]) if is_step else nan,
        "force_overshoot_pct": overshoot_pct(t[s], f[s]) if is_step else nan,
        "rise_time_s": rise_time(t[s], f[s]) if is_step else nan,
        "settling_time_s": settling_time(t[s], f[s], fr[s]) if is_step else nan,
        "voltage_kick_V": voltage_kick(t[s], u[s], fr[s]) if is_step else nan,
        "steady_state_force_error_N": final_value(fr) - final_value(f),
        "max_abs_force_error_N": float(np.max(np.abs(fr[late] - f[late]))) if late.any() else nan,
        "rms_force_error_N": rms(fr[late] - f[late]),
        "rms_pressure_error_bar": rms(pr[late] - p[late]),
        "control_energy_V2s": control_energy(t, u),
        "voltage_total_variation_V": total_variation(u[late]),
        "voltage_reversals_per_s": reversals(u[late]) / duration if duration > 0 else nan,
    }
    if disturbances:
        out.update(disturbance_metrics(series, disturbances))
    return out
