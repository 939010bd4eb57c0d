"""The ``grindfmu`` command line: a thin argparse layer over the library functions.

Every error is one line on stderr and exit code 2 (``--debug`` shows the traceback);
``validate`` exits 1 when the files it read have problems. Each command imports the modules
it runs when it runs (the plots, the fitters, Dask), so that ``--help`` and ``--version``
answer at once; the CLI is the top of the layers, so none of these imports points up.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from importlib import metadata
from pathlib import Path

from grindfmu.build_tools.cosim.parameters import read_plant_params
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.errors import DataError, GrindfmuError
from grindfmu.build_tools.experiments.cases import RUN_CASES
from grindfmu.build_tools.experiments.run import (
    PLANNERS,
    SENSOR_NOISE,
    SimulationSettings,
    run_case,
)
from grindfmu.build_tools.experiments.signals import case_from_csv
from grindfmu.build_tools.export.fmus import RUNTIMES
from grindfmu.build_tools.export.sources import PLATFORMS
from grindfmu.fmu_src.controller.trackers import TRACKERS
from grindfmu.fmu_src.registry import MODELS

#: metric key -> (label, format) for the printed table
METRIC_LABELS = {
    "pressure_overshoot_pct": ("pressure overshoot [%]", ".2f"),
    "force_overshoot_pct": ("force overshoot [%]", ".2f"),
    "rise_time_s": ("force rise time 10-90 % [s]", ".3f"),
    "settling_time_s": ("force settling time 2 % [s]", ".3f"),
    "steady_state_force_error_N": ("steady-state force error [N]", ".3f"),
    "max_abs_force_error_N": ("max |force error| after 0.5 s [N]", ".3f"),
    "rms_force_error_N": ("RMS force error after 0.5 s [N]", ".3f"),
    "rms_pressure_error_bar": ("RMS pressure error after 0.5 s [bar]", ".4f"),
    "control_energy_V2s": ("control energy [V^2 s]", ".2f"),
    "voltage_kick_V": ("voltage kick at the step (5 ms) [V]", ".3f"),
    "voltage_total_variation_V": ("voltage total variation after 0.5 s [V]", ".1f"),
    "voltage_reversals_per_s": ("voltage reversals per second", ".1f"),
    "disturbance_peak_deviation_N": ("disturbance peak |F - F_ref| [N]", ".2f"),
    "pressure_recovery_time_s": ("pressure recovery time (0.02 bar) [s]", ".3f"),
    "force_recovery_time_s": ("force recovery time (1 N) [s]", ".3f"),
    "sim_time_s": ("simulated time [s]", ".3f"),
    "wall_time_s": ("wall time [s]", ".3f"),
}


def format_metrics(metrics: dict) -> str:
    """The metrics as an aligned two-column table."""
    lines = []
    for key, value in metrics.items():
        label, fmt = METRIC_LABELS.get(key, (key, ".4g"))
        if value is None:
            text = "not recovered"
        else:
            text = "n/a" if isinstance(value, float) and math.isnan(value) else format(value, fmt)
        lines.append(f"  {label:<40} {text:>10}")
    return "\n".join(lines)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help, with ``(default: ...)`` after every option whose help does not state it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line: ``grindfmu CMD: error: ...``, exit 2."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text} must be a positive finite number")
    return value


def _integer(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{text} must be a {what} integer")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    return _integer(text, 1, "positive")


def natural_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    return _integer(text, 0, "non-negative")


def version() -> str:
    """The installed grindfmu's version."""
    try:
        return metadata.version("grindfmu")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare source tree
        return "unknown (not installed)"


def _json_safe(obj: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in obj.items()}


