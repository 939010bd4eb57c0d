"""A sweep's summary.md and plots, and the shipped studies' section of the experiments report.

From the rows of the results table:

* **pass rates** against the sweep file's ``[limits]``, over all samples: a failed
  sample, or a metric that is NaN (a rise time never reached), does not pass;
* **percentiles** of each metric over the samples that ran;
* **rank correlations**: Spearman's rho of every varied numeric parameter with every
  metric, over the samples that ran. The most sensitive parameter of a metric is the
  one with the largest ``|rho|``;
* the **worst samples** of each limited metric (of each metric, without limits);
* plots: ``histograms.png`` (one panel per metric, limits as dashed lines),
  ``scatter.png`` (each metric against its most sensitive parameter),
  ``tornado.png`` (rho of each parameter, per metric, largest on top) and, for a
  study on a two-axis grid, ``grid_map.png`` (each metric over the grid, the mean of
  the replicates at each point).
"""
from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator
from scipy.stats import spearmanr

from grindfmu.build_tools.files import write_text
from grindfmu.build_tools.report.plots import save_png, subplots
from grindfmu.build_tools.sweep.file import Sweep, read_sweep
from grindfmu.build_tools.sweep.run import SweepOutcome, run_sweep

PERCENTILES = (5, 50, 95)
WORST = 3  #: worst samples listed per metric
#: the shipped sweep files: the folder ``examples`` beside ``build_tools``, in the source tree and installed
#: (as ``grindfmu.examples``)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: the shipped studies of the experiments report: title -> (sweep file, samples in the report)
STUDIES = {"Robustness of the default PSMC over ±20 % plant tolerances": ("sweep_robustness.toml", 16),
           "Gain map of λ × kp: step force overshoot and chirp error": ("sweep_gain_map.toml", None)}


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, (bool, int)):
        return str(x)
    return f"{x:.4g}"


def _values(rows: Sequence[dict], column: str, *, ok_only: bool = True) -> np.ndarray:
    return np.array([float(r[column]) for r in rows if not ok_only or r["status"] == "ok"], dtype=float)


def passes(row: dict, column: str, limit: tuple) -> bool:
    """Whether a row's metric is within a (min, max) limit; a failed row or NaN does not pass."""
    if row["status"] != "ok":
        return False
    x = float(row[column])
    lo, hi = limit
    return not math.isnan(x) and (lo is None or x >= lo) and (hi is None or x <= hi)


def _limit_text(limit: tuple) -> str:
    lo, hi = limit
    if lo is not None and hi is not None:
        return f"{lo:g} … {hi:g}"
    return f"≤ {hi:g}" if hi is not None else f"≥ {lo:g}"


def pass_rates(sweep: Sweep, rows: Sequence[dict]) -> list[tuple[str, str, int, int]]:
    """(metric, limit text, passing samples, samples) per limit, then all limits together."""
    n = len(rows)
    out = [(m, _limit_text(lim), sum(passes(r, m, lim) for r in rows), n) for m, lim in sweep.limits.items()]
    if len(sweep.limits) > 1:
        out.append(("all limits", "", sum(all(passes(r, m, lim) for m, lim in sweep.limits.items())
                                         for r in rows), n))
    return out


def numeric_parameters(sweep: Sweep, rows: Sequence[dict]) -> list[str]:
    """The varied parameters with numeric values that change between the rows that ran."""
    out = []
    for p in sweep.parameters:
        if p.variable.type in ("String", "Boolean"):
            continue
        x = _values(rows, p.name)
        if len(x) > 1 and np.ptp(x) > 0:
            out.append(p.name)
    return out


def rank_correlations(sweep: Sweep, rows: Sequence[dict]) -> dict[str, dict[str, float]]:
    """Spearman's rho: metric -> parameter -> rho (NaN with fewer than 3 usable samples)."""
    params = numeric_parameters(sweep, rows)
    ok = [r for r in rows if r["status"] == "ok"]
    out = {}
    for m in sweep.metrics:
        y = _values(ok, m)
        keep = np.isfinite(y)
        out[m] = {}
        for p in params:
            x = _values(ok, p)[keep]
            if keep.sum() < 3 or np.ptp(y[keep]) == 0 or np.ptp(x) == 0:
                out[m][p] = math.nan
            else:
                out[m][p] = float(spearmanr(x, y[keep]).statistic)
    return out


