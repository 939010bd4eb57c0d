"""Drive the controller FMU alone with fmpy.simulate_fmu from a CSV file of measured pressure and force.

This replays a log through the controller open loop, with no plant. It shows the valve
voltage the controller would command. The CSV has a ``time`` column [s] and one column
per input, named as the FMU's inputs: here ``pressure`` [bar], ``force`` [N] (the measured
contact force, which the controller starts from and its force trim corrects with) and
``force_ref`` [N]. Inputs the file does not have are held at their start values.

fmpy interpolates the inputs linearly between the rows. The controller accepts only
steps that are whole multiples of its period T = 1 ms, so the file must not contain
input events (repeated time stamps), at which fmpy would cut a step short. Always pass
``output_interval``: without it, fmpy picks the step from the default experiment and
doubles it until there are at most 1000 steps.

Run it with ``python -m grindfmu.examples.simulate_controller_with_csv``; it writes an example
CSV (a pressure rising from 0.73 toward 1.9 bar and a force toward 40 N, with sensor noise)
when none is given.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv

from grindfmu.build_tools.export.fmus import fmus_for
from grindfmu.build_tools.files import write_text

PERIOD = 1e-3  #: the controller's sampling period T [s]


def write_example_csv(path: str | Path, *, duration: float = 1.0, interval: float = 0.01) -> Path:
    """A log: first-order rises (tau 0.15 s) of the pressure 0.733 -> 1.9 bar and the force 0 -> 40 N with noise,
    and force_ref 40 N."""
    t = np.arange(0.0, duration + interval / 2, interval)
    rng = np.random.default_rng(0)
    rise = 1.0 - np.exp(-t / 0.15)
    pressure = 0.733 + (1.9 - 0.733) * rise + rng.normal(0.0, 0.005, t.size)
    force = 40.0 * rise + rng.normal(0.0, 0.3, t.size)
    lines = ["time,pressure,force,force_ref"] + [f"{ti:.6g},{pi:.6f},{fi:.4f},40.0"
                                                 for ti, pi, fi in zip(t, pressure, force)]
    return write_text(path, "\n".join(lines) + "\n")


def read_inputs(csv_path: str | Path, fmu_path: str | Path) -> np.ndarray:
    """The CSV as the structured array that ``simulate_fmu(input=...)`` takes, with every input of the FMU.

    Each input of the FMU that the file lacks becomes a column of its start value.
    """
    table = read_csv(str(csv_path))
    inputs = [v for v in read_model_description(str(fmu_path)).modelVariables if v.causality == "input"]
    unknown = set(table.dtype.names) - {"time"} - {v.name for v in inputs}
    if unknown:
        raise ValueError(f"{Path(csv_path).name}: {', '.join(sorted(unknown))} are not inputs of the FMU")
    columns = ["time"] + [v.name for v in inputs]
    out = np.zeros(table.shape, dtype=[(name, np.float64) for name in columns])
    out["time"] = table["time"]
    for v in inputs:
        out[v.name] = table[v.name] if v.name in table.dtype.names else float(v.start or 0.0)
    return out


def main(show_plot: bool = True, *, fmu_dir: str | Path | None = None,
         csv_path: str | Path | None = None) -> dict:
    """Simulate the controller over the CSV's time span and summarise its voltage.

    Parameters
    ----------
    show_plot : bool
        Plot the measured and planned pressure and the voltage with matplotlib.
    fmu_dir : path, optional
        Prebuilt FMUs (``grindfmu build --out DIR``), run as they are. Default: grindfmu's
        cache, where they are built when missing or stale.
    csv_path : path, optional
        The input file; by default an example file is written to a temporary folder.

    Returns
    -------
    dict
        ``voltage_min_V``, ``voltage_max_V``, ``voltage_mean_V``, ``voltage_final_V``,
        ``pressure_ref_final_bar``, ``samples`` and ``result`` (fmpy's structured array).
    """
    controller = fmus_for(fmu_dir)["controller"]
    with tempfile.TemporaryDirectory(prefix="grindfmu_csv_") as tmp:
        csv_file = Path(csv_path) if csv_path else write_example_csv(Path(tmp) / "measured_pressure.csv")
        signals = read_inputs(csv_file, controller)
    result = simulate_fmu(str(controller), start_time=0.0, stop_time=float(signals["time"][-1]),
                          input=signals, output=["voltage", "pressure_ref", "pressure"],
                          output_interval=PERIOD)
    voltage = result["voltage"]
    summary = {"voltage_min_V": float(voltage.min()), "voltage_max_V": float(voltage.max()),
               "voltage_mean_V": float(voltage.mean()), "voltage_final_V": float(voltage[-1]),
               "pressure_ref_final_bar": float(result["pressure_ref"][-1]), "samples": len(result),
               "result": result}
    print(f"voltage {summary['voltage_min_V']:.2f} .. {summary['voltage_max_V']:.2f} V, "
          f"final {summary['voltage_final_V']:.2f} V; "
          f"pressure_ref {summary['pressure_ref_final_bar']:.3f} bar")
    if show_plot:
        import matplotlib.pyplot as plt

        fig, (ax_p, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        ax_p.plot(result["time"], result["pressure"], label="measured (CSV)")
        ax_p.plot(result["time"], result["pressure_ref"], "--", label="planned")
        ax_p.set_ylabel("pressure [bar]")
        ax_p.legend()
        ax_u.plot(result["time"], voltage)
        ax_u.set_ylabel("voltage [V]")
        ax_u.set_xlabel("time [s]")
        for ax in (ax_p, ax_u):
            ax.grid(True)
        fig.suptitle("controller FMU driven by a pressure log")
        plt.show()
    return summary


if __name__ == "__main__":
    main()
