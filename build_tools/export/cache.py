"""Where the FMUs a command runs come from: a user's prebuilt folder, never rebuilt, or grindfmu's own cache.

``grindfmu run``, ``experiments``, ``ssp``, ``bench`` and ``sweep`` take ``--fmu-dir DIR``
to run the FMUs in DIR as they are (``grindfmu build --out DIR`` made them, perhaps with
another planner): they are checked, never rebuilt or overwritten. Without it, the FMUs
come from a cache folder per runtime and FMI version, rebuilt there when missing or
stale (the build digest each FMU carries differs from the sources'). The cache is
``$GRINDFMU_CACHE``, else ``$XDG_CACHE_HOME/grindfmu``, else ``~/.cache/grindfmu``.
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.export.sources import check_fmi_version, ensure_built
from grindfmu.fmu_src.registry import SPECS

RUNTIMES = ("python", "c")
#: the back-end source each runtime's FMUs carry in ``sources/``
BACK_END_FILE = {"python": "sources/backend_python.c", "c": "sources/backend_native.c"}


def cache_root() -> Path:
    """The cache folder of grindfmu's own FMU builds."""
    if os.environ.get("GRINDFMU_CACHE"):
        return Path(os.environ["GRINDFMU_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "grindfmu"


def cache_dir(runtime: str = "python", fmi_version: int = 2) -> Path:
    """The cache folder of one runtime's FMUs of one FMI version."""
    return cache_root() / f"{runtime}-fmi{fmi_version}"


def prebuilt_fmus(folder: str | Path, *, runtime: str | None = None, fmi_version: int = 2) -> dict[str, Path]:
    """``folder/<model>.fmu`` for every FMU, checked and never rebuilt: model name -> path.

    Raises
    ------
    BuildError
        If an FMU is missing, not a readable FMU, of another FMI version, or (when
        ``runtime`` is given) of the other runtime.
    """
    check_fmi_version(fmi_version)
    folder = Path(folder)
    paths = {}
    for model in SPECS:
        path = folder / f"{model}.fmu"
        if not path.is_file():
            raise BuildError(f"--fmu-dir {folder}: no {path.name} there (grindfmu build --out {folder} builds it)")
        try:
            with zipfile.ZipFile(path) as z:
                names = set(z.namelist())
                description = z.read("modelDescription.xml").decode("utf-8", "replace")
        except (OSError, KeyError, zipfile.BadZipFile) as exc:
            raise BuildError(f"--fmu-dir {folder}: {path.name} is not a readable FMU ({exc})") from None
        version = 3 if 'fmiVersion="3.' in description else 2
        if version != fmi_version:
            raise BuildError(f"--fmu-dir {folder}: {path.name} is an FMI {version} FMU; FMI {fmi_version} "
                             f"was asked for (--fmi-version)")
        if runtime is not None and BACK_END_FILE[runtime] not in names:
            other = next(r for r in RUNTIMES if r != runtime)
            raise BuildError(f"--fmu-dir {folder}: {path.name} is not built for the {runtime} runtime"
                             + (f" (it is a {other} FMU)" if BACK_END_FILE[other] in names else ""))
        paths[model] = path
    return paths


def fmus_for(fmu_dir: str | Path | None = None, *, runtime: str | None = "python",
             fmi_version: int = 2) -> dict[str, Path]:
    """The FMUs to run: the prebuilt ones of ``fmu_dir`` (checked; of either runtime if ``runtime``
    is None), or the cache's of ``runtime`` (built when needed; None means python)."""
    if runtime is not None and runtime not in RUNTIMES:
        raise BuildError(f"unknown runtime {runtime!r}; choose python or c")
    if fmu_dir is not None:
        return prebuilt_fmus(fmu_dir, runtime=runtime, fmi_version=fmi_version)
    runtime = runtime or "python"
    if runtime == "c":
        from grindfmu.build_tools.export.c_fmu import build_c_fmu as build
        from grindfmu.build_tools.export.c_fmu import plan_c_build as plan
    else:
        from grindfmu.build_tools.export.python_fmu import build_fmu as build
        from grindfmu.build_tools.export.python_fmu import plan_build as plan
    return ensure_built(cache_dir(runtime, fmi_version), lambda name: plan(name, fmi_version=fmi_version).digest,
                        lambda name, folder: build(name, folder, fmi_version=fmi_version))
