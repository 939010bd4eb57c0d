"""The training record prepared for fitting: thresholds, validation folds, the dRNN's hidden layer, the regressions."""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from grindfmu.build_tools.errors import DataError, IdentificationError
from grindfmu.build_tools.identification.data import _check_int, _signals
from grindfmu.build_tools.identification.evaluators import drnn_hidden, input_rate, play_outputs
from grindfmu.build_tools.identification.least_squares import _offset_design, _operator_weights, _Ridge, _static_split
from grindfmu.build_tools.identification.scores import band_rmse, local_speed, speed_balanced_rmse, speed_weights
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, RBFPIModel

FOLDS = 5  #: validation folds of the search [-]
FOLD_BLOCK = 1.0  #: length of the blocks dealt round-robin to the folds [s]
THRESHOLD_POWER = 2.0  #: default spacing exponent of :func:`default_thresholds` [-]
SPAN = 0.35  #: default and largest span of the thresholds over the input range [-]
RATE_QUANTILE = 1.0  #: default quantile of the training record's absolute rate the outer RBF centres sit at [-]


def default_thresholds(force: Any, n_operators: int, *, span: float = SPAN,
                       power: float = THRESHOLD_POWER) -> list[float]:
    r"""Thresholds spread over the input range, denser at small thresholds.

    .. math:: r_i = \left(\frac{i}{n}\right)^{p}\,\mathit{span}\,(v_{max} - v_{min}),
              \qquad i = 1 \dots n

    ``power`` :math:`p = 1` spaces them evenly; :math:`p = 2` crowds them
    towards 0, where the seal friction's minor loops (a few newtons wide) need
    resolution.

    The threshold 0 is left out: the linear term :math:`w_0 v` is the
    zero-threshold operator. ``span`` is at most 0.35: the widest operator is
    then about 63 N on the design bench's 180 N training range, wider than the
    seal friction's memory (it saturates within about 40 N of travel after a
    reversal), and narrower than the erasing lead-in of
    :mod:`build_tools.identification.recording` (90 N, scaled with the cylinder's range), so
    every operator starts a held-out case in the rest state ``reset`` assumes.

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
PI_DEFAULTS = {"n_operators": 32, "span": SPAN, "threshold_power": THRESHOLD_POWER, "sign": "inverse"}
RBF_DEFAULTS = {**PI_DEFAULTS, "n_centers": 10, "rate_quantile": RATE_QUANTILE, "ridge": 1e-5}
del RBF_DEFAULTS["sign"]


# --------------------------------------------------------------------------- the prepared record


class _Record:
    """A training record prepared for fitting: checked arrays, the validation folds, cached operators.

    Every feature (operators, rate, hidden states) runs over the record as one
    file, from the documented rest state at its first sample, as the model runs
    over it. The samples past the skipped start are dealt to :data:`FOLDS`
    folds in blocks of :data:`FOLD_BLOCK` s, round-robin: fold ``k`` holds
    blocks ``k, k + FOLDS, ...``. Each fold is held out in turn: the fit on the
    other folds predicts it. The models have no feedback of the measured
    pressure, so a held-out sample's features are what the model computes
    there and nothing of its pressure reaches the fit. Because the blocks are
    interleaved, every fold holds every speed band and every part of the
    record, and the fits on the other folds have seen every kind of motion the
    record has (contiguous folds would score extrapolation to the motions of
    the one block left out, which the final fit, on the whole record, does not do).
    """

    def __init__(self, force: Any, pressure: Any, sample_period: float, skip: float,
                 folds: int = FOLDS, block: float = FOLD_BLOCK):
        self.v, self.p, self.k0 = _signals(force, pressure, sample_period, skip)
        self.T = float(sample_period)
        self.N = len(self.v)
        self.rate = input_rate(self.v, self.T)
        self.speed = local_speed(self.v, self.T)
        self._offsets: dict[float, np.ndarray] = {}
        self.sw = np.ones(self.N)  # square roots of the sample weights of every fit
        self.n_folds = _check_int("folds", folds, 2)
        if not (math.isfinite(block) and block > 0.0):
            raise ValueError(f"block = {block} s must be positive")
        self.block, self.skip = float(block), float(skip)

    @functools.cached_property
    def folds(self) -> list[np.ndarray]:
        """The validation folds: positions in :meth:`rows`, block ``b`` of :attr:`block` s in fold ``b % n_folds``.

        Raises
        ------
        DataError
            If the record has fewer samples than one block per fold.
        """
        rows = self.rows()
        n_block = max(1, int(round(self.block / self.T)))
        if len(rows) < self.n_folds * n_block:
            raise DataError(f"{self.N} samples are too few for {self.n_folds} validation folds of {self.block:g} s "
                            f"blocks; need at least {self.n_folds * n_block} after the {self.skip:g} s skipped")
        fold_of = (np.arange(len(rows)) // n_block) % self.n_folds
        return [np.nonzero(fold_of == k)[0] for k in range(self.n_folds)]

    def balance(self) -> None:
        """Weight the fits' samples so that every speed band counts alike.

        The reference is the RBF-PI of :data:`RBF_DEFAULTS` fitted on the whole
        record; see :func:`~build_tools.identification.scores.speed_weights`.
        """
        self.sw = np.ones(self.N)
        rows = self.rows()
        design = _Design(self, RBF_DEFAULTS)
        pen, n_cols = design.penalty(RBF_DEFAULTS["ridge"], None)
        e = design.design(rows) @ design.ridge(rows).solve(pen, columns=n_cols) - self.p[rows]
        self.sw[rows] = np.sqrt(speed_weights(e, self.speed[rows]))

    def rows(self, stride: int = 1) -> np.ndarray:
        """Sample indices past the skipped start, every ``stride``-th."""
        return np.arange(self.k0, self.N, stride)

    def offsets(self, thresholds: Sequence[float]) -> np.ndarray:
        """Operator offsets :math:`d_i = y_i - v`, shape ``(N, n)``, from rest at the first sample; cached."""
        missing = sorted({float(r) for r in thresholds} - set(self._offsets))
        if missing:
            Y = play_outputs(self.v, missing)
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
            q = float(np.quantile(np.abs(self.rate[self.k0:]), settings["rate_quantile"])) or 1.0
            kappa = np.linspace(-q, q, J) if J > 1 else np.zeros(1)
            spacing = 2.0 * q / (J - 1) if J > 1 else q
        width = settings.get("width")
        return kappa, float(width) if width is not None else (spacing or 1.0)

    def scores(self, prediction: np.ndarray, rows: np.ndarray) -> dict:
        """``validation_score_bar`` (what the search minimises), ``validation_rmse_bar`` and the bands' RMSEs.

        The score is :func:`~build_tools.identification.scores.speed_balanced_rmse` of the error on ``rows``.
        """
        e = prediction - self.p[rows]
        return {"validation_score_bar": speed_balanced_rmse(e, self.speed[rows]),
                "validation_rmse_bar": float(np.sqrt(np.mean(e * e))),
                "validation_bands_bar": band_rmse(e, self.speed[rows])}


# --------------------------------------------------------------------------- the dRNN's hidden layer

#: time constants of the dRNN's rate units [s]: 2 to 64 ms, geometric (the line's 8-12 ms and the valve's 25 ms inside)
RATE_TIME_CONSTANTS = tuple(0.002 * 32.0 ** (k / 7) for k in range(8))
RATE_GAIN = 0.5  #: steady response of a rate unit to the scaled rate 1 [-]
LEVEL_BIASES = (-1.0, 0.0, 1.0)  #: biases of the dRNN's level units [-]: sigmoids of the input centred on 3 levels
LEVEL_GAIN = 1.0  #: input gain of the level units on the scaled input [-]
RATE_SCALE_QUANTILE = 0.99  #: the dRNN's rate scale is this quantile of the training record's absolute rate [-]
HIDDEN_UNITS = ("rate", "level")  #: the kinds of hidden units of :class:`_Reservoir`


class _Reservoir:
    r"""The dRNN-PI's hidden layer, constructed from the training record's scales (not fitted).

    Two kinds of units of the paper's diagonal recurrence
    :math:`h_{j,k} = \tanh(g_{j0} x_{0,k} + g_{j1} x_{1,k} + \alpha_j h_{j,k-1} + \beta_j)`:

    * **rate units**, one per time constant :math:`\tau_j` of :data:`RATE_TIME_CONSTANTS`:
      :math:`\alpha_j = e^{-T/\tau_j}`, driven by the scaled rate with
      :math:`g_{j1} = (1 - \alpha_j)` :data:`RATE_GAIN` and :math:`\beta_j = 0`, so each is
      a leaky memory of the recent rate, :data:`RATE_GAIN` times the rate in
      steady motion. They add what an instantaneous function of the rate lacks: how
      the force got where it is (the line fills and empties with a lag).
    * **level units**, one per bias of :data:`LEVEL_BIASES`: no recurrence
      (:math:`\alpha_j = 0`), driven by the scaled input with :data:`LEVEL_GAIN`:
      sigmoids of the force level. The seal's Coulomb friction grows with the
      chamber pressure, so the width of the loops depends on the level, which
      fixed PI weights cannot follow.

    ``units`` chooses the kinds (both by default; one alone for an ablation).
    The input is scaled to [-1, 1] over the training range (``input_offset``, ``input_scale``), the
    rate by the :data:`RATE_SCALE_QUANTILE` quantile of its magnitude (``rate_scale``).
    Only the output layer is fitted, by ridge least squares (:class:`_Design`), so the fit
    is linear: it has one solution, which does not depend on a starting point or on the
    last bits of the arithmetic beyond a linear solve's.
    """

    def __init__(self, rec: _Record, units: Sequence[str] = HIDDEN_UNITS):
        unknown = sorted(set(units) - set(HIDDEN_UNITS))
        if unknown or not units:
            raise ValueError(f"hidden units {list(units)}: choose one or more of " + ", ".join(HIDDEN_UNITS))
        v = rec.v
        self.v_off = 0.5 * float(np.max(v) + np.min(v))
        self.s_v = 0.5 * float(np.max(v) - np.min(v)) or 1.0
        self.s_r = float(np.quantile(np.abs(rec.rate[rec.k0:]), RATE_SCALE_QUANTILE)) or 1.0
        alpha = [math.exp(-rec.T / tau) for tau in RATE_TIME_CONSTANTS] if "rate" in units else []
        levels = list(LEVEL_BIASES) if "level" in units else []
        w_hx = [[0.0, (1.0 - a) * RATE_GAIN] for a in alpha] + [[LEVEL_GAIN, 0.0] for _ in levels]
        self.probe = DRNNPIModel(w0=0.0, thresholds=[], w_hx=w_hx, alpha=alpha + [0.0] * len(levels),
                                 beta=[0.0] * len(alpha) + levels, W=[], b_g=[], bias=0.0,
                                 sample_period=rec.T, input_scale=self.s_v, rate_scale=self.s_r,
                                 input_offset=self.v_off)
        #: the rest state at the middle of the range; the correction is written in ``h - hbar``
        self.hbar = np.array(self.probe.rest_hidden(self.v_off))

    @property
    def m(self) -> int:
        return len(self.hbar)

    def hidden(self, force: np.ndarray) -> np.ndarray:
        """:math:`h - \\bar h` over a file, from the model's rest at its first input (bit for bit the model's) [-]."""
        return drnn_hidden(self.probe, force) - self.hbar


# --------------------------------------------------------------------------- the RBF-PI's and dRNN-PI's regression


class _Design:
    r"""The linear regression of an RBF-PI, and of a dRNN-PI, on a record or a file.

    Columns: the RBF-PI's offset form (:func:`~build_tools.identification.least_squares._offset_design`:
    :math:`v`, the operator offsets :math:`d_i`, the products :math:`\varphi_j d_i`, :math:`\varphi_j v`, 1),
    then, with a reservoir, the correction's: the products :math:`(h_j - \bar h_j)\,d_i` and
    :math:`(h_j - \bar h_j)\,v`. The dRNN-PI is the RBF-PI plus the correction
    :math:`\sum_i \sum_j W_{ij} (h_j - \bar h_j) d_i + \sum_j \gamma_j (h_j - \bar h_j) v`;
    with the correction's columns left out it is its RBF-PI, output for output.
    """

    def __init__(self, rec: _Record, settings: Mapping, reservoir: _Reservoir | None = None):
        self.rec = rec
        self.r = rec.thresholds(settings)
        self.kappa, self.width = rec.centers(settings)
        self.n, self.J = len(self.r), len(self.kappa)
        self.reservoir = reservoir
        self.n_rbf = 1 + self.n + self.n * self.J + self.J + 1  #: columns of the RBF-PI part
        self.free = [0, self.n_rbf - 1]  #: the linear gain and the offset are not penalised
        self._H = reservoir.hidden(rec.v) if reservoir is not None else None

    def _columns(self, v: np.ndarray, rate: np.ndarray, D: np.ndarray, H: np.ndarray | None) -> np.ndarray:
        z = (rate[:, None] - self.kappa) / self.width
        A = _offset_design(v, D, np.exp(-(z * z)))
        if H is None:
            return A
        return np.hstack([A, (D[:, :, None] * H[:, None, :]).reshape(len(v), -1), v[:, None] * H])

    def design(self, rows: np.ndarray) -> np.ndarray:
        """The regression matrix on rows of the record."""
        rec = self.rec
        return self._columns(rec.v[rows], rec.rate[rows], rec.offsets(self.r)[rows],
                             None if self._H is None else self._H[rows])

    def design_for(self, force: np.ndarray) -> np.ndarray:
        """The regression matrix over another file, every feature from rest at its first input, as the model runs."""
        v = np.asarray(force, dtype=float)
        D = play_outputs(v, self.r) - v[:, None]
        H = None if self.reservoir is None else self.reservoir.hidden(v)
        return self._columns(v, input_rate(v, self.rec.T), D, H)

    def ridge(self, rows: np.ndarray, folds: Sequence[np.ndarray] = (), A: np.ndarray | None = None) -> _Ridge:
        """The weighted ridge problem on ``rows`` (``folds``: positions in ``rows`` to leave out one at a time;
        ``A``: the design on ``rows``, if already computed)."""
        sw = self.rec.sw[rows]
        A = self.design(rows) if A is None else A
        return _Ridge(A * sw[:, None], self.rec.p[rows] * sw, free=self.free, folds=folds)

    def penalty(self, ridge: float, ridge_hidden: float | None) -> tuple[np.ndarray, int]:
        """Per-column ridge weights and the number of columns used (``ridge_hidden`` None: the RBF-PI alone)."""
        if ridge_hidden is None or self.reservoir is None:
            return np.full(self.n_rbf, float(ridge)), self.n_rbf
        n_all = self.n_rbf + (self.n + 1) * self.reservoir.m
        pen = np.full(n_all, float(ridge))
        pen[self.n_rbf:] = ridge_hidden
        return pen, n_all

    def model(self, sol: np.ndarray) -> RBFPIModel | DRNNPIModel:
        """The model of a solution: an RBF-PI for the RBF-PI's columns alone, else a dRNN-PI."""
        if not np.all(np.isfinite(sol)):
            raise IdentificationError("hysteresis fit: the weights are not finite")
        n, J = self.n, self.J
        w0, c, V, bias = _static_split(sol[:self.n_rbf], n, J)
        if len(sol) == self.n_rbf:
            return RBFPIModel(w0=w0, thresholds=[0.0] + self.r, centers=[float(x) for x in self.kappa],
                              width=self.width, W=V, c=c, bias=bias, sample_period=self.rec.T)
        res = self.reservoir
        m = res.m
        corr = sol[self.n_rbf:]
        _, W = _operator_weights(np.zeros(n), corr[:n * m].reshape(n, m), corr[n * m:])
        b_g = (np.array(c) - np.array(W) @ res.hbar).tolist()
        p = res.probe
        return DRNNPIModel(w0=w0, thresholds=[0.0] + self.r, w_hx=p.w_hx, alpha=p.alpha, beta=p.beta, W=W,
                           b_g=b_g, bias=bias, sample_period=self.rec.T, input_scale=res.s_v,
                           rate_scale=res.s_r, input_offset=res.v_off, centers=[float(x) for x in self.kappa],
                           width=self.width, V=V)