def most_sensitive(rho: dict[str, float]) -> str | None:
    """The parameter with the largest |rho| (None if none is defined)."""
    finite = {p: abs(r) for p, r in rho.items() if not math.isnan(r)}
    return max(finite, key=finite.get) if finite else None


def pass_table(sweep: Sweep, rows: Sequence[dict]) -> list[str]:
    lines = ["| metric | limit | pass | rate |", "|---|---|---|---|"]
    for metric, limit, k, n in pass_rates(sweep, rows):
        lines.append(f"| {metric} | {limit} | {k} / {n} | {100.0 * k / n if n else math.nan:.1f} % |")
    return lines


def percentile_table(sweep: Sweep, rows: Sequence[dict]) -> list[str]:
    head = " | ".join(f"p{q}" for q in PERCENTILES)
    lines = [f"| metric | samples | min | {head} | max | mean |", "|---|" + "---|" * (4 + len(PERCENTILES))]
    for m in sweep.metrics:
        x = _values(rows, m)
        x = x[np.isfinite(x)]
        if len(x):
            stats = [x.min(), *np.percentile(x, PERCENTILES), x.max(), x.mean()]
        else:
            stats = [math.nan] * (3 + len(PERCENTILES))
        lines.append(f"| {m} | {len(x)} | " + " | ".join(_fmt(float(s)) for s in stats) + " |")
    return lines


def correlation_table(sweep: Sweep, rows: Sequence[dict], rho=None) -> list[str]:
    rho = rho if rho is not None else rank_correlations(sweep, rows)
    params = numeric_parameters(sweep, rows)
    if not params:
        return ["No numeric parameter varies between the samples that ran."]
    lines = ["| parameter | " + " | ".join(sweep.metrics) + " |", "|---|" + "---|" * len(sweep.metrics)]
    for p in params:
        lines.append(f"| {p} | " + " | ".join(_fmt(rho[m][p]) for m in sweep.metrics) + " |")
    return lines


def worst_table(sweep: Sweep, rows: Sequence[dict]) -> list[str]:
    """The samples furthest on the wrong side of each limit (the largest of each metric without limits)."""
    ok = [r for r in rows if r["status"] == "ok"]
    params = [p.name for p in sweep.parameters]
    lines = ["| metric | limit | sample | value | " + " | ".join(params) + " |",
             "|---|---|---|---|" + "---|" * len(params)]
    targets = sweep.limits or {m: (None, math.inf) for m in sweep.metrics}
    for m, (lo, hi) in targets.items():
        finite = [r for r in ok if not math.isnan(float(r[m]))]
        nans = [r for r in ok if math.isnan(float(r[m]))]
        # NaN is the worst of all: the metric could not be computed (e.g. the force never rose)
        if lo is not None and hi is None:
            ranked = nans + sorted(finite, key=lambda r: float(r[m]))
        elif lo is None:
            ranked = nans + sorted(finite, key=lambda r: -float(r[m]))
        else:
            mid = 0.5 * (lo + hi)
            ranked = nans + sorted(finite, key=lambda r: -abs(float(r[m]) - mid))
        limit = _limit_text((lo, hi)) if sweep.limits else "–"
        for r in ranked[:WORST]:
            lines.append(f"| {m} | {limit} | {r['sample']} | {_fmt(float(r[m]))} | "
                         + " | ".join(_fmt(r[p]) for p in params) + " |")
    return lines


def failed_lines(rows: Sequence[dict], limit: int = 10) -> list[str]:
    failed = [r for r in rows if r["status"] != "ok"]
    if not failed:
        return ["None."]
    lines = ["| sample | worker | error |", "|---|---|---|"]
    lines += [f"| {r['sample']} | {r['worker'] or '–'} | {r['error'].replace('|', '/')} |" for r in failed[:limit]]
    if len(failed) > limit:
        lines.append(f"| … | | and {len(failed) - limit} more (see the table) |")
    return lines


# ------------------------------------------------------------------------------------ plots

