"""The exporter of the Python-backed FMUs: fmu_src on the embedded-Python runtime of our C framework.

Each FMU holds
* ``resources/_grindfmu_<model>_<digest>/``: the ``fmu_src`` package, standard library only,
  under a name unique to its content, so that two different FMUs in one process never
  share a module, and two identical builds share identical code;
* ``resources/python_runtime.txt``: the shared Python library and prefix of the interpreter
  that built it, the runtime's choice after the host's own Python and
  ``$GRINDFMU_PYTHON_LIBRARY`` (see ``fmu_src/runtime/backend_python.c``);
* the resources the model's registry entry ships (the controller: ``drnn_pi.json``, the
  shipped dRNN-PI planner), and any given to the build (``grindfmu build --planner``);
* ``sources/``: the C framework, the Python back end and the headers generated from the
  spec, with the one-line gcc command and every platform's ``zig cc`` command in ``README.txt``;
* ``binaries/<platform>/<model>.so|.dll|.dylib``, compiled here with exactly those zig commands;
* ``modelDescription.xml`` from the interface spec (:mod:`modeldescription`), with
  ``needsExecutionTool="false"``.

The build is deterministic: the same sources, spec and options give the same
bytes (fixed zip timestamps, a content-derived GUID, no build date).
"""
from __future__ import annotations

import hashlib
import sys
import sysconfig
from collections.abc import Iterable, Mapping
from pathlib import Path

from grindfmu.build_tools.export import sources as fmu_build
from grindfmu.build_tools.export.sources import FMU_SRC_DIR as SOURCE_DIR
from grindfmu.build_tools.export.sources import (
    RUNTIME_DIR,
    BuildPlan,
    model_entry,
    resolve_platforms,
    with_start_values,
)
from grindfmu.fmu_src.interface import ModelSpec

#: the C files of the runtime, in fmu_src/runtime
RUNTIME_SOURCES = ("backend_python.c",)
RUNTIME_HEADERS = ("backend_python.h",)
#: the linker flags on each operating system (Windows: the registry functions of PEP 514's search)
RUNTIME_LIBRARIES = {"linux": ("-ldl", "-lpthread"), "darwin": ("-ldl", "-lpthread"),
                     "windows": ("-lpthread", "-ladvapi32")}
#: the interpreter record the runtime reads (key=value lines)
PYTHON_RECORD = "python_runtime.txt"


def source_files() -> list[Path]:
    """The Python files of ``fmu_src`` that travel inside every FMU."""
    return sorted(p for p in SOURCE_DIR.rglob("*.py") if "__pycache__" not in p.parts)


def gcc_command(component: str, fmi_version: int = 2) -> str:
    """The gcc command that builds a Python-backed FMU's binary from its ``sources/``."""
    return fmu_build.gcc_command(model_entry(component).name, fmi_version,
                                 fmu_build.framework_sources(fmi_version, RUNTIME_SOURCES), RUNTIME_LIBRARIES["linux"])


def content_hash(spec: ModelSpec, resources: Mapping[str, bytes]) -> str:
    """First 10 hex digits of a SHA-256 over the sources, the runtime, the spec and the resources."""
    h = hashlib.sha256()
    for path in source_files() + sorted(RUNTIME_DIR.glob("*.[ch]")):
        h.update(str(path.relative_to(SOURCE_DIR)).encode())
        h.update(path.read_bytes())
    for module in (__file__, fmu_build.__file__):
        h.update(Path(module).read_bytes())
    h.update(repr(spec).encode())
    for name in sorted(resources):
        h.update(name.encode())
        h.update(resources[name])
    return h.hexdigest()[:10]


def python_library() -> str:
    """The shared Python library of the interpreter running this build, or "" if it has none.

    ``libpython3.X.so.1.0`` on Linux, ``libpython3.X.dylib`` or a framework's ``Python`` on
    macOS, the stable-ABI ``python3.dll`` on Windows.
    """
    var = sysconfig.get_config_var
    candidates = [(var("LIBDIR"), var("INSTSONAME")), (var("LIBDIR"), var("LDLIBRARY")),
                  (var("PYTHONFRAMEWORKPREFIX"), var("INSTSONAME")), (sys.base_prefix, "python3.dll")]
    for folder, name in candidates:
        if folder and name and Path(folder, name).is_file():
            return str(Path(folder, name))
    return ""


def python_record() -> bytes:
    """``python_runtime.txt``: the shared Python library and the prefix of the interpreter running this build."""
    lines = [f"version={sys.version_info[0]}.{sys.version_info[1]}", f"library={python_library()}",
             f"home={sys.base_prefix}"]
    return ("\n".join(lines) + "\n").encode()


