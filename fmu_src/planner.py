"""Open-loop force planner: force balance with the robot's angle, then the inverse hysteresis model.

.. math::

    F_{p,ref} = F_{ref} - m g \\cos\\alpha + \\hat f + F_{trim},\\qquad
    p_{ref} = \\mathrm{clamp}(H^{-1}(F_{p,ref}), p_{min}, p_{max})

``H^{-1}`` is any hysteresis model of :mod:`fmu_src.hysteresis` fitted in the
force -> pressure direction (the paper's "direct inverse"); without one, the
static line ``p = (F + F_0)/A`` is used.

The optional force trim closes a loop on the measured contact force, for what
an open-loop plan cannot reach (friction, the valve's and line's lag). It is a
PI on the force error :math:`e = F_{ref} - F`, limited to a band so that large
transients (a step) do not wind it up:

.. math::

    F_{trim} = K_{p,trim}\\,\\mathrm{clamp}(e, -b, b) + I,\\qquad
    \\dot I = k_{trim}\\, e \\ \\text{while } |e| < b,\\qquad |I| \\le I_{max}

with the gains ``force_trim_kp`` and ``force_trim_gain`` [1/s], the band
``force_trim_band`` [N] and ``trim_limit`` [N]. Both gains are 0 by default, so
the planner is open loop in force, as in the paper.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .hysteresis import static_inverse
from .parameters import param


@dataclass
class PlannerParams:
    """Model knowledge of the planner (defaults match the default plant)."""

    m0: float = param(1.5, "kg", "mass of the moving end", min=1e-9)
    m_l: float = param(2.0, "kg", "mass of the tool load", min=0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration")
    friction_estimate: float = param(0.0, "N", "friction estimate added to the cylinder force", tunable=True)
    area: float = param(3.5e-4, "m2", "piston area, for the static inverse", min=1e-9)
    f_0: float = param(60.0, "N", "rod-side preload, for the static inverse")
    p_min: float = param(0.0, "bar", "lowest planned pressure")
    p_max: float = param(6.5, "bar", "highest planned pressure")
    force_trim_gain: float = param(0.0, "1/s", "force trim integral gain (0 = off)", min=0.0, tunable=True)
    force_trim_kp: float = param(0.0, None, "force trim proportional gain (0 = off)", min=0.0, tunable=True)
    force_trim_band: float = param(5.0, "N", "force errors the trim acts on: the integral runs inside "
                                   "+-band, the proportional part saturates at it", min=0.0, tunable=True)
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
        Masses, friction estimate and limits.
    inverse : hysteresis model, optional
        Force -> pressure model with ``reset``/``step``/``get_state``/``set_state``;
        the static line of the default cylinder if omitted.
    """

    def __init__(self, params: PlannerParams | None = None, inverse=None):
        self.params = params if params is not None else PlannerParams()
        self.inverse = inverse if inverse is not None else static_inverse(self.params.area, self.params.f_0)
        self.trim = 0.0
        self.cylinder_force_ref = 0.0
        self.pressure_ref = 0.0

    def cylinder_force_for(self, force_ref: float, angle: float) -> float:
        """Cylinder force that balances ``force_ref`` at ``angle`` [N] (paper eq. 1 at rest)."""
        P = self.params
        return force_ref - P.mass * P.g * math.cos(angle) + P.friction_estimate

    def reset(self) -> None:
        """Forget the trim and the model's history (it restarts from its next input)."""
        self.trim = 0.0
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
        error = force_ref - force
        band = P.force_trim_band
        if P.force_trim_gain > 0.0 and -band < error < band:
            trim = self.trim + T * P.force_trim_gain * error
            self.trim = min(max(trim, -P.trim_limit), P.trim_limit)
        proportional = P.force_trim_kp * min(max(error, -band), band)
        self.cylinder_force_ref = self.cylinder_force_for(force_ref, angle) + self.trim + proportional
        p = self.inverse.step(self.cylinder_force_ref)
        self.pressure_ref = min(max(p, P.p_min), P.p_max)
        return self.pressure_ref

    def get_state(self) -> dict:
        """The complete internal state, including the inverse model's."""
        return {"trim": self.trim, "cylinder_force_ref": self.cylinder_force_ref,
                "pressure_ref": self.pressure_ref, "inverse": self.inverse.get_state()}

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        self.trim = float(state["trim"])
        self.cylinder_force_ref = float(state["cylinder_force_ref"])
        self.pressure_ref = float(state["pressure_ref"])
        self.inverse.set_state(state["inverse"])

