"""``grindfmu tune``: the written tuning rules of the trackers, the planner's lead, the force trim and the
reference shaper.

Every default gain of :class:`fmu_src.controller.trackers.TrackerParams`, the planner's
``lead_time``, the force trim's gains and filter and the reference shaper's bounds (the
start values of :class:`fmu_src.controller.planner.PlannerParams`) are the output of
:func:`tune_all`, run with the shipped dRNN-PI planner on the plain-Python closed loop
(whose series equal the FMUs'). Rerun it after the planner is re-identified; the tests
check the properties the rules demand, not the numbers. Rules 1-4 tune the paper's
configuration (the reference not shaped, the force trim off,
:data:`build_tools.experiments.run.PAPER`); rules 5-6 the FMU's own (shaped, the trim on).

The rules, in the order they run (each later stage uses the earlier results; rule 5
runs with the shipped reference shaper, which rule 6 then tunes with rule 5's trim):

1. **PD** (``pd_kp``, ``pd_kd``), on the design plant: the shortest force rise
   time (10-90 %) of the 40 N step among the gains on a grid whose pressure and
   force overshoots are both at most 0.5 % (the paper's PD does not overshoot).
2. **PID** (``pid_kp``, ``pid_ki``, ``pid_kd``): the gains on a grid with the least
   integral of the absolute pressure error over the 40 N step (IAE, the classical
   criterion of a fast loop), taking for each candidate its worst IAE over
   :data:`TUNING_PLANTS` (on the design plant alone the IAE keeps falling as the
   gains grow, up to a loop that only a perfectly known valve tolerates). Its
   derivative gain has the PSMC's grid (at most 0.1 V s/bar). It overshoots, as
   the paper's PID does.
3. **2-DOF PSMC** (``lambda``, ``F``, ``kp``, ``ki``, ``kd``, ``tau_lead``; ``rate_limit``
   is fixed at 100 bar/s by the valve, see :class:`fmu_src.controller.trackers.PSMC`): a
   coarse screen of the step on the design plant finds a start that meets the
   step constraints below, then coordinate descent over a grid per gain (two
   passes) minimizes the worst RMS pressure error of cases 3 and 4 over
   :data:`TUNING_PLANTS`, under constraints
   with margin on the acceptance: on the design plant pressure overshoot
   <= 0.25 %, force overshoot <= 0.5 %, a fall of the force after it first
   reaches 90 % of the step of at most 5 % (2 N), voltage kick <= 0.5 V, force
   rise time <= 0.9 x the PD's and pressure recovery after the valve sag <= 0.2 s; on every
   tuning plant pressure overshoot <= 0.5 % and the RMS pressure error of each
   of cases 3 and 4 within 1.6 x the design plant's.
4. **Planner lead** (``lead_time``): the value on a grid that minimizes the worst
   max |force error| of cases 3 and 4 over the tuning plants with the trim off,
   with the step's force overshoot <= 0.5 % on the design plant.
5. **Force trim** (``force_trim_kp``, ``force_trim_gain``, ``force_filter_time``;
   ``force_trim_band`` 5 N): on a grid, the smallest max |force error| of cases
   3 and 4 on the design plant, without and with sensor noise, each relative to
   its acceptance (2 N and 3 N; the larger of the two counts), with the voltage's
   total variation on those cases at most 1.4 x the trim-off value without sensor
   noise and 1.9 x with it, the step's pressure overshoot <= 0.25 % and force
   overshoot <= 0.5 % (the acceptance of the FMU's start values, 0.5 % and 1 %, with
   margin) and the force recovery after the valve sag <= 0.25 s; ties (within 1 %)
   go to the smaller worst chirp error over the tuning plants. If no candidate meets
   the constraints, the least violating one is returned with its violations.
6. **Reference shaper** (``force_rate_limit``, ``force_time_constant``): on a grid, the
   fastest force rise (10-90 %) of the 40 N step, with the tuned trim on, among the
   candidates that meet the same overshoot bounds on the design plant (pressure <= 0.25 %,
   force <= 0.5 %) and rule 3's voltage kick <= 0.5 V there, and overshoot by at most 1 %
   in pressure and in force on every tuning plant; ties go to the gentler shaper. A faster
   shaper plans a rise the loop cannot follow without the force overshooting, and sweeps
   the planned force's rate through the rate-dependent inverse so fast that the pressure
   reference wiggles and the voltage kicks.

:data:`TUNING_PLANTS` are the design plant and the eight corners of three
groups of properties, each 20 % off: the valve's natural frequency; both line
time constants; seal friction and tool mass. The robustness tests use other
plants: seeded variants with each property drawn within +-20 %. The valve's
static gain is not among them: the feedforward of the holding voltage assumes
``valve_gain``, and a valve 10 % more sensitive than that makes the pressure
(not the force) overshoot by about 0.8 %; with the gain's 20 % corners among the
tuning plants no gains on the grid meet rule 3 (docs/findings.md says more).
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from grindfmu.build_tools.cosim.variants import scaled_plant
from grindfmu.build_tools.experiments.run import SENSOR_NOISE, SimulationSettings, run_case
from grindfmu.fmu_src.controller.planner import PlannerParams
from grindfmu.fmu_src.controller.trackers import TrackerParams

SPREAD = 0.2
#: property groups moved together at the corners of :data:`TUNING_PLANTS`
CORNER_GROUPS = (("valve_omega",), ("tau_fill", "tau_exh"), ("seal_friction", "tool_mass"))


def corner_plants(spread: float = SPREAD) -> list[dict[str, float]]:
    """The 2^3 corners of :data:`CORNER_GROUPS`, each group at ``1 -+ spread`` (plant parameters by FMI name)."""
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(CORNER_GROUPS)):
        factors = {name: 1.0 + s * spread for s, group in zip(signs, CORNER_GROUPS) for name in group}
        out.append(scaled_plant(factors))
    return out


TUNING_PLANTS: list[dict[str, float]] = [{}] + corner_plants()  #: the design plant first


@dataclass(frozen=True)
class Job:
    """One plain-Python run: the metrics are all the tuning needs."""

    case: str
    tracker: str
    controller_values: tuple = ()
    plant_values: tuple = ()
    paper: bool = True  #: the paper's configuration (rules 1-4); False: the FMU's start values (rules 5-6)

    def run(self) -> dict:
        """The run's metrics, and for a step the last time the pressure is outside its settling band."""
        result = run_case(self.case, self.tracker, SimulationSettings(engine="python"), paper=self.paper,
                          controller_values=dict(self.controller_values), plant_values=dict(self.plant_values))
        out = dict(result.metrics)
        if result.case.is_step:
            t = np.asarray(result.series["time"])
            err = np.asarray(result.series["pressure_ref"]) - np.asarray(result.series["pressure"])
            out["pressure_iae"] = float(np.trapezoid(np.abs(err), t))
            force = np.asarray(result.series["force"])
            before = t < min((a for a, _ in result.case.disturbances), default=math.inf)
            out["force_dip_pct"] = dip_pct(force[before])
        return out


