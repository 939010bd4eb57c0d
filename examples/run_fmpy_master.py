"""Run the 40 N step with a minimal hand-written fmpy master: two FMU instances, controller then plant.

This is the smallest loop that couples the two FMUs. Each FMU is an
``FmuInstance`` (``build_tools/cosim/instance.py``), grindfmu's thin wrapper of fmpy's
``FMU2Slave``/``FMU3Slave``: value references are looked up by name in each FMU's model
description, never hard-coded, and every call returns its FMI status. At each step t_k
the controller reads the plant's pressure and force at t_k and steps, then the plant
reads the new voltage and steps to t_k+1 (Gauss-Seidel). ``build_tools.cosim.master``
does the same in full (every output recorded, every status checked).

Run it with ``python -m grindfmu.examples.run_fmpy_master`` (it ships in the wheel; from a checkout
``python examples/run_fmpy_master.py`` also works); it builds the FMUs on first use. The FMUs run at
their start values, the recommended configuration (the shipped dRNN-PI planner and the force trim).
"""
from __future__ import annotations

from pathlib import Path

from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.export.fmus import fmus_for

STEP_FORCE = 40.0  # [N], from t > 0 on (0 N at t = 0, as in case 1)


def main(show_plot: bool = True, *, fmu_dir: str | Path | None = None, stop_time: float = 2.0,
         step: float = 1e-3) -> dict:
    """Co-simulate the 40 N step and summarise it.

    Parameters
    ----------
    show_plot : bool
        Plot force, pressure and voltage with matplotlib.
    fmu_dir : path, optional
        Prebuilt FMUs (``grindfmu build --out DIR``, either runtime, FMI 2 or 3), run as they
        are. Default: grindfmu's cache, where they are built when missing or stale.
    stop_time, step : float
        Simulated time and communication step [s].

    Returns
    -------
    dict
        ``final_force_N``, ``max_pressure_bar`` and ``series`` (``time``, ``force``,
        ``pressure``, ``voltage`` lists, one row per step from t = 0).
    """
    fmus = fmus_for(fmu_dir, runtime=None)
    controller = FmuInstance(fmus["controller"], "controller")
    plant = FmuInstance(fmus["plant"], "plant")
    try:
        # the plant's initial outputs depend on its parameters only; the controller starts from them
        plant.check(plant.start(), "initialization")
        pressure, force = plant.get_reals(["pressure", "force"])
        controller.check(controller.enter_initialization(), "initialization")
        controller.set(force_ref=0.0, pressure=pressure, force=force)
        controller.check(controller.exit_initialization(), "exitInitializationMode")

        series = {"time": [], "force": [], "pressure": [], "voltage": []}
        n = int(round(stop_time / step))
        for k in range(n + 1):
            t = k * step
            controller.set(force_ref=STEP_FORCE if t > 0.0 else 0.0, pressure=pressure, force=force)
            controller.check(controller.step(t, step), f"doStep at t = {t:g} s")
            voltage = controller.get("voltage")
            for name, value in zip(series, (t, force, pressure, voltage)):
                series[name].append(value)
            if k == n:
                break
            plant.set(voltage=voltage)
            plant.check(plant.step(t, step), f"doStep at t = {t:g} s")
            pressure, force = plant.get_reals(["pressure", "force"])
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
