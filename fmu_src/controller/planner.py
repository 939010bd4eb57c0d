"""Force planner: the reference shaped, the force balance with the robot's angle, guide friction and a lead, the
inverse hysteresis model, and the force trim.

.. math::

    F_{p,ref} = F_{plan} - m g \\cos\\alpha + \\hat f + \\hat f_g\\,d + F_{trim},\\qquad
    p_{ref} = \\mathrm{clamp}(H^{-1}(F_{p,ref}), p_{min}, p_{max})

``H^{-1}`` is any hysteresis model of :mod:`fmu_src.controller.hysteresis` fitted in the
force -> pressure direction (the paper's "direct inverse"); without one, the
static line ``p = (F + F_0)/A`` is used. The gravity term uses the robot's angle
:math:`\\alpha` (the ``angle`` input) while ``angle_compensation`` is on (the default); off,
the planner takes :math:`\\alpha = 0` whatever the input, the tool pointing straight down,
as a planner without the robot's angle would (the ablation of Experiment 2's case 5: its
plan is off by :math:`m g (1 - \\cos\\alpha)`, 17 N at 60 degrees for the 3.5 kg tool, of
which the friction's hysteresis takes up part). The inverse maps the cylinder's rod force,
so it carries the piston seal's friction as the bench saw it; the other terms are what
the rod force must add on the workpiece (paper eq. 1).

**The reference shaper.** The force reference :math:`r_k` is first shaped into what the
plant can follow, by a follower :func:`follow` of bounded rate :math:`R`
(``force_rate_limit``) and bounded acceleration :math:`A = R/\\tau_s` (``force_time_constant``
:math:`\\tau_s`), with the reference's rate :math:`w_k = (r_k - r_{k-1})/T` as feedforward.
With :math:`e_k = r_{k-1} - s_{k-1}` (how far the shaped value trails the reference) and
:math:`a = A T`:

.. math::

    (s_k, v_k) &= (r_k, w_k) \\quad\\text{if } |e_k| \\le c T,\\ |w_k| \\le R,\\ |w_k - v_{k-1}| \\le a
        \\quad\\text{(on the reference: passed unchanged)} \\\\
    g_k &= e_k/(\\tau_s + T) \\text{, raised to } \\mathrm{sign}(e_k)\\min(c, |e_k|/T)
        \\text{ where it is slower than the creep } c = \\epsilon R \\\\
    v^*_k &= \\mathrm{clamp}(\\mathrm{clamp}(w_k, -R, R) + g_k, -R, R),\\quad
    v_k = v_{k-1} + \\mathrm{clamp}(v^*_k - v_{k-1}, -a, a),\\quad s_k = s_{k-1} + T v_k

Toward a constant reference it accelerates at :math:`A`, runs at most at :math:`R`, approaches
on a first-order law, :math:`e_{k+1} = e_k\\,\\tau_s/(\\tau_s + T)`, and covers the last
:math:`c(\\tau_s + T)` at the creep speed :math:`c` (:data:`CREEP` :math:`\\epsilon = 10^{-3}`:
0.5 N/s at the default :math:`R`), so that it lands exactly, in finite time and without
overshoot, with a last step of its rate of at most :math:`c` (a landing on the first-order
law alone would step the rate by up to :math:`a` in one sample, which the rate-dependent
inverse turns into a one-sample pressure blip). Its rate is otherwise continuous, so the
inverse never sees an infinite rate nor a jump of it (a step fed to it unshaped planned a
one-sample pressure spike 45 % above the step's final pressure). A reference whose rate and acceleration stay
within :math:`R` and :math:`A` is passed exactly once the follower is on it: the chirp and
the multisine of cases 3-4 (at most 220 N/s and 3200 N/s^2), after their start from the
plant's force. Two followers run: the **shaped reference** :math:`s` follows :math:`r`
itself (what the contact force should follow: the trim's reference and the direction of
the guide friction), and the **planned force** :math:`F_{plan}` follows :math:`r` plus the
lead. Both start at the measured force, so a reference that differs from it at the start
is a step from it, whichever sample it arrives on.

* **guide friction** :math:`\\hat f_g\\,d` (``guide_friction``, the plant's 1 N by
  default): the guide acts on the load end, so no model of the rod force knows it.
  Its direction :math:`d \\in [-1, 1]` is that of the planned motion, from a play
  operator of threshold ``friction_band`` on the shaped reference:
  :math:`x_k = (s_k - y_k)/r`, :math:`y_k = \\mathrm{play}_r(s)_k`,
  :math:`d_k = x_k(3 - x_k^2)/2`. It turns over while the reference reverses by
  :math:`2r`, continuously and with a continuous rate (the smoothstep), so that the
  rate-dependent inverse is not fed a step in its input's rate.
* **lead** :math:`F_{lead,k} = \\mathrm{clamp}(\\tau_{ff}\\,w_k, -L, L)` (``lead_time``,
  ``lead_limit``), added to the planned force's reference: the line and the load end lag
  the planned rod force on the workpiece (``build_tools/report/lag_budget.py``), a lag the
  load-cell bench on which ``H^{-1}`` is identified hardly has. On a reference within the
  shaper's bounds the plan is :math:`r + \\tau_{ff}\\dot r`; a step's lead is one bounded
  sample that the planned force's follower absorbs (its plan is the shaped reference).

The **force trim** closes a loop on the measured contact force, for what an open-loop
plan cannot reach. It is a PI on the error between the shaped reference and the measured
force, low-passed by two first-order stages of time constant ``force_filter_time``
:math:`\\tau_f` (the trim must stay well below the pressure loop's bandwidth, and the
measured force is noisy), with smooth windup protection:

.. math::

    e_{1,k} &= e_{1,k-1} + c\\,(s_k - F_k - e_{1,k-1}),\\quad
    e_k = e_{k-1} + c\\,(e_{1,k} - e_{k-1}),\\quad c = T/(\\tau_f + T) \\\\
    w_k &= \\frac{1 - (\\delta/e_k)^2}{(1 + (e_k/b)^2)^2} \\text{ for } |e_k| > \\delta,\\ 0 \\text{ else},\\qquad
    I_k = \\mathrm{clamp}(I_{k-1} + T k_{trim} w_k e_k, -I_{max}, I_{max})
    \\quad\\text{unless } e_k (r_k - s_k) > 0 \\\\
    F_{trim,k} &= I_k + K_{p,trim}\\, b \\tanh(e_k / b)

with the gains ``force_trim_gain`` :math:`k_{trim}` [1/s] and ``force_trim_kp``, the band
``force_trim_band`` :math:`b` [N], the dead band ``force_trim_deadband`` :math:`\\delta` [N]
and ``trim_limit`` :math:`I_{max}` [N]. The first factor of :math:`w` lets the integral act
fully on errors well inside the band and hardly on the large, transient errors of a jump;
the numerator is a dead band that fades it out continuously toward :math:`|e| = \\delta`: the
piston seal sticks, so an integral that keeps pushing on a residue it can hardly move creeps
on until the seal gives, and the force overshoots and hunts (the classic cure; the force then
settles within about :math:`\\delta` of the reference). While the
shaped reference is still on its way to the reference (:math:`s_k \\ne r_k`), the integral
holds for an error in the direction the shaped reference still moves: the force trailing it
is the loop's lag, which the plan closes by itself (integrating it wound the trim up and
made the force overshoot by 2.3 % on the unshaped step); an error against that direction,
the force running ahead of its reference, is the plan's excess, and is integrated. The
proportional part saturates smoothly at :math:`K_{p,trim} b`. The trim's output never steps.

**The paper's configuration** (``paper_configuration = true``) plans the reference as it
comes, :math:`s_k = r_k` and :math:`F_{plan,k} = r_k + F_{lead,k}`, and leaves the trim off
(:math:`F_{trim} = 0`): the paper's planner, open loop in force. The start below is the same.

**Adaptation** (``planner_adaptation = true``): before it plans, every sample moves the
inverse's linear output layer by :class:`~fmu_src.controller.adaptation.Adaptation` (its
module gives the law, its guards and its faults); off, the inverse is the model as given.

Start (:meth:`ForcePlanner.start`, at the first sample): every memory as if the plant had
rested at its measured force :math:`F_0` and pressure :math:`p_0` forever: both followers
at :math:`F_0` with zero rate, the lead's previous reference at :math:`F_0`, the guide
friction's play at :math:`F_0` (no direction), the trim's error filters and integral at 0,
and the inverse at rest at the rod force that balances :math:`F_0`,
:math:`v_0 = F_0 - m g \\cos\\alpha + \\hat f`, with the play memory whose output is
:math:`p_0` (:meth:`~fmu_src.controller.hysteresis.HysteresisModel.rest_at`). So the first
plan is the measured pressure, and the tracker, which starts at the held pressure, starts
at its holding voltage.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..parameters import param
from .adaptation import Adaptation
from .hysteresis import play, static_inverse


@dataclass
class PlannerParams:
    """Model knowledge of the planner (defaults match the default plant), the reference shaper and the force trim.

    ``lead_time``, ``force_filter_time``, the trim's gains and the shaper's bounds are outputs of
    ``grindfmu tune`` (:mod:`build_tools.experiments.tuning`). ``paper_configuration = true`` is the
    paper's exact configuration: the reference not shaped and the trim off.
    """

    m0: float = param(1.5, "kg", "mass of the moving end", min=1e-9)
    m_l: float = param(2.0, "kg", "mass of the tool load", min=0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration")
    angle_compensation: bool = param(True, None, "plan gravity's axial share m g cos(angle) at the input "
                                     "angle (off: at angle 0, the tool pointing down)", tunable=True)
    friction_estimate: float = param(0.0, "N", "friction estimate added to the cylinder force", tunable=True)
    guide_friction: float = param(1.0, "N", "guide friction the plan adds in the direction of the planned motion",
                                  min=0.0, tunable=True)
    friction_band: float = param(1.0, "N", "reversal of the force reference over which the guide friction "
                                 "turns over (play threshold)", min=1e-6, tunable=True)
    lead_time: float = param(0.03, "s", "lead on the force reference (line and load-end lag)", min=0.0,
                             tunable=True)
    lead_limit: float = param(5.0, "N", "bound on the lead's share of the planned cylinder force", min=0.0,
                              tunable=True)
    area: float = param(3.5e-4, "m2", "piston area, for the static inverse", min=1e-9)
    f_0: float = param(60.0, "N", "rod-side preload, for the static inverse")
    p_min: float = param(0.0, "bar", "lowest planned pressure")
    p_max: float = param(6.5, "bar", "highest planned pressure")
    force_rate_limit: float = param(500.0, "N/s", "reference shaper: bound on the rate of the shaped force "
                                    "reference and of the planned force", min=1e-6, tunable=True)
    force_time_constant: float = param(0.04, "s", "reference shaper: time constant of the approach to the "
                                       "reference (the acceleration is bounded by force_rate_limit over it)",
                                       min=1e-6, tunable=True)
    force_trim_gain: float = param(25.0, "1/s", "force trim integral gain", min=0.0, tunable=True)
    force_trim_kp: float = param(0.4, None, "force trim proportional gain", min=0.0, tunable=True)
    force_trim_band: float = param(5.0, "N", "force trim band: the integral fades out for errors beyond it, "
                                   "the proportional part saturates smoothly at kp times it", min=1e-6, tunable=True)
    force_trim_deadband: float = param(0.25, "N", "force trim dead band: the integral fades out for errors below "
                                       "it (the seal's stiction)", min=0.0, tunable=True)
    force_filter_time: float = param(0.0015, "s", "time constant of each of the two low-pass stages on the "
                                     "measured force (force trim)", min=0.0, tunable=True)
    trim_limit: float = param(20.0, "N", "bound on the force trim's integral", min=0.0, tunable=True)
    planner_adaptation: bool = param(False, None, "adapt the inverse model's linear output layer (its gain, PI "
                                     "weights and offset) online to the measured pressure and contact force "
                                     "(self-commissioning; off: the model as shipped)", tunable=True)
    adaptation_gain: float = param(20.0, "1/s", "adaptation: rate of the normalized gradient step", min=0.0,
                                   tunable=True)
    adaptation_deadzone: float = param(0.5, "N", "adaptation: force errors below it teach nothing (noise, "
                                       "stiction)", min=0.0, tunable=True)
    adaptation_leakage: float = param(0.001, "1/s", "adaptation: leakage of the weights toward the shipped ones",
                                      min=0.0, tunable=True)
    adaptation_bound: float = param(0.5, None, "adaptation: bound on each weight's change, as a fraction of the "
                                    "static line's gain 1/(A 1e5) (the offset's: of p_max - p_min)", min=0.0,
                                    tunable=True)
    adaptation_min_force: float = param(2.0, "N", "adaptation: least measured force taken as the tool in contact",
                                        min=0.0, tunable=True)
    paper_configuration: bool = param(False, None, "the paper's exact configuration: the force reference planned "
                                      "as it comes (not shaped) and the force trim off, open loop in force")

    @property
    def mass(self) -> float:
        """Total moving mass [kg]."""
        return self.m0 + self.m_l

    def problems(self) -> list[str]:
        """Relations between parameters that bounds alone cannot express."""
        if self.p_min >= self.p_max:
            return [f"parameter p_min = {self.p_min} must be below p_max = {self.p_max}"]
        return []


#: the reference shaper's creep: the least speed of its approach, as a fraction of its rate bound
CREEP = 1e-3


def follow(target: float, target_prev: float, rate: float, shaped: float, shaped_rate: float, rate_limit: float,
           time_constant: float, T: float) -> tuple[float, float]:
    """One sample of the reference shaper (the module's docstring gives the law).

    Parameters
    ----------
    target, target_prev : float
        The reference now and one sample before [N].
    rate : float
        The reference's rate, its feedforward [N/s].
    shaped, shaped_rate : float
        The shaped value and its rate after the previous sample [N, N/s].
    rate_limit : float
        Bound on the shaped rate, ``R`` [N/s].
    time_constant : float
        Time constant of the approach, ``tau_s``; the acceleration is bounded by ``R/tau_s`` [s].
    T : float
        Period [s].

    Returns
    -------
    tuple of float
        The shaped value and its rate after this sample [N, N/s].
    """
    behind = target_prev - shaped
    a = rate_limit * T / time_constant
    creep = CREEP * rate_limit
    if abs(behind) <= creep * T and -rate_limit <= rate <= rate_limit and -a <= rate - shaped_rate <= a:
        return target, rate
    feedforward = min(max(rate, -rate_limit), rate_limit)
    approach = behind / (time_constant + T)
    if abs(approach) < creep:  # the last stretch at the creep speed, never past the reference
        approach = math.copysign(min(creep, abs(behind) / T), behind)
    wanted = min(max(feedforward + approach, -rate_limit), rate_limit)
    shaped_rate = shaped_rate + min(max(wanted - shaped_rate, -a), a)
    return shaped + T * shaped_rate, shaped_rate


class ForcePlanner:
    """Plans the desired pressure for a desired contact force.

    Parameters
    ----------
    params : PlannerParams, optional
        Masses, friction, lead, limits, reference shaper and force trim.
    inverse : hysteresis model, optional
        Force -> pressure model with ``restart``/``rest_at``/``step``/``get_state``/``set_state``;
        the static line of the default cylinder if omitted.
    """

    _state_fields = ("trim", "integral", "error_filtered", "error_filtered2", "direction_play", "force_ref_prev",
                     "shaped", "shaped_rate", "target_prev", "planned", "planned_rate", "cylinder_force_ref",
                     "pressure_ref")

    def __init__(self, params: PlannerParams | None = None, inverse=None):
        self.params = params if params is not None else PlannerParams()
        self.inverse = inverse if inverse is not None else static_inverse(self.params.area, self.params.f_0)
        self.adaptation = Adaptation(self.inverse)
        self.reset()
        self.cylinder_force_ref = 0.0
        self.pressure_ref = 0.0

    def cylinder_force_for(self, force_ref: float, angle: float) -> float:
        """Cylinder force that balances ``force_ref`` at ``angle`` at rest [N] (paper eq. 1, no friction, no lead).

        With ``angle_compensation`` off, ``angle`` is taken as 0.
        """
        P = self.params
        cos_angle = math.cos(angle) if P.angle_compensation else 1.0
        return force_ref - P.mass * P.g * cos_angle + P.friction_estimate

    def reset(self) -> None:
        """Forget every memory; the next :meth:`step` starts from the plant's state (:meth:`start`)."""
        self.started = False
        for f in self._state_fields[:-2]:
            setattr(self, f, 0.0)
        self.adaptation.reset()
        self.inverse.restart()

    def start(self, angle: float, force: float, pressure: float) -> None:
        """Every memory as if the plant had rested at ``force`` [N] and ``pressure`` [bar] at ``angle`` [rad] forever.

        The followers, the lead's previous reference and the guide friction's play at the
        measured force, the trim at 0, and the inverse at rest at the rod force that balances
        the measured force, with the play memory whose output is the measured pressure.
        """
        self.shaped = self.planned = self.target_prev = self.force_ref_prev = self.direction_play = force
        self.shaped_rate = self.planned_rate = 0.0
        self.error_filtered = self.error_filtered2 = self.trim = self.integral = 0.0
        self.inverse.rest_at(self.cylinder_force_for(force, angle), pressure)
        self.started = True

    def step(self, force_ref: float, angle: float, force: float, pressure: float, T: float,
             valve_free: bool = True) -> float:
        """One planner period.

        Parameters
        ----------
        force_ref : float
            Desired contact force [N].
        angle : float
            Angle between the tool axis and gravity [rad].
        force : float
            Measured contact force [N]: the start and the force trim.
        pressure : float
            Measured pressure [bar]: the start and the adaptation.
        T : float
            Period [s].
        valve_free : bool
            The last voltage was strictly inside its limits (the adaptation learns only then).

        Returns
        -------
        float
            Desired pressure [bar]; also kept in :attr:`pressure_ref`.
        """
        P = self.params
        if not self.started:
            self.start(angle, force, pressure)
        rate = (force_ref - self.force_ref_prev) / T
        lead = min(max(P.lead_time * rate, -P.lead_limit), P.lead_limit)
        target = force_ref + lead
        if P.paper_configuration:  # the reference as it comes
            self.shaped, self.shaped_rate, self.planned, self.planned_rate = force_ref, rate, target, rate
        else:
            R, tau = P.force_rate_limit, P.force_time_constant
            self.shaped, self.shaped_rate = follow(force_ref, self.force_ref_prev, rate, self.shaped,
                                                   self.shaped_rate, R, tau, T)
            self.planned, self.planned_rate = follow(target, self.target_prev, rate, self.planned,
                                                     self.planned_rate, R, tau, T)
        self.force_ref_prev, self.target_prev = force_ref, target
        self.direction_play = play(self.shaped, self.direction_play, P.friction_band)
        x = (self.shaped - self.direction_play) / P.friction_band
        direction = x * (1.5 - 0.5 * x * x)  # smoothstep: the turn-over starts and ends at zero rate
        c = T / (P.force_filter_time + T)
        self.error_filtered += c * (self.shaped - force - self.error_filtered)
        self.error_filtered2 += c * (self.error_filtered - self.error_filtered2)
        if P.planner_adaptation:
            # the plan is what it is meant to be only while the shaper passes the reference
            self.adaptation.update(P, force, pressure, self.error_filtered2, valve_free and self.shaped == force_ref, T)
        if not P.paper_configuration:
            error, band, dead = self.error_filtered2, P.force_trim_band, P.force_trim_deadband
            x = error / band
            if P.force_trim_gain > 0.0 and abs(error) > dead and error * (force_ref - self.shaped) <= 0.0:
                weight = (1.0 - (dead / error) * (dead / error)) / ((1.0 + x * x) * (1.0 + x * x))
                integral = self.integral + T * P.force_trim_gain * weight * error
                self.integral = min(max(integral, -P.trim_limit), P.trim_limit)
            self.trim = self.integral + P.force_trim_kp * band * math.tanh(x)
        else:
            self.trim = 0.0
        self.cylinder_force_ref = (self.cylinder_force_for(self.planned, angle) + P.guide_friction * direction
                                   + self.trim)
        p = self.inverse.step(self.cylinder_force_ref)
        self.adaptation.remember(p)
        self.pressure_ref = min(max(p, P.p_min), P.p_max)
        return self.pressure_ref

    def get_state(self) -> dict:
        """The complete internal state, including the inverse model's."""
        state = {f: getattr(self, f) for f in self._state_fields}
        state.update(started=self.started, inverse=self.inverse.get_state(), adaptation=self.adaptation.get_state())
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        for f in self._state_fields:
            setattr(self, f, float(state[f]))
        self.started = bool(state["started"])
        self.inverse.set_state(state["inverse"])
        self.adaptation.set_state(state["adaptation"])