def dip_pct(y: np.ndarray) -> float:
    """How far a step response falls back [% of its change] after it first reaches 90 % of the change."""
    progress = (y - y[0]) / (y[-1] - y[0])
    first = int(np.argmax(progress >= 0.9))
    if progress[first] < 0.9:
        return math.nan
    after = progress[first:]
    return float(np.max(np.maximum.accumulate(after) - after) * 100.0)


def job(case: str, tracker: str, values: dict | None = None, plant: dict | None = None, *,
        paper: bool = True, noise: bool = False) -> Job:
    """A :class:`Job` from dicts (sorted into tuples, so that equal jobs compare and hash equal)."""
    plant = {**(plant or {}), **(SENSOR_NOISE if noise else {})}
    return Job(case, tracker, tuple(sorted((values or {}).items())), tuple(sorted(plant.items())), paper)


def _run_job(j: Job) -> dict:
    return j.run()


class Runner:
    """Runs jobs, in parallel worker processes if asked, and remembers every result."""

    def __init__(self, workers: int = 1, progress: bool = True):
        self.workers = workers
        self.progress = progress
        self.cache: dict[Job, dict] = {}
        self.pool = ProcessPoolExecutor(workers) if workers > 1 else None

    def __call__(self, jobs: Sequence[Job], desc: str = "") -> list[dict]:
        todo = [j for j in dict.fromkeys(jobs) if j not in self.cache]
        if todo:
            results = self.pool.map(_run_job, todo) if self.pool else map(_run_job, todo)
            for j, metrics in tqdm(zip(todo, results), total=len(todo), desc=desc, unit="run",
                                   disable=not self.progress, leave=False):
                self.cache[j] = metrics
        return [self.cache[j] for j in jobs]

    def close(self) -> None:
        if self.pool:
            self.pool.shutdown()


