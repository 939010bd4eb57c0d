"""The three fitters (PI, RBF-PI, dRNN-PI with its recurrent correction) with fixed settings, and their regressions."""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import nnls

from grindfmu.build_tools.errors import IdentificationError
from grindfmu.build_tools.identification.data import SKIP
from grindfmu.build_tools.identification.evaluators import play_outputs, rmse
from grindfmu.build_tools.identification.least_squares import _one_blas_thread
from grindfmu.build_tools.identification.training_record import (
    HIDDEN_UNITS,
    RATE_QUANTILE,
    SPAN,
    THRESHOLD_POWER,
    _Design,
    _Record,
    _Reservoir,
)
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, HysteresisModel, PIModel, RBFPIModel

KINDS = ("pi", "rbf-pi", "drnn-pi")  #: model kinds :func:`fit_model` knows


# --------------------------------------------------------------------------- results


@dataclass
class FitResult:
    """The outcome of a fit.

    Attributes
    ----------
    model : PIModel, RBFPIModel or DRNNPIModel
        The fitted model, in its documented initial state (not started).
    kind : str
        ``"pi"``, ``"rbf-pi"`` or ``"drnn-pi"``.
    train_rmse : float
        RMSE on the whole training record, as :func:`~build_tools.identification.evaluators.rmse` computes it [bar].
    fit_time : float
        Wall-clock time of the fit, search included [s].
    n_samples : int
        Samples used in the final fit (after the skipped start) [-].
    n_parameters : int
        Free parameters fitted [-].
    info : dict
        Fitter details.
    settings : dict
        The hyperparameters the model was fitted with (chosen by the search, or given).
    validation_rmse : float or None
        Held-out RMSE of these settings on the training record: every sample
        predicted by the fit on the folds that do not hold it
        (:class:`~build_tools.identification.training_record._Record`) [bar]; None without a search.
    validation_score : float or None
        The same prediction's :func:`~build_tools.identification.scores.speed_balanced_rmse`: what the
        search minimises [bar].
    search : list of dict
        Every candidate the search tried: ``{"settings": {...}, "validation_score_bar": x,
        "validation_rmse_bar": y, "validation_bands_bar": [slow, middle, fast]}``, and with
        validation files ``"validate_rmse_bar": {file: RMSE}``.
    regret : dict or None
        The search's regret (:func:`~build_tools.identification.search.search_models`).
    """

    model: HysteresisModel
    kind: str
    train_rmse: float
    fit_time: float
    n_samples: int
    n_parameters: int
    info: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    validation_rmse: float | None = None
    validation_score: float | None = None
    search: list = field(default_factory=list)
    regret: dict | None = None


def _public(settings: Mapping) -> dict:
    """Settings as ``--json`` reports them: unset ones left out, sequences as lists."""
    return {k: (list(v) if isinstance(v, (tuple, np.ndarray)) else v) for k, v in settings.items() if v is not None}


# --------------------------------------------------------------------------- PI

PI_SIGNS = ("inverse", "forward", "free")  #: sign constraints of :func:`fit_pi`


def _pi_columns(rec: _Record, r: Sequence[float], rows: np.ndarray) -> np.ndarray:
    """``[v, y_1 .. y_n]`` on ``rows``."""
    v = rec.v[rows]
    return np.column_stack([v, rec.offsets(r)[rows] + v[:, None]])


def _pi_weights(rec: _Record, r: Sequence[float], sign: str, rows: np.ndarray):
    """PI weights ``(w0, w, bias)`` fitted on ``rows``, with the sign constraint."""
    X = _pi_columns(rec, r, rows)
    b = rec.p[rows]
    sw = rec.sw[rows]
    if sign == "free":
        A = np.column_stack([X, np.ones(len(rows))]) * sw[:, None]
        sol = np.linalg.lstsq(A, b * sw, rcond=None)[0]
        return float(sol[0]), sol[1:-1], float(sol[-1])
    # NNLS on [v, -y] (inverse) or [v, y] (forward), centred so the bias is free;
    # w0 >= 0 is physical (pressure rises with force) and never binds
    s_op = -1.0 if sign == "inverse" else 1.0
    A = X.copy()
    A[:, 1:] *= s_op
    wt = sw * sw / np.sum(sw * sw)
    Am, bm = wt @ A, float(wt @ b)
    sc = np.sqrt(wt @ ((A - Am) ** 2))
    sc[sc == 0.0] = 1.0
    c, _ = nnls((A - Am) / sc * sw[:, None], (b - bm) * sw, maxiter=50 * A.shape[1])
    c = c / sc
    return float(c[0]), s_op * c[1:], float(bm - Am @ c)


