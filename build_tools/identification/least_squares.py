"""Least-squares helpers: one BLAS thread, ridge on standardised columns, the offset-form regression."""
from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits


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


class _Ridge:
    r"""Ridge least squares on standardised columns, for many ridge weights at the price of one Gram matrix.

    Minimises :math:`\|A c - b\|^2 + N \sum_j \lambda_j (s_j c_j)^2` with
    :math:`s_j` the RMS of column j, so a ridge weight is relative to the
    data. ``free`` columns are not penalised.

    With ``folds`` (lists of row positions of ``A``), :meth:`solve` can also
    leave one fold out: the Gram matrix of each fold is kept, and the fit on
    the other rows is the full one minus that fold's (``N`` then counts the rows used).
    The fit on every row uses the full Gram matrix itself, so it is the same with or without folds.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, free: Sequence[int] = (),
                 folds: Sequence[np.ndarray] = ()):
        s = np.sqrt(np.mean(A * A, axis=0))
        s[s == 0.0] = 1.0
        self.s = s
        As = A / s
        self.n_rows = len(A)
        self.free = list(free)
        self.folds = [np.asarray(f) for f in folds]
        self.G = As.T @ As
        self.g = As.T @ b
        self.G_fold = [As[f].T @ As[f] for f in self.folds]
        self.g_fold = [As[f].T @ b[f] for f in self.folds]

    def solve(self, ridge: float | np.ndarray, without: int | None = None, columns: int | None = None
              ) -> np.ndarray:
        """The coefficients for ``ridge`` (one weight, or one per column used).

        ``without``: fitted without that fold. ``columns``: on the first ``columns`` columns alone
        (the others' coefficients are 0 and left out of the result).
        """
        G, g, n = self.G, self.g, self.n_rows
        if without is not None:
            G, g, n = G - self.G_fold[without], g - self.g_fold[without], n - len(self.folds[without])
        c = len(self.s) if columns is None else columns
        s = self.s[:c]
        pen = np.broadcast_to(np.asarray(ridge, dtype=float), s.shape).copy() * n
        pen[[j for j in self.free if j < c]] = 0.0
        G = G[:c, :c].copy()
        G[np.diag_indices_from(G)] += pen
        try:
            sol = scipy.linalg.solve(G, g[:c], assume_a="pos", check_finite=False)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(G, g[:c], rcond=None)[0]
        return sol / s


def _offset_design(v: np.ndarray, D: np.ndarray, G: np.ndarray | None) -> np.ndarray:
    r"""Regression matrix of the offset form (see :func:`~build_tools.identification.fitters.fit_rbf_pi`).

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
