"""What both FMU exporters share: start values, the C sources generated from a spec, the compilers, the zip, the cache.

The two runtimes of an FMU, the native C twins (:mod:`build_tools.export.c_fmu`) and the
embedded-Python runtime (:mod:`build_tools.export.python_fmu`), both compile the C framework
``fmu_src/runtime/framework.c`` with a back end. This module writes what the
framework needs from the interface spec, ``config.h`` (identity, value references,
store slots and sizes, enumerations, constants) and ``variables.h`` (the variable
table, start values and parameter bounds); compiles one binary per platform of
:data:`PLATFORMS` with ``zig cc`` (the PyPI package ``ziglang``: one cross compiler for
every target, Linux against glibc 2.17, so no system compiler is needed); documents
the one-line gcc command an importer runs on its own compiler; packs the deterministic
zip (sorted entries, fixed timestamps); and keeps a folder of FMUs current by the build
digest each carries in its ``config.h``.
"""
from __future__ import annotations

import dataclasses
import os
import platform as _platform
import re
import shlex
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmpy

from grindfmu import fmu_src
from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.files import write_zip
from grindfmu.fmu_src.interface import BAR, ModelSpec, Variable
from grindfmu.fmu_src.interface import STORE_OF_TYPE as _STORE
from grindfmu.fmu_src.parameters import fmi_name
from grindfmu.fmu_src.registry import MODELS, ModelEntry, entry_of
from grindfmu.fmu_src.runtime.c_literals import c_double, c_string
from grindfmu.modeldescription import model_description_xml
from grindfmu.modeldescription.fmi3 import build_description_xml
from grindfmu.modeldescription.fmi3 import model_description_xml as model_description3_xml

FMU_SRC_DIR = Path(fmu_src.__file__).parent
#: the C framework and its back ends
RUNTIME_DIR = FMU_SRC_DIR / "runtime"
#: every hand-written C file by its name in an FMU's flat ``sources/``: the runtime's, then each model's
C_FILES = {**{p.name: p for p in sorted(RUNTIME_DIR.glob("*.[ch]"))},
           **{Path(f).name: FMU_SRC_DIR / f for entry in MODELS.values() for f in entry.c_sources}}


def model_entry(component: str) -> ModelEntry:
    """The registry entry of a component (BuildError naming the components otherwise)."""
    try:
        return MODELS[component]
    except (KeyError, TypeError):
        raise BuildError(f"unknown component {component!r}; choose one of {', '.join(MODELS)}") from None
FMI_HEADER_DIR = Path(fmpy.__file__).parent / "c-code"
#: the FMI headers (from fmpy) each version's front end needs; the core needs none
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: the framework's front end of each FMI version
FRONT_ENDS = {2: "fmi2_functions.c", 3: "fmi3_functions.c"}
#: the folder of the 64-bit Linux binary, as each version names it (the platform of the documented gcc command)
BINARY_DIRS = {2: "linux64", 3: "x86_64-linux"}
FMI_VERSIONS = (2, 3)
#: the newest glibc a Linux binary may need (manylinux2014's): every glibc symbol it imports is this old or older
GLIBC_FLOOR = (2, 17)
#: FMI version -> every platform an FMU carries, by the standard's folder name -> the ``zig cc`` target
PLATFORMS = {
    2: {"linux64": "x86_64-linux-gnu.2.17", "win64": "x86_64-windows-gnu", "darwin64": "x86_64-macos.11.0"},
    3: {"x86_64-linux": "x86_64-linux-gnu.2.17", "aarch64-linux": "aarch64-linux-gnu.2.17",
        "x86_64-windows": "x86_64-windows-gnu", "x86_64-darwin": "x86_64-macos.11.0",
        "aarch64-darwin": "aarch64-macos.11.0"},
}
#: operating system (as :func:`os_of` names it) -> the extension of a shared library there
EXTENSIONS = {"linux": ".so", "windows": ".dll", "darwin": ".dylib"}
#: C flags: C99, no contraction into FMA and no fast-math, so the arithmetic is Python's
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")
#: what ``zig cc`` adds: no symbol table or debug information, so no path of the build folder is in a binary
ZIG_FLAGS = ("-s",)
MAX_STRING_LENGTH = 256  # framework.h

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int "
    "long register restrict return short signed sizeof static struct switch typedef union unsigned void "
    "volatile while _Bool _Complex _Imaginary".split())
