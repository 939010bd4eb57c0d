"""The training record prepared for fitting: thresholds, blocked validation split, the RBF-PI's regression."""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from grindfmu.build_tools.errors import DataError, IdentificationError
from grindfmu.build_tools.identification.data import _check_int, _signals
from grindfmu.build_tools.identification.evaluators import input_rate, play_outputs
from grindfmu.build_tools.identification.least_squares import _offset_design, _Ridge, _static_split
from grindfmu.build_tools.identification.scores import band_rmse, local_speed, speed_balanced_rmse, speed_weights
from grindfmu.fmu_src.controller.hysteresis import RBFPIModel

VALIDATION = 0.25  #: fraction of a training record held out for validation, at its end [-]
THRESHOLD_POWER = 2.0  #: default spacing exponent of :func:`default_thresholds` [-]
SPAN = 0.35  #: default and largest span of the thresholds over the input range [-]


def default_thresholds(force: Any, n_operators: int, *, span: float = SPAN,
                       power: float = THRESHOLD_POWER) -> list[float]:
    r"""Thresholds spread over the input range, denser at small thresholds.

    .. math:: r_i = \left(\frac{i}{n}\right)^{p}\,\mathit{span}\,(v_{max} - v_{min}),
              \qquad i = 1 \dots n

    ``power`` :math:`p = 1` spaces them evenly; :math:`p = 2` crowds them
    towards 0, where the seal friction's minor loops (a few newtons wide) need
    resolution. The search (:func:`~build_tools.identification.search.search_model`) chooses ``n``, ``span`` and
    ``p`` by validation.

    The threshold 0 is left out: the linear term :math:`w_0 v` is the
    zero-threshold operator. ``span`` is at most 0.35: the widest operator is
    then about 63 N on the design bench's 180 N training range, wider than the
    seal friction's memory (it saturates within about 40 N of travel after a
    reversal), and narrower than the erasing lead-in of
    :mod:`build_tools.identification.recording` (90 N, scaled with the cylinder's range), so
    every operator starts a held-out case in the rest state ``reset`` assumes.
    Wider operators barely move in training, get large weights of either sign,
    and then turn a few newtons of difference in their start state into a
    constant error (0.15 bar on Case 2 with ``span = 0.5``). A validation block
    inside the training record cannot see that error (there the operators'
    states follow from the record itself), so the bound is not searched.

    Parameters
    ----------
    force : array of float
        Training input [N].
    n_operators : int
        Number of thresholds :math:`n \ge 0`.
    span : float
        Largest threshold over the input range, in (0, 0.35] [-].
    power : float
        Spacing exponent :math:`p > 0` [-].
    """
    if not (math.isfinite(power) and power > 0.0):
        raise ValueError(f"power = {power} must be positive")
    if not (math.isfinite(span) and 0.0 < span <= SPAN):
        raise ValueError(f"span = {span} must be in (0, {SPAN}]")
    v = np.asarray(force, dtype=float)
    width = float(np.max(v) - np.min(v))
    return [span * width * (i / n_operators) ** power for i in range(1, n_operators + 1)]

# default settings of the PI and the RBF-PI fits
PI_DEFAULTS = {"n_operators": 10, "span": SPAN, "threshold_power": THRESHOLD_POWER, "sign": "inverse"}
RBF_DEFAULTS = {**PI_DEFAULTS, "n_centers": 7, "rate_quantile": 0.99, "ridge": 1e-5}
del RBF_DEFAULTS["sign"]


# --------------------------------------------------------------------------- the prepared record


