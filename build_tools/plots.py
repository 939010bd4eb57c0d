"""PNG plots of tracking runs with matplotlib (Agg backend, no screen needed)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .files import atomic_path  # noqa: E402


def _save(fig, path: str | os.PathLike) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def plot_tracking(runs: Mapping[str, Mapping[str, Sequence[float]]], path: str | os.PathLike,
                  title: str = "") -> Path:
    """Force vs. its reference, pressure vs. its reference and voltage, one line per run.

    Parameters
    ----------
    runs : mapping
        Label -> series with ``time``, ``force_ref``, ``force``, ``pressure_ref``,
        ``pressure`` and ``voltage``.
    path : path
        PNG file to write (atomically).
    title : str
        Figure title.
    """
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    first = next(iter(runs.values()))
    axes[0].plot(first["time"], first["force_ref"], "k--", lw=1, label="reference")
    for label, s in runs.items():
        line, = axes[0].plot(s["time"], s["force"], lw=1.2, label=label)
        axes[1].plot(s["time"], s["pressure"], lw=1.2, color=line.get_color(), label=f"{label}")
        axes[1].plot(s["time"], s["pressure_ref"], ":", lw=1, color=line.get_color())
        axes[2].plot(s["time"], s["voltage"], lw=1, color=line.get_color(), label=label)
    axes[0].set_ylabel("contact force [N]")
    axes[1].set_ylabel("pressure [bar]\n(dotted: reference)")
    axes[2].set_ylabel("voltage [V]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