def _grid_best(runner: Runner, candidates: Iterable[dict], tracker: str, accept: Callable[[dict], bool],
               desc: str) -> tuple[dict, dict]:
    """The candidate with the shortest force rise time of the step among those ``accept`` takes."""
    candidates = list(candidates)
    metrics = runner([job("step", tracker, c) for c in candidates], desc)
    ok = [(m["rise_time_s"], sorted(c.values()), c, m) for c, m in zip(candidates, metrics)
          if accept(m) and math.isfinite(m["rise_time_s"])]
    if not ok:
        raise RuntimeError(f"no {tracker} gains on the grid meet the rule")
    _, _, best, m = min(ok, key=lambda x: (x[0], x[1]))
    return best, m


def tune_pd(runner: Runner) -> tuple[dict, dict]:
    """Rule 1: the fastest PD with pressure and force overshoot <= 0.5 %."""
    grid = ({"pd_kp": kp, "pd_kd": kd} for kp in np.arange(0.0, 16.01, 1.0) for kd in np.arange(0.0, 0.401, 0.02))
    grid = ({k: round(float(v), 4) for k, v in c.items()} for c in grid)
    return _grid_best(runner, grid, "pd", lambda m: m["pressure_overshoot_pct"] <= 0.5
                      and m["force_overshoot_pct"] <= 0.5, "PD grid")


PID_GRID = {"pid_kp": (4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0),
            "pid_ki": (60.0, 120.0, 160.0, 240.0, 320.0, 480.0),
            "pid_kd": (0.0, 0.01, 0.02, 0.05, 0.1)}


def tune_pid(runner: Runner) -> tuple[dict, dict]:
    """Rule 2: the PID with the least worst IAE of the pressure over the step on the tuning plants."""
    grid = [dict(zip(PID_GRID, values)) for values in itertools.product(*PID_GRID.values())]
    metrics = runner([job("step", "pid", c, plant) for c in grid for plant in TUNING_PLANTS], "PID grid")
    n = len(TUNING_PLANTS)
    worst = [max(m["pressure_iae"] for m in metrics[k * n:(k + 1) * n]) for k in range(len(grid))]
    best = min(range(len(grid)), key=lambda k: (worst[k], sorted(grid[k].values())))
    return grid[best], {**metrics[best * n], "worst_pressure_iae": worst[best]}


#: the grid of each 2-DOF PSMC gain for the coordinate descent, and the start
PSMC_GRID = {
    "lambda": (0.02, 0.03, 0.05, 0.07, 0.1, 0.15),
    "F": (2.0, 3.0, 4.0, 6.0, 8.0, 10.0),
    "kp": (2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 15.0),
    "ki": (20.0, 40.0, 80.0, 120.0, 200.0, 300.0),
    "kd": (0.0, 0.01, 0.02, 0.05, 0.1),
    "tau_lead": (0.03, 0.035, 0.04, 0.045, 0.05, 0.055, 0.06),
}
PSMC_START = {"lambda": 0.07, "F": 6.0, "kp": 6.0, "ki": 80.0, "kd": 0.02, "tau_lead": 0.04}
#: how far the contact force may fall back after its rise on the step [% of the step]: 2 N of 40 N
PSMC_FORCE_DIP_PCT = 5.0
#: rule 3's constraints, with margin on the acceptance (docs/model.md's tuning rules state them)
L = PSMC_LIMITS = {"pressure_overshoot_pct": 0.25, "force_overshoot_pct": 0.5, "voltage_kick_V": 0.5,
               "rise_vs_pd": 0.9, "pressure_recovery_time_s": 0.2, "corner_overshoot_pct": 0.5,
               "corner_rms_ratio": 1.6}


