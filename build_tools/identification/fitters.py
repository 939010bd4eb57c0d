"""The three fitters (PI, RBF-PI, dRNN-PI with its recurrent correction) and the fit and score of a candidate."""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares, nnls
from tqdm import tqdm

from grindfmu.build_tools.errors import IdentificationError
from grindfmu.build_tools.identification.data import SKIP, _check_int
from grindfmu.build_tools.identification.evaluators import drnn_hidden, rmse
from grindfmu.build_tools.identification.least_squares import _one_blas_thread, _operator_weights, _static_split
from grindfmu.build_tools.identification.scores import SPEED_BANDS
from grindfmu.build_tools.identification.training_record import (
    RBF_DEFAULTS,
    SPAN,
    THRESHOLD_POWER,
    VALIDATION,
    _RBFDesign,
    _Record,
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
        Fitter details: solver status, evaluations, options.
    settings : dict
        The hyperparameters the model was fitted with (chosen by the search, or given).
    validation_rmse : float or None
        RMSE on the held-out block at the end of the training record of the
        model fitted *without* that block, with these settings [bar]; None
        when no block was held out.
    validation_score : float or None
        The same model's score there, :func:`~build_tools.identification.scores.speed_balanced_rmse`: what the
        search minimises [bar].
    search : list of dict
        Every candidate the search tried: ``{"settings": {...},
        "validation_score_bar": x, "validation_rmse_bar": y,
        "validation_bands_bar": [slow, middle, fast]}``.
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


# --------------------------------------------------------------------------- PI

PI_SIGNS = ("inverse", "forward", "free")  #: sign constraints of :func:`fit_pi`


def _pi_weights(rec: _Record, r: list[float], sign: str, rows: np.ndarray):
    """PI weights ``(w0, w, bias)`` fitted on ``rows``, with the sign constraint."""
    v = rec.v
    Y = rec.offsets(r) + v[:, None]
    b = rec.p[rows]
    if sign == "free":
        sw = rec.sw[rows]
        A = np.column_stack([v, Y, np.ones(len(v))])[rows] * sw[:, None]
        sol = np.linalg.lstsq(A, b * sw, rcond=None)[0]
        return float(sol[0]), sol[1:-1], float(sol[-1])
    # NNLS on [v, -y] (inverse) or [v, y] (forward), centred so the bias is free;
    # w0 >= 0 is physical (pressure rises with force) and never binds
    s_op = -1.0 if sign == "inverse" else 1.0
    A = np.column_stack([v, s_op * Y])[rows]
    sw = rec.sw[rows]
    wt = sw * sw / np.sum(sw * sw)
    Am, bm = wt @ A, float(wt @ b)
    sc = np.sqrt(wt @ ((A - Am) ** 2))
    sc[sc == 0.0] = 1.0
    c, _ = nnls((A - Am) / sc * sw[:, None], (b - bm) * sw, maxiter=50 * A.shape[1])
    c = c / sc
    return float(c[0]), s_op * c[1:], float(bm - Am @ c)


def _pi_predict(rec: _Record, r: list[float], weights, rows: np.ndarray) -> np.ndarray:
    w0, w, bias = weights
    v = rec.v[rows]
    return w0 * v + (rec.offsets(r)[rows] + v[:, None]) @ w + bias


def _fit_pi(rec: _Record, settings: Mapping, rows: np.ndarray) -> tuple[PIModel, int]:
    sign = settings["sign"]
    if sign not in PI_SIGNS:
        raise ValueError(f"sign = {sign!r}; choose one of " + ", ".join(PI_SIGNS))
    r = rec.thresholds(settings)
    w0, w, bias = _pi_weights(rec, r, sign, rows)
    if not (np.all(np.isfinite(w)) and math.isfinite(w0) and math.isfinite(bias)):
        raise IdentificationError("PI fit: the weights are not finite")
    return PIModel(w0=w0, weights=[float(x) for x in w], thresholds=r, bias=bias), len(r) + 2


@_one_blas_thread
def fit_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 10,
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
    settings = {"n_operators": n_operators, "span": span, "threshold_power": threshold_power,
                "sign": sign, "thresholds": thresholds}
    return _final(_Record(force, pressure, sample_period, skip, 0.0), "pi", settings, time.perf_counter())


# --------------------------------------------------------------------------- RBF-PI


@_one_blas_thread
def fit_rbf_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 10,
               n_centers: int = 7, thresholds: Sequence[float] | None = None,
               centers: Sequence[float] | None = None, width: float | None = None,
               rate_quantile: float = 0.99, ridge: float = 1e-5,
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

    By default the ``J`` centres are spread evenly over :math:`\pm` the
    ``rate_quantile`` quantile of :math:`|\dot v|` in the training data, and the
    width is their spacing.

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
    return _final(_Record(force, pressure, sample_period, skip, 0.0), "rbf-pi", settings,
                  time.perf_counter())


# --------------------------------------------------------------------------- dRNN-PI

DRNN_DEFAULTS = {**RBF_DEFAULTS, "n_hidden": 4, "ridge_hidden": 1e-5, "seed": 0}
ALPHA_MAX = 0.98  #: bound on the dRNN's recurrent weights: memory of at most 50 samples [-]
BURN_IN = 400  #: samples run before each chunk of the chunked recurrence (ALPHA_MAX**400 < 4e-4)
CHUNK = 400  #: samples per chunk of the chunked recurrence [-]


class _Chunks:
    r"""The recurrence over a record's blocks as parallel chunks, for the nonlinear fit.

    The hidden units are independent (diagonal recurrence) and contract with
    :math:`\alpha_j \le` :data:`ALPHA_MAX`, so a state forgets its start within
    a few hundred samples. Each block of the record (the fitting and the
    validation block, see :class:`~build_tools.identification.training_record._Record`) is cut into
    chunks of :data:`CHUNK` samples; the first chunk of a block starts at the block's start from its
    rest state, as the model does; each later one runs from :data:`BURN_IN`
    samples before its start, from the rest state too, whose error decays as
    :math:`\alpha^{400}` < 4e-4 before its first sample is used.
    All chunks advance together as one array, so the Python loop is
    :data:`BURN_IN` + :data:`CHUNK` steps long instead of N. Only the optimiser
    sees chunked states; every score and the final output layer use the exact
    recurrence.
    """

    def __init__(self, bounds: Sequence[tuple[int, int]]):
        B, L = BURN_IN, CHUNK
        self.width = B + L
        starts, ends = [], []
        core_t, core_c = [], []
        for a, b in bounds:
            n_chunks = max(1, -(-(b - a - B) // L))
            for c in range(n_chunks):
                start = a + c * L
                k = np.arange(a if c == 0 else start + B, min(b, start + B + L))
                core_t.append(k - start)
                core_c.append(np.full(len(k), len(starts)))
                starts.append(start)
                ends.append(b)
        t = np.arange(self.width)
        self.index = np.minimum(np.array(starts)[None, :] + t[:, None], np.array(ends)[None, :] - 1)
        self.core = (np.concatenate(core_t), np.concatenate(core_c))

    def run(self, x1: np.ndarray, g: np.ndarray, alpha: np.ndarray, beta: np.ndarray, h0: np.ndarray,
            dh0: np.ndarray):
        """Hidden states ``(N, m)`` driven by ``x1`` and their sensitivities ``(N, m, 3)`` to ``(g, alpha, beta)``.

        Every chunk starts from the rest state ``h0`` (``(m,)``, the input gains
        being 0 it is the same for every input) with sensitivities ``dh0`` (``(m, 3)``).
        """
        X1 = x1[self.index]
        pre = g * X1[:, :, None]  # (width, C, m)
        C = X1.shape[1]
        h = np.broadcast_to(h0, (C, len(h0))).copy()
        s = np.broadcast_to(dh0, (C,) + dh0.shape).copy()
        H = np.empty(pre.shape)
        S = np.empty(pre.shape + (3,))
        base = np.ones(s.shape)
        al = alpha[:, None]
        tanh = np.tanh
        for t in range(self.width):
            base[:, :, 0] = X1[t][:, None]
            base[:, :, 1] = h
            h = tanh(pre[t] + alpha * h + beta)
            s = (1.0 - h * h)[:, :, None] * (base + al * s)
            H[t] = h
            S[t] = s
        return H[self.core], S[self.core]


class _Correction:
    r"""The dRNN's recurrent correction on top of a fitted RBF-PI, fitted to its residual.

    .. math::

        \hat p_k = \hat p^{\,RBF}_k + \sum_{i=1}^{n}\sum_{j=1}^{m} W_{ij}\,(h_{j,k} - \bar h_j)\,d_{i,k}
                   + \sum_j \gamma_j\,(h_{j,k} - \bar h_j)\,v_k,\qquad
        h_k = \tanh(g \odot \dot v_k / s_{\dot v} + \alpha \odot h_{k-1} + \beta)

    The RBF-PI's weights stay as fitted (``base``, its offset-form solution);
    only the correction is fitted, by variable projection over the recurrent
    parameters :math:`\theta = (g, \alpha, \beta)` with the output weights
    :math:`(W, \gamma)` solved by ridge least squares at every evaluation.

    The dRNN is driven by the input rate (its gains on the scaled input stay 0),
    so its rest state :math:`\bar h` does not depend on the input and the
    correction vanishes wherever the input rests. It adds what an instantaneous
    function of the rate lacks, the memory of the recent rate (the line fills
    and empties with a lag, so the pressure depends on how the force got where
    it is). It is fitted to the RBF-PI's residual on the fastest third of the
    fitting block (by :func:`~build_tools.identification.scores.local_speed`) and to zero on the two slower
    thirds, so in slow motion the dRNN-PI keeps the RBF-PI's quasi-static
    loops. No validation block can check those for every slow motion; on
    development cylinders (``plant_variant(100)`` to ``(104)``, never the
    reported ones), held-out slow multisines came out at up to 1.74 times the
    RBF-PI's RMSE with a correction fitted everywhere and driven by the input
    level too, 1.08 times with one fitted everywhere on the rate, and 1.01
    times with this one, while the fast chirp gained in all three.
    """

    def __init__(self, rbf: _RBFDesign, base: np.ndarray, m: int):
        rec = self.rec = rbf.rec
        self.rbf, self.base, self.m = rbf, base, m
        self.n = len(rbf.r)
        fit = rec.rows("fit")
        self.s_dyn = np.concatenate([np.repeat(np.sqrt(np.mean(rbf.D[fit] ** 2, axis=0)), m),
                                     np.full(m, np.sqrt(np.mean(rec.v[fit] ** 2)))])
        self.s_dyn[self.s_dyn == 0.0] = 1.0
        v = rec.v
        self.v_off = 0.5 * float(np.max(v) + np.min(v))
        self.s_v = 0.5 * float(np.max(v) - np.min(v)) or 1.0
        self.s_r = float(np.quantile(np.abs(rec.rate_all[rec.k0:]), 0.99)) or 1.0
        self.x1 = rec.rate / self.s_r
        self.static = rbf.A @ base  # the RBF-PI's prediction [bar]
        # what the correction is fitted to: the RBF-PI's residual on the fastest speed band, 0 elsewhere
        self.target = rec.p - self.static
        self.target[rec.speed < np.quantile(rec.speed[fit], 1.0 - 1.0 / SPEED_BANDS)] = 0.0

    def unpack(self, theta: np.ndarray):
        """``(g, alpha, beta)``, each ``(m,)``."""
        m = self.m
        return theta[:m], theta[m:2 * m], theta[2 * m:]

    def initial(self, seed: int) -> np.ndarray:
        """Initial :math:`\\theta` from ``numpy.random.default_rng(seed)``.

        g ~ N(0, 1), alpha ~ U(0, 0.5), beta ~ N(0, 0.5).
        """
        m = self.m
        rng = np.random.default_rng(seed)
        return np.concatenate([rng.normal(0.0, 1.0, m), rng.uniform(0.0, 0.5, m), rng.normal(0.0, 0.5, m)])

    def rest(self, alpha: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rest state :math:`\\bar h` (the model's own) and its derivatives w.r.t. (g, alpha, beta), ``(m, 3)``."""
        probe = DRNNPIModel(w0=0.0, thresholds=[], w_hx=[[0.0, 0.0]] * self.m, alpha=alpha.tolist(),
                            beta=beta.tolist(), W=[], b_g=[], bias=0.0, sample_period=1.0)
        h = np.array(probe.rest_hidden(0.0))
        d = 1.0 - h * h
        f = d / (1.0 - alpha * d)
        return h, np.stack([np.zeros(self.m), f * h, f], axis=1)

    def probe(self, theta: np.ndarray) -> DRNNPIModel:
        g, alpha, beta = self.unpack(theta)
        return DRNNPIModel(w0=0.0, thresholds=[], w_hx=[[0.0, float(x)] for x in g],
                           alpha=np.clip(alpha, 0.0, ALPHA_MAX).tolist(), beta=beta.tolist(), W=[],
                           b_g=[], bias=0.0, sample_period=self.rec.T, input_scale=self.s_v,
                           rate_scale=self.s_r, input_offset=self.v_off)

    def exact_hidden(self, theta: np.ndarray) -> np.ndarray:
        """:math:`h - \\bar h` over the record by the model's own (unchunked) recurrence, each block from rest [-]."""
        probe = self.probe(theta)
        H = np.vstack([drnn_hidden(probe, self.rec.v[a:b]) for a, b in self.rec.bounds])
        return H - np.array(probe.rest_hidden(0.0))

    def dynamic(self, Hc: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Standardised columns ``[d_i (h_j - hbar_j) (i major), v (h_j - hbar_j)]`` on ``rows`` (``Hc`` there)."""
        D, v = self.rbf.D[rows], self.rec.v[rows]
        cols = np.hstack([(D[:, :, None] * Hc[:, None, :]).reshape(len(rows), -1), v[:, None] * Hc])
        return cols / self.s_dyn

    def solver(self, Hc: np.ndarray, rows: np.ndarray):
        """The correction's output weights fitted on ``rows``, as a function of its ridge (one Gram matrix)."""
        sw = self.rec.sw[rows]
        A = self.dynamic(Hc, rows) * sw[:, None]
        G0, g = A.T @ A, A.T @ (self.target[rows] * sw)

        def solve(ridge_hidden: float) -> np.ndarray:
            G = G0.copy()
            G[np.diag_indices_from(G)] += ridge_hidden * len(rows)
            return np.linalg.solve(G, g) / self.s_dyn
        return solve

    def predict(self, Hc: np.ndarray, sol: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return self.static[rows] + (self.dynamic(Hc, rows) * self.s_dyn) @ sol

    def optimise(self, theta0: np.ndarray, *, ridge_hidden: float, max_nfev: int, stride: int,
                 bar: tqdm) -> tuple[np.ndarray, dict]:
        """Variable projection on the fitting block; keeps the iterate with the best validation score.

        The residual includes the ridge rows, and the Jacobian is analytic in
        Kaufman's form, :math:`J = [B - A G^{-1} A^T B;\\ -\\Lambda G^{-1} A^T B]`
        with :math:`B = \\partial(A c)/\\partial\\theta` through the hidden-state
        sensitivities (:class:`_Chunks`). Every evaluation also scores the
        validation block, and the parameters that score best are returned: early
        stopping by validation.
        """
        rec, m, n = self.rec, self.m, self.n
        F = rec.rows("fit", stride)
        Q = rec.rows("val", stride)
        chunks = _Chunks(rec.bounds)
        swF = rec.sw[F]
        tF = self.target[F] * swF
        DF, vF = self.rbf.D[F], rec.v[F]
        sqrt_n = math.sqrt(len(F))
        sqrt_pen = math.sqrt(ridge_hidden * len(F))
        best = {"val": math.inf, "theta": theta0.copy()}
        cache: dict = {}

        def forward(theta):
            key = theta.tobytes()
            if cache.get("key") == key:
                return cache
            g, al, be = self.unpack(theta)
            hbar, dhbar = self.rest(al, be)
            H, S = chunks.run(self.x1, g, al, be, hbar, dhbar)
            Hc = H - hbar
            A = self.dynamic(Hc[F], F) * swF[:, None]
            G = A.T @ A
            G[np.diag_indices_from(G)] += sqrt_pen * sqrt_pen
            try:
                c = np.linalg.solve(G, A.T @ tF)
            except np.linalg.LinAlgError:
                c = np.linalg.lstsq(G, A.T @ tF, rcond=None)[0]
            if len(Q):
                val = rec.score(self.static[Q] + self.dynamic(Hc[Q], Q) @ c, Q)
                if val < best["val"]:
                    best.update(val=val, theta=theta.copy())
            cache.clear()
            cache.update(key=key, A=A, G=G, c=c, res=A @ c - tF, S=S[F] - dhbar[None])
            return cache

        def fun(theta):
            f = forward(theta)
            bar.set_postfix(rmse=f"{float(np.sqrt(np.mean(f['res'] ** 2))):.4f}", refresh=False)
            bar.update(1)
            return np.concatenate([f["res"], sqrt_pen * f["c"]]) / sqrt_n

        def jac(theta):
            f = forward(theta)
            c = f["c"] / self.s_dyn
            U = (DF @ c[:n * m].reshape(n, m) + vF[:, None] * c[n * m:]) * swF[:, None]  # d(pred)/d h_j
            B = (U[:, :, None] * f["S"]).transpose(0, 2, 1).reshape(len(F), -1)  # kind major, unit minor
            X = np.linalg.solve(f["G"], f["A"].T @ B)
            return np.vstack([B - f["A"] @ X, -sqrt_pen * X]) / sqrt_n

        lo = np.full(3 * m, -np.inf)
        hi = np.full(3 * m, np.inf)
        lo[m:2 * m], hi[m:2 * m] = 0.0, ALPHA_MAX
        theta0 = theta0.copy()
        theta0[m:2 * m] = np.clip(theta0[m:2 * m], 1e-3, ALPHA_MAX - 1e-3)
        try:
            sol = least_squares(fun, theta0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                                max_nfev=max_nfev, xtol=1e-8, ftol=1e-8, gtol=1e-8)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise IdentificationError(f"dRNN-PI fit failed: {' '.join(str(exc).split())}") from None
        theta = best["theta"] if len(Q) else sol.x
        if not np.all(np.isfinite(theta)):
            raise IdentificationError("dRNN-PI fit: the recurrent parameters are not finite")
        return theta, {"status": int(sol.status), "nfev": int(sol.nfev), "njev": int(sol.njev or 0),
                       "cost": float(sol.cost)}

    def model(self, theta: np.ndarray, sol: np.ndarray) -> DRNNPIModel:
        """The dRNN-PI: the RBF-PI's weights, the correction's, and the correction's rest folded into ``b_g``."""
        if not np.all(np.isfinite(sol)):
            raise IdentificationError("dRNN-PI fit: the output layer is not finite")
        n, J, m = self.n, len(self.rbf.kappa), self.m
        w0, c, V, bias = _static_split(self.base, n, J)
        _, W = _operator_weights(np.zeros(n), sol[:n * m].reshape(n, m), sol[n * m:])
        probe = self.probe(theta)
        hbar = np.array(probe.rest_hidden(0.0))
        b_g = (np.array(c) - np.array(W) @ hbar).tolist()
        return DRNNPIModel(w0=w0, thresholds=[0.0] + self.rbf.r, w_hx=probe.w_hx, alpha=probe.alpha,
                           beta=probe.beta, W=W, b_g=b_g, bias=bias, sample_period=self.rec.T,
                           input_scale=self.s_v, rate_scale=self.s_r, input_offset=self.v_off,
                           centers=[float(x) for x in self.rbf.kappa], width=self.rbf.width, V=V)


def _rbf_as_drnn(rbf: RBFPIModel) -> DRNNPIModel:
    """The RBF-PI as a dRNN-PI with no hidden units: the same outputs, bit for bit."""
    return DRNNPIModel(w0=rbf.w0, thresholds=rbf.thresholds, w_hx=[], alpha=[], beta=[],
                       W=[[] for _ in rbf.thresholds], b_g=rbf.c, bias=rbf.bias,
                       sample_period=rbf.sample_period, centers=rbf.centers, width=rbf.width, V=rbf.W)


@_one_blas_thread
def fit_drnn_pi(force: Any, pressure: Any, *, sample_period: float = 1e-3, n_operators: int = 10,
                n_centers: int = 7, thresholds: Sequence[float] | None = None,
                centers: Sequence[float] | None = None, width: float | None = None,
                rate_quantile: float = 0.99, ridge: float = 1e-5, n_hidden: int = 4,
                ridge_hidden: float = 1e-5, seed: int = 0, max_nfev: int = 40, stride: int = 2,
                threshold_power: float = THRESHOLD_POWER, span: float = SPAN,
                validation: float = VALIDATION, skip: float = SKIP, progress: bool = True) -> FitResult:
    r"""Fit a dRNN-PI model: an RBF-PI, then a recurrent correction on its residual, by variable projection.

    .. math::

        h_k &= \tanh(g \odot \dot v_k/s_{\dot v} + \alpha \odot h_{k-1} + \beta) \\
        \hat p_k &= w_0 v_k + \sum_{i} \big(V\varphi(\dot v_k) + b_g + W h_k\big)_i\, y_{i,k} + b

    The RBF part is :func:`fit_rbf_pi` with the same options, and it stays as
    fitted. The correction :math:`W h_k` (:class:`_Correction`) is fitted to
    its residual: ``scipy.optimize.least_squares`` (trust-region reflective,
    ``0 <= alpha_j <=`` :data:`ALPHA_MAX` as bounds, so every unit contracts)
    minimises over the recurrent parameters :math:`\theta = (g, \alpha, \beta)`
    only, solving the correction's output weights by ridge least squares at
    every evaluation, on every ``stride``-th sample of the fitting block. The
    dRNN's input is the scaled rate (the input gains of ``w_hx`` stay 0), so
    the correction vanishes where the input rests.

    **Never worse than the RBF-PI on validation.** With ``validation`` > 0 the
    last ``validation`` of the record is held out (blocked in time, scored as
    a file of its own, see :class:`~build_tools.identification.training_record._Record`). The
    correction starts at zero on the RBF-PI fitted on the rest; the optimiser keeps the iterate that scores
    best on the held-out block, the correction's ridge is chosen there (from
    ``ridge_hidden`` up), and the correction is kept only if it lowers the
    held-out score (:func:`~build_tools.identification.scores.speed_balanced_rmse`) below the RBF-PI's. Otherwise
    the result is that RBF-PI (no hidden units). Then the RBF-PI and the
    correction's output weights are refitted on the whole record, the
    recurrent parameters fixed. ``validation = 0`` fits :math:`\theta` on the
    whole record and keeps the correction.

    Scaling: :math:`s_{\dot v}` is the 0.99 quantile of :math:`|\dot v|`;
    ``input_offset`` and ``input_scale`` are the middle and half the width of
    the training range (they scale the input, whose gains are 0). The initial
    :math:`\theta` is drawn from ``numpy.random.default_rng(seed)``: :math:`g`
    standard normal, :math:`\alpha` uniform in [0, 0.5], :math:`\beta` normal
    with deviation 0.5.

    Parameters
    ----------
    force, pressure, sample_period
        Training input [N] and output [bar], and their sample period [s], as :func:`fit_rbf_pi`.
    n_operators, n_centers, thresholds, centers, width, rate_quantile, ridge, threshold_power, span
        The RBF part, as :func:`fit_rbf_pi`.
    n_hidden : int
        Number of hidden units ``m >= 1``.
    ridge_hidden : float
        Smallest relative ridge weight of the correction's output weights [-].
    seed : int
        Seed of the initial recurrent parameters.
    max_nfev : int
        Most residual evaluations of the nonlinear stage.
    stride : int
        Row subsampling of the nonlinear stage [-].
    validation : float
        Fraction of the record held out at its end, in [0, 1) [-].
    skip : float
        Time left out at the start [s].
    progress : bool
        Show a tqdm progress bar over the evaluations.

    Returns
    -------
    FitResult
        With a :class:`~fmu_src.controller.hysteresis.DRNNPIModel`; ``info`` has the solver's
        status and evaluations, and whether the correction was kept.
    """
    settings = {"n_operators": n_operators, "span": span, "threshold_power": threshold_power,
                "n_centers": n_centers, "rate_quantile": rate_quantile, "ridge": ridge,
                "thresholds": thresholds, "centers": centers, "width": width, "n_hidden": n_hidden,
                "ridge_hidden": ridge_hidden, "seed": seed}
    _check_int("n_hidden", n_hidden, 1)
    options = {"max_nfev": _check_int("max_nfev", max_nfev, 1), "stride": _check_int("stride", stride, 1)}
    t0 = time.perf_counter()
    rec = _Record(force, pressure, sample_period, skip, validation)
    rec.balance()
    bar = tqdm(total=max_nfev, desc="dRNN-PI fit", unit="eval", leave=False, disable=not progress)
    try:
        if not validation:
            return _final(rec, "drnn-pi", settings, t0, options=options, bar=bar)
        base = _score_rbf(rec, [settings])[0]
        trial = _score_correction(rec, settings, options, bar)
    finally:
        bar.close()
    chosen = trial if trial["validation_score_bar"] < base["validation_score_bar"] else {
        **base, "settings": {**base["settings"], "n_hidden": 0}}
    return _final(rec, "drnn-pi", chosen["settings"], t0, theta=chosen.get("theta"), options=options,
                  validation=chosen, search=[base, trial],
                  info={**options, **trial.get("info", {}), "correction_kept": chosen is trial,
                        "rbf_pi_validation_score_bar": base["validation_score_bar"]})


# --------------------------------------------------------------------------- fitting and scoring


def _public(candidate: Mapping) -> dict:
    """A candidate as ``--json`` reports it: its settings (unset ones left out) and its scores on the held-out block."""
    settings = {k: (list(v) if isinstance(v, (tuple, np.ndarray)) else v)
                for k, v in candidate["settings"].items() if v is not None}
    return {"settings": settings, "validation_score_bar": candidate.get("validation_score_bar"),
            "validation_rmse_bar": candidate.get("validation_rmse_bar"),
            "validation_bands_bar": candidate.get("validation_bands_bar")}


SEARCH_STRIDE = 2  #: candidates are fitted on every second sample of the fitting block [-]


def _score_pi(rec: _Record, settings_list: Sequence[Mapping]) -> list[dict]:
    """Each PI setting fitted on the fitting block (every :data:`SEARCH_STRIDE`-th sample), scored on validation."""
    fit, val = rec.rows("fit", SEARCH_STRIDE), rec.rows("val")
    out = []
    for settings in settings_list:
        r = rec.thresholds(settings)
        weights = _pi_weights(rec, r, settings["sign"], fit)
        out.append({"settings": dict(settings), **rec.scores(_pi_predict(rec, r, weights, val), val)})
    return out


def _score_rbf(rec: _Record, settings_list: Sequence[Mapping], ridges: Sequence[float] | None = None
               ) -> list[dict]:
    """Each RBF-PI setting (for each ridge of ``ridges``, or its own) fitted on the fitting block
    (every :data:`SEARCH_STRIDE`-th sample), scored on validation."""
    fit, val = rec.rows("fit", SEARCH_STRIDE), rec.rows("val")
    out = []
    for settings in settings_list:
        design = _RBFDesign(rec, settings, fit)
        A_val = design.design(val)
        for ridge in (ridges if ridges is not None else [settings["ridge"]]):
            out.append({"settings": {**settings, "ridge": ridge},
                        **rec.scores(A_val @ design.ridge.solve(ridge), val)})
    return out


RIDGE_HIDDEN_STEPS = (1.0, 10.0, 100.0, 1000.0)  #: correction ridges tried, times ``ridge_hidden`` [-]


def _score_correction(rec: _Record, settings: Mapping, options: Mapping, bar: tqdm) -> dict:
    """The recurrent correction on the RBF-PI of ``settings``: fitted on the fitting block, scored on validation."""
    fit, val = rec.rows("fit"), rec.rows("val")
    rbf = _RBFDesign(rec, settings, fit)
    corr = _Correction(rbf, rbf.ridge.solve(settings["ridge"]), _check_int("n_hidden", settings["n_hidden"], 1))
    theta, info = corr.optimise(corr.initial(settings["seed"]), ridge_hidden=settings["ridge_hidden"],
                                max_nfev=options["max_nfev"], stride=options["stride"], bar=bar)
    H = corr.exact_hidden(theta)
    solve = corr.solver(H[fit], fit)
    best = None
    for step in RIDGE_HIDDEN_STEPS:
        ridge_hidden = settings["ridge_hidden"] * step
        scores = rec.scores(corr.predict(H[val], solve(ridge_hidden), val), val)
        if best is None or scores["validation_score_bar"] < best["validation_score_bar"]:
            best = {"settings": {**settings, "ridge_hidden": ridge_hidden}, **scores}
    return {**best, "theta": theta, "info": info}


def _final(rec: _Record, kind: str, settings: Mapping, t0: float, *, theta: np.ndarray | None = None,
           validation: Mapping | None = None, search: Sequence[Mapping] = (), info: Mapping | None = None,
           options: Mapping | None = None, bar: tqdm | None = None) -> FitResult:
    """Fit ``kind`` with ``settings`` on the whole record (rows past the skip) and wrap it up.

    For the dRNN-PI, ``theta`` (from the validation stage) fixes the recurrent
    parameters and only the output layer is refitted; without it they are
    optimised on the whole record (``options``: ``max_nfev``, ``stride``).
    """
    rec = rec.whole()
    rows = rec.rows("all")
    info = dict(info or {})
    if kind == "pi":
        model, n_par = _fit_pi(rec, settings, rows)
    else:
        design = _RBFDesign(rec, settings, rows)
        sol = design.ridge.solve(settings["ridge"])
        model, n_par = design.model(sol), len(sol)
        if kind == "drnn-pi" and settings["n_hidden"] == 0:
            model = _rbf_as_drnn(model)
        elif kind == "drnn-pi":
            corr = _Correction(design, sol, settings["n_hidden"])
            if theta is None:
                theta, solver = corr.optimise(corr.initial(settings["seed"]), ridge_hidden=settings["ridge_hidden"],
                                              max_nfev=options["max_nfev"], stride=options["stride"], bar=bar)
                info.update(options, **solver)
            H = corr.exact_hidden(theta)
            sol = corr.solver(H[rows], rows)(settings["ridge_hidden"])
            model, n_par = corr.model(theta, sol), len(sol) + len(theta)
    validation = validation or {}
    return FitResult(model=model, kind=kind, train_rmse=rmse(model, rec.v, rec.p, sample_period=rec.T,
                                                             skip=rec.k0 * rec.T),
                     fit_time=time.perf_counter() - t0, n_samples=len(rows), n_parameters=n_par,
                     info=info, settings=_public({"settings": settings})["settings"],
                     validation_rmse=validation.get("validation_rmse_bar"),
                     validation_score=validation.get("validation_score_bar"),
                     search=[_public(c) for c in search])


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
        Keyword options of the fitter (``progress`` and ``seed`` are dropped for the linear fits).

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
    if kind != "drnn-pi":
        options.pop("progress", None)
        options.pop("seed", None)
    return fitter(force, pressure, **options)
