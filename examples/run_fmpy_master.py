"""Run the 40 N step with a minimal hand-written fmpy master: two FMU2Slave instances, controller then plant.

This is the smallest loop that couples the two FMUs. It shows what
``build_tools.cosim.master.cosimulate`` does in full (that one also records every output and
checks every status). Value references are looked up by name in each FMU's model
description, never hard-coded. At each step t_k the controller reads the plant's
pressure and force at t_k and steps, then the plant reads the new voltage and steps to
t_k+1 (Gauss-Seidel).

Run it with ``python examples/run_fmpy_master.py``; it builds the FMUs on first use.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from grindfmu.build_tools.export.cache import fmus_for

STEP_FORCE = 40.0  # [N], from t > 0 on (0 N at t = 0, as in case 1)


class Slave:
    """One FMU instance whose variables are addressed by name."""

    def __init__(self, fmu_path: Path, instance_name: str):
        description = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in description.modelVariables}
        self.unzipdir = extract(str(fmu_path))
        self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=description.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def main(show_plot: bool = True, *, fmu_dir: str | Path | None = None, stop_time: float = 2.0,
         step: float = 1e-3) -> dict:
    """Co-simulate the 40 N step and summarise it.

    Parameters
    ----------
    show_plot : bool
        Plot force, pressure and voltage with matplotlib.
    fmu_dir : path, optional
        Prebuilt FMUs (``grindfmu build --out DIR``), run as they are. Default: grindfmu's
        cache, where they are built when missing or stale.
    stop_time, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``final_force_N``, ``max_pressure_bar`` and ``series`` (``time``, ``force``,
        ``pressure``, ``voltage`` lists, one row per step from t = 0).
    """
    fmus = fmus_for(fmu_dir)
    controller = Slave(fmus["GrindingController"], "controller")
    plant = Slave(fmus["PneumaticPlant"], "plant")
    try:
        # the plant's initial outputs depend on its parameters only; the controller starts from them
        plant.fmu.exitInitializationMode()
        pressure, force = plant.get("pressure", "force")
        controller.set(force_ref=0.0, pressure=pressure, force=force)
        controller.fmu.exitInitializationMode()

        series = {"time": [], "force": [], "pressure": [], "voltage": []}
        n = int(round(stop_time / step))
        for k in range(n + 1):
            t = k * step
            controller.set(force_ref=STEP_FORCE if t > 0.0 else 0.0, pressure=pressure, force=force)
            controller.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            (voltage,) = controller.get("voltage")
            for name, value in zip(series, (t, force, pressure, voltage)):
                series[name].append(value)
            if k == n:
                break
            plant.set(voltage=voltage)
            plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            pressure, force = plant.get("pressure", "force")
    finally:
        controller.free()
        plant.free()

    result = {"final_force_N": series["force"][-1], "max_pressure_bar": max(series["pressure"]),
              "series": series}
    print(f"final force {result['final_force_N']:.2f} N, max pressure {result['max_pressure_bar']:.3f} bar")
    if show_plot:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
        for ax, (name, unit) in zip(axes, [("force", "N"), ("pressure", "bar"), ("voltage", "V")]):
            ax.plot(series["time"], series[name])
            ax.set_ylabel(f"{name} [{unit}]")
            ax.grid(True)
        axes[0].axhline(STEP_FORCE, color="gray", linestyle="--", label="force_ref")
        axes[0].legend()
        axes[-1].set_xlabel("time [s]")
        fig.suptitle("40 N step, minimal fmpy master")
        plt.show()
    return result


if __name__ == "__main__":
    main()
