"""The closed loop as one system description, derived from the registry: components, connections, experiment inputs.

Each model's registry entry (:data:`fmu_src.registry.MODELS`) names its component and
wires its inputs; an input that no entry wires is an experiment input, fed by name. The
fmpy master connects the FMUs from this description and the SSP's
``SystemStructure.ssd`` is written from it. There is no second list.
"""
from __future__ import annotations

from dataclasses import dataclass

from grindfmu.fmu_src.registry import MODELS

#: component name -> FMU model name
COMPONENTS = {component: entry.name for component, entry in MODELS.items()}
#: the component names, as the experiments and the CLI qualify parameters with them
CONTROLLER, PLANT = COMPONENTS


@dataclass(frozen=True)
class Connection:
    """``source.variable -> target.variable``."""

    source: str
    source_variable: str
    target: str
    target_variable: str


#: FMU-to-FMU connections, in the components' order
CONNECTIONS = tuple(Connection(source, output, target, name) for target, entry in MODELS.items()
                    for name, (source, output) in entry.wiring.items())


def _experiment_inputs() -> dict[str, tuple[tuple[str, str], ...]]:
    out: dict[str, list[tuple[str, str]]] = {}
    for component, entry in MODELS.items():
        for name in entry.spec.names("input"):
            if name not in entry.wiring:
                out.setdefault(name, []).append((component, name))
    return {name: tuple(targets) for name, targets in out.items()}


#: experiment input -> the component inputs it feeds
EXPERIMENT_INPUTS = _experiment_inputs()

#: Gauss-Seidel order: the registry's, the controller stepping first, then the plant with the new voltage
STEP_ORDER = tuple(MODELS)
