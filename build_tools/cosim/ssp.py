"""The closed loop as an SSP 1.0 package, written from build_tools.cosim.system, and run by fmpy.ssp or libcosim.

Package layout::

    SystemStructure.ssd             components, connectors, connections, units, default experiment
    resources/GrindingController.fmu
    resources/PneumaticPlant.fmu
    resources/controller.ssv        the experiment inputs of each component, as start values
    resources/plant.ssv

What the two importers accept, and so what the SSD contains:

- **Connectors.** Each component has a connector for every output of its FMU and for
  every input that a connection feeds, with its type (``ssc:Real``) and unit from the
  FMU's model description. The experiment inputs (``force_ref``, ``angle``, ...) have no
  connector. The standard only requires connectors that connections use. An SSP cannot
  carry their time signals anyway, and the importers cannot take them. fmpy's
  ``simulate_ssp`` wires an input connector without a connection to an unrelated
  connector (or fails with ``UnboundLocalError``), and it sets every input connector on
  every step. libcosim rejects connections to the system's own connectors.
- **Experiment inputs.** They are bound as start values through one SSV parameter set per
  component: the case's inputs just after t = 0, which must stay constant for the run. For
  the step case, ``force_ref = 40 N`` from t = 0 (case 1 has 0 N at t = 0 itself). libcosim
  applies these bindings when it loads the package. fmpy's ``simulate_ssp`` ignores them,
  so :func:`simulate_ssp_fmpy` reads them with :func:`read_parameter_set` and passes them on.
- **Step size.** The SSP 1.0 ``DefaultExperiment`` has start and stop time only. The
  communication step goes into libcosim's ``com.opensimulationplatform`` annotation
  (``osp:FixedStepAlgorithm baseStepSize``).

Both importers step the components in parallel (Jacobi). The plant therefore sees each
voltage one step later than with :func:`build_tools.cosim.master.cosimulate`. fmpy.ssp also
starts every connection at 0 instead of at the initial outputs. Transients differ, and the
steady state agrees.
"""
from __future__ import annotations

import math
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.model_description import ModelDescription
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
from lxml import etree

from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS, CONTROLLER, EXPERIMENT_INPUTS
from grindfmu.build_tools.errors import BuildError, SimulationError
from grindfmu.build_tools.files import write_zip

Signals = Callable[[float], Mapping[str, float]]

#: XML namespaces of SSP 1.0, plus the OSP annotation that libcosim reads
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SSD_NAME = "SystemStructure.ssd"
SYSTEM_NAME = "GrindingLoop"
OSP_ANNOTATION = "com.opensimulationplatform"
NS_PER_S = 1_000_000_000
_BASE_UNIT_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _num(x: float) -> str:
    """A float as the shortest text that reads back as the same double."""
    return repr(float(x))


def fmu_source(component: str) -> str:
    """The ``source`` of a component inside the package, e.g. ``resources/GrindingController.fmu``."""
    return f"resources/{COMPONENTS[component]}.fmu"


def parameter_source(component: str) -> str:
    """The SSV file holding a component's start values, e.g. ``resources/controller.ssv``."""
    return f"resources/{component}.ssv"


def _unit_of(variable) -> str | None:
    if variable.unit:
        return variable.unit
    return variable.declaredType.unit if variable.declaredType is not None else None


def connector_variables(component: str, description: ModelDescription) -> list:
    """The variables of ``component`` that get a connector: every output and every connected input.

    They come in model-description order.
    """
    fed = {c.target_variable for c in CONNECTIONS if c.target == component}
    return [v for v in description.modelVariables
            if v.causality == "output" or (v.causality == "input" and v.name in fed)]


def experiment_start_values(name: str, signals: Signals, step: float, stop_time: float) -> dict[str, dict[str, float]]:
    """An experiment's inputs as start values: component -> {variable: value}.

    The values are those at the first communication point after 0. An experiment whose
    inputs change later cannot be expressed by an SSP, and raises BuildError naming it.
    """
    def inputs(t: float) -> dict[str, float]:
        at = signals(t)
        return {key: float(at.get(key, 0.0)) for key in EXPERIMENT_INPUTS}  # as the master reads them

    first = inputs(step)
    n = int(round(stop_time / step))
    for k in range(2, n + 1):
        now = inputs(k * step)
        changed = [name for name in EXPERIMENT_INPUTS if now[name] != first[name]]
        if changed:
            raise BuildError(f"experiment {name!r}: {', '.join(changed)} changes at t = {k * step:g} s; "
                             "an SSP carries only constant experiment inputs")
    values: dict[str, dict[str, float]] = {}
    for signal, targets in EXPERIMENT_INPUTS.items():
        for component, variable in targets:
            values.setdefault(component, {})[variable] = first[signal]
    return values