def _pi_predict_file(r: Sequence[float], weights, force: np.ndarray) -> np.ndarray:
    """A PI's prediction over another file, its operators from rest at the first input [bar]."""
    w0, w, bias = weights
    v = np.asarray(force, dtype=float)
    return w0 * v + play_outputs(v, r) @ w + bias


def _pi_model(r: Sequence[float], weights) -> PIModel:
    w0, w, bias = weights
    if not (np.all(np.isfinite(w)) and math.isfinite(w0) and math.isfinite(bias)):
        raise IdentificationError("PI fit: the weights are not finite")
    return PIModel(w0=w0, weights=[float(x) for x in w], thresholds=list(r), bias=bias)


@_one_blas_thread
def fit_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 32,
           thresholds: Sequence[float] | None = None, sign: str = "inverse",
           threshold_power: float = THRESHOLD_POWER, span: float = SPAN,
           skip: float = SKIP) -> FitResult:
    r"""Fit a rate-independent PI model: fixed thresholds, weights by sign-constrained least squares.

    .. math:: \hat p_k = w_0 v_k + \sum_{i=1}^{n} w_i\,y_{i,k} + b

    ``sign`` chooses the constraint on the operator weights :math:`w_i`
    (:math:`w_0` and :math:`b` are free; scipy's NNLS on the centred
    regression):

    * ``"inverse"`` (default): :math:`w_i \le 0`. This model is fitted in the
      force -> pressure direction, the direct inverse of the cylinder's
      pressure -> force hysteresis (the planner, docs/model.md). Friction and the line lag
      make the pressure *lead* the force (it is higher while the force rises),
      and a PI with non-negative weights lags; the inverse of such a PI is a PI
      with a larger linear gain and non-positive operator weights. The
      constraint keeps the weights physical and well conditioned (the operator
      outputs are nearly collinear, and unconstrained weights alternate in sign
      and extrapolate poorly).
    * ``"forward"``: :math:`w_i \ge 0`, the classic NNLS PI of the design. On
      this bench every operator weight ends at 0 and the model is the static
      line refitted, because the hysteresis has the other direction.
    * ``"free"``: plain linear least squares.

    Every sample past ``skip`` counts, weighted so that every speed band counts
    alike (:meth:`~build_tools.identification.training_record._Record.balance`).

    Parameters
    ----------
    force, pressure : array of float
        Training input [N] and output [bar] at ``sample_period``.
    sample_period : float
        Sample period [s].
    n_operators : int
        Number of play operators (ignored when ``thresholds`` is given).
    thresholds : sequence of float, optional
        Thresholds [N]; :func:`~build_tools.identification.training_record.default_thresholds` if None.
    sign : {"inverse", "forward", "free"}
        Constraint on the operator weights.
    threshold_power, span : float
        Spacing exponent and span of :func:`~build_tools.identification.training_record.default_thresholds` (when
        ``thresholds`` is None) [-].
    skip : float
        Time left out at the start of the fit and of the RMSE [s].

    Returns
    -------
    FitResult
        With a :class:`~fmu_src.controller.hysteresis.PIModel`.
    """
    if sign not in PI_SIGNS:
        raise ValueError(f"sign = {sign!r}; choose one of " + ", ".join(PI_SIGNS))
    t0 = time.perf_counter()
    rec = _Record(force, pressure, sample_period, skip)
    rec.balance()
    settings = {"n_operators": n_operators, "span": span, "threshold_power": threshold_power,
                "sign": sign, "thresholds": thresholds}
    r = rec.thresholds(settings)
    model = _pi_model(r, _pi_weights(rec, r, sign, rec.rows()))
    return _result(rec, model, "pi", settings, t0, len(r) + 2)


def _rbf_as_drnn(rbf: RBFPIModel) -> DRNNPIModel:
    """The RBF-PI as a dRNN-PI with no hidden units: the same outputs, bit for bit."""
    return DRNNPIModel(w0=rbf.w0, thresholds=rbf.thresholds, w_hx=[], alpha=[], beta=[],
                       W=[[] for _ in rbf.thresholds], b_g=rbf.c, bias=rbf.bias,
                       sample_period=rbf.sample_period, centers=rbf.centers, width=rbf.width, V=rbf.W)


# --------------------------------------------------------------------------- RBF-PI and dRNN-PI


