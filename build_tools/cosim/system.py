"""The closed loop as one system description: components, connections and experiment inputs.

The fmpy master connects the FMUs from this description; the SSP's
``SystemStructure.ssd`` is written from it. There is no second list.
"""
from __future__ import annotations

from dataclasses import dataclass

CONTROLLER = "controller"
PLANT = "plant"

#: component name -> FMU model name
COMPONENTS = {CONTROLLER: "GrindingController", PLANT: "PneumaticPlant"}


@dataclass(frozen=True)
class Connection:
    """``source.variable -> target.variable``."""

    source: str
    source_variable: str
    target: str
    target_variable: str


#: FMU-to-FMU connections (docs/other-tools.md)
CONNECTIONS = (
    Connection(CONTROLLER, "voltage", PLANT, "voltage"),
    Connection(PLANT, "pressure", CONTROLLER, "pressure"),
    Connection(PLANT, "force", CONTROLLER, "force"),
)

#: experiment input -> the component inputs it feeds
EXPERIMENT_INPUTS = {
    "force_ref": ((CONTROLLER, "force_ref"),),
    "angle": ((CONTROLLER, "angle"), (PLANT, "angle")),
    "surface_offset": ((PLANT, "surface_offset"),),
    "disturbance_force": ((PLANT, "disturbance_force"),),
    "valve_disturbance": ((PLANT, "valve_disturbance"),),
}

#: Gauss-Seidel order: the controller steps first, then the plant with the new voltage
STEP_ORDER = (CONTROLLER, PLANT)
