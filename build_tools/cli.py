"""The ``grindfmu`` command line: a thin argparse layer over the library functions."""
from __future__ import annotations

import argparse
import json
import math
import sys

from fmu_src.trackers import TRACKERS

from .cases import CASES
from .errors import GrindfmuError
from .experiments import SimulationSettings, run_case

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
    "disturbance_peak_deviation_N": ("disturbance peak deviation [N]", ".2f"),
    "disturbance_recovery_time_s": ("disturbance recovery time (1 N) [s]", ".3f"),
    "sim_time_s": ("simulated time [s]", ".3f"),
    "wall_time_s": ("wall time [s]", ".3f"),
}


def format_metrics(metrics: dict) -> str:
    """The metrics as an aligned two-column table."""
    lines = []
    for key, value in metrics.items():
        label, fmt = METRIC_LABELS.get(key, (key, ".4g"))
        text = "n/a" if isinstance(value, float) and math.isnan(value) else format(value, fmt)
        lines.append(f"  {label:<40} {text:>10}")
    return "\n".join(lines)


def _json_safe(obj: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in obj.items()}


def cmd_run(args: argparse.Namespace) -> int:
    settings = SimulationSettings(stop_time=args.stop, step=args.step, engine=args.engine)
    result = run_case(args.case, args.tracker, settings, out_dir=args.out)
    print(f"{result.case.title}, tracker {args.tracker.upper()} ({args.engine} engine)")
    print(format_metrics(result.metrics))
    for path in result.files:
        print(f"wrote {path}")
    if args.json:
        print(json.dumps(_json_safe(result.summary())))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grindfmu", description=__doc__)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate one tracking case and print its metrics")
    run.add_argument("--case", choices=list(CASES), default="step")
    run.add_argument("--tracker", choices=TRACKERS, default="psmc")
    run.add_argument("--stop", type=float, default=None, help="simulated time [s] (default: the case's)")
    run.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    run.add_argument("--engine", choices=["python"], default="python",
                     help="python: plain-Python closed loop")
    run.add_argument("--out", default="out", help="folder for the CSV and PNG files")
    run.add_argument("--json", action="store_true", help="print a JSON object on the last line")
    run.set_defaults(func=cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``grindfmu`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (GrindfmuError, ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        print(f"grindfmu {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
