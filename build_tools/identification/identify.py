r"""Fitting force -> pressure hysteresis models (PI, RBF-PI, dRNN-PI) to bench data: Experiment 1.

The models are those of :mod:`fmu_src.controller.hysteresis` (SYSTEM.md section 5); this
module adds numpy batch evaluators that reproduce their step-by-step updates
bit for bit, the fitters, the search that chooses each model's settings from
the data, the RMSE of Experiment 1, and :func:`table1`, which records the bench,
fits on the training excitation and reports on the two held-out paper cases.

How a model is identified (:func:`search_model`)
-----------------------------------------------
A user identifies their own cylinder, so no setting is tuned to one: for each
model a fixed, bounded grid of candidate settings (:data:`THRESHOLD_GRID`,
:data:`CENTER_GRID`, :data:`RIDGES`, :data:`HIDDEN_GRID`) is fitted on the
first 75 % of the training record and scored on the last 25 % (:data:`VALIDATION`:
blocked in time, no shuffling, the block scored as a file of its own), with
:func:`speed_balanced_rmse`, and the best is refitted on the whole record.
Every fit weights its samples so that slow and fast motion count alike
(:func:`speed_weights`). The dRNN-PI is the chosen RBF-PI plus a recurrent
correction fitted to its residual (:class:`_Correction`); the correction is
kept only if it lowers the held-out score, so the dRNN-PI never scores worse
than the RBF-PI there.

Conventions shared by every function here
-----------------------------------------
* Input ``force``: cylinder force [N]; output ``pressure``: valve pressure [bar];
  both sampled at ``sample_period`` [s] (1 ms on the bench).
* Every model starts from the documented initial state of
  :mod:`fmu_src.controller.hysteresis`: ``model.reset(force[0])``, the input resting at its
  first value forever (play outputs at ``force[0]``, rate 0, dRNN hidden state at
  its rest fixed point).
* The first :data:`SKIP` = 0.5 s of a record are left out of every RMSE and of
  every fit, so the start from that assumed rest does not count.

Fitters are pure: arrays in, a :class:`FitResult` out. They raise
:class:`DataError` on unusable data and :class:`IdentificationError` when the
fit itself fails.
"""
from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares, nnls
from threadpoolctl import threadpool_limits

from grindfmu.build_tools.errors import DataError, IdentificationError  # noqa: F401 (re-exported)
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, HysteresisModel, PIModel, RBFPIModel

SKIP = 0.5  #: time left out at the start of every record, in RMSEs and fits [s]
KINDS = ("pi", "rbf-pi", "drnn-pi")  #: model kinds :func:`fit_model` knows


# --------------------------------------------------------------------------- data checks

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


# --------------------------------------------------------------------------- batch evaluators

def play_outputs(force: Any, thresholds: Sequence[float]) -> np.ndarray:
    r"""Outputs of a bank of play operators over a signal, from rest at its first value.

    .. math:: y_{i,k} = \max\left(v_k - r_i,\ \min(v_k + r_i,\ y_{i,k-1})\right),\qquad y_{i,-1} = v_0

    Bit-identical to the step-by-step update of :mod:`fmu_src.controller.hysteresis`.

    Parameters
    ----------
    force : array of float
        Input :math:`v` [N], ``N`` samples.
    thresholds : sequence of float
        Thresholds :math:`r_i \ge 0` [N], ``n`` of them.

    Returns
    -------
    numpy.ndarray
        Shape ``(N, n)``, the operator outputs [N].
    """
    v = np.asarray(force, dtype=float)
    r = np.asarray(thresholds, dtype=float)
    out = np.empty((len(v), len(r)))
    if len(v) == 0 or len(r) == 0:
        return out
    hi, lo = v[:, None] + r, v[:, None] - r
    y = np.full(len(r), v[0])
    minimum, maximum = np.minimum, np.maximum
    for k in range(len(v)):
        minimum(y, hi[k], out=y)
        maximum(y, lo[k], out=y)
        out[k] = y
    return out


