"""``grindfmu experiments``: the paper's Experiment 2 (4 cases x 3 trackers) as a Markdown report.

Every number in the report is computed from the runs it describes; the
sentences that compare trackers are generated from those numbers.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fmu_src.trackers import TRACKERS

from .cases import CASES
from .experiments import FORCE_TRIM, PLANNERS, RunResult, SimulationSettings, run_case
from .files import write_csv, write_text
from .metrics import RECOVERY_BAND_N
from .plots import plot_tracking

AREA_BAR = 3.5e-4 * 1e5  #: piston area times 1e5: newtons per bar

FIGURES = {"step": "fig8a_step.png", "disturbance": "fig8b_disturbance.png",
           "chirp": "fig8c_chirp.png", "multisine": "fig8d_multisine.png"}

COLUMNS = [
    ("pressure_overshoot_pct", "p overshoot [%]", ".2f"),
    ("force_overshoot_pct", "F overshoot [%]", ".2f"),
    ("rise_time_s", "rise [s]", ".3f"),
    ("settling_time_s", "settling [s]", ".3f"),
    ("steady_state_force_error_N", "steady F error [N]", ".2f"),
    ("max_abs_force_error_N", "max abs F error [N]", ".2f"),
    ("rms_force_error_N", "RMS F error [N]", ".2f"),
    ("rms_pressure_error_bar", "RMS p error [bar]", ".4f"),
    ("control_energy_V2s", "energy [V^2 s]", ".1f"),
    ("disturbance_peak_deviation_N", "dist. peak [N]", ".1f"),
    ("disturbance_recovery_time_s", "recovery [s]", ".3f"),
]


def _fmt(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return format(value, fmt)


def metrics_table(results: dict[tuple[str, str], RunResult]) -> str:
    """The metrics of every run as a Markdown table."""
    head = "| case | tracker | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
    rule = "|" + "---|" * (len(COLUMNS) + 2)
    rows = [head, rule]
    for (case, tracker), r in results.items():
        rows.append(f"| {case} | {tracker.upper()} | "
                    + " | ".join(_fmt(r.metrics.get(k), f) for k, _, f in COLUMNS) + " |")
    return "\n".join(rows)


def _at(series, t: float, name: str) -> float:
    times = np.asarray(series["time"])
    return float(np.asarray(series[name])[int(np.argmin(np.abs(times - t)))])


def _disturbance_rows(results) -> list[dict]:
    case = CASES["disturbance"]
    rows = []
    for tracker in TRACKERS:
        s = results[("disturbance", tracker)].series
        t = np.asarray(s["time"])
        p_err = np.asarray(s["pressure"]) - np.asarray(s["pressure_ref"])
        for start, end in case.disturbances:
            before = float(np.mean([_at(s, start - dt, "force") for dt in (0.1, 0.05, 0.001)]))
            after = _at(s, end + 0.3, "force")
            window = (t >= end) & (t <= end + 0.3)
            rows.append({"tracker": tracker, "start": start, "end": end, "before": before, "after": after,
                         "recovered": abs(after - before) <= RECOVERY_BAND_N,
                         "p_overshoot": float(p_err[window].max())})
    return rows


def _disturbance_lines(rows) -> list[str]:
    return [f"| {r['tracker'].upper()} | {r['start']:g}–{r['end']:g} s | {r['before']:.2f} | {r['after']:.2f} | "
            f"{r['after'] - r['before']:+.2f} ({'within' if r['recovered'] else 'not within'} "
            f"{RECOVERY_BAND_N:g} N) | {r['p_overshoot']:+.4f} |" for r in rows]


def _disturbance_summary(rows) -> str:
    parts = []
    for start in sorted({r["start"] for r in rows}):
        ok = [r["tracker"].upper() for r in rows if r["start"] == start and r["recovered"]]
        bad = [r for r in rows if r["start"] == start and not r["recovered"]]
        text = f"After the disturbance at {start:g} s, " + (", ".join(ok) if ok else "no tracker") + \
            f" {'is' if len(ok) == 1 else 'are'} back within {RECOVERY_BAND_N:g} N of the force before it"
        if bad:
            text += "; " + ", ".join(
                f"{r['tracker'].upper()} is not ({r['after'] - r['before']:+.2f} N, after its pressure "
                f"rose {r['p_overshoot']:.3f} bar above the reference once the disturbance ended)" for r in bad)
        parts.append(text + ".")
    return " ".join(parts)


def _ranking(results, case: str, key: str) -> list[tuple[str, float]]:
    return sorted(((t, results[(case, t)].metrics[key]) for t in TRACKERS), key=lambda x: x[1])


def findings(results: dict[tuple[str, str], RunResult]) -> str:
    """The comparisons of the paper's claims, written from the numbers."""
    m = {k: r.metrics for k, r in results.items()}
    psmc, pid, pd = (m[("step", t)] for t in TRACKERS)
    out = ["## Findings", ""]
    out.append(f"- **Step (Fig. 8a).** The PSMC's pressure overshoot is {psmc['pressure_overshoot_pct']:.2f} % "
               f"({'meets' if psmc['pressure_overshoot_pct'] <= 0.5 else 'misses'} ≤ 0.5 %). The PID's is "
               f"{pid['pressure_overshoot_pct']:.2f} % ({'meets' if pid['pressure_overshoot_pct'] >= 5 else 'misses'}"
               f" ≥ 5 %), and the PD's is {pd['pressure_overshoot_pct']:.2f} %. Force rise times, 10–90 %: "
               f"PSMC {psmc['rise_time_s']:.3f} s, PID {pid['rise_time_s']:.3f} s, PD {pd['rise_time_s']:.3f} s. "
               f"The PSMC settles {psmc['steady_state_force_error_N']:.2f} N short of 40 N. Seal and guide "
               f"stiction cause this when only the pressure loop is closed (see the force-trim table).")
    rows = _disturbance_rows(results)
    out += ["", "- **Disturbances (Fig. 8b).** This table gives the force before each disturbance and 0.3 s "
            "after it ends, and the pressure's largest excess over its reference in those 0.3 s:", "",
            "| tracker | disturbance | F before [N] | F 0.3 s after [N] | change | max p − p_ref after [bar] |",
            "|---|---|---|---|---|---|", *_disturbance_lines(rows), ""]
    sag = [r for r in rows if r["start"] == min(x["start"] for x in rows)]
    lowest = min(sag, key=lambda r: r["before"])
    largest = max(sag, key=lambda r: abs(r["after"] - r["before"]))
    out.append("  " + _disturbance_summary(rows) + " Before the valve sag the trackers hold "
               + ", ".join(f"{r['tracker'].upper()} {r['before']:.2f} N" for r in sag)
               + ": each is where its step response left the seal friction. After it they all settle "
               f"between {min(r['after'] for r in sag):.2f} and {max(r['after'] for r in sag):.2f} N. "
               "The sag and the pressure's overshoot when it ends move the piston both ways, and that "
               "resets the friction state"
               + (f"; {lowest['tracker'].upper()}, whose step stopped farthest below the friction-free 40 N, "
                  "changes most" if lowest is largest else "")
               + ". A change of the friction state is not rejected in force by a pressure loop; the force "
               "trim acts on it, but slowly (see its table).")
    for case in ("chirp", "multisine"):
        rank = _ranking(results, case, "rms_force_error_N")
        best = rank[0][0]
        psmc_max = m[(case, "psmc")]["max_abs_force_error_N"]
        out.append(f"- **{CASES[case].title} (Fig. 8{'c' if case == 'chirp' else 'd'}).** The RMS force "
                   f"errors are " + ", ".join(f"{t.upper()} {v:.2f} N" for t, v in rank)
                   + f". {best.upper()} is the lowest. The PSMC's max |error| after 0.5 s is {psmc_max:.2f} N "
                   f"({'within' if psmc_max <= 5 else 'outside'} the paper's ±5 N).")
    out.append("")
    share = {c: m[(c, "psmc")]["rms_pressure_error_bar"] * AREA_BAR for c in ("chirp", "multisine")}
    out.append("  In these cases pressure tracking accounts for at most RMS(p − p_ref)·A = "
               + " and ".join(f"{share[c]:.2f} N ({c})" for c in share)
               + " of the PSMC's RMS force error. The rest is the open-loop planner's: friction, and the "
               "line's lag behind the measured valve pressure. Among the trackers, the lag of the pressure "
               "loop decides. The PD feeds the holding voltage of the reference forward. The PID baseline "
               "has twice the PSMC's gains. While its error is small, the PSMC is exactly a PID with its "
               "own gains (a test pins this).")
    return "\n".join(out)


