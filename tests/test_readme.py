"""The README's generated sections are current: the port and parameter tables from the spec, the findings
of Experiments 1 and 2 from the shipped summary.json (rerun here: the cited cases, Table 1 and one robustness
run), the shipped studies' from their results tables and the sweep's speed from a recorded benchmark."""
import pytest

from grindfmu.build_tools.readme import README, SECTIONS, render, section_names


def test_every_generated_section_of_the_readme_is_current():
    text = README.read_text(encoding="utf-8")
    assert sorted(section_names(text)) == sorted(SECTIONS)  # each section stands in the README once
    assert render(text) == text, "README.md is stale: run python -m grindfmu.build_tools.readme"


def test_a_stale_section_is_seen_and_rewritten():
    stale = "a\n<!-- generated:plant-ports -->\n| old |\n<!-- end:plant-ports -->\nb\n"
    fresh = render(stale)
    assert "| old |" not in fresh and "`voltage`" in fresh and fresh.startswith("a\n") and fresh.endswith("b\n")


def test_the_readme_findings_are_what_the_cases_give_now_at_the_precision_they_are_stated():
    """Rerun every case the findings cite (the plain-Python loop gives the FMU loop's series bit for bit,
    tests/test_runner.py) and render them as the README does: each figure must agree to its last digit."""
    import json

    from grindfmu.build_tools.experiments.plant_variants import plant_variant
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.build_tools.readme import FINDINGS
    from grindfmu.build_tools.report.experiments_report import (
        ROBUST_PROPERTIES,
        ROBUST_SPREAD,
        experiment_jobs,
        readme_findings,
        summary,
    )
    shipped = json.loads(FINDINGS.read_text(encoding="utf-8"))
    cited = {"psmc", "pid", "pd", "psmc + trim", "psmc + noise", "psmc + trim + noise", "pid + noise", "pd + noise",
             "psmc no angle", "variant 0", "variant 0 + trim",  # the variants 1 to 7 are taken as shipped
             "classic_psmc"}  # the model section's figures of the classic PSMC (tests/test_readme_figures.py)
    settings = SimulationSettings(engine="python")
    plants = [plant_variant(0, spread=ROBUST_SPREAD, properties=ROBUST_PROPERTIES)]
    runs = {key: run_case(kwargs.pop("case"), kwargs.pop("tracker"), settings, **kwargs)
            for key, kwargs in experiment_jobs(plants) if key[1] in cited}
    fresh = summary(runs)
    assert readme_findings({**shipped, **fresh}) == readme_findings(shipped)
    for key, metrics in fresh.items():  # every cited metric, not only the README's choice of them
        for name, value in metrics.items():
            assert value == pytest.approx(shipped[key][name], rel=1e-9, abs=1e-12) if value is not None \
                else shipped[key][name] is None, (key, name)


@pytest.mark.slow
def test_table1_is_what_the_fits_give_now_within_the_spread_measured_across_machines():
    """Refit Table 1 on the design cylinder and one run of its robustness table (variant 0, seed 0): the search
    chooses the same settings, and every RMSE agrees with the shipped one within FIT_SPREAD_BAR, the largest spread
    of a fitted RMSE across OpenBLAS's kernels and numpy's SIMD levels (tests/identification_spread.py). The README
    states them to 0.1 mbar, so a figure it states moves only if it sits that close to a rounding boundary, which
    the last assertion rules out for every figure it renders. The fit times are a measurement of the recorded run,
    not tested; the other 15 robustness runs are taken as shipped (they are the same fitter on other records)."""
    import json

    from grindfmu.build_tools.identification.table1 import FIT_SPREAD_BAR, table1
    from grindfmu.build_tools.readme import FINDINGS
    from grindfmu.build_tools.report.experiments_report import EXPERIMENT1
    from grindfmu.build_tools.report.identification_report import robustness
    shipped = json.loads(FINDINGS.read_text(encoding="utf-8"))[EXPERIMENT1]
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
    # every RMSE the README renders (to 4 decimals) is further than the spread from a rounding boundary
    stated = [v for row in t1["rmse"].values() for v in row.values()] + [
        v for r in shipped["hidden_ablation"].values() for v in r.values()]
    for value in stated:
        assert abs((value * 1e4) % 1.0 - 0.5) > FIT_SPREAD_BAR * 1e4, value


def test_the_shipped_studies_tables_are_what_the_sweeps_give_now(tmp_path):
    """The first 8 samples of the robustness study, rerun in process on the plain-Python loop (bit for bit the
    fmu engine's, and a sample does not depend on --samples), equal the shipped table's rows; the gain map's
    point at the defaults is the experiments' PSMC with the trim on, run for run."""
    import json

    from grindfmu.build_tools.readme import FINDINGS, STUDY_RESULTS
    from grindfmu.build_tools.sweep.file import read_sweep
    from grindfmu.build_tools.sweep.report import EXAMPLES
    from grindfmu.build_tools.sweep.run import read_results, run_sweep
    shipped = read_results(STUDY_RESULTS["sweep_robustness.toml"])
    sweep = read_sweep(EXAMPLES / "sweep_robustness.toml")
    out = run_sweep(sweep.replace(samples=8), tmp_path, engine="python", scheduler="synchronous", progress=False,
                    report=False, table_format="csv")
    fresh = read_results(out.results)
    assert [r["sample"] for r in fresh] == list(range(8))
    for row in fresh:
        for name in (*(p.name for p in sweep.parameters), *sweep.metrics):
            assert row[name] == pytest.approx(shipped[row["sample"]][name], rel=1e-9, abs=1e-12, nan_ok=True), name
    runs = json.loads(FINDINGS.read_text(encoding="utf-8"))
    (default,) = [r for r in read_results(STUDY_RESULTS["sweep_gain_map.toml"])
                  if r["controller.lambda"] == pytest.approx(0.03) and r["controller.kp"] == pytest.approx(15.0)]
    for name, value in default.items():
        if name.startswith(("step.", "chirp.")):
            case, metric = name.split(".", 1)
            assert value == pytest.approx(runs[f"{case}/psmc + trim"][metric], rel=1e-9), name
