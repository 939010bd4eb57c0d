"""The C-source twins of the FMUs: generated headers, hand-written C, a zig build per platform, one deterministic zip.

HIL targets cannot host Python, so each FMU also exists as a native FMI 2.0
co-simulation source FMU that computes what the Python one computes, bit for
bit. Its ``modelDescription.xml`` comes from the same interface spec
(:mod:`fmu_src.interface`) as the Python FMU's, with ``needsExecutionTool="false"``
and a ``SourceFiles`` list. ``sources/`` holds plain C99:

* ``framework.c`` / ``.h`` and ``fmi2_functions.c`` (hand-written, ``fmu_src/runtime``): the FMI
  functions, the state machine, the argument checks, the FMU states and the logging;
* ``controller_model.c`` or ``plant_model.c`` (hand-written): the equations, in the
  operation order of ``fmu_src``;
* ``config.h`` and ``variables.h`` (generated here from the spec): value references,
  store sizes, start values, parameter bounds, enumeration items, the GUID;
* what the model's registry entry generates for its resources (the controller:
  ``planner_data.h``, the baked planner model as C constants);
* the FMI 2.0 headers (from fmpy), and ``README.txt`` with the one-line gcc command and the
  ``zig cc`` command of every platform.

The binaries ``binaries/<platform>/<model>.so|.dll|.dylib`` (:data:`sources.PLATFORMS`) are
compiled here with exactly the ``zig cc`` commands ``README.txt`` documents, so a rebuild
from ``sources/`` alone gives the same bytes; the gcc command (:func:`gcc_command`) builds a
binary that computes the same numbers on an importer's own compiler. The zip is
deterministic: sorted entries, fixed timestamps.
"""
from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path

from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.export import sources as fmu_build
from grindfmu.build_tools.export.sources import (
    C_FILES,
    BuildPlan,
    check_fmi_version,
    compile_and_pack,
    model_entry,
    resolve_platforms,
    source_build,
    with_start_values,
)
from grindfmu.fmu_src.interface import ModelSpec

#: the linker flags on each operating system (the C runtime of Windows has the maths)
LIBRARIES = {"linux": ("-lm",), "darwin": ("-lm",), "windows": ()}


def model_files(component: str) -> tuple[str, str]:
    """The names of a model's hand-written C file and header (``sources/`` is flat)."""
    return tuple(Path(f).name for f in model_entry(component).c_sources)


def gcc_command(component: str, fmi_version: int = 2) -> str:
    """The one-line gcc command that builds a C twin's binary, run in the folder it was unzipped into."""
    return fmu_build.gcc_command(model_entry(component).name, fmi_version, native_sources(component, fmi_version),
                                 LIBRARIES["linux"])


def native_sources(component: str, fmi_version: int = 2) -> tuple[str, ...]:
    """The C files of a C twin: the framework, its front end, the native back end and the model."""
    return fmu_build.framework_sources(fmi_version, ("backend_native.c", model_files(component)[0]))


def _readme(spec: ModelSpec, component: str, generated: Mapping[str, bytes], note: str, command: str,
            commands: Mapping[str, str], fmi_version: int) -> str:
    model_c, model_h = model_files(component)
    lines = "".join(f"  {name:<20} generated for the model's resources\n" for name in sorted(generated)
                    if name.endswith(".h"))
    return f"""{spec.model_name}: the C-source twin of the Python-backed {spec.model_name} FMU (grindfmu).

Build the binary from these sources alone. In the folder the FMU was unzipped into
({fmu_build.BINARY_DIRS[fmi_version]}/ under binaries/ is part of the FMU), run this one line:

    {command}

then zip that folder again (modelDescription.xml at the top of the zip) to get the FMU.
-ffp-contract=off and no -ffast-math keep the arithmetic the Python twin's, bit for bit;
-fvisibility=hidden exports the fmi{fmi_version} functions only.{BUILD_DESCRIPTION if fmi_version == 3 else ""}
{fmu_build.build_notes(commands)}
Files:
  framework.c/.h       the framework: state machine, argument checks, FMU states, logging
  {fmu_build.FRONT_ENDS[fmi_version]:<20} the FMI {fmi_version}.0 functions
  {model_c:<20} the equations (fmu_src/ in C, in the same operation order)
  {model_h:<20} the model's state
  config.h             generated from the interface spec: identity, value references, sizes
  variables.h          generated: variable table, start values, parameter bounds
{lines}  fmi*.h               the FMI headers
{("" if not note else chr(10) + note)}
Statuses: a refused call (misuse, a non-finite input, a bad step) returns fmi{fmi_version}Error with a
message naming the variable; the instance stays usable and the next good call continues.
"""


