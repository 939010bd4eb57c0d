"""GrindingController FMU: the planner and the pressure tracker behind the spec's ports."""
from __future__ import annotations

import math

from ..registry import MODELS
from ..runtime.slave import ERROR, OK, SpecSlave
from .model import MAX_SAMPLES_PER_STEP, STEP_TOLERANCE, GrindingControllerModel, samples_per_step

_SLOTS = MODELS["controller"].spec.slots()
_FORCE_REF, _PRESSURE, _ANGLE, _FORCE = (_SLOTS[n][1] for n in ("force_ref", "pressure", "angle", "force"))
_VOLTAGE, _PRESSURE_REF, _CYLINDER_FORCE_REF = (_SLOTS[n][1] for n in ("voltage", "pressure_ref", "cylinder_force_ref"))
_PI, _INF = math.pi, math.inf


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

    entry = MODELS["controller"]
    spec = entry.spec

    def build(self) -> GrindingControllerModel:
        return self.entry.model(self.parameters(), self.open_resource)

    def initial_outputs(self) -> None:
        """Outputs before the first step: the plan for the current inputs and the holding voltage."""
        m, r = self.model, self.r
        saved = m.planner.get_state()
        m.planner.step(r[_FORCE_REF], r[_ANGLE], r[_FORCE], r[_PRESSURE], m.period)
        r[_PRESSURE_REF], r[_CYLINDER_FORCE_REF] = m.pressure_ref, m.cylinder_force_ref
        m.planner.set_state(saved)
        p = m.tracker.params
        r[_VOLTAGE] = min(max(m.tracker.holding_voltage(r[_PRESSURE]), p.u_min), p.u_max)

    def apply_params(self) -> None:
        tracker, planner = self.entry.params(self.parameters())  # both or neither
        self.model.tracker.params, self.model.planner.params = tracker, planner
        self.bind()

    def bind(self) -> None:
        m = self.model
        self._period, self._step, self._planner = m.period, m.step, m.planner
        self._lo, self._hi = m.planner.params.p_min, m.planner.params.p_max

    def safe_outputs(self) -> None:
        """Voltage at the declared minimum of ``voltage`` (0 V): the valve vents, the tool backs off."""
        self.r[_VOLTAGE] = self.spec.variable("voltage").min

    def do_step(self) -> int:
        r = self.r
        force_ref, pressure, angle, force = r[_FORCE_REF], r[_PRESSURE], r[_ANGLE], r[_FORCE]
        # the usual step, one sample of plausible inputs, at the least cost (a native host's doStep is
        # mostly this); any other step takes the checked path, which gives the same numbers for it
        if (self.call[1] == self._period and -_PI <= angle <= _PI and 0.0 <= force_ref < _INF
                and self._lo <= pressure <= self._hi and force - force == 0.0 and not self._warned):
            r[_VOLTAGE] = self._step(force_ref, pressure, angle, force)
            planner = self._planner
            r[_PRESSURE_REF] = planner.pressure_ref
            r[_CYLINDER_FORCE_REF] = planner.cylinder_force_ref
            if planner.adaptation.fault:  # the warning, then the checked path until reset
                self.warn_once("adaptation", f"t = {self.call[0]!r}: {planner.adaptation.warning}")
            return OK
        return self._checked_step(force_ref, pressure, angle, force)

    def _checked_step(self, force_ref: float, pressure: float, angle: float, force: float) -> int:
        """:meth:`do_step` for any step: ``n`` samples, refusals, clamps and their warnings."""
        t, h = self.call
        r = self.r
        n = 1 if h == self._period else samples_per_step(h, self._period)
        if n == 0 or not (force_ref - force_ref == 0.0 and pressure - pressure == 0.0 and angle - angle == 0.0
                          and force - force == 0.0 and -math.pi <= angle <= math.pi):
            self.log(ERROR, f"doStep at t = {t!r} refused: {self._why_refused(h, angle)}; "
                            f"voltage held at {r[_VOLTAGE]!r} V")
            return ERROR
        if force_ref < 0.0 or not self._lo <= pressure <= self._hi or self._warned:
            force_ref, pressure = self._plausible(t, force_ref, pressure)
        step = self._step
        voltage = step(force_ref, pressure, angle, force)
        for _ in range(n - 1):
            voltage = step(force_ref, pressure, angle, force)
        r[_VOLTAGE] = voltage
        planner = self._planner
        r[_PRESSURE_REF] = planner.pressure_ref
        r[_CYLINDER_FORCE_REF] = planner.cylinder_force_ref
        if planner.adaptation.fault:  # once until reset
            self.warn_once("adaptation", f"t = {t!r}: {planner.adaptation.warning}")
        return OK

    def _why_refused(self, h: float, angle: float) -> str:
        """The first reason, in the C twin's order, why a step is refused."""
        why = self.refuse_step(h)
        if why is not None:
            return why
        period = self._period
        n = round(h / period)
        if n < 1 or abs(h - n * period) > STEP_TOLERANCE * h:
            return f"communication step {h!r} s is not a positive multiple of the controller period T = {period!r} s"
        if n > MAX_SAMPLES_PER_STEP:
            return f"communication step {h!r} s is more than 1e15 controller periods"
        return f"input angle = {angle!r} rad is outside [-pi, pi] (degrees given for radians?)"

    def _plausible(self, t: float, force_ref: float, pressure: float) -> tuple[float, float]:
        """force_ref and pressure, clamped to their plausible ranges (with a warning per episode)."""
        if force_ref < 0.0:
            self.warn_once("force_ref", f"t = {t!r}: input force_ref = {force_ref!r} N is negative (a contact "
                                        "force cannot pull); using 0 N")
            force_ref = 0.0
        else:
            self.clear_warning("force_ref")
        lo, hi = self._lo, self._hi
        if not lo <= pressure <= hi:
            self.warn_once("pressure", f"t = {t!r}: input pressure = {pressure!r} bar is outside the valve range "
                                       f"[{lo!r}, {hi!r}] bar; clamped")
            pressure = min(max(pressure, lo), hi)
        else:
            self.clear_warning("pressure")
        return force_ref, pressure
