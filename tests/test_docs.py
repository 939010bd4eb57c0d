"""The docs are current, their figures hold, and they cite only what the repository holds.

``docs/generate.py`` writes every generated block and value of README.md and docs/*.md from the spec, the
code's constants, the recorded runs of ``build_tools/data/`` and short runs of the plain-Python loop; the
first test fails when a page is stale. The others rerun what the recorded figures come from (the cases the
findings cite, Table 1 and one robustness run, the first samples of the studies), check the behaviour behind
the figures that are computed from constants, and run the pages' code.
"""
import importlib.util
import json
import math
import re
import struct
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_generator():
    spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


gen = _load_generator()


def test_every_generated_block_and_value_of_every_page_is_current():
    names = []
    for page in gen.pages():
        text = page.read_text(encoding="utf-8")
        names += gen.block_names(text)
        assert gen.render(text) == text, f"{page.relative_to(ROOT)} is stale: run python docs/generate.py"
    assert sorted(names) == sorted(gen.BLOCKS)  # each block stands in one page, once


def test_a_stale_block_and_a_stale_value_are_seen_and_rewritten():
    stale = ("a\n<!-- generated:plant-ports -->\n| old |\n<!-- end:plant-ports -->\n"
             "ω = <!--v:valve.omega_n-->1<!--/v-->\n")
    fresh = gen.render(stale)
    assert "| old |" not in fresh and "`voltage`" in fresh and fresh.startswith("a\n")
    assert fresh.endswith(f"ω = <!--v:valve.omega_n-->{math.sqrt(gen._plant('c')):g}<!--/v-->\n")
    with pytest.raises(KeyError):
        gen.render("<!--v:no.such_value-->1<!--/v-->")


# --------------------------------------------------------------------------- what the repository cites

_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return {_slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, re.M)}


def _markdown_files() -> list[Path]:
    return [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "build_tools" / "data" / "README.md",
            ROOT / "tests" / "mutation" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_every_relative_link_of_the_docs_resolves_to_a_file_and_a_heading():
    for page in _markdown_files():
        for target in _LINK.findall(page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue  # a web address
            file, _, anchor = target.partition("#")
            path = (page.parent / file).resolve() if file else page
            assert path.is_file(), f"{page.relative_to(ROOT)}: {target} does not exist"
            if anchor:
                assert anchor in _anchors(path), f"{page.relative_to(ROOT)}: {target} has no such heading"


def test_no_file_cites_a_design_document_outside_the_repository():
    cited = ("SYSTEM" + ".md", "FMI-" + "NOTES")  # spelled apart, so that this file does not cite them
    skip = {".git", ".venv", "out", "build", "dist", "__pycache__", ".pytest_cache", ".ruff_cache"}
    tops = [p for p in ROOT.iterdir() if p.name not in skip and not p.name.endswith(".egg-info")]
    for path in (f for top in tops for f in ([top] if top.is_file() else top.rglob("*"))):
        if not path.is_file() or skip & set(path.relative_to(ROOT).parts):
            continue
        if path.suffix not in (".md", ".py", ".c", ".h", ".toml", ".txt", ".in", ".sh", ".json", ".csv") \
                and path.name != "run":
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        for name in cited:
            assert name not in text, f"{path.relative_to(ROOT)} cites {name}"


def test_the_readme_keeps_the_main_and_the_test_command_blocks_ci_reads():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    for marker in ("<!-- main-command -->", "<!-- test-command -->"):
        (block,) = re.findall(re.escape(marker) + r"\n```bash\n(.+?)\n```", text)
        assert block.startswith("python3 -m venv .venv && .venv/bin/pip install "), marker
    assert "](docs/step.png)" in text


def test_the_readme_figure_is_what_the_docs_script_draws(tmp_path):
    """``draw_figure`` reruns ``grindfmu run --case step`` (here on the plain-Python loop) and copies its PNG: the
    committed figure has the same size."""
    def size(path):
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
        return struct.unpack(">II", data[16:24])
    fresh = gen.draw_figure(tmp_path / "step.png", engine="python")
    assert size(fresh) == size(gen.FIGURE)


# --------------------------------------------------------------------------- the command line

def test_the_cli_page_lists_every_option_of_every_command():
    from grindfmu.build_tools.cli import build_parser
    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    commands = gen._subcommands(build_parser())
    assert len(commands) >= 10
    for name, _, parser in commands:
        section = text[text.index(f"### grindfmu {name}\n"):]
        section = section[:section.find("\n### ", 1)] if "\n### " in section[1:] else section
        for action in parser._actions:
            if action.dest != "help":
                assert f"| `{gen._option(action)}` |" in section, (name, action.dest)


def test_the_counts_the_experiments_help_states_are_the_code_s():
    """The help strings of ``experiments`` (generated into docs/cli.md) name the cases and the robustness runs."""
    from grindfmu.build_tools.cli import build_parser
    counts = gen._experiments_counts()
    commands = {name: (text, parser) for name, text, parser in gen._subcommands(build_parser())}
    text, parser = commands["experiments"]
    assert re.search(r"run the (\d+) cases", text).group(1) == str(counts["cases"]) == "5"
    (no_ident,) = [a.help for a in parser._actions if a.dest == "no_identification"]
    cylinders, seeds = re.search(r"over (\d+) generated cylinders x (\d+) training seeds", no_ident).groups()
    assert (int(cylinders), int(seeds)) == (counts["cylinders"], counts["seeds"])


# --------------------------------------------------------------------------- figures from constants: the behaviour

def test_the_documented_start_pressure_is_the_equilibrium_the_plant_starts_at():
    from grindfmu.fmu_src.plant.model import PneumaticPlantModel
    plant = PneumaticPlantModel()
    plant.reset(angle=0.0)
    assert gen.value("plant.start_pressure") == f"{plant.pressure:.3f}"


def test_the_valve_steps_as_the_second_order_system_of_the_documented_natural_frequency_and_damping():
    """A 1 V step of the valve from rest: its overshoot and peak time are those of omega_n and zeta."""
    from grindfmu.fmu_src.plant.model import PneumaticPlantModel
    omega, zeta, gain = (float(gen.value(f"valve.{k}")) for k in ("omega_n", "zeta", "gain"))
    plant = PneumaticPlantModel()
    p0 = plant.pressure
    u = p0 / gain + 1.0
    h, times, pressures = 1e-4, [], []
    for k in range(1, 8001):  # 0.8 s: the oscillation decays as exp(-zeta omega t)
        plant.step(h, u)
        times.append(k * h)
        pressures.append(plant.pressure)
    peak = max(range(len(pressures)), key=pressures.__getitem__)
    overshoot = (pressures[peak] - p0) / gain - 1.0
    assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta)), rel=1e-3)
    assert times[peak] == pytest.approx(math.pi / (omega * math.sqrt(1 - zeta * zeta)), abs=2e-4)
    assert pressures[-1] == pytest.approx(p0 + gain, abs=1e-6)