@dataclass
class Score:
    """A candidate's objective and its violations of the constraints (each normalized by its bound)."""

    objective: float
    violations: dict[str, float] = field(default_factory=dict)
    details: dict = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return not self.violations

    def key(self) -> tuple:
        """Feasible candidates first, by objective; then by total violation."""
        return (0, self.objective) if self.feasible else (1, sum(self.violations.values()))


def _excess(value, bound: float) -> float:
    """How far ``value`` is beyond ``bound``, relative to it (a missing value counts 1)."""
    if value is None or not math.isfinite(value):
        return 1.0
    return max(0.0, (value - bound) / bound)


def _constraints(**checks: tuple) -> dict[str, float]:
    """The violated ones of ``name=(value, bound)``."""
    out = {}
    for name, (value, bound) in checks.items():
        excess = _excess(value, bound)
        if excess > 0.0:
            out[name] = excess
    return out


def score_psmc(runner: Runner, gains: dict, pd_rise: float) -> Score:
    """Rule 3's objective and constraints for one set of 2-DOF PSMC gains."""
    nominal = runner([job(c, "psmc", gains) for c in ("step", "disturbance", "chirp", "multisine")], "PSMC")
    step, dist, chirp, ms = nominal
    violations = _constraints(
        pressure_overshoot=(step["pressure_overshoot_pct"], L["pressure_overshoot_pct"]),
        force_overshoot=(step["force_overshoot_pct"], L["force_overshoot_pct"]),
        force_dip=(step["force_dip_pct"], PSMC_FORCE_DIP_PCT),
        kick=(max(step["voltage_kick_V"], 0.0), L["voltage_kick_V"]),
        rise=(step["rise_time_s"], L["rise_vs_pd"] * pd_rise),
        pressure_recovery=(dist["pressure_recovery_time_s"], L["pressure_recovery_time_s"]))
    details = {"nominal": {k: m for k, m in zip(("step", "disturbance", "chirp", "multisine"), nominal)}}
    if violations:  # no need to look at the other plants
        return Score(math.inf, violations, details)
    jobs = [job(c, "psmc", gains, plant) for plant in TUNING_PLANTS[1:] for c in ("step", "chirp", "multisine")]
    rows = runner(jobs, "PSMC plants")
    worst_os, worst_ratio, worst_rms = 0.0, 0.0, _combined_rms(chirp, ms)
    for k in range(len(TUNING_PLANTS) - 1):
        s, c, m = rows[3 * k: 3 * k + 3]
        worst_os = max(worst_os, s["pressure_overshoot_pct"])
        worst_ratio = max(worst_ratio, c["rms_pressure_error_bar"] / chirp["rms_pressure_error_bar"],
                          m["rms_pressure_error_bar"] / ms["rms_pressure_error_bar"])
        worst_rms = max(worst_rms, _combined_rms(c, m))
    violations = _constraints(plant_overshoot=(worst_os, L["corner_overshoot_pct"]),
                              plant_ratio=(worst_ratio, L["corner_rms_ratio"]))
    details.update(worst_overshoot_pct=worst_os, worst_ratio=worst_ratio)
    return Score(worst_rms, violations, details)


def _combined_rms(chirp: dict, multisine: dict) -> float:
    """RMS pressure error over cases 3 and 4 together (equal lengths) [bar]."""
    return math.sqrt(0.5 * (chirp["rms_pressure_error_bar"] ** 2 + multisine["rms_pressure_error_bar"] ** 2))


def coordinate_descent(score: Callable[[dict], Score], grid: dict[str, Sequence[float]], start: dict,
                       passes: int = 2) -> tuple[dict, Score]:
    """Improve one coordinate at a time over its grid, ``passes`` times; returns the best point and its score."""
    best, best_score = dict(start), score(start)
    for _ in range(passes):
        for name, values in grid.items():
            for value in values:
                if value == best[name]:
                    continue
                candidate = {**best, name: value}
                s = score(candidate)
                if s.key() < best_score.key():
                    best, best_score = candidate, s
    return best, best_score


