"""The FMI cross-check tree of grindfmu's FMUs, written and validated as the cross-check repository does.

The FMI cross-check (modelica/fmi-cross-check) collects, per exporting tool, each test FMU
with its inputs and a reference result, in

    fmus/2.0/cs/<platform>/grindfmu/<version>/<Model>/
        <Model>.fmu        the FMU (every platform's binary inside)
        <Model>_in.csv     its inputs over the run, a time column first
        <Model>_ref.csv    its outputs over the run: the reference an importing tool must match
        <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol
        ReadMe.md          what the model is and how the files were made

for each platform of FMI 2.0 the FMUs carry (:data:`build_tools.export.sources.PLATFORMS`).
Each FMU runs alone in the cross-check, so its inputs are those it gets in the closed loop
on the 40 N step (case 1): the experiment's, and the other FMU's outputs, recorded from
the fmpy master (:func:`build_tools.cosim.master.cosimulate`). The reference is the FMU
simulated alone by fmpy on those inputs, as an importing tool does it.

:func:`validate_crosscheck` checks a tree the way the repository's own scripts do, with
fmpy's cross-check helpers: :func:`fmpy.cross_check.validate_vendor_repo.validate_repo` (the
layout, the sizes, the model description against the schema, the options file, the CSV
columns), then it simulates every FMU of this machine's platform from its ``_in.csv`` and
``_ref.opt`` and compares the result with ``_ref.csv`` (:func:`fmpy.cross_check.validate_result`);
and every cell of those CSVs must be a finite number (fmpy reads any other cell as NaN).
"""
from __future__ import annotations

import shutil
import tempfile
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path

import numpy as np

from grindfmu.build_tools.cosim.master import cosimulate
from grindfmu.build_tools.experiments.cases import get_case
from grindfmu.build_tools.export.fmus import build_all, check_runtime
from grindfmu.build_tools.export.sources import PLATFORMS, host_platform
from grindfmu.build_tools.files import write_csv, write_text
from grindfmu.fmu_src.registry import MODELS

#: the exporting tool's name in the tree
TOOL = "grindfmu"
#: the case the tree records
CASE = "step"
FMI_VERSION = "2.0"


def tool_version() -> str:
    """grindfmu's version, the tree's ``<version>`` folder."""
    try:
        return metadata.version("grindfmu")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare source tree
        return "0"


def model_dirs(out: str | Path, platform: str) -> dict[str, Path]:
    """component -> ``out/fmus/2.0/cs/<platform>/grindfmu/<version>/<Model>``."""
    base = Path(out) / "fmus" / FMI_VERSION / "cs" / platform / TOOL / tool_version()
    return {component: base / entry.name for component, entry in MODELS.items()}


def _alone(fmu: Path, inputs: Mapping[str, list[float]], stop_time: float, step: float) -> dict[str, np.ndarray]:
    """The FMU simulated alone by fmpy on ``inputs`` (``time`` and the input columns): its outputs."""
    from fmpy import read_model_description, simulate_fmu
    names = [v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]
    columns = [n for n in inputs if n != "time"]
    signals = np.array(list(zip(*(inputs[n] for n in ["time", *columns]))),
                       dtype=[(n, np.float64) for n in ["time", *columns]])
    result = simulate_fmu(str(fmu), stop_time=stop_time, output_interval=step, input=signals, output=names)
    return {name: result[name] for name in result.dtype.names}


def _readme(entry, runtime: str, stop_time: float, step: float) -> str:
    return f"""# {entry.name}

{entry.spec.description}

Exported by grindfmu {tool_version()} ({"the C twin: plain C99, no Python needed" if runtime == "c" else
"the embedded-Python runtime: it needs a Python 3.10 or newer shared library on the machine"}),
co-simulation, FMI 2.0, with the binaries of {", ".join(PLATFORMS[2])} in one FMU.

The model runs alone here on the inputs it receives in grindfmu's closed loop on the 40 N
contact-force step ({get_case(CASE).title}, {stop_time:g} s at a {step:g} s communication
step): `{entry.name}_in.csv` holds them, recorded from the fmpy master with both FMUs
connected. `{entry.name}_ref.csv` is this FMU simulated alone by FMPy on those inputs.

Reproduce: `grindfmu crosscheck --out DIR --runtime {runtime}`, which also validates the tree
with FMPy's cross-check helpers.
"""