def test_the_smooth_cases_references_stay_below_the_stated_rate_well_inside_the_proxy_s_limit():
    from grindfmu.fmu_src.controller.trackers import TrackerParams
    bound = float(gen.value("tracker.smooth_rate"))
    assert bound - 1.0 < gen.smooth_reference_rate() <= bound < TrackerParams().rate_limit


def test_a_more_sensitive_valve_makes_the_pressure_overshoot_more():
    runs = gen.quick_runs()
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    design = run_case("step", "psmc", SimulationSettings(engine="python"), paper=True).metrics["pressure_overshoot_pct"]
    over = [runs[f"valve {k}"].metrics["pressure_overshoot_pct"] for k in gen.SENSITIVE_VALVES]
    assert design < over[0] < over[1]


def test_at_the_start_values_the_step_ends_within_the_trim_s_dead_band_however_the_reference_arrives():
    """The claims of docs/other-tools.md under its table of reference shapes: at the start values every way settles
    within the dead band; in the paper's configuration a step ends alike whichever sample it arrives on."""
    from grindfmu.build_tools.experiments.cases import STEP_FORCE
    runs = gen.reference_runs()
    ends = [force for (config, _), force in runs.items() if config == "fmu"]
    assert len(ends) == len(gen.REFERENCE_SHAPES)
    dead = gen.start_values()["controller"]["force_trim_deadband"]
    assert max(abs(f - STEP_FORCE) for f in ends) <= 1.2 * dead
    # open loop in force, a step that arrives one sample later runs the same course one sample later (its end at
    # 2 s differs by the last millisecond's drift, micronewtons); a ramp ends higher by more than a newton
    from grindfmu.build_tools.experiments.cases import Case
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    late, held = (run_case(Case(name, name, 2.0, gen.REFERENCE_SHAPES[name]), settings=SimulationSettings(
        engine="python"), controller_values=gen.paper_start_values()["controller"]).series["force"]
        for name in ("step at t > 0", "40 N from t = 0"))
    assert late[0] == held[0] and late[1:] == pytest.approx(held[:-1], rel=1e-12, abs=1e-12)
    assert late[-1] == runs[("paper", "step at t > 0")] and held[-1] == runs[("paper", "40 N from t = 0")]
    assert runs[("paper", "0.2 s ramp from t = 0")] > held[-1] + 1.0


