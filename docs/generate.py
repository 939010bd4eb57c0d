"""Write the generated parts of the docs: tables and figures from the code and the recorded data.

A developer's script, not part of the installed package. Run it from a checkout with grindfmu installed
(``pip install -e .``)::

    python docs/generate.py             # rewrite every generated part of README.md and docs/*.md
    python docs/generate.py --figure    # also redraw docs/step.png from ``grindfmu run --case step``

``tests/test_docs.py`` fails when a page is stale, so no page can drift from the code. Two kinds of
generated text:

* a **block**, on lines of its own between ``<!-- generated:NAME -->`` and ``<!-- end:NAME -->``,
  written by ``BLOCKS[NAME]``; each block stands in one page, once;
* a **value** inside a sentence, ``<!--v:NAME-->TEXT<!--/v-->``, written by :func:`value`:
  ``controller.X`` and ``plant.X`` are the FMU's start value of ``X``; ``@ms`` after the name gives
  it in milliseconds, ``@pct`` in percent; the other names are the keys of :data:`VALUES`.

Where the figures come from: the spec and the code's constants; the recorded runs of
``build_tools/data/`` (``experiments_summary.json`` from ``grindfmu experiments``, the shipped studies'
results tables, ``bench_sweep.json``; ``build_tools/data/README.md`` gives the commands that regenerate
them; ``tests/test_docs.py`` reruns what can be rerun); and a few short runs of the plain-Python loop
made here (:func:`quick_runs`), which the docs test makes again.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import math
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DATA = ROOT / "build_tools" / "data"
#: the metrics of every run of ``grindfmu experiments`` (its ``summary.json``): Experiments 1 and 2
FINDINGS = DATA / "experiments_summary.json"
#: the results tables of the shipped studies at full size (``grindfmu sweep FILE --workers 2 --format csv``,
#: fmu engine): sweep file -> its ``results.csv``
STUDY_RESULTS = {name: DATA / f"{name.removesuffix('.toml')}_results.csv"
                 for name in ("sweep_robustness.toml", "sweep_gain_map.toml")}
#: the last line of ``grindfmu bench --sweep --json``, one recorded run
BENCH_SWEEP = DATA / "bench_sweep.json"
COMMISSIONING = DATA / "commissioning.json"
FIGURE = DOCS / "step.png"  #: the README's figure: ``grindfmu run --case step``'s PNG
#: the goal of the force trim's max abs force error on cases 3 and 4 without sensor noise [N]
TRIM_GOAL_N = 2.0


def pages() -> list[Path]:
    """The pages with generated parts: README.md and every page of docs/."""
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def _load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


@functools.cache
def recorded() -> dict:
    """The recorded ``summary.json`` of ``grindfmu experiments``."""
    return _load(FINDINGS)


def _num(x: float) -> str:
    """A number as the docs write it: shortest form, a true minus sign."""
    return f"{x:g}".replace("-", "−")


# --------------------------------------------------------------------------- the spec: ports and parameters

def _ports(model: str) -> Callable[[], str]:
    def block() -> str:
        from grindfmu.fmu_src.registry import SPECS
        from grindfmu.modeldescription import ports_markdown
        return ports_markdown(SPECS[model], causality=("input", "output"))
    return block


def _parameters(model: str) -> Callable[[], str]:
    def block() -> str:
        from grindfmu.fmu_src.registry import SPECS
        from grindfmu.modeldescription import ports_markdown
        return ports_markdown(SPECS[model], causality="parameter")
    return block


def variability() -> str:
    """Which parameters of each FMU are tunable during a run, and which are fixed."""
    from grindfmu.fmu_src.registry import SPECS
    lines = []
    for model, spec in SPECS.items():
        params = [v for v in spec.variables if v.causality == "parameter"]
        tunable = [f"`{v.name}`" for v in params if v.variability == "tunable"]
        fixed = [f"`{v.name}`" for v in params if v.variability != "tunable"]
        lines.append(f"- **{model}**: " + (f"tunable {', '.join(tunable)}; fixed " if tunable else "every parameter is "
                                            "fixed: ") + ", ".join(fixed) + ".")
    return "\n".join(lines) + "\n"


def start_values() -> dict[str, dict[str, object]]:
    """``controller`` / ``plant`` -> {parameter: the FMU's start value}."""
    from grindfmu.fmu_src.registry import SPECS
    return {prefix: {v.name: v.start for v in SPECS[model].variables if v.causality == "parameter"}
            for prefix, model in (("controller", "GrindingController"), ("plant", "PneumaticPlant"))}


# --------------------------------------------------------------------------- the command line

def _metavar(action: argparse.Action) -> str:
    if action.metavar is not None:
        name = action.metavar
    elif action.choices is not None:
        name = "{" + ",".join(map(str, action.choices)) + "}"
    else:
        name = action.dest.upper()
    return {"+": f"{name} [{name} ...]", "*": f"[{name} ...]"}.get(action.nargs, name)


def _option(action: argparse.Action) -> str:
    if not action.option_strings:
        return _metavar(action)
    names = ", ".join(action.option_strings)
    return names if action.nargs == 0 else f"{names} {_metavar(action)}"


def _default(action: argparse.Action) -> str:
    if action.required:
        return "required"
    if action.nargs == 0:
        return "off" if action.default is False else ""
    if action.default in (None, [], argparse.SUPPRESS):
        return ""
    return f"`{action.default}`"


def _help(action: argparse.Action, prog: str) -> str:
    text = (action.help or "") % {**vars(action), "prog": prog}  # argparse's own expansion of %(name)s
    return " ".join(text.split()).replace("|", "\\|")


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, help, parser) of each subcommand, in the parser's order.

    argparse has no public walk of its subparsers, so this reads ``_actions`` and ``_choices_actions``.
    """
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in sub._choices_actions}
    return [(name, helps.get(name, ""), p) for name, p in sub.choices.items()]


def cli_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """Every command of ``grindfmu`` with every option, its default and its help, from the argparse parsers."""
    if parser is None:
        from grindfmu.build_tools.cli import build_parser
        parser = build_parser()
    commands = _subcommands(parser)
    shared = [a for a in parser._actions if a.option_strings and a.dest != "help"]
    lines = ["| command | what it does |", "|---|---|"]
    lines += [f"| [`grindfmu {name}`](#grindfmu-{name}) | {' '.join(text.split())} |" for name, text, _ in commands]
    lines += ["", "Before the command: " + "; ".join(f"`{_option(a)}`: {_help(a, parser.prog)}" for a in shared)
              + "; `-h`, `--help` after any command prints its help."]
    for name, text, p in commands:
        sentence = " ".join(text.split())
        lines += ["", f"### grindfmu {name}", "", sentence[:1].upper() + sentence[1:] + ".", "",
                  "| option | default | meaning |", "|---|---|---|"]
        lines += [f"| `{_option(a)}` | {_default(a)} | {_help(a, p.prog)} |"
                  for a in p._actions if a.dest != "help"]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- Experiment 2 (recorded)

def _ms(value) -> str:
    return "not settled" if value is None else f"{value * 1e3:.0f} ms"


def experiment2_findings(summary: dict[str, dict]) -> str:
    """The table and findings of Experiment 2, from a ``summary.json`` of ``grindfmu experiments``.

    Every figure is formatted at the precision the page states it, so a test that reruns
    a case and formats it the same way checks it at that precision.
    """
    from grindfmu.build_tools.experiments import metrics as M
    from grindfmu.build_tools.experiments.cases import STEP_FORCE
    from grindfmu.build_tools.report.experiments_report import PAPER_TRACKERS, ROBUST_SPREAD, tilt_plan_error

    def m(case, label):
        return summary[f"{case}/{label}"]

    def cells(fn):
        return " | ".join(fn(t) for t in PAPER_TRACKERS)

    def pair(key, fmt, unit):
        return lambda t: f"{format(m('chirp', t)[key], fmt)} / {format(m('multisine', t)[key], fmt)} {unit}"

    def settling(t):
        s = m("step", t)["settling_time_s"]
        return f"{_ms(m('step', t)['rise_time_s'])}, " + ("not settled" if s is None else f"{s:.2f} s")

    step_force = STEP_FORCE
    kick = {t: m("step", t)["voltage_kick_V"] for t in PAPER_TRACKERS}
    rows = [
        ("step: pressure / force overshoot", lambda t: f"{m('step', t)['pressure_overshoot_pct']:.2f} / "
                                                       f"{m('step', t)['force_overshoot_pct']:.2f} %"),
        (f"step: force rise 10–90 %, settling into ±{M.SETTLING_BAND * step_force:g} N", settling),
        (f"step: voltage kick (drop in the first {M.KICK_WINDOW_S * 1e3:g} ms)",
         lambda t: f"{kick[t]:.2f} V" + (" (none)" if kick[t] < 0.0 else "")),
        ("chirp / multisine: max abs force error", pair("max_abs_force_error_N", ".2f", "N")),
        ("chirp / multisine: RMS force error", pair("rms_force_error_N", ".2f", "N")),
        ("chirp / multisine: RMS pressure error", pair("rms_pressure_error_bar", ".4f", "bar")),
        (f"disturbance: pressure back within {M.PRESSURE_RECOVERY_BAND_BAR:g} bar",
         lambda t: _ms(m("disturbance", t)["pressure_recovery_time_s"])),
        ("tilt: max abs force error", lambda t: f"{m('tilt', t)['max_abs_force_error_N']:.2f} N"),
    ]
    lines = ["| | PSMC | PID | PD |", "|---|---|---|---|"]
    lines += [f"| {label} | {cells(fn)} |" for label, fn in rows]
    trim = {c: (m(c, "psmc"), m(c, "psmc + trim"), m(c, "psmc + noise"), m(c, "psmc + trim + noise"))
            for c in ("chirp", "multisine")}

    def err(r):
        return f"{r['max_abs_force_error_N']:.2f}"

    def tv(on, off):
        return f"×{on['voltage_total_variation_V'] / off['voltage_total_variation_V']:.2f}"
    c, u = trim["chirp"], trim["multisine"]
    band = f"{M.FORCE_RECOVERY_BAND_N:g} N"
    sag_off, sag_on = m("disturbance", "psmc"), m("disturbance", "psmc + trim")
    sag_on_text = (f"never gets back within {band}" if sag_on["force_recovery_time_s"] is None else
                   f"is back within {band} after {_ms(sag_on['force_recovery_time_s'])}")
    skip = M.DEFAULT_SKIP_S
    samples = {t: round((m("step", f"{t} + noise")["sim_time_s"] - skip) * 1e3) for t in PAPER_TRACKERS}
    jitter = {t: m("step", f"{t} + noise")["voltage_total_variation_V"] / samples[t] for t in PAPER_TRACKERS}
    variants = sorted({k.split("/")[1] for k in summary if "/" in k and k.split("/")[1].startswith("variant ")
                       and "trim" not in k})
    no_angle, tilt_on = m("tilt", "psmc no angle"), m("tilt", "psmc")
    fmu = m("step", "psmc + trim")
    out = "\n".join(lines) + "\n\n" + "\n".join([
        f"- **At the FMU's start values** (the reference shaped, the trim on) the PSMC's step overshoots by "
        f"{fmu['pressure_overshoot_pct']:.2f} % in pressure and {fmu['force_overshoot_pct']:.2f} % in force and ends "
        f"{abs(fmu['steady_state_force_error_N']):.2f} N from {step_force:g} N; its force rises (10–90 %) in "
        f"{_ms(fmu['rise_time_s'])}, the price of the shaped reference (the paper's unshaped step: "
        f"{_ms(m('step', 'psmc')['rise_time_s'])}).",
        f"- **The PID** sticks at {step_force - m('step', 'pid')['steady_state_force_error_N']:.0f} N after its "
        "overshoot (seal friction).",
        f"- **The force trim** (on at the FMU's start values; the table is the paper's configuration, "
        f"`paper_configuration = true`) brings the max abs force error of cases 3 and 4 from {err(c[0])} and "
        f"{err(u[0])} N to {err(c[1])} and {err(u[1])} N, with the voltage's total variation {tv(c[1], c[0])} and "
        f"{tv(u[1], u[0])}; with the sensor noise from {err(c[2])} and {err(u[2])} N to {err(c[3])} and "
        f"{err(u[3])} N, {tv(c[3], c[2])} and {tv(u[3], u[2])}. After the valve sag the force stays "
        f"{abs(sag_off['steady_state_force_error_N']):.1f} N off with the trim off (the sag moved the seal "
        f"friction) and {sag_on_text} with it.",
        "- **Sensor noise** makes the voltage jitter: the derivative gains act on the noisy pressure. On the step "
        f"the voltage moves by {jitter['psmc']:.2f} V from sample to sample on average with the PSMC, "
        f"{jitter['pid']:.2f} V with the PID and {jitter['pd']:.2f} V with the PD (total variation after "
        f"{skip:g} s over {samples['psmc']} samples). The valve's bandwidth filters it (RMS pressure error "
        f"on the chirp {c[2]['rms_pressure_error_bar']:.4f} bar with the noise, {c[0]['rms_pressure_error_bar']:.4f} "
        "bar without), but a derivative filter would be the next refinement.",
    ])
    if variants:
        over = max(m("step", v)["pressure_overshoot_pct"] for v in variants)
        ratio = max(m(case, v)["rms_pressure_error_bar"] / m(case, "psmc")["rms_pressure_error_bar"]
                    for v in variants for case in ("chirp", "multisine"))
        worst = max(m("chirp", f"{v} + trim")["max_abs_force_error_N"] for v in variants)
        out += ("\n" + f"- **On {len(variants)} seeded plant variants** (valve natural frequency, line time constants, "
                f"seal friction and tool mass each within ±{ROBUST_SPREAD * 100:g} %), the same gains keep the "
                f"pressure overshoot at {over:.2f} % or less, the RMS pressure error of cases 3 and 4 within "
                f"{ratio:.2f}× the design plant's, and the chirp's max abs force error with the trim at {worst:.2f} N "
                "or less.")
    out += ("\n" + f"- **Case 5, the tilt:** with the angle compensation off, the PSMC's max abs force error is "
            f"{no_angle['max_abs_force_error_N']:.2f} N against {tilt_on['max_abs_force_error_N']:.2f} N with it "
            f"({no_angle['max_abs_force_error_N'] / tilt_on['max_abs_force_error_N']:.1f}×): the plan misses "
            f"m·g·(1 − cos θ), {tilt_plan_error():.1f} N at 60°, and the seal's and the guide's friction, "
            "which turn over as the tool backs off, take up part of it.")
    return out + "\n"


def findings_notes(summary: dict[str, dict]) -> str:
    """What the table of Experiment 2 does not show: the PSMC's settling and the trim's chirp error."""
    from grindfmu.build_tools.experiments.tuning import PSMC_FORCE_DIP_PCT
    on, off = (summary[k]["max_abs_force_error_N"] for k in ("chirp/psmc + trim", "chirp/psmc"))
    return "\n".join([
        "- **The PSMC's step** rises faster than the PD's and does not overshoot, but it settles more",
        "  slowly: after the rise the force waits below the reference while the proxy lands on it with",
        f"  its time constant λ (the tuning rule lets the force fall back by at most {PSMC_FORCE_DIP_PCT:g} % after "
        "it first",
        "  reaches 90 % of the step).",
        f"- **The chirp's trim-on error** ({on:.2f} N) is " + ("above" if on > TRIM_GOAL_N else "within")
        + f" the {TRIM_GOAL_N:g} N goal: the planner that the",
        "  search identifies (below the RBF-PI on other cylinders, see [identification](identification.md))",
        f"  is less exact on this cylinder's fast chirp ({off:.2f} N without the trim, {on:.2f} N with it) than",
        "  one tuned on it, and no trim gain, lead or filter of the tuning grid does better within the bound",
        "  on the voltage's total variation."]) + "\n"


def commissioning_table() -> str:
    """Self-commissioning against the shipped planner and an offline fit, from the recorded comparison."""
    from grindfmu.build_tools.report.commissioning_report import table
    return table(json.loads(COMMISSIONING.read_text(encoding="utf-8")))


def cases_table() -> str:
    """The cases of Experiment 2 and the commissioning drive, from ``build_tools/experiments/cases.py``."""
    from grindfmu.build_tools.experiments.cases import RUN_CASES
    lines = ["| case | what it is | stop time | disturbance windows |", "|---|---|---|---|"]
    for c in RUN_CASES.values():
        windows = ", ".join(f"{a:g}–{b:g} s" for a, b in c.disturbances)
        lines.append(f"| `{c.name}` | {c.title.replace('->', '→').replace(' deg', '°')} | {c.stop_time:g} s | "
                     f"{windows} |")
    return "\n".join(lines) + "\n"


def classic_psmc(summary: dict[str, dict]) -> str:
    """The classic PSMC against the 2-DOF PSMC, from the recorded runs."""
    s = summary
    return (f"Recorded (`grindfmu experiments`): on the 40 N step its force rises (10–90 %) in "
            f"{s['step/classic_psmc']['rise_time_s'] * 1e3:.0f} ms, against the 2-DOF PSMC's "
            f"{s['step/psmc']['rise_time_s'] * 1e3:.0f} ms,\nand on the chirp its RMS pressure error is "
            f"{s['chirp/classic_psmc']['rms_pressure_error_bar']:.3f} bar, against "
            f"{s['chirp/psmc']['rms_pressure_error_bar']:.4f} bar.\n")


def readme_step(summary: dict[str, dict]) -> str:
    """The README's caption of its figure: the recorded step's metrics at the FMU's start values (the trim on)."""
    s = summary["step/psmc + trim"]
    return (f"Recorded (`grindfmu experiments`, fmu engine): pressure overshoot {s['pressure_overshoot_pct']:.2f} %, "
            f"force overshoot {s['force_overshoot_pct']:.2f} %,\nforce rise (10–90 %) "
            f"{s['rise_time_s'] * 1e3:.0f} ms, steady-state force error {s['steady_state_force_error_N']:.2f} N.\n")