class _Record:
    """A training record prepared for fitting: checked arrays, the blocked split, cached operators.

    With ``validation`` > 0 the record is two files in time order: the fitting
    block, rows ``[k0, k_val)``, and the validation block, rows
    ``[k_val + k0, N)``. Every feature (operators, rate, hidden states) of the
    validation block starts from the documented rest state at its first sample,
    and its first ``skip`` seconds are not scored: the held-out block is scored
    exactly as a held-out file is (:func:`~build_tools.identification.evaluators.rmse`), so a model that leans on the
    start state of its operators or hidden units, which a fresh start sets and
    the fit never sees, pays for it in validation. :meth:`whole` is the same
    record as one file, for the final fit.
    """

    def __init__(self, force: Any, pressure: Any, sample_period: float, skip: float,
                 validation: float):
        self.v, self.p, self.k0 = _signals(force, pressure, sample_period, skip)
        self.T = float(sample_period)
        self.N = len(self.v)
        if not (math.isfinite(validation) and 0.0 <= validation < 1.0):
            raise ValueError(f"validation = {validation} must be in [0, 1)")
        self.validation = float(validation)
        usable = self.N - self.k0
        self.k_val = self.N - int(round(usable * validation))
        if validation and min(self.k_val - self.k0, self.N - self.k_val - self.k0) < 10:
            raise DataError(f"{self.N} samples are too few to hold {validation:g} of them out for "
                            f"validation; need at least 10 in each block after the {skip:g} s skipped")
        self.bounds = [(0, self.k_val), (self.k_val, self.N)] if validation else [(0, self.N)]
        self.rate_all = input_rate(self.v, self.T)
        self._view()
        self.sw = np.ones(self.N)  # square roots of the sample weights of every fit

    def _view(self) -> None:
        self.rate = np.concatenate([input_rate(self.v[a:b], self.T) for a, b in self.bounds])
        self.speed = np.concatenate([local_speed(self.v[a:b], self.T) for a, b in self.bounds])
        self._offsets: dict[float, np.ndarray] = {}

    def balance(self) -> None:
        """Weight the fits' samples so that every speed band counts alike.

        See :func:`~build_tools.identification.scores.speed_weights`.
        """
        self.sw = np.ones(self.N)
        rows = self.rows("fit")
        design = _RBFDesign(self, RBF_DEFAULTS, rows)
        e = design.predict(design.ridge.solve(RBF_DEFAULTS["ridge"]), rows) - self.p[rows]
        self.sw[rows] = np.sqrt(speed_weights(e, self.speed[rows]))

    def whole(self) -> _Record:
        """The same record as one file, no block held out."""
        out = object.__new__(_Record)
        out.__dict__.update(self.__dict__)
        out.validation, out.k_val, out.bounds = 0.0, self.N, [(0, self.N)]
        out._view()
        out.balance()
        return out

    def rows(self, part: str, stride: int = 1) -> np.ndarray:
        """Sample indices of ``"fit"`` (the fitting block), ``"val"`` (past its skip) or ``"all"``."""
        start, stop = {"fit": (self.k0, self.k_val), "val": (self.k_val + self.k0, self.N),
                       "all": (self.k0, self.N)}[part]
        return np.arange(start, stop, stride)

    def offsets(self, thresholds: Sequence[float]) -> np.ndarray:
        """Operator offsets :math:`d_i = y_i - v`, shape ``(N, n)``, each block from rest; cached per threshold."""
        missing = sorted({float(r) for r in thresholds} - set(self._offsets))
        if missing:
            Y = np.vstack([play_outputs(self.v[a:b], missing) for a, b in self.bounds])
            for i, r in enumerate(missing):
                self._offsets[r] = Y[:, i] - self.v
        if not len(thresholds):
            return np.empty((self.N, 0))
        return np.column_stack([self._offsets[float(r)] for r in thresholds])

    def thresholds(self, settings: Mapping) -> list[float]:
        """The thresholds ``settings`` asks for: its ``thresholds``, or :func:`default_thresholds`."""
        if settings.get("thresholds") is not None:
            return [float(x) for x in settings["thresholds"]]
        return default_thresholds(self.v, _check_int("n_operators", settings["n_operators"], 0),
                                  span=settings["span"], power=settings["threshold_power"])

    def centers(self, settings: Mapping) -> tuple[np.ndarray, float]:
        """RBF centres [N/s] and width [N/s]: given, or spread evenly over +- a quantile of |rate|."""
        if settings.get("centers") is not None:
            kappa = np.asarray(settings["centers"], dtype=float)
            J = len(kappa)
            spacing = float(np.ptp(kappa) / max(J - 1, 1)) if J else 1.0
        else:
            J = _check_int("n_centers", settings["n_centers"], 1)
            q = float(np.quantile(np.abs(self.rate_all[self.k0:]), settings["rate_quantile"])) or 1.0
            kappa = np.linspace(-q, q, J) if J > 1 else np.zeros(1)
            spacing = 2.0 * q / (J - 1) if J > 1 else q
        width = settings.get("width")
        return kappa, float(width) if width is not None else (spacing or 1.0)

    def rmse(self, prediction: np.ndarray, rows: np.ndarray) -> float:
        e = prediction - self.p[rows]
        return float(np.sqrt(np.mean(e * e)))

    def score(self, prediction: np.ndarray, rows: np.ndarray) -> float:
        """The validation score of a prediction on ``rows`` [bar].

        It is :func:`~build_tools.identification.scores.speed_balanced_rmse`.
        """
        return speed_balanced_rmse(prediction - self.p[rows], self.speed[rows])

    def scores(self, prediction: np.ndarray, rows: np.ndarray) -> dict:
        """``validation_score_bar`` (what the search minimises) and ``validation_rmse_bar`` of a prediction."""
        return {"validation_score_bar": self.score(prediction, rows),
                "validation_rmse_bar": self.rmse(prediction, rows),
                "validation_bands_bar": band_rmse(prediction - self.p[rows], self.speed[rows])}


# --------------------------------------------------------------------------- the RBF-PI's regression


class _RBFDesign:
    """The RBF-PI's regression on a record for one (thresholds, centres, width), solvable for many ridges."""

    def __init__(self, rec: _Record, settings: Mapping, rows: np.ndarray):
        self.rec = rec
        self.r = rec.thresholds(settings)
        self.kappa, self.width = rec.centers(settings)
        self.D = rec.offsets(self.r)
        A = self.design(rows)
        self.free = [0, A.shape[1] - 1]
        sw = rec.sw[rows, None]
        self.ridge = _Ridge(A * sw, rec.p[rows] * sw[:, 0], free=self.free)

    def design(self, rows: np.ndarray) -> np.ndarray:
        """The offset-form regression matrix on ``rows``.

        See :func:`~build_tools.identification.least_squares._offset_design`.
        """
        z = (self.rec.rate[rows, None] - self.kappa) / self.width
        return _offset_design(self.rec.v[rows], self.D[rows], np.exp(-(z * z)))

    @functools.cached_property
    def A(self) -> np.ndarray:
        """The regression matrix on every sample."""
        return self.design(np.arange(self.rec.N))

    def predict(self, sol: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return self.design(rows) @ sol

    def model(self, sol: np.ndarray) -> RBFPIModel:
        if not np.all(np.isfinite(sol)):
            raise IdentificationError("RBF-PI fit: the weights are not finite")
        w0, c, W, bias = _static_split(sol, len(self.r), len(self.kappa))
        return RBFPIModel(w0=w0, thresholds=[0.0] + self.r, centers=[float(x) for x in self.kappa],
                          width=self.width, W=W, c=c, bias=bias, sample_period=self.rec.T)
