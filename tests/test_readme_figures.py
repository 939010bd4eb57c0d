"""The README's figures outside its generated sections, each checked at the precision the README states it.

Each test finds the sentence in README.md (whitespace folded, so line breaks do not matter), reads the
figure from it and compares it with what the code, a short run or the shipped ``summary.json`` gives,
formatted as the README formats it. The generated sections are tests/test_readme.py's.
"""
import json
import math
import re

import pytest

from grindfmu.build_tools.readme import FINDINGS, README

TEXT = " ".join(README.read_text(encoding="utf-8").split())
SHIPPED = json.loads(FINDINGS.read_text(encoding="utf-8"))


def stated(pattern: str) -> tuple[str, ...]:
    """The groups of the one place in the README that matches ``pattern`` (whitespace folded)."""
    found = re.findall(pattern, TEXT)
    assert len(found) == 1, f"{pattern!r} matches {len(found)} times in README.md"
    return found[0] if isinstance(found[0], tuple) else (found[0],)


def test_the_valve_figures_are_those_of_the_default_coefficients():
    from grindfmu.fmu_src.plant.model import PlantParams
    P = PlantParams()
    w, zeta, gain, low, high = stated(r"\(ω_n = (\S+) rad/s, ζ = (\S+), gain (\S+) bar/V, (\S+)–(\S+) bar\)")
    assert (float(w), float(zeta), float(gain)) == (math.sqrt(P.c), P.b / (2.0 * math.sqrt(P.c)), P.a / P.c)
    assert (float(low), float(high)) == (P.p_min, P.p_supply)


def test_the_stated_start_pressure_is_the_equilibrium_of_the_default_plant():
    from grindfmu.fmu_src.plant.model import PlantParams, PneumaticPlantModel
    P = PlantParams()
    plant = PneumaticPlantModel()
    plant.reset(angle=0.0)
    (p0,) = stated(r"\(([\d.]+) bar at angle 0\)")
    assert p0 == f"{plant.pressure:.3f}" == f"{(P.f_0 - (P.m0 + P.m_l) * P.g) / P.area / 1e5:.3f}"


def test_the_classic_psmc_figures_are_the_shipped_runs():
    rise_classic, rise_psmc, rms_classic, rms_psmc = stated(
        r"its force rises \(10–90 %\) in (\d+) ms, against the 2-DOF PSMC's (\d+) ms, and on the chirp its RMS "
        r"pressure error is ([\d.]+) bar, against ([\d.]+) bar")
    assert rise_classic == f"{SHIPPED['step/classic_psmc']['rise_time_s'] * 1e3:.0f}"
    assert rise_psmc == f"{SHIPPED['step/psmc']['rise_time_s'] * 1e3:.0f}"
    assert rms_classic == f"{SHIPPED['chirp/classic_psmc']['rms_pressure_error_bar']:.3f}"
    assert rms_psmc == f"{SHIPPED['chirp/psmc']['rms_pressure_error_bar']:.4f}"


def test_the_chirp_errors_of_the_trim_paragraph_are_the_shipped_runs():
    on, off, on_again = stated(r"\*\*The chirp's trim-on error\*\* \(([\d.]+) N\).*?\(([\d.]+) N without the trim, "
                               r"([\d.]+) N with it\)")
    assert on == on_again == f"{SHIPPED['chirp/psmc + trim']['max_abs_force_error_N']:.2f}"
    assert off == f"{SHIPPED['chirp/psmc']['max_abs_force_error_N']:.2f}"


@pytest.fixture(scope="module")
def sensitive_valves():
    """The 40 N step with the default PSMC on valves 10 and 20 % more sensitive than the controller assumes."""
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.fmu_src.plant.model import PlantParams
    settings = SimulationSettings(engine="python")
    return {k: run_case("step", "psmc", settings, plant_values={"a": PlantParams().a * (1.0 + k / 100)}).metrics
            for k in (10, 20)}


def test_a_more_sensitive_valve_overshoots_by_the_stated_figures(sensitive_valves):
    p10, f10 = stated(r"a valve 10 % more sensitive than `valve_gain` makes the pressure overshoot by ([\d.]+) % "
                      r"\(the force by ([\d.]+) %\)")
    assert p10 == f"{sensitive_valves[10]['pressure_overshoot_pct']:.1f}"
    assert f10 == f"{sensitive_valves[10]['force_overshoot_pct']:.2f}"
    s10, s20 = stated(r"a valve 10 % more sensitive than `valve_gain` gives ([\d.]+) % pressure overshoot, "
                      r"20 % gives ([\d.]+) %")
    assert s10 == p10 and s20 == f"{sensitive_valves[20]['pressure_overshoot_pct']:.1f}"


def test_the_references_of_the_smooth_cases_stay_below_the_stated_rate_well_inside_the_proxy_s_limit():
    from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
    from grindfmu.fmu_src.controller.trackers import TrackerParams
    (bound,) = stated(r"\(at most (\d+) bar/s after their first 0\.5 s\) pass unchanged")
    settings = SimulationSettings(engine="python")
    fastest = 0.0
    for case in ("chirp", "multisine", "tilt"):
        s = run_case(case, "psmc", settings).series
        t, p = s["time"], s["pressure_ref"]
        fastest = max(fastest, max(abs(p[k + 1] - p[k]) / (t[k + 1] - t[k]) for k in range(len(t) - 1)
                                   if t[k] >= 0.5))
    assert float(bound) - 1.0 < fastest <= float(bound) < TrackerParams().rate_limit


