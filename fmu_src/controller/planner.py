"""Force planner: force balance with the robot's angle, guide friction and a lead, then the inverse hysteresis model.

.. math::

    F_{p,ref} = F_{ref} - m g \\cos\\alpha + \\hat f + \\hat f_g\\,d + F_{lead} + F_{trim},\\qquad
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
the rod force must add on the workpiece (paper eq. 1):

* **guide friction** :math:`\\hat f_g\\,d` (``guide_friction``, the plant's 1 N by
  default): the guide acts on the load end, so no model of the rod force knows it.
  Its direction :math:`d \\in [-1, 1]` is that of the planned motion, from a play
  operator of threshold ``friction_band`` on the force reference:
  :math:`x_k = (F_{ref,k} - y_k)/r`, :math:`y_k = \\mathrm{play}_r(F_{ref})_k`,
  :math:`d_k = x_k(3 - x_k^2)/2`. It turns over while the reference reverses by
  :math:`2r`, continuously and with a continuous rate (the smoothstep), so that the
  rate-dependent inverse is not fed a step in its input's rate.
* **lead** :math:`F_{lead,k} = \\mathrm{clamp}(\\tau_{ff}(F_{ref,k} - F_{ref,k-1})/T,
  -L, L)` (``lead_time``, ``lead_limit``): the line and the load end lag the
  planned rod force on the workpiece (``build_tools/report/lag_budget.py``), a lag the
  load-cell bench on which ``H^{-1}`` is identified hardly has. The bound keeps a
  reference step from planning a spike.

The optional **force trim** closes a loop on the measured contact force, for what
an open-loop plan cannot reach. It is a PI on the error between the force
reference and the measured force low-passed by two first-order stages of time
constant ``force_filter_time`` :math:`\\tau_f` (the trim must stay well below the
pressure loop's bandwidth, and the measured force is noisy), with smooth windup
protection instead of switching logic:

.. math::

    F_{f1,k} &= F_{f1,k-1} + c\\,(F_k - F_{f1,k-1}),\\quad
    F_{f2,k} = F_{f2,k-1} + c\\,(F_{f1,k} - F_{f2,k-1}),\\quad c = T/(\\tau_f + T) \\\\
    e_k &= F_{ref,k} - F_{f2,k},\\qquad w_k = 1/(1 + (e_k/b)^2)^2 \\\\
    I_k &= \\mathrm{clamp}(I_{k-1} + T k_{trim} w_k e_k, -I_{max}, I_{max}),\\qquad
    F_{trim,k} = I_k + K_{p,trim}\\, b \\tanh(e_k / b)

with the gains ``force_trim_gain`` :math:`k_{trim}` [1/s] and ``force_trim_kp``,
the band ``force_trim_band`` :math:`b` [N] and ``trim_limit`` :math:`I_{max}` [N].
The weight :math:`w` lets the integral act fully on errors well inside the band
and hardly on the large, transient errors of a step (which would wind it up),
and the proportional part saturates smoothly at :math:`K_{p,trim} b`: no term
switches, so the trim injects no steps. Both gains are 0 by default, so the
planner is open loop in force, as in the paper.

Start: on the first sample the filter starts at the measured force and the lead's
previous reference at the reference (no lead), as if they had been held; the play
operator starts so that the direction is the one the reference asks of the measured
force, :math:`x_0 = \\mathrm{clamp}((F_{ref,0} - F_0)/r, -1, 1)` (a run that starts at
40 N on an unloaded tool plans an upward motion, as a step from 0 to 40 N does).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..parameters import param
from .hysteresis import play, static_inverse


@dataclass
class PlannerParams:
    """Model knowledge of the planner (defaults match the default plant) and the force trim.

    ``lead_time`` and ``force_filter_time`` are outputs of ``grindfmu tune``
    (:mod:`build_tools.experiments.tuning`); the trim gains are 0 (off) here, and the tuned
    ones are what ``grindfmu run --force-trim`` sets.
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
    lead_time: float = param(0.02, "s", "lead on the force reference (line and load-end lag)", min=0.0,
                             tunable=True)
    lead_limit: float = param(5.0, "N", "bound on the lead's share of the planned cylinder force", min=0.0,
                              tunable=True)
    area: float = param(3.5e-4, "m2", "piston area, for the static inverse", min=1e-9)
    f_0: float = param(60.0, "N", "rod-side preload, for the static inverse")
    p_min: float = param(0.0, "bar", "lowest planned pressure")
    p_max: float = param(6.5, "bar", "highest planned pressure")
    force_trim_gain: float = param(0.0, "1/s", "force trim integral gain (0 = off)", min=0.0, tunable=True)
    force_trim_kp: float = param(0.0, None, "force trim proportional gain (0 = off)", min=0.0, tunable=True)
    force_trim_band: float = param(5.0, "N", "force trim band: the integral fades out for errors beyond it, "
                                   "the proportional part saturates smoothly at kp times it", min=1e-6, tunable=True)
    force_filter_time: float = param(0.002, "s", "time constant of each of the two low-pass stages on the "
                                     "measured force (force trim)", min=0.0, tunable=True)
    trim_limit: float = param(20.0, "N", "bound on the force trim's integral", min=0.0, tunable=True)

    @property
    def mass(self) -> float:
        """Total moving mass [kg]."""
        return self.m0 + self.m_l

    def problems(self) -> list[str]:
        """Relations between parameters that bounds alone cannot express."""
        if self.p_min >= self.p_max:
            return [f"parameter p_min = {self.p_min} must be below p_max = {self.p_max}"]
        return []