def run_experiments(out_dir: str | Path, *, settings: SimulationSettings = SimulationSettings(),
                    progress: bool = True, trim: dict | None = None, identification: bool = True) -> Path:
    """Run 4 cases x 3 trackers (and the PSMC with the force trim), write CSVs, figures and report.md.

    With ``identification`` the report also gets Experiment 1: Table 1 and the
    hysteresis-loop figures (:mod:`build_tools.identification_report`).

    Returns
    -------
    Path
        ``out_dir/report.md``.
    """
    out_dir = Path(out_dir)
    trim = dict(FORCE_TRIM if trim is None else trim)
    jobs = [(c, t) for c in CASES for t in TRACKERS]
    results: dict[tuple[str, str], RunResult] = {}
    trimmed: dict[str, RunResult] = {}
    bar = tqdm(total=len(jobs) + len(CASES), desc="experiments", unit="run", disable=not progress)
    for case, tracker in jobs:
        bar.set_postfix_str(f"{case}/{tracker}")
        results[(case, tracker)] = r = run_case(case, tracker, settings)
        write_csv(out_dir / f"{case}_{tracker}.csv", r.series)
        bar.update()
    for case in CASES:
        bar.set_postfix_str(f"{case}/psmc+trim")
        trimmed[case] = run_case(case, "psmc", settings, controller_values=trim)
        bar.update()
    bar.close()
    for case, figure in FIGURES.items():
        plot_tracking({t.upper(): results[(case, t)].series for t in TRACKERS}, out_dir / figure,
                      f"{CASES[case].title} (cf. the paper's Fig. 8)")
    lines = [
        "# Experiment 2: force and pressure tracking", "",
        f"Generated by `grindfmu experiments --out {out_dir}`: the two FMUs co-simulated with fmpy "
        f"({settings.engine} engine) at a {settings.step * 1e3:g} ms step, with the default "
        "parameters and the static planner. The metric definitions are in `build_tools/metrics.py`. "
        "Every run's series is in `<case>_<tracker>.csv` next to this file.", "",
        "## Metrics", "", metrics_table(results), "",
        "## Figures (the paper's Fig. 8 a–d)", "",
        *[f"![{c}]({f})" for c, f in FIGURES.items()], "",
        findings(results), "",
        "## PSMC with the force trim on (" + ", ".join(f"`{k} = {v:g}`" for k, v in trim.items()) + ")", "",
        "It is an option of the planner (`grindfmu run --force-trim`) and off by default. It adds a PI of "
        "the measured contact-force error to the planned cylinder force. The proportional part saturates at "
        "the band, and the integral runs only inside it, so a step does not wind it up. The pressure "
        "overshoot here is the PSMC following the trimmed reference. The force overshoot is the one "
        "that touches the work.", "",
        metrics_table({(c, "psmc+trim"): r for c, r in trimmed.items()}), "",
    ]
    lines.append(planner_section(settings, trim=trim))
    from .sweep_report import studies_section
    lines.append(studies_section(out_dir, engine=settings.engine, fmu_dir=settings.fmu_dir, progress=progress))
    if identification:
        from .identification_report import identification_section
        lines.append(identification_section(out_dir, progress=progress))
    return write_text(out_dir / "report.md", "\n".join(lines))