_TYPES = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Enumeration": "TYPE_ENUMERATION",
          "Boolean": "TYPE_BOOLEAN", "String": "TYPE_STRING"}


def check_fmi_version(fmi_version: int) -> int:
    """``fmi_version`` if it is 2 or 3 (BuildError otherwise)."""
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"FMI version {fmi_version!r} is not supported; choose 2 or 3")
    return fmi_version


def os_of(platform: str) -> str:
    """The operating system of a platform folder of either FMI version: ``linux``, ``windows`` or ``darwin``."""
    if platform in ("win64", "x86_64-windows", "aarch64-windows"):
        return "windows"
    if platform in ("darwin64", "x86_64-darwin", "aarch64-darwin"):
        return "darwin"
    return "linux"


def host_platform(fmi_version: int) -> str:
    """The platform folder of this machine in an FMU of ``fmi_version`` (BuildError if the standard has none)."""
    machine = _platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64"}.get(machine, machine)
    system = {"win32": "windows", "darwin": "darwin"}.get(sys.platform, "linux")
    names = {3: f"{arch}-{system}",
             2: {("x86_64", "linux"): "linux64", ("x86_64", "windows"): "win64",
                 ("x86_64", "darwin"): "darwin64", ("aarch64", "darwin"): "darwin64"}.get((arch, system), "")}
    name = names[check_fmi_version(fmi_version)]
    if name not in PLATFORMS[fmi_version]:
        raise BuildError(f"this machine ({machine}, {sys.platform}) has no platform among the FMI {fmi_version}.0 "
                         f"binaries grindfmu builds ({', '.join(PLATFORMS[fmi_version])})")
    return name


def resolve_platforms(platforms: str | Iterable[str], fmi_version: int) -> tuple[str, ...]:
    """The platform folders to build: ``"host"``, ``"all"`` (every one of :data:`PLATFORMS`), or names.

    Names may be given as one comma-separated string or as a sequence; they come back in the
    order of :data:`PLATFORMS`. BuildError names the choices for an unknown one.
    """
    known = PLATFORMS[check_fmi_version(fmi_version)]
    names = [p.strip() for p in platforms.split(",")] if isinstance(platforms, str) else [str(p) for p in platforms]
    if names == ["all"]:
        return tuple(known)
    chosen = {host_platform(fmi_version) if name == "host" else name for name in names if name}
    unknown = sorted(chosen - set(known))
    if unknown or not chosen:
        raise BuildError(f"unknown platform {', '.join(unknown) or '(none given)'} for FMI {fmi_version}.0; choose "
                         f"host, all, or a comma-separated list of {', '.join(known)}")
    return tuple(p for p in known if p in chosen)


def binary_path(model_name: str, fmi_version: int, platform: str | None = None) -> str:
    """Where an FMU keeps its binary for ``platform`` (the 64-bit Linux one if None)."""
    platform = platform or BINARY_DIRS[fmi_version]
    return f"binaries/{platform}/{model_name}{EXTENSIONS[os_of(platform)]}"


def framework_sources(fmi_version: int, back_end: tuple[str, ...]) -> tuple[str, ...]:
    """The C files an FMU compiles: the core, the front end of its FMI version and the back end's files."""
    return ("framework.c", FRONT_ENDS[fmi_version], *back_end)


def gcc_command(model_name: str, fmi_version: int, sources: tuple[str, ...], libraries: tuple[str, ...]) -> str:
    """The one-line gcc command that builds an FMU's binary, run in the folder it was unzipped into.

    Parameters
    ----------
    model_name : str
        The FMU (its binary is :func:`binary_path`).
    fmi_version : int
        2 or 3.
    sources : tuple of str
        The C files in ``sources/``.
    libraries : tuple of str
        Linker flags after the sources.
    """
    return " ".join(("gcc", *CFLAGS, "-shared", "-Isources", f"-o {binary_path(model_name, fmi_version)}",
                     *(f"sources/{name}" for name in sources), *libraries))


def zig_command(model_name: str, fmi_version: int, platform: str, sources: Sequence[str],
                libraries: Sequence[str]) -> str:
    """The one-line ``zig cc`` command that builds an FMU's binary for ``platform``, as :func:`gcc_command`.

    ``python -m ziglang`` is the zig of the PyPI package ``ziglang``; the target pins the
    architecture, the operating system and, on Linux, the glibc (:data:`GLIBC_FLOOR`).
    """
    return " ".join(("python -m ziglang cc", f"-target {PLATFORMS[fmi_version][platform]}", *CFLAGS, *ZIG_FLAGS,
                     "-shared", "-Isources", f"-o {binary_path(model_name, fmi_version, platform)}",
                     *(f"sources/{name}" for name in sources), *libraries))


