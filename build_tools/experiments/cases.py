"""The experiment cases of the paper's Experiment 2, adapted to the plant (docs/model.md).

Each case is a function of time returning the experiment inputs of both FMUs.
A burr raises the surface toward the tool, i.e. ``surface_offset`` moves toward
the flange (negative x).

Case 5, ``tilt``, is ours (the design names no angle case): the paper plans for the
case "where the end angle of the robotic arm changes rapidly and irregularly", so the
tool holds the 40 N of case 1 while the robot tilts it through :data:`TILT_WAYPOINTS`
(0 -> 60 -> -30 -> 45 degrees). Each move between two waypoints is split at a seeded
via point into two quintic (minimum-jerk) segments, each of a seeded peak rate within
``[0.5, 1]`` times :data:`TILT_MAX_RATE` (90 deg/s; the largest segment runs at it),
with seeded rests between the moves:

.. math::

    \\alpha(t) = \\alpha_0 + (\\alpha_1 - \\alpha_0)\\,s^3 (10 - 15 s + 6 s^2),\\qquad
    s = (t - t_0)/(t_1 - t_0),\\qquad
    \\max|\\dot\\alpha| = \\tfrac{15}{8}\\,|\\alpha_1 - \\alpha_0|/(t_1 - t_0)

so the angle, its rate and its acceleration are continuous, and the motion is irregular
(uneven segment lengths, rates and rests) but the same for the same seed.
"""
from __future__ import annotations

import bisect
import functools
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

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


#: the angles case 5 tilts the tool through [rad] (0, 60, -30 and 45 degrees)
TILT_WAYPOINTS = tuple(math.radians(d) for d in (0.0, 60.0, -30.0, 45.0))
TILT_MAX_RATE = math.radians(90.0)  #: the fastest tilt rate of case 5 [rad/s]
TILT_START = 0.6  #: case 5 tilts from here on [s], after the step has settled (and after the 0.5 s metrics skip)
TILT_SEED = 0  #: the seed of case 5's segments
_QUINTIC_PEAK = 15.0 / 8.0  # the peak of d/ds of s^3 (10 - 15 s + 6 s^2)


def tilt_segments(seed: int = TILT_SEED, *, start: float = TILT_START, waypoints: tuple[float, ...] = TILT_WAYPOINTS,
                  max_rate: float = TILT_MAX_RATE) -> list[tuple[float, float, float, float]]:
    """The quintic segments of case 5's tilt: ``(t0, t1, angle0, angle1)`` each [s, s, rad, rad].

    Each move between two waypoints goes through a via point at a seeded 30-70 % of
    the move; each segment gets a seeded peak rate in ``[0.5, 1] * max_rate``, the
    longest one exactly ``max_rate``; each move is followed by a seeded rest of 0.15-0.5 s.
    """
    rng = random.Random(seed)
    pieces = []
    for a0, a1 in zip(waypoints, waypoints[1:]):
        via = a0 + rng.uniform(0.3, 0.7) * (a1 - a0)
        pieces += [[a0, via, rng.uniform(0.5, 1.0)], [via, a1, rng.uniform(0.5, 1.0)], rng.uniform(0.15, 0.5)]
    longest = max((p for p in pieces if isinstance(p, list)), key=lambda p: abs(p[1] - p[0]))
    longest[2] = 1.0
    segments, t = [], start
    for p in pieces:
        if isinstance(p, float):  # a rest
            t += p
            continue
        a0, a1, share = p
        duration = _QUINTIC_PEAK * abs(a1 - a0) / (share * max_rate)
        segments.append((t, t + duration, a0, a1))
        t += duration
    return segments


def tilt_angle(segments: list[tuple[float, float, float, float]]) -> Callable[[float], float]:
    """The angle of time [rad] along ``segments`` (held before the first and after each)."""
    starts = [s[0] for s in segments]

    def angle(t: float) -> float:
        k = bisect.bisect_right(starts, t) - 1
        if k < 0:
            return segments[0][2]
        t0, t1, a0, a1 = segments[k]
        if t >= t1:
            return a1
        s = (t - t0) / (t1 - t0)
        return a0 + (a1 - a0) * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    return angle


_TILT = tilt_segments()

#: the commissioning drive of case ``commission``: the identification's training signal in closed loop [s]
COMMISSION_TIME = 40.0
#: the contact forces the commissioning drive spans: the training signal's range mapped onto them [N]
COMMISSION_RANGE = (10.0, 55.0)
COMMISSION_FADE = 1.0  #: the drive's last stretch, a raised-cosine blend into the chirp's first value [s]
COMMISSION_SEED = 0  #: the seed of the drive's training signal
_COMMISSION_STEP = 1e-3  # the drive is tabulated on this grid and interpolated linearly


