"""The experiment cases of the paper's Experiment 2, adapted to the plant (SYSTEM.md section 8).

Each case is a function of time returning the experiment inputs of both FMUs.
A burr raises the surface toward the tool, i.e. ``surface_offset`` moves toward
the flange (negative x).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

STEP_FORCE = 40.0  #: contact force of the step cases [N]


def step_force(t: float) -> float:
    """Case 1: 0 N for t <= 0, 40 N after."""
    return STEP_FORCE if t > 0.0 else 0.0


def valve_sag(t: float) -> float:
    """Case 2 valve disturbance: 800 bar/s^2 for 1.0 <= t < 1.2 s (about a 0.5 bar sag)."""
    return 800.0 if 1.0 <= t < 1.2 else 0.0


def burr(t: float, start: float = 1.5, duration: float = 0.04, height: float = 0.001) -> float:
    """Case 2 burr: a raised-cosine bump of ``height`` [m] toward the tool, lasting ``duration`` [s]."""
    if start <= t < start + duration:
        return -height * 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - start) / duration))
    return 0.0


def chirp_force(t: float) -> float:
    """Case 3: the paper's chirp 15 cos(0.2 pi t^2 + 2 t), offset to +25 N."""
    return 15.0 * math.cos(0.2 * math.pi * t * t + 2.0 * t) + 25.0


def multisine_force(t: float) -> float:
    """Case 4: the paper's multisine, offset to +30 N."""
    return (3.0 * math.sin(1.6 * math.pi * t) + 6.0 * math.sin(math.pi * t)
            + 6.0 * math.sin(1.2 * math.pi * t) + 3.0 * math.sin(0.6 * math.pi * t) + 30.0)


@dataclass(frozen=True)
class Case:
    """One tracking experiment.

    Attributes
    ----------
    name : str
        Case name, as ``grindfmu run --case`` takes it.
    title : str
        One line for reports.
    stop_time : float
        Default simulated time [s].
    force_ref, valve_disturbance, surface_offset : callable
        Signals of time [N], [bar/s^2], [m].
    disturbances : tuple of (start, end)
        Disturbance windows [s], for the recovery metrics.
    is_step : bool
        Whether the step metrics (overshoot, rise, settling) apply.
    signals_function : callable, optional
        Replaces the signals above (a case read from a CSV file).
    """

    name: str
    title: str
    stop_time: float
    force_ref: Callable[[float], float]
    valve_disturbance: Callable[[float], float] = field(default=lambda t: 0.0)
    surface_offset: Callable[[float], float] = field(default=lambda t: 0.0)
    disturbances: tuple[tuple[float, float], ...] = ()
    is_step: bool = False
    signals_function: Callable[[float], dict[str, float]] | None = None

    def signals(self, t: float) -> dict[str, float]:
        """The experiment inputs at time ``t``."""
        if self.signals_function is not None:
            return self.signals_function(t)
        return {"force_ref": self.force_ref(t), "angle": 0.0,
                "surface_offset": self.surface_offset(t), "disturbance_force": 0.0,
                "valve_disturbance": self.valve_disturbance(t)}


CASES = {c.name: c for c in (
    Case("step", "Case 1: 40 N step", 2.0, step_force, is_step=True),
    Case("disturbance", "Case 2: 40 N step with a valve sag at 1.0 s and a burr at 1.5 s", 2.5,
         step_force, valve_sag, burr, disturbances=((1.0, 1.2), (1.5, 1.54)), is_step=True),
    Case("chirp", "Case 3: chirp 15 cos(0.2 pi t^2 + 2t) + 25 N", 10.0, chirp_force),
    Case("multisine", "Case 4: multisine + 30 N", 10.0, multisine_force),
)}


def get_case(name: str) -> Case:
    """The case called ``name``; ValueError listing the choices otherwise."""
    try:
        return CASES[name]
    except KeyError:
        raise ValueError(f"unknown case {name!r}; choose one of {', '.join(CASES)}") from None
