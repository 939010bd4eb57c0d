"""Run the tracking cases and collect their metrics, with or without FMUs."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from fmu_src.closed_loop import run_closed_loop
from fmu_src.controller import GrindingControllerModel
from fmu_src.trackers import TrackerParams, tracker_index

from .cases import Case, get_case
from .cosim import cosimulate
from .export import ensure_fmus
from .files import write_csv
from .metrics import tracking_metrics
from .plots import plot_tracking
from .system import CONTROLLER, PLANT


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
    """

    stop_time: float | None = None
    step: float = 1e-3
    engine: str = "fmu"
    fmu_dir: Path = Path("out/fmus")


@dataclass
class RunResult:
    """Series and metrics of one run."""

    case: Case
    tracker: str
    series: dict[str, list[float]]
    metrics: dict[str, float] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)

    def summary(self) -> dict:
        """The JSON object of ``grindfmu run --json``."""
        return {"case": self.case.name, "tracker": self.tracker, **self.metrics}


def run_case(case_name: str, tracker: str, settings: SimulationSettings = SimulationSettings(), *,
             out_dir: str | Path | None = None) -> RunResult:
    """Simulate one case with one tracker; write CSV and PNG to ``out_dir`` if given."""
    case = get_case(case_name)
    index = tracker_index(tracker)
    stop = case.stop_time if settings.stop_time is None else settings.stop_time
    if not stop > 0.0:
        raise ValueError(f"stop time {stop} must be positive")
    if not settings.step > 0.0:
        raise ValueError(f"step {settings.step} must be positive")
    if settings.engine == "fmu":
        fmus = ensure_fmus(settings.fmu_dir)
        wall = time.perf_counter()
        series = cosimulate({CONTROLLER: fmus["GrindingController"], PLANT: fmus["PneumaticPlant"]},
                            case.signals, stop, step=settings.step,
                            start_values={CONTROLLER: {"tracker": index, "T": settings.step}})
    elif settings.engine == "python":
        wall = time.perf_counter()
        controller = GrindingControllerModel(TrackerParams(tracker=index, T=settings.step))
        series = run_closed_loop(case.signals, stop, step=settings.step, controller=controller)
    else:
        raise ValueError(f"unknown engine {settings.engine!r}; choose fmu or python")
    wall = time.perf_counter() - wall
    metrics = tracking_metrics(series, is_step=case.is_step, disturbances=case.disturbances)
    metrics.update(sim_time_s=stop, wall_time_s=wall)
    result = RunResult(case, tracker, series, metrics)
    if out_dir is not None:
        stem = Path(out_dir) / f"{case.name}_{tracker}"
        result.files.append(write_csv(stem.with_suffix(".csv"), series))
        result.files.append(plot_tracking({tracker.upper(): series}, stem.with_suffix(".png"), case.title))
    return result
