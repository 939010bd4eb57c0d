"""Self-commissioning against the shipped planner and an offline fit, on a seeded family of generated cylinders.

For the design cylinder and each cylinder of :func:`build_tools.cosim.variants.plant_variants`
(the tool mass set on the controller as a user would), the chirp of case 3 is run with:

* the **shipped** planner (``run --case chirp``);
* the shipped planner **adapted** by commissioning: ``run --case commission`` with
  ``planner_adaptation`` on; its metrics are the chirp's after the 40 s drive;
* an **offline fit**: ``identify --model drnn-pi`` on the cylinder's own ``record --signal
  train`` data, then ``run --case chirp --planner FIT``;

each with the force trim off and on, on the plain-Python engine. Usage::

    python -m grindfmu.build_tools.report.commissioning_report --out out/commissioning

writes ``commissioning.json`` (every figure), ``commissioning.md`` (the table) and
``commissioning_convergence.png`` (the weights and the force error over the commissioning run
of the design cylinder and of the first variant); the fits are kept in ``fits/`` and reused.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grindfmu.build_tools.cosim.variants import plant_variants
from grindfmu.build_tools.experiments.cases import COMMISSION_TIME, get_case
from grindfmu.build_tools.experiments.run import SimulationSettings, run_case
from grindfmu.build_tools.files import write_text
from grindfmu.build_tools.report.plots import save_png, subplots
from grindfmu.fmu_src.closed_loop import run_closed_loop
from grindfmu.fmu_src.registry import MODELS

TRIM_OFF = {"force_trim_gain": 0.0, "force_trim_kp": 0.0}  #: the force trim off (its gains at 0)
ADAPT = {"planner_adaptation": True}
PLANNERS = ("shipped", "adapted", "offline fit")


def offline_fit(plant: dict, path: Path, *, seed: int = 0) -> Path:
    """``record --signal train --seed SEED`` on ``plant`` and ``identify --model drnn-pi`` on it, saved to ``path``
    (reused if it is there)."""
    from grindfmu.build_tools.identification.recording import record
    from grindfmu.build_tools.identification.search import search_model
    if not path.exists():
        data = record("train", seed=seed, plant=plant)
        period = float(data["time"][1] - data["time"][0])
        fit = search_model("drnn-pi", data["cylinder_force"], data["pressure"], sample_period=period, progress=False)
        path.parent.mkdir(parents=True, exist_ok=True)
        fit.model.save(path)
    return path


def cylinder_rows(name: str, plant: dict, fit: Path) -> list[dict]:
    """The six chirps of one cylinder: each planner with the trim off and on."""
    settings = SimulationSettings(engine="python")
    known = {"m_l": plant["m_l"]} if "m_l" in plant else {}
    rows = []
    for trim in (False, True):
        base = {**known, **({} if trim else TRIM_OFF)}
        runs = {"shipped": run_case("chirp", settings=settings, controller_values=base, plant_values=plant),
                "adapted": run_case("commission", settings=settings, controller_values={**base, **ADAPT},
                                    plant_values=plant),
                "offline fit": run_case("chirp", settings=settings, planner=str(fit), controller_values=base,
                                        plant_values=plant)}
        for planner, r in runs.items():
            rows.append({"cylinder": name, "planner": planner, "trim": trim,
                         "max_abs_force_error_N": r.metrics["max_abs_force_error_N"],
                         "rms_force_error_N": r.metrics["rms_force_error_N"],
                         "rms_pressure_error_bar": r.metrics["rms_pressure_error_bar"]})
    return rows


def convergence(plant: dict) -> dict[str, np.ndarray]:
    """The commissioning run with the weights sampled every step: time, force error, weight offsets."""
    known = {"m_l": plant["m_l"]} if "m_l" in plant else {}
    controller = MODELS["controller"].model({**known, **TRIM_OFF, **ADAPT})
    adaptation = controller.planner.adaptation
    case = get_case("commission")
    weights = []

    def signals(t):
        weights.append(list(adaptation.weights))
        return case.signals(t)
    out = run_closed_loop(signals, case.stop_time, controller=controller, plant=MODELS["plant"].model(plant))
    w = np.array(weights[1:]) - np.array(adaptation.shipped)  # signals(0) is called once more to start the plant
    return {"time": np.array(out["time"]), "error": np.array(out["force_ref"]) - np.array(out["force"]),
            "weights": w}


def plot_convergence(runs: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    """Weight offsets from the shipped ones and the force error over the commissioning runs."""
    fig, axes = subplots(2, len(runs), figsize=(6.5 * len(runs), 5.5), sharex=True, squeeze=False)
    for k, (name, r) in enumerate(runs.items()):
        top, bottom = axes[0][k], axes[1][k]
        t, w = r["time"], r["weights"]
        top.plot(t, w[:, 0] * 100.0, label="w0 x 100 N", lw=1.2)
        top.plot(t, w[:, 1:-1] * 100.0, lw=0.6, color="0.6")
        top.plot(t, w[:, -1], label="bias", lw=1.2)
        top.set(title=f"{name}: weights - shipped [bar]", ylabel="bar")
        top.legend(loc="best", fontsize=8)
        window = max(1, int(round(0.5 / (t[1] - t[0]))))
        rms = np.sqrt(np.convolve(r["error"] ** 2, np.ones(window) / window, mode="same"))
        bottom.plot(t, np.abs(r["error"]), lw=0.4, color="0.7", label="|reference - force|")
        bottom.plot(t, rms, lw=1.2, label="0.5 s RMS")
        bottom.axvline(COMMISSION_TIME, color="k", lw=0.8, ls="--")
        bottom.set(xlabel="time [s]", ylabel="N", ylim=(0, 20),
                   title="reference - force (peaks: the shaper's lag; - - chirp)")
        bottom.legend(loc="upper right", fontsize=8)
    return save_png(fig, path)


def table(rows: list[dict]) -> str:
    """The markdown table: per cylinder, max / RMS force error of each planner, trim off and on."""
    cylinders = list(dict.fromkeys(r["cylinder"] for r in rows))
    head = ["cylinder"] + [f"{p}, trim {'on' if trim else 'off'}" for trim in (False, True) for p in PLANNERS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by = {(r["cylinder"], r["planner"], r["trim"]): r for r in rows}
    for c in cylinders:
        cells = [f"{by[c, p, trim]['max_abs_force_error_N']:.2f} / {by[c, p, trim]['rms_force_error_N']:.2f}"
                 for trim in (False, True) for p in PLANNERS]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/commissioning")
    parser.add_argument("--variants", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0, help="seed of the first variant")
    args = parser.parse_args(argv)
    out = Path(args.out)
    cylinders = {"design": {}, **{f"variant {args.seed + k}": p
                                  for k, p in enumerate(plant_variants(args.variants, seed=args.seed))}}
    rows = []
    for name, plant in tqdm(cylinders.items(), desc="cylinders"):
        fit = offline_fit(plant, out / "fits" / f"{name.replace(' ', '_')}.json")
        rows += cylinder_rows(name, plant, fit)
    write_text(out / "commissioning.json", json.dumps(rows, indent=1))
    write_text(out / "commissioning.md", "max / RMS chirp force error [N]\n\n" + table(rows))
    first = next(iter(list(cylinders)[1:]), "design")
    plot_convergence({n: convergence(cylinders[n]) for n in ("design", first)}, out / "commissioning_convergence.png")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
