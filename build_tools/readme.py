"""The README's generated sections: tables and figures that come from the code, kept in sync by a test.

A generated section sits between ``<!-- generated:NAME -->`` and ``<!-- end:NAME -->``.
``python -m grindfmu.build_tools.readme`` rewrites every section of README.md from :data:`SECTIONS`;
``tests/test_readme.py`` fails when one is stale, so the README cannot drift from the spec. The
findings of Experiments 1 and 2 come from :data:`FINDINGS`, a copy of the ``summary.json`` that
``grindfmu experiments`` writes; those of the shipped studies from :data:`STUDY_RESULTS`, their
results tables; the sweep's speed from :data:`BENCH_SWEEP`, a recorded run of
``grindfmu bench --sweep --json`` (speed is measured, never tested). ``build_tools/data/README.md``
gives the commands that regenerate them.
"""
from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

from grindfmu.build_tools.export.cache import RUNTIMES
from grindfmu.build_tools.files import write_text
from grindfmu.fmu_src.controller.interface import CONTROLLER
from grindfmu.fmu_src.plant.interface import PLANT
from grindfmu.modeldescription import ports_markdown

README = Path(__file__).resolve().parents[1] / "README.md"
#: the metrics of every run of ``grindfmu experiments`` (its ``summary.json``), from which the README's
#: findings are written; tests/test_readme.py reruns the cases it cites and compares at the stated precision
FINDINGS = Path(__file__).resolve().parent / "data" / "experiments_summary.json"
#: the results tables of the shipped studies at full size (``grindfmu sweep FILE --workers 2 --format csv``, fmu
#: engine): sweep file -> its ``results.csv``; the README's findings of the studies come from them
STUDY_RESULTS = {name: Path(__file__).resolve().parent / "data" / f"{name.removesuffix('.toml')}_results.csv"
                 for name in ("sweep_robustness.toml", "sweep_gain_map.toml")}
#: the last line of ``grindfmu bench --sweep --json``, one recorded run: the README's sweep speeds come from it
BENCH_SWEEP = Path(__file__).resolve().parent / "data" / "bench_sweep.json"


def _load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def _findings() -> str:
    from grindfmu.build_tools.report.experiments_report import readme_findings
    return readme_findings(_load(FINDINGS))


def identification_findings(summary: dict) -> str:
    """The README's paragraph on Experiment 1, from the ``experiment1`` figures of a ``summary.json``.

    Every figure is formatted at the precision the README states it: RMSEs to 0.1 mbar, reductions to
    0.1 %, ratios to 0.001, fit times to 0.1 s. The fitted figures move across BLAS kernels and SIMD levels by
    :data:`~build_tools.identification.table1.MEASURED_SPREAD_BAR`, far below those precisions.
    """
    from grindfmu.build_tools.identification.table1 import FIT_SPREAD_BAR, MEASURED_SPREAD_BAR
    from grindfmu.build_tools.report.experiments_report import EXPERIMENT1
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


def _study_results() -> dict[str, list[dict]]:
    from grindfmu.build_tools.sweep.run import read_results
    return {name: read_results(path) for name, path in STUDY_RESULTS.items()}


def _signed(x: float) -> str:
    return f"{x:+.2f}".replace("-", "−")


