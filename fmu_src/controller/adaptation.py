r"""Online adaptation of the planner's inverse model: self-commissioning on the user's cylinder.

The inverse :math:`H^{-1}` is linear in its output layer, :math:`p = \theta^T \phi` with
:math:`\theta = [w_0, w_1 \dots w_n, b]` (the linear gain, the PI weights, the offset:
:meth:`~fmu_src.controller.hysteresis.HysteresisModel.linear_weights`) and the regressor
:math:`\phi = [v, y_1 \dots y_n, 1]` (the planned cylinder force and the play outputs). With
``planner_adaptation`` on, every planner sample moves :math:`\theta` by a normalized gradient
step on the pressure a past plan lacked, before it plans:

.. math::

    e_{F,k} &= \epsilon_k - \mathrm{clamp}(\epsilon_k, -\delta, \delta),\qquad
    e_{p,k} = e_{F,k} / (A \cdot 10^5),\qquad x = [v_{k-d}/s,\ y_{1,k-d}/s \dots y_{n,k-d}/s,\ 1] \\
    \tilde\theta_k &= \tilde\theta_{k-1} + \frac{T \gamma\, e_{p,k}}{1 + x^T x}\, x
        - T \sigma (\tilde\theta_{k-1} - \tilde\theta_0)

then projected onto the box :math:`|\theta_i - \theta_{0,i}| \le \beta/(A\cdot 10^5)` for the
gains and :math:`\beta (p_{max} - p_{min})` for the offset. Here :math:`\epsilon_k` is the
force trim's low-passed error between the shaped reference and the measured contact force
[N] (the cylinder force the plan lacked: the planned cylinder force is the reference's, less
the known weight and friction), :math:`\delta` the dead zone (``adaptation_deadzone``: the
sensor's noise and the seal's stiction teach nothing), :math:`A` the planner's piston area
(the static line's slope turns the force the plan lacked into pressure), :math:`x` the
regressor of the plan made :math:`d = \mathrm{round}(\tau_{ff}/T)` samples before (``lead_time``
:math:`\tau_{ff}`: the plan, with its lead, is meant to produce the force one lead later; at
most :data:`MAX_DELAY`), :math:`s` = :data:`FORCE_SCALE`,
:math:`\tilde\theta = [s w_0, s w_1 \dots s w_n, b]` the scaled weights (so that every entry
of :math:`x` is of order one), :math:`\gamma` the gain (``adaptation_gain``), :math:`\sigma`
the leakage toward the shipped weights :math:`\theta_0` (``adaptation_leakage``) and
:math:`\beta` the bound (``adaptation_bound``). The normalized step moves the prediction at
the regressor by at most :math:`T\gamma e_p`, whatever the regressor's size, and the leakage
with the projection keep the weights bounded for any data (the classical robust adaptive
law: Ioannou and Sun, *Robust Adaptive Control*, ch. 8). The gain was chosen on the variants of
seeds 100-103 of :mod:`build_tools.cosim.variants` (outside the family the tests measure, seeds
0-7), among 5, 10, 20 and 40 1/s: the worst chirp max |F error| after commissioning, trim off,
was 5.10, 4.91, 4.84 and 12.4 N (40 1/s went unstable on seed 103).

**Only informative data teaches.** A sample updates the weights only if the tool is in
contact (measured force above ``adaptation_min_force``), the valve is not saturated (the
last voltage strictly inside ``[u_min, u_max]``), the reference shaper passes the reference
as it comes (while it limits the rate the force trails by the shaper's lag, which is no
error of the inverse: learning from it too raised the design cylinder's chirp RMS after
commissioning from 1.37 to 1.87 N, at a gain of 5 1/s) and the paired plan was not clamped
to ``[p_min, p_max]``. The leakage runs on every sample the adaptation is not frozen. The
measured pressure serves the guards (the stuck sensor below): the pressure tracks its
reference within about 0.01 bar, so the force error holds what the plan lacked (a first law
that added the pressure's tracking error and paired the error with the plan of the sample
before made the chirp after the drive worse on variant 0, 9.7 N max against 8.2 N with the
adaptation off).

**Bad data freezes it.** The force measurement is invalid when it is not finite, when it
jumps by more than :data:`FORCE_JUMP` in one sample with the tool in contact before and after
(a step in the sensor's bias: no contact force jumps so; the tool landing on the workpiece
may), or when it is stuck: not changed at all while
the measured pressure moved by more than :data:`STUCK_PRESSURE` (about 17 N on the design
cylinder, well beyond the seal's stiction) with the tool in contact. At the first invalid sample the adaptation
freezes until the next reset, the weights fall back to the last good ones (the snapshot
taken at least :data:`SNAPSHOT_SAMPLES` samples before, so from before a stuck sensor was
noticed), and :attr:`Adaptation.warning` says why (the FMU logs it once). A bias that is
there from the start cannot be told from a different cylinder; the bounds limit what it can
do.
"""
from __future__ import annotations

