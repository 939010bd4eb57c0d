"""FMI 2.0 modelDescription.xml writer: one interface spec in, the same XML bytes out every time."""
from __future__ import annotations

import math
import uuid
from collections.abc import Sequence

from lxml.etree import Element, SubElement, tostring

from grindfmu.fmu_src.interface import UNITS, ModelSpec, Variable

#: Log categories of every grindfmu FMU, in the order of the C framework (fmu_src/runtime/framework.c).
LOG_CATEGORIES = (
    ("logStatusWarning", "Log messages with Warning status."),
    ("logStatusDiscard", "Log messages with Discard status."),
    ("logStatusError", "Log messages with Error status."),
    ("logStatusFatal", "Log messages with Fatal status."),
    ("logAll", "Log all messages."),
)

#: ``BaseUnit`` attributes with their FMI 2.0 defaults; only other values are written.
BASE_UNIT_ATTRIBUTES = (("kg", 0), ("m", 0), ("s", 0), ("A", 0), ("K", 0), ("mol", 0),
                        ("cd", 0), ("rad", 0), ("factor", 1.0), ("offset", 0.0))

#: Default ``initial`` of each (variability, causality) pair (FMI 2.0, section 2.2.7, table on initial).
INITIAL_DEFAULTS = {
    ("constant", "output"): "exact", ("constant", "local"): "exact",
    ("fixed", "parameter"): "exact", ("tunable", "parameter"): "exact",
    ("fixed", "calculatedParameter"): "calculated", ("tunable", "calculatedParameter"): "calculated",
    ("fixed", "local"): "calculated", ("tunable", "local"): "calculated",
    ("discrete", "input"): "exact", ("continuous", "input"): "exact",
    ("discrete", "output"): "calculated", ("continuous", "output"): "calculated",
    ("discrete", "local"): "calculated", ("continuous", "local"): "calculated",
}

#: Namespace of the content-derived GUIDs (a fixed, arbitrary UUID; never change it).
GUID_NAMESPACE = uuid.UUID("5d2c4f7e-3b1a-4c8e-9f60-6a7b8c9d0e1f")


def effective_initial(variable: Variable) -> str | None:
    """The variable's ``initial``, or the FMI 2.0 default for its causality and variability."""
    if variable.initial is not None:
        return variable.initial
    return INITIAL_DEFAULTS.get((variable.variability, variable.causality))


def has_start(variable: Variable) -> bool:
    """Whether FMI 2.0 wants a ``start`` value: inputs and ``initial`` exact or approx, never calculated."""
    return variable.causality == "input" or effective_initial(variable) in ("exact", "approx")


def is_initial_unknown(variable: Variable) -> bool:
    """Whether FMI 2.0 lists the variable in ``ModelStructure/InitialUnknowns``.

    These are the outputs with ``initial`` approx or calculated and the calculated parameters
    (FMI 2.0, section 2.2.8; the specs expose no continuous states).
    """
    if variable.causality == "output":
        return effective_initial(variable) in ("approx", "calculated")
    return variable.causality == "calculatedParameter"


def type_name(variable: Variable) -> str | None:
    """Name of the ``SimpleType`` a variable declares, or None.

    A Real with a unit declares ``Real_<unit>`` (e.g. ``Real_bar``, ``Real_N.s/m``), so the name
    follows from the unit alone. An Enumeration declares its variable's name in CamelCase
    (``tracker`` -> ``Tracker``, ``contact_mode`` -> ``ContactMode``). FMI 2.0 forbids a type
    name that equals a variable name; :func:`model_description_xml` refuses such a spec.
    """
    if variable.type == "Enumeration":
        return "".join(part[:1].upper() + part[1:] for part in variable.name.split("_"))
    if variable.type == "Real" and variable.unit is not None:
        return f"Real_{variable.unit}"
    return None


def literal(value, vtype: str = "Real") -> str:
    """XML literal of a value of an FMI type.

    Reals use ``repr`` so they read back exactly (``INF``, ``-INF`` and ``NaN`` as xs:double
    spells them), Booleans are ``true``/``false``, Integers and Enumerations are decimal.
    """
    if vtype == "Boolean" or isinstance(value, bool):
        return "true" if value else "false"
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    if vtype == "String":
        return str(value)
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def _indices(spec: ModelSpec, names) -> str:
    """Space-separated 1-based ``ModelVariables`` indices of ``names``, smallest first."""
    return " ".join(str(i + 1) for i in sorted(spec.value_reference(n) for n in names))


