"""Sweep files: a Monte-Carlo or grid study in TOML or JSON, checked against the FMU interface spec, and its samples.

A sweep file declares what to run (``[run]``: the case or cases, the tracker, the
planner, the force trim, stop time and step; the tracker, the planner and the trim it
leaves out keep the FMU's start values), the parameters to vary (any FMU
parameter by its FMI name), the number of samples, a seed, the metrics to collect
and the acceptance limits the summary counts against::

    samples = 200
    seed = 2024
    metrics = ["pressure_overshoot_pct", "steady_state_force_error_N"]

    [run]
    case = "step"
    tracker = "psmc"

    [parameters]
    "plant.area" = { distribution = "uniform", tolerance = 0.2 }
    "plant.m_l" = { distribution = "normal", std = 0.3 }

    [limits]
    pressure_overshoot_pct = { max = 0.5 }

**Names.** A parameter is ``component.name`` with the component of
:data:`build_tools.cosim.system.COMPONENTS` (``controller``, ``plant``) and the FMI name of
the spec (:data:`fmu_src.interface.SPECS`), or the bare FMI name if only one FMU has
it (``lambda``, ``kp``). ``m_l``, ``area``, ``f_0`` and other names that both FMUs
have must be qualified: varying the plant's tool mass is a plant tolerance, varying
the controller's is a model error.

**Distributions** (``distribution = ...``), for Real parameters unless said:

=============  ==============================================================
``uniform``    ``low`` and ``high``; or ``tolerance`` t: ``start (1 -+ t)``
               around the FMU's start value
``normal``     ``mean`` (default: the start value) and ``std`` > 0
``lognormal``  ``median`` (default: the start value) > 0 and ``sigma`` > 0,
               the standard deviation of ``ln x``
``list``       ``values``, one drawn with equal probability (any type)
``grid``       ``values``, or ``low``, ``high``, ``num`` and optionally
               ``scale = "log"``: one axis of a full-factorial grid (any type)
=============  ==============================================================

``normal`` and ``lognormal`` are truncated to the parameter's declared ``min`` and
``max`` and to optional ``low``/``high`` (drawn by the inverse CDF of the truncated
law, so no draw is ever rejected or clipped). Every bound a file gives must lie in
the parameter's ``[min, max]``.

**Samples.** The grid axes span ``G`` points (1 without a grid); ``samples`` is the
number of random draws per grid point, so a study has ``samples * G`` runs. Sample
``i`` is grid point ``i mod G`` and replicate ``i div G``. Its random parameters are
drawn from ``numpy.random.default_rng([seed, i, crc32(name)])``: a sample depends only
on the seed, its index and the distributions, never on how many samples there are,
which worker runs it, or which other parameters the file varies. All samples are
drawn here, in the calling process, before any work is sent out.

**Metrics** are keys of ``grindfmu run --json`` (the ones
:func:`build_tools.experiments.metrics.tracking_metrics` computes; the list is taken from it at
run time). With several cases each is prefixed by its case: ``chirp.rms_force_error_N``.
``limits`` map a metric to ``{max = ...}``, ``{min = ...}`` or both.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import statistics
import sys
import warnings
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grindfmu.build_tools.cosim.parameters import convert, fail, finite_number, in_bounds, parameters, resolve_name
from grindfmu.build_tools.errors import DataError
from grindfmu.build_tools.experiments.cases import CASES
from grindfmu.build_tools.experiments.metrics import tracking_metrics
from grindfmu.build_tools.experiments.run import PLANNERS, planner_label
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.controller.trackers import TRACKERS
from grindfmu.fmu_src.interface import Variable
from grindfmu.fmu_src.registry import MODELS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DISTRIBUTIONS = {  # distribution -> the options it takes (the first group is required)
    "uniform": ((), ("low", "high", "tolerance")),
    "normal": (("std",), ("mean", "low", "high")),
    "lognormal": (("sigma",), ("median", "low", "high")),
    "list": (("values",), ()),
    "grid": ((), ("values", "low", "high", "num", "scale")),
}
RANDOM = ("uniform", "normal", "lognormal", "list")
TOP_KEYS = ("name", "description", "samples", "seed", "metrics", "run", "parameters", "limits")
RUN_KEYS = ("case", "cases", "tracker", "planner", "paper", "stop", "step")
MIN_MASS = 1e-9  #: least probability a truncated law may keep inside its bounds
TABLE_FORMATS = ("auto", "parquet", "csv")  #: the results table: auto = Parquet if pyarrow is installed, else CSV
_STD_NORMAL = statistics.NormalDist()


@functools.cache
def metric_names(case: str) -> tuple[str, ...]:
    """The metric keys of ``grindfmu run --json`` for a case, from :func:`tracking_metrics` itself.

    They are read off a 20-step run of the plain-Python loop, so a metric added to
    :mod:`build_tools.experiments.metrics` is valid here without a second list.
    """
    c = CASES[case]
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        series = run_closed_loop(c.signals, 0.02)
        return tuple(tracking_metrics(series, is_step=c.is_step, disturbances=c.disturbances))


@dataclass(frozen=True)
class Parameter:
    """One varied FMU parameter.

    Attributes
    ----------
    name : str
        Qualified name ``component.fmi_name``; also its column in the results.
    component : str
        ``controller`` or ``plant``.
    variable : Variable
        Its declaration in the interface spec (type, unit, start, min, max).
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    options : tuple of (str, value)
        The distribution's options after checking (bounds resolved, values converted).
    """

    name: str
    component: str
    variable: Variable
    distribution: str
    options: tuple

    @property
    def opts(self) -> dict:
        return dict(self.options)

    @property
    def values(self) -> tuple:
        """The values of a ``list`` or ``grid``."""
        return self.opts["values"]

    def draw(self, seed: int, index: int) -> Any:
        """The value of sample ``index`` (random distributions only)."""
        rng = np.random.default_rng([seed, index, zlib.crc32(self.name.encode())])
        o = self.opts
        if self.distribution == "list":
            return self.values[int(rng.integers(len(self.values)))]
        u = float(rng.random())
        if self.distribution == "uniform":
            return o["low"] + (o["high"] - o["low"]) * u
        # truncated normal of x (normal) or of ln x (lognormal), by the inverse CDF
        a, b = o["cdf"]
        x = o["mu"] + o["sd"] * _STD_NORMAL.inv_cdf(a + (b - a) * (u + 2.0 ** -54))  # u + 2^-54 is in (0, 1)
        x = min(max(x, o["tlow"]), o["thigh"])  # only rounding can put x outside
        return math.exp(x) if self.distribution == "lognormal" else x


def parse_parameter(name: str, spec, where: str) -> Parameter:
    """Check one ``[parameters]`` entry against the interface spec; DataError naming the fault."""
    qualified = resolve_name(name, where)
    where = f"{where}: {qualified}"
    component, v = parameters()[qualified]
    if not isinstance(spec, Mapping):
        fail(where, "expected a table such as { distribution = \"uniform\", low = ..., high = ... }")
    spec = dict(spec)
    dist = spec.pop("distribution", None)
    if dist not in DISTRIBUTIONS:
        fail(where, f"distribution = {dist!r}; choose one of {', '.join(DISTRIBUTIONS)}")
    required, optional = DISTRIBUTIONS[dist]
    unknown = sorted(set(spec) - set(required) - set(optional))
    if unknown:
        fail(where, f"{dist} takes {', '.join(required + optional)}, not {', '.join(unknown)}")
    missing = [k for k in required if k not in spec]
    if missing:
        fail(where, f"{dist} needs {', '.join(missing)}")
    if dist in ("uniform", "normal", "lognormal") and v.type != "Real":
        fail(where, f"{dist} needs a Real parameter; {v.name} is {v.type}: use list or grid")
    o: dict[str, Any] = {}
    if dist in ("list", "grid") and "values" in spec:
        if set(spec) - {"values"}:
            fail(where, "give values, or low, high and num, not both")
        values = spec["values"]
        if not isinstance(values, list) or not values:
            fail(where, "values must be a non-empty list")
        o["values"] = tuple(convert(x, v, where) for x in values)
    elif dist == "grid":
        if v.type != "Real":
            fail(where, f"a grid of {v.type} values needs values = [...]")
        for key in ("low", "high", "num"):
            if key not in spec:
                fail(where, "grid needs values, or low, high and num")
        low, high = (finite_number(spec[k], where, k) for k in ("low", "high"))
        num, scale = spec["num"], spec.get("scale", "linear")
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            fail(where, f"num = {num!r} must be a positive integer")
        if scale not in ("linear", "log"):
            fail(where, f"scale = {scale!r}; choose linear or log")
        if scale == "log" and not 0.0 < low:
            fail(where, "a log grid needs low > 0")
        for key, x in (("low", low), ("high", high)):
            in_bounds(x, v, where, key)
        points = np.geomspace(low, high, num) if scale == "log" else np.linspace(low, high, num)
        o["values"] = tuple(float(x) for x in points)
    elif dist == "uniform":
        start = float(v.start)
        if "tolerance" in spec:
            if "low" in spec or "high" in spec:
                fail(where, "give low and high, or tolerance, not both")
            t = finite_number(spec["tolerance"], where, "tolerance")
            if not 0.0 < t:
                fail(where, f"tolerance = {t:g} must be positive")
            low, high = sorted((start * (1.0 - t), start * (1.0 + t)))
        elif "low" in spec and "high" in spec:
            low, high = (finite_number(spec[k], where, k) for k in ("low", "high"))
        else:
            fail(where, "uniform needs low and high, or tolerance")
        if not low < high:
            fail(where, f"low = {low:g} must be below high = {high:g}")
        for key, x in (("low", low), ("high", high)):
            in_bounds(x, v, where, key)
        o.update(low=low, high=high)
    else:  # normal, lognormal
        centre_key, spread_key = ("mean", "std") if dist == "normal" else ("median", "sigma")
        centre = finite_number(spec.get(centre_key, v.start), where, centre_key)
        spread = finite_number(spec[spread_key], where, spread_key)
        if not spread > 0.0:
            fail(where, f"{spread_key} = {spread:g} must be positive")
        in_bounds(centre, v, where, centre_key)
        low = finite_number(spec["low"], where, "low") if "low" in spec else -math.inf
        high = finite_number(spec["high"], where, "high") if "high" in spec else math.inf
        for key in ("low", "high"):
            if key in spec:
                in_bounds(low if key == "low" else high, v, where, key)
        low = max(low, v.min if v.min is not None else -math.inf)
        high = min(high, v.max if v.max is not None else math.inf)
        if not low < high:
            fail(where, f"low = {low:g} must be below high = {high:g}")
        if dist == "lognormal":
            if not centre > 0.0:
                fail(where, f"median = {centre:g} must be positive")
            if not high > 0.0:
                fail(where, "a lognormal parameter needs positive values")
            mu, sd = math.log(centre), spread
            tlow, thigh = (math.log(low) if low > 0.0 else -math.inf), math.log(high)
        else:
            mu, sd, tlow, thigh = centre, spread, low, high
        a, b = (_STD_NORMAL.cdf(t) if math.isfinite(t) else float(t > 0) for t in ((tlow - mu) / sd, (thigh - mu) / sd))
        if not b - a > MIN_MASS:
            fail(where, f"the bounds [{low:g}, {high:g}] keep almost none of the {dist} law")
        o.update(mu=mu, sd=sd, tlow=tlow, thigh=thigh, cdf=(a, b), **{centre_key: centre, spread_key: spread})
    return Parameter(qualified, component, v, dist, tuple(sorted(o.items())))


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file: what to run, what to vary, how many samples, what to collect.

    Attributes
    ----------
    name : str
        Short name (the file's ``name``, or its stem).
    cases : tuple of str
        Cases of :data:`build_tools.experiments.cases.CASES` each sample runs, in order.
    tracker : str or None
        One of :data:`fmu_src.controller.trackers.TRACKERS`; None: the FMU's start value.
    planner : str or None
        ``static`` or ``drnn-pi`` (:data:`build_tools.experiments.run.PLANNERS`); None: the FMU's start value.
    paper : bool or None
        Whether the samples run in the paper's exact configuration (the reference not shaped, the force
        trim off); None: the FMU's start value (not).
    stop : float or None
        Simulated time of each case [s]; each case's own if None.
    step : float
        Communication step [s].
    parameters : tuple of Parameter
        The varied parameters, in the file's order.
    samples : int
        Random draws per grid point.
    seed : int
        Seed of every draw.
    metrics : tuple of str
        Metric columns to collect.
    limits : dict
        Metric column -> (min or None, max or None).
    description : str
        The file's description.
    """

    name: str
    cases: tuple[str, ...]
    tracker: str | None
    planner: str | None
    paper: bool | None
    stop: float | None
    step: float
    parameters: tuple[Parameter, ...]
    samples: int
    seed: int
    metrics: tuple[str, ...]
    limits: dict
    description: str = ""

    def controller_values(self) -> dict[str, Any]:
        """The controller start values the file sets (tracker, planner, trim); the others keep the FMU's."""
        values = {"tracker": None if self.tracker is None else TRACKERS.index(self.tracker),
                  "planner_model": None if self.planner is None else PLANNERS[self.planner],
                  "paper_configuration": self.paper}
        return {k: v for k, v in values.items() if v is not None}

    def configuration(self) -> tuple[str, str, bool]:
        """(tracker, planner file's stem, the paper's configuration) each sample runs: the file's, else the FMU's."""
        values = {**MODELS["controller"].start_values(), **self.controller_values()}
        return TRACKERS[values["tracker"]], planner_label(values["planner_model"]), bool(values["paper_configuration"])

    @property
    def grid(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.distribution == "grid")

    @property
    def random(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.distribution in RANDOM)

    @property
    def grid_points(self) -> int:
        return math.prod(len(p.values) for p in self.grid)

    @property
    def total(self) -> int:
        """Number of runs: samples times grid points."""
        return self.samples * self.grid_points

    def sample(self, index: int) -> dict[str, Any]:
        """The parameter values of sample ``index`` by qualified name, in the file's order."""
        point = index % self.grid_points
        coords = {}
        for p in reversed(self.grid):  # the first axis varies slowest
            point, k = divmod(point, len(p.values))
            coords[p.name] = p.values[k]
        return {p.name: coords[p.name] if p.distribution == "grid" else p.draw(self.seed, index)
                for p in self.parameters}

    def draw_all(self) -> list[tuple[int, dict[str, Any]]]:
        """Every sample, ``(index, values)``, drawn up front from the seed."""
        return [(i, self.sample(i)) for i in range(self.total)]

    def definition(self) -> dict:
        """Everything that decides a sample's result, except the seed and the number of samples."""
        return {"cases": list(self.cases), "tracker": self.tracker, "planner": self.planner,
                "paper": self.paper, "stop": self.stop, "step": self.step,
                "parameters": {p.name: [p.distribution, {k: v for k, v in p.options}] for p in self.parameters},
                "metrics": list(self.metrics)}

    def digest(self, extra: Mapping | None = None) -> str:
        """SHA-256 of :meth:`definition` (and ``extra``): samples with the same index and seed are the same runs."""
        text = json.dumps({**self.definition(), **(extra or {})}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def replace(self, *, samples: int | None = None, seed: int | None = None, stop: float | None = None) -> Sweep:
        """The same sweep with another number of samples, seed or stop time (checked as in the file)."""
        out = self
        if samples is not None:
            out = dataclasses.replace(out, samples=check_samples(samples, "--samples", out.random))
        if seed is not None:
            out = dataclasses.replace(out, seed=check_seed(seed, "--seed"))
        if stop is not None:
            out = dataclasses.replace(out, stop=check_positive(stop, "--stop", "stop"))
        return out


def check_samples(n, where: str, random: tuple) -> int:
    """A number of samples: a positive integer, and 1 if nothing is random."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        fail(where, f"samples = {n!r} must be a positive integer")
    if n > 1 and not random:
        fail(where, f"samples = {n} repeats identical runs: the file varies nothing at random")
    return n


def check_seed(seed, where: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail(where, f"seed = {seed!r} must be a non-negative integer")
    return seed


def check_positive(x, where: str, key: str) -> float:
    x = finite_number(x, where, key)
    if not x > 0.0:
        fail(where, f"{key} = {x:g} must be positive")
    return x


def _choice(value, choices, where: str, key: str):
    if value not in choices:
        fail(where, f"{key} = {value!r}; choose one of {', '.join(map(str, choices))}")
    return value


def parse_sweep(data: Mapping, where: str, default_name: str = "sweep") -> Sweep:
    """Check a sweep definition (the parsed TOML or JSON) and return it as a :class:`Sweep`.

    Raises
    ------
    DataError
        One line naming the file, the entry and the fault: an unknown key, case,
        tracker, parameter or metric, a bound outside a parameter's ``[min, max]``, a
        bad distribution, a non-positive number of samples.
    """
    if not isinstance(data, Mapping):
        fail(where, "expected a table of keys")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        fail(where, f"unknown key {unknown[0]!r}; expected {', '.join(TOP_KEYS)}")
    run = data.get("run", {})
    if not isinstance(run, Mapping):
        fail(where, "[run] must be a table")
    unknown = sorted(set(run) - set(RUN_KEYS))
    if unknown:
        fail(where, f"[run]: unknown key {unknown[0]!r}; expected {', '.join(RUN_KEYS)}")
    if "case" in run and "cases" in run:
        fail(where, "[run]: give case or cases, not both")
    cases = run.get("cases", [run.get("case", "step")])
    if isinstance(cases, str) or not isinstance(cases, list) or not cases:
        fail(where, "[run]: cases must be a non-empty list of case names")
    cases = tuple(_choice(c, list(CASES), where, "[run] case") for c in cases)
    if len(set(cases)) != len(cases):
        fail(where, "[run]: a case is listed twice")
    tracker = _choice(run["tracker"], TRACKERS, where, "[run] tracker") if "tracker" in run else None
    planner = _choice(run["planner"], list(PLANNERS), where, "[run] planner") if "planner" in run else None
    paper = run.get("paper")
    if paper is not None and not isinstance(paper, bool):
        fail(where, f"[run] paper = {paper!r} must be true or false")
    stop = check_positive(run["stop"], where, "[run] stop") if "stop" in run else None
    step = check_positive(run.get("step", 1e-3), where, "[run] step")

    params = data.get("parameters", {})
    if not isinstance(params, Mapping) or not params:
        fail(where, "[parameters] must name at least one parameter to vary")
    parameters = tuple(parse_parameter(name, spec, f"{where}: [parameters]") for name, spec in params.items())
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        fail(where, f"[parameters]: {next(n for n in names if names.count(n) > 1)} is given twice")
    random = tuple(p for p in parameters if p.distribution in RANDOM)
    samples = check_samples(data.get("samples", 1 if not random else 100), where, random)
    seed = check_seed(data.get("seed", 0), where)

    valid = [f"{c}.{k}" if len(cases) > 1 else k for c in cases for k in metric_names(c)]
    metrics = data.get("metrics", valid)
    if isinstance(metrics, str) or not isinstance(metrics, list) or not metrics:
        fail(where, "metrics must be a non-empty list of names")
    for m in metrics:
        if m not in valid:
            hint = " (with several cases write case.metric)" if len(cases) > 1 and "." not in str(m) else ""
            fail(where, f"unknown metric {m!r}{hint}; choose from {', '.join(valid)}")
    limits_in = data.get("limits", {})
    if not isinstance(limits_in, Mapping):
        fail(where, "[limits] must be a table of metric = { min = ..., max = ... }")
    limits = {}
    for m, lim in limits_in.items():
        if m not in metrics:
            fail(where, f"[limits]: {m!r} is not among the metrics collected")
        if not isinstance(lim, Mapping) or not lim or set(lim) - {"min", "max"}:
            fail(where, f"[limits]: {m} must be {{ min = ... }}, {{ max = ... }} or both")
        lo = finite_number(lim["min"], where, f"[limits] {m}.min") if "min" in lim else None
        hi = finite_number(lim["max"], where, f"[limits] {m}.max") if "max" in lim else None
        if lo is not None and hi is not None and not lo <= hi:
            fail(where, f"[limits]: {m} min = {lo:g} is above max = {hi:g}")
        limits[m] = (lo, hi)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        fail(where, f"name = {name!r} must be a non-empty string")
    return Sweep(name=name, cases=cases, tracker=tracker, planner=planner, paper=paper, stop=stop,
                 step=step, parameters=parameters, samples=samples, seed=seed, metrics=tuple(metrics),
                 limits=limits, description=str(data.get("description", "")))


def read_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file: TOML (``.toml``) or JSON (anything else)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DataError(f"sweep file {path}: {exc.strerror or exc}") from None
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        else:
            data = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        kind = "TOML" if path.suffix.lower() == ".toml" else "JSON"
        raise DataError(f"sweep file {path}: not valid {kind} ({exc})") from None
    return parse_sweep(data, f"sweep file {path}", default_name=path.stem)