def write_crosscheck(out: str | Path, *, runtime: str = "c", stop_time: float = 2.0, step: float = 1e-3
                     ) -> list[Path]:
    """Write the cross-check tree of both models into ``out``; returns the model folders written.

    Parameters
    ----------
    runtime : str
        ``c`` (the C twins: what an importing tool without Python runs) or ``python``.
    stop_time, step : float
        The run of the 40 N step that ``_in.csv`` and ``_ref.csv`` record [s].
    """
    check_runtime(runtime)
    written = []
    with tempfile.TemporaryDirectory(prefix="grindfmu_crosscheck_") as tmp:
        fmus = build_all(Path(tmp), runtime=runtime, fmi_version=2, platforms="all")
        loop = cosimulate(fmus, get_case(CASE).signals, stop_time, step=step)
        for component, entry in MODELS.items():
            inputs = {"time": loop["time"]}
            for name in entry.spec.names("input"):
                source = entry.wiring.get(name)
                inputs[name] = loop[source[1] if source else name]
            reference = _alone(fmus[component], inputs, stop_time, step)
            options = f"StartTime, 0.0\nStopTime, {stop_time!r}\nStepSize, {step!r}\nRelTol, 0.0001\n"
            for platform in PLATFORMS[2]:
                folder = model_dirs(out, platform)[component]
                folder.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(fmus[component], folder / f"{entry.name}.fmu")
                write_csv(folder / f"{entry.name}_in.csv", inputs)
                write_csv(folder / f"{entry.name}_ref.csv", reference)
                write_text(folder / f"{entry.name}_ref.opt", options)
                write_text(folder / "ReadMe.md", _readme(entry, runtime, stop_time, step))
                written.append(folder)
    return written


def validate_crosscheck(out: str | Path) -> tuple[int, list[str]]:
    """Validate a tree as the cross-check repository does; (FMUs validated, problems).

    The layout, sizes, model descriptions, options and CSV columns of every FMU
    (fmpy's ``validate_repo``), then every FMU of this machine's platform simulated by
    fmpy from its ``_in.csv`` and ``_ref.opt`` and compared with its ``_ref.csv``
    (fmpy's ``validate_result``: at most 10 % of the samples outside the reference's band).
    """
    from fmpy.cross_check import validate_result
    from fmpy.cross_check.validate_vendor_repo import read_csv, validate_repo
    from fmpy.util import read_ref_opt_file
    count, _, problems = validate_repo(str(out))
    for component, folder in model_dirs(out, host_platform(2)).items():
        name = MODELS[component].name
        if not (folder / f"{name}.fmu").is_file():
            problems.append(f"{folder}: no {name}.fmu")
            continue
        for suffix in ("_in.csv", "_ref.csv"):  # fmpy reads a cell that is not a number as NaN, silently
            table = read_csv(str(folder / f"{name}{suffix}"))
            problems += [f"{folder / (name + suffix)}: column {n} holds a cell that is not a finite number"
                         for n in table.dtype.names if not np.isfinite(table[n]).all()]
        options = read_ref_opt_file(str(folder / f"{name}_ref.opt"))
        inputs = read_csv(str(folder / f"{name}_in.csv"))
        result = _alone(folder / f"{name}.fmu", {n: list(inputs[n]) for n in inputs.dtype.names},
                        options["StopTime"], options["StepSize"])
        table = np.array(list(zip(*result.values())), dtype=[(n, np.float64) for n in result])
        problem = validate_result(table, read_csv(str(folder / f"{name}_ref.csv")), options["StartTime"],
                                  options["StopTime"])
        if problem:
            problems.append(f"{folder}: {problem}")
    return count, problems
