"""Experiment 1 end to end, Table 1: record the bench, fit the three models, compare with the paper."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from grindfmu.build_tools.identification.evaluators import rmse
from grindfmu.build_tools.identification.fitters import KINDS
from grindfmu.build_tools.identification.recording import record
from grindfmu.build_tools.identification.scores import coverage
from grindfmu.build_tools.identification.search import search_models

#: the paper's Table 1: RMSE [bar] per case and model
PAPER_TABLE1 = {"case1": {"drnn-pi": 0.1045, "rbf-pi": 0.1199, "pi": 0.2420},
                "case2": {"drnn-pi": 0.0385, "rbf-pi": 0.0919, "pi": 0.1420}}
#: The largest difference of a fitted RMSE between the arithmetics this machine runs [bar]:
#: tests/identification_spread.py refits Table 1 and four robustness runs under OpenBLAS's five kernels here
#: (OPENBLAS_CORETYPE) and numpy's AVX-512, AVX2 and SSE4.2 paths (NPY_DISABLE_CPU_FEATURES); every choice was
#: the same (its table: build_tools/data/README.md).
MEASURED_SPREAD_BAR = 9.2e-12
#: The tolerance of a fitted RMSE across machines [bar]: 100 times the measured spread, rounded up, for what this
#: machine cannot emulate (another libm's tanh and exp, another numpy's summation order), which moves the same last
#: bits. The tests compare refitted RMSEs with the shipped ones within it; the README states them to 1e-4 bar.
FIT_SPREAD_BAR = 1e-9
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
    fits the three models on ``train`` with the search of :func:`~build_tools.identification.search.search_models`,
    and evaluates each on both cases with :func:`~build_tools.identification.evaluators.rmse` (from
    ``reset(first input)``, the first 0.5 s skipped). The cases are never fitted on; the search
    scores every candidate on them too, to measure its regret.

    Parameters
    ----------
    seed : int
        Seed of the training signal.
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
        ``settings``: ``{kind: chosen settings}``; ``regret``: ``{kind: the search's regret on the two
        cases}`` and ``regret_estimate``: ``{kind: its estimate from the training record}``
        (:attr:`FitResult.regret`); ``holdout_rmse``: ``{kind: held-out RMSE on the training record}``;
        ``candidates``: ``{kind: [{"settings", "validation_score_bar", "case_rmse_bar": {case: RMSE}}]}``, every
        candidate's validation score and its RMSE on the cases;
        ``info``: ``{kind: FitResult.info}``; ``coverage``: ``{case: coverage of the case by the training
        record}`` (:func:`~build_tools.identification.scores.coverage`).
    """
    durations = dict(durations or {})
    data = dict(cases or {})
    for name, signal in (("train", "train"), ("case1", "chirp"), ("case2", "multisine")):
        if name not in data:
            rec = record(signal, seed=seed, plant=plant, duration=durations.get(signal))
            data[name] = (np.array(rec["cylinder_force"]), np.array(rec["pressure"]))
    fits = search_models(*data["train"], validate={c: data[c] for c in ("case1", "case2")}, progress=progress)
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
            "regret": {k: f.regret["validate"] for k, f in fits.items()},
            "regret_estimate": {k: f.regret["in_record"] for k, f in fits.items()},
            "holdout_rmse": {k: f.validation_rmse for k, f in fits.items()},
            "candidates": {k: [{"settings": c["settings"], "validation_score_bar": c["validation_score_bar"],
                                "case_rmse_bar": c["validate_rmse_bar"]} for c in f.search] for k, f in fits.items()},
            "info": {k: f.info for k, f in fits.items()},
            "coverage": {c: coverage(data["train"][0], data[c][0], 1e-3) for c in ("case1", "case2")}}
