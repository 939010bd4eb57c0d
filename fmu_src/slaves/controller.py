"""GrindingController FMU: the planner and the pressure tracker behind the spec's ports."""
from __future__ import annotations

import math
import os

from ..controller import GrindingControllerModel
from ..hysteresis import load_model
from ..interface import CONTROLLER
from ..planner import PlannerParams
from ..trackers import TrackerParams
from .base import InitializationError, SpecSlave

#: tolerance on "the step is a multiple of the controller period", relative to the step
STEP_TOLERANCE = 1e-6
#: longest communication step, in controller periods (a longer one would hang the host)
MAX_SAMPLES_PER_STEP = 1e15


class GrindingController(SpecSlave):
    """Controller FMU: reads force_ref, pressure, angle and force; writes voltage.

    The controller runs at its own period ``T``. A communication step of ``n*T``
    runs ``n`` controller samples with the inputs held.

    Refused steps (fmi2Discard, an error message naming the cause, the voltage held
    at its last value, the state not advanced): a step that is not a positive
    multiple of ``T``, a non-finite input, ``|angle| > pi``. The next good step
    continues from the held state; no reset is needed.

    Clamped with a warning (once per episode): ``force_ref < 0`` (to 0) and a
    ``pressure`` outside ``[p_min, p_max]``.

    After a failed initialization the voltage is 0 V (the valve vents) and every step is refused.
    """

    spec = CONTROLLER

    def start(self) -> None:
        inverse = None
        if self.planner_model:
            path = os.path.join(self.resources or "", self.planner_model)
            try:
                inverse = load_model(path)
            except (OSError, ValueError) as exc:
                raise InitializationError(f"parameter planner_model = {self.planner_model!r}: {exc}") from exc
        self.model = GrindingControllerModel(self.params_of(TrackerParams), self.params_of(PlannerParams), inverse)
        self._initial_outputs()

    def _initial_outputs(self) -> None:
        """Outputs before the first step: the plan for the current inputs and the holding voltage."""
        m = self.model
        saved = m.planner.get_state()
        m.planner.step(self.force_ref, self.angle, self.force, m.period)
        self.pressure_ref, self.cylinder_force_ref = m.pressure_ref, m.cylinder_force_ref
        m.planner.set_state(saved)
        p = m.tracker.params
        self.voltage = min(max(m.tracker.holding_voltage(self.pressure), p.u_min), p.u_max)

    def apply_params(self) -> None:
        tracker, planner = self.params_of(TrackerParams), self.params_of(PlannerParams)  # both or neither
        self.model.tracker.params, self.model.planner.params = tracker, planner

    def safe_outputs(self) -> None:
        """Voltage at the declared minimum of ``voltage`` (0 V): the valve vents, the tool backs off."""
        self.voltage = self.spec.variable("voltage").min

    def advance(self, current_time: float, step_size: float) -> bool:
        m = self.model
        why = self.refuse_step(current_time, step_size)
        period = m.period
        n = 0 if why is not None else round(step_size / period)
        if why is None and (n < 1 or abs(step_size - n * period) > STEP_TOLERANCE * step_size):
            why = f"communication step {step_size} s is not a positive multiple of the controller period T = {period} s"
        if why is None and n > MAX_SAMPLES_PER_STEP:
            why = f"communication step {step_size} s is more than 1e15 controller periods"
        if why is None and not -math.pi <= self.angle <= math.pi:
            why = f"input angle = {self.angle} rad is outside [-pi, pi] (degrees given for radians?)"
        if why is not None:
            self.report(f"doStep at t = {current_time} refused: {why}; voltage held at {self.voltage} V")
            return False
        force_ref, pressure = self._plausible(current_time)
        angle, force = self.angle, self.force
        for _ in range(n):
            voltage = m.step(force_ref, pressure, angle, force)
        self.voltage = voltage
        self.pressure_ref = m.pressure_ref
        self.cylinder_force_ref = m.cylinder_force_ref
        return True

    def _plausible(self, t: float) -> tuple[float, float]:
        """force_ref and pressure, clamped to their plausible ranges (with a warning per episode)."""
        force_ref, pressure = self.force_ref, self.pressure
        if force_ref < 0.0:
            self.warn_once("force_ref", f"t = {t}: input force_ref = {force_ref} N is negative (a contact "
                                        "force cannot pull); using 0 N")
            force_ref = 0.0
        else:
            self.clear_warning("force_ref")
        lo, hi = self.model.planner.params.p_min, self.model.planner.params.p_max
        if not lo <= pressure <= hi:
            self.warn_once("pressure", f"t = {t}: input pressure = {pressure} bar is outside the valve range "
                                       f"[{lo}, {hi}] bar; clamped")
            pressure = min(max(pressure, lo), hi)
        else:
            self.clear_warning("pressure")
        return force_ref, pressure