def planner_section(settings: SimulationSettings, *, trim: dict) -> str:
    """PSMC on cases 3-4 with the static and the dRNN-PI planner, the force trim off and on, and the lag budget."""
    from .lag_budget import lag_budget
    rows, budgets, trimmed_max = [], {}, {}
    for case in ("chirp", "multisine"):
        for planner in ("static", "drnn-pi"):
            for label, extra in (("off", {}), ("on", trim)):
                values = {"planner_model": PLANNERS[planner], **extra}
                r = run_case(case, "psmc", settings, controller_values=values)
                m = r.metrics
                rows.append(f"| {case} | {planner} | {label} | {m['max_abs_force_error_N']:.2f} | "
                            f"{m['rms_force_error_N']:.2f} | "
                            f"{'yes' if m['max_abs_force_error_N'] <= 5.0 else 'no'} |")
                if label == "off":
                    budgets[(case, planner)] = lag_budget(r.series)
                elif planner == "drnn-pi":
                    trimmed_max[case] = m["max_abs_force_error_N"]
    trim_text = ", ".join(f"`{k} = {v:g}`" for k, v in trim.items())
    lines = ["## Cases 3–4 with the dRNN-PI planner: the paper's ±5 N", "",
             f"PSMC, max and RMS |force error| after 0.5 s. Force trim on means {trim_text}.", "",
             "| case | planner | force trim | max abs F error [N] | RMS F error [N] | within ±5 N |",
             "|---|---|---|---|---|---|", *rows, "",
             "Lag budget, with the trim off (`build_tools/lag_budget.py`). A delay τ on a reference that "
             "changes at up to r N/s costs about τ·r:", "",
             "| case | planner | pressure loop [ms] | cylinder and load [ms] | total [ms] | peak rate [N/s] | τ·r [N] |",
             "|---|---|---|---|---|---|---|"]
    for (case, planner), b in budgets.items():
        lines.append(f"| {case} | {planner} | {b['pressure_loop_s'] * 1e3:.0f} | {b['cylinder_load_s'] * 1e3:.0f} | "
                     f"{b['total_s'] * 1e3:.0f} | {b['peak_rate_N_per_s']:.0f} | {b['implied_error_N']:.1f} |")
    chirp = budgets[("chirp", "drnn-pi")]
    lines += ["", f"On the chirp, ±5 N needs a total delay below {5.0 / chirp['peak_rate_N_per_s'] * 1e3:.0f} ms. "
              f"The pressure loop alone, the valve and the PSMC, takes {chirp['pressure_loop_s'] * 1e3:.0f} ms. "
              "So no open-loop planner can reach the paper's bound on this plant; only feedback of the "
              "measured contact force can. With the force trim on, the PSMC with the dRNN-PI planner reaches "
              + " and ".join(f"{trimmed_max[c]:.2f} N on the {c}" for c in ("chirp", "multisine"))
              + (" (within ±5 N)." if max(trimmed_max.values()) <= 5.0 else " (not within ±5 N)."), ""]
    return "\n".join(lines)
