"""The SSP package: its contents, its SSD and SSV files, and the 40 N step under fmpy.ssp and libcosim."""
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd

from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.cosim.ssp import (
    SSD_NAME,
    read_experiment,
    read_parameter_set,
    simulate_ssp_fmpy,
    simulate_ssp_libcosim,
    write_ssp,
)
from grindfmu.build_tools.cosim.system import COMPONENTS, CONNECTIONS, EXPERIMENT_INPUTS
from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.fmu_src.interface import BAR
from grindfmu.fmu_src.registry import MODELS

pytestmark = pytest.mark.integration
STOP, STEP = 2.0, 1e-3


def experiment(name: str = "step") -> dict:
    """The ``name`` and ``signals`` of write_ssp for one case."""
    case = get_case(name)
    return {"name": case.name, "signals": case.signals}


@pytest.fixture(scope="module")
def ssp(loop_fmus, tmp_path_factory):
    """The step-case package of the default FMUs."""
    return write_ssp(tmp_path_factory.mktemp("ssp") / "loop.ssp", loop_fmus, step=STEP, stop_time=STOP,
                     **experiment())


#: how close another master's final contact force must come to ours [N]: the force settles within the force trim's
#: dead band of the reference, where the seal friction sticks, and that depends on the transient; a Jacobi master
#: (one more step of delay) ends some 10 mN away
STICK_TOLERANCE_N = 0.1
#: how close its final pressure must come [bar]: the trim's integral stops anywhere in its dead band, which is worth
#: this much pressure on the piston
PRESSURE_TOLERANCE_BAR = (MODELS["controller"].start_values()["force_trim_deadband"]
                          / (MODELS["plant"].start_values()["area"] * BAR))


@pytest.fixture(scope="module")
def master_force(loop_fmus):
    """Final contact force of the step case under our Gauss-Seidel fmpy master [N]."""
    return cosimulate(loop_fmus, get_case("step").signals, STOP, step=STEP)["force"][-1]


@pytest.fixture(scope="module")
def master_pressure(loop_fmus):
    """Final pressure of the step case under our Gauss-Seidel fmpy master [bar]: the plan, whatever the path."""
    return cosimulate(loop_fmus, get_case("step").signals, STOP, step=STEP)["pressure"][-1]


def test_the_package_is_a_zip_with_the_ssd_and_both_fmus_unchanged(ssp, loop_fmus):
    with zipfile.ZipFile(ssp) as z:
        assert z.testzip() is None
        names = set(z.namelist())
        assert SSD_NAME in names
        for component, model in COMPONENTS.items():
            assert z.read(f"resources/{model}.fmu") == loop_fmus[component].read_bytes()


def test_writing_twice_gives_the_same_bytes(ssp, loop_fmus, tmp_path):
    again = write_ssp(tmp_path / "again.ssp", loop_fmus, step=STEP, stop_time=STOP, **experiment())
    assert again.read_bytes() == ssp.read_bytes()


def test_fmpy_reads_and_validates_the_ssd_and_its_parameter_sets(ssp, loop_fmus):
    ssd = read_ssd(str(ssp))  # validates SystemStructure.ssd and each .ssv against the SSP 1.0 schemas
    assert ssd.version == "1.0"
    components = {e.name: e for e in ssd.system.elements}
    assert set(components) == set(COMPONENTS)
    for name, model in COMPONENTS.items():
        assert components[name].source == f"resources/{model}.fmu"
        assert components[name].type == "application/x-fmu-sharedlibrary"
        md = read_model_description(str(loop_fmus[name]))
        fed = {c.target_variable for c in CONNECTIONS if c.target == name}
        expected = [(v.name, v.causality) for v in md.modelVariables
                    if v.causality == "output" or (v.causality == "input" and v.name in fed)]
        assert [(c.name, c.kind) for c in components[name].connectors] == expected
    assert sorted((c.startElement, c.startConnector, c.endElement, c.endConnector)
                  for c in ssd.system.connections) == sorted(
        (c.source, c.source_variable, c.target, c.target_variable) for c in CONNECTIONS)
    assert {u.name for u in ssd.units} >= {"N", "V", "bar"}
    assert read_experiment(ssp) == (STOP, STEP)


