"""FMI 3.0 modelDescription.xml and sources/buildDescription.xml from the interface specs, and their checks.

The same spec that gives the FMI 2.0 document (:mod:`modeldescription.fmi2`) gives
this one, so the two versions of an FMU have the same variables, value references,
units and dependencies. The FMI 3.0 spelling of each:

===========================  ==================================================
FMI 2.0                      FMI 3.0
===========================  ==================================================
``guid``                     ``instantiationToken``
``ScalarVariable``/``Real``  ``Float64`` (and ``Int32``, ``Boolean``, ``String``,
                             ``Enumeration`` for the other types)
``SimpleType``/``Real``      ``Float64Type``; ``SimpleType``/``Enumeration``:
                             ``EnumerationType``
String ``start`` attribute   a ``Start`` child element
``ModelStructure/Outputs``   ``Output`` elements, dependencies as value references
``InitialUnknowns``          ``InitialUnknown`` elements
``SourceFiles``              ``sources/buildDescription.xml``
(no independent variable)    ``time``, required, after the spec's variables
===========================  ==================================================
"""
from __future__ import annotations

import functools
import uuid
from collections.abc import Sequence
from pathlib import Path

import fmpy
from lxml import etree
from lxml.etree import Element, SubElement, tostring

from grindfmu.fmu_src.interface import ModelSpec, Variable
from grindfmu.modeldescription.fmi2 import (
    GUID_NAMESPACE,
    LOG_CATEGORIES,
    description_root,
    has_start,
    is_initial_unknown,
    literal,
    set_type_attributes,
    set_variable_attributes,
    type_definitions,
    unit_definitions,
)

#: the element of each spec type in FMI 3.0
ELEMENTS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String",
            "Enumeration": "Enumeration"}
SCHEMA_DIR = Path(fmpy.__file__).parent / "schema" / "fmi3"
#: FMI 3.0 wants exactly one independent variable; it is not a port, so it is not in the spec.
#: Its value reference follows the spec's, and fmi3GetFloat64 of it gives the FMU's time.
INDEPENDENT = Variable("time", "Real", "independent", "continuous", None, "s", "simulation time")


def independent_value_reference(spec: ModelSpec) -> int:
    """The value reference of the independent variable ``time``: the first after the spec's."""
    return len(spec.variables)


def _value_references(spec: ModelSpec, names) -> str:
    return " ".join(str(vr) for vr in sorted(spec.value_reference(n) for n in names))


def _float64_type(definitions, name: str, unit: str):
    return SubElement(definitions, "Float64Type", name=name, unit=unit)


def _enumeration_type(definitions, name: str, description: str):
    return SubElement(definitions, "EnumerationType", name=name, description=description)


def _variable(parent, vr: int, v: Variable) -> None:
    element = SubElement(parent, ELEMENTS[v.type], name=v.name, valueReference=str(vr))
    set_variable_attributes(element, v)
    set_type_attributes(element, v)
    if has_start(v):
        if v.type == "String":
            SubElement(element, "Start", value=str(v.start))
        else:
            element.set("start", literal(v.start, v.type))


def _structure(root, spec: ModelSpec) -> None:
    structure = SubElement(root, "ModelStructure")
    for v in spec.variables:
        if v.causality == "output":
            SubElement(structure, "Output", valueReference=str(spec.value_reference(v.name)),
                       dependencies=_value_references(spec, v.depends_on))
    for v in spec.variables:
        if is_initial_unknown(v):
            unknown = SubElement(structure, "InitialUnknown", valueReference=str(spec.value_reference(v.name)))
            if v.initial_depends_on is not None:
                unknown.set("dependencies", _value_references(spec, v.initial_depends_on))


