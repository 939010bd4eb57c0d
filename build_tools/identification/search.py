"""The hyperparameter search: a short list of settings scored by interleaved K-fold validation, and its regret.

How a model is identified (:func:`search_models`)
-------------------------------------------------
A user identifies their own cylinder, so no setting is tuned to one. Each model
has a short, fixed list of candidate settings (:func:`candidates`): the ridge of
the RBF-PI's weights (:data:`RIDGES`) and, for the dRNN-PI, its recurrent
correction on (with the ridge :data:`HIDDEN_RIDGES`) or off; the PI, which has
no ridge, the number of operators (:data:`PI_OPERATOR_COUNTS`). The RBF-PI's
candidates are the dRNN-PI's without the correction: both models get the same
search, and the dRNN-PI can always be its RBF-PI. Every candidate is scored by
:data:`~build_tools.identification.training_record.FOLDS`-fold validation on the
training record (the folds interleaved in 1 s blocks, see
:class:`~build_tools.identification.training_record._Record`): each fold is
predicted by the fit on the others, and the score of the predictions over the
whole record is :func:`~build_tools.identification.scores.speed_balanced_rmse`.
The best is refitted on the whole record. Every fit is linear (ridge or
non-negative least squares), so it has one solution.

Why the list is short
---------------------
The list was chosen on development cylinders (``plant_variant(100)`` to
``(107)``, two training seeds each, never the ones the report shows) by the
regret it gives: the error on the paper's two cases of the candidate the
validation chooses, over the best candidate's. Over a grid of 16, 24 and 32
operators, 10 and 13 centres, ridges of 1e-7 to 1e-4 and, for the correction,
ridges of 1e-6 to 1e-3 or none (24 RBF-PI and 120 dRNN-PI candidates), the
validation chose settings up to 1.27 (RBF-PI) and 1.24 (dRNN-PI) times worse
than the best: the number of operators and of centres and the correction's
ridge change the cases' error in ways no fold of the training record shows
(the operators switch at other points of a case's reversals, the rate
functions extrapolate differently). Fixed at 32 operators, 10 centres and a
correction ridge of 1e-4, with the ridge and the correction searched, the
largest regret was 1.030 (RBF-PI) and 1.014 (dRNN-PI), and the chosen models
were 3.1 % and 5.1 % above the best of the whole grid (geometric means over
the 16 runs). Also fixed: the thresholds' span (0.35, the largest) and
spacing (``threshold_power`` 2), which the best candidate on the cases had in
every run of an earlier, wider grid, where the validation often preferred a
span of 0.15 that was worse there; and the outer rate centres at the largest
training rate (``rate_quantile`` 1), because the fast case reaches the
training record's fastest rates and centres at a lower quantile leave them
to a Gaussian's flank.

Regret
------
:func:`search_models` reports how much the choice costs. With validation files
(the user's own cases), every candidate is also refitted on the whole record and
scored there: the best of them is the *oracle*, and the regret is the chosen
candidate's error over the oracle's (errors: the geometric mean of the files'
RMSEs, every file counting alike). Without them, an estimate from the training
record alone: for each fold, the candidate chosen on the other folds is scored
on that fold against the best candidate there.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from grindfmu.build_tools.identification.data import SKIP, skip_samples
from grindfmu.build_tools.identification.fitters import (
    KINDS,
    FitResult,
    _pi_model,
    _pi_predict_file,
    _pi_weights,
    _rbf_as_drnn,
    _result,
)
from grindfmu.build_tools.identification.least_squares import _one_blas_thread
from grindfmu.build_tools.identification.scores import SPEED_BANDS
from grindfmu.build_tools.identification.training_record import (
    PI_DEFAULTS,
    RBF_DEFAULTS,
    _Design,
    _Record,
    _Reservoir,
)

PI_OPERATOR_COUNTS = (16, 24, 32)  #: numbers of play operators tried for the PI [-]
RIDGES = (1e-7, 1e-6, 1e-5, 1e-4)  #: ridge weights tried for the RBF-PI's weights (RBF-PI and dRNN-PI) [-]
HIDDEN_RIDGES = (1e-4,)  #: ridge weights tried for the dRNN-PI's correction, besides none [-]


def candidates(kind: str) -> list[dict]:
    """The candidate settings of a model kind, in the order the search scores them."""
    if kind == "pi":
        return [{**PI_DEFAULTS, "n_operators": n} for n in PI_OPERATOR_COUNTS]
    if kind not in KINDS:
        raise ValueError(f"unknown hysteresis model kind {kind!r}; choose one of " + ", ".join(KINDS))
    hidden = (None, *HIDDEN_RIDGES) if kind == "drnn-pi" else (None,)
    return [{**RBF_DEFAULTS, "ridge": ridge, **({"ridge_hidden": rh} if kind == "drnn-pi" else {})}
            for ridge in RIDGES for rh in hidden]


class _Folds:
    """The speed bands of every fold and of its complement, to score a prediction per fold quickly."""

    def __init__(self, rec: _Record):
        rows = rec.rows()
        speed = rec.speed[rows]
        n = len(rows)
        self.parts = []
        for f in rec.folds:
            out = np.ones(n, dtype=bool)
            out[f] = False
            self.parts.append((self._bands(speed, f), self._bands(speed, np.nonzero(out)[0])))

    @staticmethod
    def _bands(speed: np.ndarray, idx: np.ndarray) -> list[np.ndarray]:
        order = idx[np.argsort(speed[idx], kind="stable")]
        return np.array_split(order, SPEED_BANDS)

    @staticmethod
    def score(e2: np.ndarray, bands: list[np.ndarray]) -> float:
        return math.exp(sum(0.5 * math.log(max(float(np.mean(e2[b])), 1e-300)) for b in bands) / len(bands))

    def fold_scores(self, error: np.ndarray) -> tuple[list[float], list[float]]:
        """The score on each fold, and on the rest of the record without it."""
        e2 = error * error
        return ([self.score(e2, inside) for inside, _ in self.parts],
                [self.score(e2, outside) for _, outside in self.parts])


def _file_rmse(prediction: np.ndarray, pressure: np.ndarray, k0: int) -> float:
    e = prediction[k0:] - pressure[k0:]
    return float(np.sqrt(np.mean(e * e)))


def _geomean(values: Sequence[float]) -> float:
    return math.exp(sum(math.log(max(x, 1e-300)) for x in values) / len(values))


class _Scored:
    """The candidates of one kind as the search scores them, and the best so far with what refits it."""

    def __init__(self, rec: _Record, folds: _Folds):
        self.rec, self.folds = rec, folds
        self.rows = rec.rows()
        self.list: list[dict] = []
        self.inside: list[list[float]] = []
        self.outside: list[list[float]] = []
        self.best: tuple | None = None

    def add(self, settings: Mapping, prediction: np.ndarray, refit: tuple, validate: dict | None) -> None:
        entry = {"settings": dict(settings), **self.rec.scores(prediction, self.rows)}
        inside, outside = self.folds.fold_scores(prediction - self.rec.p[self.rows])
        entry["fold_scores_bar"] = inside
        if validate is not None:
            entry["validate_rmse_bar"] = validate
        self.inside.append(inside)
        self.outside.append(outside)
        self.list.append(entry)
        if self.best is None or entry["validation_score_bar"] < self.list[self.best[0]]["validation_score_bar"]:
            self.best = (len(self.list) - 1, refit)

    def regret(self, has_validate: bool) -> dict:
        """The in-record estimate, and with validation files the measured regret against their oracle."""
        inside, outside = np.array(self.inside), np.array(self.outside)
        per_fold = [float(inside[int(np.argmin(outside[:, k])), k] / np.min(inside[:, k]))
                    for k in range(inside.shape[1])]
        out = {"in_record": {"per_fold": per_fold, "mean": _geomean(per_fold), "max": max(per_fold)}}
        if has_validate:
            errors = [_geomean(list(c["validate_rmse_bar"].values())) for c in self.list]
            i = int(np.argmin(errors))
            chosen = errors[self.best[0]]
            out["validate"] = {"chosen_bar": chosen, "oracle_bar": errors[i], "ratio": chosen / errors[i],
                               "oracle_settings": self.list[i]["settings"],
                               "oracle_rmse_bar": self.list[i]["validate_rmse_bar"]}
        return out


def _pi_pass(rec: _Record, scored: _Scored, validate: Mapping | None, k0: int, bar: tqdm) -> None:
    rows = scored.rows
    for settings in candidates("pi"):
        r = rec.thresholds(settings)
        pred = np.empty(len(rows))
        for f in rec.folds:
            keep = np.ones(len(rows), dtype=bool)
            keep[f] = False
            w0, w, bias = _pi_weights(rec, r, settings["sign"], rows[keep])
            v = rec.v[rows[f]]
            pred[f] = w0 * v + (rec.offsets(r)[rows[f]] + v[:, None]) @ w + bias
        weights = _pi_weights(rec, r, settings["sign"], rows)
        val = None if validate is None else {
            name: _file_rmse(_pi_predict_file(r, weights, f), p, k0) for name, (f, p) in validate.items()}
        scored.add(settings, pred, (r, weights), val)
        bar.update(1)


def _linear_pass(kind: str, rec: _Record, scored: _Scored, reservoir: _Reservoir | None,
                 validate: Mapping | None, k0: int, bar: tqdm) -> None:
    """Score every RBF-PI (or dRNN-PI) candidate: one design and its fold Gram matrices per structure."""
    rows = scored.rows
    cands = candidates(kind)
    structures: dict[tuple, list[dict]] = {}
    for c in cands:
        structures.setdefault((c["n_operators"], c["n_centers"]), []).append(c)
    for group in structures.values():
        design = _Design(rec, group[0], reservoir)
        A = design.design(rows)
        ridge = design.ridge(rows, rec.folds, A)
        A_fold = [A[f] for f in rec.folds]
        del A
        files = {} if validate is None else {name: (design.design_for(f), p) for name, (f, p) in validate.items()}
        for settings in group:
            pen, cols = design.penalty(settings["ridge"], settings.get("ridge_hidden"))
            pred = np.empty(len(rows))
            for k, f in enumerate(rec.folds):
                pred[f] = A_fold[k][:, :cols] @ ridge.solve(pen, without=k, columns=cols)
            val = None
            if validate is not None:
                sol = ridge.solve(pen, columns=cols)
                val = {name: _file_rmse(Af[:, :cols] @ sol, p, k0) for name, (Af, p) in files.items()}
            scored.add(settings, pred, (design, ridge, pen, cols), val)
        bar.update(1)


def _chosen(kind: str, rec: _Record, scored: _Scored, t0: float, validate: Mapping | None) -> FitResult:
    """The best candidate refitted on the whole record, with the search's scores and its regret."""
    i, refit = scored.best
    settings = scored.list[i]["settings"]
    if kind == "pi":
        r, weights = refit
        model, n_par = _pi_model(r, weights), len(r) + 2
    else:
        design, ridge, pen, cols = refit
        sol = ridge.solve(pen, columns=cols)
        model, n_par = design.model(sol), len(sol)
        if kind == "drnn-pi" and settings.get("ridge_hidden") is None:
            model = _rbf_as_drnn(model)
    best = scored.list[i]
    regret = scored.regret(validate is not None)
    return _result(rec, model, kind, settings, t0, n_par, validation_rmse=best["validation_rmse_bar"],
                   validation_score=best["validation_score_bar"], search=[_entry(c) for c in scored.list],
                   regret=regret, info={"folds": len(rec.folds), "fold_block_s": rec.block,
                                        "candidates": len(scored.list),
                                        "correction_kept": kind == "drnn-pi" and settings.get("ridge_hidden")
                                        is not None})