def _check(spec: ModelSpec) -> None:
    for v in spec.variables:
        if v.unit is not None and v.unit not in UNITS:
            raise ValueError(f"{spec.model_name}: unit {v.unit!r} of variable {v.name!r} is not in UNITS")
        if v.unit is not None and v.type != "Real":
            raise ValueError(f"{spec.model_name}: variable {v.name!r} is {v.type}; only Reals have units")
        if v.type == "Enumeration" and not v.enum:
            raise ValueError(f"{spec.model_name}: Enumeration variable {v.name!r} has no items")
    names = [v.name for v in spec.variables]
    for name in set(names):
        if names.count(name) > 1:
            raise ValueError(f"{spec.model_name}: variable name {name!r} is not unique")
    for v in spec.variables:
        if type_name(v) in names:
            raise ValueError(f"{spec.model_name}: type name {type_name(v)!r} of variable {v.name!r} "
                             "equals a variable name")


def description_root(spec: ModelSpec, fmi_version: str, token: str, generation_tool: str,
                     model_identifier: str | None) -> tuple[Element, str]:
    """The ``fmiModelDescription`` element of a checked spec, its ``token`` attribute (the GUID or the
    instantiation token) still empty, and the model identifier (FMI 2.0 and 3.0 alike)."""
    _check(spec)
    identifier = spec.model_name if model_identifier is None else model_identifier
    if not identifier.isidentifier() or not identifier.isascii():
        raise ValueError(f"model identifier {identifier!r} is not a C identifier")
    root = Element("fmiModelDescription", {"fmiVersion": fmi_version, "modelName": spec.model_name, token: ""})
    if spec.description:
        root.set("description", spec.description)
    root.set("generationTool", generation_tool)
    root.set("variableNamingConvention", "flat")
    return root, identifier


def unit_definitions(root, variables: Sequence[Variable]) -> None:
    """``UnitDefinitions`` of the units ``variables`` use, in :data:`UNITS` order (FMI 2.0 and 3.0 alike)."""
    used = {v.unit for v in variables if v.unit is not None}
    if not used:
        return
    definitions = SubElement(root, "UnitDefinitions")
    for name, unit in UNITS.items():  # UNITS order, so the output does not depend on the spec's order
        if name not in used:
            continue
        element = SubElement(definitions, "Unit", name=name)
        base = SubElement(element, "BaseUnit")
        for attribute, default in BASE_UNIT_ATTRIBUTES:
            value = unit.get(attribute, default)
            if value != default:
                base.set(attribute, literal(value, "Integer" if isinstance(default, int) else "Real"))
        for display, (factor, offset) in unit.get("display", {}).items():
            du = SubElement(element, "DisplayUnit", name=display)
            if factor != 1.0:
                du.set("factor", literal(factor))
            if offset != 0.0:
                du.set("offset", literal(offset))


def type_definitions(root, variables: Sequence[Variable], real_type, enumeration_type) -> None:
    """``TypeDefinitions``: a Real type per unit the Real ``variables`` use (in :data:`UNITS` order, with
    the unit's first display unit) and an enumeration type per Enumeration variable. FMI 2.0 and 3.0
    spell them differently: ``real_type(definitions, name, unit)`` and ``enumeration_type(definitions,
    name, description)`` make the elements and return the one that takes ``displayUnit`` or the items."""
    reals = {v.unit for v in variables if v.type == "Real" and v.unit is not None}
    enums = [v for v in variables if v.type == "Enumeration"]
    if not reals and not enums:
        return
    definitions = SubElement(root, "TypeDefinitions")
    for unit in UNITS:
        if unit in reals:
            element = real_type(definitions, f"Real_{unit}", unit)
            displays = UNITS[unit].get("display", {})
            if displays:
                element.set("displayUnit", next(iter(displays)))
    for v in enums:
        element = enumeration_type(definitions, type_name(v), v.description)
        for value, item in enumerate(v.enum):
            SubElement(element, "Item", name=item, value=str(value), description=f"{v.description}: {item}")


def _real_type(definitions, name: str, unit: str):
    return SubElement(SubElement(definitions, "SimpleType", name=name), "Real", unit=unit)


def _enumeration_type(definitions, name: str, description: str):
    return SubElement(SubElement(definitions, "SimpleType", name=name, description=description), "Enumeration")


def _model_variables(root, spec: ModelSpec) -> None:
    variables = SubElement(root, "ModelVariables")
    for vr, v in enumerate(spec.variables):
        sv = SubElement(variables, "ScalarVariable", name=v.name, valueReference=str(vr))
        set_variable_attributes(sv, v)
        element = SubElement(sv, v.type)
        set_type_attributes(element, v)
        if has_start(v):
            element.set("start", literal(v.start, v.type))


