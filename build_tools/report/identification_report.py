"""The identification part of ``grindfmu experiments``: Table 1, its robustness over cylinders, the figures.

Table 1 is measured: three models are fitted, each with its own search, on the
seeded training record only, then scored on the paper's two cases, which the
fits never saw. The robustness table repeats that on generated cylinders
(:func:`robustness`). The figures follow the paper's:
- Fig. 3: the rate-dependent loops of the bench;
- Figs. 6 and 7: each model against the measured pressure on Case 1 and Case 2
  (:func:`plot_fit`, also what ``grindfmu identify --plot`` draws).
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
from grindfmu.build_tools.report.plots import save_png, subplots
from grindfmu.fmu_src.controller.hysteresis import load_model
from grindfmu.fmu_src.plant.model import LOAD_CELL, PlantParams, PneumaticPlantModel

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


#: the generated cylinders and training seeds of the robustness table (build_tools.experiments.plant_variants)
VARIANTS, SEEDS = tuple(range(5)), tuple(range(3))
#: issue 12's acceptance, per run: dRNN-PI at most this many times the RBF-PI's and the PI's RMSE
WORST_VS_RBF, WORST_VS_PI = 1.02, 0.5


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
            f"grindfmu identify train.csv --model drnn-pi --seed {seed} --out drnn-pi.json {check} "
            f"--plot {plot_dir}"]


def robustness(variants=VARIANTS, seeds=SEEDS, *, durations: dict | None = None,
               progress: bool = True) -> dict:
    """Table 1 on generated cylinders: every variant with every training seed, held-out cases never fitted.

    Each variant (:func:`build_tools.experiments.plant_variants.plant_variant`) records its
    chirp and multisine once, scaled to its force range; each seed records a
    training excitation and runs :func:`~build_tools.identification.table1.table1` on it.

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
        ``runs``: one ``{"variant", "seed", "rmse": {case: {kind: bar}}, "correction_kept"}`` per run;
        ``summary``: ``{case: {"vs_rbf-pi" | "vs_pi": {"mean_pct", "worst_pct", "worst_ratio"}}}``,
        the reductions of the dRNN-PI's RMSE (worst: the least) and its largest RMSE ratio;
        ``checks``: the acceptance of issue 12, ``{name: bool}``.
    """

    durations = dict(durations or {})
    runs = []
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
                     "correction_kept": r["info"]["drnn-pi"]["correction_kept"]})
    summary: dict = {}
    checks: dict = {}
    for case in ("case1", "case2"):
        summary[case] = {}
        for base in ("rbf-pi", "pi"):
            ratios = np.array([run["rmse"][case]["drnn-pi"] / run["rmse"][case][base] for run in runs])
            summary[case][f"vs_{base}"] = {"mean_pct": float(100.0 * (1.0 - ratios.mean())),
                                           "worst_pct": float(100.0 * (1.0 - ratios.max())),
                                           "worst_ratio": float(ratios.max()), "mean_ratio": float(ratios.mean())}
        s = summary[case]
        checks[f"{case}_drnn_within_{WORST_VS_RBF:g}x_rbf_every_run"] = s["vs_rbf-pi"]["worst_ratio"] <= WORST_VS_RBF
        checks[f"{case}_drnn_below_rbf_on_average"] = s["vs_rbf-pi"]["mean_ratio"] < 1.0
        checks[f"{case}_drnn_within_{WORST_VS_PI:g}x_pi_every_run"] = s["vs_pi"]["worst_ratio"] <= WORST_VS_PI
        checks[f"{case}_rbf_below_pi_every_run"] = all(run["rmse"][case]["rbf-pi"] <= run["rmse"][case]["pi"]
                                                       for run in runs)
    return {"runs": runs, "summary": summary, "checks": checks}


def experiment1_figures(result: dict, robust: dict, train_samples: int) -> dict:
    """The figures of Experiment 1 as ``summary.json`` holds them (key ``experiment1``; the README's come from it).

    Parameters
    ----------
    result : dict
        :func:`~build_tools.identification.table1.table1` on the design cylinder.
    robust : dict
        :func:`robustness`.
    train_samples : int
        Samples of the training record (the fit times are for that many).

    Returns
    -------
    dict
        ``table1``: ``rmse`` [bar], ``reduction_pct``, ``paper`` (same layout, the paper's), ``settings``
        (the chosen ones), ``fit_time_s`` and ``train_samples``; ``robustness``: ``runs``, ``summary``
        and ``checks`` of :func:`robustness`.
    """
    def plain(x):
        if isinstance(x, dict):
            return {str(k): plain(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, (bool, np.bool_)):
            return bool(x)
        if isinstance(x, (int, np.integer)):
            return int(x)
        if isinstance(x, (float, np.floating)):
            return float(x)
        return x
    return plain({"table1": {"rmse": result["rmse"], "reduction_pct": result["reduction_pct"],
                             "paper": result["paper"], "settings": result["settings"],
                             "fit_time_s": result["fit_time"], "train_samples": train_samples},
                  "robustness": robust})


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
    train_samples = round(durations.get("train", DURATIONS["train"]) * 1000) + 1
    if figures is not None:
        figures.update(experiment1_figures(result, robust, train_samples))
    r, paper = result["rmse"], result["paper"]
    drnn = result["settings"]["drnn-pi"]
    lines = [
        "## Experiment 1: hysteresis identification (the paper's Table 1)", "",
        "The models map the cylinder force to the valve pressure on the load-cell bench. These commands "
        "record the design cylinder's bench and identify the three models; they run as written in an empty "
        "folder:", "", "```bash", *experiment1_commands(seed), "```", "",
        "Each `identify` chooses the model's settings itself: it fits every candidate of a fixed grid "
        "(thresholds, centres and rate scaling, ridge; for the dRNN-PI, the hidden units and their ridge) on "
        "the first 75 % of the training record, scores it on the last 25 % (held out in time, scored as a file "
        "of its own, every speed band alike), and refits the best on the whole record. The dRNN-PI is the "
        "chosen RBF-PI plus a recurrent correction fitted to its residual, kept only if it lowers the held-out "
        "score. Case 1 and Case 2 are never fitted on. Every model starts at rest at its file's first input, "
        f"and the RMSE leaves out the first {SKIP:g} s.", "",
        "| RMSE [bar] | " + " | ".join(LABELS[k] for k in KINDS) + " | paper: " + " / ".join(
            LABELS[k] for k in KINDS) + " |",
        "|---|---|---|---|---|",
    ]
    for case, name in (("train", "training"), ("case1", "Case 1 (chirp)"), ("case2", "Case 2 (multisine)")):
        ours = " | ".join(f"{r[case][k]:.4f}" for k in KINDS)
        theirs = " / ".join(f"{paper['rmse'][case][k]:.4f}" for k in KINDS) if case in paper["rmse"] else "–"
        lines.append(f"| {name} | {ours} | {theirs} |")
    lines += ["", "| dRNN-PI below | ours | paper | goal | met |", "|---|---|---|---|---|"]
    for case in ("case1", "case2"):
        for base, least in GOALS[case].items():
            ours = result["reduction_pct"][case][f"vs_{base}"]
            theirs = paper["reduction_pct"][case][f"vs_{base}"]
            lines.append(f"| {LABELS[base]}, {CASES[case][1]} | {ours:.1f} % | {theirs:.1f} % | ≥ {least:g} % | "
                         f"{'yes' if ours >= least else 'no'} |")
    order = {case: r[case]["drnn-pi"] <= r[case]["rbf-pi"] <= r[case]["pi"] for case in ("case1", "case2")}
    lines += ["", "Ordering RMSE(dRNN-PI) ≤ RMSE(RBF-PI) ≤ RMSE(PI): " + ", ".join(
        f"{CASES[c][1]} {'holds' if ok else 'does not hold'}" for c, ok in order.items()) + ". Chosen dRNN-PI: "
        + ", ".join(f"{k} {v:g}" for k, v in drnn.items() if isinstance(v, (int, float))) + "."]
    lines += ["", f"### Cylinders the fitter was never tuned for: {len(set(run['variant'] for run in robust['runs']))} "
              f"generated variants × {len(set(run['seed'] for run in robust['runs']))} training seeds", "",
              "Each variant scales bore, preload, valve natural frequency and gain, line time constants, seal "
              "friction and tool mass of the design cylinder by seeded factors in [0.7, 1.3] "
              "(`build_tools.experiments.plant_variants.plant_variant(k)`); `record` scales every signal to the "
              "variant's "
              "force range. The same commands with `--plant-params variant.json` on each `record` reproduce a "
              "run, after `python -c \"import json; "
              "from grindfmu.build_tools.cosim.variants import plant_variant; "
              "print(json.dumps(plant_variant(0)))\" > variant.json`." + (
                  f" Records: {', '.join(f'{k} {v:g} s' for k, v in durations.items())}." if durations else ""), "",
              "| dRNN-PI RMSE below | mean | worst run | largest ratio |", "|---|---|---|---|"]
    for case in ("case1", "case2"):
        for base in ("rbf-pi", "pi"):
            s = robust["summary"][case][f"vs_{base}"]
            lines.append(f"| {LABELS[base]}, {CASES[case][1]} | {s['mean_pct']:.1f} % | {s['worst_pct']:.1f} % | "
                         f"{s['worst_ratio']:.3f} |")
    kept = sum(run["correction_kept"] for run in robust["runs"])
    lines += ["", f"The correction was kept in {kept} of {len(robust['runs'])} runs. Acceptance (issue 12): "
              + "; ".join(f"{name.replace('_', ' ')}: {'yes' if ok else 'NO'}" for name, ok in robust["checks"].items())
              + ".", "",
              "| variant | seed | Case 1: dRNN-PI / RBF-PI / PI [bar] | Case 2: dRNN-PI / RBF-PI / PI [bar] |",
              "|---|---|---|---|"]
    for run in robust["runs"]:
        cells = [" / ".join(f"{run['rmse'][c][k]:.4f}" for k in ("drnn-pi", "rbf-pi", "pi"))
                 for c in ("case1", "case2")]
        lines.append(f"| {run['variant']} | {run['seed']} | {cells[0]} | {cells[1]} |")
    rbf2 = robust["summary"]["case2"]["vs_rbf-pi"]["mean_pct"]
    lines += ["", "**Why the multisine stays at the RBF-PI's level.** Case 2 moves slowly (at most about 200 N/s, "
              "the slowest two thirds of the training record's speeds). There the pressure is the RBF-PI's "
              "quasi-static loops, and the recurrent correction is held at zero, by design: fitted on slow motion "
              "too (the input level and rate both driving the dRNN, as the previous default did), it lowered this "
              "case on the design cylinder but made it up to 1.74 times the RBF-PI's in development runs on other "
              "generated cylinders (variants 100-104). So "
              f"the dRNN-PI gains {rbf2:.1f} % there on average (largest ratio "
              f"{robust['summary']['case2']['vs_rbf-pi']['worst_ratio']:.3f}), far from the paper's 58 %.", "",
              "Fit times [s], search included: " + ", ".join(f"{LABELS[k]} {result['fit_time'][k]:.2f}" for k in KINDS)
              + f" (training record of {train_samples} samples). "
              "`grindfmu bench "
              "--fits` measures them against the number of samples.", "",
              "![bench loops](fig3_bench_loops.png)", "", "![case 1](fig6_case1.png)", "",
              "![case 2](fig7_case2.png)", ""]
    return "\n".join(lines)