class ForcePlanner:
    """Plans the desired pressure for a desired contact force.

    Parameters
    ----------
    params : PlannerParams, optional
        Masses, friction, lead, limits and force trim.
    inverse : hysteresis model, optional
        Force -> pressure model with ``reset``/``step``/``get_state``/``set_state``;
        the static line of the default cylinder if omitted.
    """

    _state_fields = ("trim", "integral", "force_filtered", "force_filtered2", "direction_play", "force_ref_prev",
                     "cylinder_force_ref", "pressure_ref")

    def __init__(self, params: PlannerParams | None = None, inverse=None):
        self.params = params if params is not None else PlannerParams()
        self.inverse = inverse if inverse is not None else static_inverse(self.params.area, self.params.f_0)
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
        """Forget the trim, the filters and the model's history (they restart from the next inputs)."""
        self.started = False
        self.trim = self.integral = 0.0
        self.force_filtered = self.force_filtered2 = self.direction_play = self.force_ref_prev = 0.0
        self.inverse.restart()

    def step(self, force_ref: float, angle: float, force: float, T: float) -> float:
        """One planner period.

        Parameters
        ----------
        force_ref : float
            Desired contact force [N].
        angle : float
            Angle between the tool axis and gravity [rad].
        force : float
            Measured contact force [N]; used only by the force trim.
        T : float
            Period [s].

        Returns
        -------
        float
            Desired pressure [bar]; also kept in :attr:`pressure_ref`.
        """
        P = self.params
        if not self.started:
            self.force_filtered = self.force_filtered2 = force
            self.force_ref_prev = force_ref
            # the motion the reference asks of the measured force: play output so that x = clamp((F_ref - F)/r)
            x0 = min(max((force_ref - force) / P.friction_band, -1.0), 1.0)
            self.direction_play = force_ref - P.friction_band * x0
            self.started = True
        lead = min(max(P.lead_time * (force_ref - self.force_ref_prev) / T, -P.lead_limit), P.lead_limit)
        self.force_ref_prev = force_ref
        self.direction_play = play(force_ref, self.direction_play, P.friction_band)
        x = (force_ref - self.direction_play) / P.friction_band
        direction = x * (1.5 - 0.5 * x * x)  # smoothstep: the turn-over starts and ends at zero rate
        c = T / (P.force_filter_time + T)
        self.force_filtered += c * (force - self.force_filtered)
        self.force_filtered2 += c * (self.force_filtered - self.force_filtered2)
        band = P.force_trim_band
        error = force_ref - self.force_filtered2
        x = error / band
        if P.force_trim_gain > 0.0:
            weight = 1.0 / ((1.0 + x * x) * (1.0 + x * x))
            integral = self.integral + T * P.force_trim_gain * weight * error
            self.integral = min(max(integral, -P.trim_limit), P.trim_limit)
        self.trim = self.integral + P.force_trim_kp * band * math.tanh(x)
        self.cylinder_force_ref = (self.cylinder_force_for(force_ref, angle) + P.guide_friction * direction
                                   + lead + self.trim)
        p = self.inverse.step(self.cylinder_force_ref)
        self.pressure_ref = min(max(p, P.p_min), P.p_max)
        return self.pressure_ref

    def get_state(self) -> dict:
        """The complete internal state, including the inverse model's."""
        state = {f: getattr(self, f) for f in self._state_fields}
        state.update(started=self.started, inverse=self.inverse.get_state())
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        for f in self._state_fields:
            setattr(self, f, float(state[f]))
        self.started = bool(state["started"])
        self.inverse.set_state(state["inverse"])
