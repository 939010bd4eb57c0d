"""The identification part of ``grindfmu experiments``: Table 1 and the hysteresis-loop figures.

Table 1 is measured: three models are fitted on the seeded training record only,
then scored on the paper's two cases, which the fits never saw. The figures
follow the paper's:
- Fig. 3: the rate-dependent loops of the bench;
- Figs. 6 and 7: each model against the measured pressure on Case 1 and Case 2.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fmu_src.hysteresis import load_model  # noqa: E402
from fmu_src.plant import LOAD_CELL, PlantParams, PneumaticPlantModel  # noqa: E402

from .identify import KINDS, SKIP, evaluate, fit_model, table1  # noqa: E402
from .plots import _save  # noqa: E402
from .recording import record  # noqa: E402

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
    fig, ax = plt.subplots(figsize=(6, 5))
    for f, (p, force) in bench_loops().items():
        ax.plot(force, p, lw=1.2, label=f"{f:g} Hz")
    ax.set_xlabel("cylinder force [N]")
    ax.set_ylabel("valve pressure [bar]")
    ax.set_title("Bench hysteresis loops widen with frequency (cf. the paper's Fig. 3)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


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
        Time left out of the error panels and the RMSEs in the legends, as :func:`~build_tools.identify.rmse` [s].
    """
    time, force, pressure = (np.asarray(x, dtype=float) for x in (time, force, pressure))
    scored = time >= time[0] + skip
    fig, ((ax1, ax3), (ax2, ax4)) = plt.subplots(2, 2, figsize=(13, 8),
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
    return _save(fig, path)


def identification_section(out_dir: str | Path, *, seed: int = 0, progress: bool = True) -> str:
    """Fit, score and plot; returns the Markdown section (the figures go to ``out_dir``)."""
    out_dir = Path(out_dir)
    result = table1(seed=seed, progress=progress)
    models = {kind: load_model(d) for kind, d in result["models"].items()}
    _fig3(out_dir / "fig3_bench_loops.png")
    figures = {"case1": "fig6_case1.png", "case2": "fig7_case2.png"}
    peak_rate, recorded = {}, {}
    for case, (signal, title) in CASES.items():
        rec = record(signal, seed=seed)
        force, pressure = np.array(rec["cylinder_force"]), np.array(rec["pressure"])
        peak_rate[case] = float(np.max(np.abs(np.diff(force))) / (rec["time"][1] - rec["time"][0]))
        recorded[case] = (force, pressure)
        _fig_case(out_dir / figures[case], f"{title} (cf. the paper's Fig. {6 if case == 'case1' else 7})",
                  np.array(rec["time"]), force, pressure, {k: evaluate(m, force) for k, m in models.items()})
    r, paper = result["rmse"], result["paper"]
    lines = [
        "## Experiment 1: hysteresis identification (the paper's Table 1)", "",
        f"Commands: `grindfmu record --signal train --seed {seed} --out train.csv`, then "
        "`grindfmu identify train.csv --model {pi,rbf-pi,drnn-pi} --validate chirp.csv multisine.csv`. "
        "The models map the cylinder force to the valve pressure on the load-cell bench. "
        "They are fitted on the seeded training record only. Case 1 and Case 2 are held out. Every "
        f"model starts at rest at its file's first input, and the RMSE leaves out the first {SKIP:g} s.", "",
        "| RMSE [bar] | " + " | ".join(LABELS[k] for k in KINDS) + " | paper: " + " / ".join(
            LABELS[k] for k in KINDS) + " |",
        "|---|---|---|---|---|",
    ]
    for case, name in (("train", "training"), ("case1", "Case 1 (chirp)"), ("case2", "Case 2 (multisine)")):
        ours = " | ".join(f"{r[case][k]:.4f}" for k in KINDS)
        theirs = " / ".join(f"{paper['rmse'][case][k]:.4f}" for k in KINDS) if case in paper["rmse"] else "–"
        lines.append(f"| {name} | {ours} | {theirs} |")
    lines += ["", "| dRNN-PI below | ours | paper | goal | met |", "|---|---|---|---|---|"]
    goals = {"case1": {"pi": 57.0, "rbf-pi": 13.0}, "case2": {"pi": 73.0, "rbf-pi": 58.0}}
    shortfalls = []
    for case in ("case1", "case2"):
        for base, least in goals[case].items():
            ours = result["reduction_pct"][case][f"vs_{base}"]
            theirs = paper["reduction_pct"][case][f"vs_{base}"]
            met = ours >= least
            lines.append(f"| {LABELS[base]}, {CASES[case][1]} | {ours:.1f} % | {theirs:.1f} % | ≥ {least:g} % | "
                         f"{'yes' if met else 'no'} |")
            if not met:
                shortfalls.append(f"on {CASES[case][1]}, {ours:.1f} % against {LABELS[base]} is "
                                  f"{least - ours:.1f} points short of {least:g} %")
    order = {case: r[case]["drnn-pi"] < r[case]["rbf-pi"] < r[case]["pi"] for case in ("case1", "case2")}
    lines += ["", "Ordering RMSE(dRNN-PI) < RMSE(RBF-PI) < RMSE(PI): " + ", ".join(
        f"{CASES[c][1]} {'holds' if ok else 'does not hold'}" for c, ok in order.items()) + "."]
    if shortfalls:
        lines += ["", "Short of the goals: " + "; ".join(shortfalls) + "."]
        for case in ("case1", "case2"):
            if result["reduction_pct"][case]["vs_rbf-pi"] >= goals[case]["rbf-pi"]:
                continue
            force, pressure = recorded[case]
            own = {k: fit_model(k, force, pressure, **({"seed": seed, "progress": False} if k == "drnn-pi" else {}))
                   .train_rmse for k in ("rbf-pi", "drnn-pi")}
            lines.append(f"As a diagnostic, not a score, both models were fitted on {CASES[case][1]} itself. The "
                         f"dRNN-PI then reaches {own['drnn-pi']:.4f} bar and the RBF-PI {own['rbf-pi']:.4f} bar, "
                         f"{(1 - own['drnn-pi'] / own['rbf-pi']) * 100:.0f} % apart. A held-out reduction of "
                         f"{goals[case]['rbf-pi']:g} % would need the RBF-PI to generalise far worse than the dRNN-PI.")
        floors = {case: min(r[case].values()) for case in ("case1", "case2")}
        lines.append(f"The best held-out RMSEs are {floors['case1']:.4f} bar (Case 1) and "
                     f"{floors['case2']:.4f} bar (Case 2). Case 2 is slow: its force changes at most "
                     f"{peak_rate['case2']:.0f} N/s, against {peak_rate['case1']:.0f} N/s in Case 1. So its "
                     "pressure is nearly the static line plus small friction and line-lag terms. There a "
                     "rate-dependent model has little left to win over the RBF-PI, which already "
                     "captures the slow rate terms.")
    lines += ["", "Fit times [s]: " + ", ".join(f"{LABELS[k]} {result['fit_time'][k]:.2f}" for k in KINDS)
              + f" (training record of {len(record('train', seed=seed)['time'])} samples). `grindfmu bench "
              "--fits` measures them against the number of samples.", "",
              "![bench loops](fig3_bench_loops.png)", "", "![case 1](fig6_case1.png)", "",
              "![case 2](fig7_case2.png)", ""]
    return "\n".join(lines)