def _entry(candidate: Mapping) -> dict:
    """A candidate as ``--json`` reports it: its settings (unset ones left out) and its scores."""
    return {**candidate, "settings": {k: v for k, v in candidate["settings"].items() if v is not None}}


def search_model(kind: str, force: Any, pressure: Any, **options: Any) -> FitResult:
    """:func:`search_models` for one kind."""
    return search_models(force, pressure, kinds=(kind,), **options)[kind]


@_one_blas_thread
def search_models(force: Any, pressure: Any, *, kinds: Sequence[str] = KINDS, sample_period: float = 1e-3,
                  skip: float = SKIP, validate: Mapping[str, tuple[Any, Any]] | None = None,
                  progress: bool = True) -> dict[str, FitResult]:
    """Fit each model kind with the settings chosen by K-fold validation, then refit on the whole record.

    Each kind's candidates (:func:`candidates`) are scored by
    :data:`~build_tools.identification.training_record.FOLDS`-fold validation on the
    training record, weighted so that every speed band counts alike; the best is refitted on the
    whole record (module docstring). The kinds share the prepared record, not their candidates.

    Parameters
    ----------
    force, pressure : array of float
        Training input [N] and output [bar] at ``sample_period``.
    kinds : sequence of str
        Model kinds to fit.
    sample_period : float
        Sample period [s].
    skip : float
        Time left out at the start of the record and of every validation file [s].
    validate : mapping, optional
        Name -> (force, pressure) of validation files, never fitted on; with them every
        candidate is also scored there and the regret is measured (:attr:`FitResult.regret`).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    dict
        Kind -> :class:`~build_tools.identification.fitters.FitResult`: ``settings`` the chosen
        candidate's, ``validation_score`` and ``validation_rmse`` its held-out score and RMSE on the
        training record, ``search`` every candidate with its scores, ``regret``
        ``{"in_record": {"per_fold", "mean", "max"}, "validate": {"chosen_bar", "oracle_bar", "ratio",
        "oracle_settings", "oracle_rmse_bar"}}`` (``validate`` only with validation files), and
        ``fit_time`` the time of its own search and refit, the shared preparation included.
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown hysteresis model kind {unknown[0]!r}; choose one of " + ", ".join(KINDS))
    t0 = time.perf_counter()
    rec = _Record(force, pressure, sample_period, skip)
    rec.balance()
    folds = _Folds(rec)
    files = None if validate is None else {
        name: (np.asarray(f, dtype=float), np.asarray(p, dtype=float)) for name, (f, p) in validate.items()}
    k0 = skip_samples(skip, sample_period)
    prepared = time.perf_counter() - t0  # every kind's fit time includes the preparation
    n_structures = {k: len({(c["n_operators"], c.get("n_centers")) for c in candidates(k)}) for k in kinds}
    bar = tqdm(total=sum(n_structures[k] for k in kinds), desc="hysteresis search", unit="structure",
               leave=False, disable=not progress)
    out: dict[str, FitResult] = {}
    try:
        for kind in kinds:
            start = time.perf_counter() - prepared
            scored = _Scored(rec, folds)
            if kind == "pi":
                _pi_pass(rec, scored, files, k0, bar)
            else:
                _linear_pass(kind, rec, scored, _Reservoir(rec) if kind == "drnn-pi" else None, files, k0, bar)
            out[kind] = _chosen(kind, rec, scored, start, files)
    finally:
        bar.close()
    return out
