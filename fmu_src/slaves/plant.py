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
        self.pressure, self.position = m.p, m.x

    def safe_outputs(self) -> None:
        """The plant has no safe state of its own; its outputs keep their last values."""

    def advance(self, current_time: float, step_size: float) -> bool:
        if not step_size > 0.0:
            self.report(f"doStep at t = {current_time}: communication step {step_size} s must be positive",
                        Fmi2Status.error)
            return False
        self.model.step(step_size, self.voltage, self.angle, self.surface_offset,
                        self.disturbance_force, self.valve_disturbance)
        self._outputs()
        return True
