"""Run the tracking cases and collect their metrics, with or without FMUs."""
from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.cosim.engines import Engine, open_engine
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.errors import DataError
from grindfmu.build_tools.experiments.cases import Case, get_case
from grindfmu.build_tools.experiments.metrics import tracking_metrics
from grindfmu.build_tools.export.fmus import fmus_for
from grindfmu.fmu_src.controller.model import STEP_TOLERANCE
from grindfmu.fmu_src.controller.planner_files import SHIPPED, read_planner
from grindfmu.fmu_src.controller.trackers import TRACKERS, tracker_index
from grindfmu.fmu_src.plant.model import NOISE_GAUSSIAN


@dataclass(frozen=True)
class SimulationSettings:
    """How to run one case.

    Attributes
    ----------
    stop_time : float or None
        Simulated time [s]; the case's default if None.
    step : float
        Communication step [s]: a positive multiple n of the controller period ``T``,
        which then runs n samples per step on inputs held over it.
    engine : str
        ``fmu`` co-simulates the two FMUs with fmpy; ``python`` runs the
        plain-Python closed loop (same models, no FMU).
    fmu_dir : path or None
        Prebuilt FMUs for the ``fmu`` engine, run as they are (never rebuilt, of either
        runtime and of the FMI version they are); None takes them from grindfmu's cache
        (:mod:`build_tools.export.fmus`).
    fmi_version : int
        FMI version of the FMUs the ``fmu`` engine builds and runs from the cache (2 or 3).
    """

    stop_time: float | None = None
    step: float = 1e-3
    engine: str = "fmu"
    fmu_dir: Path | None = None
    fmi_version: int = 2

    def open(self) -> Engine:
        """The engine these settings ask for (the FMUs of ``fmu_dir`` or of the cache for ``fmu``)."""
        if self.engine == "fmu":
            fmus = fmus_for(self.fmu_dir, runtime=None, fmi_version=None if self.fmu_dir else self.fmi_version)
            return open_engine("fmu", step=self.step, fmus=fmus)
        return open_engine(self.engine, step=self.step)


@dataclass
class RunResult:
    """Series and metrics of one run."""

    case: Case
    tracker: str
    series: dict[str, list[float]]
    metrics: dict[str, float] = field(default_factory=dict)
    planner: str = "drnn_pi"
    paper: bool = False
    sensor_noise: bool = False
    step: float = 1e-3
    parameters: dict = field(default_factory=dict)
    engine: str = "fmu"
    #: the controller's inverse model at the run's end (``to_dict``), if the engine can give it (``python``)
    planner_model: dict | None = None

    def summary(self) -> dict:
        """The JSON object of ``grindfmu run --json``."""
        return {"case": self.case.name, "tracker": self.tracker, "planner": self.planner,
                "paper_configuration": self.paper, "sensor_noise": self.sensor_noise, "engine": self.engine,
                "step_s": self.step, "parameters": self.parameters, **self.metrics}

    @property
    def label(self) -> str:
        """What sets this run apart, for file names.

        ``<case>_<engine>_<tracker>_<planner>[_paper][_noise][_set-<hash>]``, where
        ``<planner>`` is the planner file's own stem (:func:`planner_label`). The last part is
        a digest of the other parameter values (``--set``, ``--plant-params``), so that runs with
        different values never share a file; the JSON lists the values.
        """
        others = {k: v for k, v in self.parameters.items() if k != "plant.sensor_noise"}
        digest = hashlib.sha256(json.dumps(others, sort_keys=True).encode()).hexdigest()[:6]
        return "_".join([self.case.name, self.engine, self.tracker, self.planner] + ["paper"] * self.paper
                        + ["noise"] * self.sensor_noise + [f"set-{digest}"] * bool(others))

    @property
    def title(self) -> str:
        """The plot title: the case, the tracker, the planner, the configuration and the noise."""
        return (f"{self.case.title}: {self.tracker.upper()}, {self.planner} planner, "
                + ("the paper's configuration" if self.paper else "shaped, force trim on")
                + (", sensor noise" if self.sensor_noise else ""))


#: ``--planner`` choice -> ``planner_model`` value: the static line, and the dRNN-PI every controller FMU ships
PLANNERS = {"static": "", "drnn-pi": SHIPPED.name}
#: the plant's sensor noise that ``--sensor-noise`` switches on (the plant's force_noise and pressure_noise)
SENSOR_NOISE = {"sensor_noise": NOISE_GAUSSIAN}
#: the switch of the paper's exact configuration: the reference not shaped, the force trim off
PAPER = {"paper_configuration": True}

MIN_PERIODS = 10  #: the shortest run, in controller periods


def planner_label(planner_model: str) -> str:
    """The name a ``planner_model`` value gives output files: ``static`` for the static line, else the file's own stem.

    A file given by its path (not a resource of the FMU) also gets a digest of its bytes, so
    that a file that shares a name with the shipped one, or with another file, never shares
    its output files.
    """
    if not planner_model:
        return "static"
    path = Path(planner_model)
    if not path.is_absolute():
        return path.stem
    return f"{path.stem}-{hashlib.sha256(path.read_bytes()).hexdigest()[:6]}"


def planner_choice(planner: str | None) -> str | None:
    """The ``planner_model`` value of a ``--planner``: a key of :data:`PLANNERS` or a model JSON file.

    None (no ``--planner``) is None: the FMU's start value. A file is checked
    (:func:`~fmu_src.controller.planner_files.read_planner`) and passed by its absolute path,
    which the controller FMU reads as it reads its own resources.
    """
    if planner is None:
        return None
    if planner in PLANNERS:
        return PLANNERS[planner]
    path = Path(planner)
    if path.suffix.lower() != ".json" and not path.exists():
        raise DataError(f"unknown planner {planner!r}; choose {' or '.join(PLANNERS)}, or give a model JSON "
                        "file from grindfmu identify")
    read_planner(path)  # ParameterError naming the file if it does not load
    return str(path.resolve())