def input_rate(force: Any, sample_period: float) -> np.ndarray:
    r"""Backward-difference rate :math:`(v_k - v_{k-1})/T`, 0 at the first sample [N/s]."""
    v = np.asarray(force, dtype=float)
    rate = np.zeros(len(v))
    if len(v) > 1:
        rate[1:] = (v[1:] - v[:-1]) / sample_period
    return rate


def _exactly(fn, x: np.ndarray) -> np.ndarray:
    """``fn`` (a :mod:`math` function, the one the stdlib models call) on every element of ``x``.

    numpy's own ``exp`` and ``tanh`` differ from the C library's in the last bit
    for some arguments; mapping :mod:`math` keeps the batch evaluators bit-exact.
    """
    return np.fromiter(map(fn, x.ravel().tolist()), dtype=float, count=x.size).reshape(x.shape)


def drnn_inputs(model: DRNNPIModel, force: Any) -> tuple[np.ndarray, np.ndarray]:
    """The dRNN's scaled input and scaled rate, ``x0`` and ``x1``, as the stdlib model forms them."""
    v = np.asarray(force, dtype=float)
    x0 = (v - model.input_offset) / model.input_scale
    x1 = input_rate(v, model.sample_period) / model.rate_scale
    return x0, x1


def drnn_hidden(model: DRNNPIModel, force: Any) -> np.ndarray:
    r"""Hidden states :math:`h_k` of a dRNN-PI model over a signal, from its documented rest.

    .. math:: h_k = \tanh\left(W_{hx} x_k + \alpha \odot h_{k-1} + \beta\right),\qquad
              h_{-1} = \text{rest}(v_0)

    Bit-identical to the stdlib model's (same operation order, :func:`math.tanh`).

    Returns
    -------
    numpy.ndarray
        Shape ``(N, m)`` [-].
    """
    v = np.asarray(force, dtype=float)
    m = len(model.alpha)
    out = np.empty((len(v), m))
    if len(v) == 0 or m == 0:
        return out
    x0, x1 = drnn_inputs(model, v)
    whx = np.array(model.w_hx, dtype=float).reshape(-1, 2)
    pre = whx[:, 0] * x0[:, None] + whx[:, 1] * x1[:, None]
    alpha, beta = np.array(model.alpha), np.array(model.beta)
    h = np.array(model.rest_hidden(float(v[0])))
    tanh = math.tanh
    for k in range(len(v)):
        h = np.fromiter(map(tanh, (pre[k] + alpha * h + beta).tolist()), dtype=float, count=m)
        out[k] = h
    return out


def rbf_features(model: RBFPIModel | DRNNPIModel, force: Any) -> np.ndarray:
    r"""Gaussian RBFs of the input rate, :math:`\varphi_j(\dot v_k)`, shape ``(N, J)`` [-], bit-exact."""
    rate = input_rate(force, model.sample_period)
    z = (rate[:, None] - np.array(model.centers, dtype=float)) / model.width
    return _exactly(math.exp, -(z * z))


def _weighted_sum(Y: np.ndarray, terms: Sequence[tuple[Any, np.ndarray]], const: Sequence[float]
                  ) -> np.ndarray:
    r""":math:`\sum_i (\sum_{t} \sum_j M^t_{ij} G^t_{kj} + c_i)\, Y_{ki}`.

    Every sum starts from 0.0 and runs left to right, as the stdlib loops do.
    """
    acc = np.zeros(len(Y))
    for i, ci in enumerate(const):
        s = np.zeros(len(Y))
        for M, G in terms:
            for j, g in enumerate(M[i]):
                s = s + g * G[:, j]
        acc = acc + (s + ci) * Y[:, i]
    return acc