# --------------------------------------------------------------------------- Experiment 1 (recorded)

def identification_findings(summary: dict) -> str:
    """The identification page's paragraph on Experiment 1, from the ``experiment1`` figures of a ``summary.json``.

    Every figure is formatted at the precision the page states it: RMSEs to 0.1 mbar, reductions to
    0.1 %, ratios to 0.001, fit times to 0.1 s. The fitted figures move across BLAS kernels and SIMD levels by
    :data:`~build_tools.identification.table1.MEASURED_SPREAD_BAR`, far below those precisions.
    """
    from grindfmu.build_tools.identification.table1 import FIT_SPREAD_BAR, MEASURED_SPREAD_BAR
    from grindfmu.build_tools.report.identification_report import EXPERIMENT1
    fig = summary[EXPERIMENT1]
    t1, robust, widths, ablation = fig["table1"], fig["robustness"], fig["loop_widths"], fig["hidden_ablation"]
    r, red, paper = t1["rmse"], t1["reduction_pct"], t1["paper"]["reduction_pct"]
    s = robust["summary"]
    n_variants = len({run["variant"] for run in robust["runs"]})
    n_seeds = len({run["seed"] for run in robust["runs"]})
    kinds = ("pi", "rbf-pi", "drnn-pi")

    def rmse(case):
        return " / ".join(f"{r[case][k]:.4f}" for k in kinds)

    def pct(case, base, key):
        return f"{s[case][f'vs_{base}'][key]:.1f} %".replace("-", "−")
    fit = t1["fit_time_s"]
    regret = t1["regret"]
    return (
        "Measured (`grindfmu experiments`, Experiment 1; a recorded run), the cases never fitted on. On the\n"
        f"design cylinder (RMSE in bar, PI / RBF-PI / dRNN-PI): Case 1 (chirp) {rmse('case1')},\n"
        f"Case 2 (multisine) {rmse('case2')}, so the dRNN-PI is {red['case1']['vs_pi']:.1f} % and "
        f"{red['case1']['vs_rbf-pi']:.1f} % below the\n"
        f"PI and the RBF-PI on Case 1, {red['case2']['vs_pi']:.1f} % and {red['case2']['vs_rbf-pi']:.1f} % on "
        f"Case 2 (the paper: {paper['case1']['vs_pi']:.1f} and {paper['case1']['vs_rbf-pi']:.1f} %,\n"
        f"{paper['case2']['vs_pi']:.1f} and {paper['case2']['vs_rbf-pi']:.1f} %). The search's regret there is "
        f"{regret['rbf-pi']['ratio']:.3f} (RBF-PI) and {regret['drnn-pi']['ratio']:.3f} (dRNN-PI).\n"
        f"On {n_variants} generated cylinders × {n_seeds} training seeds the largest regret is "
        f"{s['regret']['rbf-pi']:.3f} (RBF-PI) and\n"
        f"{s['regret']['drnn-pi']:.3f} (dRNN-PI); the dRNN-PI is below the RBF-PI by "
        f"{pct('case1', 'rbf-pi', 'mean_pct')} on average on Case 1 (worst\n"
        f"run {pct('case1', 'rbf-pi', 'worst_pct')}) and by {pct('case2', 'rbf-pi', 'mean_pct')} on Case 2 (worst run "
        f"{pct('case2', 'rbf-pi', 'worst_pct')}), and at most {s['drnn_vs_best_setting']:.3f}\n"
        "times the error of the best candidate of either model on the run.\n"
        "**Case 2, slow motion.** Its frequencies, 0.3–0.8 Hz, are where this plant's loops widen as the\n"
        f"line's lag makes them ({widths['lag_s'] * 1e3:.1f} ms, measured from the loop widths over "
        "0.1–0.8 Hz), and there\n"
        f"that lag is an instantaneous function of the rate to {100 * widths['memory_share']:.2f} %, which the "
        "RBF-PI's rate\n"
        "functions hold. So a memory of the rate has little to add there: on the design cylinder the\n"
        f"dRNN-PI with its rate units alone leaves {ablation['rate']['case2']:.4f} bar on Case 2, "
        f"{100 * (1 - ablation['rate']['case2'] / ablation['none']['case2']):.0f} % below its RBF-PI\n"
        f"({ablation['none']['case2']:.4f}), with its level units alone {ablation['level']['case2']:.4f}; "
        f"on Case 1 the rate units take it from {ablation['none']['case1']:.4f}\n"
        f"to {ablation['rate']['case1']:.4f}. The paper's {paper['case2']['vs_rbf-pi']:.0f} % below the "
        "RBF-PI on Case 2 is a rate memory its cylinder has\n"
        "in slow motion and this plant does not. A real chamber would give it one: its air exchanges\n"
        "heat with the wall within the order of a second, so it fills nearly adiabatically in fast motion and\n"
        "nearly isothermally in slow motion, and the line's lag grows with the time the pressure took to\n"
        "get where it is. The plant models the chamber without it; adding it would move every figure of\n"
        "the project and is left as a proposal.\n"
        "Every fit is linear, so these figures do not depend on the machine: refitted under OpenBLAS's\n"
        "five kernels and numpy's AVX-512, AVX2 and SSE4.2 paths (`tests/identification_spread.py`), every\n"
        f"RMSE agreed to {MEASURED_SPREAD_BAR:.1e} bar and every choice was the same; the tests allow "
        f"{FIT_SPREAD_BAR:.0e} bar.\n"
        "In the same run the fits, their search included, took "
        f"{fit['pi']:.1f} s (PI),\n"
        f"{fit['rbf-pi']:.1f} s (RBF-PI) and {fit['drnn-pi']:.1f} s (dRNN-PI) on the {t1['train_samples']:,} "
        "samples of the training\n"
        "record (one run on a shared 2-core machine: a measurement, not a bound); `grindfmu bench --fits`\n"
        "times them against the number of samples.\n")