def test_the_robustness_study_draws_every_parameter_within_the_stated_tolerance_of_its_default():
    robust, gain = gen._study_files()
    t = gen.robustness_tolerance(robust)
    for p in robust.parameters:  # the tolerance is resolved into the bounds start x (1 -+ t)
        assert p.component == "plant" and p.distribution == "uniform", p.name
        start = p.variable.start
        assert (p.opts["low"], p.opts["high"]) == pytest.approx((start * (1 - t), start * (1 + t)), rel=1e-12), p.name
    assert [p.name for p in gain.grid] == ["controller.lambda", "controller.kp"]


def test_a_sweep_sends_about_the_stated_number_of_batches_per_worker_within_the_stated_sizes():
    from grindfmu.build_tools.sweep.run import default_batch_size
    per_worker, low, high = (int(gen.value(f"sweep.{k}")) for k in ("tasks_per_worker", "batch_min", "batch_max"))
    for workers in (1, 2, 8):
        for n in range(4 * workers, 1000, 7):
            assert low <= default_batch_size(n, workers) <= high
        for n in (16 * workers, 40 * workers, 64 * workers):  # beyond, the batches stay at the most
            assert n / (default_batch_size(n, workers) * workers) == pytest.approx(per_worker, rel=0.25)


# --------------------------------------------------------------------------- the pages' code