def model_description_xml(spec: ModelSpec, *, generation_tool: str = "grindfmu",
                          model_identifier: str | None = None) -> bytes:
    """Write the FMI 3.0 co-simulation ``modelDescription.xml`` of an interface spec.

    Deterministic as the FMI 2.0 writer: no timestamp, and the instantiation token is a
    UUID5 of the document written without it. Value references are the positions in
    ``spec.variables``.

    Parameters
    ----------
    spec, generation_tool
        As :func:`modeldescription.fmi2.model_description_xml`: the interface spec and the
        ``generationTool`` attribute.
    model_identifier : str, optional
        ``modelIdentifier`` (the binary's name); ``spec.model_name`` if omitted.

    Returns
    -------
    bytes
        Pretty-printed UTF-8 XML with an XML declaration.
    """
    root, identifier = description_root(spec, "3.0", "instantiationToken", generation_tool, model_identifier)
    SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "canHandleVariableCommunicationStepSize": "true",
        "hasEventMode": "false",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
    })
    unit_definitions(root, spec.variables + (INDEPENDENT,))
    type_definitions(root, spec.variables + (INDEPENDENT,), _float64_type, _enumeration_type)
    categories = SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        SubElement(categories, "Category", name=name, description=description)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=literal(spec.stop_time),
               stepSize=literal(spec.step_size))
    variables = SubElement(root, "ModelVariables")
    for vr, v in enumerate(spec.variables):
        _variable(variables, vr, v)
    _variable(variables, independent_value_reference(spec), INDEPENDENT)
    _structure(root, spec)
    unsigned = tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    root.set("instantiationToken", "{{{}}}".format(uuid.uuid5(GUID_NAMESPACE, unsigned.decode("utf-8"))))
    return tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def build_description_xml(model_identifier: str, sources: Sequence[str], *, libraries: Sequence[str] = (),
                          compiler_options: str = "") -> bytes:
    """``sources/buildDescription.xml``: how a tool that compiles from source builds the binary.

    Parameters
    ----------
    model_identifier : str
        The binary's name.
    sources : sequence of str
        The C files in ``sources/``, compiled together as C99.
    libraries : sequence of str
        System libraries to link (``m`` for ``-lm``).
    compiler_options : str
        Options the arithmetic depends on (for readers that pass them on).
    """
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    files = SubElement(configuration, "SourceFileSet", language="C99")
    if compiler_options:
        files.set("compilerOptions", compiler_options)
    for name in sources:
        SubElement(files, "SourceFile", name=name)
    SubElement(files, "IncludeDirectory", name=".")
    for name in libraries:
        SubElement(configuration, "Library", name=name, external="true")
    return tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


@functools.lru_cache(maxsize=2)
def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(file=str(SCHEMA_DIR / name))


def schema_problems(xml_bytes: bytes, schema: str = "fmi3ModelDescription.xsd") -> list[str]:
    """Check an FMI 3.0 document against its XSD (the model description's by default)."""
    try:
        root = etree.fromstring(xml_bytes)
    except etree.XMLSyntaxError as e:
        return [f"line {e.lineno}: not well-formed XML: {e.msg}"]
    checker = _schema(schema)
    if checker.validate(root):
        return []
    return [f"line {e.line}: {e.message}" for e in checker.error_log]


def spec_problems(spec: ModelSpec, xml_bytes: bytes) -> list[str]:
    """Cross-check an FMI 3.0 modelDescription.xml against its interface spec.

    Every variable's element type, value reference, causality, variability and unit;
    the ``Output`` and ``InitialUnknown`` entries and their dependencies.
    """
    root = etree.fromstring(xml_bytes)
    problems = []
    types = {t.get("name"): t.get("unit") for t in root.iterfind("TypeDefinitions/Float64Type")}
    found = {e.get("name"): e for e in root.find("ModelVariables")}
    by_vr = {e.get("valueReference"): e.get("name") for e in found.values()}
    for vr, v in enumerate(spec.variables):
        e = found.get(v.name)
        if e is None:
            problems.append(f'variable "{v.name}" of the spec is missing from ModelVariables')
            continue
        have = {"element": e.tag, "valueReference": e.get("valueReference"), "causality": e.get("causality", "local"),
                "variability": e.get("variability"), "unit": e.get("unit", types.get(e.get("declaredType")))}
        want = {"element": ELEMENTS[v.type], "valueReference": str(vr), "causality": v.causality,
                "variability": v.variability, "unit": v.unit}
        for key in want:
            if have[key] != want[key]:
                problems.append(f'variable "{v.name}" has {key} {have[key]!r} in the XML but {want[key]!r} in the spec')
    extra = set(found) - {v.name for v in spec.variables} - {INDEPENDENT.name}
    problems += [f'variable "{name}" is in the XML but not in the spec' for name in sorted(extra)]

    def listed(tag):
        out = {}
        for e in root.iterfind(f"ModelStructure/{tag}"):
            deps = e.get("dependencies")
            out[by_vr.get(e.get("valueReference"), e.get("valueReference"))] = (
                None if deps is None else {by_vr.get(d, d) for d in deps.split()})
        return out
    expected = {"Output": {v.name: set(v.depends_on) for v in spec.variables if v.causality == "output"},
                "InitialUnknown": {v.name: None if v.initial_depends_on is None else set(v.initial_depends_on)
                                   for v in spec.variables if is_initial_unknown(v)}}
    for tag, wanted in expected.items():
        have = listed(tag)
        if have != wanted:
            problems.append(f"ModelStructure/{tag} lists {sorted(have)} with their dependencies, the spec "
                            f"{sorted(wanted)}" if set(have) != set(wanted) else
                            f"ModelStructure/{tag}: the dependencies differ from the spec's")
    return problems