def test_connector_units_are_those_of_the_fmus(ssp, loop_fmus):
    from lxml import etree

    from grindfmu.build_tools.cosim.ssp import NS
    with zipfile.ZipFile(ssp) as z:
        root = etree.fromstring(z.read(SSD_NAME))
    for name in COMPONENTS:
        units = {v.name: v.unit for v in read_model_description(str(loop_fmus[name])).modelVariables}
        for connector in root.iterfind(f"ssd:System/ssd:Elements/ssd:Component[@name='{name}']"
                                       "/ssd:Connectors/ssd:Connector", NS):
            assert connector.find("ssc:Real", NS).get("unit") == units[connector.get("name")]


def test_the_step_case_binds_every_experiment_input_with_force_ref_at_40_n(ssp):
    values = {p.name: float(p.value) for p in read_parameter_set(ssp).parameters}
    assert values == {f"{component}.{variable}": (40.0 if variable == "force_ref" else 0.0)
                      for targets in EXPERIMENT_INPUTS.values() for component, variable in targets}


def test_fmpy_simulate_ssp_runs_the_package_with_its_bindings(ssp):
    result = simulate_ssp(str(ssp), stop_time=0.05, step_size=STEP, parameter_set=read_parameter_set(ssp))
    assert {"plant.force", "plant.pressure", "controller.voltage"} <= set(result.dtype.names)
    # the planner sees force_ref = 40 N from the first step: its shaped plan is well on the way after 50 ms
    assert result["controller.pressure_ref"][-1] > 1.2


def test_fmpy_ssp_reproduces_the_step_of_the_fmpy_master(ssp, master_force, master_pressure):
    result = simulate_ssp_fmpy(ssp, STOP, STEP)
    assert len(result["time"]) == 2000 and result["time"][-1] == pytest.approx(STOP)
    assert result["plant.pressure"][-1] == pytest.approx(master_pressure, abs=PRESSURE_TOLERANCE_BAR)
    assert result["plant.force"][-1] == pytest.approx(master_force, abs=STICK_TOLERANCE_N)
    assert master_force == pytest.approx(40.0, abs=0.5)  # the FMUs' start values settle the step


def test_libcosim_reproduces_the_step_of_the_fmpy_master(ssp, master_force, master_pressure):
    result = simulate_ssp_libcosim(ssp, STOP, STEP)
    assert len(result["time"]) == 2000 and result["time"][-1] == pytest.approx(STOP)
    # libcosim applied the SSV binding itself: nothing else sets force_ref
    assert result["controller.pressure_ref"][49] > 1.2
    assert result["plant.pressure"][-1] == pytest.approx(master_pressure, abs=PRESSURE_TOLERANCE_BAR)
    assert result["plant.force"][-1] == pytest.approx(master_force, abs=STICK_TOLERANCE_N)
    tail = result["plant.force"][result["time"] >= STOP - 0.2]
    assert abs(tail - 40.0).max() <= 0.5  # libcosim on the SSP settles at 40 N (issue 21)


@pytest.mark.parametrize("kwargs, message", [
    (experiment("chirp"), "force_ref changes"),
    (experiment("disturbance"), "valve_disturbance changes"),
    ({"step": 1.5e-3, **experiment()}, "not a multiple"),
])
def test_what_an_ssp_cannot_carry_is_refused_and_nothing_is_written(loop_fmus, tmp_path, kwargs, message):
    target = tmp_path / "bad.ssp"
    with pytest.raises(BuildError, match=message):
        write_ssp(target, loop_fmus, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_swapped_or_missing_fmus_and_a_wrong_suffix_are_refused(loop_fmus, tmp_path):
    with pytest.raises(BuildError, match="expected GrindingController"):
        write_ssp(tmp_path / "x.ssp", {"controller": loop_fmus["plant"], "plant": loop_fmus["controller"]},
                  **experiment())
    with pytest.raises(BuildError, match="no FMU given for plant"):
        write_ssp(tmp_path / "x.ssp", {"controller": loop_fmus["controller"]}, **experiment())
    with pytest.raises(BuildError, match="must end in .ssp"):
        write_ssp(tmp_path / "x.zip", loop_fmus, **experiment())
