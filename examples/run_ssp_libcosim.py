"""Package the closed loop as an SSP 1.0 file and run it with OSP libcosim.

``build_tools.cosim.ssp.write_ssp`` writes ``SystemStructure.ssd`` (the components,
connectors and connections of ``build_tools/cosim/system.py``), both FMUs, and one SSV
parameter set per component. For the step case the parameter set holds
``force_ref = 40 N``. libcosim loads the package with ``CosimExecution.from_ssp_file``,
applies the parameter sets, and steps both FMUs in parallel (Jacobi) at integer
nanoseconds. The final force agrees with our fmpy master; the transient differs by
the extra step of delay.

It needs libcosimpy, from the ``masters`` extra: ``pip install 'grindfmu[masters]'`` (from a
checkout, ``pip install '.[masters]'``); without it, it stops with one line saying so. Run it
with ``python -m grindfmu.examples.run_ssp_libcosim``.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from grindfmu.build_tools.cosim.ssp import simulate_ssp_libcosim, write_ssp
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.fmus import fmus_for


def main(show_plot: bool = True, *, fmu_dir: str | Path | None = None, ssp_path: str | Path | None = None,
         stop_time: float = 2.0, step: float = 1e-3) -> dict:
    """Write the step-case SSP and simulate it with libcosim.

    Parameters
    ----------
    show_plot : bool
        Plot force and pressure with matplotlib.
    fmu_dir : path, optional
        Prebuilt FMI 2.0 FMUs (``grindfmu build --out DIR``, either runtime), run as they are.
        Default: grindfmu's cache, where they are built when missing or stale.
    ssp_path : path, optional
        Where to keep the ``.ssp`` file; by default it goes to a temporary folder and is removed.
    stop_time, step : float
        Simulated time and communication step [s], also written as the SSD's default experiment.

    Returns
    -------
    dict
        ``final_force_N``, ``max_pressure_bar``, ``samples`` and ``series`` (``time`` and
        ``component.output`` arrays, one sample per step after t = 0).
    """
    try:
        import libcosimpy  # noqa: F401  (build_tools.cosim.ssp imports its parts when it runs)
    except ImportError:
        raise SystemExit("run_ssp_libcosim needs libcosimpy, which the masters extra installs: "
                         "pip install 'grindfmu[masters]'") from None
    fmus = fmus_for(fmu_dir, runtime=None, fmi_version=2)
    case = get_case("step")
    with tempfile.TemporaryDirectory(prefix="grindfmu_ssp_") as tmp:
        target = Path(ssp_path) if ssp_path else Path(tmp) / "loop.ssp"
        write_ssp(target, fmus, name=case.name, signals=case.signals, step=step, stop_time=stop_time)
        series = simulate_ssp_libcosim(target, stop_time, step)
    result = {"final_force_N": float(series["plant.force"][-1]),
              "max_pressure_bar": float(series["plant.pressure"].max()),
              "samples": len(series["time"]), "series": series}
    print(f"libcosim: final force {result['final_force_N']:.2f} N, "
          f"max pressure {result['max_pressure_bar']:.3f} bar")
    if show_plot:
        import matplotlib.pyplot as plt

        fig, (ax_f, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        ax_f.plot(series["time"], series["plant.force"])
        ax_f.set_ylabel("force [N]")
        ax_p.plot(series["time"], series["plant.pressure"], label="measured")
        ax_p.plot(series["time"], series["controller.pressure_ref"], "--", label="planned")
        ax_p.set_ylabel("pressure [bar]")
        ax_p.set_xlabel("time [s]")
        ax_p.legend()
        for ax in (ax_f, ax_p):
            ax.grid(True)
        fig.suptitle("40 N step from an SSP, run by libcosim")
        plt.show()
    return result


if __name__ == "__main__":
    main()