def evaluate(model: HysteresisModel, force: Any) -> np.ndarray:
    """Batch output of a PI, RBF-PI or dRNN-PI model over a signal, from rest at its first value.

    Reproduces ``model.evaluate(list(force))`` bit for bit (the same formulas in
    the same operation order, vectorised over time; :mod:`math`'s ``exp`` and
    ``tanh``), without touching the model's state.

    Parameters
    ----------
    model : PIModel, RBFPIModel or DRNNPIModel
        The model.
    force : array of float
        Input cylinder force [N].

    Returns
    -------
    numpy.ndarray
        Predicted pressure, one per sample [bar].
    """
    v = np.asarray(force, dtype=float)
    if len(v) == 0:
        return np.zeros(0)
    Y = play_outputs(v, model.thresholds)
    if isinstance(model, PIModel):
        acc = np.zeros(len(v))
        for i, w in enumerate(model.weights):
            acc = acc + w * Y[:, i]
    elif isinstance(model, RBFPIModel):
        acc = _weighted_sum(Y, [(model.W, rbf_features(model, v))], model.c)
    elif isinstance(model, DRNNPIModel):
        acc = _weighted_sum(Y, [(model.V, rbf_features(model, v)), (model.W, drnn_hidden(model, v))],
                            model.b_g)
    else:
        raise TypeError(f"no batch evaluator for {type(model).__name__}")
    return model.w0 * v + acc + model.bias


def rmse(model: HysteresisModel, force: Any, pressure: Any, *, sample_period: float = 1e-3,
         skip: float = SKIP) -> float:
    r"""Root-mean-square pressure error of a model on a record [bar].

    The model starts from its documented initial state, ``reset(force[0])`` (the
    input at rest at its first value), and runs over the whole record; the first
    ``skip`` seconds (default 0.5 s) are left out of the mean, so that start does
    not count:

    .. math:: \mathrm{RMSE} = \sqrt{\frac{1}{N - k_0}\sum_{k=k_0}^{N-1}(\hat p_k - p_k)^2},
              \qquad k_0 = \mathrm{round}(\mathit{skip}/T)

    Parameters
    ----------
    model : PIModel, RBFPIModel or DRNNPIModel
        The model.
    force : array of float
        Input cylinder force [N].
    pressure : array of float
        Measured pressure [bar].
    sample_period : float
        Sample period :math:`T` of the record [s].
    skip : float
        Time left out at the start [s].

    Returns
    -------
    float
        The RMSE [bar].
    """
    v, p, k0 = _signals(force, pressure, sample_period, skip)
    e = evaluate(model, v)[k0:] - p[k0:]
    return float(np.sqrt(np.mean(e * e)))


