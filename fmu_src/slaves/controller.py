"""GrindingController FMU: the planner and the pressure tracker behind the spec's ports."""
from __future__ import annotations

import os

from pythonfmu.enums import Fmi2Status

from ..controller import GrindingControllerModel
from ..hysteresis import load_model
from ..interface import CONTROLLER
from ..planner import PlannerParams
from ..trackers import TrackerParams
from .base import InitializationError, SpecSlave

#: tolerance on "the step is a multiple of the controller period", relative to the step
STEP_TOLERANCE = 1e-6


class GrindingController(SpecSlave):
    """Controller FMU: reads force_ref, pressure, angle and force; writes voltage.

    The controller runs at its own period ``T``. A communication step of ``n*T``
    runs ``n`` controller samples with the inputs held; a step that is not a
    multiple of ``T`` is refused (fmi2Discard, with a log message). After a failed
    initialization the voltage stays at ``u_min`` and every step is refused.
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
        self.model.tracker.params = self.params_of(TrackerParams)
        self.model.planner.params = self.params_of(PlannerParams)

    def safe_outputs(self) -> None:
        """Voltage at ``u_min``: the valve vents, the tool backs off the work."""
        self.voltage = min(max(self.u_min, 0.0), 10.0)

    def advance(self, current_time: float, step_size: float) -> bool:
        m = self.model
        period = m.period
        n = int(round(step_size / period))
        if n < 1 or abs(step_size - n * period) > STEP_TOLERANCE * step_size:
            self.report(f"doStep at t = {current_time}: communication step {step_size} s is not a "
                        f"positive multiple of the controller period T = {period} s", Fmi2Status.error)
            return False
        force_ref, pressure, angle, force = self.force_ref, self.pressure, self.angle, self.force
        for _ in range(n):
            voltage = m.step(force_ref, pressure, angle, force)
        self.voltage = voltage
        self.pressure_ref = m.pressure_ref
        self.cylinder_force_ref = m.cylinder_force_ref
        return True