#: the coarse grid of the screen that finds the descent's start
PSMC_SCREEN = {"lambda": (0.02, 0.03, 0.05, 0.07), "F": (2.0, 3.0, 4.0, 6.0, 8.0), "kp": (3.0, 6.0, 10.0, 15.0),
               "ki": (20.0, 80.0, 200.0), "kd": (0.02, 0.05), "tau_lead": (0.045,)}
SCREEN_KEEP = 6


def screen_psmc(runner: Runner, pd_rise: float) -> dict:
    """The descent's start: of a coarse grid of gains, the best-scored of those whose step meets the design
    plant's step constraints (the feasible set is too thin for one coordinate at a time to find it)."""
    grid = [dict(zip(PSMC_SCREEN, values)) for values in itertools.product(*PSMC_SCREEN.values())]
    steps = runner([job("step", "psmc", g) for g in grid], "PSMC screen")
    ok = [(m["rise_time_s"], g) for g, m in zip(grid, steps)
          if m["pressure_overshoot_pct"] <= L["pressure_overshoot_pct"]
          and m["force_overshoot_pct"] <= L["force_overshoot_pct"]
          and m["force_dip_pct"] <= PSMC_FORCE_DIP_PCT and m["voltage_kick_V"] <= L["voltage_kick_V"]
          and m["rise_time_s"] <= L["rise_vs_pd"] * pd_rise]
    if not ok:
        return dict(PSMC_START)
    ok.sort(key=lambda x: (x[0], sorted(x[1].values())))
    scored = [(score_psmc(runner, g, pd_rise), g) for _, g in ok[:SCREEN_KEEP]]
    return min(scored, key=lambda x: x[0].key())[1]


def tune_psmc(runner: Runner, pd_rise: float, passes: int = 2) -> tuple[dict, Score]:
    """Rule 3: the 2-DOF PSMC gains: a screen for the start, then coordinate descent."""
    start = screen_psmc(runner, pd_rise)
    return coordinate_descent(lambda g: score_psmc(runner, g, pd_rise), PSMC_GRID, start, passes)


LEAD_GRID = (0.0, 0.005, 0.01, 0.015, 0.02, 0.025, 0.03)


def tune_lead(runner: Runner, psmc: dict) -> tuple[float, dict]:
    """Rule 4: the planner's lead time."""
    rows = {}
    for lead in LEAD_GRID:
        values = {**psmc, "lead_time": lead}
        step, = runner([job("step", "psmc", values)], "lead")
        cases = runner([job(c, "psmc", values, plant) for plant in TUNING_PLANTS for c in ("chirp", "multisine")],
                       f"lead {lead:g} s")
        rows[lead] = {"worst_max_force_error_N": max(m["max_abs_force_error_N"] for m in cases),
                      "force_overshoot_pct": step["force_overshoot_pct"]}
    ok = [lead for lead, r in rows.items() if r["force_overshoot_pct"] <= 0.5]
    best = min(ok, key=lambda lead: rows[lead]["worst_max_force_error_N"])
    return best, rows


TRIM_GRID = {"force_trim_kp": (0.1, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45), "force_trim_gain": (15.0, 20.0, 25.0),
             "force_filter_time": (0.0015, 0.002, 0.0025, 0.003)}
#: the acceptance of the trim's max |force error| on cases 3-4 without and with sensor noise [N]: the
#: objective weighs the two errors by them
TRIM_ERROR, TRIM_ERROR_NOISE = 2.0, 3.0
#: the trim's bounds on the growth of the voltage's total variation (cases 3-4), without and with sensor noise
TRIM_TV_RATIO, TRIM_TV_RATIO_NOISE = 1.4, 1.9
TRIM_BAND = 5.0
#: the 40 N step's overshoot bounds of rules 5 and 6 on the design plant [%]: the acceptance of the FMU's start
#: values (pressure 0.5 %, force 1 %) with margin
STEP_LIMITS = {"pressure": 0.25, "force": 0.5}


