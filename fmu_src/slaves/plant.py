"""PneumaticPlant FMU: valve, line, cylinder and load end behind the spec's ports."""
from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from ..interface import PLANT
from ..plant import PlantParams, PneumaticPlantModel
from .base import SpecSlave


class PneumaticPlant(SpecSlave):
    """Plant FMU: reads voltage and the experiment inputs; writes pressure, force, position.

    It starts in equilibrium at the inputs it has at the end of initialization and
    accepts any positive communication step (RK4 substeps of at most ``internal_step``).
    A step size <= 0 or a non-finite input is refused (fmi2Discard, an error message
    naming it, the outputs and the state unchanged). Any finite angle is physical
    (only its cosine enters), and a voltage outside ``[u_min, u_max]`` saturates as the valve does.
    """

    spec = PLANT

    def start(self) -> None:
        self.model = PneumaticPlantModel(self.params_of(PlantParams))
        self.model.reset(self.angle, self.surface_offset)
        self._outputs()

    def apply_params(self) -> None:
        self.model.params = self.params_of(PlantParams)

    def _outputs(self) -> None:
        m = self.model
        self.force, self.cylinder_force = m.output_forces()
        self.pressure, self.position = m.pressure, m.x

    def safe_outputs(self) -> None:
        """The plant has no safe state of its own; its outputs keep their last values."""

    def advance(self, current_time: float, step_size: float) -> bool:
        why = self.refuse_step(current_time, step_size)
        if why is not None:
            self.report(f"doStep at t = {current_time} refused: {why}", Fmi2Status.error)
            return False
        try:
            self.model.step(step_size, self.voltage, self.angle, self.surface_offset,
                            self.disturbance_force, self.valve_disturbance)
        except FloatingPointError as exc:
            self.report(f"doStep at t = {current_time} refused: {exc}; the outputs hold their last values")
            return False
        self._outputs()
        return True
