"""The hyperparameter search: fixed grids of settings scored by blocked-in-time validation.

How a model is identified (:func:`search_model`)
-----------------------------------------------
A user identifies their own cylinder, so no setting is tuned to one: for each
model a fixed, bounded grid of candidate settings (:data:`THRESHOLD_GRID`,
:data:`CENTER_GRID`, :data:`RIDGES`, :data:`HIDDEN_GRID`) is fitted on the
first 75 % of the training record and scored on the last 25 %
(:data:`~build_tools.identification.training_record.VALIDATION`: blocked in time, no shuffling,
the block scored as a file of its own), with
:func:`~build_tools.identification.scores.speed_balanced_rmse`, and the best is refitted on the
whole record. Every fit weights its samples so that slow and fast motion count alike
(:func:`~build_tools.identification.scores.speed_weights`). The dRNN-PI is the chosen RBF-PI plus
a recurrent correction fitted to its residual
(:class:`~build_tools.identification.fitters._Correction`); the correction is kept only if it
lowers the held-out score, so the dRNN-PI never scores worse than the RBF-PI there.
"""
from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from tqdm import tqdm

from grindfmu.build_tools.identification.data import SKIP, _check_int
from grindfmu.build_tools.identification.fitters import (
    KINDS,
    FitResult,
    _final,
    _score_correction,
    _score_pi,
    _score_rbf,
)
from grindfmu.build_tools.identification.least_squares import _one_blas_thread
from grindfmu.build_tools.identification.training_record import (
    PI_DEFAULTS,
    RBF_DEFAULTS,
    SPAN,
    VALIDATION,
    _Record,
)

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


def _search_rbf(rec: _Record, bar: tqdm) -> tuple[dict, list[dict]]:
    """Coordinate search of the RBF-PI: thresholds (at the default centres), then centres; ridges throughout."""
    stage1 = _score_rbf(rec, _threshold_settings(RBF_DEFAULTS), RIDGES)
    bar.set_postfix(rmse=f"{min(c['validation_score_bar'] for c in stage1):.4f}", refresh=False)
    bar.update(len(THRESHOLD_GRID))
    best = min(stage1, key=lambda c: c["validation_score_bar"])["settings"]
    stage2 = _score_rbf(rec, [{**best, "n_centers": J, "rate_quantile": q} for J, q in CENTER_GRID], RIDGES)
    tried = stage1 + stage2
    winner = min(tried, key=lambda c: c["validation_score_bar"])
    bar.set_postfix(rmse=f"{winner['validation_score_bar']:.4f}", refresh=False)
    bar.update(len(CENTER_GRID))
    return winner, tried


def search_model(kind: str, force: Any, pressure: Any, *, sample_period: float = 1e-3,
                 validation: float = VALIDATION, seed: int = 0, max_nfev: int = 40, stride: int = 2,
                 skip: float = SKIP, progress: bool = True) -> FitResult:
    """Fit a model with hyperparameters chosen by blocked-in-time validation, then refit on the whole record.

    The last ``validation`` of the training record is held out (no shuffling:
    the models are dynamic, and a block keeps the time series whole). Each
    candidate is fitted on the rest (every :data:`~build_tools.identification.fitters.SEARCH_STRIDE`-th sample,
    weighted by :func:`~build_tools.identification.scores.speed_weights`) and scored on the held-out block, as a
    file of its own, by :func:`~build_tools.identification.scores.speed_balanced_rmse`; the best settings are then
    refitted on the whole record (every sample). The search
    is a fixed, bounded list, so the result depends on the data and the seed only:

    * **PI:** thresholds from :data:`THRESHOLD_GRID` (number, span, spacing).
    * **RBF-PI:** the thresholds grid at the default centres, then, with the best
      thresholds, :data:`CENTER_GRID` (number of centres, and the rate quantile
      they span: the input-rate scaling); every one with each ridge of :data:`RIDGES`.
    * **dRNN-PI:** the RBF-PI's search, then the recurrent correction on the
      chosen RBF-PI with each number of hidden units of :data:`HIDDEN_GRID`
      (:func:`~build_tools.identification.fitters.fit_drnn_pi`: early stopping and the correction's ridge by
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
    bar = tqdm(total=len(THRESHOLD_GRID) + len(CENTER_GRID) + (len(HIDDEN_GRID) * max_nfev if drnn else 0),
               desc="dRNN-PI search" if drnn else "RBF-PI search", unit="eval", leave=False, disable=not progress)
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
