"""``grindfmu experiments``: the paper's Experiment 2 as a Markdown report, with the paper's claims checked.

The paper's exact configuration (the FMU's start values with ``paper_configuration = true``:
the shipped dRNN-PI planner fed the reference as it comes, open loop in force, with each
tracker) runs the cases, and the paper's claims are judged on it; the FMU's own start
values (the reference shaped, the force trim on), the static planner, the sensor noise and
a family of plant variants are further rows. Every number
in the report is computed from the runs it describes, and so is every verdict of the
claims table.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.experiments.cases import CASES, TILT_WAYPOINTS
from grindfmu.build_tools.experiments.metrics import DEFAULT_SKIP_S, RECOVERY_KEYS
from grindfmu.build_tools.experiments.run import (
    SENSOR_NOISE,
    RunResult,
    SimulationSettings,
    check_timing,
    run_case,
)
from grindfmu.build_tools.files import write_csv, write_text
from grindfmu.build_tools.report.identification_report import EXPERIMENT1, identification_section
from grindfmu.build_tools.report.lag_budget import lag_budget
from grindfmu.build_tools.report.plots import plot_tracking
from grindfmu.build_tools.report.sweep_report import studies_section
from grindfmu.fmu_src.controller.planner import PlannerParams
from grindfmu.fmu_src.controller.trackers import TRACKERS, TrackerParams
from grindfmu.fmu_src.interface import BAR
from grindfmu.fmu_src.plant.model import PlantParams
from grindfmu.fmu_src.registry import MODELS

AREA_BAR = PlantParams().area * BAR  #: the design plant's piston area: newtons per bar
PAPER_TRACKERS = ("psmc", "pid", "pd")  #: the three trackers of the paper's Fig. 8
LABELS = {"psmc": "PSMC", "pid": "PID", "pd": "PD", "classic_psmc": "classic PSMC"}
#: the properties the robustness rows move, each within +-20 % (seeded variants 0, 1, ...)
ROBUST_PROPERTIES = ("valve_omega", "tau_fill", "tau_exh", "seal_friction", "tool_mass")
ROBUST_SPREAD = 0.2

FIGURES = {"step": "fig8a_step.png", "disturbance": "fig8b_disturbance.png",
           "chirp": "fig8c_chirp.png", "multisine": "fig8d_multisine.png"}
#: time spans of the figures [s]: the step's first 0.4 s, the chirp's last 3 s (its fastest part), the
#: multisine after its start-up
WINDOWS = {"step": (0.0, 0.4), "disturbance": (0.8, 2.0), "chirp": (7.0, 10.0), "multisine": (0.5, 10.0)}
TRIM_FIGURE, NOISE_FIGURE = "fig_trim_chirp.png", "fig_noise_chirp.png"
SUMMARY = "summary.json"  #: every run's metrics, by "case/label" (the docs' findings come from it)
TILT_FIGURE = "fig_tilt.png"  #: case 5, the paper's trackers and the PSMC without its angle compensation
NO_ANGLE = {"angle_compensation": False}  #: the planner's angle compensation off: the ablation of case 5

COLUMNS = [
    ("pressure_overshoot_pct", "p overshoot [%]", ".2f"),
    ("force_overshoot_pct", "F overshoot [%]", ".2f"),
    ("rise_time_s", "rise [s]", ".3f"),
    ("settling_time_s", "settling [s]", ".3f"),
    ("voltage_kick_V", "kick [V]", ".2f"),
    ("steady_state_force_error_N", "steady F error [N]", ".2f"),
    ("max_abs_force_error_N", "max abs F error [N]", ".2f"),
    ("rms_force_error_N", "RMS F error [N]", ".2f"),
    ("rms_pressure_error_bar", "RMS p error [bar]", ".4f"),
    ("control_energy_V2s", "energy [V^2 s]", ".1f"),
    ("voltage_total_variation_V", "voltage TV [V]", ".1f"),
    ("voltage_reversals_per_s", "reversals [1/s]", ".1f"),
    ("disturbance_peak_deviation_N", "dist. peak [N]", ".1f"),
    ("pressure_recovery_time_s", "p recovery [s]", ".3f"),
    ("force_recovery_time_s", "F recovery [s]", ".3f"),
]


_MISSING = object()


def _fmt(value, fmt: str, key: str = "", step: bool = False) -> str:
    if value is _MISSING:
        return "–"
    if key == "settling_time_s" and step and isinstance(value, float) and math.isnan(value):
        return "not settled"
    if value is None:
        return "not recovered" if key in RECOVERY_KEYS else "–"
    if isinstance(value, float) and math.isnan(value):
        return "–"
    return format(value, fmt)


def metrics_table(rows: dict[tuple[str, str], RunResult]) -> str:
    """The metrics of every run as a Markdown table; a row is labelled (case, label)."""
    head = "| case | run | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
    rule = "|" + "---|" * (len(COLUMNS) + 2)
    lines = [head, rule]
    for (case, label), r in rows.items():
        lines.append(f"| {case} | {label} | "
                     + " | ".join(_fmt(r.metrics.get(k, _MISSING), f, k, r.case.is_step) for k, _, f in COLUMNS)
                     + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the paper's claims

def _three(m: dict, case: str, key: str, fmt: str) -> list[str]:
    return [_fmt(m[(case, t)].get(key), fmt, key) for t in PAPER_TRACKERS]


def _lowest(m: dict, case: str, key: str) -> str:
    return min(PAPER_TRACKERS, key=lambda t: m[(case, t)][key])


def claims(results: dict[tuple[str, str], RunResult]) -> list[dict]:
    """Each claim of the paper's Fig. 8 with the three trackers' figures and a verdict from them.

    ``results`` has every case with each of :data:`PAPER_TRACKERS`, and the step with
    sensor noise as ``("step", "<tracker> + noise")`` (the voltage's oscillation is
    judged with noisy sensors, as on the paper's bench).
    """
    m = {k: r.metrics for k, r in results.items()}
    s = {t: m[("step", t)] for t in PAPER_TRACKERS}
    noisy = {t: m[("step", f"{t} + noise")] for t in PAPER_TRACKERS}
    out = []

    def row(claim, cells, ok, why):
        out.append({"claim": claim, "cells": cells, "reproduced": bool(ok),
                    "verdict": "reproduced" if ok else f"not reproduced, because {why}"})

    os_cells = [f"p {s[t]['pressure_overshoot_pct']:.2f} %, F {s[t]['force_overshoot_pct']:.2f} %"
                for t in PAPER_TRACKERS]
    psmc_os = max(s["psmc"]["pressure_overshoot_pct"], s["psmc"]["force_overshoot_pct"])
    row("8a: the PSMC does not overshoot", os_cells, psmc_os <= 0.5,
        f"its overshoot is {psmc_os:.2f} % (> 0.5 %)")
    rises = {t: s[t]["rise_time_s"] for t in PAPER_TRACKERS}
    rise_cells = [f"rise {rises[t] * 1e3:.0f} ms, p overshoot {s[t]['pressure_overshoot_pct']:.1f} %"
                  for t in PAPER_TRACKERS]
    fastest = min(rises, key=rises.get)
    row("8a: the PID responds fastest, but it overshoots", rise_cells,
        fastest == "pid" and s["pid"]["pressure_overshoot_pct"] >= 5.0,
        f"the fastest is the {LABELS[fastest]}" if fastest != "pid"
        else f"the PID overshoots by {s['pid']['pressure_overshoot_pct']:.2f} % only")
    pd_os = max(s["pd"]["pressure_overshoot_pct"], s["pd"]["force_overshoot_pct"])
    row("8a: the PD does not overshoot", os_cells, pd_os <= 0.5, f"its overshoot is {pd_os:.2f} %")
    row("8a: the PSMC responds slightly faster than the PD", [f"rise {rises[t] * 1e3:.0f} ms" for t in PAPER_TRACKERS],
        rises["psmc"] < rises["pd"], f"its rise time is {rises['psmc'] * 1e3:.0f} ms against the PD's "
        f"{rises['pd'] * 1e3:.0f} ms")
    tv = {t: noisy[t]["voltage_total_variation_V"] / (noisy[t]["sim_time_s"] - DEFAULT_SKIP_S) for t in PAPER_TRACKERS}
    energy = {t: noisy[t]["control_energy_V2s"] for t in PAPER_TRACKERS}
    much_more = energy["pd"] >= 1.5 * max(energy["psmc"], energy["pid"])
    oscillates = tv["pd"] >= 2.0 * max(tv["psmc"], tv["pid"])
    row("8a: the PD's voltage oscillates rapidly, so it uses much more control energy than the PSMC and the PID "
        "(step, with sensor noise)", [f"voltage TV {tv[t]:.0f} V/s, {energy[t]:.1f} V²s" for t in PAPER_TRACKERS],
        oscillates and much_more,
        ("its voltage does not oscillate more than the others'" if not oscillates else
         f"its voltage does oscillate ({tv['pd'] / tv['psmc']:.1f}x the PSMC's total variation), but")
        + f" it uses {energy['pd'] / energy['psmc']:.2f}x the PSMC's energy: ∫u²dt is mostly the holding "
        "voltage's, which every tracker needs")
    rec = {t: m[("disturbance", t)]["pressure_recovery_time_s"] for t in PAPER_TRACKERS}
    rec_cells = [_fmt(rec[t], ".3f", "pressure_recovery_time_s") + (" s" if rec[t] is not None else "")
                 for t in PAPER_TRACKERS]
    fast = {t: rec[t] is not None and rec[t] <= 0.3 for t in PAPER_TRACKERS}
    row("8b: the PSMC and the PID suppress the disturbances fast; the PD diverges (pressure recovery)", rec_cells,
        fast["psmc"] and fast["pid"] and not fast["pd"],
        "; ".join(f"the {LABELS[t]} " + ("recovers" if fast[t] else "does not recover") + " within 0.3 s"
                  for t in PAPER_TRACKERS if fast[t] != (t != "pd")))
    for case, fig in (("chirp", "8c"), ("multisine", "8d")):
        psmc_max = m[(case, "psmc")]["max_abs_force_error_N"]
        share = m[(case, "psmc")]["rms_pressure_error_bar"] * AREA_BAR
        row(f"{fig}: the PSMC's force error stays within ±5 N", _three(m, case, "max_abs_force_error_N", ".2f"),
            psmc_max <= 5.0, f"its max abs error is {psmc_max:.2f} N; pressure tracking accounts for only "
            f"RMS(p − p_ref)·A = {share:.2f} N of it, the rest is the open-loop plan's (friction, and the lag of "
            "the inverse identified on the load cell)")
        best_max, best_rms = _lowest(m, case, "max_abs_force_error_N"), _lowest(m, case, "rms_force_error_N")
        row(f"{fig}: the PSMC's force error is below the PID's and the PD's",
            [f"max {a}, RMS {b} N" for a, b in zip(_three(m, case, "max_abs_force_error_N", ".2f"),
                                                 _three(m, case, "rms_force_error_N", ".2f"))],
            best_max == best_rms == "psmc",
            f"the lowest max abs error is the {LABELS[best_max]}'s and the lowest RMS the {LABELS[best_rms]}'s")
        best_p = _lowest(m, case, "rms_pressure_error_bar")
        row(f"{fig}: the PSMC tracks the pressure best", _three(m, case, "rms_pressure_error_bar", ".4f"),
            best_p == "psmc", f"the {LABELS[best_p]}'s RMS pressure error is lower")
        e = {t: m[(case, t)]["control_energy_V2s"] for t in PAPER_TRACKERS}
        row(f"{fig}: the PSMC uses much less control energy than the PD", [f"{e[t]:.1f} V²s" for t in PAPER_TRACKERS],
            e["psmc"] <= e["pd"] / 1.5, f"the PSMC uses {e['psmc'] / e['pd']:.2f}x the PD's energy (the holding "
            "voltage dominates it)")
    return out


def claims_table(rows: list[dict]) -> str:
    lines = ["| claim (paper's Fig.) | PSMC | PID | PD | verdict |", "|---|---|---|---|---|"]
    lines += [f"| {r['claim']} | " + " | ".join(r["cells"]) + f" | {r['verdict']} |" for r in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the report

#: the force trim's parameters the report states, at their FMU start values
TRIM_PARAMETERS = ("force_trim_kp", "force_trim_gain", "force_trim_band", "force_trim_deadband")


def experiment_jobs(plants: list[dict]) -> list[tuple[tuple[str, str], dict]]:
    """The runs of :func:`run_experiments`: ``((case, label), run_case keyword arguments)`` each.

    A label without ``+ trim`` is the paper's configuration (:data:`~build_tools.experiments.run.PAPER`:
    the reference not shaped, the force trim off); ``+ trim`` is the FMU's start values (shaped, the trim on).
    """
    paper = {"paper": True}
    jobs = [((c, t), dict(case=c, tracker=t, **paper)) for c in CASES for t in TRACKERS]
    jobs += [(("step", f"{t} + noise"), dict(case="step", tracker=t, plant_values=SENSOR_NOISE, **paper))
             for t in PAPER_TRACKERS]
    jobs += [((c, "psmc static"), dict(case=c, tracker="psmc", planner="static", **paper)) for c in CASES]
    jobs += [((c, "psmc + trim"), dict(case=c, tracker="psmc")) for c in CASES]
    jobs.append((("tilt", "psmc no angle"), dict(case="tilt", tracker="psmc", controller_values=NO_ANGLE, **paper)))
    jobs += [((c, f"psmc{' + trim' if trim else ''} + noise"),
              dict(case=c, tracker="psmc", plant_values=SENSOR_NOISE, **({} if trim else paper)))
             for c in ("chirp", "multisine") for trim in (False, True)]
    jobs += [((c, f"variant {k}{' + trim' if trim else ''}"), dict(case=c, tracker="psmc", plant_values=plant,
                                                                    **({} if trim else paper)))
             for k, plant in enumerate(plants) for c, trim in (("step", False), ("chirp", False),
                                                               ("multisine", False), ("chirp", True))]
    return jobs


def run_experiments(out_dir: str | Path, *, settings: SimulationSettings | None = None,
                    progress: bool = True, identification: bool = True, variants: int = 8) -> Path:
    """Run the cases with every tracker and the further rows; write CSVs, figures and report.md.

    Runs, in the paper's configuration unless said: 5 cases x 4 trackers with the dRNN-PI
    planner; the PSMC with the static planner, and at the FMU's start values (the force trim
    on), on every case, and on case 5 without its angle compensation; cases 3-4 with sensor
    noise, trim off and on; ``variants`` seeded plant variants (step, cases 3-4, and the
    chirp with the trim). With ``identification`` the report also gets Experiment 1:
    Table 1 and the hysteresis-loop figures (:mod:`build_tools.report.identification_report`).

    Returns
    -------
    Path
        ``out_dir/report.md``.
    """
    settings = settings or SimulationSettings()
    check_timing(settings.step, min(c.stop_time for c in CASES.values()), TrackerParams.T)  # before any run
    out_dir = Path(out_dir)
    plants = [plant_variant(k, spread=ROBUST_SPREAD, properties=ROBUST_PROPERTIES) for k in range(variants)]
    jobs = experiment_jobs(plants)
    runs: dict[tuple[str, str], RunResult] = {}
    with settings.open() as engine:  # one engine for every run: the FMUs instantiated once, reset between runs
        for key, kwargs in tqdm(jobs, desc="experiments", unit="run", disable=not progress):
            kwargs = dict(kwargs)
            runs[key] = r = run_case(kwargs.pop("case"), kwargs.pop("tracker"), settings, engine=engine, **kwargs)
            write_csv(out_dir / f"{key[0]}_{key[1].replace(' + ', '_').replace(' ', '_')}.csv", r.series)
    metrics = summary(runs)
    write_text(out_dir / SUMMARY, json.dumps(metrics, indent=1, sort_keys=True, allow_nan=False) + "\n")
    main = {k: runs[k] for k in ((c, t) for c in CASES for t in TRACKERS)}
    paper = {**main, **{("step", f"{t} + noise"): runs[("step", f"{t} + noise")] for t in PAPER_TRACKERS}}
    for case, figure in FIGURES.items():
        plot_tracking({LABELS[t]: runs[(case, t)].series for t in PAPER_TRACKERS}, out_dir / figure,
                      f"{CASES[case].title}, the paper's configuration (cf. its Fig. 8)", window=WINDOWS[case])
    plot_tracking({**{LABELS[t]: runs[("tilt", t)].series for t in PAPER_TRACKERS},
                   "PSMC, no angle": runs[("tilt", "psmc no angle")].series}, out_dir / TILT_FIGURE,
                  CASES["tilt"].title, window=(0.4, CASES["tilt"].stop_time), show_angle=True)
    plot_tracking({"PSMC, trim off": runs[("chirp", "psmc")].series,
                   "PSMC, trim on": runs[("chirp", "psmc + trim")].series}, out_dir / TRIM_FIGURE,
                  "Case 3, the force trim off and on (last 3 s)", window=(7.0, 10.0))
    plot_tracking({"trim off, noise": runs[("chirp", "psmc + noise")].series,
                   "trim on, noise": runs[("chirp", "psmc + trim + noise")].series}, out_dir / NOISE_FIGURE,
                  "Case 3 with sensor noise, the force trim off and on (last 3 s)", window=(7.0, 10.0))
    starts = MODELS["controller"].start_values()
    trim_text = ", ".join(f"`{k} = {starts[k]:g}`" for k in TRIM_PARAMETERS)
    lines = [
        "# Experiment 2: force and pressure tracking", "",
        f"Generated by `grindfmu experiments --out {out_dir}` ({settings.engine} engine, "
        f"{settings.step * 1e3:g} ms step). Unless a row says otherwise, every run uses the paper's configuration: "
        "the FMU's start values (the shipped dRNN-PI planner) with `paper_configuration = true` (the reference "
        "planned as it comes, not shaped, open loop in force), noise-free sensors and the design plant; the rows "
        "marked *trim on* are the FMU's start values as they are (the reference shaped, the force trim on). The metric "
        "definitions are in `build_tools/experiments/metrics.py`, the tuning rules of the trackers in "
        "`build_tools/experiments/tuning.py` (`grindfmu tune`). Every run's series is a CSV next to this file.", "",
        "## The paper's claims (Fig. 8)", "", claims_table(claims(paper)), "",
        "## Metrics", "",
        "Each tracker in the paper's configuration (`paper_configuration = true`); `classic PSMC` is the PSMC "
        "without feedforward, with "
        "the design's first gains (not in the paper's figures).", "",
        metrics_table({(c, LABELS[t]): r for (c, t), r in main.items()}), "",
        "## Figures (the paper's Fig. 8 a–d)", "",
        "The step's first 0.4 s, the disturbances, the chirp's last 3 s (its fastest part) and the "
        "multisine after its start-up (0.5 s); the second panel is the force error.", "",
        *[f"![{c}]({f})" for c, f in FIGURES.items()], "",
        "## Ablation: the static planner", "",
        "The PSMC with the static line p = (F + F_0)/A instead of the dRNN-PI inverse (the same guide "
        "friction and lead).", "",
        metrics_table({(c, f"PSMC, {p}"): runs[(c, k)] for c in CASES
                       for p, k in (("dRNN-PI", "psmc"), ("static", "psmc static"))}), "",
        tilt_section(runs), "",
        f"## The force trim ({trim_text}) and sensor noise", "",
        "The trim is on at the FMU's start values (`grindfmu run --paper`, `paper_configuration = true`, turns "
        "it off with the shaper: the paper's configuration): a PI on the error between the shaped reference and "
        "the measured contact force, low-passed, with smooth windup protection and a dead band "
        "(`fmu_src/controller/planner.py`); "
        "its gains are the tuning rule's (`build_tools/experiments/tuning.py`): a stronger proportional part "
        "lowers the chirp's error "
        "further, at the price of a voltage that varies more (`grindfmu tune --out` lists every candidate). "
        "The trim integrates only what the plan leaves: not the lag of the force behind the shaped reference "
        "while that still moves toward a new reference, and not errors below the dead band, where the seal's "
        "stiction would make it hunt; so the step's pressure and force approach their final values without "
        "overshoot. Sensor noise (`grindfmu run --sensor-noise`): Gaussian, seeded, σ = 0.3 N on "
        "the force and 0.005 bar on the pressure; the errors are those of the noisy measurements, and the "
        "voltage's total variation is then mostly the trackers' response to the pressure noise (their "
        "derivative gains).", "",
        metrics_table({**{(c, "PSMC, trim on"): runs[(c, "psmc + trim")] for c in CASES},
                       **{("step", f"{LABELS[t]}, noise"): runs[("step", f"{t} + noise")] for t in PAPER_TRACKERS},
                       **{(c, label): runs[(c, k)] for c in ("chirp", "multisine")
                          for label, k in (("PSMC, noise", "psmc + noise"),
                                           ("PSMC, trim on, noise", "psmc + trim + noise"))}}), "",
        trim_summary(runs), "",
        f"![trim]({TRIM_FIGURE})", "", f"![noise]({NOISE_FIGURE})", "",
    ]
    if variants:
        lines += [robustness_section(runs, plants), ""]
    lines.append(lag_section(runs))
    lines.append(studies_section(out_dir, engine=settings.engine, fmu_dir=settings.fmu_dir, progress=progress))
    if identification:
        figures: dict = {}
        lines.append(identification_section(out_dir, progress=progress, figures=figures))
        write_text(out_dir / SUMMARY, json.dumps({**metrics, EXPERIMENT1: figures}, indent=1, sort_keys=True,
                                                 allow_nan=False) + "\n")
    return write_text(out_dir / "report.md", "\n".join(lines))


def summary(runs: dict[tuple[str, str], RunResult]) -> dict[str, dict]:
    """Every run's metrics by ``"case/label"`` (the job labels of :func:`run_experiments`), without the wall time.

    NaN (a metric that does not apply) becomes None, as in ``grindfmu run --json``.
    """
    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return {f"{case}/{label}": {k: clean(v) for k, v in r.metrics.items() if k != "wall_time_s"}
            for (case, label), r in runs.items()}


def tilt_plan_error() -> float:
    """The largest error of a plan without the angle over case 5's waypoints: m g (1 - cos(angle)) [N]."""
    P = PlannerParams()
    return max(P.mass * P.g * (1.0 - math.cos(a)) for a in TILT_WAYPOINTS)