def ssv_xml(name: str, values: Mapping[str, float], units: Mapping[str, str | None]) -> bytes:
    """An SSV parameter set of Real values, with their units."""
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]}, version="1.0", name=name)
    parameters = etree.SubElement(root, _q("ssv", "Parameters"))
    for variable, value in values.items():
        p = etree.SubElement(parameters, _q("ssv", "Parameter"), name=variable)
        real = etree.SubElement(p, _q("ssv", "Real"), value=_num(value))
        if units.get(variable):
            real.set("unit", units[variable])
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units_element(parent, used: set[str], descriptions: Mapping[str, ModelDescription]) -> None:
    definitions = {}
    for description in descriptions.values():
        for unit in description.unitDefinitions:
            if unit.name not in used:
                continue
            base = unit.baseUnit
            attrs = {f: getattr(base, f) for f in _BASE_UNIT_FIELDS} if base is not None else {}
            if unit.name in definitions and definitions[unit.name] != attrs:
                raise BuildError(f"unit {unit.name!r} is defined differently by the FMUs")
            definitions[unit.name] = attrs
    missing = sorted(used - set(definitions))
    if missing:
        raise BuildError(f"the FMUs use units they do not define: {', '.join(missing)}")
    units = etree.SubElement(parent, _q("ssd", "Units"))
    for name in sorted(definitions):
        unit = etree.SubElement(units, _q("ssc", "Unit"), name=name)
        defaults = {"factor": 1.0, "offset": 0.0}
        base = {f: (str(v) if f not in defaults else _num(v)) for f, v in definitions[name].items()
                if v != defaults.get(f, 0)}
        etree.SubElement(unit, _q("ssc", "BaseUnit"), base)


def ssd_xml(descriptions: Mapping[str, ModelDescription], *, step: float, stop_time: float,
            bound: Mapping[str, Mapping[str, float]]) -> bytes:
    """``SystemStructure.ssd`` of the closed loop.

    Parameters
    ----------
    descriptions : mapping
        Component name -> its FMU's model description.
    step, stop_time : float
        Communication step and stop time [s] of the default experiment.
    bound : mapping
        Component name -> start values bound from its SSV file (empty: no binding).
    """
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0",
                         name=SYSTEM_NAME, generationTool="grindfmu")
    system = etree.SubElement(root, _q("ssd", "System"), name=SYSTEM_NAME,
                              description="pneumatic grinding force controller and its plant")
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for component, description in descriptions.items():
        element = etree.SubElement(elements, _q("ssd", "Component"), name=component,
                                   type="application/x-fmu-sharedlibrary", source=fmu_source(component),
                                   implementation="CoSimulation")
        connectors = etree.SubElement(element, _q("ssd", "Connectors"))
        for v in connector_variables(component, description):
            if v.type not in ("Real", "Float64"):  # FMI 2.0 and 3.0 spell the same type
                raise BuildError(f"{component}.{v.name} is {v.type}; the loop connects only Real variables")
            connector = etree.SubElement(connectors, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            real = etree.SubElement(connector, _q("ssc", "Real"))
            unit = _unit_of(v)
            if unit:
                real.set("unit", unit)
                used_units.add(unit)
        if bound.get(component):
            bindings = etree.SubElement(element, _q("ssd", "ParameterBindings"))
            etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=parameter_source(component))
    connections = etree.SubElement(system, _q("ssd", "Connections"))
    for c in CONNECTIONS:
        etree.SubElement(connections, _q("ssd", "Connection"),
                         startElement=c.source, startConnector=c.source_variable,
                         endElement=c.target, endConnector=c.target_variable)
    _units_element(root, used_units, descriptions)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime="0.0", stopTime=_num(stop_time))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
    algorithm = etree.SubElement(annotation, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=_num(step))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _read_descriptions(fmus: Mapping[str, str | Path]) -> dict[str, ModelDescription]:
    missing = [c for c in COMPONENTS if c not in fmus]
    if missing:
        raise BuildError(f"no FMU given for {', '.join(missing)} (keys are component names: "
                         f"{', '.join(COMPONENTS)})")
    descriptions = {}
    for component, model_name in COMPONENTS.items():
        path = Path(fmus[component])
        if not path.is_file():
            raise BuildError(f"{component}: FMU {path} does not exist")
        description = read_model_description(str(path))
        if description.modelName != model_name:
            raise BuildError(f"{component}: {path.name} is {description.modelName}, expected {model_name}")
        descriptions[component] = description
    return descriptions


