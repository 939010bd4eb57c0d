"""Validation of modelDescription.xml (FMI 2.0 and 3.0): the XSD, then semantic checks, as one list of messages."""
from __future__ import annotations

import functools
import os
import zipfile
from pathlib import Path

import fmpy
from fmpy.validation import validate_fmu
from lxml import etree

from grindfmu.fmu_src.interface import ModelSpec
from grindfmu.modeldescription import fmi3 as fmi3_checks
from grindfmu.modeldescription.fmi2 import INITIAL_DEFAULTS, is_initial_unknown

#: The FMI 2.0 model description schema shipped with fmpy (it includes the other fmi2*.xsd files).
SCHEMA_PATH = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"

_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


@functools.lru_cache(maxsize=1)
def _schema() -> etree.XMLSchema:
    return etree.XMLSchema(file=str(SCHEMA_PATH))


def _parse(xml_bytes: bytes):
    """The root element, or a one-message problem list if the XML is not well-formed."""
    try:
        return etree.fromstring(xml_bytes), []
    except etree.XMLSyntaxError as e:
        return None, [f"line {e.lineno}: modelDescription.xml is not well-formed XML: {e.msg}"]


def _names_by_line(root) -> dict[int, str]:
    """Source line -> name of the variable that a ScalarVariable or an Unknown on that line is about."""
    variables = root.findall("ModelVariables/ScalarVariable")
    lines = {}
    for sv in variables:
        for element in sv.iter():
            lines[element.sourceline] = sv.get("name")
    for unknown in root.iterfind("ModelStructure/*/Unknown"):
        index = unknown.get("index", "")
        if index.isdigit() and 1 <= int(index) <= len(variables):
            lines[unknown.sourceline] = variables[int(index) - 1].get("name")
    return lines


def schema_problems(xml_bytes: bytes) -> list[str]:
    """Check a modelDescription.xml against the FMI 2.0 XSD.

    Parameters
    ----------
    xml_bytes : bytes
        The document.

    Returns
    -------
    list of str
        One message per schema error, ``"line N: <error>"``, followed by the variable's name when
        the error is inside a ScalarVariable or an Unknown; empty if the document is valid.
    """
    root, problems = _parse(xml_bytes)
    if root is None:
        return problems
    schema = _schema()
    if schema.validate(root):
        return []
    names = _names_by_line(root)
    return [f"line {e.line}: {e.message}" + (f' (variable "{names[e.line]}")' if e.line in names else "")
            for e in schema.error_log]


def _type_element(sv):
    return next((child for child in sv if child.tag in _TYPES), None)


def _variable_problems(spec: ModelSpec, root) -> list[str]:
    """Names, value references, causality, variability, type and unit of every variable."""
    problems = []
    unit_of_type = {st.get("name"): st[0].get("unit") for st in root.iterfind("TypeDefinitions/SimpleType")
                    if len(st)}
    in_xml = {sv.get("name"): sv for sv in root.iterfind("ModelVariables/ScalarVariable")}
    for vr, v in enumerate(spec.variables):
        sv = in_xml.get(v.name)
        if sv is None:
            problems.append(f'variable "{v.name}" of the spec is missing from ModelVariables')
            continue
        element = _type_element(sv)
        unit = None
        if element is not None:
            unit = element.get("unit", unit_of_type.get(element.get("declaredType")))
        found = {
            "valueReference": sv.get("valueReference"),
            "causality": sv.get("causality", "local"),
            "variability": sv.get("variability", "continuous"),
            "type": None if element is None else element.tag,
            "unit": unit,
        }
        wanted = {"valueReference": str(vr), "causality": v.causality, "variability": v.variability,
                  "type": v.type, "unit": v.unit}
        for key, value in wanted.items():
            if found[key] != value:
                problems.append(f'variable "{v.name}" (line {sv.sourceline}) has {key} {found[key]!r} '
                                f'in the XML but {value!r} in the spec')
    spec_names = {v.name for v in spec.variables}
    for name, sv in in_xml.items():
        if name not in spec_names:
            problems.append(f'variable "{name}" (line {sv.sourceline}) is in the XML but not in the spec')
    return problems