# --------------------------------------------------------------------------- the shipped studies (recorded)

def _study_results() -> dict[str, list[dict]]:
    from grindfmu.build_tools.sweep.run import read_results
    return {name: read_results(path) for name, path in STUDY_RESULTS.items()}


def _signed(x: float) -> str:
    return f"{x:+.2f}".replace("-", "−")


def _study_files():
    from grindfmu.build_tools.report.sweep_report import EXAMPLES
    from grindfmu.build_tools.sweep.file import read_sweep
    return tuple(read_sweep(EXAMPLES / name) for name in STUDY_RESULTS)


def robustness_tolerance(sweep) -> float:
    """The one relative tolerance every parameter of the robustness study is drawn within (ValueError if none)."""
    tolerances = {round(p.opts["high"] / p.variable.start - 1.0, 9) for p in sweep.parameters}
    if len(tolerances) != 1:
        raise ValueError(f"the robustness study's parameters have tolerances {sorted(tolerances)}")
    return tolerances.pop()


def study_files() -> str:
    """What the two shipped sweep files declare: their parameters, laws, grid and runs."""
    robust, gain = _study_files()
    robust_file, gain_file = STUDY_RESULTS
    (robust_tracker, *_), (_, gain_planner, gain_trim) = robust.configuration(), gain.configuration()
    t = robustness_tolerance(robust)
    names = ", ".join(f"`{p.name.split('.', 1)[1]}`" for p in robust.parameters)
    axes = " × ".join(str(len(p.values)) for p in gain.grid)
    grid_names = " × ".join(f"`{p.name.split('.', 1)[1]}`" for p in gain.grid)
    return "\n".join([
        f"- `examples/{robust_file}`: the default {robust_tracker.upper()} on the {robust.cases[0]} case, "
        f"{robust.samples} samples of {len(robust.parameters)} plant",
        f"  parameters drawn uniformly within ±{t * 100:g} % of their defaults:",
        f"  {names};",
        f"- `examples/{gain_file}`: a {axes} grid of the 2-DOF PSMC's {grid_names}, each point run on "
        + " and on ".join(f"the {c}" for c in gain.cases) + ",",
        f"  with the {gain_planner} planner and the force trim " + ("on." if gain_trim else "off.")]) + "\n"