def _check_step(description: ModelDescription, step: float) -> None:
    """The controller accepts only communication steps that are whole multiples of its period T."""
    period = next((float(v.start) for v in description.modelVariables if v.name == "T"), None)
    if period is None:
        return
    n = round(step / period)
    if n < 1 or not math.isclose(step, n * period, rel_tol=1e-9):
        raise BuildError(f"step {step:g} s is not a multiple of the controller period T = {period:g} s, "
                         "which the controller refuses")


def write_ssp(path: str | Path, fmus: Mapping[str, str | Path], *, name: str, signals: Signals,
              step: float = 1e-3, stop_time: float = 2.0) -> Path:
    """Write the closed loop as an SSP 1.0 package (a zip), atomically.

    Parameters
    ----------
    path : path
        The ``.ssp`` file to write. libcosim unpacks only files named ``*.ssp``.
    fmus : mapping
        Component name (``controller``, ``plant``) -> FMU path. They are copied into
        ``resources/``.
    step : float
        Communication step [s] of the default experiment. It must be a multiple of the
        controller period ``T``.
    stop_time : float
        Stop time [s] of the default experiment.
    name : str
        The experiment's name (the parameter sets' name).
    signals : callable
        ``signals(t)``: the experiment's inputs (:data:`build_tools.cosim.system.EXPERIMENT_INPUTS`),
        which become the components' start values. They must be constant after t = 0 (``grindfmu ssp``
        gives the step case's: ``force_ref = 40 N``).

    Returns
    -------
    Path
        The package.

    Raises
    ------
    BuildError
        A missing or wrong FMU, a bad step or stop time, or a case with time-varying inputs.
    """
    path = Path(path)
    if path.suffix != ".ssp":
        raise BuildError(f"{path.name}: an SSP package must end in .ssp")
    if not (step > 0.0 and stop_time > 0.0):
        raise BuildError(f"step {step} and stop time {stop_time} must be positive")
    descriptions = _read_descriptions(fmus)
    _check_step(descriptions[CONTROLLER], step)
    bound = experiment_start_values(name, signals, step, stop_time)
    entries = {SSD_NAME: ssd_xml(descriptions, step=step, stop_time=stop_time, bound=bound)}
    for component, values in bound.items():
        units = {v.name: _unit_of(v) for v in descriptions[component].modelVariables}
        entries[parameter_source(component)] = ssv_xml(name, values, units)
    stored = {fmu_source(component) for component in COMPONENTS}  # an FMU is compressed already
    entries.update({fmu_source(component): Path(fmus[component]).read_bytes() for component in COMPONENTS})
    return write_zip(path, entries, stored=stored)


def read_experiment(ssp_path: str | Path) -> tuple[float | None, float | None]:
    """The default experiment's stop time and communication step [s] (None where absent)."""
    with zipfile.ZipFile(ssp_path) as z:
        root = etree.fromstring(z.read(SSD_NAME))
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is None:
        return None, None
    stop = experiment.get("stopTime")
    fixed = experiment.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                            "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    step = fixed.get("baseStepSize") if fixed is not None else None
    return (float(stop) if stop else None), (float(step) if step else None)


def _experiment(ssp_path, stop_time, step) -> tuple[float, float]:
    default_stop, default_step = read_experiment(ssp_path)
    stop_time = default_stop if stop_time is None else stop_time
    step = default_step if step is None else step
    if stop_time is None or step is None:
        raise SimulationError(f"{Path(ssp_path).name}: give stop_time and step (the SSD has no default)")
    if not (stop_time > 0.0 and step > 0.0):
        raise SimulationError(f"stop time {stop_time} and step {step} must be positive")
    return float(stop_time), float(step)


def read_parameter_set(ssp_path: str | Path):
    """The components' parameter bindings as one fmpy ``ParameterSet`` with names ``component.variable``.

    ``fmpy.ssp.simulation.simulate_ssp(parameter_set=...)`` takes this form and applies it
    before initialization. It ignores the bindings in the SSD itself.
    """

    ssd = read_ssd(str(ssp_path))
    merged = ParameterSet(name="bindings")
    for element in ssd.system.elements:
        for binding in element.parameterBindings:
            prefix = binding.prefix or ""
            for parameter_set in binding.parameterValues:
                for p in parameter_set.parameters:
                    name = p.name[len(prefix):] if prefix and p.name.startswith(prefix) else p.name
                    merged.parameters.append(Parameter(name=f"{element.name}.{name}", type=p.type,
                                                       value=p.value, unit=p.unit))
    return merged