def set_variable_attributes(element, v: Variable) -> None:
    """A variable's description, causality, variability and initial (FMI 2.0 and 3.0 alike)."""
    if v.description:
        element.set("description", v.description)
    element.set("causality", v.causality)
    element.set("variability", v.variability)
    if v.initial is not None:
        element.set("initial", v.initial)


def set_type_attributes(element, v: Variable) -> None:
    """A variable's declaredType, unit (repeated from the type for readers that ignore declaredType), min, max."""
    declared = type_name(v)
    if declared is not None:
        element.set("declaredType", declared)
    if v.unit is not None:
        element.set("unit", v.unit)
    if v.min is not None:
        element.set("min", literal(v.min, v.type))
    if v.max is not None:
        element.set("max", literal(v.max, v.type))


def _model_structure(root, spec: ModelSpec) -> None:
    structure = SubElement(root, "ModelStructure")
    outputs = [v for v in spec.variables if v.causality == "output"]
    if outputs:
        element = SubElement(structure, "Outputs")
        for v in outputs:
            SubElement(element, "Unknown", index=str(spec.value_reference(v.name) + 1),
                       dependencies=_indices(spec, v.depends_on))
    initial = [v for v in spec.variables if is_initial_unknown(v)]
    if initial:
        element = SubElement(structure, "InitialUnknowns")
        for v in initial:
            unknown = SubElement(element, "Unknown", index=str(spec.value_reference(v.name) + 1))
            if v.initial_depends_on is not None:  # absent = depends on every known
                unknown.set("dependencies", _indices(spec, v.initial_depends_on))


def model_description_xml(spec: ModelSpec, *, generation_tool: str = "grindfmu",
                          needs_execution_tool: bool = False,
                          can_get_and_set_fmu_state: bool = True,
                          can_serialize_fmu_state: bool = True,
                          model_identifier: str | None = None,
                          source_files: Sequence[str] = ()) -> bytes:
    """Write the FMI 2.0 co-simulation ``modelDescription.xml`` of an interface spec.

    The output is deterministic: there is no timestamp, and the GUID is a UUID5 of the document
    written without it, so the same spec gives the same bytes and any change gives a new GUID.
    Value references are the positions in ``spec.variables``.

    Parameters
    ----------
    spec : ModelSpec
        Interface spec (see :mod:`fmu_src.interface`).
    generation_tool : str
        ``generationTool`` attribute.
    needs_execution_tool : bool
        ``needsExecutionTool``: whether the FMU needs a tool in the host (none of ours does).
    can_get_and_set_fmu_state, can_serialize_fmu_state : bool
        FMU-state capability flags; they must match how the FMU was built.
    model_identifier : str, optional
        ``modelIdentifier`` (the binary's name); ``spec.model_name`` if omitted.
    source_files : sequence of str
        For a source FMU: the files in ``sources/`` to compile, written as
        ``CoSimulation/SourceFiles`` (FMI 2.0, section 4.3.1); none (the default) writes no list.

    Returns
    -------
    bytes
        Pretty-printed UTF-8 XML with an XML declaration.

    Raises
    ------
    ValueError
        If a unit is not in :data:`~fmu_src.interface.UNITS`, a name repeats, a type name equals
        a variable name, an Enumeration has no items or the model identifier is not a C identifier.
    KeyError
        If a dependency names a variable the spec does not have.
    """
    root, identifier = description_root(spec, "2.0", "guid", generation_tool, model_identifier)

    cosimulation = SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier,
        "needsExecutionTool": literal(needs_execution_tool, "Boolean"),
        "canHandleVariableCommunicationStepSize": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": literal(can_get_and_set_fmu_state, "Boolean"),
        "canSerializeFMUstate": literal(can_serialize_fmu_state, "Boolean"),
        "canInterpolateInputs": "false",
    })
    if source_files:
        files = SubElement(cosimulation, "SourceFiles")
        for name in source_files:
            SubElement(files, "File", name=name)
    unit_definitions(root, spec.variables)
    type_definitions(root, spec.variables, _real_type, _enumeration_type)
    categories = SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        SubElement(categories, "Category", name=name, description=description)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=literal(spec.stop_time),
               stepSize=literal(spec.step_size))
    _model_variables(root, spec)
    _model_structure(root, spec)

    unsigned = tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    root.set("guid", "{{{}}}".format(uuid.uuid5(GUID_NAMESPACE, unsigned.decode("utf-8"))))
    return tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