def studies_findings(results: dict[str, list[dict]]) -> str:
    """The findings of the two shipped studies, from their results tables (``read_results`` rows).

    The pass counts, extremes, medians and Spearman's rho are those ``summary.md`` reports
    (:func:`build_tools.sweep.report.pass_rates`, :func:`~build_tools.sweep.report.rank_correlations`).
    """
    import numpy as np

    from grindfmu.build_tools.experiments.cases import STEP_FORCE
    from grindfmu.build_tools.report.sweep_report import pass_rates, rank_correlations

    robust_sweep, gain_sweep = _study_files()
    rows, grid = results["sweep_robustness.toml"], results["sweep_gain_map.toml"]
    if not all(r["status"] == "ok" for r in rows + grid):
        raise ValueError("a shipped study's table has failed samples")
    n = len(rows)

    def col(rs, name):
        return np.array([float(r[name]) for r in rs])
    passed = {m: k for m, _, k, _ in pass_rates(robust_sweep, rows)}
    rho = rank_correlations(robust_sweep, rows)
    p_over, ss = rho["pressure_overshoot_pct"], rho["steady_state_force_error_N"]
    k_p, k_f = passed["pressure_overshoot_pct"], passed["steady_state_force_error_N"]
    g_pass = {m: k for m, _, k, _ in pass_rates(gain_sweep, grid)}
    lam, kp = (start_values()["controller"][k] for k in ("lambda", "kp"))
    default = [r for r in grid if math.isclose(r["controller.lambda"], lam) and math.isclose(r["controller.kp"], kp)]
    if len(default) != 1:
        raise ValueError("the gain map's table has no point at the defaults")
    d = default[0]
    chirp = col(grid, "chirp.max_abs_force_error_N")
    over, rise = col(grid, "step.force_overshoot_pct"), col(grid, "step.rise_time_s") * 1e3
    limits = robust_sweep.limits
    p_max, f_band = limits["pressure_overshoot_pct"][1], limits["steady_state_force_error_N"][1]
    g_over, g_chirp = (gain_sweep.limits[m][1] for m in ("step.force_overshoot_pct", "chirp.max_abs_force_error_N"))
    return "\n".join([
        "**What the shipped studies find** (`grindfmu sweep examples/sweep_robustness.toml --workers 2 --format csv` "
        "and",
        "`grindfmu sweep examples/sweep_gain_map.toml --workers 2 --format csv`, fmu engine; their tables are",
        "`build_tools/data/sweep_robustness_results.csv` and `build_tools/data/sweep_gain_map_results.csv`):",
        f"- **Robustness, {n} cylinders.** The contact force of the default PSMC overshoots by at most",
        f"  {col(rows, 'force_overshoot_pct').max():.2f} % on all {n}. The pressure stays within {p_max:g} % "
        f"overshoot on {k_p} of {n} ({100 * k_p / n:.1f} %, at most",
        f"  {col(rows, 'pressure_overshoot_pct').max():.1f} %): the valve's `c` and `a` decide it (Spearman's ρ "
        f"{_signed(p_over['plant.c'])} and {_signed(p_over['plant.a'])}), that is the",
        "  static valve gain `a/c`, which the PSMC's feedforward of the holding voltage assumes (see",
        "  [the valve's static gain](#what-the-table-does-not-show)). The classic PSMC (`tracker = classic_psmc`)",
        "  has no such feedforward and rises far more slowly ([model](model.md#trackers)); the 2-DOF PSMC's",
        "  median rise time over the cylinders is",
        f"  {np.median(col(rows, 'rise_time_s')) * 1e3:.0f} ms. Only {k_f} of {n} ({100 * k_f / n:.1f} %) end the "
        f"step within ±{f_band:g} N of {STEP_FORCE:g} N. The static planner assumes the nominal",
        "  piston area and preload; those two decide the force error (ρ "
        f"{_signed(ss['plant.area'])} and {_signed(ss['plant.f_0'])}). On a",
        "  cylinder whose area and preload are not known, the force must be fed back (the force trim).",
        f"- **Gain map.** {g_pass['all limits']} of {len(grid)} points meet both limits (force overshoot ≤ "
        f"{g_over:g} %, chirp error ≤ {g_chirp:g} N,",
        f"  at the FMU's start values). The defaults (`lambda` = {lam * 1e3:g} ms, `kp` = {kp:g}) give "
        f"{d['step.force_overshoot_pct']:.1f} % force overshoot,",
        f"  a {d['step.rise_time_s'] * 1e3:.0f} ms rise and "
        f"{d['chirp.max_abs_force_error_N']:.1f} N on the chirp. Over the grid",
        f"  the step's force overshoot is {over.min():.2f} to {over.max():.2f} % and its rise {rise.min():.0f} to "
        f"{rise.max():.0f} ms: the reference shaper",
        "  (`force_rate_limit`, `force_time_constant`) sets the step's rise, which the tracker follows.",
        f"  The chirp's error is {chirp.min():.1f} to {chirp.max():.1f} N on every point: with the trim on, the",
        "  force loop, not the pressure tracker's gains, sets it."]) + "\n"