def _fit_linear(kind: str, force: Any, pressure: Any, settings: dict, sample_period: float,
                skip: float, hidden: Sequence[str] = HIDDEN_UNITS) -> FitResult:
    """An RBF-PI or a dRNN-PI with fixed settings, on the whole record."""
    t0 = time.perf_counter()
    rec = _Record(force, pressure, sample_period, skip)
    rec.balance()
    drnn = kind == "drnn-pi" and settings["ridge_hidden"] is not None
    design = _Design(rec, settings, _Reservoir(rec, hidden) if drnn else None)
    pen, n_cols = design.penalty(settings["ridge"], settings.get("ridge_hidden") if drnn else None)
    sol = design.ridge(rec.rows()).solve(pen, columns=n_cols)
    model = design.model(sol)
    if kind == "drnn-pi" and not drnn:
        model = _rbf_as_drnn(model)
    return _result(rec, model, kind, settings, t0, len(sol))


@_one_blas_thread
def fit_rbf_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 32,
               n_centers: int = 10, thresholds: Sequence[float] | None = None,
               centers: Sequence[float] | None = None, width: float | None = None,
               rate_quantile: float = RATE_QUANTILE, ridge: float = 1e-5,
               threshold_power: float = THRESHOLD_POWER, span: float = SPAN,
               skip: float = SKIP) -> FitResult:
    r"""Fit an RBF-PI model: fixed thresholds, centres and width; the weights by ridge least squares.

    .. math::

        \hat p_k = w_0 v_k + \sum_{i}\Big(\sum_{j=1}^{J} W_{ij}\varphi_j(\dot v_k) + c_i\Big)
                   y_{i,k} + b,\qquad
        \varphi_j(\dot v) = e^{-((\dot v - \kappa_j)/\sigma)^2}

    **Offset form.** The regression is written in the operator offsets
    :math:`d_i = y_i - v \in [-r_i, r_i]` rather than the outputs :math:`y_i`:

    .. math::

        \hat p_k = w_0 v_k + \sum_{i=1}^{n}\Big(c_i + \sum_j W_{ij}\varphi_j\Big) d_{i,k}
                   + \sum_j \gamma_j \varphi_j v_k + b

    It is the same model with one more operator of threshold 0 (``y_0 = v``,
    weights :math:`c_0 = -\sum c_i`, :math:`W_{0j} = \gamma_j - \sum_i W_{ij}`),
    so the returned :class:`RBFPIModel` has ``n + 1`` thresholds, the first 0.
    The offsets are bounded and far less collinear than the outputs, so a ridge
    (columns standardised, ``ridge`` relative to the data, :math:`w_0` and
    :math:`b` free) shrinks the hysteresis weights, not the static line.
    Every sample past ``skip`` counts, weighted so that every speed band counts alike.

    By default the ``J`` centres are spread evenly over :math:`\pm` the
    ``rate_quantile`` quantile of :math:`|\dot v|` in the training data (by
    default its largest), and the width is their spacing.

    Parameters
    ----------
    force, pressure : array of float
        Training input [N] and output [bar] at ``sample_period``.
    sample_period : float
        Sample period [s]; also the model's.
    n_operators : int
        Number of play operators of positive threshold (ignored when
        ``thresholds`` is given).
    n_centers : int
        Number of RBF centres ``J >= 1`` (ignored when ``centers`` is given).
    thresholds : sequence of float, optional
        Positive thresholds [N]; :func:`~build_tools.identification.training_record.default_thresholds` if None.
    centers : sequence of float, optional
        RBF centres [N/s].
    width : float, optional
        RBF width [N/s].
    rate_quantile : float
        Quantile of the absolute rate the outer centres sit at [-].
    ridge : float
        Relative ridge weight [-].
    threshold_power, span : float
        Spacing exponent and span of :func:`~build_tools.identification.training_record.default_thresholds` (when
        ``thresholds`` is None) [-].
    skip : float
        Time left out at the start [s].

    Returns
    -------
    FitResult
        With a :class:`~fmu_src.controller.hysteresis.RBFPIModel`.
    """
    settings = {"n_operators": n_operators, "span": span, "threshold_power": threshold_power,
                "n_centers": n_centers, "rate_quantile": rate_quantile, "ridge": ridge,
                "thresholds": thresholds, "centers": centers, "width": width}
    return _fit_linear("rbf-pi", force, pressure, settings, sample_period, skip)