def series_from(series: dict[str, list[float]], start: float) -> dict[str, list[float]]:
    """The series from ``start`` [s] on, its time shifted to start at 0 (all of it for ``start = 0``)."""
    if start <= 0.0:
        return series
    k = next((i for i, t in enumerate(series["time"]) if t >= start - 1e-9), len(series["time"]))
    out = {name: list(values[k:]) for name, values in series.items()}
    out["time"] = [t - start for t in out["time"]]
    return out


def check_timing(step: float, stop: float, period: float) -> int:
    """Controller samples per communication step; DataError for a step or a stop time that cannot run.

    ``step`` must be a positive multiple of the controller period ``period`` (as the
    controller FMU requires), ``stop`` finite, at least :data:`MIN_PERIODS` periods and
    at least one step.
    """
    for name, value in (("step", step), ("stop time", stop)):
        if not math.isfinite(value) or value <= 0.0:
            raise DataError(f"{name} {value:g} s must be a positive finite number")
    n = round(step / period)
    if n < 1 or abs(step - n * period) > STEP_TOLERANCE * step:
        raise DataError(f"step {step:g} s is not a positive multiple of the controller period T = {period:g} s "
                        "(set T with --set T=VALUE)")
    if stop < MIN_PERIODS * period:
        raise DataError(f"stop time {stop:g} s is shorter than {MIN_PERIODS} controller periods "
                        f"({MIN_PERIODS * period:g} s): too short to measure anything")
    if step > stop:
        raise DataError(f"step {step:g} s is longer than the run ({stop:g} s)")
    return n


def run_case(case: Case | str, tracker: str | None = None, settings: SimulationSettings | None = None, *,
             planner: str | None = None, paper: bool | None = None,
             controller_values: dict[str, object] | None = None, plant_values: dict[str, object] | None = None,
             progress: bool = False, engine: Engine | None = None) -> RunResult:
    """Simulate one case with one tracker; its series and metrics (the caller writes or plots them).

    Every parameter not given here keeps its FMU start value (:meth:`Engine.start_values
    <build_tools.cosim.engines.Engine.start_values>`: the spec's, or a prebuilt FMU's own): the
    defaults are the FMU's, never a second set.

    Parameters
    ----------
    case : Case or str
        A case, or the name of one of :data:`build_tools.experiments.cases.CASES`.
    tracker : str, optional
        One of :data:`fmu_src.controller.trackers.TRACKERS`; the FMU's start value if None.
    settings : SimulationSettings
        Stop time, step, engine and FMU cache.
    planner : str, optional
        A key of :data:`PLANNERS` (``drnn-pi`` or ``static``), or a model JSON file from
        ``grindfmu identify`` (see :func:`planner_choice`); the FMU's start value if None.
    paper : bool, optional
        The paper's exact configuration (:data:`PAPER`: the reference not shaped, the force trim off)
        or not; the FMU's start value (not) if None.
    controller_values : dict, optional
        Further controller parameters by FMI name (e.g. ``{"kp": 4.0}``); they win over the above.
    plant_values : dict, optional
        Plant parameters by FMI name (a plant variant, the sensor noise).
    progress : bool
        Show a tqdm bar of the simulated time on stderr if the run takes more than 2 s.
    engine : Engine, optional
        Run on this engine (its step must be ``settings.step``), e.g. one FMU engine for many
        runs; by default one is opened for this run (:meth:`SimulationSettings.open`) and closed.
    """
    settings = settings or SimulationSettings()
    case = get_case(case) if isinstance(case, str) else case
    chosen = {"tracker": None if tracker is None else tracker_index(tracker), "planner_model": planner_choice(planner),
              "paper_configuration": paper}
    values = {**{k: v for k, v in chosen.items() if v is not None}, **(controller_values or {})}
    stop = case.stop_time if settings.stop_time is None else settings.stop_time
    plant_values = dict(plant_values or {})
    start_values = {CONTROLLER: values, PLANT: plant_values}
    own = engine is None
    engine = settings.open() if own else engine
    try:
        effective = {**engine.start_values()[CONTROLLER], **values}
        check_timing(settings.step, stop, float(effective["T"]))
        name = TRACKERS[effective["tracker"]]
        with tqdm(total=stop, desc=f"{case.name} {name}", unit="s", unit_scale=False, delay=2.0,
                  file=sys.stderr, disable=not progress,
                  bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}]") as bar:
            def with_bar(t: float):
                bar.update(t - bar.n)
                return case.signals(t)
            wall = time.perf_counter()
            series = engine.simulate(with_bar if progress else case.signals, stop, start_values)
            wall = time.perf_counter() - wall
        planner_model = engine.planner() if hasattr(engine, "planner") else None
    finally:
        if own:
            engine.close()
    measured = series_from(series, case.metrics_from if stop > case.metrics_from else 0.0)
    metrics = tracking_metrics(measured, is_step=case.is_step, disturbances=case.disturbances)
    metrics.update(sim_time_s=stop, wall_time_s=wall)
    return RunResult(case, name, series, metrics, planner=planner_label(effective["planner_model"]),
                     paper=bool(effective["paper_configuration"]), sensor_noise=bool(plant_values.get("sensor_noise")),
                     step=settings.step, engine=engine.name, planner_model=planner_model,
                     parameters={**(controller_values or {}), **{f"plant.{k}": v for k, v in plant_values.items()}})