def _one_blas_thread(fitter):
    """Run ``fitter`` with one BLAS thread.

    The fits multiply matrices of at most a few hundred columns; for them
    OpenBLAS's threads cost more than they bring, and on a machine whose cores
    are busy they are far slower (one dRNN-PI correction: 1.5 s with one
    thread, 13.8 s with two, on this project's 2-core machine under load).
    """
    @functools.wraps(fitter)
    def wrapped(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fitter(*args, **kwargs)
    return wrapped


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
        RMSE on the whole training record, as :func:`rmse` computes it [bar].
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
        The same model's score there, :func:`speed_balanced_rmse`: what the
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


VALIDATION = 0.25  #: fraction of a training record held out for validation, at its end [-]
THRESHOLD_POWER = 2.0  #: default spacing exponent of :func:`default_thresholds` [-]
SPAN = 0.35  #: default and largest span of the thresholds over the input range [-]
ALPHA_MAX = 0.98  #: bound on the dRNN's recurrent weights: memory of at most 50 samples [-]
BURN_IN = 400  #: samples run before each chunk of the chunked recurrence (ALPHA_MAX**400 < 4e-4)
CHUNK = 400  #: samples per chunk of the chunked recurrence [-]


def default_thresholds(force: Any, n_operators: int, *, span: float = SPAN,
                       power: float = THRESHOLD_POWER) -> list[float]:
    r"""Thresholds spread over the input range, denser at small thresholds.

    .. math:: r_i = \left(\frac{i}{n}\right)^{p}\,\mathit{span}\,(v_{max} - v_{min}),
              \qquad i = 1 \dots n

    ``power`` :math:`p = 1` spaces them evenly; :math:`p = 2` crowds them
    towards 0, where the seal friction's minor loops (a few newtons wide) need
    resolution. The search (:func:`search_model`) chooses ``n``, ``span`` and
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


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} = {value!r} must be an integer >= {low}")
    return int(value)


# --------------------------------------------------------------------------- the validation score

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


# --------------------------------------------------------------------------- the prepared record

class _Record:
    """A training record prepared for fitting: checked arrays, the blocked split, cached operators.

    With ``validation`` > 0 the record is two files in time order: the fitting
    block, rows ``[k0, k_val)``, and the validation block, rows
    ``[k_val + k0, N)``. Every feature (operators, rate, hidden states) of the
    validation block starts from the documented rest state at its first sample,
    and its first ``skip`` seconds are not scored: the held-out block is scored
    exactly as a held-out file is (:func:`rmse`), so a model that leans on the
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
        """Weight the fits' samples so that every speed band counts alike (see :func:`speed_weights`)."""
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
        """The validation score of a prediction on ``rows``: :func:`speed_balanced_rmse` [bar]."""
        return speed_balanced_rmse(prediction - self.p[rows], self.speed[rows])

    def scores(self, prediction: np.ndarray, rows: np.ndarray) -> dict:
        """``validation_score_bar`` (what the search minimises) and ``validation_rmse_bar`` of a prediction."""
        return {"validation_score_bar": self.score(prediction, rows),
                "validation_rmse_bar": self.rmse(prediction, rows),
                "validation_bands_bar": band_rmse(prediction - self.p[rows], self.speed[rows])}


# --------------------------------------------------------------------------- linear layers

class _Ridge:
    r"""Ridge least squares on standardised columns, for many ridge weights at the price of one Gram matrix.

    Minimises :math:`\|A c - b\|^2 + N \sum_j \lambda_j (s_j c_j)^2` with
    :math:`s_j` the RMS of column j, so a ridge weight is relative to the
    data. ``free`` columns are not penalised.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, free: Sequence[int] = ()):
        s = np.sqrt(np.mean(A * A, axis=0))
        s[s == 0.0] = 1.0
        self.s = s
        As = A / s
        self.G = As.T @ As
        self.g = As.T @ b
        self.n_rows = len(A)
        self.free = list(free)

    def solve(self, ridge: float | np.ndarray) -> np.ndarray:
        pen = np.broadcast_to(np.asarray(ridge, dtype=float), self.s.shape).copy() * self.n_rows
        pen[self.free] = 0.0
        G = self.G.copy()
        G[np.diag_indices_from(G)] += pen
        try:
            c = np.linalg.solve(G, self.g)
        except np.linalg.LinAlgError:
            c = np.linalg.lstsq(G, self.g, rcond=None)[0]
        return c / self.s


def _offset_design(v: np.ndarray, D: np.ndarray, G: np.ndarray | None) -> np.ndarray:
    r"""Regression matrix of the offset form (see :func:`fit_rbf_pi`).

    Columns: :math:`v`; the operator offsets :math:`d_i = y_i - v`; the products
    :math:`g_j d_i` (``i`` major); the products :math:`g_j v`; 1.
    """
    N, n = D.shape
    cols = [v[:, None], D]
    if G is not None:
        q = G.shape[1]
        cols.append((D[:, :, None] * G[:, None, :]).reshape(N, n * q))
        cols.append(v[:, None] * G)
    cols.append(np.ones((N, 1)))
    return np.hstack(cols)


def _operator_weights(c: np.ndarray, W: np.ndarray, gamma: np.ndarray
                      ) -> tuple[list[float], list[list[float]]]:
    r"""Offset-form coefficients as the weights of a model whose thresholds are ``[0] + r``.

    :math:`\sum_i (c_i + \sum_j W_{ij} g_j) (y_i - v) + \sum_j \gamma_j g_j v`
    has, on the operator ``y_0 = v`` of threshold 0, the weights
    :math:`c_0 = -\sum_i c_i` and :math:`W_{0j} = \gamma_j - \sum_i W_{ij}`.
    """
    c_full = [float(-c.sum())] + c.tolist()
    q = len(gamma)
    W_full = np.vstack([gamma - W.sum(axis=0), W]).tolist() if q else [[] for _ in range(len(c) + 1)]
    return c_full, W_full


def _static_split(sol: np.ndarray, n: int, J: int):
    """``[w0, c (n), W (n*J), gamma (J), bias]`` of :func:`_offset_design` as model weights."""
    w0, c = float(sol[0]), sol[1:1 + n]
    W = sol[1 + n:1 + n + n * J].reshape(n, J)
    gamma = sol[1 + n + n * J:1 + n + n * J + J]
    c_full, W_full = _operator_weights(c, W, gamma)
    return w0, c_full, W_full, float(sol[-1])


# --------------------------------------------------------------------------- PI

PI_SIGNS = ("inverse", "forward", "free")  #: sign constraints of :func:`fit_pi`
PI_DEFAULTS = {"n_operators": 10, "span": SPAN, "threshold_power": THRESHOLD_POWER, "sign": "inverse"}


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
      pressure -> force hysteresis (SYSTEM.md 4). Friction and the line lag
      make the pressure *lead* the force (it is higher while the force rises),
      and a PI with non-negative weights lags; the inverse of such a PI is a PI
      with a larger linear gain and non-positive operator weights. The
      constraint keeps the weights physical and well conditioned (the operator
      outputs are nearly collinear, and unconstrained weights alternate in sign
      and extrapolate poorly).
    * ``"forward"``: :math:`w_i \ge 0`, the classic NNLS PI of SYSTEM.md 3. On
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
        Thresholds [N]; :func:`default_thresholds` if None.
    sign : {"inverse", "forward", "free"}
        Constraint on the operator weights.
    threshold_power, span : float
        Spacing exponent and span of :func:`default_thresholds` (when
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

RBF_DEFAULTS = {**PI_DEFAULTS, "n_centers": 7, "rate_quantile": 0.99, "ridge": 1e-5}
del RBF_DEFAULTS["sign"]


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
        """The offset-form regression matrix on ``rows`` (:func:`_offset_design`)."""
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
        Positive thresholds [N]; :func:`default_thresholds` if None.
    centers : sequence of float, optional
        RBF centres [N/s].
    width : float, optional
        RBF width [N/s].
    rate_quantile : float
        Quantile of the absolute rate the outer centres sit at [-].
    ridge : float
        Relative ridge weight [-].
    threshold_power, span : float
        Spacing exponent and span of :func:`default_thresholds` (when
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


class _Chunks:
    r"""The recurrence over a record's blocks as parallel chunks, for the nonlinear fit.

    The hidden units are independent (diagonal recurrence) and contract with
    :math:`\alpha_j \le` :data:`ALPHA_MAX`, so a state forgets its start within
    a few hundred samples. Each block of the record (the fitting and the
    validation block, see :class:`_Record`) is cut into chunks of :data:`CHUNK`
    samples; the first chunk of a block starts at the block's start from its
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
    fitting block (by :func:`local_speed`) and to zero on the two slower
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
                 bar: _Progress) -> tuple[np.ndarray, dict]:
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
            bar.update(float(np.sqrt(np.mean(f["res"] ** 2))))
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
    a file of its own, see :class:`_Record`). The correction starts at zero on
    the RBF-PI fitted on the rest; the optimiser keeps the iterate that scores
    best on the held-out block, the correction's ridge is chosen there (from
    ``ridge_hidden`` up), and the correction is kept only if it lowers the
    held-out score (:func:`speed_balanced_rmse`) below the RBF-PI's. Otherwise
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
    force, pressure : array of float
        Training input [N] and output [bar] at ``sample_period``.
    sample_period : float
        Sample period [s]; also the model's.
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
    bar = _Progress(max_nfev, progress, "dRNN-PI fit")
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


