"""modelDescription.xml from the interface specs: XSD-valid, deterministic, read back by fmpy, and checked."""
import dataclasses
import zipfile

import pytest
from fmpy import read_model_description
from lxml import etree

from grindfmu.fmu_src.registry import MODELS
from grindfmu.modeldescription import (
    fmu_problems,
    model_description_xml,
    ports_markdown,
    schema_problems,
    spec_problems,
)

specs = pytest.mark.parametrize("spec", [e.spec for e in MODELS.values()], ids=[e.name for e in MODELS.values()])


def _write_fmu(tmp_path, xml_bytes, name="model"):
    """A minimal FMU: fmpy's validate_fmu reads only modelDescription.xml, so nothing else is needed."""
    path = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", xml_bytes)
    return path


def _edit(xml_bytes, edit):
    """The XML after ``edit(root)``."""
    root = etree.fromstring(xml_bytes)
    edit(root)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _replace_variable(spec, name, **changes):
    return dataclasses.replace(spec, variables=tuple(
        dataclasses.replace(v, **changes) if v.name == name else v for v in spec.variables))


def _scalar_variable(root, name):
    return root.find(f"ModelVariables/ScalarVariable[@name='{name}']")


@specs
def test_xml_passes_the_fmi2_schema(spec):
    assert schema_problems(model_description_xml(spec)) == []


@specs
def test_xml_matches_its_spec(spec):
    assert spec_problems(spec, model_description_xml(spec)) == []


@specs
def test_writing_twice_gives_identical_bytes_without_a_timestamp(spec):
    xml = model_description_xml(spec)
    assert xml == model_description_xml(spec)
    assert b"generationDateAndTime" not in xml
    assert xml.startswith(b"<?xml")


@specs
def test_changing_one_start_value_changes_the_guid(spec):
    first_input = spec.names("input")[0]
    changed = _replace_variable(spec, first_input, start=spec.variable(first_input).start + 1.0)
    guid = etree.fromstring(model_description_xml(spec)).get("guid")
    assert etree.fromstring(model_description_xml(changed)).get("guid") != guid


@specs
def test_fmpy_reads_back_names_value_references_units_and_causality(spec, tmp_path):
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(model_description_xml(spec))
    md = read_model_description(str(path), validate=True)
    assert [v.name for v in md.modelVariables] == [v.name for v in spec.variables]
    for v in spec.variables:
        read = md.modelVariables[spec.value_reference(v.name)]
        assert read.valueReference == spec.value_reference(v.name)
        assert (read.causality, read.variability, read.type) == (v.causality, v.variability, v.type)
        assert read.unit == v.unit
    assert md.coSimulation.modelIdentifier == spec.model_name
    assert float(md.defaultExperiment.stepSize) == spec.step_size


@specs
def test_angles_are_displayed_in_degrees(spec, tmp_path):
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(model_description_xml(spec))
    md = read_model_description(str(path))
    angle = next(v for v in md.modelVariables if v.name == "angle")
    assert angle.unit == "rad" and angle.declaredType.displayUnit == "deg"
    rad = next(u for u in md.unitDefinitions if u.name == "rad")
    assert [(d.name, d.factor) for d in rad.displayUnits] == [("deg", pytest.approx(57.29577951308232))]


@specs
def test_start_values_round_trip_exactly_and_calculated_outputs_have_none(spec):
    root = etree.fromstring(model_description_xml(spec))
    for v in spec.variables:
        start = _scalar_variable(root, v.name)[0].get("start")
        if v.initial == "calculated":
            assert start is None, v.name
        elif v.type == "Real":
            assert float(start) == v.start, v.name
        elif v.type == "Boolean":
            assert start == ("true" if v.start else "false"), v.name
        else:
            assert start == str(v.start), v.name


@specs
def test_enumerations_declare_their_items_in_order(spec):
    root = etree.fromstring(model_description_xml(spec))
    for v in spec.variables:
        if v.type != "Enumeration":
            continue
        declared = _scalar_variable(root, v.name)[0].get("declaredType")
        items = root.findall(f"TypeDefinitions/SimpleType[@name='{declared}']/Enumeration/Item")
        assert [(i.get("name"), i.get("value")) for i in items] == [(n, str(k)) for k, n in enumerate(v.enum)]


