"""The validation score: speed-balanced RMSE, per-band RMSEs, the weights that balance the speeds, coverage."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from grindfmu.build_tools.errors import DataError
from grindfmu.build_tools.identification.data import SKIP, skip_samples
from grindfmu.build_tools.identification.evaluators import input_rate

SPEED_WINDOW = 0.2  #: width of the window of :func:`local_speed` [s]
SPEED_BANDS = 3  #: speed bands of :func:`speed_balanced_rmse` [-]


def local_speed(force: Any, sample_period: float, window: float = SPEED_WINDOW) -> np.ndarray:
    r"""RMS of the input rate over a centred window, :math:`\sqrt{\overline{\dot v^2}}` [N/s].

    A passage is slow or fast as a whole (a fast swing has turning points where
    the rate is momentarily 0, and they belong to the swing).
    """
    r2 = input_rate(force, sample_period) ** 2
    N = len(r2)
    k = max(1, int(round(window / sample_period)))
    c = np.concatenate([[0.0], np.cumsum(r2)])
    lo = np.clip(np.arange(N) - k // 2, 0, N)
    hi = np.clip(np.arange(N) + k - k // 2, 0, N)
    return np.sqrt(np.maximum(c[hi] - c[lo], 0.0) / np.maximum(hi - lo, 1))


def speed_weights(error: np.ndarray, speed: np.ndarray, bands: int = SPEED_BANDS) -> np.ndarray:
    r"""Sample weights that make every speed band count alike in a least-squares fit [-].

    .. math:: w_k = 1/\overline{e^2}_{b(k)},\quad\text{normalised to mean 1}

    with the samples cut into ``bands`` equal parts by :func:`local_speed` and
    :math:`e` the residuals of a reference fit. It is the weighted least squares
    of an error whose variance depends on the speed: the pressure errors of the
    fast passages are several times those of the slow ones, and an unweighted fit
    spends its parameters on them.
    """
    error = np.asarray(error, dtype=float)
    w = np.ones(len(error))
    if len(error) < bands:
        return w
    for part in np.array_split(np.argsort(speed, kind="stable"), bands):
        w[part] = 1.0 / max(float(np.mean(error[part] ** 2)), 1e-30)
    return w / np.mean(w)


def speed_balanced_rmse(error: np.ndarray, speed: np.ndarray, bands: int = SPEED_BANDS) -> float:
    r"""The geometric mean of the RMS errors over the slowest, middle, ..., fastest parts of a record [bar].

    .. math:: S = \Big(\prod_{b=1}^{B} \mathrm{RMSE}_b\Big)^{1/B}

    with the samples sorted by :func:`local_speed` and cut into ``bands``
    equal parts. The plain RMSE of a record that mixes slow and fast motion is
    the RMSE of its fast passages: the pressure errors grow with the rate, so
    a model that gains a little on the fast passages and doubles its error on
    the slow ones scores better. A planner has to hold its force at every speed,
    so the score weighs every speed band alike, each by its relative error: a
    model halving the error of any band lowers the score by the same factor.
    """
    logs = [math.log(max(x, 1e-300)) for x in band_rmse(error, speed, bands)]
    return math.exp(sum(logs) / len(logs))


def band_rmse(error: np.ndarray, speed: np.ndarray, bands: int = SPEED_BANDS) -> list[float]:
    """RMS error of each speed band, slowest first (the samples cut into ``bands`` equal parts by speed) [bar]."""
    error = np.asarray(error, dtype=float)
    if len(error) < bands:
        return [float(np.sqrt(np.mean(error * error)))]
    order = np.argsort(speed, kind="stable")
    return [float(np.sqrt(np.mean(error[part] ** 2))) for part in np.array_split(order, bands)]


COVERAGE_LIMIT = 0.01  #: fraction of a file's samples outside the training record's coverage that warns [-]
SPEED_CELL = 2.0  #: width of a speed cell of :func:`coverage`, as a ratio of speeds [-]
FORCE_CELLS = 10  #: force cells of :func:`coverage` over the training range [-]


def coverage(train_force: Any, force: Any, sample_period: float, *, skip: float = SKIP) -> dict:
    """How far the training record covers another file's input: its force range, speeds, and both together.

    The speed is :func:`local_speed`. The force-speed plane is cut
    into :data:`FORCE_CELLS` cells over the training range and speed cells a factor :data:`SPEED_CELL`
    wide (from 1 N/s); a file sample is covered when its cell holds training samples. A model
    extrapolates outside its training data: beyond the force range its operators and linear term go
    where no sample pinned them, beyond the speeds its rate functions do, and in an empty cell of the
    plane it has never seen that speed at that force.

    Parameters
    ----------
    train_force, force : array of float
        The training record's and the file's input [N].
    sample_period : float
        Sample period [s].
    skip : float
        Time left out at the start of both [s].

    Returns
    -------
    dict
        ``force_range_N`` and ``speed_max_N_per_s`` of the training record; the fractions of the file's
        samples ``outside_force_range``, ``faster`` (than the training's fastest) and ``uncovered``
        (in a cell without training samples); ``warnings``, one line for each fraction above
        :data:`COVERAGE_LIMIT`.
    """
    k0 = skip_samples(skip, sample_period)
    v_t = np.asarray(train_force, dtype=float)
    v = np.asarray(force, dtype=float)
    s_t, s = local_speed(v_t, sample_period)[k0:], local_speed(v, sample_period)[k0:]
    v_t, v = v_t[k0:], v[k0:]
    if not len(v_t) or not len(v):
        raise DataError(f"no samples left after skipping {skip} s")
    lo, hi = float(np.min(v_t)), float(np.max(v_t))
    top = float(np.max(s_t))

    def cells(force_values, speeds):
        f = np.clip(np.floor((force_values - lo) / max(hi - lo, 1e-12) * FORCE_CELLS), -1, FORCE_CELLS)
        g = np.floor(np.log(np.maximum(speeds, 1.0)) / math.log(SPEED_CELL))
        return set(zip(f.astype(int).tolist(), g.astype(int).tolist())), list(zip(f.astype(int).tolist(),
                                                                                 g.astype(int).tolist()))
    seen, _ = cells(v_t, s_t)
    _, keys = cells(v, s)
    out = {"force_range_N": [lo, hi], "speed_max_N_per_s": top,
           "outside_force_range": float(np.mean((v < lo) | (v > hi))),
           "faster": float(np.mean(s > top)),
           "uncovered": float(np.mean([k not in seen for k in keys]))}
    warnings = []
    if out["outside_force_range"] > COVERAGE_LIMIT:
        warnings.append(f"{100 * out['outside_force_range']:.1f} % of its samples lie outside the training "
                        f"record's force range, {lo:.1f} to {hi:.1f} N")
    if out["faster"] > COVERAGE_LIMIT:
        warnings.append(f"{100 * out['faster']:.1f} % of its samples move faster than the training record "
                        f"ever does ({top:.0f} N/s)")
    if out["uncovered"] > COVERAGE_LIMIT:
        warnings.append(f"{100 * out['uncovered']:.1f} % of its samples move at a speed the training record "
                        "never has at that force")
    out["warnings"] = warnings
    return out