def sweep_benchmark_findings(result: dict) -> str:
    """The table and paragraph on the sweep's speed, from one run of ``grindfmu bench --sweep --json``."""
    from grindfmu.build_tools.export.fmus import RUNTIMES
    runtimes = RUNTIMES
    workers = result["workers"]
    rows = [("bare run, fresh FMUs each time (what `grindfmu run` does)", "bare_fresh"),
            ("bare run, one instance with `fmi2Reset` between samples", "bare_reset"),
            ("sweep, synchronous scheduler", "sync")]
    rows += [(f"sweep, LocalCluster, {w} worker{'s' if w > 1 else ''}", f"local{w}") for w in workers]

    def cell(r, key):
        text = f"{result[f'{r}_{key}_ms']:.1f}"
        return text + (f" ({result[f'{r}_{key}_per_s']:.1f} samples/s)" if key == f"local{workers[-1]}" else "")
    top = workers[-1]
    startups = [result[f"{r}_local{top}_startup_s"] for r in runtimes]
    speedup = [result[f"{r}_local1_ms"] / result[f"{r}_local{top}_ms"] for r in runtimes]
    lines = [f"`grindfmu bench --sweep` measures the sweep against bare runs of the same {result['samples']} samples",
             f"({result['stop_time_s']:g} s of the step each). The figures are one recorded run of "
             "`grindfmu bench --sweep --json`",
             "(`build_tools/data/bench_sweep.json`), not a test: speed depends on the machine.", "",
             "| per sample | Python FMUs [ms] | C twins [ms] |", "|---|---|---|"]
    lines += [f"| {label} | {cell('python', key)} | {cell('c', key)} |" for label, key in rows]
    lines += ["",
              "The sweep machinery (tasks, batches, rows, the incremental writes and each batch's FMU",
              f"extraction) costs {result['python_overhead_local1_ms']:.1f} ms per sample over the reset loop on a "
              "one-worker LocalCluster with",
              f"the Python FMUs, and {result['c_overhead_local1_ms']:.1f} ms with the C twins. Starting a "
              f"LocalCluster of {top} workers took {min(startups):.1f}",
              f"to {max(startups):.1f} s, which is not in these figures. Each figure is the median of "
              f"{result['repeats']} interleaved runs.",
              f"The machine has {result['cores']} cores and was shared with other work during the run, so the "
              f"{top}-worker speed-up",
              f"({speedup[0]:.1f}× and {speedup[1]:.1f}×) says little about scaling; the overheads are the figures "
              "to take from here."]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- short runs of the plain-Python loop

#: the valves of :func:`valve_sensitivity`: the plant's valve gain ``a`` this much above what the controller assumes [%]
SENSITIVE_VALVES = (10, 20)
#: the cases whose references pass the PSMC's rate limit unchanged (:func:`smooth_reference_rate`)
SMOOTH_CASES = ("chirp", "multisine", "tilt")


@functools.cache
def quick_runs() -> dict:
    """The short runs a few figures of the docs come from (plain-Python loop, bit for bit the FMUs' series).

    ``valve k``: the 40 N step on a valve ``k`` % more sensitive than the controller's ``valve_gain``, in the
    paper's configuration (that of the findings' table); ``CASE``: the smooth cases at the FMU's start values.
    """
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.fmu_src.plant.model import PlantParams
    settings = SimulationSettings(engine="python")
    runs = {f"valve {k}": run_case("step", "psmc", settings, paper=True,
                                   plant_values={"a": PlantParams().a * (1 + k / 100)}) for k in SENSITIVE_VALVES}
    runs.update({case: run_case(case, "psmc", settings) for case in SMOOTH_CASES})
    return runs


def smooth_reference_rate() -> float:
    """The fastest rate of ``pressure_ref`` in the smooth cases after their start-up [bar/s]."""
    from grindfmu.build_tools.experiments.metrics import DEFAULT_SKIP_S
    fastest = 0.0
    for case in SMOOTH_CASES:
        s = quick_runs()[case].series
        t, p = s["time"], s["pressure_ref"]
        fastest = max(fastest, max(abs(p[k + 1] - p[k]) / (t[k + 1] - t[k]) for k in range(len(t) - 1)
                                   if t[k] >= DEFAULT_SKIP_S))
    return fastest


def valve_sensitivity() -> str:
    """The step on valves more sensitive than the controller assumes."""
    m = {k: quick_runs()[f"valve {k}"].metrics for k in SENSITIVE_VALVES}
    k0, *more = SENSITIVE_VALVES
    return ("- **The valve's static gain** is the feedforward's weak point. Computed by `docs/generate.py` (the 40 N "
            "step,\n  plain-Python loop, plant `a` raised): a valve "
            f"{k0} % more sensitive than `valve_gain` makes the pressure overshoot by "
            f"{m[k0]['pressure_overshoot_pct']:.1f} %\n  (the force by {m[k0]['force_overshoot_pct']:.2f} %)"
            + "".join(f", {k} % by {m[k]['pressure_overshoot_pct']:.1f} % (the force by "
                      f"{m[k]['force_overshoot_pct']:.2f} %)" for k in more)
            + ";\n  the [robustness study](#the-shipped-studies) shows it over many valves.\n")


# --------------------------------------------------------------------------- the FMUs in other tools

def gcc_commands() -> str:
    """The one-line gcc commands that rebuild each FMU's binary from its ``sources/`` (FMI 2.0)."""
    from grindfmu.build_tools.export import c_fmu, python_fmu
    from grindfmu.fmu_src.registry import MODELS
    lines = []
    for runtime, module in (("embedded-Python runtime", python_fmu), ("C twin", c_fmu)):
        for model in MODELS:
            lines += [f"{model}, {runtime}:", "", "```bash", module.gcc_command(model), "```", ""]
    return "\n".join(lines[:-1]) + "\n"


def connections() -> str:
    """The closed loop's wiring: the FMU-to-FMU connections and the experiment inputs."""
    from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS, EXPERIMENT_INPUTS, STEP_ORDER
    lines = ["| from | to |", "|---|---|"]
    lines += [f"| `{c.source}.{c.source_variable}` | `{c.target}.{c.target_variable}` |" for c in CONNECTIONS]
    lines += [f"| the experiment's `{signal}` | " + ", ".join(f"`{t}.{v}`" for t, v in targets) + " |"
              for signal, targets in EXPERIMENT_INPUTS.items()]
    names = ", ".join(f"`{c}` is `{m}.fmu`" for c, m in COMPONENTS.items())
    return "\n".join(lines) + f"\n\n{names}. Gauss-Seidel order: " + ", then ".join(f"`{c}`" for c in STEP_ORDER) \
        + ".\n"


