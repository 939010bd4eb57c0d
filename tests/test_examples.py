"""The scripts in examples/: each imports, runs ``main(show_plot=False)`` and returns sensible numbers."""
import ast
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.experiments.cases import get_case

pytestmark = pytest.mark.integration
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SCRIPTS = sorted(p for p in EXAMPLES.glob("*_*.py") if not p.name.startswith("_"))


def load(name: str):
    """Import ``examples/<name>.py`` as a module, without running its ``__main__`` block."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fmu_dir(fmus):
    """The session's freshly built FMUs, run as prebuilt ones."""
    return fmus["controller"].parent


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_each_example_has_a_docstring_a_main_and_a_main_guard(script):
    tree = ast.parse(script.read_text())
    assert ast.get_docstring(tree)
    mains = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
    assert mains and mains[0].args.args[0].arg == "show_plot"
    assert any(isinstance(n, ast.If) and "__main__" in ast.unparse(n.test) for n in tree.body)


def test_the_examples_folder_has_the_three_scripts():
    names = {p.stem for p in SCRIPTS}
    assert names >= {"run_fmpy_master", "simulate_controller_with_csv", "run_ssp_libcosim"}


def test_run_fmpy_master_reproduces_the_project_master(fmu_dir, loop_fmus):
    result = load("run_fmpy_master").main(show_plot=False, fmu_dir=fmu_dir)
    assert abs(result["final_force_N"] - 40.0) <= 0.5  # the FMUs' start values settle the step at 40 N
    assert 1.5 < result["max_pressure_bar"] < 2.5
    reference = cosimulate(loop_fmus, get_case("step").signals, 2.0, step=1e-3)
    assert result["series"]["force"] == reference["force"]


def test_run_fmpy_master_runs_the_fmi3_c_twins_as_they_are(tmp_path):
    """A prebuilt folder of either runtime and FMI version runs; FMI 3.0's doStep returns its output arguments."""
    from grindfmu.build_tools.export.fmus import build_all
    fmus = build_all(tmp_path, runtime="c", fmi_version=3, platforms="host")
    result = load("run_fmpy_master").main(show_plot=False, fmu_dir=tmp_path)
    assert abs(result["final_force_N"] - 40.0) <= 0.5
    reference = cosimulate(fmus, get_case("step").signals, 2.0, step=1e-3)
    assert result["series"]["force"] == reference["force"]


def test_simulate_controller_with_csv_keeps_the_voltage_in_range(fmu_dir, tmp_path):
    example = load("simulate_controller_with_csv")
    result = example.main(show_plot=False, fmu_dir=fmu_dir)
    assert result["samples"] == 1001  # 1 s at the 1 ms output interval, both ends included
    assert 0.0 <= result["voltage_min_V"] <= result["voltage_max_V"] <= 10.0
    assert 0.0 < result["voltage_final_V"] < 10.0
    # the plan for 40 N: the controller model fed the same log gives the same planned pressure at the end
    from grindfmu.fmu_src.registry import MODELS
    table = {name: result["result"][name] for name in ("time", "pressure")}
    model = MODELS["controller"].model()
    log = example.read_inputs(example.write_example_csv(tmp_path / "log.csv"), fmu_dir / "GrindingController.fmu")
    for k in range(len(table["time"]) - 1):
        t = k * 1e-3
        u = {name: float(np.interp(t, log["time"], log[name])) for name in ("force_ref", "pressure", "angle", "force")}
        model.step(u["force_ref"], u["pressure"], u["angle"], u["force"])
    assert result["pressure_ref_final_bar"] == pytest.approx(model.pressure_ref, abs=0.01)
    assert model.pressure_ref > result["result"]["pressure"][-1]  # the log lags the plan: the trim pushes on
    # a user's own file, with a column the FMU does not have, is refused by name
    bad = tmp_path / "bad.csv"
    bad.write_text("time,pressure,presure_typo\n0,0.7,1\n0.1,0.8,1\n")
    with pytest.raises(ValueError, match="presure_typo"):
        example.main(show_plot=False, fmu_dir=fmu_dir, csv_path=bad)


def test_run_ssp_libcosim_reaches_the_step_force(fmu_dir, tmp_path):
    result = load("run_ssp_libcosim").main(show_plot=False, fmu_dir=fmu_dir, ssp_path=tmp_path / "loop.ssp")
    assert abs(result["final_force_N"] - 40.0) <= 0.5  # libcosim, at the FMUs' start values
    assert result["samples"] == 2000
    assert (tmp_path / "loop.ssp").is_file()


def test_the_examples_ship_in_the_package_and_run_as_modules_of_it():
    """Each script imports as grindfmu.examples.NAME (the wheel installs the folder as that package), so
    ``python -m grindfmu.examples.NAME`` runs it; the docs say so."""
    import importlib
    for script in SCRIPTS:
        module = importlib.import_module(f"grindfmu.examples.{script.stem}")
        assert callable(module.main) and f"python -m grindfmu.examples.{script.stem}" in module.__doc__


def test_the_libcosim_example_names_its_extra_in_one_line_when_libcosimpy_is_missing():
    """Without libcosimpy (the masters extra) ``python -m grindfmu.examples.run_ssp_libcosim`` stops with one line
    naming the extra, before it builds or writes anything."""
    import subprocess
    import sys
    code = ("import runpy, sys; sys.modules['libcosimpy'] = None; "  # as if it were not installed
            "runpy.run_module('grindfmu.examples.run_ssp_libcosim', run_name='__main__')")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "pip install 'grindfmu[masters]'" in result.stderr, result.stderr
