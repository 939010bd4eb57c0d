"""Grinding force controller: the planner and a pressure tracker, as one discrete-time block.

This is the algorithm inside GrindingController.fmu, free of any FMI detail.
"""
from __future__ import annotations

from .planner import ForcePlanner, PlannerParams
from .trackers import Tracker, TrackerParams, make_tracker

#: tolerance on "the step is a multiple of the controller period", relative to the step
STEP_TOLERANCE = 1e-6
#: longest communication step, in controller periods (a longer one would hang the host)
MAX_SAMPLES_PER_STEP = 1e15


def samples_per_step(step: float, period: float) -> int:
    """Controller samples in a communication step: ``n`` if ``step = n period`` (within
    :data:`STEP_TOLERANCE` of the step, at most :data:`MAX_SAMPLES_PER_STEP`), else 0."""
    if not 0.0 < step < float("inf"):
        return 0
    n = round(step / period)
    if n < 1 or abs(step - n * period) > STEP_TOLERANCE * step or n > MAX_SAMPLES_PER_STEP:
        return 0
    return n


class GrindingControllerModel:
    """Planner (force balance + inverse hysteresis) followed by a pressure tracker.

    Parameters
    ----------
    tracker_params : TrackerParams, optional
        Tracker choice, gains, period and voltage limits.
    planner_params : PlannerParams, optional
        Masses, friction estimate, pressure limits and force trim.
    inverse : hysteresis model, optional
        Identified force -> pressure model; the static line if omitted.
    """

    def __init__(self, tracker_params: TrackerParams | None = None,
                 planner_params: PlannerParams | None = None, inverse=None):
        self.planner = ForcePlanner(planner_params, inverse)
        self.tracker: Tracker = make_tracker(tracker_params)
        self.voltage = 0.0

    @property
    def period(self) -> float:
        """Controller sample period T [s]."""
        return self.tracker.params.T

    @property
    def pressure_ref(self) -> float:
        """Last planned pressure [bar]."""
        return self.planner.pressure_ref

    @property
    def cylinder_force_ref(self) -> float:
        """Last planned cylinder force [N]."""
        return self.planner.cylinder_force_ref

    def reset(self) -> None:
        """Restart bumplessly from the next sample."""
        self.planner.reset()
        self.tracker.reset()

    def step(self, force_ref: float, pressure: float, angle: float, force: float) -> float:
        """One controller sample.

        Parameters
        ----------
        force_ref : float
            Desired contact force [N].
        pressure : float
            Measured valve pressure [bar].
        angle : float
            Angle between the tool axis and gravity [rad].
        force : float
            Measured contact force [N] (used by the optional force trim).

        Returns
        -------
        float
            Valve voltage [V].
        """
        limits = self.tracker.params
        p_ref = self.planner.step(force_ref, angle, force, pressure, self.period,
                                  limits.u_min < self.voltage < limits.u_max)
        self.voltage = self.tracker.step(p_ref, pressure)
        return self.voltage

    def get_state(self) -> dict:
        """The complete internal state as a plain dict."""
        return {"planner": self.planner.get_state(), "tracker": self.tracker.get_state(),
                "voltage": self.voltage}

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        self.planner.set_state(state["planner"])
        self.tracker.set_state(state["tracker"])
        self.voltage = float(state["voltage"])