def test_the_counts_of_the_experiments_command_are_the_code_s():
    import inspect

    from grindfmu.build_tools.report.experiments_report import run_experiments
    from grindfmu.build_tools.report.identification_report import SEEDS, VARIANTS
    (variants,) = stated(r"N = (\d+) seeded plant variants")
    assert int(variants) == inspect.signature(run_experiments).parameters["variants"].default
    cylinders, seeds = stated(r"its robustness table over (\d+) generated cylinders × (\d+) training seeds")
    assert (int(cylinders), int(seeds)) == (len(VARIANTS), len(SEEDS))
    from grindfmu.build_tools.experiments.cases import CASES
    from grindfmu.fmu_src.controller.trackers import TRACKERS
    (cases,) = stated(r"the (\d+) cases with the four trackers")
    assert int(cases) == len(CASES) == 5 and len(TRACKERS) == 4
    # the FMI 3.0 and the C twins' comparisons run over every case (tests/test_fmi3.py, tests/test_c_twin.py)
    assert stated(r"FMI 2\.0 twin \(`tests/test_fmi3.py`, all (\w+) cases") == ("five",)
    assert stated(r"Over the (\w+) cases of Experiment 2, the C") == ("five",)
    (fits,) = stated(r"Experiment 1 alone is (\d+) fits")
    assert int(fits) == 3 * (1 + len(VARIANTS) * len(SEEDS))  # three models on the design cylinder and each run


def test_the_shipped_studies_are_as_the_readme_describes_them():
    from grindfmu.build_tools.sweep.file import read_sweep
    from grindfmu.build_tools.sweep.report import EXAMPLES
    robust = read_sweep(EXAMPLES / "sweep_robustness.toml")
    words = {"twelve": 12}
    (count,) = stated(r"with (\w+) plant parameters \(area")
    (tolerance,) = stated(r"drawn uniformly within ±(\d+) % of their defaults")
    assert len(robust.parameters) == words[count]
    t = int(tolerance) / 100
    for p in robust.parameters:  # the tolerance is resolved into the bounds start x (1 -+ t)
        assert p.component == "plant" and p.distribution == "uniform", p.name
        start = p.variable.start
        assert (p.opts["low"], p.opts["high"]) == pytest.approx((start * (1 - t), start * (1 + t)), rel=1e-12), p.name
    (samples,) = stated(r"\*\*Robustness, (\d+) cylinders\.\*\*")
    assert robust.samples == int(samples)
    gain = read_sweep(EXAMPLES / "sweep_gain_map.toml")
    rows, cols = stated(r"`examples/sweep_gain_map.toml`: a (\d+) × (\d+) grid")
    assert [p.name for p in gain.grid] == ["controller.lambda", "controller.kp"]
    assert [len(p.values) for p in gain.grid] == [int(rows), int(cols)]


def test_every_gain_the_model_section_quotes_is_the_controller_s_default_or_the_force_trim_s():
    """`name` = value [unit] in the model section: the FMU's start value, or ``--force-trim``'s setting."""
    from grindfmu.build_tools.experiments.run import FORCE_TRIM
    from grindfmu.fmu_src.controller.interface import CONTROLLER
    text = TEXT[TEXT.index("## The model"):TEXT.index("## Layout")]
    shipped = {**{v.name: v.start for v in CONTROLLER.variables if v.causality == "parameter"}, **FORCE_TRIM}
    quoted = re.findall(r"`(\w+)` = (\d+(?:\.\d+)?)( ms)?", text)
    assert len(quoted) >= 20  # the trackers' gains, the lead, the guide friction and the trim
    for name, value, ms in quoted:
        assert float(value) * (1e-3 if ms else 1.0) == pytest.approx(shipped[name], rel=1e-12), name