def with_start_values(entry: ModelEntry, start_values: Mapping[str, object]) -> ModelSpec:
    """The entry's spec with some parameters' start values replaced, checked as the FMU would check them.

    Raises
    ------
    BuildError
        Naming an unknown parameter, a value of the wrong type, or one the model would refuse.
    """
    try:
        entry.params(start_values)  # the FMU would refuse these at initialization: refuse them at the build
        values = entry.convert(start_values)
    except ValueError as exc:
        raise BuildError(f"{entry.name}: {exc}") from None
    variables = tuple(dataclasses.replace(v, start=values[v.name]) if v.name in values else v
                      for v in entry.spec.variables)
    return dataclasses.replace(entry.spec, variables=variables)


# --------------------------------------------------------------------------- C literals


def _c_double(value: float) -> str:
    try:
        return c_double(value)
    except ValueError as exc:
        raise BuildError(str(exc)) from None


def _c_string(text: str) -> str:
    try:
        return c_string(text)
    except ValueError as exc:
        raise BuildError(str(exc)) from None


def _identifier(spec: ModelSpec, v: Variable) -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v.name) or v.name in _C_KEYWORDS:
        raise BuildError(f"{spec.model_name}: variable name {v.name!r} is not usable as a C identifier")
    return v.name


# --------------------------------------------------------------------------- generated headers