def tilt_section(runs: dict) -> str:
    """Case 5: the trackers while the robot tilts the tool, and the planner without its angle compensation."""
    swing = tilt_plan_error()
    on, off = (runs[("tilt", k)].metrics["max_abs_force_error_N"] for k in ("psmc", "psmc no angle"))
    rows = {("tilt", LABELS[t]): runs[("tilt", t)] for t in PAPER_TRACKERS}
    rows[("tilt", "PSMC, angle compensation off")] = runs[("tilt", "psmc no angle")]
    return "\n".join([
        "## Case 5: the robot tilts the tool (ablation: the angle compensation off)", "",
        "The tool holds 40 N while the robot tilts it 0 → 60 → −30 → 45°, at up to 90°/s in smooth, seeded, "
        "irregular segments (`build_tools/experiments/cases.py`). The planner takes gravity's axial share "
        "m·g·cos(angle) from the angle input; with `angle_compensation = false` it plans as if the tool "
        "pointed straight down.", "",
        metrics_table(rows), "",
        f"Without the compensation the plan is off by up to m·g·(1 − cos 60°) = {swing:.1f} N; the PSMC's "
        f"max abs force error goes from {on:.2f} N with the compensation to {off:.2f} N without "
        f"({off / on:.1f}×). It is less than the plan's {swing:.1f} N because the seal's and the guide's "
        "friction turn over as the tool backs off and take up part of it, which a planner cannot rely on.", "",
        f"![tilt]({TILT_FIGURE})",
    ])