def switches() -> str:
    """The switches of the controller and the plant: the FMU's start value, how ``grindfmu run`` changes it, and what
    it does."""
    from grindfmu.build_tools.experiments.run import PAPER, PLANNERS, SENSOR_NOISE
    from grindfmu.fmu_src.registry import SPECS
    variables = {prefix: {v.name: v for v in SPECS[model].variables}
                 for prefix, model in (("controller", "GrindingController"), ("plant", "PneumaticPlant"))}

    def literal(v, value):
        if v.type == "Enumeration":
            return f"`{v.enum[value]}`"
        if v.type == "String":
            return f'`"{value}"`'
        return f"`{str(value).lower() if v.type == 'Boolean' else f'{value:g}'}`"

    def start(prefix, name):
        v = variables[prefix][name]
        return literal(v, v.start)

    def enum(prefix, name, index):
        return f"`{variables[prefix][name].enum[index]}`"
    (switch, paper), = PAPER.items()
    rows = [("`controller.planner_model`", start("controller", "planner_model"),
             f'`--planner static` (`"{PLANNERS["static"]}"`), `--planner FILE.json`',
             f'the inverse hysteresis model: `"{PLANNERS["drnn-pi"]}"` is the shipped dRNN-PI, the paper\'s planner, '
             '`""` the static line p = (F + F_0)/A'),
            (f"`controller.{switch}`", start("controller", switch),
             f"`--paper` ({literal(variables['controller'][switch], paper)})",
             "the paper's exact configuration: the reference planned as it comes (not shaped) and the force trim "
             "off, open loop in force; by default the reference is shaped and the trim, a PI loop on the measured "
             "contact force, runs with the tuned gains of its `force_trim_*` parameters"),
            ("`controller.tracker`", start("controller", "tracker"), "`--tracker`",
             "the pressure tracker: " + ", ".join(f"`{e}`" for e in variables["controller"]["tracker"].enum)),
            ("`controller.angle_compensation`", start("controller", "angle_compensation"),
             "`--set angle_compensation=false`",
             "plan gravity at the input `angle` (off: as if the tool pointed down)")]
    rows += [(f"`plant.{k}`", start("plant", k), f"`--sensor-noise` ({enum('plant', k, v)})",
              "Gaussian noise on the measured `pressure` and `force`") for k, v in SENSOR_NOISE.items()]
    rows += [("`plant.contact_mode`", start("plant", "contact_mode"), "(`grindfmu record`: "
              f"{enum('plant', 'contact_mode', 1)})", "a compliant workpiece, or the stiff load cell of the "
              "identification bench"),
             ("`plant.equilibrium_start`", start("plant", "equilibrium_start"), "`--set plant.equilibrium_start=false`",
              "start at rest touching the work with zero force (off: at `initial_pressure`)")]
    lines = ["| parameter | FMU start value | in `grindfmu run` | what it changes |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def paper_start_values() -> dict[str, dict[str, object]]:
    """Component -> the start values that change the FMUs into the paper's exact configuration."""
    from grindfmu.build_tools.experiments.run import PAPER
    return {"controller": dict(PAPER), "plant": {}}


def _python(value) -> str:
    """A Python literal, strings in double quotes."""
    return json.dumps(value) if isinstance(value, str) else repr(value)


def fmpy_master() -> str:
    """A complete FMU2Slave master of the two FMUs on the 40 N step, at the FMUs' start values."""
    paper = "{" + ", ".join(f'"{k}": {_python(v)}' for k, v in paper_start_values()["controller"].items()) + "}"
    body = f'''```python
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMU_DIR = "out/fmus"  # grindfmu build --out out/fmus
STEP, STOP = 1e-3, 2.0  # communication step (a multiple of the controller's T) and stop time [s]
# start values to change by component, set before initialization; the FMUs' own are the recommended
# configuration, and {{"controller": {paper}}} is the paper's exact one
START = {{"controller": {{}}, "plant": {{}}}}


def open_fmu(model, component):
    """Instantiate one FMU, set its start values and enter initialization mode."""
    path = f"{{FMU_DIR}}/{{model}}.fmu"
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=component)
    variables = {{v.name: v for v in md.modelVariables}}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    setters = {{"Real": fmu.setReal, "Integer": fmu.setInteger, "Enumeration": fmu.setInteger,
               "Boolean": fmu.setBoolean, "String": fmu.setString}}
    for name, value in START[component].items():  # parameters before initialization
        setters[variables[name].type]([variables[name].valueReference], [value])
    fmu.enterInitializationMode()
    return fmu, {{name: v.valueReference for name, v in variables.items()}}


controller, c = open_fmu("GrindingController", "controller")
plant, p = open_fmu("PneumaticPlant", "plant")
angle = 0.0  # [rad], the tool pointing down; an input of both FMUs

# initialization: the plant first (it starts at rest on the work at its inputs), then the controller
plant.setReal([p["angle"]], [angle])
plant.exitInitializationMode()
pressure, force = plant.getReal([p["pressure"], p["force"]])
controller_inputs = [c["force_ref"], c["angle"], c["pressure"], c["force"]]
controller.setReal(controller_inputs, [0.0, angle, pressure, force])
controller.exitInitializationMode()

for k in range(round(STOP / STEP)):  # Gauss-Seidel: the controller, then the plant with its new voltage
    t = k * STEP
    force_ref = 40.0 if t > 0.0 else 0.0  # case 1, the 40 N step [N]
    controller.setReal(controller_inputs, [force_ref, angle, pressure, force])
    controller.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
    (voltage,) = controller.getReal([c["voltage"]])
    plant.setReal([p["voltage"], p["angle"]], [voltage, angle])
    plant.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
    pressure, force = plant.getReal([p["pressure"], p["force"]])

print(f"contact force at {{STOP:g}} s: {{force:.2f}} N")
for fmu in (controller, plant):
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(fmu.unzipDirectory, ignore_errors=True)
```'''
    return body + "\n"


def omsimulator_script() -> str:
    """The same closed loop in OMSimulator's Python API, at the FMUs' start values (not run here)."""
    from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS
    setters = {str: "setString", bool: "setBoolean", int: "setInteger", float: "setReal"}
    lines = ["```python", "from OMSimulator import OMSimulator", "", "oms = OMSimulator()",
             'oms.newModel("loop")', 'oms.addSystem("loop.root", oms.system_wc)  # weakly coupled: co-simulation FMUs']
    lines += [f'oms.addSubModel("loop.root.{c}", "out/fmus/{m}.fmu")' for c, m in COMPONENTS.items()]
    lines += [f'oms.addConnection("loop.root.{x.source}.{x.source_variable}", '
              f'"loop.root.{x.target}.{x.target_variable}")' for x in CONNECTIONS]
    lines += ['oms.setFixedStepSize("loop.root", 1e-3)', 'oms.setStopTime("loop", 2.0)',
              'oms.setResultFile("loop", "loop.mat")', 'oms.instantiate("loop")']
    lines += [f'# oms.{setters[type(v)]}("loop.root.{c}.{k}", {_python(v)})  # the paper\'s configuration'
              for c, values in paper_start_values().items() for k, v in values.items()]
    lines += ['oms.initialize("loop")',
              'oms.setReal("loop.root.controller.force_ref", 40.0)  # the step, after initialization',
              'oms.simulate("loop")', 'oms.terminate("loop")', 'oms.delete("loop")', "```"]
    return "\n".join(lines) + "\n"


#: the references of :func:`reference_shapes`: name -> force_ref(t) [N]
REFERENCE_SHAPES = {
    "step at t > 0": lambda t: 40.0 if t > 0.0 else 0.0,
    "40 N from t = 0": lambda t: 40.0,
    "0.2 s ramp from t = 0": lambda t: 40.0 * min(max(t, 0.0) / 0.2, 1.0),
}
#: the configurations of :func:`reference_shapes`: name -> (label, controller start values over the FMU's)
REFERENCE_CONFIGS = {"fmu": "the FMU's start values (`grindfmu run`'s defaults)", "paper": "the paper's configuration"}


@functools.cache
def reference_runs() -> dict[tuple[str, str], float]:
    """(configuration, reference) -> the contact force at the end of a 2 s run [N] (plain-Python loop).

    The configurations: the FMU's start values; the paper's (the force trim off).
    """
    from grindfmu.build_tools.experiments.cases import Case
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    settings = SimulationSettings(engine="python")
    configs = {"fmu": {}, "paper": paper_start_values()["controller"]}
    out = {}
    for config, values in configs.items():
        for name, shape in REFERENCE_SHAPES.items():
            run = run_case(Case(name, name, 2.0, shape), settings=settings, controller_values=values)
            out[(config, name)] = run.series["force"][-1]
    return out


def reference_shapes() -> str:
    """The end of the 40 N step in two configurations and for three ways the reference arrives."""
    runs = reference_runs()
    paper = ", ".join(f"`{k} = {str(v).lower()}`" for k, v in paper_start_values()["controller"].items())
    labels = {"fmu": REFERENCE_CONFIGS["fmu"], "paper": f"{REFERENCE_CONFIGS['paper']} ({paper})"}
    lines = ["| start values | " + " | ".join(REFERENCE_SHAPES) + " |", "|---" * (1 + len(REFERENCE_SHAPES)) + "|"]
    lines += [f"| {label} | " + " | ".join(f"{runs[(key, name)]:.2f} N" for name in REFERENCE_SHAPES) + " |"
              for key, label in labels.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- values inside sentences

def _framework_constant(name: str) -> str:
    header = (ROOT / "fmu_src" / "runtime" / "framework.h").read_text(encoding="utf-8")
    return re.search(rf"#define {name} (\S+)", header).group(1)


def _batching() -> tuple[int, int, int]:
    """(tasks per worker, fewest, most samples per batch) of a sweep, from ``default_batch_size``."""
    from grindfmu.build_tools.sweep.run import default_batch_size
    sizes = [default_batch_size(n, w) for w in (1, 2, 8) for n in range(4 * w, 400)]
    per_worker = {round(n / (default_batch_size(n, w) * w)) for w in (1, 2, 8) for n in (16 * w, 40 * w, 64 * w)}
    if len(per_worker) != 1:
        raise ValueError(f"default_batch_size gives {sorted(per_worker)} tasks per worker")
    return per_worker.pop(), min(sizes), max(sizes)


def _experiments_counts() -> dict[str, int]:
    import inspect

    from grindfmu.build_tools.experiments.cases import CASES
    from grindfmu.build_tools.report.experiments_report import run_experiments
    from grindfmu.build_tools.report.identification_report import SEEDS, VARIANTS
    from grindfmu.fmu_src.controller.trackers import TRACKERS
    return {"cases": len(CASES), "trackers": len(TRACKERS),
            "variants": inspect.signature(run_experiments).parameters["variants"].default,
            "cylinders": len(VARIANTS), "seeds": len(SEEDS), "fits": 3 * (1 + len(VARIANTS) * len(SEEDS))}


def _plant(name: str) -> float:
    from grindfmu.fmu_src.plant.model import PlantParams
    return getattr(PlantParams(), name)


def start_pressure() -> float:
    """The default plant's initial pressure at angle 0: ``(F_0 - m g) / A`` [bar]."""
    from grindfmu.fmu_src.plant.model import PlantParams
    P = PlantParams()
    return (P.f_0 - (P.m0 + P.m_l) * P.g) / P.area / 1e5


def _tuning(name: str):
    from grindfmu.build_tools.experiments import tuning
    return getattr(tuning, name)


def _metrics(name: str):
    from grindfmu.build_tools.experiments import metrics
    return getattr(metrics, name)


def _ident(module: str, name: str):
    import importlib
    return getattr(importlib.import_module(f"grindfmu.build_tools.identification.{module}"), name)


def _word(n: int) -> str:
    return ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")[n]


def _one_setting(name: str) -> str:
    """A setting the dRNN-PI's search holds fixed (every candidate has the same)."""
    (value,) = {c[name] for c in _ident("search", "candidates")("drnn-pi")}
    return str(value)


def _force_range() -> tuple[float, float]:
    from grindfmu.build_tools.identification.recording import force_range
    from grindfmu.fmu_src.plant.model import PlantParams
    return force_range(PlantParams())


def _step_tolerance() -> float:
    from grindfmu.fmu_src.controller.slave import STEP_TOLERANCE
    return STEP_TOLERANCE


def _retries() -> int:
    import inspect

    from grindfmu.build_tools.sweep.run import run_sweep
    return inspect.signature(run_sweep).parameters["retries"].default


#: value name -> its text, for the names that are not a start value (``controller.X``, ``plant.X``)
def _adaptation():
    from grindfmu.fmu_src.controller import adaptation
    return adaptation


def _cases():
    from grindfmu.build_tools.experiments import cases
    return cases


VALUES: dict[str, Callable[[], str]] = {
    "valve.omega_n": lambda: f"{math.sqrt(_plant('c')):g}",
    "valve.zeta": lambda: f"{_plant('b') / (2 * math.sqrt(_plant('c'))):g}",
    "valve.gain": lambda: f"{_plant('a') / _plant('c'):g}",
    "plant.start_pressure": lambda: f"{start_pressure():.3f}",
    "plant.substeps": lambda: f"{1e-3 / _plant('internal_step'):g}",
    "planner.turnover": lambda: _num(2 * start_values()["controller"]["friction_band"]),
    "adaptation.force_jump": lambda: _num(_adaptation().FORCE_JUMP),
    "adaptation.stuck_pressure": lambda: _num(_adaptation().STUCK_PRESSURE),
    "adaptation.snapshot": lambda: str(_adaptation().SNAPSHOT_SAMPLES),
    "adaptation.scale": lambda: _num(_adaptation().FORCE_SCALE),
    "commission.drive": lambda: _num(_cases().COMMISSION_TIME),
    "commission.range": lambda: "–".join(_num(x) for x in _cases().COMMISSION_RANGE),
    "commission.total": lambda: _num(_cases().COMMISSION.stop_time),
    "tracker.smooth_rate": lambda: f"{math.ceil(smooth_reference_rate()):d}",
    "metrics.settling_pct": lambda: _num(_metrics("SETTLING_BAND") * 100),
    "metrics.final_pct": lambda: _num(_metrics("FINAL_FRACTION") * 100),
    "metrics.kick_ms": lambda: _num(_metrics("KICK_WINDOW_S") * 1e3),
    "metrics.skip_s": lambda: _num(_metrics("DEFAULT_SKIP_S")),
    "metrics.reversal_V": lambda: _num(_metrics("REVERSAL_THRESHOLD_V")),
    "metrics.pressure_band_bar": lambda: _num(_metrics("PRESSURE_RECOVERY_BAND_BAR")),
    "metrics.force_band_N": lambda: _num(_metrics("FORCE_RECOVERY_BAND_N")),
    "tuning.spread_pct": lambda: _num(_tuning("SPREAD") * 100),
    "tuning.corners": lambda: str(len(_tuning("corner_plants")())),
    "tuning.force_dip_pct": lambda: _num(_tuning("PSMC_FORCE_DIP_PCT")),
    "tuning.trim_tv": lambda: _num(_tuning("TRIM_TV_RATIO")),
    "tuning.trim_tv_noise": lambda: _num(_tuning("TRIM_TV_RATIO_NOISE")),
    "tuning.trim_error": lambda: _num(_tuning("TRIM_ERROR")),
    "tuning.trim_error_noise": lambda: _num(_tuning("TRIM_ERROR_NOISE")),
    "tuning.pid_kd_max": lambda: _num(max(_tuning("PSMC_GRID")["kd"])),
    "tuning.step_pressure_pct": lambda: _num(_tuning("STEP_LIMITS")["pressure"]),
    "tuning.step_force_pct": lambda: _num(_tuning("STEP_LIMITS")["force"]),
    "tuning.shaper_plant_pct": lambda: _num(max(_tuning("SHAPER_PLANT_LIMITS").values())),
    **{f"tuning.limit.{k}": (lambda k=k: _num(_tuning("PSMC_LIMITS")[k]))
       for k in ("pressure_overshoot_pct", "corner_overshoot_pct", "force_overshoot_pct", "voltage_kick_V",
                 "rise_vs_pd", "pressure_recovery_time_s", "corner_rms_ratio")},
    "ident.rate_units": lambda: _word(len(_ident("training_record", "RATE_TIME_CONSTANTS"))),
    "ident.level_units": lambda: _word(len(_ident("training_record", "LEVEL_BIASES"))),
    "ident.tau_first_ms": lambda: _num(round(1e3 * _ident("training_record", "RATE_TIME_CONSTANTS")[0], 6)),
    "ident.tau_last_ms": lambda: _num(round(1e3 * _ident("training_record", "RATE_TIME_CONSTANTS")[-1], 6)),
    "ident.folds": lambda: str(_ident("training_record", "FOLDS")),
    "ident.fold_block_s": lambda: _num(_ident("training_record", "FOLD_BLOCK")),
    "ident.ridge_low": lambda: f"{min(_ident('search', 'RIDGES')):g}",
    "ident.ridge_high": lambda: f"{max(_ident('search', 'RIDGES')):g}",
    "ident.operators": lambda: _one_setting("n_operators"),
    "ident.centres": lambda: _one_setting("n_centers"),
    "ident.train_rate_max": lambda: _num(_ident("recording", "TRAIN_RATE_MAX")),
    "ident.skip_s": lambda: _num(_ident("data", "SKIP")),
    "ident.range_low": lambda: _num(_force_range()[0]),
    "ident.range_high": lambda: _num(_force_range()[1]),
    "experiments.cases": lambda: str(_experiments_counts()["cases"]),
    "experiments.trackers": lambda: str(_experiments_counts()["trackers"]),
    "experiments.variants": lambda: str(_experiments_counts()["variants"]),
    "experiments.cylinders": lambda: str(_experiments_counts()["cylinders"]),
    "experiments.seeds": lambda: str(_experiments_counts()["seeds"]),
    "experiments.fits": lambda: str(_experiments_counts()["fits"]),
    "runtime.fmu_states": lambda: _framework_constant("MAX_FMU_STATES"),
    "controller.step_tolerance": lambda: f"{_step_tolerance():g}",
    "sweep.tasks_per_worker": lambda: str(_batching()[0]),
    "sweep.batch_min": lambda: str(_batching()[1]),
    "sweep.batch_max": lambda: str(_batching()[2]),
    "sweep.retries": lambda: str(_retries()),
}

_SCALES = {"": 1.0, "ms": 1e3, "pct": 100.0}


def value(name: str) -> str:
    """The text of an inline value (see the module's docstring); KeyError for an unknown name."""
    base, _, unit = name.partition("@")
    prefix, _, key = base.partition(".")
    if base in VALUES:
        text = VALUES[base]()
    elif prefix in ("controller", "plant"):
        start = start_values()[prefix][key]
        if isinstance(start, bool):
            text = str(start).lower()
        else:
            text = _num(start * _SCALES[unit]) if isinstance(start, float) else str(start)
    else:
        raise KeyError(f"unknown value {name!r}")
    return text


# --------------------------------------------------------------------------- the pages

#: block name -> function that writes its Markdown
BLOCKS: dict[str, Callable[[], str]] = {
    "controller-ports": _ports("GrindingController"),
    "controller-parameters": _parameters("GrindingController"),
    "plant-ports": _ports("PneumaticPlant"),
    "plant-parameters": _parameters("PneumaticPlant"),
    "variability": variability,
    "cli": cli_reference,
    "readme-step": lambda: readme_step(recorded()),
    "findings": lambda: experiment2_findings(recorded()),
    "findings-notes": lambda: findings_notes(recorded()),
    "cases": cases_table,
    "commissioning": commissioning_table,
    "classic-psmc": lambda: classic_psmc(recorded()),
    "valve-sensitivity": valve_sensitivity,
    "identification": lambda: identification_findings(recorded()),
    "study-files": study_files,
    "studies": lambda: studies_findings(_study_results()),
    "sweep-bench": lambda: sweep_benchmark_findings(_load(BENCH_SWEEP)),
    "gcc-commands": gcc_commands,
    "connections": connections,
    "switches": switches,
    "reference-shapes": reference_shapes,
    "fmpy-master": fmpy_master,
    "omsimulator": omsimulator_script,
}

_BLOCK = re.compile(r"(<!-- generated:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- end:(?P=name) -->)", re.S)
_VALUE = re.compile(r"(<!--v:(?P<name>[\w.@-]+)-->)(?P<body>[^<\n]*)(<!--/v-->)")


def render(text: str, blocks: dict[str, Callable[[], str]] = BLOCKS) -> str:
    """``text`` with every generated block and value it holds rewritten (unknown names raise KeyError)."""
    text = _BLOCK.sub(lambda m: m.group(1) + blocks[m.group("name")]() + m.group(4), text)
    return _VALUE.sub(lambda m: m.group(1) + value(m.group("name")) + m.group(4), text)


def block_names(text: str) -> list[str]:
    """The names of the generated blocks in ``text``, in order."""
    return [m.group("name") for m in _BLOCK.finditer(text)]


def value_names(text: str) -> list[str]:
    """The names of the inline values in ``text``, in order."""
    return [m.group("name") for m in _VALUE.finditer(text)]


def draw_figure(target: Path = FIGURE, *, engine: str = "fmu") -> Path:
    """Run ``grindfmu run --case step`` and copy its PNG to ``target``."""
    from grindfmu.build_tools.cli import main as cli
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        if cli(["run", "--case", "step", "--engine", engine, "--out", tmp, "--quiet"]) != 0:
            raise RuntimeError("grindfmu run --case step failed")
        (png,) = Path(tmp).glob("step_*.png")
        shutil.copyfile(png, target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python docs/generate.py", description=__doc__.split("\n")[0])
    parser.add_argument("--figure", action="store_true", help=f"also redraw {FIGURE.relative_to(ROOT)}")
    args = parser.parse_args(argv)
    from grindfmu.build_tools.files import write_text
    for page in pages():
        text = page.read_text(encoding="utf-8")
        fresh = render(text)
        if fresh != text:
            write_text(page, fresh)
            print(f"wrote {page.relative_to(ROOT)}")
    if args.figure:
        print(f"wrote {draw_figure().relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