def _structure_problems(spec: ModelSpec, root) -> list[str]:
    """ModelStructure against the spec, and the FMI 2.0 rule on which variables may be dependencies."""
    problems = []
    variables = root.findall("ModelVariables/ScalarVariable")

    def knowable(sv, section):
        """Whether FMI 2.0 (section 2.2.8) lets ``sv`` be a dependency of an Unknown in ``section``."""
        causality = sv.get("causality", "local")
        if causality == "input":
            return True
        initial = sv.get("initial") or INITIAL_DEFAULTS.get((sv.get("variability", "continuous"), causality))
        return section == "InitialUnknowns" and initial == "exact"

    rule = {"Outputs": "only inputs",
            "InitialUnknowns": 'only inputs and variables with initial="exact"'}
    sections = {
        "Outputs": {v.name: v.depends_on for v in spec.variables if v.causality == "output"},
        "InitialUnknowns": {v.name: v.initial_depends_on for v in spec.variables if is_initial_unknown(v)},
    }
    for section, expected in sections.items():
        found = {}
        for unknown in root.iterfind(f"ModelStructure/{section}/Unknown"):
            where = f"ModelStructure/{section} (line {unknown.sourceline})"
            index = unknown.get("index", "")
            if not index.isdigit() or not 1 <= int(index) <= len(variables):
                problems.append(f"{where}: index {index!r} is not a variable")
                continue
            name = variables[int(index) - 1].get("name")
            attribute = unknown.get("dependencies")
            dependencies = None
            if attribute is not None:
                dependencies = set()
                for i in attribute.split():
                    if not i.isdigit() or not 1 <= int(i) <= len(variables):
                        problems.append(f'"{name}" in {where}: dependency index {i!r} is not a variable')
                        continue
                    known = variables[int(i) - 1]
                    dependencies.add(known.get("name"))
                    if not knowable(known, section):
                        problems.append(f'"{name}" in {where} depends on "{known.get("name")}", but FMI 2.0 '
                                        f'(section 2.2.8) allows {rule[section]} as dependencies there')
            if name in found:
                problems.append(f'"{name}" is listed twice in ModelStructure/{section}')
            found[name] = (dependencies, where)
        for name, wanted in expected.items():
            if name not in found:
                problems.append(f'variable "{name}" is missing from ModelStructure/{section}')
                continue
            dependencies, where = found[name]
            wanted = None if wanted is None else set(wanted)
            if dependencies != wanted:
                problems.append(f'"{name}" in {where} depends on {_show(dependencies)} '
                                f'but the spec says {_show(wanted)}')
        for name, (_, where) in found.items():
            if name not in expected:
                problems.append(f'variable "{name}" is in {where} but the spec does not list it there')
    return problems


def _show(dependencies: set[str] | None) -> str:
    if dependencies is None:
        return "every known (no dependencies attribute)"
    return "{" + ", ".join(sorted(dependencies)) + "}"


def spec_problems(spec: ModelSpec, xml_bytes: bytes) -> list[str]:
    """Cross-check a modelDescription.xml against the interface spec it should describe.

    Checks every variable's name, value reference, causality, variability, type and unit, the
    entries and dependencies of ``ModelStructure/Outputs`` and ``InitialUnknowns``, and that
    dependencies name only variables FMI 2.0 allows there (section 2.2.8): inputs for Outputs;
    inputs and ``initial="exact"`` variables for InitialUnknowns.

    Parameters
    ----------
    spec : ModelSpec
        The interface spec (see :mod:`fmu_src.interface`).
    xml_bytes : bytes
        The document.

    Returns
    -------
    list of str
        One message per mismatch, naming the variable; empty if the XML matches the spec.
    """
    root, problems = _parse(xml_bytes)
    if root is None:
        return problems
    return _variable_problems(spec, root) + _structure_problems(spec, root)


#: a shared library's first bytes, by the operating system of a platform folder
_MAGIC = {"linux": (b"\x7fELF",), "windows": (b"MZ",), "darwin": (b"\xcf\xfa\xed\xfe", b"\xce\xfa\xed\xfe",
                                                                   b"\xca\xfe\xba\xbe")}
_SUFFIX = {"linux": ".so", "windows": ".dll", "darwin": ".dylib"}
#: ELF e_machine of the architectures of FMI 3.0 platform tuples (and of FMI 2.0's linux32/linux64)
_ELF_MACHINE = {"x86_64": 62, "x86": 3, "aarch64": 183, "aarch32": 40}


def _platform(folder: str) -> tuple[str, str, int] | None:
    """(operating system, architecture, bits) of a binaries/ folder name, FMI 2.0 or 3.0; None if unknown."""
    fmi2 = {"linux64": ("linux", "x86_64", 64), "linux32": ("linux", "x86", 32), "win64": ("windows", "x86_64", 64),
            "win32": ("windows", "x86", 32), "darwin64": ("darwin", "x86_64", 64), "darwin32": ("darwin", "x86", 32)}
    if folder in fmi2:
        return fmi2[folder]
    arch, _, system = folder.partition("-")
    if system in _MAGIC and arch in _ELF_MACHINE:
        return system, arch, 32 if arch in ("x86", "aarch32") else 64
    return None


