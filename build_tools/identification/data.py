"""Data checks of a force -> pressure record: equal-length finite arrays, the sample period, the skipped start."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from grindfmu.build_tools.errors import DataError

SKIP = 0.5  #: time left out at the start of every record, in RMSEs and fits [s]


def _signals(force: Any, pressure: Any, sample_period: float, skip: float
             ) -> tuple[np.ndarray, np.ndarray, int]:
    """Force and pressure as float arrays of equal length, and the number of samples to skip."""
    v = _array("force", force)
    p = _array("pressure", pressure)
    if len(v) != len(p):
        raise DataError(f"force has {len(v)} samples but pressure has {len(p)}")
    if not (math.isfinite(sample_period) and sample_period > 0.0):
        raise DataError(f"sample_period = {sample_period} s must be positive")
    k0 = skip_samples(skip, sample_period)
    if len(v) - k0 < 10:
        raise DataError(f"{len(v)} samples leave {len(v) - k0} after skipping {skip} s; "
                        "need at least 10")
    return v, p, k0


def _array(name: str, x: Any) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be a sequence of numbers") from None
    if a.ndim != 1:
        raise DataError(f"{name} must be one-dimensional, got shape {a.shape}")
    if len(a) == 0:
        raise DataError(f"{name} is empty")
    bad = np.nonzero(~np.isfinite(a))[0]
    if len(bad):
        raise DataError(f"{name}[{int(bad[0])}] = {a[bad[0]]} is not finite")
    return a


def skip_samples(skip: float, sample_period: float) -> int:
    """Number of samples in the first ``skip`` seconds [-]."""
    if not (math.isfinite(skip) and skip >= 0.0):
        raise DataError(f"skip = {skip} s must be >= 0")
    return int(round(skip / sample_period))


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} = {value!r} must be an integer >= {low}")
    return int(value)