def tune_trim(runner: Runner, base: dict) -> tuple[dict, dict]:
    """Rule 5: the force trim, with the tuned tracker and lead in ``base``."""
    cases = ("chirp", "multisine")
    off = {noise: runner([job(c, "psmc", base, noise=noise) for c in cases], "trim off") for noise in (False, True)}
    table = []
    for values in itertools.product(*TRIM_GRID.values()):
        trim = {**dict(zip(TRIM_GRID, values)), "force_trim_band": TRIM_BAND}
        v = {**base, **trim}
        on = {noise: runner([job(c, "psmc", v, noise=noise, paper=False) for c in cases], "trim")
              for noise in (False, True)}
        step, dist = runner([job("step", "psmc", v, paper=False), job("disturbance", "psmc", v, paper=False)],
                            "trim")
        ratio = {noise: max(a["voltage_total_variation_V"] / b["voltage_total_variation_V"]
                            for a, b in zip(on[noise], off[noise])) for noise in (False, True)}
        violations = _constraints(tv=(ratio[False], TRIM_TV_RATIO), tv_noise=(ratio[True], TRIM_TV_RATIO_NOISE),
                                  pressure_overshoot=(step["pressure_overshoot_pct"], STEP_LIMITS["pressure"]),
                                  force_overshoot=(step["force_overshoot_pct"], STEP_LIMITS["force"]),
                                  force_recovery=(dist["force_recovery_time_s"], 0.25))
        errors = {noise: max(m["max_abs_force_error_N"] for m in on[noise]) for noise in (False, True)}
        table.append({"trim": trim, "violations": violations, "tv_ratio": ratio[False], "tv_ratio_noise": ratio[True],
                      "max_force_error_N": errors[False], "max_force_error_noise_N": errors[True],
                      "objective": max(errors[False] / TRIM_ERROR, errors[True] / TRIM_ERROR_NOISE),
                      "pressure_overshoot_pct": step["pressure_overshoot_pct"],
                      "force_overshoot_pct": step["force_overshoot_pct"],
                      "force_recovery_time_s": dist["force_recovery_time_s"]})
    feasible = sorted((r for r in table if not r["violations"]), key=lambda r: r["objective"])
    if not feasible:  # report the least violating one rather than nothing
        feasible = [min(table, key=lambda r: sum(r["violations"].values()))]
    # ties (within 1 %) go to the smaller worst chirp error over the tuning plants
    near = [r for r in feasible if r["objective"] <= feasible[0]["objective"] + 0.01]
    for r in near:
        rows = runner([job("chirp", "psmc", {**base, **r["trim"]}, plant, paper=False) for plant in TUNING_PLANTS],
                      "trim plants")
        r["worst_plant_chirp_N"] = max(m["max_abs_force_error_N"] for m in rows)
    best = min(near, key=lambda r: r["worst_plant_chirp_N"])
    return best["trim"], {"best": best, "table": table}


#: rule 6's grid: the shaper's rate bound [N/s] and time constant [s]
SHAPER_GRID = {"force_rate_limit": (250.0, 500.0, 750.0, 1000.0, 1500.0),
               "force_time_constant": (0.02, 0.025, 0.03, 0.035, 0.04, 0.05, 0.06)}
#: rule 6's overshoot bounds on every tuning plant [%]
SHAPER_PLANT_LIMITS = {"pressure": 1.0, "force": 1.0}