class _Progress:
    """A tqdm bar over residual evaluations and candidates (a no-op when disabled)."""

    def __init__(self, total: int, enabled: bool, desc: str):
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc=desc, unit="eval", leave=False)

    def update(self, rms: float, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix(rmse=f"{rms:.4f}", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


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


def _score_correction(rec: _Record, settings: Mapping, options: Mapping, bar: _Progress) -> dict:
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
           options: Mapping | None = None, bar: _Progress | None = None) -> FitResult:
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


# --------------------------------------------------------------------------- the search

#: thresholds tried: (n_operators, span, threshold_power)
THRESHOLD_GRID = tuple((n, span, power) for n in (4, 8, 12, 16) for span in (0.15, 0.25, SPAN)
                       for power in (1.0, 2.0))
#: RBF centres tried: (n_centers, rate_quantile)
CENTER_GRID = tuple((J, q) for J in (5, 7, 10, 13) for q in (0.95, 0.99, 1.0))
RIDGES = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)  #: ridge weights tried for the RBF-PI [-]
HIDDEN_GRID = (2, 4, 8)  #: numbers of hidden units tried for the dRNN-PI's correction


def _threshold_settings(base: Mapping) -> list[dict]:
    return [{**base, "n_operators": n, "span": span, "threshold_power": power}
            for n, span, power in THRESHOLD_GRID]