def _readme(spec: ModelSpec, package: str, command: str, commands: Mapping[str, str], fmi_version: int) -> str:
    return f"""{spec.model_name}: a Python-backed FMU of grindfmu, on its embedded-Python runtime.

The model is plain Python (resources/{package}/, standard library only). The binary is
the grindfmu C framework with its Python back end; it needs a Python 3.10 or newer
shared library on the machine, not a Python in the host process. It finds one in this
order: the host's own interpreter; $GRINDFMU_PYTHON_LIBRARY; the library named in
resources/{PYTHON_RECORD} (the interpreter that built the FMU); then
  Linux:   libpython3.14.so.1.0 down to libpython3.10.so.1.0 by their usual names;
  macOS:   libpython3.14.dylib down to 3.10, then the framework installs of python.org
           (/Library/Frameworks/Python.framework) and Homebrew;
  Windows: the Python installs in the registry (PEP 514: HKCU, then HKLM,
           Software\\Python\\PythonCore\\3.14 down to 3.10), then python3.dll on PATH.

Build the binary from these sources alone. In the folder the FMU was unzipped into
({fmu_build.BINARY_DIRS[fmi_version]}/ under binaries/ is part of the FMU), run this one line:

    {command}

then zip that folder again (modelDescription.xml at the top of the zip) to get the FMU.
No Python headers are needed: the CPython functions are looked up at run time.
{fmu_build.build_notes(commands)}
Files:
  framework.c/.h       the framework: state machine, argument checks, FMU states, logging
  {fmu_build.FRONT_ENDS[fmi_version]:<20} the FMI {fmi_version}.0 functions
  backend_python.c/.h  the Python back end: finds and enters Python, calls the slave object
  config.h             generated from the interface spec: identity, value references, sizes
  variables.h          generated: variable table, start values, parameter bounds
  fmi*.h               the FMI headers
"""


def plan_build(component: str, *, start_values: Mapping[str, object] | None = None,
               resources: Mapping[str, bytes] | None = None, slave: tuple[str, str] | None = None,
               modules: Mapping[str, bytes] | None = None, fmi_version: int = 2) -> BuildPlan:
    """Resolve the spec, resources and content digest of one FMU, and collect its files.

    ``slave`` and ``modules`` (see :func:`build_fmu`) replace the slave class and add modules.
    """
    entry = model_entry(component)
    spec = with_start_values(entry, dict(start_values or {}))
    resources = {**entry.shipped_resources(), **(resources or {})}
    modules = dict(modules or {})
    module, cls = slave or entry.slave
    fmu_build.check_fmi_version(fmi_version)
    digest = content_hash(spec, {**resources, **{f"module:{k}": v for k, v in modules.items()},
                                 "slave": f"{module}:{cls}".encode(), "fmi": f"{fmi_version}".encode()})
    package = f"_grindfmu_{entry.name}_{digest}"
    defines = {"PY_PACKAGE": package, "PY_SLAVE_MODULE": module, "PY_SLAVE_CLASS": cls}
    build = fmu_build.source_build(spec, fmi_version=fmi_version, digest=digest, back_end=RUNTIME_SOURCES,
                                   headers=RUNTIME_HEADERS, libraries=RUNTIME_LIBRARIES,
                                   model_header="backend_python.h", defines=defines)
    files = dict(build.files)
    for path in source_files():
        files[f"resources/{package}/{path.relative_to(SOURCE_DIR).as_posix()}"] = path.read_bytes()
    for name, data in modules.items():
        files[f"resources/{package}/{name}"] = data
    for name, data in resources.items():
        files[f"resources/{name}"] = data
    files[f"resources/{PYTHON_RECORD}"] = python_record()
    files["sources/README.txt"] = _readme(spec, package, build.command, build.commands, fmi_version).encode()
    return BuildPlan(spec, files, digest, build.command, fmi_version, build.commands)


def build_fmu(component: str, out_dir: str | Path, *, start_values: Mapping[str, object] | None = None,
              resources: Mapping[str, bytes] | None = None, slave: tuple[str, str] | None = None,
              modules: Mapping[str, bytes] | None = None, fmi_version: int = 2,
              platforms: str | Iterable[str] = "all") -> Path:
    """Build one Python-backed FMU.

    Parameters
    ----------
    component : str
        The model, by its component name in :data:`fmu_src.registry.MODELS` (``controller``, ``plant``).
    out_dir : path
        Folder for ``<model name>.fmu`` (written atomically).
    start_values : mapping, optional
        Parameter start values to change, by FMI name, checked as the FMU checks them; they go
        into the XML and into the runtime's generated start values.
    resources : mapping, optional
        Resource files besides those the model ships, name -> bytes (e.g. an identified planner).
    slave : (str, str), optional
        The slave class as (module inside the bundled package, class name); the model's own
        slave if omitted. It must serve the same interface spec.
    modules : mapping, optional
        More modules for the bundled package, path inside it -> source bytes (e.g. a
        slave subclass).
    fmi_version : int
        2 or 3: the front end and the model description.
    platforms : str or sequence of str
        The binaries to build (:func:`build_tools.export.sources.resolve_platforms`): ``"all"``
        (every platform of :data:`build_tools.export.sources.PLATFORMS`), ``"host"`` (this
        machine's), or platform folder names.

    Returns
    -------
    Path
        The FMU.

    Raises
    ------
    BuildError
        On an unknown component, parameter or platform, a bad value, or a failed compilation.
    """
    plan = plan_build(component, start_values=start_values, resources=resources, slave=slave, modules=modules,
                      fmi_version=fmi_version)
    commands = {p: plan.commands[p] for p in resolve_platforms(platforms, fmi_version)}
    name = plan.spec.model_name
    return fmu_build.compile_and_pack(plan.files, name, commands, Path(out_dir) / f"{name}.fmu", fmi_version)