@specs
def test_a_minimal_fmu_passes_fmpy_validate_fmu(spec, tmp_path):
    assert fmu_problems(_write_fmu(tmp_path, model_description_xml(spec)), spec=spec) == []


@specs
def test_an_output_missing_from_model_structure_is_named(spec, tmp_path):
    output = spec.names("output")[0]
    index = str(spec.value_reference(output) + 1)

    def drop(root):
        outputs = root.find("ModelStructure/Outputs")
        outputs.remove(outputs.find(f"Unknown[@index='{index}']"))

    xml = _edit(model_description_xml(spec), drop)
    problems = spec_problems(spec, xml)
    assert any(f'"{output}"' in p and "ModelStructure/Outputs" in p for p in problems), problems
    assert fmu_problems(_write_fmu(tmp_path, xml))  # fmpy notices too, without naming it


@specs
def test_a_causality_outside_the_schema_is_reported_with_the_variable(spec):
    name = spec.names("input")[0]
    xml = _edit(model_description_xml(spec), lambda root: _scalar_variable(root, name).set("causality", "bogus"))
    problems = schema_problems(xml)
    assert problems and all(f'variable "{name}"' in p and "line" in p for p in problems), problems


@specs
def test_a_wrong_causality_is_named_against_the_spec(spec):
    name = spec.names("output")[0]
    xml = _edit(model_description_xml(spec), lambda root: _scalar_variable(root, name).set("causality", "local"))
    assert schema_problems(xml) == []
    assert any(f'"{name}"' in p and "causality" in p for p in spec_problems(spec, xml))


def test_an_initial_dependency_on_an_output_breaks_the_fmi2_rule():
    spec = MODELS["controller"].spec
    bad = _replace_variable(spec, "voltage", initial_depends_on=("pressure_ref",))
    problems = spec_problems(bad, model_description_xml(bad))
    assert any('"voltage"' in p and '"pressure_ref"' in p and "FMI 2.0" in p for p in problems), problems


def test_a_unit_missing_from_units_is_refused_with_the_variable_name():
    spec = _replace_variable(MODELS["plant"].spec, "voltage", unit="mV")
    with pytest.raises(ValueError, match="'voltage'"):
        model_description_xml(spec)


@specs
def test_ports_table_has_one_row_per_variable_of_the_causality(spec):
    table = ports_markdown(spec, causality=("input", "output"))
    rows = table.splitlines()
    assert rows[0] == "| name | causality | unit | start | min | max | description |"
    assert len(rows) == 2 + len(spec.names("input")) + len(spec.names("output"))
    assert "| `angle` | input | rad |" in table
    assert len(ports_markdown(spec).splitlines()) == 2 + len(spec.variables)


def _elf(word: int = 2, kind: int = 3, machine: int = 62) -> bytes:
    """The first 20 bytes of a little-endian ELF file."""
    return b"\x7fELF" + bytes([word, 1]) + bytes(10) + kind.to_bytes(2, "little") + machine.to_bytes(2, "little")


@pytest.mark.parametrize("files, problem", [
    ({"binaries/linux64/M.so": _elf()}, None),
    ({"binaries/x86_64-linux/M.so": _elf(), "binaries/aarch64-linux/M.so": _elf(machine=183)}, None),
    ({"binaries/win64/M.dll": b"MZ\x90\x00", "binaries/darwin64/M.dylib": b"\xcf\xfa\xed\xfe"}, None),
    ({"binaries/linux64/M.so": b"junk" * 8}, "binaries/linux64/M.so: not a shared library for linux64"),
    ({"binaries/linux64/M.so": _elf(word=1)}, "the wrong word size"),
    ({"binaries/x86_64-linux/M.so": _elf(kind=2)}, "not a shared object"),
    ({"binaries/x86_64-linux/M.so": _elf(machine=183)}, "for machine 183, not x86_64"),
    ({"binaries/win64/M.dll": _elf()}, "not a shared library for win64"),
    ({"binaries/linux64/Other.so": b"junk", "binaries/linux64/M.txt": b"junk"}, None),  # not the model's library
])
def test_binary_problems_name_a_platform_binary_that_is_not_a_shared_library_of_its_platform(files, problem):
    from grindfmu.modeldescription.validation import binary_problems
    found = binary_problems(files, "M")
    assert found == [] if problem is None else (len(found) == 1 and problem in found[0]), found
