"""Numpy batch evaluators of the hysteresis models, bit for bit the stdlib ones, and the RMSE of Experiment 1."""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from grindfmu.build_tools.identification.data import SKIP, _signals
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, HysteresisModel, PIModel, RBFPIModel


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
    model, force
        As :func:`evaluate`: the model, and the input cylinder force [N].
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