def _grid_axes(n: int, width: float = 4.2, height: float = 3.2):
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig, axes = subplots(nrows, cols, figsize=(width * cols, height * nrows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _tidy(ax) -> None:
    """At most 5 x ticks, and a scale factor instead of long tick labels for small or large values."""
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.ticklabel_format(axis="both", style="sci", scilimits=(-3, 4), useOffset=False)
    ax.grid(True, alpha=0.3)


def _draw_limits(ax, sweep: Sweep, metric: str, data: np.ndarray, vertical: bool) -> str:
    """Dashed lines at a metric's limits that lie near the data; returns a note for those far off it."""
    data = data[np.isfinite(data)]
    if not len(data):
        return ""
    lo, hi = float(data.min()), float(data.max())
    span = (hi - lo) or abs(hi) or 1.0
    off = []
    for bound in sweep.limits.get(metric, ()):
        if bound is None:
            continue
        if lo - 0.5 * span <= bound <= hi + 0.5 * span:
            (ax.axvline if vertical else ax.axhline)(bound, color="tab:red", ls="--", lw=1.2)
        else:
            off.append(f"{bound:g}")
    return f" (limit {', '.join(off)} off the axis)" if off else ""


def plot_histograms(sweep: Sweep, rows: Sequence[dict], path: Path) -> Path:
    """One histogram per metric over the samples that ran; limits as dashed red lines."""
    fig, axes = _grid_axes(len(sweep.metrics))
    for ax, m in zip(axes, sweep.metrics):
        x = _values(rows, m)
        x = x[np.isfinite(x)]
        if len(x):
            ax.hist(x, bins=min(30, max(5, int(math.sqrt(len(x))) + 1)), color="tab:blue", alpha=0.8)
        note = _draw_limits(ax, sweep, m, x, vertical=True)
        title = m
        if m in sweep.limits:
            k = sum(passes(r, m, sweep.limits[m]) for r in rows)
            title += f"\n{_limit_text(sweep.limits[m])}: {k}/{len(rows)} pass{note}"
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("samples")
        _tidy(ax)
    fig.suptitle(f"{sweep.name}: {len(rows)} samples (dashed: acceptance limits)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def plot_scatter(sweep: Sweep, rows: Sequence[dict], rho: dict, path: Path) -> Path:
    """Each metric against its most sensitive parameter; samples outside a limit in red."""
    fig, axes = _grid_axes(len(sweep.metrics))
    ok = [r for r in rows if r["status"] == "ok"]
    for ax, m in zip(axes, sweep.metrics):
        p = most_sensitive(rho[m])
        if p is None:
            ax.text(0.5, 0.5, "no varying parameter\nor metric", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(m, fontsize=9)
            continue
        x, y = _values(ok, p), _values(ok, m)
        good = np.array([passes(r, m, sweep.limits[m]) for r in ok]) if m in sweep.limits else np.ones(len(ok), bool)
        ax.scatter(x[good], y[good], s=14, color="tab:blue")
        ax.scatter(x[~good], y[~good], s=14, color="tab:red")
        note = _draw_limits(ax, sweep, m, y, vertical=False)
        ax.set_xlabel(p)
        ax.set_ylabel(m, fontsize=8)
        ax.set_title(f"rho = {rho[m][p]:+.2f}{note}", fontsize=9)
        _tidy(ax)
    fig.suptitle(f"{sweep.name}: each metric against its most sensitive parameter "
                 "(red: outside its limit)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def plot_tornado(sweep: Sweep, rows: Sequence[dict], rho: dict, path: Path) -> Path:
    """Spearman's rho of each parameter with each metric, sorted by |rho| (largest on top)."""
    params = numeric_parameters(sweep, rows)
    fig, axes = _grid_axes(len(sweep.metrics), width=4.6, height=0.9 + 0.32 * max(1, len(params)))
    for ax, m in zip(axes, sweep.metrics):
        items = sorted(((p, rho[m][p]) for p in params if not math.isnan(rho[m][p])), key=lambda pr: abs(pr[1]))
        if items:
            names, values = zip(*items)
            ax.barh(range(len(items)), values, color=["tab:red" if v > 0 else "tab:blue" for v in values])
            ax.set_yticks(range(len(items)), [n.split(".", 1)[1] for n in names], fontsize=8)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlim(-1.0, 1.0)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel("Spearman rho")
        ax.grid(True, axis="x", alpha=0.3)
    fig.suptitle(f"{sweep.name}: rank correlation of each parameter with each metric", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def plot_grid_map(sweep: Sweep, rows: Sequence[dict], path: Path) -> Path:
    """Each metric over a two-axis grid (mean of the replicates at a point), values written in the cells."""
    (pa, pb) = sweep.grid
    va, vb = pa.values, pb.values
    fig, axes = _grid_axes(len(sweep.metrics), width=4.8, height=4.0)
    for ax, m in zip(axes, sweep.metrics):
        z = np.full((len(va), len(vb)), np.nan)
        for i, a in enumerate(va):
            for j, b in enumerate(vb):
                cell = [float(r[m]) for r in rows if r["status"] == "ok" and r[pa.name] == a and r[pb.name] == b]
                cell = [c for c in cell if not math.isnan(c)]
                if cell:
                    z[i, j] = float(np.mean(cell))
        image = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(image, ax=ax, shrink=0.85)
        for i in range(len(va)):
            for j in range(len(vb)):
                ok = m not in sweep.limits or (not math.isnan(z[i, j]) and passes(
                    {"status": "ok", m: z[i, j]}, m, sweep.limits[m]))
                ax.text(j, i, _fmt(z[i, j]) + ("" if ok else "*"), ha="center", va="center", fontsize=7,
                        color="w" if not math.isnan(z[i, j]) and z[i, j] < np.nanmean(z) else "k")
        ax.set_xticks(range(len(vb)), [_fmt(b) for b in vb], fontsize=8)
        ax.set_yticks(range(len(va)), [_fmt(a) for a in va], fontsize=8)
        ax.set_xlabel(f"{pb.name} [{pb.variable.unit or '-'}]")
        ax.set_ylabel(f"{pa.name} [{pa.variable.unit or '-'}]")
        ax.set_title(m + (f"\n(* outside {_limit_text(sweep.limits[m])})" if m in sweep.limits else ""), fontsize=9)
    fig.suptitle(f"{sweep.name}: metrics over the grid", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def write_plots(sweep: Sweep, rows: Sequence[dict], out_dir: Path, rho: dict) -> list[Path]:
    """The PNG plots of a sweep into ``out_dir``."""
    if not any(r["status"] == "ok" for r in rows):
        return []
    plots = [plot_histograms(sweep, rows, out_dir / "histograms.png")]
    if numeric_parameters(sweep, rows):
        plots += [plot_scatter(sweep, rows, rho, out_dir / "scatter.png"),
                  plot_tornado(sweep, rows, rho, out_dir / "tornado.png")]
    if len(sweep.grid) == 2:
        plots.append(plot_grid_map(sweep, rows, out_dir / "grid_map.png"))
    return plots


def _parameter_lines(sweep: Sweep) -> list[str]:
    lines = ["| parameter | unit | start | spec min … max | distribution |", "|---|---|---|---|---|"]
    for p in sweep.parameters:
        o = p.opts
        if p.distribution == "uniform":
            law = f"uniform {o['low']:.4g} … {o['high']:.4g}"
        elif p.distribution == "normal":
            law = f"normal, mean {o['mean']:.4g}, std {o['std']:.4g}, truncated to {o['tlow']:.4g} … {o['thigh']:.4g}"
        elif p.distribution == "lognormal":
            law = f"lognormal, median {o['median']:.4g}, sigma {o['sigma']:.4g}"
        else:
            law = f"{p.distribution} of " + ", ".join(_fmt(v) for v in p.values)
        v = p.variable
        lines.append(f"| {p.name} | {v.unit or '–'} | {_fmt(v.start)} | {_fmt(v.min)} … {_fmt(v.max)} | {law} |")
    return lines


def write_report(sweep: Sweep, outcome: SweepOutcome, out_dir: str | Path, *, engine: str,
                 runtime: str) -> SweepOutcome:
    """Write ``summary.md`` and the plots of a sweep :func:`~build_tools.sweep.run.run_sweep` ran into
    ``out_dir``; returns the outcome with their paths."""
    rows, results = outcome.rows, outcome.results
    out_dir = Path(out_dir)
    rho = rank_correlations(sweep, rows)
    plots = write_plots(sweep, rows, out_dir, rho)
    ok = sum(r["status"] == "ok" for r in rows)
    runs = f"{engine} engine" + (f", {runtime} FMUs" if engine == "fmu" else "")
    tracker, planner, paper = sweep.configuration()
    configuration = "the paper's configuration (not shaped, force trim off)" if paper else "the force trim on"
    lines = [f"# Sweep `{sweep.name}`", ""]
    if sweep.description:
        lines += [sweep.description, ""]
    lines += [
        f"{len(rows)} samples ({ok} ok, {len(rows) - ok} failed), seed {sweep.seed}; "
        f"case{'s' if len(sweep.cases) > 1 else ''} {', '.join(sweep.cases)}, tracker {tracker.upper()}, "
        f"{planner} planner, {configuration}, "
        f"stop {'the case' + chr(39) + 's own' if sweep.stop is None else f'{sweep.stop:g} s'}, "
        f"step {sweep.step * 1e3:g} ms; {runs}. One row per sample: `{results.name}`.", "",
        "## Parameters", "", *_parameter_lines(sweep), "",
        "## Pass rates", "",
        "Over all samples; a failed sample, or a metric that could not be computed (NaN), does not pass.", "",
        *(pass_table(sweep, rows) if sweep.limits else ["The sweep file sets no limits."]), "",
        "## Percentiles", "", "Over the samples that ran; NaN values left out.", "",
        *percentile_table(sweep, rows), "",
        "## Rank correlations", "", "Spearman's rho of each parameter with each metric.", "",
        *correlation_table(sweep, rows, rho), "",
        "## Worst samples", "", *worst_table(sweep, rows), "",
        "## Failed samples", "", *failed_lines(rows), "",
    ]
    if plots:
        lines += ["## Plots", "", *[f"![{p.stem}]({p.name})" for p in plots], ""]
    outcome.summary, outcome.plots = write_text(out_dir / "summary.md", "\n".join(lines)), plots
    return outcome


def studies_section(report_dir: str | Path, *, folder: str = "sweeps", engine: str = "fmu",
                    fmu_dir: str | Path | None = None, stop: float | None = None, progress: bool = False) -> str:
    """The shipped studies (:data:`STUDIES`), each run with a small N, as a section of the experiments report.

    Each study runs into ``report_dir/folder/<name>``, emptied first; the section links its plots
    relative to ``report_dir``, where the report goes. The studies run in this process
    (Dask's synchronous scheduler): with so few samples a cluster would cost more to
    start than it saves, and the table is the same under every scheduler.
    """
    lines = ["## Parameter studies (grindfmu sweep)", "",
             "The two studies shipped in `examples/`, run with a small N; `grindfmu sweep FILE` runs them in "
             "full on a Dask cluster. Each folder has the table, `summary.md` and the plots.", ""]
    for title, (name, samples) in STUDIES.items():
        sweep = read_sweep(EXAMPLES / name).replace(samples=samples, stop=stop)
        rel = f"{folder}/{sweep.name}"
        shutil.rmtree(Path(report_dir) / rel, ignore_errors=True)  # the report's figures come from this run
        outcome = write_report(sweep, run_sweep(sweep, Path(report_dir) / rel, engine=engine,
                                                scheduler="synchronous", fmu_dir=fmu_dir, progress=progress),
                               Path(report_dir) / rel, engine=engine, runtime="python")
        rho = rank_correlations(sweep, outcome.rows)
        lines += [f"### {title}", "", f"`examples/{name}`: {outcome.samples} samples ({outcome.ok} ok); "
                  f"table, summary and plots in `{rel}/`.", ""]
        if sweep.limits:
            lines += pass_table(sweep, outcome.rows) + [""]
        lines += percentile_table(sweep, outcome.rows) + [""]
        leaders = [(m, most_sensitive(rho[m])) for m in sweep.metrics]
        lines += ["Most sensitive parameter (Spearman's rho): " + "; ".join(
            f"{m}: {p} ({rho[m][p]:+.2f})" for m, p in leaders if p is not None) + ".", ""]
        lines += [f"![{p.stem}]({rel}/{p.name})" for p in outcome.plots] + [""]
    return "\n".join(lines)