def _search_rbf(rec: _Record, bar: _Progress) -> tuple[dict, list[dict]]:
    """Coordinate search of the RBF-PI: thresholds (at the default centres), then centres; ridges throughout."""
    stage1 = _score_rbf(rec, _threshold_settings(RBF_DEFAULTS), RIDGES)
    bar.update(min(c["validation_score_bar"] for c in stage1), len(THRESHOLD_GRID))
    best = min(stage1, key=lambda c: c["validation_score_bar"])["settings"]
    stage2 = _score_rbf(rec, [{**best, "n_centers": J, "rate_quantile": q} for J, q in CENTER_GRID], RIDGES)
    tried = stage1 + stage2
    winner = min(tried, key=lambda c: c["validation_score_bar"])
    bar.update(winner["validation_score_bar"], len(CENTER_GRID))
    return winner, tried


def search_model(kind: str, force: Any, pressure: Any, *, sample_period: float = 1e-3,
                 validation: float = VALIDATION, seed: int = 0, max_nfev: int = 40, stride: int = 2,
                 skip: float = SKIP, progress: bool = True) -> FitResult:
    """Fit a model with hyperparameters chosen by blocked-in-time validation, then refit on the whole record.

    The last ``validation`` of the training record is held out (no shuffling:
    the models are dynamic, and a block keeps the time series whole). Each
    candidate is fitted on the rest (every :data:`SEARCH_STRIDE`-th sample,
    weighted by :func:`speed_weights`) and scored on the held-out block, as a
    file of its own, by :func:`speed_balanced_rmse`; the best settings are then
    refitted on the whole record (every sample). The search
    is a fixed, bounded list, so the result depends on the data and the seed only:

    * **PI:** thresholds from :data:`THRESHOLD_GRID` (number, span, spacing).
    * **RBF-PI:** the thresholds grid at the default centres, then, with the best
      thresholds, :data:`CENTER_GRID` (number of centres, and the rate quantile
      they span: the input-rate scaling); every one with each ridge of :data:`RIDGES`.
    * **dRNN-PI:** the RBF-PI's search, then the recurrent correction on the
      chosen RBF-PI with each number of hidden units of :data:`HIDDEN_GRID`
      (:func:`fit_drnn_pi`: early stopping and the correction's ridge by
      validation). The correction is kept only if it lowers the validation
      score below the RBF-PI's, so on the held-out block the dRNN-PI is never
      worse than the RBF-PI.

    Parameters
    ----------
    kind : {"pi", "rbf-pi", "drnn-pi"}
        Model kind.
    force, pressure : array of float
        Training input [N] and output [bar] at ``sample_period``.
    sample_period : float
        Sample period [s].
    validation : float
        Fraction held out at the end of the record, in (0, 1) [-].
    seed : int
        Seed of the dRNN's initial recurrent parameters.
    max_nfev, stride : int
        Evaluations and row subsampling of each correction's nonlinear fit.
    skip : float
        Time left out at the start [s].
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    FitResult
        ``settings`` the chosen hyperparameters, ``validation_score`` and
        ``validation_rmse`` their scores on the held-out block, ``search`` every
        candidate with its scores.
    """
    return search_models(force, pressure, kinds=(kind,), sample_period=sample_period, validation=validation,
                         seed=seed, max_nfev=max_nfev, stride=stride, skip=skip, progress=progress)[kind]


