"""Run the tracking cases and collect their metrics, with or without FMUs."""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.experiments.cases import Case, get_case
from grindfmu.build_tools.experiments.metrics import tracking_metrics
from grindfmu.build_tools.experiments.plant_variants import plant_params
from grindfmu.build_tools.export.python_fmu import DATA_DIR, DEFAULT_PLANNER, ensure_fmus
from grindfmu.build_tools.files import write_csv
from grindfmu.build_tools.report.plots import plot_tracking
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.hysteresis import load_model
from grindfmu.fmu_src.controller.model import GrindingControllerModel
from grindfmu.fmu_src.controller.planner import PlannerParams
from grindfmu.fmu_src.controller.trackers import TrackerParams, tracker_index
from grindfmu.fmu_src.parameters import fmi_name
from grindfmu.fmu_src.plant.model import NOISE_GAUSSIAN, PneumaticPlantModel


@dataclass(frozen=True)
class SimulationSettings:
    """How to run one case.

    Attributes
    ----------
    stop_time : float or None
        Simulated time [s]; the case's default if None.
    step : float
        Communication step [s].
    engine : str
        ``fmu`` co-simulates the two FMUs with fmpy; ``python`` runs the
        plain-Python closed loop (same models, no FMU).
    fmu_dir : path
        Cache of built FMUs for the ``fmu`` engine (rebuilt when stale).
    fmi_version : int
        FMI version of the FMUs the ``fmu`` engine builds and runs (2 or 3).
    """

    stop_time: float | None = None
    step: float = 1e-3
    engine: str = "fmu"
    fmu_dir: Path = Path("out/fmus")
    fmi_version: int = 2


@dataclass
class RunResult:
    """Series and metrics of one run."""

    case: Case
    tracker: str
    series: dict[str, list[float]]
    metrics: dict[str, float] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    planner: str = "drnn-pi"
    force_trim: bool = False

    def summary(self) -> dict:
        """The JSON object of ``grindfmu run --json``."""
        return {"case": self.case.name, "tracker": self.tracker, "planner": self.planner,
                "force_trim": self.force_trim, **self.metrics}


PLANNERS = {"static": "", "drnn-pi": DEFAULT_PLANNER.name}  #: --planner choice -> planner_model
DEFAULT_PLANNER_CHOICE = "drnn-pi"  #: the paper's planner, the default of run and experiments
#: the force trim that ``--force-trim`` and the reports switch on (an option of the planner, off by
#: default): the output of ``grindfmu tune`` (build_tools/experiments/tuning.py)
FORCE_TRIM = {"force_trim_kp": 0.4, "force_trim_gain": 25.0, "force_trim_band": 5.0}
#: the plant's sensor noise that ``--sensor-noise`` switches on (SYSTEM.md section 8: 0.3 N, 0.005 bar)
SENSOR_NOISE = {"sensor_noise": NOISE_GAUSSIAN}


def run_case(case: Case | str, tracker: str, settings: SimulationSettings = SimulationSettings(), *,
             out_dir: str | Path | None = None, planner: str = DEFAULT_PLANNER_CHOICE, force_trim: bool = False,
             controller_values: dict[str, object] | None = None,
             plant_values: dict[str, object] | None = None) -> RunResult:
    """Simulate one case with one tracker; write CSV and PNG to ``out_dir`` if given.

    Parameters
    ----------
    case : Case or str
        A case, or the name of one of :data:`build_tools.experiments.cases.CASES`.
    tracker : str
        One of :data:`fmu_src.controller.trackers.TRACKERS`.
    settings : SimulationSettings
        Stop time, step, engine and FMU cache.
    out_dir : path, optional
        Where ``<case>_<tracker>.csv`` and ``.png`` go.
    planner : str
        A key of :data:`PLANNERS`: ``drnn-pi`` (the default) or ``static``.
    force_trim : bool
        Switch on the force trim of :data:`FORCE_TRIM`.
    controller_values : dict, optional
        Further controller parameters by FMI name (e.g. ``{"kp": 4.0}``); they win over the above.
    plant_values : dict, optional
        Plant parameters by FMI name (a plant variant, the sensor noise); both engines set them.
    """
    case = get_case(case) if isinstance(case, str) else case
    index = tracker_index(tracker)
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    stop = case.stop_time if settings.stop_time is None else settings.stop_time
    if not stop > 0.0:
        raise ValueError(f"stop time {stop} must be positive")
    if not settings.step > 0.0:
        raise ValueError(f"step {settings.step} must be positive")
    values = {"tracker": index, "T": settings.step, "planner_model": PLANNERS[planner],
              **(FORCE_TRIM if force_trim else {}), **(controller_values or {})}
    plant_values = dict(plant_values or {})
    plant = PneumaticPlantModel(plant_params(plant_values))  # checks the values for both engines
    if settings.engine == "fmu":
        fmus = ensure_fmus(settings.fmu_dir, fmi_version=settings.fmi_version)
        wall = time.perf_counter()
        series = cosimulate({CONTROLLER: fmus["GrindingController"], PLANT: fmus["PneumaticPlant"]},
                            case.signals, stop, step=settings.step,
                            start_values={CONTROLLER: values, PLANT: plant_values})
    elif settings.engine == "python":
        wall = time.perf_counter()
        series = run_closed_loop(case.signals, stop, step=settings.step, controller=controller_model(values),
                                 plant=plant)
    else:
        raise ValueError(f"unknown engine {settings.engine!r}; choose fmu or python")
    wall = time.perf_counter() - wall
    metrics = tracking_metrics(series, is_step=case.is_step, disturbances=case.disturbances)
    metrics.update(sim_time_s=stop, wall_time_s=wall)
    result = RunResult(case, tracker, series, metrics, planner=planner, force_trim=force_trim)
    if out_dir is not None:
        stem = Path(out_dir) / f"{case.name}_{tracker}"
        result.files.append(write_csv(stem.with_suffix(".csv"), series))
        result.files.append(plot_tracking({tracker.upper(): series}, stem.with_suffix(".png"), case.title))
    return result


def controller_model(values: dict[str, object]) -> GrindingControllerModel:
    """The plain-Python controller with parameters given by FMI name, as the FMU takes them.

    ``planner_model`` names a resource the controller FMU ships (the files of
    ``build_tools/data``), as in the FMU.
    """
    values = dict(values)
    resource = values.pop("planner_model", "")
    inverse = load_model(DATA_DIR / resource) if resource else None
    known = {fmi_name(f.name): (cls, f.name) for cls in (TrackerParams, PlannerParams)
             for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"unknown controller parameter {', '.join(unknown)}")
    kwargs = {TrackerParams: {}, PlannerParams: {}}
    for name, value in values.items():
        cls, field = known[name]
        kwargs[cls][field] = value
    return GrindingControllerModel(TrackerParams(**kwargs[TrackerParams]), PlannerParams(**kwargs[PlannerParams]),
                                   inverse)