def config_header(spec: ModelSpec, guid: str, digest: str, *, model_header: str,
                  defines: Mapping[str, str] | None = None) -> str:
    """``config.h``: identity, value references, store slots and sizes, enumerations, constants.

    Parameters
    ----------
    model_header : str
        The header of the back end's ``ModelData``.
    defines : mapping, optional
        More string constants for the back end, name -> value (written as C string literals).
    """
    slots = {name: index for name, (_, index) in spec.slots().items()}
    counts = spec.store_sizes()
    inputs = [v for v in spec.variables if v.causality == "input"]
    for v in inputs:
        if v.type != "Real":
            raise BuildError(f"{spec.model_name}: input {v.name!r} is {v.type}; the C framework checks Real inputs")
    lines = [
        f"/* config.h: {spec.model_name}, generated by grindfmu (build_tools/export/sources.py) from the",
        " * interface spec fmu_src/interface.py. Do not edit: rebuild the FMU instead. */",
        "#ifndef CONFIG_H",
        "#define CONFIG_H",
        "",
        f"#define MODEL_NAME {_c_string(spec.model_name)}",
        f"#define MODEL_GUID {_c_string(guid)}",
        f"#define MODEL_BUILD_DIGEST {_c_string(digest)}",
        f"#define MODEL_HEADER {_c_string(model_header)}",
        "",
        "/* value references: the positions in the interface spec */",
    ]
    for vr, v in enumerate(spec.variables):
        lines.append(f"#define VR_{_identifier(spec, v)} {vr}u")
    lines += [f"#define NUMBER_OF_VARIABLES {len(spec.variables)}", "",
              "/* each variable's slot in the store of its type "
              "(r Real, i Integer and Enumeration, b Boolean, s String) */"]
    for v in spec.variables:
        lines.append(f"#define {_STORE[v.type]}_{v.name} {slots[v.name]}")
    for store, name in (("R", "REALS"), ("I", "INTEGERS"), ("B", "BOOLEANS"), ("S", "STRINGS")):
        lines.append(f"#define N_{name} {counts[store]}")
        lines.append(f"#define N_{name}_ALLOC {max(counts[store], 1)}")
    lines += [f"#define N_INPUTS {len(inputs)}", f"#define N_INPUTS_ALLOC {max(len(inputs), 1)}", ""]
    if defines:
        lines.append("/* the back end's constants */")
        lines += [f"#define {name} {_c_string(value)}" for name, value in defines.items()]
        lines.append("")
    lines += ["/* declared bounds */"]
    for v in spec.variables:
        if v.min is not None:
            lines.append(f"#define MIN_{v.name} {_c_double(v.min)}")
        if v.max is not None:
            lines.append(f"#define MAX_{v.name} {_c_double(v.max)}")
    lines += ["", "/* enumeration items */"]
    for v in spec.variables:
        if v.type == "Enumeration":
            for k, item in enumerate(v.enum):
                lines.append(f"#define {v.name.upper()}_{item.upper()} {k}")
            lines.append(f"#define ENUM_COUNT_{v.name} {len(v.enum)}")
            choices = ", ".join(f"{k} ({item})" for k, item in enumerate(v.enum))
            lines.append(f"#define ENUM_CHOICES_{v.name} {_c_string(choices)}")
    entry = entry_of(spec.model_name)
    groups = entry.parameter_groups
    lines += ["", "/* parameter groups: the parameter dataclasses, checked in this order */", "enum {"]
    lines += [f"    GROUP_{cls.__name__} = {k}," for k, cls in enumerate(groups)]
    lines += ["};", f"#define N_PARAMETER_GROUPS {len(groups)}", "",
              "/* constants of the Python model */",
              f"#define BAR {_c_double(BAR)}  /* Pa per bar */"]
    lines += [f"#define {name} {_c_double(value)}" for name, value in entry.c_constants.items()]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def variables_header(spec: ModelSpec) -> str:
    """``variables.h``: the variable table, start values, inputs and parameter bounds (framework only)."""
    causality = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
                 "local": "CAUSALITY_LOCAL"}
    variability = {"fixed": "VARIABILITY_FIXED", "tunable": "VARIABILITY_TUNABLE",
                   "discrete": "VARIABILITY_DISCRETE", "continuous": "VARIABILITY_CONTINUOUS"}
    for v in spec.variables:
        if v.causality not in causality or v.variability not in variability:
            raise BuildError(f"{spec.model_name}: variable {v.name!r} is {v.causality}/{v.variability}, "
                             "which the C framework does not handle")
    lines = [f"/* variables.h: {spec.model_name}, generated by grindfmu from fmu_src/interface.py. Do not edit. */",
             "#ifndef VARIABLES_H", "#define VARIABLES_H", "",
             "static const VariableInfo VARIABLES[NUMBER_OF_VARIABLES] = {"]
    for v in spec.variables:
        lines.append(f"    {{{_c_string(v.name)}, {_TYPES[v.type]}, {causality[v.causality]}, "
                     f"{variability[v.variability]}, {_STORE[v.type]}_{v.name}}},")
    lines.append("};")

    def starts(types):
        return [v for v in spec.variables if v.type in types]
    reals = starts(("Real",))
    integers = starts(("Integer", "Enumeration"))
    booleans = starts(("Boolean",))
    strings = starts(("String",))
    for v in strings:
        if len(str(v.start)) >= MAX_STRING_LENGTH:
            raise BuildError(f"start value of {v.name} is longer than {MAX_STRING_LENGTH - 1} characters")
    lines.append("static const double REAL_START[N_REALS_ALLOC] = {"
                 + (", ".join(_c_double(v.start) for v in reals) or "0.0") + "};")
    lines.append("static const int INTEGER_START[N_INTEGERS_ALLOC] = {"
                 + (", ".join(str(int(v.start)) for v in integers) or "0") + "};")
    lines.append("static const int BOOLEAN_START[N_BOOLEANS_ALLOC] = {"
                 + (", ".join("1" if v.start else "0" for v in booleans) or "0") + "};")
    lines.append("static const char *const STRING_START[N_STRINGS_ALLOC] = {"
                 + (", ".join(_c_string(str(v.start)) for v in strings) or '""') + "};")
    inputs = [v for v in spec.variables if v.causality == "input"]
    lines.append("static const unsigned INPUT_VRS[N_INPUTS_ALLOC] = {"
                 + (", ".join(f"VR_{v.name}" for v in inputs) or "0") + "};")
    lines.append("")
    groups = entry_of(spec.model_name).parameter_groups
    for cls in groups:
        lines.append(f"static const ParameterBound {cls.__name__}_BOUNDS[] = {{")
        for f in dataclasses.fields(cls):
            v = spec.variable(fmi_name(f.name))
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            lines.append(f"    {{VR_{v.name}, {int(lo is not None)}, {_c_double(lo or 0.0)}, "
                         f"{int(hi is not None)}, {_c_double(hi or 0.0)}}},")
        lines.append("};")
    lines.append("static const ParameterGroup PARAMETER_GROUPS[N_PARAMETER_GROUPS] = {")
    for cls in groups:
        lines.append(f"    {{{_c_string(cls.__name__)}, {cls.__name__}_BOUNDS, "
                     f"{len(dataclasses.fields(cls))}}},")
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def fmi_headers(fmi_version: int) -> dict[str, bytes]:
    """The FMI headers (from fmpy) one version's sources need, as ``sources/`` entries of an FMU."""
    files = {}
    for name in FMI_HEADERS[fmi_version]:
        path = FMI_HEADER_DIR / name
        if not path.exists():
            raise BuildError(f"the FMI header {path} is missing (it ships with fmpy)")
        files[f"sources/{name}"] = path.read_bytes()
    return files


