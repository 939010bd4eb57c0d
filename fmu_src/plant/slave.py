"""PneumaticPlant FMU: valve, line, cylinder and load end behind the spec's ports."""
from __future__ import annotations

from ..registry import MODELS
from ..runtime.slave import ERROR, OK, SpecSlave
from .model import PneumaticPlantModel

_SPEC = MODELS["plant"].spec
_SLOTS = _SPEC.slots()
#: the inputs do_step reads, in the order of PneumaticPlantModel.step: the spec's, every one
_INPUTS = ("voltage", "angle", "surface_offset", "disturbance_force", "valve_disturbance")
if set(_INPUTS) != set(_SPEC.names("input")):
    raise ImportError(f"PneumaticPlant's slave reads {_INPUTS}, its spec declares {_SPEC.names('input')}")
_VOLTAGE, _ANGLE, _SURFACE_OFFSET, _DISTURBANCE_FORCE, _VALVE_DISTURBANCE = (_SLOTS[n][1] for n in _INPUTS)
_PRESSURE, _FORCE, _POSITION, _CYLINDER_FORCE = (_SLOTS[n][1] for n in ("pressure", "force", "position",
                                                                        "cylinder_force"))
_INF = float("inf")


class PneumaticPlant(SpecSlave):
    """Plant FMU: reads voltage and the experiment inputs; writes pressure, force, position.

    It starts in equilibrium at the inputs it has at the end of initialization and
    accepts any positive communication step (RK4 substeps of at most ``internal_step``).
    A step size <= 0 or a non-finite input is refused (fmi2Error, an error message
    naming it, the outputs and the state unchanged). Any finite angle is physical
    (only its cosine enters), and a voltage outside ``[u_min, u_max]`` saturates as the valve does.
    """

    entry = MODELS["plant"]
    spec = entry.spec

    def build(self) -> PneumaticPlantModel:
        return self.entry.model(self.parameters())

    def initial_outputs(self) -> None:
        self.model.reset(self.value("angle"), self.value("surface_offset"))
        self._outputs()

    def apply_params(self) -> None:
        (self.model.params,) = self.entry.params(self.parameters())

    def _outputs(self) -> None:
        m, r = self.model, self.r
        r[_FORCE], r[_CYLINDER_FORCE] = m.output_forces()
        r[_PRESSURE], r[_POSITION] = m.pressure, m.x

    def do_step(self) -> int:
        r = self.r
        h = self.call[1]
        voltage, angle, offset, disturbance, valve = (r[_VOLTAGE], r[_ANGLE], r[_SURFACE_OFFSET],
                                                      r[_DISTURBANCE_FORCE], r[_VALVE_DISTURBANCE])
        # every input finite (a NaN or an infinity makes the sum NaN) and a good step: no further check
        if not (0.0 < h < _INF and (voltage - voltage) + (angle - angle) + (offset - offset)
                + (disturbance - disturbance) + (valve - valve) == 0.0):
            why = self.refuse_step(h)
            if why is not None:
                self.log(ERROR, f"doStep at t = {self.call[0]!r} refused: {why}")
                return ERROR
        try:
            self.model.step(h, voltage, angle, offset, disturbance, valve)
        except FloatingPointError as exc:
            self.log(ERROR, f"doStep at t = {self.call[0]!r} refused: {exc}; the outputs hold their last values")
            return ERROR
        self._outputs()
        return OK