def cmd_build(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.export.fmus import build_all
    from grindfmu.fmu_src.controller.planner_files import given_planner
    from grindfmu.modeldescription import fmu_problems
    options = {CONTROLLER: given_planner(args.planner)} if args.planner else {}
    bad = 0
    for path in build_all(args.out, runtime=args.runtime, fmi_version=args.fmi_version, options=options,
                          platforms=args.platforms).values():
        problems = fmu_problems(path)
        bad += len(problems)
        print(f"wrote {path}" + (f" ({len(problems)} validation problems)" if problems else ""))
        for p in problems:
            print(f"  {p}")
    return 1 if bad else 0


def cmd_crosscheck(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.experiments.crosscheck import validate_crosscheck, write_crosscheck
    folders = write_crosscheck(args.out, runtime=args.runtime, stop_time=args.stop)
    for folder in folders:
        print(f"wrote {folder}")
    count, problems = validate_crosscheck(args.out)
    print(f"validated {count} FMUs of {args.out} with fmpy's cross-check helpers: "
          + ("no problems found" if not problems else f"{len(problems)} problems"))
    for problem in problems:
        print(f"  {problem}")
    return 1 if problems else 0


def readable_fmu(path: str) -> Path:
    """``path`` if it is a readable zip or an extracted FMU folder; DataError (exit 2) otherwise."""
    import zipfile
    p = Path(path)
    if p.is_dir():
        if not (p / "modelDescription.xml").is_file():
            raise DataError(f"{path}: a folder without modelDescription.xml is not an extracted FMU")
        return p
    if not p.exists():
        raise DataError(f"{path}: no such file")
    try:
        with zipfile.ZipFile(p) as z:
            z.getinfo("modelDescription.xml")
    except (OSError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: not an FMU (not a readable zip: {exc})") from None
    except KeyError:
        raise DataError(f"{path}: not an FMU (no modelDescription.xml in the zip)") from None
    return p


def cmd_validate(args: argparse.Namespace) -> int:
    from grindfmu.modeldescription import fmu_problems
    for path in args.fmu:
        readable_fmu(path)
    total = 0
    for path in args.fmu:
        problems = fmu_problems(path)
        total += len(problems)
        print(f"{path}: " + ("no problems found" if not problems else f"{len(problems)} problems"))
        for p in problems:
            print(f"  {p}")
    return 1 if total else 0


def parameter_rows(md) -> list[tuple[str, ...]]:
    """The parameters of an fmpy model description: name, type, unit, start, min, max, items, description."""
    rows = []
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        declared = v.declaredType
        items = ", ".join(f"{i.value} = {i.name}" for i in (getattr(declared, "items", None) or []))
        unit = v.unit or (getattr(declared, "unit", None) or "")
        lo = v.min if v.min is not None else getattr(declared, "min", None)
        hi = v.max if v.max is not None else getattr(declared, "max", None)
        rows.append((v.name, v.type, unit, "" if v.start is None else str(v.start), "" if lo is None else str(lo),
                     "" if hi is None else str(hi), items, v.description or ""))
    return rows


def cmd_info(args: argparse.Namespace) -> int:
    from fmpy import read_model_description
    from fmpy.util import fmu_info
    path = readable_fmu(args.fmu)
    try:
        description = read_model_description(str(path))  # validates it against the schema
    except Exception as exc:  # fmpy raises its ValidationError, or lxml's and the zip's errors
        from grindfmu.modeldescription import fmu_problems
        problems = fmu_problems(path) or [" ".join(str(exc).split())]
        raise DataError(f"{path}: not a valid FMU: {problems[0]}"
                        + (f" (and {len(problems) - 1} more: grindfmu validate lists them)" if len(problems) > 1
                           else "")) from None
    print(fmu_info(str(path)).rstrip())
    header = ("name", "type", "unit", "start", "min", "max", "items")
    rows = parameter_rows(description)
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    print("\nParameters\n")
    print("  " + "  ".join(h.ljust(w) for h, w in zip(header, widths)) + "  description")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1])
    return 0


#: controller parameters that ``run`` sets by an option of their own (it names the output files): name -> (what, option)
OPTION_OF = {"tracker": ("tracker", "--tracker"), "planner_model": ("planner", "--planner"),
             "paper_configuration": ("paper's configuration", "--paper")}


def assignments(texts: list[str]) -> tuple[dict, dict]:
    """The ``--set NAME=VALUE`` values, checked against the spec: (controller values, plant values)."""
    from grindfmu.build_tools.cosim.parameters import parse_assignment
    values: dict[str, dict] = {CONTROLLER: {}, PLANT: {}}
    for text in texts:
        component, name, value = parse_assignment(text)
        if component == CONTROLLER and name in OPTION_OF:
            what, option = OPTION_OF[name]
            raise DataError(f"--set {text}: choose the {what} with {option}, which also names the output files")
        values[component][name] = value
    return values[CONTROLLER], values[PLANT]


def cmd_run(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.report.runs import write_run
    settings = SimulationSettings(stop_time=args.stop, step=args.step, engine=args.engine,
                                  fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, fmi_version=args.fmi_version)
    controller_values, set_plant = assignments(args.set)
    case = case_from_csv(args.input, step=args.step) if args.input else args.case
    plant_values = read_plant_params(args.plant_params) if args.plant_params else {}
    if args.sensor_noise:
        plant_values.update(SENSOR_NOISE)
    plant_values.update(set_plant)
    if args.save_planner and args.engine != "python":
        raise DataError("--save-planner needs --engine python: the FMUs keep the adapted weights inside their state")
    result = run_case(case, args.tracker, settings, planner=args.planner, paper=args.paper or None,
                      controller_values=controller_values, plant_values=plant_values, progress=not args.quiet)
    print(f"{result.title} ({args.engine} engine, step {args.step:g} s)")
    print(format_metrics(result.metrics))
    for path in write_run(result, args.out):
        print(f"wrote {path}")
    if args.save_planner:
        from grindfmu.fmu_src.controller.hysteresis import load_model
        load_model(result.planner_model).save(args.save_planner)
        print(f"wrote {args.save_planner}")
    if args.json:
        print(json.dumps(_json_safe(result.summary())))
    return 0


def cmd_experiments(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.report.experiments_report import run_experiments
    settings = SimulationSettings(step=args.step, engine=args.engine,
                                  fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None)
    report = run_experiments(args.out, settings=settings, progress=not args.quiet,
                             identification=not args.no_identification, variants=args.variants)
    print(f"wrote {report}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.experiments.tuning import defaults, tune_all
    from grindfmu.build_tools.files import write_text
    result = tune_all(workers=args.workers, progress=not args.quiet, passes=args.passes,
                      log=lambda line: print(line, flush=True))
    shipped = defaults()
    for key in ("pd", "pid", "psmc", "lead_time", "force_trim", "shaper"):
        print(f"{key:<11} tuned {json.dumps(result[key], sort_keys=True)}")
        print(f"{'':<11} shipped {json.dumps(shipped[key], sort_keys=True)}")
    if args.out:
        print(f"wrote {write_text(args.out, json.dumps(result, indent=1, sort_keys=True, default=str))}")
    return 0


def cmd_ssp(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.cosim.ssp import write_ssp
    from grindfmu.build_tools.experiments.cases import get_case
    from grindfmu.build_tools.export.fmus import fmus_for
    step = get_case("step")
    fmus = fmus_for(args.fmu_dir, fmi_version=None if args.fmu_dir else args.fmi_version)
    path = write_ssp(args.out, fmus, name=step.name, signals=step.signals, step=args.step, stop_time=args.stop)
    print(f"wrote {path}")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.identification.recording import record, write_bench_csv
    plant = read_plant_params(args.plant_params) if args.plant_params else None
    data = record(args.signal, seed=args.seed, duration=args.duration, plant=plant,
                  scale=args.scale == "range")
    path = write_bench_csv(args.out, data)
    which = f"the cylinder of {args.plant_params}" if plant else "the design cylinder"
    print(f"recorded {args.signal} (seed {args.seed}): {len(data['time'])} samples, "
          f"{data['time'][-1]:g} s on the load-cell bench with {which} -> {path}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.identification.data import SKIP
    from grindfmu.build_tools.identification.evaluators import rmse
    from grindfmu.build_tools.identification.fitters import fit_model
    from grindfmu.build_tools.identification.recording import read_bench_csv
    from grindfmu.build_tools.identification.scores import coverage
    from grindfmu.build_tools.identification.search import search_model
    from grindfmu.build_tools.identification.training_record import FOLD_BLOCK, FOLDS
    columns = (args.input_column, args.output_column)
    train = read_bench_csv(args.data, columns)
    checks = {Path(v).name: read_bench_csv(v, columns) for v in args.validate}
    period = float(train["time"][1] - train["time"][0])
    force, pressure = train[args.input_column], train[args.output_column]
    if args.no_search:
        fit = fit_model(args.model, force, pressure, sample_period=period)
    else:
        fit = search_model(args.model, force, pressure, sample_period=period, progress=not args.quiet,
                           validate={name: (d[args.input_column], d[args.output_column]) for name, d in checks.items()}
                           or None)
    fit.model.save(args.out)
    scores = {name: rmse(fit.model, d[args.input_column], d[args.output_column], sample_period=period)
              for name, d in checks.items()}
    covered = {name: coverage(force, d[args.input_column], period) for name, d in checks.items()}
    best = next((c for c in fit.search if c["validation_score_bar"] == fit.validation_score), {})
    if fit.search:
        print(f"{args.model}: {len(fit.search)} candidate settings scored by {FOLDS}-fold validation on "
              f"{Path(args.data).name} (folds interleaved in {FOLD_BLOCK:g} s blocks, each predicted by the fit on "
              "the others); chosen: " + ", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) else f"{k} {v}"
                                                  for k, v in fit.settings.items()))
        print(f"  held-out RMSE on {Path(args.data).name}: {fit.validation_rmse:.4f} bar (slow / middle / fast "
              "motion " + " / ".join(f"{x:.4f}" for x in best["validation_bands_bar"]) + " bar)")
        est = fit.regret["in_record"]
        print(f"  regret of the choice, estimated on the folds: {est['mean']:.3f} (largest {est['max']:.3f}); "
              "1 means the validation chose the best candidate")
        if "validate" in fit.regret:
            v = fit.regret["validate"]
            print(f"  regret on {', '.join(checks)}: {v['ratio']:.3f} (the chosen candidate's error there "
                  f"{v['chosen_bar']:.4f} bar, the best candidate's {v['oracle_bar']:.4f} bar; geometric means of "
                  "the files' RMSEs)")
    print(f"{args.model}: {args.input_column} -> {args.output_column}, refitted on all {fit.n_samples} samples; "
          f"{fit.fit_time:.2f} s in all; RMSE after the first {SKIP:g} s of each file, every model started "
          "at rest at the file's first input:")
    print(f"  {Path(args.data).name + ' (training)':<40} {fit.train_rmse:.4f} bar")
    for name, value in scores.items():
        print(f"  {name:<40} {value:.4f} bar")
    for name, c in covered.items():
        for line in c["warnings"]:
            print(f"warning: {name}: {line} (the model extrapolates there)", file=sys.stderr)
    print(f"wrote {args.out}")
    if args.plot:
        from grindfmu.build_tools.identification.evaluators import evaluate
        from grindfmu.build_tools.report.identification_report import plot_fit
        for name, d in {Path(args.data).name: train, **checks}.items():
            v = d[args.input_column]
            path = plot_fit(Path(args.plot) / f"{Path(name).stem}_{args.model}.png", d["time"], v,
                            d[args.output_column], {args.model: evaluate(fit.model, v)},
                            title=f"{args.model} on {name}" + (" (training)" if d is train else " (held out)"))
            print(f"wrote {path}")
    if args.json:
        print(json.dumps({"model": args.model, "train_rmse_bar": fit.train_rmse,
                          "validate_rmse_bar": scores, "fit_time_s": fit.fit_time,
                          "settings": fit.settings,
                          "holdout": {"folds": FOLDS, "block_s": FOLD_BLOCK} if fit.search else None,
                          "holdout_score_bar": fit.validation_score, "holdout_rmse_bar": fit.validation_rmse,
                          "holdout_bands_bar": best.get("validation_bands_bar"), "regret": fit.regret,
                          "coverage": covered, "candidates": fit.search, "info": fit.info}, allow_nan=False))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from grindfmu.build_tools.report.sweep_report import write_report
    from grindfmu.build_tools.sweep.file import read_sweep
    from grindfmu.build_tools.sweep.run import run_sweep
    sweep = read_sweep(args.file).replace(samples=args.samples, seed=args.seed, stop=args.stop)
    out = Path(args.out) if args.out else Path("out") / f"sweep_{sweep.name}"
    outcome = run_sweep(sweep, out, engine=args.engine, runtime=args.runtime, scheduler=args.scheduler,
                        workers=args.workers, batch_size=args.batch_size, retries=args.retries,
                        fmu_dir=args.fmu_dir, table_format=args.format, retry_failed=args.retry_failed,
                        progress=not args.quiet)
    write_report(sweep, outcome, out, engine=args.engine, runtime=args.runtime)
    print(f"{sweep.name}: {outcome.samples} samples, {outcome.ok} ok, {outcome.failed} failed; ran {outcome.ran} "
          f"in {outcome.run_time_s:.1f} s ({outcome.samples_per_s:.2f} samples/s)")
    for path in (outcome.results, outcome.summary, *outcome.plots):
        print(f"wrote {path}")
    if args.json:
        print(json.dumps(outcome.to_json()))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.sweep or args.fits or not args.hil:
        args.stop = args.stop or 2.0
    if args.sweep:
        from grindfmu.build_tools.bench.sweep import format_sweep_benchmark, sweep_benchmark
        result = sweep_benchmark(args.fmu_dir, samples=args.samples, stop_time=args.stop, repeats=args.repeats or 3,
                                 progress=not args.quiet)
        print(format_sweep_benchmark(result))
        if args.json:
            print(json.dumps(result))
        return 0
    if args.fits:
        from grindfmu.build_tools.bench.fits import fit_benchmark, format_fit_benchmark
        print("hysteresis fits with their hyperparameter search on the seeded training record, "
              "one after another in one process", flush=True)
        times = fit_benchmark(report=lambda line: print(line, flush=True))
        print(format_fit_benchmark(times))
        if args.json:
            print(json.dumps(times))
        return 0
    if args.hil:
        from grindfmu.build_tools.bench.determinism import STOP_TIME, format_determinism, measure
        stop = args.stop or STOP_TIME
        print(f"C twins in the native master, every case for {stop:g} s at 1 ms: instructions per doStep "
              "(valgrind), allocations and system calls between the first and the last doStep", flush=True)
        results = measure(stop_time=stop, progress=not args.quiet)
        print(format_determinism(results))
        if args.json:
            print(json.dumps([{"case": r.case, "allocations": r.allocations, "system_calls": len(r.system_calls),
                               **{f"{c}_doStep_instructions_{k}": getattr(cost, k) for c, cost in r.costs.items()
                                  for k in ("mean", "worst")}} for r in results]))
        return 0
    from grindfmu.build_tools.bench.loop import benchmark, format_benchmark
    repeats = args.repeats or 5
    result = benchmark(args.fmu_dir, stop_time=args.stop, repeats=repeats, progress=not args.quiet)
    print(f"40 N step, {args.stop:g} s at 1 ms, median of {repeats} interleaved runs")
    print(format_benchmark(result))
    if args.json:
        print(json.dumps(result))
    return 0


#: the controller FMU's start values and spec: the defaults of the options that set them
START = MODELS[CONTROLLER].start_values()
SPEC = MODELS[CONTROLLER].spec
FMU_DIR_HELP = ("prebuilt FMUs (grindfmu build --out DIR), run as they are and never rebuilt; default: grindfmu's "
                "cache, rebuilt there when stale ($GRINDFMU_CACHE, else ~/.cache/grindfmu)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="grindfmu", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"grindfmu {version()}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="simulate one tracking case and print its metrics")
    run.add_argument("--case", choices=list(RUN_CASES), default="step", help="tracking case of Experiment 2, or "
                     "commission: the commissioning drive, then the chirp (planner_adaptation)")
    run.add_argument("--input", metavar="CSV", help="experiment inputs from a CSV with a time column "
                     "(force_ref, angle, surface_offset, disturbance_force, valve_disturbance; no other column); "
                     "replaces --case")
    run.add_argument("--tracker", choices=TRACKERS, default=None,
                     help=f"pressure tracker (default: the FMU's start value, {TRACKERS[START['tracker']]})")
    run.add_argument("--stop", type=positive_float, default=None,
                     help="simulated time [s], at least 10 controller periods (default: the case's)")
    run.add_argument("--step", type=positive_float, default=SPEC.step_size,
                     help="communication step [s]: a positive multiple n of the controller period T, which runs "
                          "n samples per step (default: the FMUs' default experiment, %(default)s)")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set an FMU parameter by its FMI name, checked against its type, unit and bounds "
                          "(repeatable; plant.NAME or controller.NAME where both FMUs have it; a Real may carry "
                          "its declared unit: --set T=0.002s)")
    run.add_argument("--engine", choices=["fmu", "python"], default="fmu",
                     help="fmu: co-simulate the two FMUs with fmpy; python: the plain-Python closed loop")
    run.add_argument("--fmu-dir", metavar="DIR", help=FMU_DIR_HELP)
    run.add_argument("--out", default="out", help="folder for the CSV and the PNG, named "
                     "CASE_ENGINE_TRACKER_PLANNER[_paper][_noise][_set-HASH], PLANNER the planner file's stem "
                     "(static: the static line; a file given by its path adds a digest of it)")
    run.add_argument("--planner", default=None, metavar="{" + ",".join(PLANNERS) + ",FILE.json}",
                     help=f'drnn-pi: the identified model every controller FMU ships (planner_model = '
                          f'"{PLANNERS["drnn-pi"]}"), the paper\'s planner; static: the line p = (F + F_0)/A; or a '
                          f'model JSON from grindfmu identify (default: the FMU\'s start value, '
                          f'"{START["planner_model"]}")')
    run.add_argument("--paper", action="store_true",
                     help="the paper's exact configuration (paper_configuration = true): the reference planned as it "
                          "comes, not shaped, and the force trim off (default: the FMU's start values, the "
                          "recommended configuration)")
    run.add_argument("--plant-params", metavar="JSON", help="a JSON object file of plant parameters by FMI "
                     "name (e.g. a plant variant), set on the plant in both engines")
    run.add_argument("--sensor-noise", action="store_true",
                     help="Gaussian noise on the measured force and pressure (the plant's noise_seed, "
                          "force_noise and pressure_noise; default: off)")
    run.add_argument("--fmi-version", type=int, choices=[2, 3], default=2,
                     help="FMI version of the FMUs the fmu engine runs")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--json", action="store_true", help="print a JSON object on the last line")
    run.add_argument("--save-planner", metavar="FILE", help="write the controller's inverse model at the run's "
                     "end (adapted, with --set planner_adaptation=true) as a planner JSON that identify, run "
                     "--planner and build --planner take (needs --engine python)")
    run.set_defaults(func=cmd_run)

    exp = sub.add_parser("experiments", help="run the 5 cases with every tracker (and the trim, noise, static "
                         "planner and plant-variant rows) and write OUT/report.md")
    exp.add_argument("--out", default="out/experiments", help="folder for report.md, its CSVs and figures")
    exp.add_argument("--step", type=positive_float, default=SPEC.step_size,
                     help="communication step [s], a multiple of the controller period")
    exp.add_argument("--engine", choices=["fmu", "python"], default="fmu",
                     help="fmu: the FMUs under fmpy; python: the plain-Python closed loop")
    exp.add_argument("--fmu-dir", metavar="DIR", help=FMU_DIR_HELP)
    exp.add_argument("--quiet", action="store_true", help="no progress bar")
    exp.add_argument("--no-identification", action="store_true",
                     help="leave out Experiment 1 (Table 1, its robustness over 8 generated cylinders x 2 training "
                          "seeds, and the loop figures: minutes of fitting)")
    exp.add_argument("--variants", type=positive_int, default=8, help="seeded plant variants of the robustness table")
    exp.set_defaults(func=cmd_experiments)

    tune = sub.add_parser("tune", help="rerun the written tuning rules of the trackers, the planner's lead and "
                          "the force trim (build_tools/experiments/tuning.py); prints the tuned and the shipped values")
    tune.add_argument("--out", help="JSON file with everything each rule measured")
    tune.add_argument("--workers", type=positive_int, default=2, help="worker processes")
    tune.add_argument("--passes", type=positive_int, default=2, help="passes of the PSMC's coordinate descent")
    tune.add_argument("--quiet", action="store_true", help="no progress bar")
    tune.set_defaults(func=cmd_tune)

    build = sub.add_parser("build", help="build and validate "
                           + " and ".join(f"{e.name}.fmu" for e in MODELS.values()))
    build.add_argument("--out", default="out/fmus", help="folder for the FMUs")
    build.add_argument("--planner", metavar="JSON", help="an identified hysteresis model (grindfmu identify) "
                       "to ship in the controller and select (default: the dRNN-PI every controller FMU ships, "
                       f"planner_model = \"{START['planner_model']}\")")
    build.add_argument("--runtime", choices=RUNTIMES, default="python",
                       help="python: Python-backed FMUs on the embedded-Python runtime; "
                            "c: their C-source twins (both compiled with zig cc)")
    build.add_argument("--fmi-version", type=int, choices=[2, 3], default=2, help="FMI version of the FMUs")
    build.add_argument("--platforms", default="all", metavar="host|all|LIST",
                       help="the binaries each FMU carries: all (FMI 2.0: " + ", ".join(PLATFORMS[2])
                            + "; FMI 3.0: " + ", ".join(PLATFORMS[3]) + "), host (this machine's), "
                            "or a comma-separated list of those")
    build.set_defaults(func=cmd_build)

    xc = sub.add_parser("crosscheck", help="write the FMI cross-check tree of the FMI 2.0 FMUs "
                        "(fmus/2.0/cs/<platform>/grindfmu/<version>/<Model>/) and validate it with fmpy")
    xc.add_argument("--out", required=True, help="folder of the tree (the root of a cross-check repository)")
    xc.add_argument("--runtime", choices=RUNTIMES, default="c",
                    help="c: the C twins (an importing tool needs no Python); python: the Python-backed FMUs")
    xc.add_argument("--stop", type=positive_float, default=2.0, help="simulated time of the 40 N step [s]")
    xc.set_defaults(func=cmd_crosscheck)

    validate = sub.add_parser("validate", help="check FMUs against the FMI schema and with fmpy (exit 1 on problems)")
    validate.add_argument("fmu", nargs="+", help="FMU files or extracted FMU folders")
    validate.set_defaults(func=cmd_validate)

    rec = sub.add_parser("record", help="drive the plant open loop on the load-cell bench and record it (CSV)")
    rec.add_argument("--signal", choices=["chirp", "multisine", "train"], required=True,
                     help="chirp, multisine: the paper's Experiment 1 cases; train: a seeded rich excitation")
    rec.add_argument("--seed", type=natural_int, default=0, help="seed of the signal")
    rec.add_argument("--duration", type=positive_float, default=None,
                     help="recorded time [s] (default: the signal's)")
    rec.add_argument("--plant-params", metavar="JSON", help="plant parameters by FMI name that differ from "
                     "the design cylinder (a JSON object, e.g. one of build_tools.cosim.variants)")
    rec.add_argument("--scale", choices=["range", "none"], default="range",
                     help="range: scale the signal from the design cylinder's force range to this "
                          "cylinder's; none: drive the design cylinder's newtons as they are")
    rec.add_argument("--out", required=True, help="CSV file: time, voltage, pressure, force, cylinder_force")
    rec.set_defaults(func=cmd_record)

    ident = sub.add_parser("identify", help="fit a force -> pressure hysteresis model to bench data")
    ident.add_argument("data", help="training CSV, as grindfmu record writes it")
    ident.add_argument("--model", choices=["pi", "rbf-pi", "drnn-pi"], required=True, help="hysteresis model")
    ident.add_argument("--out", required=True, help="parameter JSON, loadable by the controller FMU")
    ident.add_argument("--validate", nargs="*", default=[], metavar="CSV",
                       help="files to score the fit on (never fitted on), and to measure the search's regret on")
    ident.add_argument("--input-column", default="cylinder_force", help="model input (force) column")
    ident.add_argument("--output-column", default="pressure", help="model output (pressure) column")
    ident.add_argument("--no-search", action="store_true",
                       help="fit with the default settings instead of choosing them by 5-fold validation on the "
                            "training record")
    ident.add_argument("--plot", metavar="DIR", help="write PNGs per file: measured and fitted pressure against "
                       "time, force-pressure loops against the data, error histogram")
    ident.add_argument("--quiet", action="store_true", help="no progress bar")
    ident.add_argument("--json", action="store_true", help="print a JSON object on the last line")
    ident.set_defaults(func=cmd_identify)

    ssp = sub.add_parser("ssp", help="write an SSP 1.0 package of the closed loop on the 40 N step (both FMUs inside)")
    ssp.add_argument("--out", default="out/loop.ssp", help="the .ssp file")
    ssp.add_argument("--stop", type=positive_float, default=SPEC.stop_time, help="default experiment stop time [s]")
    ssp.add_argument("--step", type=positive_float, default=SPEC.step_size, help="communication step [s]")
    ssp.add_argument("--fmu-dir", metavar="DIR", help=FMU_DIR_HELP)
    ssp.add_argument("--fmi-version", type=int, choices=[2, 3], default=2, help="FMI version of the FMUs inside")
    ssp.set_defaults(func=cmd_ssp)

    bench = sub.add_parser("bench", help="per-step costs: FMU loop vs plain-Python loop, each FMU, real-time factor")
    bench.add_argument("--fmu-dir", metavar="DIR", help="prebuilt Python FMUs to time, never rebuilt (default: "
                       "grindfmu's cache); the C twins and the FMI 3.0 rows come from the cache")
    bench.add_argument("--stop", type=positive_float, default=None, help="simulated time per run [s] (default: 2; "
                       "20 with --hil)")
    bench.add_argument("--repeats", type=positive_int, default=None, help="interleaved runs of each configuration "
                       "(default: 5; 3 with --sweep)")
    bench.add_argument("--fits", action="store_true",
                       help="instead: fit time of each hysteresis model, its hyperparameter search included, "
                            "against the number of samples")
    bench.add_argument("--sweep", action="store_true",
                       help="instead: samples per second of grindfmu sweep, serially and on a LocalCluster of "
                            "1 .. cores workers, Python FMUs and C twins, and its per-sample overhead over a bare run")
    bench.add_argument("--hil", action="store_true",
                       help="instead: the C twins' doSteps on every case (HIL determinism): instructions per doStep "
                            "(mean, worst; valgrind), allocations (an LD_PRELOAD counter) and system calls (strace) "
                            "between the first and the last doStep")
    bench.add_argument("--samples", type=positive_int, default=32, help="samples per sweep of --sweep")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.add_argument("--json", action="store_true", help="print a JSON object on the last line")
    bench.set_defaults(func=cmd_bench)

    from grindfmu.build_tools.sweep.file import TABLE_FORMATS
    sweep = sub.add_parser("sweep", help="a Monte-Carlo or grid study of the closed loop on Dask "
                           "(see examples/sweep_*.toml)")
    sweep.add_argument("file", help="sweep file, TOML or JSON")
    sweep.add_argument("--samples", type=positive_int, help="random draws per grid point (default: the file's)")
    sweep.add_argument("--seed", type=natural_int, help="seed of the draws (default: the file's)")
    sweep.add_argument("--stop", type=positive_float,
                       help="simulated time of each case [s] (default: the file's, or the case's)")
    sweep.add_argument("--out", help="sweep folder: table, summary.md, plots, finished parts "
                       "(default: out/sweep_NAME); rerunning into it runs only the samples it lacks")
    sweep.add_argument("--engine", choices=["fmu", "python"], default="fmu",
                       help="fmu: co-simulate the two FMUs with fmpy; python: the plain-Python closed loop")
    sweep.add_argument("--runtime", choices=RUNTIMES, default="python",
                       help="python: the Python-backed FMUs; c: their C-source twins (fmu engine)")
    sweep.add_argument("--scheduler", default="local", metavar="{local,synchronous,tcp://HOST:PORT}",
                       help="local: a LocalCluster of worker processes; synchronous: in this process; "
                            "an address: a running Dask scheduler")
    sweep.add_argument("--workers", type=positive_int,
                       help="worker processes of the LocalCluster (default: the cores)")
    sweep.add_argument("--batch-size", type=positive_int,
                       help="samples per task (default: about 4 tasks per worker, at most 16)")
    sweep.add_argument("--retries", type=natural_int, default=2,
                       help="times a batch is given to another worker after its worker died")
    sweep.add_argument("--format", choices=TABLE_FORMATS, default="auto",
                       help="results table: parquet (needs pyarrow), csv, or auto (parquet if pyarrow is installed)")
    sweep.add_argument("--retry-failed", action="store_true", help="run the samples whose row says failed again")
    sweep.add_argument("--fmu-dir", metavar="DIR", help="prebuilt FMUs of --runtime, run as they are and never "
                       "rebuilt (default: grindfmu's cache)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument("--json", action="store_true", help="print a JSON object on the last line")
    sweep.set_defaults(func=cmd_sweep)

    info = sub.add_parser("info", help="print an FMU's model info (fmpy), its ports and its parameters with units, "
                          "bounds and enumeration items")
    info.add_argument("fmu", help="an FMU file or an extracted FMU folder")
    info.set_defaults(func=cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``grindfmu`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, see Parser.error), --help or --version
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"grindfmu {args.command}: interrupted", file=sys.stderr)
        return 130
    except (GrindfmuError, ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        print(f"grindfmu {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: still one line, with what to do
        if args.debug:
            raise
        print(f"grindfmu {args.command}: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(rerun with --debug for the traceback, and please report it)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
