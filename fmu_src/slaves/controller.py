"""GrindingController FMU: the planner and the pressure tracker behind the spec's ports."""
from __future__ import annotations

import json
import math
import os

from ..controller import GrindingControllerModel
from ..hysteresis import load_model
from ..interface import CONTROLLER
from ..planner import PlannerParams
from ..trackers import TrackerParams
from .base import ERROR, OK, ModelError, SpecSlave

#: tolerance on "the step is a multiple of the controller period", relative to the step
STEP_TOLERANCE = 1e-6
#: longest communication step, in controller periods (a longer one would hang the host)
MAX_SAMPLES_PER_STEP = 1e15

_SLOTS = CONTROLLER.slots()
_FORCE_REF, _PRESSURE, _ANGLE, _FORCE = (_SLOTS[n][1] for n in ("force_ref", "pressure", "angle", "force"))
_VOLTAGE, _PRESSURE_REF, _CYLINDER_FORCE_REF = (_SLOTS[n][1] for n in ("voltage", "pressure_ref", "cylinder_force_ref"))


class GrindingController(SpecSlave):
    """Controller FMU: reads force_ref, pressure, angle and force; writes voltage.

    The controller runs at its own period ``T``. A communication step of ``n*T``
    runs ``n`` controller samples with the inputs held.

    Refused steps (fmi2Error, an error message naming the cause, the voltage held
    at its last value, the state not advanced): a step that is not a positive
    multiple of ``T``, a non-finite input, ``|angle| > pi``. The next good step
    continues from the held state; no reset is needed.

    Clamped with a warning (once per episode): ``force_ref < 0`` (to 0) and a
    ``pressure`` outside ``[p_min, p_max]``.

    After a failed initialization the voltage is 0 V (the valve vents) and every step is refused.
    """

    spec = CONTROLLER

    def __init__(self, *args):
        super().__init__(*args)
        self._planner_files: dict[str, dict] = {}

    def _inverse(self):
        """A fresh inverse model from the ``planner_model`` resource (parsed once per instance), or None."""
        name = self.value("planner_model")
        if not name:
            return None
        if name not in self._planner_files:
            path = os.path.join(self.resources, name)
            try:
                with open(path, encoding="utf-8") as f:
                    data = json.load(f)
                load_model(data)  # checks it
            except (OSError, ValueError) as exc:
                raise ModelError(f"parameter planner_model = {name!r}: {exc}") from None
            self._planner_files[name] = data
        return load_model(self._planner_files[name])

    def build(self) -> GrindingControllerModel:
        inverse = self._inverse()
        return GrindingControllerModel(self.params_of(TrackerParams), self.params_of(PlannerParams), inverse)

    def initial_outputs(self) -> None:
        """Outputs before the first step: the plan for the current inputs and the holding voltage."""
        m, r = self.model, self.r
        saved = m.planner.get_state()
        m.planner.step(r[_FORCE_REF], r[_ANGLE], r[_FORCE], m.period)
        r[_PRESSURE_REF], r[_CYLINDER_FORCE_REF] = m.pressure_ref, m.cylinder_force_ref
        m.planner.set_state(saved)
        p = m.tracker.params
        r[_VOLTAGE] = min(max(m.tracker.holding_voltage(r[_PRESSURE]), p.u_min), p.u_max)

    def apply_params(self) -> None:
        tracker, planner = self.params_of(TrackerParams), self.params_of(PlannerParams)  # both or neither
        self.model.tracker.params, self.model.planner.params = tracker, planner

    def safe_outputs(self) -> None:
        """Voltage at the declared minimum of ``voltage`` (0 V): the valve vents, the tool backs off."""
        self.r[_VOLTAGE] = self.spec.variable("voltage").min

    def do_step(self) -> int:
        t, h = self.call
        m, r = self.model, self.r
        why = self.refuse_step(h)
        period = m.period
        n = 0 if why is not None else round(h / period)
        if why is None and (n < 1 or abs(h - n * period) > STEP_TOLERANCE * h):
            why = f"communication step {h!r} s is not a positive multiple of the controller period T = {period!r} s"
        if why is None and n > MAX_SAMPLES_PER_STEP:
            why = f"communication step {h!r} s is more than 1e15 controller periods"
        angle = r[_ANGLE]
        if why is None and not -math.pi <= angle <= math.pi:
            why = f"input angle = {angle!r} rad is outside [-pi, pi] (degrees given for radians?)"
        if why is not None:
            self.log(ERROR, f"doStep at t = {t!r} refused: {why}; voltage held at {r[_VOLTAGE]!r} V")
            return ERROR
        force_ref, pressure = self._plausible(t, r[_FORCE_REF], r[_PRESSURE])
        force = r[_FORCE]
        step = m.step
        for _ in range(n):
            voltage = step(force_ref, pressure, angle, force)
        r[_VOLTAGE] = voltage
        r[_PRESSURE_REF] = m.planner.pressure_ref
        r[_CYLINDER_FORCE_REF] = m.planner.cylinder_force_ref
        return OK

    def _plausible(self, t: float, force_ref: float, pressure: float) -> tuple[float, float]:
        """force_ref and pressure, clamped to their plausible ranges (with a warning per episode)."""
        if force_ref < 0.0:
            self.warn_once("force_ref", f"t = {t!r}: input force_ref = {force_ref!r} N is negative (a contact "
                                        "force cannot pull); using 0 N")
            force_ref = 0.0
        elif self._warned:
            self.clear_warning("force_ref")
        lo, hi = self.model.planner.params.p_min, self.model.planner.params.p_max
        if not lo <= pressure <= hi:
            self.warn_once("pressure", f"t = {t!r}: input pressure = {pressure!r} bar is outside the valve range "
                                       f"[{lo!r}, {hi!r}] bar; clamped")
            pressure = min(max(pressure, lo), hi)
        elif self._warned:
            self.clear_warning("pressure")
        return force_ref, pressure