def tune_shaper(runner: Runner, base: dict) -> tuple[dict, dict]:
    """Rule 6: the shaper's rate bound and time constant, with the tuned tracker, lead and trim in ``base``."""
    rows = {}
    for values in itertools.product(*SHAPER_GRID.values()):
        shaper = dict(zip(SHAPER_GRID, values))
        steps = runner([job("step", "psmc", {**base, **shaper}, plant, paper=False) for plant in TUNING_PLANTS],
                       "shaper")
        design, others = steps[0], steps[1:]
        worst_p = max(m["pressure_overshoot_pct"] for m in others)
        worst_f = max(m["force_overshoot_pct"] for m in others)
        rows[values] = {"shaper": shaper, "violations": _constraints(
            pressure_overshoot=(design["pressure_overshoot_pct"], STEP_LIMITS["pressure"]),
            force_overshoot=(design["force_overshoot_pct"], STEP_LIMITS["force"]),
            kick=(max(design["voltage_kick_V"], 0.0), L["voltage_kick_V"]),
            plant_pressure_overshoot=(worst_p, SHAPER_PLANT_LIMITS["pressure"]),
            plant_force_overshoot=(worst_f, SHAPER_PLANT_LIMITS["force"])),
            "rise_time_s": design["rise_time_s"], "pressure_overshoot_pct": design["pressure_overshoot_pct"],
            "force_overshoot_pct": design["force_overshoot_pct"], "voltage_kick_V": design["voltage_kick_V"],
            "worst_plant_pressure_overshoot_pct": worst_p, "worst_plant_force_overshoot_pct": worst_f}
    ok = [r for r in rows.values() if not r["violations"] and math.isfinite(r["rise_time_s"])]
    if ok:  # the fastest rise; ties to the gentler shaper (the smaller rate bound, the longer time constant)
        best = min(ok, key=lambda r: (r["rise_time_s"], r["shaper"]["force_rate_limit"],
                                      -r["shaper"]["force_time_constant"]))
    else:
        best = min(rows.values(), key=lambda r: sum(r["violations"].values()))
    return best["shaper"], {"best": best, "table": list(rows.values())}


def tune_all(*, workers: int = 1, progress: bool = True, passes: int = 2,
             log: Callable[[str], None] = lambda line: None) -> dict:
    """Run rules 1-6; returns the chosen values and what each rule measured.

    ``log`` gets one line per finished rule, so that a long run shows its progress.
    """
    runner = Runner(workers, progress)
    try:
        pd, pd_m = tune_pd(runner)
        log(f"PD: {pd}, rise {pd_m['rise_time_s']:.3f} s")
        pid, pid_m = tune_pid(runner)
        log(f"PID: {pid}, rise {pid_m['rise_time_s']:.3f} s, overshoot {pid_m['pressure_overshoot_pct']:.1f} %")
        gains, score = tune_psmc(runner, pd_m["rise_time_s"], passes)
        log(f"PSMC: {gains}, worst RMS p {score.objective:.5f} bar, violations {score.violations}")
        lead, lead_rows = tune_lead(runner, gains)
        log(f"lead_time: {lead} s ({lead_rows[lead]})")
        trim, trim_info = tune_trim(runner, {**gains, "lead_time": lead})
        log(f"force trim: {trim}, {trim_info['best']}")
        shaper, shaper_info = tune_shaper(runner, {**gains, "lead_time": lead, **trim})
        log(f"reference shaper: {shaper}, {shaper_info['best']}")
    finally:
        runner.close()
    return {"pd": pd, "pd_step": pd_m, "pid": pid, "pid_step": pid_m,
            "psmc": gains, "psmc_score": dataclasses.asdict(score), "lead_time": lead, "lead": lead_rows,
            "force_trim": trim, "trim": trim_info["best"], "shaper": shaper, "shaper_rule": shaper_info["best"]}


def defaults() -> dict:
    """The values the code ships, in the layout of :func:`tune_all`'s result (for comparison)."""
    t, p = TrackerParams(), PlannerParams()
    return {"pd": {"pd_kp": t.pd_kp, "pd_kd": t.pd_kd},
            "pid": {"pid_kp": t.pid_kp, "pid_ki": t.pid_ki, "pid_kd": t.pid_kd},
            "psmc": {"lambda": t.lambda_, "F": t.F, "kp": t.kp, "ki": t.ki, "kd": t.kd, "tau_lead": t.tau_lead},
            "lead_time": p.lead_time,
            "force_trim": {"force_trim_kp": p.force_trim_kp, "force_trim_gain": p.force_trim_gain,
                           "force_trim_band": p.force_trim_band, "force_filter_time": p.force_filter_time},
            "shaper": {"force_rate_limit": p.force_rate_limit, "force_time_constant": p.force_time_constant}}
