r"""The Experiment 1 bench: the plant on the load cell, driven open loop, recorded at 1 ms.

Experiment 1 (docs/identification.md): "drive the valve open loop so that the
cylinder force follows the target, then record (cylinder force, pressure)".
:func:`record` does that with the plain-Python plant
``PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))`` and returns the
columns ``time, voltage, pressure, force, cylinder_force``; the pair the
hysteresis models are fitted to is ``cylinder_force -> pressure``.
:func:`read_bench_csv` reads such a recording back and rejects bad files with a
one-line :class:`~build_tools.errors.DataError`.

The drive (open loop, no measurement is fed back)
-------------------------------------------------
The target is a cylinder force :math:`F^*(t)` [N]. The static inverse of the
cylinder gives the pressure that would produce it,

.. math:: p^*(t) = \frac{F^*(t) + F_0}{A \cdot 10^5},

and the voltage is the inverse of the valve's linear model (paper eq. 3,
docs/model.md) along that pressure, a feedforward:

.. math:: u(t) = \frac{\ddot p^* + b\,\dot p^* + c\,p^*}{a},

saturated to the valve's ``[u_min, u_max]``; at rest it is the static inverse
:math:`u = p^*/(a/c) = p^*/0.6`. The derivatives are central differences of
:math:`p^*` on the 1 ms grid, and the voltage of sample ``k`` is evaluated at
:math:`t_k + h/2`, the middle of the zero-order-hold interval it drives. The
line lag and the seal friction are *not* inverted: they are the hysteresis to be
identified. Measured with this drive, the cylinder force follows the Case 1
chirp with 18.5 N RMS error (mostly the line's phase lag near 5 Hz, and 8 % of
its samples ask for more than the 0-10 V the valve takes) and the Case 2
multisine with 2.1 N RMS; the static inverse alone leaves 64 N and 4.4 N (the
valve's 6.4 Hz corner). Where the feedforward saturates the force departs from
the target; the recording is what the plant did, so the fit is not affected.

Lead-in: the plant starts at rest on the unloaded load cell (docs/model.md,
cylinder force :math:`-m g`, about -34 N). Before the recorded signal the
target moves from there to the signal's first value along a raised cosine
(:data:`LEAD_IN` s), oscillates around it with a linearly decaying amplitude
(:data:`ERASE` s at :data:`ERASE_FREQUENCY`, from up to 90 N) and holds it
(:data:`HOLD` s), see :func:`lead_in_force`. The decaying oscillation erases the
seal friction's memory of the approach, as an AC field demagnetises, so the
recording starts in the state every model's ``reset(first input)`` assumes:
input at rest, every play operator at the input. Without it a model starts a
case with its operators centred while the plant's friction sits on the branch
of the approach. The lead-in is not recorded: ``time`` is 0 at the signal's start.

Row ``k`` holds the plant's outputs at ``time[k] = k*step`` and the voltage
applied over ``[time[k], time[k] + step)`` (zero-order hold).

Other cylinders (``plant``, ``grindfmu record --plant-params``)
----------------------------------------------------------------
The signals are written in newtons for the design cylinder. A user with another
cylinder scales a test signal to *their* cylinder's range, the way a bench
engineer sets a test in percent of full scale; running the design cylinder's
newtons on a smaller bore would drive the valve into saturation for most of the
chirp, and on a larger one would use a fraction of its range. So by default
(``scale=True``) every target, lead-in included, goes through the affine map
that takes the design cylinder's force range onto the recorded cylinder's
(:func:`force_range`):

.. math:: F = F_{lo} + (F_d - F_{lo,d})\,\frac{F_{hi} - F_{lo}}{F_{hi,d} - F_{lo,d}},
          \qquad [F_{lo}, F_{hi}] = [-F_0,\ A\,10^5\,\min(p_{supply}, G_v u_{max}) - F_0]

It asks every cylinder for the same fraction of its reachable pressure, so the
pressure RMSEs of different cylinders compare. For the design cylinder the map is
the identity. ``scale=False`` (``--scale none``) drives the design newtons as
they are. The drive inverts the recorded cylinder's own nominal (data-sheet)
bore, preload and valve model: on a real bench those are known, and the
friction and the line, which it does not invert, are what is identified.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from grindfmu.build_tools.files import write_csv
from grindfmu.build_tools.tables import read_table
from grindfmu.fmu_src.plant.model import LOAD_CELL, PlantParams, PneumaticPlantModel
from grindfmu.fmu_src.registry import MODELS

#: recorded columns, in order
COLUMNS = ("time", "voltage", "pressure", "force", "cylinder_force")
#: signal names :func:`record` knows
SIGNALS = ("chirp", "multisine", "train")
#: default duration of each signal [s]
DURATIONS = {"chirp": 10.0, "multisine": 20.0, "train": 30.0}
LEAD_IN = 1.0  #: raised-cosine move from rest to the signal's first value [s]
ERASE = 8.0  #: decaying oscillation around the first value that erases the memory [s]
ERASE_FREQUENCY = 4.0  #: frequency of the erasing oscillation [Hz]
ERASE_AMPLITUDE = 90.0  #: largest initial amplitude of the erasing oscillation [N]
HOLD = 0.5  #: hold at the first value before recording starts [s]

# Case 1, chirp (paper section 5)
CHIRP_A, CHIRP_B, CHIRP_FS, CHIRP_FE, CHIRP_T1 = 90.0, 40.0, 2.0, 5.0, 10.0
# Case 2, multisine (paper section 5)
MULTI_A, MULTI_W, MULTI_B = 50.0, 1.0, 50.0
# training excitation
TRAIN_F_LO, TRAIN_F_HI = 0.1, 6.0  #: frequency band of the training signal [Hz]
TRAIN_F_MIN, TRAIN_F_MAX = -55.0, 140.0  #: range the training force stays in [N]
TRAIN_AMPLITUDE = (5.0, 97.5)  #: range of the segments' amplitudes [N]
TRAIN_RATE_MAX = 3200.0  #: highest peak rate of a training segment [N/s]
TRAIN_RATE_POWER = 0.5  #: fast segments: peak rate = low + (high - low) * U**power, U uniform on [0, 1]
TRAIN_ALTERNATE = True  #: alternate slow and fast segments
TRAIN_FAST_LO = 0.5  #: fast segments: least peak rate, as a fraction of the range from low to high [-]
TRAIN_ENVELOPE = True  #: each round's upper-half fast segment spans the whole range, one sine (see train_force)
TRAIN_ENVELOPE_LO = 0.75  #: those segments' least peak rate, as TRAIN_FAST_LO [-]
TRAIN_SLOW_F = 1.0  #: slow segments: mean frequency log-uniform in [TRAIN_F_LO, this] [Hz]
TRAIN_SPREAD = 3.0  #: frequency ratio between the components of a segment [-]
TRAIN_SEGMENT = (1.0, 2.5)  #: segment length range of the training signal [s]
TRAIN_FADE = 0.4  #: cross-fade between training segments [s]
TRAIN_COMPONENTS = (1, 3)  #: range of the number of sines in a training segment


# --------------------------------------------------------------------------- signals

def chirp_force(t: np.ndarray) -> np.ndarray:
    r"""Case 1: the paper's chirp, 2 -> 5 Hz in 10 s, 90 N around 40 N [N].

    .. math:: F = A\cos\left(2\pi\left(\frac{f_e - f_s}{t_1}\frac{t^2}{2} + f_s t\right)\right) + b

    with :math:`A = 90` N, :math:`b = 40` N, :math:`f_s = 2` Hz, :math:`f_e = 5` Hz,
    :math:`t_1 = 10` s.
    """
    t = np.asarray(t, dtype=float)
    phase = (CHIRP_FE - CHIRP_FS) / CHIRP_T1 * 0.5 * t * t + CHIRP_FS * t
    return CHIRP_A * np.cos(2.0 * np.pi * phase) + CHIRP_B


def multisine_force(t: np.ndarray) -> np.ndarray:
    r"""Case 2: the paper's multisine with :math:`A = 50` N, :math:`w = 1`, :math:`b = 50` N [N].

    .. math::

        F = 0.2A\sin(2\pi\,0.8wt) + 0.4A\sin(2\pi\,0.5wt)
            + 0.4A\sin(2\pi\,0.6wt) + 0.2A\sin(2\pi\,0.3wt) + b

    Its period is 10 s (the frequencies are multiples of 0.1 Hz).
    """
    t = np.asarray(t, dtype=float)
    A, w = MULTI_A, MULTI_W
    return (0.2 * A * np.sin(2 * np.pi * 0.8 * w * t) + 0.4 * A * np.sin(2 * np.pi * 0.5 * w * t)
            + 0.4 * A * np.sin(2 * np.pi * 0.6 * w * t) + 0.2 * A * np.sin(2 * np.pi * 0.3 * w * t)
            + MULTI_B)


def train_force(t: np.ndarray, seed: int = 0) -> np.ndarray:
    r"""The training excitation: random multisines of varying band, amplitude and mean [N].

    The time axis is cut into segments of random length (1-2.5 s), cross-faded
    over 0.4 s with raised cosines (so the signal and its derivatives stay
    smooth). Each segment is a sum of 1-3 sines with random phases, gains and
    frequency ratios (within 1:3), normalised to a random amplitude of 5-97.5 N
    around a random mean, so the force stays in -55...140 N. Segments alternate
    between *slow* ones, whose gain-weighted mean frequency is log-uniform in
    0.1-1 Hz, and *fast* ones, whose peak rate is drawn (biased upward,
    ``U**0.5``) up to the least of 3200 N/s and what 6 Hz allows at that
    amplitude, so that together they fill the force-rate plane of the operating
    range, slow minor loops as well as large fast swings. In each round of four
    segments the fast one of the upper amplitude half is an *envelope* segment:
    one sine over the whole training range, -55...140 N, at a peak rate in the
    top quarter of what it may have (up to 3200 N/s), so every record holds the
    cylinder's whole range at the valve's speeds (without them the 30 s record
    of seed 0 held nothing as fast as a fifth of the paper's chirp, and the
    choice of settings rested on an extrapolation no validation fold sees).
    The recorded force falls short of the target's extremes at those speeds,
    so a case may still reach a little beyond the record's range;
    ``grindfmu identify`` says so. All frequencies lie in 0.1-6 Hz. It contains neither a chirp nor Case
    2's frequencies: everything is drawn at random.

    Parameters
    ----------
    t : array of float
        Sample times, increasing, from 0 [s].
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same signal.

    Returns
    -------
    array of float
        Target cylinder force [N].
    """
    t = np.asarray(t, dtype=float)
    rng = np.random.default_rng(seed)
    t_end = float(t[-1]) if len(t) else 0.0
    out = np.zeros_like(t)
    a = 0.0
    first = True
    slow = TRAIN_ALTERNATE
    halves: list[int] = []
    # one segment after the other, each drawing its length and its parameters in a fixed
    # order, so the signal at a time does not depend on how far ``t`` reaches
    while a <= t_end + TRAIN_FADE:
        if not halves:
            # a round of four segments (slow, fast, slow, fast): each pair has one amplitude
            # from the lower and one from the upper half of the range, in random order
            p_slow, p_fast = rng.permutation(2), rng.permutation(2)
            halves = [int(p_slow[0]), int(p_fast[0]), int(p_slow[1]), int(p_fast[1])]
        half = halves.pop(0)
        b = a + rng.uniform(*TRAIN_SEGMENT)
        n_comp = int(rng.integers(TRAIN_COMPONENTS[0], TRAIN_COMPONENTS[1] + 1))
        envelope = TRAIN_ENVELOPE and half == 1 and not slow
        if envelope:
            n_comp = 1
        ratios = np.exp(rng.uniform(0.0, math.log(TRAIN_SPREAD), n_comp))
        phases = rng.uniform(0.0, 2.0 * np.pi, n_comp)
        gains = rng.uniform(0.3, 1.0, n_comp)
        amp = TRAIN_AMPLITUDE[0] + (TRAIN_AMPLITUDE[1] - TRAIN_AMPLITUDE[0]) * 0.5 * (half + rng.uniform())
        mean = rng.uniform(TRAIN_F_MIN + amp, TRAIN_F_MAX - amp)
        if envelope:
            amp, mean = 0.5 * (TRAIN_F_MAX - TRAIN_F_MIN), 0.5 * (TRAIN_F_MAX + TRAIN_F_MIN)
        # peak rate drawn uniformly up to what the band allows at this amplitude, so the
        # segments fill the (force, rate) plane of the operating range
        rate_max = min(TRAIN_RATE_MAX, 2.0 * np.pi * TRAIN_F_HI * amp)
        rate_lo = 2.0 * np.pi * TRAIN_F_LO * amp
        u = rng.uniform()
        if slow:
            # slow segment: gain-weighted mean frequency log-uniform in the slow band
            f_eff = math.exp(math.log(TRAIN_F_LO) + u * math.log(TRAIN_SLOW_F / TRAIN_F_LO))
        else:
            low = TRAIN_ENVELOPE_LO if envelope else TRAIN_FAST_LO
            rate_pk = rate_lo + (rate_max - rate_lo) * (low + (1.0 - low) * u ** TRAIN_RATE_POWER)
            f_eff = rate_pk / (2.0 * np.pi * amp)  # gain-weighted mean frequency [Hz]
        slow = not slow if TRAIN_ALTERNATE else False
        freqs = np.clip(f_eff * ratios / (gains @ ratios / gains.sum()), TRAIN_F_LO, TRAIN_F_HI)
        win = _window(t, a, b, 0.0 if first else TRAIN_FADE, TRAIN_FADE)
        idx = np.nonzero(win > 0.0)[0]
        if len(idx):
            s = _sines(t[idx], freqs, phases, gains) / gains.sum()  # within [-1, 1]
            out[idx] += win[idx] * (mean + amp * s)
        a, first = b, False
    return out


def _sines(t: np.ndarray, freqs: np.ndarray, phases: np.ndarray, gains: np.ndarray) -> np.ndarray:
    return np.sum(gains[:, None] * np.sin(2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]),
                  axis=0)


def _ramp(s: np.ndarray) -> np.ndarray:
    """Raised cosine from 0 (s <= 0) to 1 (s >= 1)."""
    s = np.clip(s, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def _window(t: np.ndarray, a: float, b: float, fade_in: float, fade_out: float) -> np.ndarray:
    """1 on the segment ``[a, b]``, with raised-cosine edges of width ``fade_*`` centred on a and b.

    The falling edge of one segment and the rising edge of the next (``b_i = a_{i+1}``,
    equal fades) sum to 1, so the windows are a partition of unity.
    """
    w = np.ones_like(t)
    if fade_in > 0.0:
        w *= _ramp((t - a) / fade_in + 0.5)
    else:
        w[t < a] = 0.0
    if fade_out > 0.0:
        w *= 1.0 - _ramp((t - b) / fade_out + 0.5)
    else:
        w[t > b] = 0.0
    return w


def target_force(signal: str, t: Sequence[float] | np.ndarray, *, seed: int = 0) -> np.ndarray:
    """The target cylinder force of a bench signal at times ``t`` [N].

    Parameters
    ----------
    signal : {"chirp", "multisine", "train"}
        ``chirp`` is Case 1, ``multisine`` Case 2 (paper section 5), ``train`` the
        training excitation of :func:`train_force`.
    t : array of float
        Times from the signal's start [s].
    seed : int
        Seed of the training signal (ignored by the two cases).

    Raises
    ------
    ValueError
        On an unknown signal name.
    """
    t = np.asarray(t, dtype=float)
    if signal == "chirp":
        return chirp_force(t)
    if signal == "multisine":
        return multisine_force(t)
    if signal == "train":
        return train_force(t, seed)
    raise ValueError(f"unknown bench signal {signal!r}; choose one of " + ", ".join(SIGNALS))


# --------------------------------------------------------------------------- the bench

def force_range(params: PlantParams) -> tuple[float, float]:
    r"""The cylinder force range the valve can reach on the bench, ``(F_lo, F_hi)`` [N].

    .. math:: F_{lo} = -F_0,\qquad F_{hi} = A\,10^5 \min(p_{supply}, G_v\,u_{max}) - F_0

    with :math:`G_v = a/c` the static valve gain. For the design cylinder it is
    (-60, 150) N.
    """
    top = min(params.p_supply, params.valve_gain * params.u_max)
    return -params.f_0, params.area * 1e5 * top - params.f_0


def range_map(params: PlantParams, base: PlantParams | None = None) -> tuple[float, float]:
    """Gain and offset of the map ``F = gain * F_design + offset`` from ``base``'s force range to ``params``' [-, N]."""
    lo_d, hi_d = force_range(base if base is not None else PlantParams(contact_mode=LOAD_CELL))
    lo, hi = force_range(params)
    gain = (hi - lo) / (hi_d - lo_d)
    return gain, lo - gain * lo_d


def record(signal: str, *, seed: int = 0, duration: float | None = None,
           step: float = 1e-3, plant: Mapping[str, float] | None = None,
           scale: bool = True) -> dict[str, list]:
    """Drive the load-cell bench open loop along a force target and record it.

    Parameters
    ----------
    signal : {"chirp", "multisine", "train"}
        The target cylinder force: Case 1 (chirp, default 10 s), Case 2
        (multisine, default 20 s: two periods of its 10 s period, so the
        0.5 s skipped by :func:`~build_tools.identification.evaluators.rmse` is a small part and
        the steady loop is seen twice) or the training excitation (default 30 s).
    seed : int
        Seed of the training signal (the cases are deterministic).
    duration : float, optional
        Recorded time [s]; the signal's default if None.
    step : float
        Sample period and communication step of the plant [s].
    plant : mapping, optional
        Plant parameters by FMI name that differ from the defaults (a
        ``--plant-params`` file, :func:`build_tools.cosim.variants.plant_variant`);
        the contact is always the load cell.
    scale : bool
        Scale the target from the design cylinder's force range to this one's
        (module docstring); no effect on the design cylinder.

    Returns
    -------
    dict of str to list of float
        ``time`` [s] (0 at the signal's start), ``voltage`` [V] (applied over
        the following step), ``pressure`` (valve pressure) [bar], ``force``
        (load-cell force) [N] and ``cylinder_force`` [N], one entry per sample,
        ``round(duration/step) + 1`` samples.

    Raises
    ------
    ValueError
        On an unknown signal, or a duration or step that is not positive.
    DataError
        On an unknown or out-of-bounds plant parameter.
    """
    if signal not in SIGNALS:
        raise ValueError(f"unknown bench signal {signal!r}; choose one of " + ", ".join(SIGNALS))
    duration = DURATIONS[signal] if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration = {duration} must be positive")
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step = {step} must be positive")
    (params,) = MODELS["plant"].params({**(plant or {}), "contact_mode": LOAD_CELL})
    gain, offset = range_map(params) if scale else (1.0, 0.0)
    model = PneumaticPlantModel(params)
    n_rec = int(round(duration / step)) + 1
    n_pre = int(round((LEAD_IN + ERASE + HOLD) / step))
    # target on the grid, from -n_pre*step, with one extra sample each side for the derivatives;
    # evaluated at the middle of each hold interval; in design newtons, then mapped to this cylinder
    k = np.arange(-n_pre - 1, n_rec + 2, dtype=float)
    t_mid = (k + 0.5) * step
    f_sig = target_force(signal, np.clip(t_mid, 0.0, None), seed=seed)
    pre = t_mid < 0.0
    f_sig[pre] = lead_in_force(t_mid[pre], (model.cylinder_force - offset) / gain,
                               float(target_force(signal, np.array([0.0]), seed=seed)[0]))
    u = valve_feedforward(gain * f_sig + offset, step, params)[1:-1]  # drop the derivative padding
    out: dict[str, list] = {name: [] for name in COLUMNS}
    for i in range(n_pre):
        model.step(step, float(u[i]))
    u_rec = u[n_pre:]
    for i in range(n_rec):
        f_contact, f_cyl = model.output_forces()
        out["time"].append(i * step)
        out["voltage"].append(float(u_rec[i]))
        out["pressure"].append(model.pressure)
        out["force"].append(f_contact)
        out["cylinder_force"].append(f_cyl)
        model.step(step, float(u_rec[i]))
    return out


def lead_in_force(t: np.ndarray, f_rest: float, f_first: float) -> np.ndarray:
    r"""The unrecorded target before a signal starts, for ``t < 0`` [N].

    From ``t = -(LEAD_IN + ERASE + HOLD)``: a raised-cosine move in :data:`LEAD_IN`
    from the plant's rest force ``f_rest`` to the signal's first value ``f_first``;
    then, for :data:`ERASE` s, an oscillation around ``f_first`` at
    :data:`ERASE_FREQUENCY` whose amplitude falls linearly from
    :math:`A_0 = \min(90, f_{first} - F_{min}, F_{max} - f_{first})` N to 0
    (:math:`F_{min}, F_{max}` the training range), which wipes out the
    friction's memory of the approach the way an AC field demagnetises (the
    play operators end within about :math:`A_0/10` N of ``f_first``); then a
    hold for :data:`HOLD` s.

    Parameters
    ----------
    t : array of float
        Times before the signal, ``t < 0`` [s].
    f_rest, f_first : float
        Start and end force [N].
    """
    t = np.asarray(t, dtype=float)
    t0 = -(LEAD_IN + ERASE + HOLD)
    s = np.clip((t - t0) / LEAD_IN, 0.0, 1.0)
    out = f_rest + (f_first - f_rest) * 0.5 * (1.0 - np.cos(np.pi * s))
    a0 = max(0.0, min(ERASE_AMPLITUDE, f_first - TRAIN_F_MIN, TRAIN_F_MAX - f_first))
    te = t - (t0 + LEAD_IN)
    on = (te > 0.0) & (te < ERASE)
    out[on] += a0 * (1.0 - te[on] / ERASE) * np.sin(2.0 * np.pi * ERASE_FREQUENCY * te[on])
    return out


def valve_feedforward(force: np.ndarray, step: float, params: PlantParams) -> np.ndarray:
    r"""Open-loop voltage that makes the valve pressure follow the static inverse of ``force``.

    .. math::

        p^* = \frac{F^* + F_0}{A\cdot 10^5},\qquad
        u = \mathrm{sat}\left(\frac{\ddot p^* + b\,\dot p^* + c\,p^*}{a}\right)

    Parameters
    ----------
    force : array of float
        Target cylinder force on a uniform grid [N].
    step : float
        Grid spacing [s].
    params : PlantParams
        The valve (``a``, ``b``, ``c``, voltage limits) and cylinder (``area``,
        ``f_0``) parameters.

    Returns
    -------
    array of float
        Valve voltage, one per sample, saturated to ``[u_min, u_max]`` [V].
    """
    p = (np.asarray(force, dtype=float) + params.f_0) / (params.area * 1e5)
    dp = np.gradient(p, step)
    ddp = np.gradient(dp, step)
    u = (ddp + params.b * dp + params.c * p) / params.a
    return np.clip(u, params.u_min, params.u_max)


# --------------------------------------------------------------------------- files

def write_bench_csv(path: str | os.PathLike, data: dict) -> Path:
    """Write a recording from :func:`record` as CSV atomically, ``time`` first."""
    return write_csv(path, data)


def read_bench_csv(path: str | os.PathLike, columns: Sequence[str]) -> dict[str, np.ndarray]:
    """Read bench columns (and ``time``) from a CSV, as :func:`build_tools.tables.read_table` checks them."""
    return read_table(path, columns, what="bench data")