@_one_blas_thread
def search_models(force: Any, pressure: Any, *, kinds: Sequence[str] = KINDS, sample_period: float = 1e-3,
                  validation: float = VALIDATION, seed: int = 0, max_nfev: int = 40, stride: int = 2,
                  skip: float = SKIP, progress: bool = True) -> dict[str, FitResult]:
    """:func:`search_model` for several kinds on one record; the RBF-PI and the dRNN-PI share the RBF-PI's search.

    Each result's ``fit_time`` is the time of its own search and refit, the
    dRNN-PI's including the RBF-PI search it starts from.
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown hysteresis model kind {unknown[0]!r}; choose one of " + ", ".join(KINDS))
    if not 0.0 < validation < 1.0:
        raise ValueError(f"validation = {validation} must be in (0, 1) for a search")
    t0 = time.perf_counter()
    rec = _Record(force, pressure, sample_period, skip, validation)
    rec.balance()
    rec.offsets(sorted({r for s in _threshold_settings(RBF_DEFAULTS) for r in rec.thresholds(s)}))
    options = {"max_nfev": _check_int("max_nfev", max_nfev, 1), "stride": _check_int("stride", stride, 1)}
    prepared = time.perf_counter() - t0  # every kind's fit time includes the preparation
    out: dict[str, FitResult] = {}
    if "pi" in kinds:
        start = time.perf_counter()
        tried = _score_pi(rec, _threshold_settings(PI_DEFAULTS))
        winner = min(tried, key=lambda c: c["validation_score_bar"])
        out["pi"] = _final(rec, "pi", winner["settings"], start - prepared, validation=winner, search=tried)
    if "rbf-pi" not in kinds and "drnn-pi" not in kinds:
        return out
    start = time.perf_counter()
    drnn = "drnn-pi" in kinds
    bar = _Progress(len(THRESHOLD_GRID) + len(CENTER_GRID) + (len(HIDDEN_GRID) * max_nfev if drnn else 0),
                    progress, "dRNN-PI search" if drnn else "RBF-PI search")
    try:
        base, tried = _search_rbf(rec, bar)
        searched = time.perf_counter() - start + prepared  # the RBF-PI's search, shared
        if "rbf-pi" in kinds:
            out["rbf-pi"] = _final(rec, "rbf-pi", base["settings"], time.perf_counter() - searched,
                                   validation=base, search=tried)
        if drnn:
            t2 = time.perf_counter() - searched
            trials = [_score_correction(rec, {**base["settings"], "n_hidden": m, "ridge_hidden": 1e-5,
                                              "seed": seed}, options, bar) for m in HIDDEN_GRID]
            best = min(trials, key=lambda c: c["validation_score_bar"])
            kept = best["validation_score_bar"] < base["validation_score_bar"]
            winner = best if kept else {**base, "settings": {**base["settings"], "n_hidden": 0}}
            info = {**options, **(best["info"] if kept else {}), "correction_kept": kept,
                    "rbf_pi_validation_score_bar": base["validation_score_bar"]}
            out["drnn-pi"] = _final(rec, "drnn-pi", winner["settings"], t2, theta=winner.get("theta"),
                                    validation=winner, search=tried + trials, info=info, options=options)
    finally:
        bar.close()
    return {k: out[k] for k in kinds}


# --------------------------------------------------------------------------- dispatch

_FITTERS = {"pi": fit_pi, "rbf-pi": fit_rbf_pi, "drnn-pi": fit_drnn_pi}


def fit_model(kind: str, force: Any, pressure: Any, **options: Any) -> FitResult:
    """Fit a model of the given kind with fixed settings: :func:`fit_pi`, :func:`fit_rbf_pi` or :func:`fit_drnn_pi`.

    :func:`search_model` chooses the settings instead.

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


# --------------------------------------------------------------------------- Table 1

#: the paper's Table 1: RMSE [bar] per case and model
PAPER_TABLE1 = {"case1": {"drnn-pi": 0.1045, "rbf-pi": 0.1199, "pi": 0.2420},
                "case2": {"drnn-pi": 0.0385, "rbf-pi": 0.0919, "pi": 0.1420}}