@functools.lru_cache(maxsize=4)
def _commission_drive(seed: int) -> tuple[float, ...]:
    from grindfmu.build_tools.identification.recording import TRAIN_F_MAX, TRAIN_F_MIN, train_force
    t = np.arange(0.0, COMMISSION_TIME + 0.5 * _COMMISSION_STEP, _COMMISSION_STEP)
    lo, hi = COMMISSION_RANGE
    drive = lo + (train_force(t, seed) - TRAIN_F_MIN) * (hi - lo) / (TRAIN_F_MAX - TRAIN_F_MIN)
    s = np.clip((t - (COMMISSION_TIME - COMMISSION_FADE)) / COMMISSION_FADE, 0.0, 1.0)
    blend = 0.5 * (1.0 - np.cos(np.pi * s))
    return tuple(((1.0 - blend) * drive + blend * chirp_force(0.0)).tolist())


def commission_force(t: float, seed: int = COMMISSION_SEED) -> float:
    """Case ``commission``: the training signal of ``grindfmu record --signal train`` mapped onto
    :data:`COMMISSION_RANGE` for :data:`COMMISSION_TIME`, blended over its last :data:`COMMISSION_FADE`
    into case 3's chirp, which then runs for its 10 s from its own t = 0."""
    if t >= COMMISSION_TIME:
        return chirp_force(t - COMMISSION_TIME)
    drive = _commission_drive(seed)
    x = max(t, 0.0) / _COMMISSION_STEP
    k = min(int(x), len(drive) - 2)
    return drive[k] + (x - k) * (drive[k + 1] - drive[k])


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
    force_ref, valve_disturbance, surface_offset, angle : callable
        Signals of time [N], [bar/s^2], [m], [rad].
    disturbances : tuple of (start, end)
        Disturbance windows [s], for the recovery metrics.
    is_step : bool
        Whether the step metrics (overshoot, rise, settling) apply.
    signals_function : callable, optional
        Replaces the signals above (a case read from a CSV file).
    metrics_from : float
        The metrics are those of the run from this time on, as if it started there [s]
        (the chirp after the commissioning drive); those of the whole run if it stops before.
    """

    name: str
    title: str
    stop_time: float
    force_ref: Callable[[float], float]
    valve_disturbance: Callable[[float], float] = field(default=lambda t: 0.0)
    surface_offset: Callable[[float], float] = field(default=lambda t: 0.0)
    angle: Callable[[float], float] = field(default=lambda t: 0.0)
    disturbances: tuple[tuple[float, float], ...] = ()
    is_step: bool = False
    signals_function: Callable[[float], dict[str, float]] | None = None
    metrics_from: float = 0.0

    def signals(self, t: float) -> dict[str, float]:
        """The experiment inputs at time ``t``."""
        if self.signals_function is not None:
            return self.signals_function(t)
        return {"force_ref": self.force_ref(t), "angle": self.angle(t),
                "surface_offset": self.surface_offset(t), "disturbance_force": 0.0,
                "valve_disturbance": self.valve_disturbance(t)}


CASES = {c.name: c for c in (
    Case("step", "Case 1: 40 N step", 2.0, step_force, is_step=True),
    Case("disturbance", "Case 2: 40 N step with a valve sag at 1.0 s and a burr at 1.5 s", 2.5,
         step_force, valve_sag, burr, disturbances=((1.0, 1.2), (1.5, 1.54)), is_step=True),
    Case("chirp", "Case 3: chirp 15 cos(0.2 pi t^2 + 2t) + 25 N", 10.0, chirp_force),
    Case("multisine", "Case 4: multisine + 30 N", 10.0, multisine_force),
    Case("tilt", "Case 5: 40 N held while the tool tilts 0 -> 60 -> -30 -> 45 deg (up to 90 deg/s)",
         round(_TILT[-1][1] + 0.5, 1), step_force, angle=tilt_angle(_TILT)),
)}
#: the commissioning drive of a controller with ``planner_adaptation`` on (``grindfmu run --case commission``),
#: not one of Experiment 2's cases
COMMISSION = Case("commission", f"Commissioning: {COMMISSION_TIME:g} s of the training signal in closed loop, then "
                  "case 3's chirp (metrics on the chirp)", COMMISSION_TIME + 10.0, commission_force,
                  metrics_from=COMMISSION_TIME)
#: every case ``grindfmu run --case`` takes
RUN_CASES = {**CASES, COMMISSION.name: COMMISSION}


def get_case(name: str) -> Case:
    """The case called ``name``; ValueError listing the choices otherwise."""
    try:
        return RUN_CASES[name]
    except KeyError:
        raise ValueError(f"unknown case {name!r}; choose one of {', '.join(RUN_CASES)}") from None