def binary_problems(files: dict[str, bytes], model_identifier: str) -> list[str]:
    """Problems of an FMU's platform binaries: each ``binaries/<platform>/<model identifier>`` library must be one.

    Parameters
    ----------
    files : dict
        Path inside the FMU -> its first bytes (64 are enough), for every file under ``binaries/``.
    model_identifier : str
        The co-simulation model identifier of the model description.

    Returns
    -------
    list of str
        One message per binary that is not a shared library of its platform (wrong magic
        number, an ELF file of another word size or machine, or not a shared object).
    """
    problems = []
    for name, head in sorted(files.items()):
        parts = name.split("/")
        if len(parts) != 3 or parts[0] != "binaries" or not parts[2].startswith(model_identifier + "."):
            continue
        platform = _platform(parts[1])
        if platform is None:
            continue
        system, arch, bits = platform
        if parts[2] != model_identifier + _SUFFIX[system]:
            continue
        if not head.startswith(_MAGIC[system]):
            problems.append(f"{name}: not a shared library for {parts[1]} (its first bytes are {head[:4]!r})")
            continue
        if system == "linux":
            word, order = head[4:5], "little" if head[5:6] == b"\x01" else "big"
            kind, machine = int.from_bytes(head[16:18], order), int.from_bytes(head[18:20], order)
            if word != (b"\x02" if bits == 64 else b"\x01"):
                problems.append(f"{name}: an ELF file of the wrong word size for {parts[1]}")
            elif kind != 3:
                problems.append(f"{name}: an ELF file but not a shared object (type {kind})")
            elif machine != _ELF_MACHINE[arch]:
                problems.append(f"{name}: an ELF shared object for machine {machine}, not {arch}")
    return problems


def _fmu_binaries(path: Path) -> dict[str, bytes]:
    """Path inside the FMU -> first 64 bytes, for every file under binaries/ of an FMU file or folder."""
    if path.is_dir():
        return {f.relative_to(path).as_posix(): f.read_bytes()[:64] for f in (path / "binaries").rglob("*")
                if f.is_file()}
    with zipfile.ZipFile(path) as zf:
        return {n: zf.open(n).read(64) for n in zf.namelist() if n.startswith("binaries/") and not n.endswith("/")}


def _model_identifier(xml_bytes: bytes) -> str | None:
    root, _ = _parse(xml_bytes)
    element = None if root is None else root.find("CoSimulation")
    return None if element is None else element.get("modelIdentifier")


def fmu_problems(fmu_path: str | os.PathLike, *, spec: ModelSpec | None = None) -> list[str]:
    """Every problem of an FMU's model description and binaries, in one list.

    FMI 2.0 and 3.0 alike (the version is read from the document). First the XSD
    (:func:`schema_problems`, :func:`modeldescription.fmi3.schema_problems`); if that passes, fmpy's
    :func:`fmpy.validation.validate_fmu` (names, ModelStructure, start values, causality and
    variability, units), which stops at schema errors and so would only repeat them otherwise.
    With ``spec``, :func:`spec_problems` is added. Then each platform binary of the
    co-simulation model identifier is checked to be a shared library of its platform
    (:func:`binary_problems`): fmpy would only find a junk binary when it loads it.

    Parameters
    ----------
    fmu_path : str or path-like
        An ``.fmu`` file or a directory holding an extracted FMU.
    spec : ModelSpec, optional
        The interface spec the FMU should implement.

    Returns
    -------
    list of str
        The problems found; empty if there are none.
    """
    path = Path(fmu_path)
    try:
        if path.is_dir():
            xml_bytes = (path / "modelDescription.xml").read_bytes()
        else:
            with zipfile.ZipFile(path) as zf:
                xml_bytes = zf.read("modelDescription.xml")
    except (OSError, KeyError, zipfile.BadZipFile) as e:
        return [f"{path}: cannot read modelDescription.xml ({e})"]
    fmi3 = b'fmiVersion="3.0"' in xml_bytes[:400]
    problems = fmi3_checks.schema_problems(xml_bytes) if fmi3 else schema_problems(xml_bytes)
    if not problems:
        problems = list(validate_fmu(str(path)))
    if spec is not None:
        problems += (fmi3_checks.spec_problems if fmi3 else spec_problems)(spec, xml_bytes)
    identifier = _model_identifier(xml_bytes)
    if identifier:
        try:
            problems += binary_problems(_fmu_binaries(path), identifier)
        except (OSError, zipfile.BadZipFile) as e:
            problems.append(f"{path}: cannot read its binaries ({e})")
    return problems