@_one_blas_thread
def fit_drnn_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 32,
                n_centers: int = 10, thresholds: Sequence[float] | None = None,
                centers: Sequence[float] | None = None, width: float | None = None,
                rate_quantile: float = RATE_QUANTILE, ridge: float = 1e-5, ridge_hidden: float | None = 1e-4,
                threshold_power: float = THRESHOLD_POWER, span: float = SPAN,
                skip: float = SKIP, hidden: Sequence[str] = HIDDEN_UNITS) -> FitResult:
    r"""Fit a dRNN-PI model: the RBF-PI's weights plus a recurrent correction, jointly by ridge least squares.

    .. math::

        h_k &= \tanh(W_{hx} x_k + \alpha \odot h_{k-1} + \beta),\qquad
        x_k = \left[(v_k - v_{off})/s_v,\ \dot v_k/s_{\dot v}\right] \\
        \hat p_k &= w_0 v_k + \sum_{i} \big(V\varphi(\dot v_k) + b_g + W h_k\big)_i\, y_{i,k} + b

    The hidden layer is :class:`~build_tools.identification.training_record._Reservoir`'s (eight rate units with time
    constants of 2-64 ms and three level units), constructed from the
    record's scales; the output layer, the RBF-PI's weights and the
    correction's :math:`W` together, is one ridge regression
    (:class:`~build_tools.identification.training_record._Design`):
    the RBF-PI's columns with ``ridge``, the correction's with ``ridge_hidden``.
    ``ridge_hidden = None`` leaves the correction out: the result is the
    RBF-PI as a dRNN-PI without hidden units, output for output.

    Parameters
    ----------
    force, pressure, sample_period
        Training input [N] and output [bar], and their sample period [s], as :func:`fit_rbf_pi`.
    n_operators, n_centers, thresholds, centers, width, rate_quantile, ridge, threshold_power, span
        The RBF part, as :func:`fit_rbf_pi`.
    ridge_hidden : float or None
        Relative ridge weight of the correction's output weights [-]; None for no correction.
    skip : float
        Time left out at the start [s].
    hidden : sequence of {"rate", "level"}
        The kinds of hidden units (:class:`~build_tools.identification.training_record._Reservoir`): both
        by default, one alone to see what each adds.

    Returns
    -------
    FitResult
        With a :class:`~fmu_src.controller.hysteresis.DRNNPIModel`.
    """
    settings = {"n_operators": n_operators, "span": span, "threshold_power": threshold_power,
                "n_centers": n_centers, "rate_quantile": rate_quantile, "ridge": ridge,
                "thresholds": thresholds, "centers": centers, "width": width, "ridge_hidden": ridge_hidden}
    return _fit_linear("drnn-pi", force, pressure, settings, sample_period, skip, tuple(hidden))


def _result(rec: _Record, model: HysteresisModel, kind: str, settings: Mapping, t0: float, n_parameters: int,
            **extra: Any) -> FitResult:
    """The FitResult of a model fitted on ``rec`` (its RMSE on the whole record, the time since ``t0``)."""
    settings = _public(settings)
    if kind == "drnn-pi":
        settings["n_hidden"] = len(model.alpha)
    return FitResult(model=model, kind=kind, train_rmse=rmse(model, rec.v, rec.p, sample_period=rec.T,
                                                             skip=rec.k0 * rec.T),
                     fit_time=time.perf_counter() - t0, n_samples=len(rec.rows()), n_parameters=n_parameters,
                     settings=settings, **extra)


# --------------------------------------------------------------------------- dispatch

_FITTERS = {"pi": fit_pi, "rbf-pi": fit_rbf_pi, "drnn-pi": fit_drnn_pi}


def fit_model(kind: str, force: Any, pressure: Any, **options: Any) -> FitResult:
    """Fit a model of the given kind with fixed settings: :func:`fit_pi`, :func:`fit_rbf_pi` or :func:`fit_drnn_pi`.

    :func:`~build_tools.identification.search.search_model` chooses the settings instead.

    Parameters
    ----------
    kind : {"pi", "rbf-pi", "drnn-pi"}
        Model kind.
    force, pressure : array of float
        Training input [N] and output [bar].
    **options
        Keyword options of the fitter.

    Raises
    ------
    ValueError
        On an unknown kind.
    """
    try:
        fitter = _FITTERS[kind]
    except (KeyError, TypeError):
        raise ValueError(f"unknown hysteresis model kind {kind!r}; choose one of "
                         + ", ".join(KINDS)) from None
    return fitter(force, pressure, **options)
