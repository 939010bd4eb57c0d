"""The identification part of ``grindfmu experiments``: Table 1, its robustness over cylinders, the figures.

Table 1 is measured: three models are fitted, each with its own search, on the
seeded training record only, then scored on the paper's two cases, which the
fits never saw. The robustness table repeats that on generated cylinders
(:func:`robustness`), with every run's regret. The loop-width table measures how
rate-dependent the bench is (:func:`loop_widths`). The figures follow the paper's:
- Fig. 3: the rate-dependent loops of the bench;
- Figs. 6 and 7: each model against the measured pressure on Case 1 and Case 2
  (:func:`plot_fit`, also what ``grindfmu identify --plot`` draws).

``python -m grindfmu.build_tools.report.identification_report --out DIR [--summary FILE]`` runs
Experiment 1 alone (:func:`update_summary`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.identification.data import SKIP
from grindfmu.build_tools.identification.evaluators import evaluate
from grindfmu.build_tools.identification.fitters import KINDS
from grindfmu.build_tools.identification.recording import DURATIONS, record
from grindfmu.build_tools.identification.table1 import GOALS, table1
from grindfmu.build_tools.identification.training_record import FOLD_BLOCK, FOLDS
from grindfmu.build_tools.report.plots import save_png, subplots
from grindfmu.fmu_src.controller.hysteresis import load_model
from grindfmu.fmu_src.plant.model import LOAD_CELL, PlantParams, PneumaticPlantModel

#: the key of Experiment 1's figures in the experiments' summary.json (Table 1, its robustness, the fit times;
#: absent without identification): :func:`experiment1_figures` gives its layout
EXPERIMENT1 = "experiment1"
LABELS = {"drnn-pi": "dRNN-PI", "rbf-pi": "RBF-PI", "pi": "PI"}
CASES = {"case1": ("chirp", "Case 1: chirp 2–5 Hz"), "case2": ("multisine", "Case 2: multisine")}
LOOP_FREQUENCIES = (0.5, 2.0, 5.0)


def bench_loops(frequencies=LOOP_FREQUENCIES, *, cycles: int = 2, settle: float = 3.0):
    """Cylinder force vs pressure on the load-cell bench under a 3 +- 2 bar voltage sine.

    Returns
    -------
    dict
        Frequency [Hz] -> (pressure [bar], cylinder force [N]) over ``cycles`` periods after ``settle`` s.
    """
    loops = {}
    for f in frequencies:
        plant = PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
        T = 1e-3
        p, force = [], []
        for k in range(int((settle + cycles / f) / T)):
            t = k * T
            plant.step(T, (3.0 + 2.0 * math.sin(2 * math.pi * f * t)) / plant.params.valve_gain)
            if t >= settle:
                p.append(plant.pressure)
                force.append(plant.cylinder_force)
        loops[f] = (np.array(p), np.array(force))
    return loops


def _fig3(path: Path) -> Path:
    fig, ax = subplots(figsize=(6, 5))
    for f, (p, force) in bench_loops().items():
        ax.plot(force, p, lw=1.2, label=f"{f:g} Hz")
    ax.set_xlabel("cylinder force [N]")
    ax.set_ylabel("valve pressure [bar]")
    ax.set_title("Bench hysteresis loops widen with frequency (cf. the paper's Fig. 3)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return save_png(fig, path)


def plot_fit(path: str | Path, time, force, pressure, predictions: dict, *, title: str = "",
             skip: float = SKIP) -> Path:
    """A fit at a glance, one PNG: pressure against time, its error, the force-pressure loops, the error histogram.

    Parameters
    ----------
    path : path
        PNG file to write (atomically).
    time, force, pressure : array of float
        The record: time [s], cylinder force [N] and measured pressure [bar].
    predictions : dict
        Label (``"pi"``, ``"rbf-pi"``, ``"drnn-pi"`` or any) -> predicted pressure [bar], one per sample.
    title : str
        Figure title.
    skip : float
        Time left out of the error panels and the RMSEs in the legends [s], as
        :func:`~build_tools.identification.evaluators.rmse` does.
    """
    time, force, pressure = (np.asarray(x, dtype=float) for x in (time, force, pressure))
    scored = time >= time[0] + skip
    fig, ((ax1, ax3), (ax2, ax4)) = subplots(2, 2, figsize=(13, 8),
                                                 gridspec_kw={"width_ratios": [1.6, 1]})
    ax1.plot(time, pressure, color="0.3", lw=2.5, label="measured")
    ax3.plot(force, pressure, color="0.6", lw=2.0, label="measured")
    errors = {}
    for label, y in predictions.items():
        y = np.asarray(y, dtype=float)
        e = (y - pressure)[scored]
        errors[label] = e
        name = f"{LABELS.get(label, label)} (RMSE {np.sqrt(np.mean(e * e)):.4f} bar)"
        ax1.plot(time, y, lw=0.8, label=name)
        ax2.plot(time[scored], e, lw=0.6, label=LABELS.get(label, label))
        ax3.plot(force, y, lw=0.5, label=LABELS.get(label, label))
    top = max(float(np.max(np.abs(e))) for e in errors.values()) if errors else 1.0
    bins = np.linspace(-top, top, 81)
    for label, e in errors.items():
        ax4.hist(e, bins=bins, histtype="step", lw=1.2, label=LABELS.get(label, label))
    ax1.set_ylabel("pressure [bar]")
    ax1.set_title("measured and fitted pressure")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("error [bar]")
    ax2.set_title(f"fitted minus measured (after the first {skip:g} s)")
    ax3.set_xlabel("cylinder force [N]")
    ax3.set_ylabel("pressure [bar]")
    ax3.set_title("force-pressure loops")
    ax4.set_xlabel("error [bar]")
    ax4.set_ylabel("samples")
    ax4.set_title("error histogram")
    for ax in (ax1, ax2, ax3, ax4):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_png(fig, path)


#: the frequencies of the loop-width table [Hz], across the paper's 0-5 Hz and both cases' bands
WIDTH_FREQUENCIES = (0.1, 0.2, 0.3, 0.5, 0.8, 1.0, 2.0, 3.0, 5.0)
SLOW_BAND = (0.1, 0.8)  #: the band of the loop widths' lag fit [Hz]: Case 2's frequencies and below
LOOP_MID_BAR, LOOP_AMPLITUDE_BAR = 3.0, 2.0  #: the loops' voltage sine, as its static pressure [bar]


def loop_widths(frequencies=WIDTH_FREQUENCIES) -> dict:
    """How wide the bench's force-pressure loop is at each frequency of a 3 +- 2 bar voltage sine.

    The widths are measured from simulation (:func:`bench_loops`): in force, the difference between the
    falling and the rising branch at the middle pressure, 3 bar; in pressure, the difference between the
    rising and the falling branch at the middle force. A first-order lag of time constant
    :math:`\\tau` between the valve and the chamber adds :math:`2\\tau\\omega A_p` to the pressure width of a
    sine of amplitude :math:`A_p`, so the slope of the pressure width over :data:`SLOW_BAND` gives the lag
    the loops show, ``lag_s``, and :math:`(\\omega\\tau)^2` at the band's top is how far that lag is
    from an instantaneous function of the rate there (``memory_share``).

    Returns
    -------
    dict
        ``rows``: ``[{"frequency_hz", "force_width_N", "pressure_width_bar"}]``; ``lag_s``; ``memory_share``.
    """
    rows = []
    for f, (p, force) in bench_loops(frequencies).items():
        dp, dF = np.gradient(p), np.gradient(force)

        def branch(x, y, rising, at):
            idx = np.nonzero(rising)[0]
            order = np.argsort(x[idx])
            return float(np.interp(at, x[idx][order], y[idx][order]))
        mid_force = 0.5 * (float(np.max(force)) + float(np.min(force)))
        rows.append({"frequency_hz": float(f),
                     "force_width_N": branch(p, force, dp < 0, LOOP_MID_BAR) - branch(p, force, dp > 0, LOOP_MID_BAR),
                     "pressure_width_bar": branch(force, p, dF > 0, mid_force) - branch(force, p, dF < 0, mid_force)})
    slow = [r for r in rows if SLOW_BAND[0] <= r["frequency_hz"] <= SLOW_BAND[1]]
    omega = np.array([2.0 * math.pi * r["frequency_hz"] for r in slow])
    slope = float(np.polyfit(omega, [r["pressure_width_bar"] for r in slow], 1)[0])
    lag = slope / (2.0 * LOOP_AMPLITUDE_BAR)
    return {"rows": rows, "lag_s": lag, "memory_share": (2.0 * math.pi * SLOW_BAND[1] * lag) ** 2}


def hidden_ablation(settings: dict, *, seed: int = 0, durations: dict | None = None) -> dict:
    """What each kind of the dRNN-PI's hidden units adds on the design cylinder's cases.

    The dRNN-PI of ``settings`` refitted with its rate units alone, its level units alone and both
    (:func:`~build_tools.identification.fitters.fit_drnn_pi`), and without correction (its RBF-PI).

    Returns
    -------
    dict
        ``{"none" | "rate" | "level" | "rate+level": {case: RMSE [bar]}}``.
    """
    from grindfmu.build_tools.identification.evaluators import rmse
    from grindfmu.build_tools.identification.fitters import fit_drnn_pi

    durations = durations or {}
    data = {name: record(signal, seed=seed, duration=durations.get(signal))
            for name, signal in (("train", "train"), ("case1", "chirp"), ("case2", "multisine"))}
    data = {k: (np.array(d["cylinder_force"]), np.array(d["pressure"])) for k, d in data.items()}
    options = {k: settings[k] for k in ("n_operators", "span", "threshold_power", "n_centers", "rate_quantile",
                                        "ridge")}
    rh = settings.get("ridge_hidden") or 1e-4
    out = {}
    for name, hidden, ridge_hidden in (("none", ("rate",), None), ("rate", ("rate",), rh), ("level", ("level",), rh),
                                       ("rate+level", ("rate", "level"), rh)):
        model = fit_drnn_pi(*data["train"], ridge_hidden=ridge_hidden, hidden=hidden, **options).model
        out[name] = {c: rmse(model, *data[c]) for c in ("case1", "case2")}
    return out


#: the generated cylinders and training seeds of the robustness table (build_tools.cosim.variants)
VARIANTS, SEEDS = tuple(range(8)), (0, 1)
REGRET_GOAL = 1.05  #: issue 23's acceptance: the search's regret, and the dRNN-PI against the others, per run [-]


def experiment1_commands(seed: int = 0, plot_dir: str = "plots") -> list[str]:
    """The shell commands that record the bench and identify the three models, as the report prints them.

    They run as written in an empty folder (``tests/test_identification_report.py`` runs them).
    """
    check = "--validate chirp.csv multisine.csv"
    return [f"grindfmu record --signal train --seed {seed} --out train.csv",
            "grindfmu record --signal chirp --out chirp.csv",
            "grindfmu record --signal multisine --out multisine.csv",
            f"grindfmu identify train.csv --model pi --out pi.json {check}",
            f"grindfmu identify train.csv --model rbf-pi --out rbf-pi.json {check}",
            f"grindfmu identify train.csv --model drnn-pi --out drnn-pi.json {check} --plot {plot_dir}"]


def case_error(rmse: dict) -> float:
    """The error of a model on the two cases, the geometric mean of their RMSEs [bar] (what the regret compares)."""
    return math.sqrt(rmse["case1"] * rmse["case2"])


def robustness(variants=VARIANTS, seeds=SEEDS, *, durations: dict | None = None,
               progress: bool = True) -> dict:
    """Table 1 on generated cylinders: every variant with every training seed, held-out cases never fitted.

    Each variant (:func:`build_tools.cosim.variants.plant_variant`) records its
    chirp and multisine once, scaled to its force range; each seed records a
    training excitation and runs :func:`~build_tools.identification.table1.table1` on it.
    Every run's search scores its candidates on the cases too, so each run has its oracle.

    Parameters
    ----------
    variants, seeds : iterable of int
        Variant seeds and training seeds.
    durations : dict, optional
        Recorded time per signal [s] (``train``, ``chirp``, ``multisine``); the defaults if omitted.
    progress : bool
        A tqdm bar over the runs.

    Returns
    -------
    dict
        ``runs``: one ``{"variant", "seed", "rmse": {case: {kind: bar}}, "regret": {kind: ratio},
        "oracle_bar": {kind: bar}, "settings": {kind: chosen}, "correction_kept"}`` per run;
        ``fixed``: the one setting of either model best over all runs (geometric mean of
        :func:`case_error`), ``{"kind", "settings", "case_error_bar": [per run]}``;
        ``summary``: ``{case: {"vs_rbf-pi" | "vs_pi": {"mean_pct", "worst_pct", "worst_ratio", "mean_ratio"}}}``,
        the reductions of the dRNN-PI's RMSE (worst: the least), and ``"regret"``: ``{kind: largest}``;
        ``checks``: issue 23's acceptance, ``{name: bool}``.
    """

    durations = dict(durations or {})
    runs, candidates = [], []
    pairs = [(k, seed) for k in variants for seed in seeds]
    cases: dict = {}
    for k, seed in tqdm(pairs, desc="cylinder variants x seeds", unit="run", disable=not progress):
        plant = plant_variant(k)
        if k not in cases:
            cases[k] = {}
            for name, signal in (("case1", "chirp"), ("case2", "multisine")):
                rec = record(signal, plant=plant, duration=durations.get(signal))
                cases[k][name] = (np.array(rec["cylinder_force"]), np.array(rec["pressure"]))
        r = table1(seed=seed, plant=plant, durations=durations, cases=cases[k], progress=False)
        runs.append({"variant": k, "seed": seed, "rmse": {c: r["rmse"][c] for c in ("case1", "case2")},
                     "regret": {kind: r["regret"][kind]["ratio"] for kind in KINDS},
                     "oracle_bar": {kind: r["regret"][kind]["oracle_bar"] for kind in KINDS},
                     "settings": r["settings"], "correction_kept": r["info"]["drnn-pi"]["correction_kept"]})
        candidates.append(r["candidates"])
    # the best fixed setting: one candidate of either model, the same on every run
    options = [(kind, i) for kind in KINDS if kind != "pi" for i in range(len(candidates[0][kind]))]
    errors = {o: [case_error(run[o[0]][o[1]]["case_rmse_bar"]) for run in candidates] for o in options}
    best = min(options, key=lambda o: float(np.mean(np.log(errors[o]))))
    fixed = {"kind": best[0], "settings": candidates[0][best[0]][best[1]]["settings"],
             "case_error_bar": errors[best]}
    summary: dict = {}
    for case in ("case1", "case2"):
        summary[case] = {}
        for base in ("rbf-pi", "pi"):
            ratios = np.array([run["rmse"][case]["drnn-pi"] / run["rmse"][case][base] for run in runs])
            summary[case][f"vs_{base}"] = {"mean_pct": float(100.0 * (1.0 - ratios.mean())),
                                           "worst_pct": float(100.0 * (1.0 - ratios.max())),
                                           "worst_ratio": float(ratios.max()), "mean_ratio": float(ratios.mean())}
    summary["regret"] = {kind: max(run["regret"][kind] for run in runs) for kind in KINDS}
    drnn = [case_error({c: run["rmse"][c]["drnn-pi"] for c in ("case1", "case2")}) for run in runs]
    rbf = [case_error({c: run["rmse"][c]["rbf-pi"] for c in ("case1", "case2")}) for run in runs]
    best_setting = [min(run["oracle_bar"]["rbf-pi"], run["oracle_bar"]["drnn-pi"]) for run in runs]
    summary["drnn_vs_rbf"] = max(d / b for d, b in zip(drnn, rbf))
    summary["drnn_vs_best_setting"] = max(d / b for d, b in zip(drnn, best_setting))
    summary["drnn_vs_fixed"] = max(d / b for d, b in zip(drnn, fixed["case_error_bar"]))
    g = f"{REGRET_GOAL:g}"
    checks = {f"regret_rbf-pi_within_{g}_every_run": summary["regret"]["rbf-pi"] <= REGRET_GOAL,
              f"regret_drnn-pi_within_{g}_every_run": summary["regret"]["drnn-pi"] <= REGRET_GOAL,
              f"drnn_within_{g}x_rbf_every_run": summary["drnn_vs_rbf"] <= REGRET_GOAL,
              f"drnn_within_{g}x_best_setting_every_run": summary["drnn_vs_best_setting"] <= REGRET_GOAL,
              f"drnn_within_{g}x_best_fixed_setting_every_run": summary["drnn_vs_fixed"] <= REGRET_GOAL}
    for case in ("case1", "case2"):
        checks[f"{case}_rbf_below_pi_every_run"] = all(run["rmse"][case]["rbf-pi"] <= run["rmse"][case]["pi"]
                                                       for run in runs)
    return {"runs": runs, "fixed": fixed, "summary": summary, "checks": checks}


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    return x


def experiment1_figures(result: dict, robust: dict, train_samples: int, widths: dict, ablation: dict) -> dict:
    """The figures of Experiment 1 as ``summary.json`` holds them (key ``experiment1``; the docs' come from it).

    Parameters
    ----------
    result : dict
        :func:`~build_tools.identification.table1.table1` on the design cylinder.
    robust : dict
        :func:`robustness`.
    train_samples : int
        Samples of the training record (the fit times are for that many).
    widths : dict
        :func:`loop_widths`.
    ablation : dict
        :func:`hidden_ablation`.

    Returns
    -------
    dict
        ``table1``: ``rmse`` [bar], ``reduction_pct``, ``paper`` (same layout, the paper's), ``settings``
        (the chosen ones), ``regret`` (ratio, chosen and oracle [bar] per kind), ``regret_estimate``
        (the in-record estimate per kind), ``holdout_rmse_bar``, ``coverage`` (the cases' warnings),
        ``fit_time_s`` and ``train_samples``; ``robustness``: :func:`robustness`; ``loop_widths``:
        :func:`loop_widths`; ``hidden_ablation``: :func:`hidden_ablation`.
    """
    return _plain({"table1": {"rmse": result["rmse"], "reduction_pct": result["reduction_pct"],
                              "paper": result["paper"], "settings": result["settings"],
                              "regret": {k: {x: v[x] for x in ("ratio", "chosen_bar", "oracle_bar")}
                                         for k, v in result["regret"].items()},
                              "regret_estimate": {k: v["mean"] for k, v in result["regret_estimate"].items()},
                              "holdout_rmse_bar": result["holdout_rmse"],
                              "coverage": {c: v["warnings"] for c, v in result["coverage"].items()},
                              "fit_time_s": result["fit_time"], "train_samples": train_samples},
                   "robustness": robust, "loop_widths": widths, "hidden_ablation": ablation})


#: the earlier fixed-setting fitter's reductions on the design cylinder [%] (issue 23): case -> baseline -> %
EARLIER_FIXED = {"case1": {"pi": 95.0, "rbf-pi": 45.0}, "case2": {"pi": 91.0, "rbf-pi": 44.0}}


def identification_section(out_dir: str | Path, *, seed: int = 0, variants=VARIANTS, seeds=SEEDS,
                           durations: dict | None = None, progress: bool = True,
                           figures: dict | None = None) -> str:
    """Fit, score and plot; returns the Markdown section (the figures go to ``out_dir``).

    ``variants`` and ``seeds`` set the robustness table (:func:`robustness`);
    ``durations`` (recorded time per signal [s], the defaults if omitted) sets
    every record, Table 1's on the design cylinder too. A ``figures`` dict is filled
    with :func:`experiment1_figures`.
    """
    out_dir = Path(out_dir)
    durations = dict(durations or {})
    result = table1(seed=seed, durations=durations, progress=progress)
    models = {kind: load_model(d) for kind, d in result["models"].items()}
    _fig3(out_dir / "fig3_bench_loops.png")
    pngs = {"case1": "fig6_case1.png", "case2": "fig7_case2.png"}
    for case, (signal, title) in CASES.items():
        rec = record(signal, seed=seed, duration=durations.get(signal))
        force, pressure = np.array(rec["cylinder_force"]), np.array(rec["pressure"])
        plot_fit(out_dir / pngs[case], rec["time"], force, pressure,
                 {k: evaluate(m, force) for k, m in models.items()},
                 title=f"{title}, held out (cf. the paper's Fig. {6 if case == 'case1' else 7})")
    robust = robustness(variants, seeds, durations=durations, progress=progress)
    widths = loop_widths()
    ablation = hidden_ablation(result["settings"]["drnn-pi"], seed=seed, durations=durations)
    train_samples = round(durations.get("train", DURATIONS["train"]) * 1000) + 1
    fig = experiment1_figures(result, robust, train_samples, widths, ablation)
    if figures is not None:
        figures.update(fig)
    return section_markdown(fig, seed=seed, durations=durations)


def section_markdown(fig: dict, *, seed: int = 0, durations: dict | None = None) -> str:
    """The report's Experiment 1 section from :func:`experiment1_figures`."""
    t1, robust, widths = fig["table1"], fig["robustness"], fig["loop_widths"]
    r, paper = t1["rmse"], t1["paper"]
    durations = durations or {}
    n_runs = len(robust["runs"])
    n_var = len({run["variant"] for run in robust["runs"]})
    n_seed = len({run["seed"] for run in robust["runs"]})
    lines = [
        "## Experiment 1: hysteresis identification (the paper's Table 1)", "",
        "The models map the cylinder force to the valve pressure on the load-cell bench. These commands "
        "record the design cylinder's bench and identify the three models; they run as written in an empty "
        "folder:", "", "```bash", *experiment1_commands(seed), "```", "",
        f"Each `identify` chooses among a short list of settings (the ridge; for the dRNN-PI, its correction on or "
        f"off) by {FOLDS}-fold validation on the training record, the folds interleaved in {FOLD_BLOCK:g} s blocks, "
        "each predicted by the fit on the others and scored with every speed band counting alike; the best is "
        "refitted on the whole record. Every fit is linear, so its result does not depend on a starting point. "
        "The dRNN-PI's hidden layer (eight rate units with time constants of 2–64 ms, three level units) is "
        "constructed from the record's scales; its output layer and the RBF-PI's weights are fitted together. "
        f"Case 1 and Case 2 are never fitted on. Every model starts at rest at its file's first input, and the RMSE "
        f"leaves out the first {SKIP:g} s.", "",
        "| RMSE [bar] | " + " | ".join(LABELS[k] for k in KINDS) + " | paper: " + " / ".join(
            LABELS[k] for k in KINDS) + " |",
        "|---|---|---|---|---|",
    ]
    for case, name in (("train", "training"), ("case1", "Case 1 (chirp)"), ("case2", "Case 2 (multisine)")):
        ours = " | ".join(f"{r[case][k]:.4f}" for k in KINDS)
        theirs = " / ".join(f"{paper['rmse'][case][k]:.4f}" for k in KINDS) if case in paper["rmse"] else "–"
        lines.append(f"| {name} | {ours} | {theirs} |")
    lines += ["", "| dRNN-PI below | ours | paper | goal | earlier fixed-setting fitter | met |",
              "|---|---|---|---|---|---|"]
    for case in ("case1", "case2"):
        for base, least in GOALS[case].items():
            ours = t1["reduction_pct"][case][f"vs_{base}"]
            theirs = paper["reduction_pct"][case][f"vs_{base}"]
            lines.append(f"| {LABELS[base]}, {CASES[case][1]} | {ours:.1f} % | {theirs:.1f} % | ≥ {least:g} % | "
                         f"{EARLIER_FIXED[case][base]:g} % | {'yes' if ours >= least else 'no'} |")
    order = {case: r[case]["drnn-pi"] <= r[case]["rbf-pi"] <= r[case]["pi"] for case in ("case1", "case2")}
    lines += ["", "Ordering RMSE(dRNN-PI) ≤ RMSE(RBF-PI) ≤ RMSE(PI): " + ", ".join(
        f"{CASES[c][1]} {'holds' if ok else 'does not hold'}" for c, ok in order.items()) + ". Chosen: " + "; ".join(
        f"{LABELS[k]} " + ", ".join(f"{n} {v:g}" for n, v in t1["settings"][k].items() if isinstance(v, (int, float)))
        for k in KINDS) + ".", "",
        "Regret on the design cylinder (the chosen candidate's error on the two cases, the geometric mean of their "
        "RMSEs, over the best candidate's; the estimate from the training record alone in brackets): " + ", ".join(
            f"{LABELS[k]} {t1['regret'][k]['ratio']:.3f} ({t1['regret_estimate'][k]:.3f})" for k in KINDS) + ". "
        "Held-out RMSE on the training record: " + ", ".join(
            f"{LABELS[k]} {t1['holdout_rmse_bar'][k]:.4f} bar" for k in KINDS) + "."]
    cov = [f"{CASES[c][1]}: " + "; ".join(w) for c, w in t1["coverage"].items() if w]
    if cov:
        lines += ["", "`identify` warns that the training record does not cover the cases everywhere: "
                  + " / ".join(cov) + "."]
    s = robust["summary"]
    lines += ["", f"### Cylinders the fitter was never tuned for: {n_var} generated variants × {n_seed} training seeds",
              "",
              "Each variant scales bore, preload, valve natural frequency and gain, line time constants, seal "
              "friction and tool mass of the design cylinder by seeded factors in [0.7, 1.3] "
              "(`build_tools.cosim.variants.plant_variant(k)`); `record` scales every signal to the "
              "variant's force range. The same commands with `--plant-params variant.json` on each `record` "
              "reproduce a run, after `python -c \"import json; "
              "from grindfmu.build_tools.cosim.variants import plant_variant; "
              "print(json.dumps(plant_variant(0)))\" > variant.json`." + (
                  f" Records: {', '.join(f'{k} {v:g} s' for k, v in durations.items())}." if durations else ""),
              "",
              "Regret is the chosen candidate's error on the cases over the best candidate's, of the same model; "
              "\"best setting\" is the best candidate of either model on that run, \"best fixed setting\" the one "
              f"candidate best over all {n_runs} runs ({LABELS[robust['fixed']['kind']]}, "
              + ", ".join(f"{k} {v:g}" for k, v in robust["fixed"]["settings"].items() if isinstance(v, (int, float)))
              + ").", "",
              "| variant | seed | Case 1: dRNN-PI / RBF-PI / PI [bar] | Case 2: dRNN-PI / RBF-PI / PI [bar] | "
              "regret RBF-PI / dRNN-PI | dRNN-PI over RBF-PI / best setting / best fixed setting |",
              "|---|---|---|---|---|---|"]
    for i, run in enumerate(robust["runs"]):
        cells = [" / ".join(f"{run['rmse'][c][k]:.4f}" for k in ("drnn-pi", "rbf-pi", "pi"))
                 for c in ("case1", "case2")]
        d = case_error({c: run["rmse"][c]["drnn-pi"] for c in ("case1", "case2")})
        b = case_error({c: run["rmse"][c]["rbf-pi"] for c in ("case1", "case2")})
        best = min(run["oracle_bar"]["rbf-pi"], run["oracle_bar"]["drnn-pi"])
        lines.append(f"| {run['variant']} | {run['seed']} | {cells[0]} | {cells[1]} | {run['regret']['rbf-pi']:.3f} / "
                     f"{run['regret']['drnn-pi']:.3f} | {d / b:.3f} / {d / best:.3f} / "
                     f"{d / robust['fixed']['case_error_bar'][i]:.3f} |")
    lines += ["", "| dRNN-PI RMSE below | mean | worst run | largest ratio |", "|---|---|---|---|"]
    for case in ("case1", "case2"):
        for base in ("rbf-pi", "pi"):
            x = s[case][f"vs_{base}"]
            lines.append(f"| {LABELS[base]}, {CASES[case][1]} | {x['mean_pct']:.1f} % | {x['worst_pct']:.1f} % | "
                         f"{x['worst_ratio']:.3f} |")
    kept = sum(run["correction_kept"] for run in robust["runs"])
    lines += ["", f"Largest regret: RBF-PI {s['regret']['rbf-pi']:.3f}, dRNN-PI {s['regret']['drnn-pi']:.3f}; the "
              f"dRNN-PI at most {s['drnn_vs_rbf']:.3f} times the RBF-PI's error, {s['drnn_vs_best_setting']:.3f} times "
              f"the best setting's and {s['drnn_vs_fixed']:.3f} times the best fixed setting's. The correction was "
              f"kept in {kept} of {n_runs} runs. Acceptance (issue 23): "
              + "; ".join(f"{name.replace('_', ' ')}: {'yes' if ok else 'NO'}" for name, ok in robust["checks"].items())
              + "."]
    lines += ["", "### Slow motion: how rate-dependent the bench's loops are", "",
              f"The bench driven by a {LOOP_MID_BAR:g} ± {LOOP_AMPLITUDE_BAR:g} bar voltage sine; the loop's width at "
              f"{LOOP_MID_BAR:g} bar (in force) and at the middle force (in pressure):", "",
              "| frequency [Hz] | " + " | ".join(f"{row['frequency_hz']:g}" for row in widths["rows"]) + " |",
              "|---|" + "---|" * len(widths["rows"]),
              "| width [N] | " + " | ".join(f"{row['force_width_N']:.1f}" for row in widths["rows"]) + " |",
              "| width [bar] | " + " | ".join(f"{row['pressure_width_bar']:.3f}" for row in widths["rows"]) + " |", "",
              f"Over {SLOW_BAND[0]:g}–{SLOW_BAND[1]:g} Hz, Case 2's band, the pressure width grows as a "
              f"first-order lag of {widths['lag_s'] * 1e3:.1f} ms would make it grow: the line between valve and "
              f"chamber (8 ms filling, 12 ms exhausting). At {SLOW_BAND[1]:g} Hz such a lag differs from an "
              f"instantaneous function of the rate by (ωτ)² = {100 * widths['memory_share']:.2f} % of its effect, so "
              "in slow motion this plant's rate dependence is what the RBF-PI's rate functions already hold, and a "
              "memory of the rate has little to add there. The paper gives its loops as figures only (its Fig. 3, "
              "0–5 Hz, and Figs. 6–7), no widths; what its Table 1 shows is a rate memory that persists in slow "
              "motion on its cylinder: on Case 2 its RBF-PI leaves "
              f"{100 * paper['rmse']['case2']['rbf-pi'] / paper['rmse']['case2']['pi']:.0f} % of the PI's error and "
              f"its dRNN-PI {100 * paper['rmse']['case2']['drnn-pi'] / paper['rmse']['case2']['pi']:.0f} %; ours "
              f"leave {100 * r['case2']['rbf-pi'] / r['case2']['pi']:.1f} % and "
              f"{100 * r['case2']['drnn-pi'] / r['case2']['pi']:.1f} %.", "",
              "What each kind of hidden unit adds on the design cylinder (the chosen dRNN-PI refitted with one "
              "kind only; RMSE [bar], Case 1 / Case 2): " + ", ".join(
                  f"{name} {v['case1']:.4f} / {v['case2']:.4f}" for name, v in fig["hidden_ablation"].items())
              + ". The rate units carry the memory the line's lag has where it is not instantaneous, in fast "
              "motion; the level units let the operators' weights follow the force level, as the seal's Coulomb "
              "friction grows with the chamber pressure.", "",
              "Fit times [s], search included: " + ", ".join(f"{LABELS[k]} {t1['fit_time_s'][k]:.2f}" for k in KINDS)
              + f" (training record of {t1['train_samples']} samples). `grindfmu bench --fits` measures them against "
              "the number of samples.", "",
              "![bench loops](fig3_bench_loops.png)", "", "![case 1](fig6_case1.png)", "",
              "![case 2](fig7_case2.png)", ""]
    return "\n".join(lines)


def update_summary(out_dir: str | Path, summary: str | Path | None = None, *, progress: bool = True) -> Path:
    """Run Experiment 1 alone: its figures into ``out_dir``, its section as ``experiment1.md``, its figures
    into the ``experiment1`` key of ``summary`` (a ``summary.json``; ``out_dir/experiment1.json`` if None)."""
    import json

    from grindfmu.build_tools.files import write_text
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures: dict = {}
    write_text(out_dir / "experiment1.md", identification_section(out_dir, progress=progress, figures=figures))
    path = Path(summary) if summary else out_dir / "experiment1.json"
    data = json.loads(path.read_text(encoding="utf-8")) if summary else {}
    data[EXPERIMENT1] = figures
    return write_text(path, json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Experiment 1 alone (Table 1, its robustness, the loop widths)")
    parser.add_argument("--out", default="out/experiment1", help="folder for experiment1.md and the figures")
    parser.add_argument("--summary", help="a summary.json whose experiment1 key to rewrite in place "
                        "(build_tools/data/experiments_summary.json); default: OUT/experiment1.json")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    cli = parser.parse_args()
    print(f"wrote {update_summary(cli.out, cli.summary, progress=not cli.quiet)}")
