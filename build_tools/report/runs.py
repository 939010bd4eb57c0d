"""One run's files: its series as a CSV (a ``time`` column first) and its figure as a PNG."""
from __future__ import annotations

from pathlib import Path

from grindfmu.build_tools.experiments.run import RunResult
from grindfmu.build_tools.files import write_csv
from grindfmu.build_tools.report.plots import plot_tracking


def write_run(result: RunResult, out_dir: str | Path) -> list[Path]:
    """Write ``OUT/<label>.csv`` and ``OUT/<label>.png`` of a run (:attr:`RunResult.label`), atomically."""
    stem = Path(out_dir) / result.label
    return [write_csv(stem.with_suffix(".csv"), result.series),
            plot_tracking({result.tracker.upper(): result.series}, stem.with_suffix(".png"), result.title)]
