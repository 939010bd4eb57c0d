"""Where the FMUs a command runs come from: a fresh build, a prebuilt folder (never rebuilt), or grindfmu's cache.

``grindfmu build`` writes every model's FMU (:func:`build_all`). ``grindfmu run``,
``experiments``, ``ssp``, ``bench`` and ``sweep`` take ``--fmu-dir DIR`` to run the FMUs in
DIR as they are (``grindfmu build --out DIR`` made them, perhaps with another planner): they
are checked, never rebuilt or overwritten. Without it, the FMUs come from a cache folder per
runtime and FMI version, rebuilt there when missing or stale (the build digest each FMU
carries differs from the sources); they carry this machine's binary only. The cache is
``$GRINDFMU_CACHE``, else ``$XDG_CACHE_HOME/grindfmu``, else ``~/.cache/grindfmu``. Every
function here returns the FMUs by component name (:data:`fmu_src.registry.MODELS`).
"""
from __future__ import annotations

import os
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.export import c_fmu, python_fmu
from grindfmu.build_tools.export.sources import check_fmi_version, ensure_built, resolve_platforms
from grindfmu.fmu_src.registry import MODELS

#: runtime -> (plan a build, build one FMU): the embedded-Python FMUs and their C twins
EXPORTERS = {"python": (python_fmu.plan_build, python_fmu.build_fmu), "c": (c_fmu.plan_c_build, c_fmu.build_c_fmu)}
RUNTIMES = tuple(EXPORTERS)
#: the back-end source each runtime's FMUs carry in ``sources/``
BACK_END_FILE = {"python": "sources/backend_python.c", "c": "sources/backend_native.c"}


def check_runtime(runtime: str) -> str:
    """``runtime`` if it is one of :data:`RUNTIMES` (BuildError otherwise)."""
    if runtime not in EXPORTERS:
        raise BuildError(f"unknown runtime {runtime!r}; choose {' or '.join(RUNTIMES)}")
    return runtime


def build_all(out_dir: str | Path, *, runtime: str = "python", fmi_version: int = 2,
              options: Mapping[str, Mapping] | None = None, platforms: str | Iterable[str] = "all"
              ) -> dict[str, Path]:
    """Build every model's FMU into ``out_dir``; returns component name -> path.

    Parameters
    ----------
    runtime : str
        ``python`` (the embedded-Python runtime) or ``c`` (the C twins).
    fmi_version : int
        2 or 3.
    options : mapping, optional
        Component name -> keyword options of its build (``start_values``, ``resources``).
    platforms : str or sequence of str
        The binaries each FMU carries: ``"all"`` (:data:`build_tools.export.sources.PLATFORMS`),
        ``"host"``, or platform folder names (:func:`build_tools.export.sources.resolve_platforms`).
    """
    _, build = EXPORTERS[check_runtime(runtime)]
    options = dict(options or {})
    unknown = sorted(set(options) - set(MODELS))
    if unknown:
        raise BuildError(f"unknown component {', '.join(unknown)}; choose one of {', '.join(MODELS)}")
    chosen = resolve_platforms(platforms, fmi_version)  # refused before anything is compiled
    return {component: build(component, out_dir, fmi_version=fmi_version, platforms=chosen,
                             **options.get(component, {}))
            for component in MODELS}


def cache_root() -> Path:
    """The cache folder of grindfmu's own FMU builds."""
    if os.environ.get("GRINDFMU_CACHE"):
        return Path(os.environ["GRINDFMU_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "grindfmu"


def cache_dir(runtime: str = "python", fmi_version: int = 2) -> Path:
    """The cache folder of one runtime's FMUs of one FMI version."""
    return cache_root() / f"{runtime}-fmi{fmi_version}"


def fmi_version_of(path: str | Path) -> int:
    """The FMI version (2 or 3) an FMU file declares (BuildError if it is not a readable FMU)."""
    try:
        with zipfile.ZipFile(path) as z:
            description = z.read("modelDescription.xml").decode("utf-8", "replace")
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise BuildError(f"{path} is not a readable FMU ({exc})") from None
    return 3 if 'fmiVersion="3.' in description else 2


def prebuilt_fmus(folder: str | Path, *, runtime: str | None = None, fmi_version: int | None = None
                  ) -> dict[str, Path]:
    """``folder/<model>.fmu`` for every model, checked and never rebuilt: component name -> path.

    Parameters
    ----------
    runtime : str, optional
        Require FMUs of this runtime; either if None.
    fmi_version : int, optional
        Require this FMI version; None takes the folder's, which every FMU must share.

    Raises
    ------
    BuildError
        If an FMU is missing, not a readable FMU, of another FMI version than asked (or than
        the others), or of the other runtime.
    """
    if fmi_version is not None:
        check_fmi_version(fmi_version)
    folder = Path(folder)
    paths, versions = {}, {}
    for component, entry in MODELS.items():
        path = folder / f"{entry.name}.fmu"
        if not path.is_file():
            raise BuildError(f"--fmu-dir {folder}: no {path.name} there (grindfmu build --out {folder} builds it)")
        try:
            version = fmi_version_of(path)
            with zipfile.ZipFile(path) as z:
                names = set(z.namelist())
        except (BuildError, OSError, zipfile.BadZipFile) as exc:
            raise BuildError(f"--fmu-dir {folder}: {path.name} is not a readable FMU ({exc})") from None
        if fmi_version is not None and version != fmi_version:
            raise BuildError(f"--fmu-dir {folder}: {path.name} is an FMI {version} FMU; FMI {fmi_version} "
                             "was asked for (--fmi-version)")
        if runtime is not None and BACK_END_FILE[runtime] not in names:
            other = next(r for r in RUNTIMES if r != runtime)
            raise BuildError(f"--fmu-dir {folder}: {path.name} is not built for the {runtime} runtime"
                             + (f" (it is a {other} FMU)" if BACK_END_FILE[other] in names else ""))
        paths[component], versions[path.name] = path, version
    if len(set(versions.values())) > 1:
        raise BuildError(f"--fmu-dir {folder}: its FMUs are of different FMI versions ("
                         + ", ".join(f"{name}: FMI {v}" for name, v in versions.items()) + ")")
    return paths


def fmus_for(fmu_dir: str | Path | None = None, *, runtime: str | None = "python",
             fmi_version: int | None = None) -> dict[str, Path]:
    """The FMUs to run, component name -> path: the prebuilt ones of ``fmu_dir`` (checked; of either
    runtime if ``runtime`` is None, of the folder's own FMI version if ``fmi_version`` is None), or the
    cache's of ``runtime`` (built when needed; None means python) and ``fmi_version`` (None means 2)."""
    if runtime is not None:
        check_runtime(runtime)
    if fmu_dir is not None:
        return prebuilt_fmus(fmu_dir, runtime=runtime, fmi_version=fmi_version)
    plan, build = EXPORTERS[runtime or "python"]
    version = 2 if fmi_version is None else check_fmi_version(fmi_version)
    return ensure_built(cache_dir(runtime or "python", version),
                        lambda component: plan(component, fmi_version=version).digest,
                        lambda component, folder: build(component, folder, fmi_version=version, platforms="host"))