def test_the_design_facts_of_the_identification_and_the_runtime_are_the_code_s():
    from pathlib import Path

    import grindfmu.fmu_src.runtime
    from grindfmu.build_tools.identification import recording
    from grindfmu.build_tools.identification import training_record as record
    from grindfmu.build_tools.identification.recording import force_range
    from grindfmu.build_tools.identification.search import HIDDEN_RIDGES, RIDGES, candidates
    from grindfmu.fmu_src.plant.model import PlantParams
    low, high = stated(r"from the design cylinder's force range, −(\d+) to (\d+) N, to this cylinder's")
    assert force_range(PlantParams()) == pytest.approx((-float(low), float(high)), abs=1e-9)
    rate, first, last, level = stated(r"(\w+) rate units,\s+leaky memories of the input rate with time constants "
                                      r"of (\d+) to (\d+) ms .*? and (\w+)\s+level units")
    words = {"three": 3, "eight": 8}
    assert (words[rate], words[level]) == (len(record.RATE_TIME_CONSTANTS), len(record.LEVEL_BIASES))
    assert (float(first), float(last)) == pytest.approx((1e3 * record.RATE_TIME_CONSTANTS[0],
                                                         1e3 * record.RATE_TIME_CONSTANTS[-1]))
    folds, block = stated(r"scored by (\d+)-fold\s+validation on the training record: the folds are (\d+) s blocks")
    assert (int(folds), float(block)) == (record.FOLDS, record.FOLD_BLOCK)
    lo, hi, ops, centres = stated(r"the ridge of the RBF-PI's weights \((\S+) to\s+(\S+)\).*?the number of "
                                  r"operators \((\d+)\) and of rate centres \((\d+)\)")
    assert (float(lo), float(hi)) == (min(RIDGES), max(RIDGES)) and len(HIDDEN_RIDGES) == 1
    assert {(c["n_operators"], c["n_centers"]) for c in candidates("drnn-pi")} == {(int(ops), int(centres))}
    (rate_max,) = stated(r"one fast segment sweeps the whole force range at up to (\d+) N/s")
    assert float(rate_max) == recording.TRAIN_RATE_MAX and recording.TRAIN_ENVELOPE
    (pool,) = stated(r"a fixed pool of (\d+) FMU states per instance")
    header = (Path(grindfmu.fmu_src.runtime.__file__).parent / "framework.h").read_text(encoding="utf-8")
    assert re.search(r"#define MAX_FMU_STATES (\d+)", header).group(1) == pool


def test_the_batching_and_the_retries_of_a_sweep_are_as_stated():
    import inspect

    from grindfmu.build_tools.sweep.run import default_batch_size, run_sweep
    per_worker, low, high = stated(r"in batches \(about (\w+) per worker, (\d+) to (\d+) samples each\)")
    assert per_worker == "four"
    for workers in (1, 2, 8):
        for n in range(4 * workers, 400):
            assert int(low) <= default_batch_size(n, workers) <= int(high)
        for n in (16 * workers, 40 * workers, 64 * workers):
            assert n / (default_batch_size(n, workers) * workers) == pytest.approx(4.0, rel=0.25)
    (retries,) = stated(r"at most `--retries` \((\d+)\) more times")
    assert inspect.signature(run_sweep).parameters["retries"].default == int(retries)


def test_the_step_tolerance_reliability_md_states_is_the_controller_s():
    from grindfmu.fmu_src.controller.slave import STEP_TOLERANCE
    text = " ".join((README.parent / "RELIABILITY.md").read_text(encoding="utf-8").split())
    (tolerance,) = re.findall(r"not a multiple of `T` \(relative tolerance ([\de.-]+)\)", text)
    assert float(tolerance) == STEP_TOLERANCE


def test_the_metric_definitions_the_readme_states_are_the_code_s():
    from grindfmu.build_tools.experiments import metrics as M
    band, = stated(r"`settling_time_s` \(into ±(\S+) % of the reference's change")
    kick, later = stated(r"from a sample of the step's first (\S+) ms to the sample (\S+) ms later")
    skip, turn = stated(r"`voltage_reversals_per_s` \(after (\S+) s; a reversal is a turn by more than (\S+) V\)")
    p_band, = stated(r"until \|p − p_ref\| stays within (\S+) bar\)")
    f_band, = stated(r"`force_recovery_time_s` \(until \|F − F_ref\| stays within (\S+) N\)")
    assert float(band) / 100 == M.SETTLING_BAND
    assert float(kick) / 1e3 == float(later) / 1e3 == M.KICK_WINDOW_S
    assert (float(skip), float(turn)) == (M.DEFAULT_SKIP_S, M.REVERSAL_THRESHOLD_V)
    assert (float(p_band), float(f_band)) == (M.PRESSURE_RECOVERY_BAND_BAR, M.FORCE_RECOVERY_BAND_N)


def test_the_psmc_tuning_rule_s_constraints_are_the_code_s():
    from grindfmu.build_tools.experiments import tuning as T
    L = T.PSMC_LIMITS
    found = stated(r"pressure overshoot ≤ (\S+) % \(≤ (\S+) % on every corner\), force overshoot ≤ (\S+) %, a fall of "
                   r"the force after its rise ≤ (\S+) % \(2 N\), voltage kick ≤ (\S+) V, force rise ≤ (\S+)× the PD's, "
                   r"pressure recovery after the valve sag ≤ (\S+) s, and each corner's RMS pressure error within "
                   r"(\S+)× the design plant's")
    assert tuple(map(float, found)) == (L["pressure_overshoot_pct"], L["corner_overshoot_pct"],
                                        L["force_overshoot_pct"], T.PSMC_FORCE_DIP_PCT, L["voltage_kick_V"],
                                        L["rise_vs_pd"], L["pressure_recovery_time_s"], L["corner_rms_ratio"])
    tv, tv_noise = stated(r"for at most (\S+)× \((\S+)× with noise\) the voltage's total variation")
    assert (float(tv), float(tv_noise)) == (T.TRIM_TV_RATIO, T.TRIM_TV_RATIO_NOISE)
