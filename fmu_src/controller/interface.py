"""The controller FMU's interface spec: its ports, then the parameters of its tracker and planner."""
from __future__ import annotations

from ..interface import Variable, input_variable, model_spec, output_variable, parameters_of
from .planner import PlannerParams
from .planner_files import SHIPPED
from .trackers import TrackerParams

#: the four contract ports (docs/parameters.md)
CONTROLLER_INPUTS = (
    input_variable("force_ref", "N", 0.0, "desired contact force"),
    input_variable("pressure", "bar", 0.0, "measured valve pressure"),
    input_variable("angle", "rad", 0.0, "angle between the tool axis and gravity (0 = tool points down)"),
    input_variable("force", "N", 0.0, "measured contact force (the start and the force trim)"),
)

CONTROLLER = model_spec(
    "GrindingController",
    "Grinding force controller: reference shaper, force balance and inverse hysteresis planner with a force trim, "
    "and a proxy-based sliding mode pressure tracker",
    CONTROLLER_INPUTS + (
        output_variable("voltage", "V", 0.0, "valve command voltage", ("pressure",), discrete=True,
                min=TrackerParams.u_min, max=TrackerParams.u_max),
        output_variable("pressure_ref", "bar", 0.0, "planned (desired) pressure", ("force_ref", "angle"),
                discrete=True),
        output_variable("cylinder_force_ref", "N", 0.0, "planned cylinder force", ("force_ref", "angle"),
                discrete=True),
        Variable("planner_model", "String", "parameter", "fixed", SHIPPED.name, None,
                 f"inverse hysteresis model: a JSON file in the FMU resources ({SHIPPED.name}: the shipped "
                 "dRNN-PI), empty = static line", initial="exact"),
    ) + parameters_of(TrackerParams) + parameters_of(PlannerParams),
)