import math

from ..interface import BAR

#: scale of the force regressors [N]
FORCE_SCALE = 100.0
#: a larger change of the measured force in one sample is a sensor fault [N]
FORCE_JUMP = 10.0
#: the force unchanged while the measured pressure moves this much is a stuck sensor [bar]
STUCK_PRESSURE = 0.5
#: longest delay between a plan and the force error it is paired with [samples]
MAX_DELAY = 100
#: samples between two snapshots of the good weights
SNAPSHOT_SAMPLES = 1000

FAULT_NONE, FAULT_NOT_FINITE, FAULT_JUMP, FAULT_STUCK = 0, 1, 2, 3
#: what the warning says for each fault
FAULT_TEXT = {FAULT_NOT_FINITE: "is not finite", FAULT_JUMP: f"jumped by more than {FORCE_JUMP:g} N in one sample",
              FAULT_STUCK: f"is stuck while the pressure moved by more than {STUCK_PRESSURE:g} bar"}


class Adaptation:
    """The online adaptation of an inverse model's linear output layer (the module's docstring gives the law).

    Parameters
    ----------
    inverse : hysteresis model
        The planner's inverse; its :meth:`linear_weights` at construction are the shipped weights.
    """

    _state_fields = ("head", "filled", "force_prev", "pressure_moved", "fault", "samples", "updates")

    def __init__(self, inverse):
        self.inverse = inverse
        self.shipped = list(inverse.linear_weights())
        self.reset()

    def reset(self) -> None:
        """The shipped weights, no fault, no plan yet."""
        self.weights = list(self.shipped)
        self.inverse.set_linear_weights(self.weights)
        self.good = list(self.shipped)
        self.good_prev = list(self.shipped)
        self.history = [[0.0] * (len(self.shipped) + 1) for _ in range(MAX_DELAY)]
        self.head = self.filled = 0
        self.force_prev = math.nan
        self.pressure_moved = 0.0
        self.pressure_prev = math.nan
        self.fault = FAULT_NONE
        self.samples = 0
        self.updates = 0
        self.warning = ""

    def remember(self, planned: float) -> None:
        """Keep the regressor and the unclamped plan of the sample the inverse just planned (the
        last :data:`MAX_DELAY` of them)."""
        inv = self.inverse
        row = self.history[self.head]
        row[0] = inv.v_prev
        row[1:-2] = inv.y
        row[-2] = 1.0
        row[-1] = planned
        self.head = (self.head + 1) % MAX_DELAY
        self.filled = min(self.filled + 1, MAX_DELAY)

    def _check(self, force: float, pressure: float, contact: float) -> int:
        """The fault the force measurement shows now (:data:`FAULT_NONE` if it is valid)."""
        if not (force - force == 0.0 and pressure - pressure == 0.0):
            return FAULT_NOT_FINITE
        prev = self.force_prev
        if prev == prev:  # not the first sample
            if abs(force - prev) > FORCE_JUMP and force > contact and prev > contact:  # not an impact
                return FAULT_JUMP
            if force == prev and force > contact:  # out of contact the force is 0 whatever the pressure
                self.pressure_moved += abs(pressure - self.pressure_prev)
                if self.pressure_moved > STUCK_PRESSURE:
                    return FAULT_STUCK
            else:
                self.pressure_moved = 0.0
        return FAULT_NONE

    def update(self, params, force: float, pressure: float, error: float, valve_free: bool, T: float) -> None:
        """One sample of the law, before the planner plans.

        Parameters
        ----------
        params : PlannerParams
            The adaptation's parameters, the area and the pressure range.
        force, pressure : float
            Measured contact force [N] and pressure [bar].
        error : float
            Low-passed shaped reference minus measured force [N].
        valve_free : bool
            The last voltage was strictly inside its limits, and the shaper passes the reference.
        T : float
            Period [s].
        """
        if self.fault:
            return
        fault = self._check(force, pressure, params.adaptation_min_force)
        self.force_prev, self.pressure_prev = force, pressure
        if fault:
            self.fault = fault
            self.weights = list(self.good_prev)
            self.inverse.set_linear_weights(self.weights)
            self.warning = (f"the measured force {FAULT_TEXT[fault]}: the planner's adaptation is frozen until "
                            "reset, with the last good weights")
            return
        P = params
        w, w0 = self.weights, self.shipped
        delay = min(max(round(P.lead_time / T), 1), MAX_DELAY)
        reg = self.history[(self.head - delay) % MAX_DELAY] if delay <= self.filled else None
        dead = P.adaptation_deadzone
        e_force = error - min(max(error, -dead), dead)
        k_force = 1.0 / (P.area * BAR)
        if (reg is not None and e_force != 0.0 and valve_free and force > P.adaptation_min_force
                and P.p_min < reg[-1] < P.p_max):
            e_p = k_force * e_force
            s = FORCE_SCALE
            norm = 1.0
            for i in range(len(w) - 1):
                norm += (reg[i] / s) * (reg[i] / s)
            g = T * P.adaptation_gain * e_p / norm
            for i in range(len(w) - 1):
                w[i] += g * reg[i] / (s * s)
            w[-1] += g
            self.updates += 1
        leak = T * P.adaptation_leakage
        bound = P.adaptation_bound * k_force
        for i in range(len(w) - 1):
            wi = w[i] - leak * (w[i] - w0[i])
            w[i] = min(max(wi, w0[i] - bound), w0[i] + bound)
        bias_bound = P.adaptation_bound * (P.p_max - P.p_min)
        wi = w[-1] - leak * (w[-1] - w0[-1])
        w[-1] = min(max(wi, w0[-1] - bias_bound), w0[-1] + bias_bound)
        self.inverse.set_linear_weights(w)
        self.samples += 1
        if self.samples >= SNAPSHOT_SAMPLES:
            self.samples = 0
            self.good_prev = self.good
            self.good = list(w)

    def get_state(self) -> dict:
        """The adaptation's complete state (the weights, the snapshots, the fault detector)."""
        state = {f: getattr(self, f) for f in self._state_fields}
        state.update(weights=list(self.weights), good=list(self.good), good_prev=list(self.good_prev),
                     history=[list(row) for row in self.history], pressure_prev=self.pressure_prev,
                     warning=self.warning)
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        n = len(self.shipped)
        for key in ("weights", "good", "good_prev"):
            if len(state[key]) != n:
                raise ValueError(f"adaptation state: key {key!r} has {len(state[key])} entries, expected {n}")
        if len(state["history"]) != MAX_DELAY or any(len(row) != n + 1 for row in state["history"]):
            raise ValueError(f"adaptation state: key 'history' must be {MAX_DELAY} rows of {n + 1}")
        self.weights = [float(x) for x in state["weights"]]
        self.good = [float(x) for x in state["good"]]
        self.good_prev = [float(x) for x in state["good_prev"]]
        self.history = [[float(x) for x in row] for row in state["history"]]
        self.head, self.filled = int(state["head"]) % MAX_DELAY, min(max(int(state["filled"]), 0), MAX_DELAY)
        self.force_prev = float(state["force_prev"])
        self.pressure_moved, self.pressure_prev = float(state["pressure_moved"]), float(state["pressure_prev"])
        self.fault, self.samples, self.updates = int(state["fault"]), int(state["samples"]), int(state["updates"])
        self.warning = str(state["warning"])
        self.inverse.set_linear_weights(self.weights)
