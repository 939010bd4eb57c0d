"""The plant FMU's interface spec: the valve's and the cylinder's ports, then its parameters."""
from __future__ import annotations

from ..interface import input_variable, model_spec, output_variable, parameters_of
from .model import PlantParams

PLANT = model_spec(
    "PneumaticPlant",
    "Proportional pressure valve, line, cylinder with LuGre seal friction "
                "and load end on a workpiece or a load cell",
    (
        input_variable("voltage", "V", 0.0, "valve command voltage (saturated to u_min..u_max)"),
        input_variable("angle", "rad", 0.0, "angle between the tool axis and gravity (0 = tool points down)"),
        input_variable("surface_offset", "m", 0.0, "workpiece surface position (burrs are bumps toward the tool)"),
        input_variable("disturbance_force", "N", 0.0, "external force on the load end, positive toward the work"),
        input_variable("valve_disturbance", "bar/s2", 0.0, "valve disturbance d_m of the valve equation"),
        output_variable("pressure", "bar", 0.0, "valve pressure, as the valve measures it", ("angle",)),
        output_variable("force", "N", 0.0, "contact force (>= 0 on a workpiece, signed on a load cell)",
                ("angle", "surface_offset")),
        output_variable("position", "m", 0.0, "position of the moving end", ("surface_offset",)),
        output_variable("cylinder_force", "N", 0.0, "cylinder rod force A p_c - F_0 - f_seal", ("angle",)),
    ) + parameters_of(PlantParams),
)