#: the README's note on sources/buildDescription.xml (FMI 3.0)
BUILD_DESCRIPTION = """
sources/buildDescription.xml lists the same files for tools that compile from source
(fmpy's build, HIL cross-compilers); on x86-64 no FMA is used by default, so those
builds give the same numbers without -ffp-contract=off."""


# --------------------------------------------------------------------------- the build

def _digest(spec: ModelSpec, generated: Mapping[str, bytes], fmi_version: int) -> str:
    h = hashlib.sha256()
    for name, path in sorted(C_FILES.items()):
        h.update(name.encode())
        h.update(path.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(repr(spec).encode())
    h.update(Path(fmu_build.__file__).read_bytes())
    for name in sorted(generated):
        h.update(name.encode())
        h.update(generated[name])
    h.update(f"fmi{fmi_version}".encode())
    return h.hexdigest()[:16]


def plan_c_build(component: str, *, start_values: Mapping[str, object] | None = None,
                 resources: Mapping[str, bytes] | None = None, fmi_version: int = 2) -> BuildPlan:
    """Resolve the spec, generate the model description and headers, and collect the sources.

    The C twin reads no resource file at run time: the model's registry entry turns the
    resources it ships, and ``resources``, into generated sources (``c_twin_sources``).
    """
    entry = model_entry(component)
    start_values = dict(start_values or {})
    spec = with_start_values(entry, start_values)
    check_fmi_version(fmi_version)
    generated, note = {}, ""
    if entry.c_twin_sources is not None:
        try:
            generated, note = entry.c_twin_sources({**entry.shipped_resources(), **(resources or {})},
                                                   {**entry.start_values(), **start_values})
        except ValueError as exc:
            raise BuildError(f"{entry.name}: {exc}") from None
    elif resources:
        raise BuildError(f"{entry.name} takes no resources; its C twin would not read them")
    digest = _digest(spec, generated, fmi_version)
    model_c, model_h = model_files(component)
    build = source_build(spec, fmi_version=fmi_version, digest=digest, back_end=("backend_native.c", model_c),
                         headers=(model_h,), libraries=LIBRARIES, model_header=model_h)
    files = dict(build.files)
    files.update({f"sources/{name}": data for name, data in generated.items()})
    files["sources/README.txt"] = _readme(spec, component, generated, note, build.command, build.commands,
                                          fmi_version).encode()
    return BuildPlan(spec, files, digest, build.command, fmi_version, build.commands)


def build_c_fmu(component: str, out_dir: str | Path, *, start_values: Mapping[str, object] | None = None,
                resources: Mapping[str, bytes] | None = None, fmi_version: int = 2,
                platforms: str | Iterable[str] = "all") -> Path:
    """Build the C-source twin of one FMU.

    Parameters
    ----------
    component, out_dir, start_values, resources, fmi_version, platforms
        As :func:`build_tools.export.python_fmu.build_fmu`. The controller's C twin bakes one
        planner model from its resources, the one the start value of ``planner_model`` names
        (else the shipped dRNN-PI, which ``planner_model = "drnn_pi.json"`` then selects).

    Returns the FMU's path; raises :class:`BuildError` on an unknown component or parameter, a bad
    resource, or a failed compilation.
    """
    plan = plan_c_build(component, start_values=start_values, resources=resources, fmi_version=fmi_version)
    commands = {p: plan.commands[p] for p in resolve_platforms(platforms, fmi_version)}
    name = plan.spec.model_name
    return compile_and_pack(plan.files, name, commands, Path(out_dir) / f"{name}.fmu", fmi_version)