def test_the_fmpy_master_of_the_docs_gives_the_series_of_grindfmu_run_at_the_start_values(fmus, tmp_path):
    """Run the page's FMU2Slave script on freshly built FMUs: its end force is the fmpy master's, bit for bit."""
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    page = (ROOT / "docs" / "other-tools.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"<!-- generated:fmpy-master -->\n```python\n(.*?)```\n<!-- end:fmpy-master -->", page, re.S)
    folder = Path(fmus["controller"]).parent
    assert code.count('FMU_DIR = "out/fmus"') == 1
    namespace = {"__name__": "docs_fmpy_master"}
    exec(compile(code.replace('FMU_DIR = "out/fmus"', f"FMU_DIR = {str(folder)!r}"), "other-tools.md", "exec"),
         namespace)
    reference = run_case("step", settings=SimulationSettings(engine="python"))
    assert namespace["force"] == reference.series["force"][-1]
    assert abs(namespace["force"] - 40.0) < 0.5


# --------------------------------------------------------------------------- the recorded figures, rerun

@pytest.mark.slow
def test_the_findings_are_what_the_cases_give_now_at_the_precision_they_are_stated():
    """Rerun every case the findings cite (the plain-Python loop gives the FMU loop's series bit for bit,
    tests/test_runner.py) and render them as the pages do: each figure must agree to its last digit."""
    from grindfmu.build_tools.cosim.variants import plant_variant
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.build_tools.report.experiments_report import (
        ROBUST_PROPERTIES,
        ROBUST_SPREAD,
        experiment_jobs,
        summary,
    )
    shipped = json.loads(gen.FINDINGS.read_text(encoding="utf-8"))
    cited = {"psmc", "pid", "pd", "psmc + trim", "psmc + noise", "psmc + trim + noise", "pid + noise", "pd + noise",
             "psmc no angle", "variant 0", "variant 0 + trim",  # the variants 1 to 7: the next test
             "classic_psmc"}  # the model page's figures of the classic PSMC
    settings = SimulationSettings(engine="python")
    plants = [plant_variant(0, spread=ROBUST_SPREAD, properties=ROBUST_PROPERTIES)]
    runs = {key: run_case(kwargs.pop("case"), kwargs.pop("tracker"), settings, **kwargs)
            for key, kwargs in experiment_jobs(plants) if key[1] in cited}
    fresh = summary(runs)
    for render in (gen.experiment2_findings, gen.findings_notes, gen.classic_psmc, gen.readme_step):
        assert render({**shipped, **fresh}) == render(shipped), render.__name__
    for key, metrics in fresh.items():  # every cited metric, not only the pages' choice of them
        for name, value in metrics.items():
            assert value == pytest.approx(shipped[key][name], rel=1e-9, abs=1e-12) if value is not None \
                else shipped[key][name] is None, (key, name)


@pytest.mark.slow
@pytest.mark.parametrize("k", range(1, 8))
def test_every_plant_variant_the_findings_take_their_maxima_from_gives_the_shipped_metrics_now(k):
    """The variants' sentence of the findings states maxima over the 8 variants (the pressure overshoot, the RMS
    ratio, the trim's chirp error): variant 0 is rerun above, each other one here, every metric to 1e-9."""
    from grindfmu.build_tools.cosim.variants import plant_variant
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.build_tools.report.experiments_report import (
        ROBUST_PROPERTIES,
        ROBUST_SPREAD,
        experiment_jobs,
        summary,
    )
    shipped = json.loads(gen.FINDINGS.read_text(encoding="utf-8"))
    plants = [{}] * k + [plant_variant(k, spread=ROBUST_SPREAD, properties=ROBUST_PROPERTIES)]
    jobs = [(key, kwargs) for key, kwargs in experiment_jobs(plants) if key[1].startswith(f"variant {k}")]
    assert len(jobs) == 4
    fresh = summary({key: run_case(kwargs.pop("case"), kwargs.pop("tracker"), SimulationSettings(engine="python"),
                                   **kwargs) for key, kwargs in jobs})
    for key, metrics in fresh.items():
        for name, value in metrics.items():
            assert value == pytest.approx(shipped[key][name], rel=1e-9, abs=1e-12) if value is not None \
                else shipped[key][name] is None, (key, name)


@pytest.mark.slow
def test_table1_is_what_the_fits_give_now_within_the_spread_measured_across_machines():
    """Refit Table 1 on the design cylinder and one run of its robustness table (variant 0, seed 0): the search
    chooses the same settings, and every RMSE agrees with the shipped one within FIT_SPREAD_BAR, the largest spread
    of a fitted RMSE across OpenBLAS's kernels and numpy's SIMD levels (tests/identification_spread.py). The docs
    state them to 0.1 mbar, so a figure it states moves only if it sits that close to a rounding boundary, which
    the last assertion rules out for every figure it renders. The fit times are a measurement of the recorded run,
    not tested; the other 15 robustness runs are taken as shipped (they are the same fitter on other records)."""
    from grindfmu.build_tools.identification.table1 import FIT_SPREAD_BAR, table1
    from grindfmu.build_tools.report.identification_report import EXPERIMENT1, robustness
    shipped = json.loads(gen.FINDINGS.read_text(encoding="utf-8"))[EXPERIMENT1]
    t1 = shipped["table1"]
    fresh = table1(seed=0, progress=False)
    assert json.loads(json.dumps(fresh["settings"])) == t1["settings"]  # the search chose the same models
    for record, row in fresh["rmse"].items():
        for kind, value in row.items():
            assert value == pytest.approx(t1["rmse"][record][kind], abs=FIT_SPREAD_BAR), (record, kind)
    for kind, regret in fresh["regret"].items():
        for key in ("chosen_bar", "oracle_bar"):
            assert regret[key] == pytest.approx(t1["regret"][kind][key], abs=FIT_SPREAD_BAR), (kind, key)
    run = robustness([0], [0], progress=False)["runs"][0]
    first = shipped["robustness"]["runs"][0]
    assert (first["variant"], first["seed"], first["settings"]) == (0, 0, json.loads(json.dumps(run["settings"])))
    for case, rmse in run["rmse"].items():
        for kind, value in rmse.items():
            assert value == pytest.approx(first["rmse"][case][kind], abs=FIT_SPREAD_BAR), (case, kind)
    # every RMSE the identification page renders (to 4 decimals) is further than the spread from a rounding boundary
    stated = [v for row in t1["rmse"].values() for v in row.values()] + [
        v for r in shipped["hidden_ablation"].values() for v in r.values()]
    for value in stated:
        assert abs((value * 1e4) % 1.0 - 0.5) > FIT_SPREAD_BAR * 1e4, value


def test_the_shipped_studies_tables_are_what_the_sweeps_give_now(tmp_path):
    """The first 8 samples of the robustness study, rerun in process on the plain-Python loop (bit for bit the
    fmu engine's, and a sample does not depend on --samples), equal the shipped table's rows; the gain map's
    point at the defaults is the experiments' PSMC with the trim on, run for run."""
    from grindfmu.build_tools.sweep.run import read_results, run_sweep
    shipped = read_results(gen.STUDY_RESULTS["sweep_robustness.toml"])
    sweep, _ = gen._study_files()
    out = run_sweep(sweep.replace(samples=8), tmp_path, engine="python", scheduler="synchronous", progress=False,
                    table_format="csv")
    fresh = read_results(out.results)
    assert [r["sample"] for r in fresh] == list(range(8))
    for row in fresh:
        for name in (*(p.name for p in sweep.parameters), *sweep.metrics):
            assert row[name] == pytest.approx(shipped[row["sample"]][name], rel=1e-9, abs=1e-12, nan_ok=True), name
    runs = json.loads(gen.FINDINGS.read_text(encoding="utf-8"))
    starts = gen.start_values()["controller"]
    (default,) = [r for r in read_results(gen.STUDY_RESULTS["sweep_gain_map.toml"])
                  if r["controller.lambda"] == pytest.approx(starts["lambda"])
                  and r["controller.kp"] == pytest.approx(starts["kp"])]
    for name, value in default.items():
        if name.startswith(("step.", "chirp.")):
            case, metric = name.split(".", 1)
            assert value == pytest.approx(runs[f"{case}/psmc + trim"][metric], rel=1e-9), name