@dataclasses.dataclass(frozen=True)
class SourceBuild:
    """The model description and ``sources/`` of an FMU on the framework, and the commands that compile them."""

    files: dict[str, bytes]
    guid: str
    command: str  #: the documented gcc command (64-bit Linux)
    commands: dict[str, str]  #: platform -> its ``zig cc`` command


def libraries_of(libraries: Mapping[str, Sequence[str]] | Sequence[str], platform: str) -> tuple[str, ...]:
    """The linker flags of ``platform``: ``libraries`` itself, or its entry for the platform's operating system."""
    if isinstance(libraries, Mapping):
        return tuple(libraries[os_of(platform)])
    return tuple(libraries)


@dataclasses.dataclass(frozen=True)
class BuildPlan:
    """The files of one FMU of either runtime before compilation (``files``: path in the FMU -> bytes)."""

    spec: ModelSpec
    files: dict[str, bytes]
    digest: str  #: what the build cache compares (``MODEL_BUILD_DIGEST`` in ``config.h``)
    command: str  #: the gcc command, run in the unzipped FMU
    fmi_version: int
    commands: dict[str, str]  #: platform -> the ``zig cc`` command of its binary (:func:`zig_command`)


def source_build(spec: ModelSpec, *, fmi_version: int, digest: str, back_end: tuple[str, ...],
                 headers: tuple[str, ...], libraries: Mapping[str, Sequence[str]] | Sequence[str], model_header: str,
                 defines: Mapping[str, str] | None = None) -> SourceBuild:
    """The modelDescription.xml and ``sources/`` of an FMU on the C framework.

    Parameters
    ----------
    spec : ModelSpec
        The interface spec, start values applied.
    fmi_version : int
        2 (``SourceFiles`` in the model description) or 3 (``sources/buildDescription.xml``).
    digest : str
        The build digest ``config.h`` carries (the build cache compares it).
    back_end : tuple of str
        The back end's C files (names in :data:`C_FILES`), compiled after the core and the front end.
    headers : tuple of str
        The back end's headers (names in :data:`C_FILES`).
    libraries : sequence of str, or mapping
        Linker flags (``-lm``, ...), or operating system (``linux``, ``windows``, ``darwin``: :func:`os_of`)
        -> its linker flags.
    model_header, defines
        As :func:`config_header` takes them.
    """
    check_fmi_version(fmi_version)
    sources = framework_sources(fmi_version, back_end)
    linux = libraries_of(libraries, BINARY_DIRS[fmi_version])
    if fmi_version == 2:
        xml = model_description_xml(spec, needs_execution_tool=False, source_files=sources)
        guid = re.search(rb'guid="([^"]+)"', xml).group(1).decode()
    else:
        xml = model_description3_xml(spec)
        guid = re.search(rb'instantiationToken="([^"]+)"', xml).group(1).decode()
    files = {"modelDescription.xml": xml}
    for name in sources + ("framework.h",) + headers:
        files[f"sources/{name}"] = C_FILES[name].read_bytes()
    files.update(fmi_headers(fmi_version))
    files["sources/config.h"] = config_header(spec, guid, digest, model_header=model_header,
                                              defines=defines).encode()
    files["sources/variables.h"] = variables_header(spec).encode()
    if fmi_version == 3:
        files["sources/buildDescription.xml"] = build_description_xml(
            spec.model_name, sources, libraries=[flag[2:] for flag in linux if flag.startswith("-l")],
            compiler_options=" ".join(CFLAGS))
    commands = {p: zig_command(spec.model_name, fmi_version, p, sources, libraries_of(libraries, p))
                for p in PLATFORMS[fmi_version]}
    return SourceBuild(files, guid, gcc_command(spec.model_name, fmi_version, sources, linux), commands)