def _output_names(ssp_path: str | Path) -> list[tuple[str, str]]:
    """(component, variable) of every output connector, in SSD order."""
    with zipfile.ZipFile(ssp_path) as z:
        root = etree.fromstring(z.read(SSD_NAME))
    return [(c.get("name"), k.get("name"))
            for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)
            for k in c.iterfind("ssd:Connectors/ssd:Connector", NS) if k.get("kind") == "output"]


def simulate_ssp_fmpy(ssp_path: str | Path, stop_time: float | None = None,
                      step: float | None = None) -> dict[str, np.ndarray]:
    """Run the package with fmpy's ``fmpy.ssp.simulation.simulate_ssp``, with its parameter bindings applied.

    Parameters
    ----------
    ssp_path : path
        The ``.ssp`` file.
    stop_time, step : float, optional
        Stop time and communication step [s]; the SSD's default experiment if None.

    Returns
    -------
    dict of ndarray
        ``time`` [s] and ``component.output`` for every output connector, one sample per
        step after t = 0. fmpy labels the values after the step from t with t; here they
        carry t + step, the time they belong to.
    """

    stop_time, step = _experiment(ssp_path, stop_time, step)
    n = int(round(stop_time / step))
    try:
        # fmpy loops `while time < stop_time` on a summed time, which can add a step; stop half a step early
        result = simulate_ssp(str(ssp_path), stop_time=(n - 0.5) * step, step_size=step,
                              parameter_set=read_parameter_set(ssp_path))
    except Exception as exc:
        raise SimulationError(f"fmpy.ssp could not run {Path(ssp_path).name}: {exc}") from exc
    out = {"time": step * np.arange(1, len(result) + 1)}
    for component, variable in _output_names(ssp_path):
        out[f"{component}.{variable}"] = np.asarray(result[f"{component}.{variable}"], dtype=float)
    return out


def simulate_ssp_libcosim(ssp_path: str | Path, stop_time: float | None = None,
                          step: float | None = None, *, log_level: str = "warning") -> dict[str, np.ndarray]:
    """Run the package with libcosim (``CosimExecution.from_ssp_file``), recording every output connector.

    libcosim applies the parameter bindings itself. It steps all components in parallel, at
    integer nanoseconds.

    Parameters
    ----------
    ssp_path, stop_time, step
        As :func:`simulate_ssp_fmpy`: the ``.ssp`` file, and the stop time and communication step
        [s] (the SSD's default experiment if None).
    log_level : str
        libcosim's output log level (``trace`` ... ``fatal``). It applies to the whole
        process, and libcosim's own default is ``debug``.

    Returns
    -------
    dict of ndarray
        ``time`` [s] and ``component.output`` for every output connector, one sample per
        step after t = 0.
    """
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    if Path(ssp_path).suffix != ".ssp":
        raise SimulationError(f"{Path(ssp_path).name}: libcosim unpacks only files named *.ssp")
    stop_time, step = _experiment(ssp_path, stop_time, step)
    step_ns = int(round(step * NS_PER_S))
    stop_ns = int(round(stop_time * NS_PER_S))
    n = stop_ns // step_ns
    log_output_level(CosimLogLevel[log_level.upper()])
    try:
        execution = CosimExecution.from_ssp_file(str(ssp_path), step_size=step_ns)
    except AssertionError as exc:
        raise SimulationError(f"libcosim could not load {Path(ssp_path).name}: "
                              f"{get_last_error_message()}") from exc
    observer = CosimObserver.create_time_series(buffer_size=n + 10)
    execution.add_observer(observer)
    probes = []
    for component, variable in _output_names(ssp_path):
        index = execution.slave_index_from_instance_name(component)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        observer.start_time_series(index, refs[variable], CosimVariableType.REAL)
        probes.append((f"{component}.{variable}", index, refs[variable]))
    if not execution.simulate_until(stop_ns):
        raise SimulationError(f"libcosim stopped before t = {stop_time:g} s: {get_last_error_message()}")
    out: dict[str, np.ndarray] = {}
    for key, index, ref in probes:
        times, _, values = observer.time_series_real_samples(index, ref, from_step=1, sample_count=n)
        out.setdefault("time", np.asarray(times, dtype=float) / NS_PER_S)
        out[key] = np.asarray(values, dtype=float)
    return out
