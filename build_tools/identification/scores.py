"""The validation score: speed-balanced RMSE, per-band RMSEs and the sample weights that balance the speeds."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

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
