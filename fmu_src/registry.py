"""The models of grindfmu, one entry each: where every part of a model lives.

An entry names the model's interface spec, its Python slave (the adapter the
embedded-Python runtime instantiates), its parameter dataclasses in the order the
slave checks them, and its hand-written C twin. The exporters, the C headers'
generator, the docs and the tests all start from here, so a new model is one
folder under ``fmu_src/`` and one entry below.
"""
from __future__ import annotations

from dataclasses import dataclass

from .controller.interface import CONTROLLER
from .controller.planner import PlannerParams
from .controller.trackers import TrackerParams
from .interface import ModelSpec
from .plant.interface import PLANT
from .plant.model import PlantParams


@dataclass(frozen=True)
class ModelEntry:
    """Every part of one model.

    Attributes
    ----------
    spec : ModelSpec
        The interface spec (the FMU's ports and parameters).
    slave : tuple of str
        The Python slave: its module inside ``fmu_src`` and its class.
    parameter_groups : tuple of type
        The parameter dataclasses, in the order the slave checks them.
    c_sources : tuple of str
        The C twin's hand-written model files, relative to ``fmu_src`` (the ``.c`` first).
    """

    spec: ModelSpec
    slave: tuple[str, str]
    parameter_groups: tuple[type, ...]
    c_sources: tuple[str, str]

    @property
    def name(self) -> str:
        return self.spec.model_name


MODELS: dict[str, ModelEntry] = {entry.name: entry for entry in (
    ModelEntry(CONTROLLER, ("controller.slave", "GrindingController"), (TrackerParams, PlannerParams),
               ("controller/controller_model.c", "controller/controller_model.h")),
    ModelEntry(PLANT, ("plant.slave", "PneumaticPlant"), (PlantParams,),
               ("plant/plant_model.c", "plant/plant_model.h")),
)}

#: model name -> interface spec
SPECS: dict[str, ModelSpec] = {name: entry.spec for name, entry in MODELS.items()}
