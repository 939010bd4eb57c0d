"""The models of grindfmu, one entry each: every fact about a model that the tools need.

An entry names the model's interface spec, its component name in the closed loop and
how its inputs are wired, its Python slave (the adapter the embedded-Python runtime
instantiates), its parameter dataclasses with the one path from FMI names to checked
parameters (:meth:`ModelEntry.params`), how the model is made from them
(:meth:`ModelEntry.model`), the resources every FMU of it ships, its hand-written C
twin with the constants and generated headers that twin needs. The exporters, the
masters, the C headers' generator, the docs and the tests iterate the entries; none
of them names a model. A new model is one folder under ``fmu_src/`` and one entry
below (CONTRIBUTING.md, "Add a model").
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .controller import adaptation, planner_files
from .controller.interface import CONTROLLER
from .controller.model import STEP_TOLERANCE, GrindingControllerModel
from .controller.planner import PlannerParams
from .controller.trackers import TrackerParams
from .interface import ModelSpec
from .parameters import ParameterError, check_bounds, fmi_name
from .plant.interface import PLANT
from .plant.model import PlantParams, PneumaticPlantModel

HERE = Path(__file__).resolve().parent

#: ``open_resource(name) -> bytes``: a resource file of an FMU by its name
ResourceOpener = Callable[[str], bytes]


@dataclass(frozen=True)
class ModelEntry:
    """Every part of one model.

    Attributes
    ----------
    spec : ModelSpec
        The interface spec (the FMU's ports and parameters).
    component : str
        The model's name as a component of the closed loop (``controller``, ``plant``);
        ``--set`` and sweep files qualify parameter names with it.
    wiring : mapping
        Input -> (component, output) it is connected to in the closed loop. The other
        inputs come from the experiment, by their own names.
    slave : tuple of str
        The Python slave: its module inside ``fmu_src`` and its class.
    parameter_groups : tuple of type
        The parameter dataclasses, in the order the slave and the C twin check them.
    make : callable
        ``make(groups, values, open_resource)``: the plain-Python model from the checked
        parameter groups, every parameter value by FMI name, and a reader of resources.
    c_sources : tuple of str
        The C twin's hand-written model files, relative to ``fmu_src`` (the ``.c`` first).
    c_constants : mapping
        Constants of the Python model that the C twin needs, name -> float (in ``config.h``).
    resources : tuple of str
        Files every FMU of the model ships in its resources, relative to ``fmu_src``.
    c_twin_sources : callable or None
        ``c_twin_sources(resources, start_values) -> (files, note)``: the generated sources
        the C twin needs for the FMU's resources (``sources/`` name -> bytes) and a paragraph
        on them for its README.
    """

    spec: ModelSpec
    component: str
    wiring: Mapping[str, tuple[str, str]]
    slave: tuple[str, str]
    parameter_groups: tuple[type, ...]
    make: Callable[[tuple, Mapping[str, Any], ResourceOpener], Any]
    c_sources: tuple[str, str]
    c_constants: Mapping[str, float] = field(default_factory=dict)
    resources: tuple[str, ...] = ()
    c_twin_sources: Callable[[Mapping[str, bytes], Mapping[str, Any]], tuple[dict[str, bytes], str]] | None = None

    @property
    def name(self) -> str:
        """The model name (the FMU's ``modelName`` and file name)."""
        return self.spec.model_name

    def parameter_names(self) -> tuple[str, ...]:
        """The FMI names of the model's parameters, in spec order."""
        return self.spec.names("parameter")

    def start_values(self) -> dict[str, Any]:
        """Every parameter's start value by FMI name: the configuration the FMU is handed over with."""
        return {v.name: v.start for v in self.spec.variables if v.causality == "parameter"}

    def convert(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """``values`` (parameters by FMI name) in their variables' types, unknown names refused.

        Raises
        ------
        ParameterError
            Naming every unknown parameter, or the first value of a wrong type.
        """
        known = set(self.parameter_names())
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(f"{self.name} has no parameter {', '.join(unknown)}")
        return {name: self.spec.variable(name).convert(value) for name, value in values.items()}

    def params(self, values: Mapping[str, Any] | None = None) -> tuple:
        """The checked parameter dataclasses: the start values with ``values`` (by FMI name) over them.

        This is the one path from FMI names to parameters: the slaves, the plain-Python
        engine, ``--set``, sweep files and plant variants all take it.

        Returns
        -------
        tuple
            One instance of each of :attr:`parameter_groups`, in their order.

        Raises
        ------
        ParameterError
            Naming every parameter that is unknown, of the wrong type, out of its bounds
            or inconsistent with another (``u_min < u_max``, ...).
        """
        merged = {**self.start_values(), **self.convert(values or {})}
        groups = tuple(cls(**{f.name: merged[fmi_name(f.name)] for f in dataclasses.fields(cls)})
                       for cls in self.parameter_groups)
        problems = [p for g in groups for p in check_bounds(g) + g.problems()]
        if problems:
            raise ParameterError("; ".join(problems))
        return groups

    def model(self, values: Mapping[str, Any] | None = None, open_resource: ResourceOpener | None = None):
        """The plain-Python model with ``values`` (by FMI name) over the start values, checked.

        ``open_resource`` reads a resource by name; by default :meth:`open_resource`.
        """
        values = {**self.start_values(), **self.convert(values or {})}
        return self.make(self.params(values), values, open_resource or self.open_resource)

    def shipped_resources(self) -> dict[str, bytes]:
        """The resources every FMU of the model ships: file name -> bytes."""
        return {Path(r).name: (HERE / r).read_bytes() for r in self.resources}

    def open_resource(self, name: str) -> bytes:
        """A resource by name, as an FMU's runtime finds it: a shipped one, or a file by its absolute path.

        Raises
        ------
        ParameterError
            If there is no such resource.
        """
        if os.path.isabs(name):
            try:
                return Path(name).read_bytes()
            except OSError as exc:
                raise ParameterError(f"resource {name!r}: {exc.strerror or exc}") from None
        for r in self.resources:
            if Path(r).name == name:
                return (HERE / r).read_bytes()
        raise ParameterError(f"resource {name!r}: {self.name} ships no such file "
                             f"({', '.join(Path(r).name for r in self.resources) or 'none'})")


def _make_controller(groups: tuple, values: Mapping[str, Any], open_resource: ResourceOpener):
    tracker, planner = groups
    return GrindingControllerModel(tracker, planner, planner_files.planner_model(values, open_resource))


def _make_plant(groups: tuple, values: Mapping[str, Any], open_resource: ResourceOpener):
    return PneumaticPlantModel(groups[0])


#: component name -> entry, in the Gauss-Seidel order of the closed loop (the controller steps first)
MODELS: dict[str, ModelEntry] = {entry.component: entry for entry in (
    ModelEntry(CONTROLLER, "controller", {"pressure": ("plant", "pressure"), "force": ("plant", "force")},
               ("controller.slave", "GrindingController"), (TrackerParams, PlannerParams), _make_controller,
               ("controller/controller_model.c", "controller/controller_model.h"),
               c_constants={"STEP_TOLERANCE": STEP_TOLERANCE, "ADAPT_FORCE_SCALE": adaptation.FORCE_SCALE,
                            "ADAPT_FORCE_JUMP": adaptation.FORCE_JUMP,
                            "ADAPT_STUCK_PRESSURE": adaptation.STUCK_PRESSURE,
                            "ADAPT_SNAPSHOT_SAMPLES": adaptation.SNAPSHOT_SAMPLES,
                            "ADAPT_MAX_DELAY": adaptation.MAX_DELAY},
               resources=("controller/drnn_pi.json",), c_twin_sources=planner_files.c_twin_sources),
    ModelEntry(PLANT, "plant", {"voltage": ("controller", "voltage")},
               ("plant.slave", "PneumaticPlant"), (PlantParams,), _make_plant,
               ("plant/plant_model.c", "plant/plant_model.h")),
)}

#: the closed loop's experiment inputs: every input that no entry wires, in the components' order
EXPERIMENT_INPUTS: tuple[str, ...] = tuple(dict.fromkeys(
    name for entry in MODELS.values() for name in entry.spec.names("input") if name not in entry.wiring))
#: every output of the closed loop's components, in the components' order
LOOP_OUTPUTS: tuple[str, ...] = tuple(name for entry in MODELS.values() for name in entry.spec.names("output"))

#: model name -> interface spec (what an FMU's modelName names)
SPECS: dict[str, ModelSpec] = {entry.name: entry.spec for entry in MODELS.values()}


def entry_of(model_name: str) -> ModelEntry:
    """The entry of a model by its model name (ValueError naming the known ones otherwise)."""
    for entry in MODELS.values():
        if entry.name == model_name:
            return entry
    raise ValueError(f"unknown model {model_name!r}; the models are {', '.join(SPECS)}")