#: acceptance goals: least reduction of the dRNN-PI's RMSE below each baseline [%]
GOALS = {"case1": {"pi": 57.0, "rbf-pi": 13.0}, "case2": {"pi": 73.0, "rbf-pi": 58.0}}


def reduction_pct(rmse_model: float, rmse_baseline: float) -> float:
    """How far an RMSE is below a baseline's, ``100 (1 - model/baseline)`` [%]."""
    return 100.0 * (1.0 - rmse_model / rmse_baseline)


def table1(*, seed: int = 0, plant: Mapping[str, float] | None = None,
           durations: Mapping[str, float] | None = None, progress: bool = True,
           cases: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> dict:
    """Experiment 1 end to end: record, fit on ``train`` only, report on the two paper cases.

    Records ``train`` (seed ``seed``), ``chirp`` (Case 1) and ``multisine``
    (Case 2) on the load-cell bench of the design cylinder or of ``plant``
    (:func:`build_tools.identification.recording.record`, the signals scaled to its range),
    fits the three models on ``train`` with the search of :func:`search_models`,
    and evaluates each on both cases with :func:`rmse` (from
    ``reset(first input)``, the first 0.5 s skipped). The cases are never fitted on.

    Parameters
    ----------
    seed : int
        Seed of the training signal and of the dRNN-PI's initial parameters.
    plant : mapping, optional
        Plant parameters by FMI name that differ from the design cylinder's.
    durations : mapping, optional
        Recorded time per signal (``train``, ``chirp``, ``multisine``) [s]; the defaults if omitted.
    progress : bool
        Show tqdm progress bars.
    cases : mapping, optional
        Already recorded ``case1`` and ``case2`` as (force, pressure), to reuse over seeds.

    Returns
    -------
    dict
        ``rmse``: ``{"train" | "case1" | "case2": {kind: RMSE [bar]}}``;
        ``reduction_pct``: ``{case: {"vs_pi": %, "vs_rbf-pi": %}}`` of the dRNN-PI;
        ``paper``: the paper's Table 1 and its reductions, same layout;
        ``goals``: ``{check: bool}`` for the ordering and the reductions;
        ``fit_time``: ``{kind: s}``; ``models``: ``{kind: model.to_dict()}``;
        ``settings``: ``{kind: chosen settings}``; ``info``: ``{kind: FitResult.info}``.
    """
    from grindfmu.build_tools.identification.recording import (
        record,  # imported here: recording imports this module's users
    )

    durations = dict(durations or {})
    data = dict(cases or {})
    for name, signal in (("train", "train"), ("case1", "chirp"), ("case2", "multisine")):
        if name not in data:
            rec = record(signal, seed=seed, plant=plant, duration=durations.get(signal))
            data[name] = (np.array(rec["cylinder_force"]), np.array(rec["pressure"]))
    fits = search_models(*data["train"], seed=seed, progress=progress)
    table = {name: {kind: rmse(fits[kind].model, *data[name]) for kind in KINDS} for name in data}
    red = {case: {f"vs_{b}": reduction_pct(table[case]["drnn-pi"], table[case][b])
                  for b in ("pi", "rbf-pi")} for case in ("case1", "case2")}
    paper_red = {case: {f"vs_{b}": reduction_pct(PAPER_TABLE1[case]["drnn-pi"], PAPER_TABLE1[case][b])
                        for b in ("pi", "rbf-pi")} for case in ("case1", "case2")}
    goals = {}
    for case in ("case1", "case2"):
        t = table[case]
        goals[f"{case}_order"] = t["drnn-pi"] <= t["rbf-pi"] <= t["pi"]
        for b, least in GOALS[case].items():
            goals[f"{case}_vs_{b}_{least:g}pct"] = red[case][f"vs_{b}"] >= least
    return {"rmse": table, "reduction_pct": red,
            "paper": {"rmse": PAPER_TABLE1, "reduction_pct": paper_red},
            "goals": goals, "fit_time": {k: f.fit_time for k, f in fits.items()},
            "models": {k: f.model.to_dict() for k, f in fits.items()},
            "settings": {k: f.settings for k, f in fits.items()},
            "info": {k: f.info for k, f in fits.items()}}
