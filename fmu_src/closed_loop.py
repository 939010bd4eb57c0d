"""Plain-Python closed loop: controller and plant stepped together, with no FMU in between.

It runs the same Gauss-Seidel sequence as the FMU master (controller, then
plant) at a fixed step, so it is both a reference for the co-simulation and the
baseline of the FMI-overhead benchmark.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

from .controller.model import GrindingControllerModel
from .plant.model import PneumaticPlantModel
from .registry import EXPERIMENT_INPUTS, LOOP_OUTPUTS

#: experiment inputs a signal function may return (missing ones are 0), from the registry's wiring
INPUTS = EXPERIMENT_INPUTS
#: recorded series, besides the inputs: every output of both models
OUTPUTS = LOOP_OUTPUTS
# the loop below feeds the models and records their outputs by position: it must be the registry's order
if INPUTS != ("force_ref", "angle", "surface_offset", "disturbance_force", "valve_disturbance") or OUTPUTS != (
        "voltage", "pressure_ref", "cylinder_force_ref", "pressure", "force", "position", "cylinder_force"):
    raise ImportError(f"the plain-Python loop is written for inputs and outputs other than {INPUTS}, {OUTPUTS}")


def run_closed_loop(signals: Callable[[float], Mapping[str, float]], stop_time: float, *,
                    step: float = 1e-3, controller: GrindingControllerModel | None = None,
                    plant: PneumaticPlantModel | None = None) -> dict[str, list[float]]:
    """Simulate planner + tracker + plant from t = 0 to ``stop_time``.

    At each step k the controller reads the plant's outputs at t_k and the
    experiment inputs at t_k and runs its n = step / T samples on them (as the
    controller FMU does in one ``doStep``), then the plant integrates from t_k to
    t_k + step with the last voltage held. The plant starts in equilibrium at the
    inputs of t = 0.

    Parameters
    ----------
    signals : callable
        ``signals(t)`` returns a mapping with any of :data:`INPUTS` [N, rad, m, N, bar/s^2].
    stop_time : float
        End of the simulation [s].
    step : float
        Fixed communication step [s], a multiple of the controller's period ``T``.
    controller, plant : optional
        Models to run; defaults if omitted. They are reset here.

    Returns
    -------
    dict of list of float
        ``time`` and every name of :data:`INPUTS` and :data:`OUTPUTS`, one value per step.
    """
    controller = controller if controller is not None else GrindingControllerModel()
    plant = plant if plant is not None else PneumaticPlantModel()
    n = int(round(stop_time / step)) + 1
    samples = max(1, round(step / controller.period))
    first = signals(0.0)
    plant.reset(first.get("angle", 0.0), first.get("surface_offset", 0.0))
    controller.reset()
    out: dict[str, list[float]] = {name: [] for name in ("time",) + INPUTS + OUTPUTS}
    for k in range(n):
        t = k * step
        s = signals(t)
        u = [s.get(name, 0.0) for name in INPUTS]
        force, cylinder_force = plant.output_forces()
        for _ in range(samples):
            voltage = controller.step(u[0], plant.pressure, u[1], force)
        row = (t, *u, voltage, controller.pressure_ref, controller.cylinder_force_ref,
               plant.pressure, force, plant.position, cylinder_force)
        for series, value in zip(out.values(), row):
            series.append(value)
        if k < n - 1:
            plant.step(step, voltage, u[1], u[2], u[3], u[4])
    return out