def build_notes(commands: Mapping[str, str]) -> str:
    """The README's paragraph on the binaries of every platform: the ``zig cc`` command of each."""
    lines = "".join(f"    {command}\n" for command in commands.values())
    return f"""
The binaries grindfmu ships (binaries/<platform>/) were built with zig cc (pip install
ziglang), one command per platform, and rebuild byte for byte with the same zig version;
the Linux ones need glibc {GLIBC_FLOOR[0]}.{GLIBC_FLOOR[1]} or newer:

{lines}"""


def zig_cc() -> list[str]:
    """The ``zig cc`` of the ``ziglang`` package, run by this interpreter (BuildError if it is not installed)."""
    try:
        import ziglang  # noqa: F401  (only to tell whether it is installed)
    except ImportError:
        raise BuildError("the zig compiler is needed to build the FMUs' binaries: pip install ziglang") from None
    return [sys.executable, "-m", "ziglang", "cc"]


def run_compiler(command: str, folder: str | Path, what: str) -> str:
    """Run a compiler ``command`` (a :func:`zig_command` or any other one-line command) in ``folder``.

    ``python -m ziglang cc`` runs with this interpreter's ziglang. Returns the compiler's
    messages (warnings); raises BuildError naming ``what`` if the compilation fails.
    """
    words = shlex.split(command)
    compiler = Path(words[0]).name
    if words[:4] == ["python", "-m", "ziglang", "cc"]:
        words, compiler = zig_cc() + words[4:], "zig cc"
    try:
        result = subprocess.run(words, cwd=folder, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"{compiler} is needed to build {what}, and it is not installed") from None
    if result.returncode != 0:
        raise BuildError(f"{compiler} could not build {what}:\n{result.stderr.strip()}")
    return result.stderr


def compile_binary(folder: str | Path, model_name: str, command: str, fmi_version: int = 2,
                   platform: str | None = None) -> str:
    """Run a compile ``command`` (:func:`zig_command`, or :func:`gcc_command`) in an unzipped FMU ``folder``.

    Returns the compiler's messages (warnings).

    Raises
    ------
    BuildError
        If the compiler is missing or the compilation fails.
    """
    folder = Path(folder)
    (folder / binary_path(model_name, fmi_version, platform)).parent.mkdir(parents=True, exist_ok=True)
    return run_compiler(command, folder, f"{model_name} for {platform or BINARY_DIRS[fmi_version]}")


def pack_fmu(entries: Mapping[str, bytes], target: str | Path) -> Path:
    """Write an FMU's ``entries`` as a deterministic zip, atomically (``binaries/`` executable)."""
    return write_zip(target, entries, executable_prefix="binaries/")


def compile_and_pack(files: Mapping[str, bytes], model_name: str, commands: Mapping[str, str], target: str | Path,
                     fmi_version: int = 2) -> Path:
    """Write ``files`` into a stage folder, run each platform's command there (side by side), and zip it all.

    ``commands`` maps each platform to build to its :func:`zig_command`; only the binaries
    themselves go into the FMU (not the import library or the symbol file zig writes beside a DLL).
    """
    with tempfile.TemporaryDirectory(prefix="grindfmu_build_") as tmp:
        stage = Path(tmp)
        for name, data in files.items():
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / name).write_bytes(data)
        with ThreadPoolExecutor(max_workers=max(1, min(len(commands), os.cpu_count() or 1))) as pool:
            for job in [pool.submit(compile_binary, stage, model_name, command, fmi_version, platform)
                        for platform, command in commands.items()]:
                job.result()
        entries = dict(files)
        for platform in commands:
            binary = binary_path(model_name, fmi_version, platform)
            entries[binary] = (stage / binary).read_bytes()
    return pack_fmu(entries, target)


def built_digest(fmu_path: str | Path) -> str | None:
    """The build digest an FMU of either runtime carries in its ``sources/config.h``, or None if unreadable."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            text = z.read("sources/config.h").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    match = re.search(r'#define MODEL_BUILD_DIGEST "([0-9a-f]+)"', text)
    return match.group(1) if match else None


def ensure_built(cache_dir: str | Path, digest: Callable[[str], str],
                 build: Callable[[str, Path], Path]) -> dict[str, Path]:
    """``cache_dir/<model>.fmu`` for every model, component name -> path, calling ``build(component,
    cache_dir)`` where it is missing or stale: where the digest it carries differs from ``digest(component)``,
    the digest a build would have now."""
    paths = {}
    for component, entry in MODELS.items():
        path = Path(cache_dir) / f"{entry.name}.fmu"
        if built_digest(path) != digest(component):
            build(component, Path(cache_dir))
        paths[component] = path
    return paths
