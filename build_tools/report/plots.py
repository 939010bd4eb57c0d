"""PNG plots of tracking runs with matplotlib, and the figure helpers of every report.

Figures are made with matplotlib's object-oriented API (:func:`figure`, a
``matplotlib.figure.Figure`` not registered with pyplot): no screen and no backend
choice are needed, and a program that uses pyplot itself is left alone. Legends sit in
a column to the right of the axes, so that they never cover data.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from grindfmu.build_tools.files import atomic_path

LEGEND_WIDTH = 0.19  #: share of the figure's width kept free for the legend


def subplots(*args, figsize: tuple[float, float], **kwargs):
    """``(figure, axes)`` as ``pyplot.subplots`` gives them, on a figure of its own (no pyplot state)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def save_png(fig, path: str | os.PathLike) -> Path:
    """Write a figure as a PNG, atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return Path(path)


def _legend_outside(fig, axes) -> None:
    """One legend per axes with labelled lines, in the free column right of it."""
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.subplots_adjust(right=1.0 - LEGEND_WIDTH)


def plot_tracking(runs: Mapping[str, Mapping[str, Sequence[float]]], path: str | os.PathLike,
                  title: str = "", *, window: tuple[float, float] | None = None, show_angle: bool = False) -> Path:
    """Force and its error, pressure and voltage of one or more runs of the same case.

    Panels: contact force with its reference; force error ``F_ref - F``; pressure
    with each run's reference (dotted); valve voltage; with ``show_angle``, first the
    robot's angle (of the first run) in degrees.

    Parameters
    ----------
    runs : mapping
        Label -> series with ``time``, ``force_ref``, ``force``, ``pressure_ref``,
        ``pressure`` and ``voltage``.
    path : path
        PNG file to write (atomically).
    title : str
        Figure title.
    window : (start, end), optional
        Time span to show [s]; the whole run if omitted.
    """
    ratios = (2, 3, 2, 3, 2) if show_angle else (3, 2, 3, 2)
    fig, axes = subplots(len(ratios), 1, figsize=(9.5, 9.5 + 1.5 * show_angle), sharex=True,
                             gridspec_kw={"height_ratios": ratios})
    first = next(iter(runs.values()))

    def cut(s, name):
        t, y = np.asarray(s["time"]), np.asarray(s[name])
        keep = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
        return t[keep], y[keep]

    if show_angle:
        t, angle = cut(first, "angle")
        axes[0].plot(t, np.degrees(angle), "k", lw=1.1)
        axes[0].set_ylabel("angle [deg]")
        axes[0].grid(True, alpha=0.3)
        fig.align_ylabels(axes)
        axes = axes[1:]

    axes[0].plot(*cut(first, "force_ref"), "k--", lw=1, label="reference")
    for label, s in runs.items():
        line, = axes[0].plot(*cut(s, "force"), lw=1.1, label=label)
        color = line.get_color()
        t, f = cut(s, "force")
        _, fr = cut(s, "force_ref")
        axes[1].plot(t, fr - f, lw=0.9, color=color, label=label)
        axes[2].plot(*cut(s, "pressure"), lw=1.1, color=color, label=label)
        axes[2].plot(*cut(s, "pressure_ref"), ":", lw=1, color=color)
        axes[3].plot(*cut(s, "voltage"), lw=0.8, color=color, label=label)
    axes[1].axhline(0.0, color="k", lw=0.6)
    axes[0].set_ylabel("contact force [N]")
    axes[1].set_ylabel("F_ref - F [N]")
    axes[2].set_ylabel("pressure [bar]\n(dotted: reference)")
    axes[3].set_ylabel("voltage [V]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - LEGEND_WIDTH, 1.0))
    _legend_outside(fig, axes)
    return save_png(fig, path)