def trim_summary(runs: dict) -> str:
    """The trim's effect on the error and on the chatter of cases 3-4, with and without noise."""
    parts = []
    for case in ("chirp", "multisine"):
        for noise, off_key, on_key in ((False, "psmc", "psmc + trim"), (True, "psmc + noise", "psmc + trim + noise")):
            off, on = runs[(case, off_key)].metrics, runs[(case, on_key)].metrics
            parts.append(f"{case}{' with noise' if noise else ''}: max |F error| "
                         f"{off['max_abs_force_error_N']:.2f} → "
                         f"{on['max_abs_force_error_N']:.2f} N, voltage total variation ×"
                         f"{on['voltage_total_variation_V'] / off['voltage_total_variation_V']:.2f}")
    return "With the trim on (trim off → on): " + "; ".join(parts) + "."


def robustness_section(runs: dict, plants: list[dict]) -> str:
    """The default gains on seeded plant variants: overshoot, RMS pressure error against the design plant's."""
    nominal = {c: runs[(c, "psmc")].metrics["rms_pressure_error_bar"] for c in ("chirp", "multisine")}
    lines = [f"## Robustness: {len(plants)} plant variants, the same default gains", "",
             "Seeded variants (`plant_variant(seed, spread=0.2, properties=...)`): the valve's natural frequency, "
             "both line time constants, the seal friction and the tool mass, each drawn within ±20 %. The planner "
             "and the PSMC keep the design plant's model and gains. Ratios are to the design plant's RMS "
             "pressure error.", "",
             "| variant | valve ω | τ_fill | τ_exh | seal friction | tool mass | p overshoot [%] | "
             "RMS p ratio, chirp | RMS p ratio, multisine | chirp max abs F error, trim off / on [N] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    base = PlantParams()
    for k, plant in enumerate(plants):
        def f(name, default, plant=plant):
            return plant.get(name, default) / default
        omega = math.sqrt(f("c", base.c))
        step = runs[("step", f"variant {k}")].metrics
        ratio = {c: runs[(c, f"variant {k}")].metrics["rms_pressure_error_bar"] / nominal[c] for c in nominal}
        lines.append(f"| {k} | {omega:.2f} | {f('tau_fill', base.tau_fill):.2f} | {f('tau_exh', base.tau_exh):.2f} | "
                     f"{f('f_c0', base.f_c0):.2f} | {f('m_l', base.m_l):.2f} | {step['pressure_overshoot_pct']:.2f} | "
                     f"{ratio['chirp']:.2f} | {ratio['multisine']:.2f} | "
                     f"{runs[('chirp', f'variant {k}')].metrics['max_abs_force_error_N']:.2f} / "
                     f"{runs[('chirp', f'variant {k} + trim')].metrics['max_abs_force_error_N']:.2f} |")
    return "\n".join(lines)


def lag_section(runs: dict) -> str:
    """Where the open-loop delay of cases 3-4 comes from (trim off), for the PSMC with either planner."""
    lines = ["## Lag budget (trim off)", "",
             "`build_tools/report/lag_budget.py`: the delay that maximizes the cross-correlation of two signals. "
             "A delay τ on a reference that changes at up to r N/s costs about τ·r.", "",
             "| case | planner | pressure loop [ms] | cylinder and load [ms] | total [ms] | peak rate [N/s] "
             "| τ·r [N] |",
             "|---|---|---|---|---|---|---|"]
    for case in ("chirp", "multisine"):
        for planner, key in (("dRNN-PI", "psmc"), ("static", "psmc static")):
            b = lag_budget(runs[(case, key)].series)
            lines.append(f"| {case} | {planner} | {b['pressure_loop_s'] * 1e3:.0f} | "
                         f"{b['cylinder_load_s'] * 1e3:.0f} | "
                         f"{b['total_s'] * 1e3:.0f} | {b['peak_rate_N_per_s']:.0f} | {b['implied_error_N']:.1f} |")
    lines += ["", "The planner's lead (`lead_time`) offsets part of the cylinder's and the load's delay, so the total "
              "can be shorter than the cylinder's share.", ""]
    return "\n".join(lines)
