"""grindfmu crosscheck: the FMI cross-check tree of the FMI 2.0 FMUs, validated with fmpy's cross-check helpers."""
import pytest
from fmpy.cross_check.validate_vendor_repo import read_csv

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.experiments.crosscheck import model_dirs, validate_crosscheck
from grindfmu.build_tools.export.sources import PLATFORMS
from grindfmu.fmu_src.registry import MODELS

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    assert main(["crosscheck", "--out", str(out)]) == 0
    return out


def test_the_tree_has_every_file_of_the_layout_for_every_fmi2_platform(tree):
    for platform in PLATFORMS[2]:
        for component, folder in model_dirs(tree, platform).items():
            name = MODELS[component].name
            assert folder.relative_to(tree).parts[:5] == ("fmus", "2.0", "cs", platform, "grindfmu")
            assert {p.name for p in folder.iterdir()} == {f"{name}.fmu", f"{name}_in.csv", f"{name}_ref.csv",
                                                          f"{name}_ref.opt", "ReadMe.md"}


def test_the_inputs_are_the_closed_loops_and_the_reference_is_the_fmu_alone_on_them(tree, c_fmus):
    loop = cosimulate(c_fmus, get_case("step").signals, 2.0)
    folders = model_dirs(tree, "linux64")
    controller_in = read_csv(str(folders["controller"] / "GrindingController_in.csv"))
    assert list(controller_in["force"]) == loop["force"] and list(controller_in["pressure"]) == loop["pressure"]
    reference = read_csv(str(folders["controller"] / "GrindingController_ref.csv"))
    # fmpy records an output after the step that computed it: the loop's voltage at t_k is the reference's at t_k+1
    assert list(reference["voltage"][1:]) == loop["voltage"][:-1]
    plant_in = read_csv(str(folders["plant"] / "PneumaticPlant_in.csv"))
    assert list(plant_in["voltage"]) == loop["voltage"]


def test_the_tree_validates_and_a_wrong_reference_does_not(tree):
    count, problems = validate_crosscheck(tree)
    assert count == 2 * len(PLATFORMS[2]) and problems == []
    ref = model_dirs(tree, "linux64")["plant"] / "PneumaticPlant_ref.csv"
    text = ref.read_text()
    table = read_csv(str(ref))
    rows = [",".join(table.dtype.names)] + [",".join(repr(float(2.0 * v if n == "force" else v))
                                                     for n, v in zip(table.dtype.names, row)) for row in table]
    try:
        ref.write_text("\n".join(rows) + "\n")
        _, problems = validate_crosscheck(tree)
        assert len(problems) == 1 and 'outside epsilon band for variable "force"' in problems[0]
        lines = text.splitlines()
        lines[2] = ",".join([lines[2].split(",")[0], "oops", *lines[2].split(",")[2:]])  # a cell that is no number
        ref.write_text("\n".join(lines) + "\n")
        _, problems = validate_crosscheck(tree)
        assert any("not a finite number" in p for p in problems), problems
    finally:
        ref.write_text(text)