def studies_findings(results: dict[str, list[dict]]) -> str:
    """The README's findings of the two shipped studies, from their results tables (``read_results`` rows).

    The pass counts, extremes, medians and Spearman's rho are those ``summary.md`` reports
    (:func:`build_tools.sweep.report.pass_rates`, :func:`~build_tools.sweep.report.rank_correlations`).
    """
    import numpy as np

    from grindfmu.build_tools.sweep.file import read_sweep
    from grindfmu.build_tools.sweep.report import EXAMPLES, pass_rates, rank_correlations

    robust_sweep, gain_sweep = (read_sweep(EXAMPLES / name) for name in STUDY_RESULTS)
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
    default = [r for r in grid if math.isclose(r["controller.lambda"], 0.03) and math.isclose(r["controller.kp"], 15.0)]
    if len(default) != 1:
        raise ValueError("the gain map's table has no point at the defaults")
    d = default[0]
    fast = [r for r in grid if math.isclose(r["controller.lambda"], 0.02)]
    slow = [r for r in grid if math.isclose(r["controller.lambda"], 0.1)]
    chirp = col(grid, "chirp.max_abs_force_error_N")
    over, rise = col(fast, "step.force_overshoot_pct"), col(slow, "step.rise_time_s") * 1e3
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
        "  static valve gain `a/c`, which the PSMC's feedforward of the holding voltage assumes; a",
        "  valve 10 % more sensitive than `valve_gain` gives 0.8 % pressure overshoot, 20 % gives",
        "  1.6 %. The classic PSMC (`tracker = classic_psmc`) has no such feedforward and rises far more",
        "  slowly (see the model section); the 2-DOF PSMC's median rise time over the cylinders is",
        f"  {np.median(col(rows, 'rise_time_s')) * 1e3:.0f} ms. Only {k_f} of {n} ({100 * k_f / n:.1f} %) end the "
        f"step within ±{f_band:g} N of 40 N. The static planner assumes the nominal",
        "  piston area and preload; those two decide the force error (ρ "
        f"{_signed(ss['plant.area'])} and {_signed(ss['plant.f_0'])}). On a",
        "  cylinder whose area and preload are not known, the force must be fed back (the force trim).",
        f"- **Gain map.** {g_pass['all limits']} of {len(grid)} points meet both limits (force overshoot ≤ "
        f"{g_over:g} %, chirp error ≤ {g_chirp:g} N,",
        "  with the trim on). The defaults (`lambda` = 30 ms, `kp` = 15) give "
        f"{d['step.force_overshoot_pct']:.1f} % force overshoot",
        f"  (the trim's integral at the end of the rise), a {d['step.rise_time_s'] * 1e3:.0f} ms rise and "
        f"{d['chirp.max_abs_force_error_N']:.1f} N on the chirp. With",
        f"  `lambda` = 20 ms the step overshoots by {over.min():.1f} to {over.max():.1f} %; with 100 ms it rises "
        f"in {rise.min():.0f} to {rise.max():.0f} ms.",
        f"  The chirp's error is {chirp.min():.1f} to {chirp.max():.1f} N on every point: with the trim on, the",
        "  force loop, not the pressure tracker's gains, sets it."]) + "\n"


def sweep_benchmark_findings(result: dict) -> str:
    """The README's table and paragraph on the sweep's speed, from one run of ``grindfmu bench --sweep --json``."""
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


def _ports(spec) -> Callable[[], str]:
    return lambda: ports_markdown(spec, causality=("input", "output"))


def _parameters(spec) -> Callable[[], str]:
    return lambda: ports_markdown(spec, causality="parameter")


#: section name -> function that writes its Markdown
SECTIONS: dict[str, Callable[[], str]] = {
    "controller-ports": _ports(CONTROLLER),
    "controller-parameters": _parameters(CONTROLLER),
    "plant-ports": _ports(PLANT),
    "plant-parameters": _parameters(PLANT),
    "findings": _findings,
    "identification": lambda: identification_findings(_load(FINDINGS)),
    "studies": lambda: studies_findings(_study_results()),
    "sweep-bench": lambda: sweep_benchmark_findings(_load(BENCH_SWEEP)),
}

_PATTERN = re.compile(r"(<!-- generated:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- end:(?P=name) -->)", re.S)


def render(text: str, sections: dict[str, Callable[[], str]] = SECTIONS) -> str:
    """``text`` with every generated section it holds rewritten (unknown names raise KeyError)."""
    return _PATTERN.sub(lambda m: m.group(1) + sections[m.group("name")]() + m.group(4), text)


def section_names(text: str) -> list[str]:
    """The names of the generated sections in ``text``, in order."""
    return [m.group("name") for m in _PATTERN.finditer(text)]


def main(path: str | Path = README) -> int:
    """Rewrite the generated sections of the README in place."""
    path = Path(path)
    write_text(path, render(path.read_text(encoding="utf-8")))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
