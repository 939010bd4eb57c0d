"""The C-source twins of the FMUs: generated headers, hand-written C, a gcc build, one deterministic zip.

HIL targets cannot host Python, so each FMU also exists as a native FMI 2.0
co-simulation source FMU that computes what the Python one computes, bit for
bit. Its ``modelDescription.xml`` comes from the same interface spec
(:mod:`fmu_src.interface`) as the Python FMU's, with ``needsExecutionTool="false"``
and a ``SourceFiles`` list. ``sources/`` holds plain C99:

* ``fmi2_framework.c`` / ``.h`` (hand-written, ``fmu_src/c``): the FMI functions, the
  state machine, the argument checks, the FMU states and the logging;
* ``controller_model.c`` or ``plant_model.c`` (hand-written): the equations, in the
  operation order of ``fmu_src``;
* ``config.h`` and ``variables.h`` (generated here from the spec): value references,
  store sizes, start values, parameter bounds, enumeration items, the GUID;
* ``planner_data.h`` (controller, generated): the baked planner model as C constants;
* the FMI 2.0 headers (from fmpy), and ``README.txt`` with the one-line gcc command.

The binary ``binaries/linux64/<model>.so`` is compiled here with exactly the command
``README.txt`` documents (:func:`gcc_command`), so a rebuild from ``sources/`` alone
gives the same binary. The zip is deterministic: sorted entries, fixed timestamps.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shlex
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from typing import Mapping

import fmpy

import fmu_src
from fmu_src import plant as plant_module
from fmu_src.hysteresis import DRNNPIModel, PIModel, RBFPIModel, load_model
from fmu_src.interface import SPECS, ModelSpec, Variable
from fmu_src.parameters import fmi_name
from fmu_src.planner import PlannerParams
from fmu_src.plant import PlantParams
from fmu_src.slaves.controller import STEP_TOLERANCE
from fmu_src.trackers import TrackerParams
from modeldescription import model_description_xml

from . import export as _export
from .errors import BuildError
from .export import ZIP_DATE, ensure_built, read_planner, with_start_values
from .files import atomic_path

#: hand-written C: the framework and one model file per FMU
C_SOURCE_DIR = Path(fmu_src.__file__).parent / "c"
FMI_HEADER_DIR = Path(fmpy.__file__).parent / "c-code"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FRAMEWORK = ("fmi2_framework.c", "fmi2_framework.h", "backend_native.c")
MODEL_FILES = {"GrindingController": ("controller_model.c", "controller_model.h"),
               "PneumaticPlant": ("plant_model.c", "plant_model.h")}
#: the parameter dataclasses of each FMU, in the order the Python slave checks them (params_of)
PARAMETER_GROUPS = {"GrindingController": (TrackerParams, PlannerParams), "PneumaticPlant": (PlantParams,)}
#: C flags: C99, no contraction into FMA and no fast-math, so the arithmetic is Python's
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")
DEFAULT_PLANNER_NAME = "planner.json"
MAX_STRING_LENGTH = 256  # fmi2_framework.h

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int "
    "long register restrict return short signed sizeof static struct switch typedef union unsigned void "
    "volatile while _Bool _Complex _Imaginary".split())
_TYPES = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Enumeration": "TYPE_ENUMERATION",
          "Boolean": "TYPE_BOOLEAN", "String": "TYPE_STRING"}
_STORE = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S"}


def gcc_command(model_name: str) -> str:
    """The one-line gcc command that builds the binary, run in the folder the FMU was unzipped into."""
    model_c = MODEL_FILES[model_name][0]
    return " ".join(("gcc", *CFLAGS, "-shared", "-Isources", f"-o binaries/linux64/{model_name}.so",
                     "sources/fmi2_framework.c", "sources/backend_native.c", f"sources/{model_c}", "-lm"))


# --------------------------------------------------------------------------- C literals

def _c_double(value: float) -> str:
    """A C double literal that reads back exactly (Python's repr is the shortest round-trip form)."""
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise BuildError(f"{value!r} has no C literal here (values must be finite)")
    text = repr(value)
    return text if any(c in text for c in ".en") else text + ".0"


def _c_string(text: str) -> str:
    if not text.isascii() or any(ord(c) < 32 for c in text):
        raise BuildError(f"string {text!r} must be printable ASCII to be a C literal")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_array(values) -> str:
    values = list(values) or [0.0]
    return "{" + ", ".join(_c_double(v) for v in values) + "}"


def _c_matrix(rows, cols: int) -> str:
    rows = [list(r) for r in rows] or [[0.0] * max(cols, 1)]
    return "{" + ", ".join(_c_array(r if r else [0.0]) for r in rows) + "}"


def _identifier(spec: ModelSpec, v: Variable) -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v.name) or v.name in _C_KEYWORDS:
        raise BuildError(f"{spec.model_name}: variable name {v.name!r} is not usable as a C identifier")
    return v.name


# --------------------------------------------------------------------------- generated headers

def _slots(spec: ModelSpec) -> dict[str, int]:
    """Each variable's slot in the store of its type (R, I, B or S)."""
    counters = {"R": 0, "I": 0, "B": 0, "S": 0}
    slots = {}
    for v in spec.variables:
        store = _STORE[v.type]
        slots[v.name] = counters[store]
        counters[store] += 1
    return slots


def _counts(spec: ModelSpec) -> dict[str, int]:
    counts = {"R": 0, "I": 0, "B": 0, "S": 0}
    for v in spec.variables:
        counts[_STORE[v.type]] += 1
    return counts


def config_header(spec: ModelSpec, guid: str, digest: str) -> str:
    """``config.h``: identity, value references, store slots and sizes, enumerations, constants."""
    slots, counts = _slots(spec), _counts(spec)
    model_h = MODEL_FILES[spec.model_name][1]
    inputs = [v for v in spec.variables if v.causality == "input"]
    for v in inputs:
        if v.type != "Real":
            raise BuildError(f"{spec.model_name}: input {v.name!r} is {v.type}; the C framework checks Real inputs")
    lines = [
        f"/* config.h: {spec.model_name}, generated by grindfmu (build_tools/c_export.py) from the",
        " * interface spec fmu_src/interface.py. Do not edit: rebuild the FMU instead. */",
        "#ifndef CONFIG_H",
        "#define CONFIG_H",
        "",
        f"#define MODEL_NAME {_c_string(spec.model_name)}",
        f"#define MODEL_GUID {_c_string(guid)}",
        f"#define MODEL_BUILD_DIGEST {_c_string(digest)}",
        f"#define MODEL_HEADER {_c_string(model_h)}",
        "",
        "/* value references: the positions in the interface spec */",
    ]
    for vr, v in enumerate(spec.variables):
        lines.append(f"#define VR_{_identifier(spec, v)} {vr}u")
    lines += [f"#define NUMBER_OF_VARIABLES {len(spec.variables)}", "",
              "/* each variable's slot in the store of its type (r Real, i Integer and Enumeration, b Boolean, s String) */"]
    for v in spec.variables:
        lines.append(f"#define {_STORE[v.type]}_{v.name} {slots[v.name]}")
    for store, name in (("R", "REALS"), ("I", "INTEGERS"), ("B", "BOOLEANS"), ("S", "STRINGS")):
        lines.append(f"#define N_{name} {counts[store]}")
        lines.append(f"#define N_{name}_ALLOC {max(counts[store], 1)}")
    lines += [f"#define N_INPUTS {len(inputs)}", f"#define N_INPUTS_ALLOC {max(len(inputs), 1)}", "",
              "/* declared bounds */"]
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
    groups = PARAMETER_GROUPS[spec.model_name]
    lines += ["", "/* parameter groups: the parameter dataclasses, checked in this order */", "enum {"]
    lines += [f"    GROUP_{cls.__name__} = {k}," for k, cls in enumerate(groups)]
    lines += ["};", f"#define N_PARAMETER_GROUPS {len(groups)}", "",
              "/* constants of the Python model */",
              f"#define BAR {_c_double(plant_module.BAR)}  /* Pa per bar */",
              f"#define STEP_TOLERANCE {_c_double(STEP_TOLERANCE)}  /* step = n T, relative to the step */",
              "", "#endif", ""]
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
    lines.append("static const fmi2Real REAL_START[N_REALS_ALLOC] = {"
                 + (", ".join(_c_double(v.start) for v in reals) or "0.0") + "};")
    lines.append("static const fmi2Integer INTEGER_START[N_INTEGERS_ALLOC] = {"
                 + (", ".join(str(int(v.start)) for v in integers) or "0") + "};")
    lines.append("static const fmi2Boolean BOOLEAN_START[N_BOOLEANS_ALLOC] = {"
                 + (", ".join("fmi2True" if v.start else "fmi2False" for v in booleans) or "fmi2False") + "};")
    lines.append("static const char *const STRING_START[N_STRINGS_ALLOC] = {"
                 + (", ".join(_c_string(str(v.start)) for v in strings) or '""') + "};")
    inputs = [v for v in spec.variables if v.causality == "input"]
    lines.append("static const unsigned INPUT_VRS[N_INPUTS_ALLOC] = {"
                 + (", ".join(f"VR_{v.name}" for v in inputs) or "0") + "};")
    lines.append("")
    groups = PARAMETER_GROUPS[spec.model_name]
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


_PLANNER_KINDS = {PIModel: "PLANNER_PI", RBFPIModel: "PLANNER_RBF_PI", DRNNPIModel: "PLANNER_DRNN_PI"}


def planner_header(model, name: str) -> str:
    """``planner_data.h``: the baked planner model's parameters as C constants (or none baked).

    Parameters
    ----------
    model : PIModel, RBFPIModel, DRNNPIModel or None
        The force -> pressure model, validated by :func:`fmu_src.hysteresis.load_model`.
    name : str
        The ``planner_model`` value that selects it.
    """
    n = len(model.thresholds) if model is not None else 0
    m = len(model.alpha) if isinstance(model, DRNNPIModel) else 0
    j = len(model.centers) if isinstance(model, RBFPIModel) else 0

    def get(attribute, default):
        return getattr(model, attribute, default) if model is not None else default
    lines = [
        "/* planner_data.h: the planner model baked into this GrindingController, generated by grindfmu",
        " * (build_tools/c_export.py) from the model's to_dict() (see planner.json beside it). Do not edit. */",
        "#ifndef PLANNER_DATA_H", "#define PLANNER_DATA_H", "",
        "#define PLANNER_PI 1", "#define PLANNER_RBF_PI 2", "#define PLANNER_DRNN_PI 3", "",
        f"#define PLANNER_BAKED {int(model is not None)}",
        f"#define PLANNER_NAME {_c_string(name if model is not None else '')}",
        f"#define PLANNER_MODEL {_PLANNER_KINDS[type(model)] if model is not None else 'PLANNER_PI'}",
        f"#define PLANNER_N {n}  /* play operators */",
        f"#define PLANNER_M {m}  /* dRNN hidden units */",
        f"#define PLANNER_J {j}  /* RBF centres */",
        f"#define PLANNER_MAX_OPERATORS {max(n, 1)}",
        f"#define PLANNER_MAX_HIDDEN {max(m, 1)}",
        f"#define PLANNER_MAX_CENTERS {max(j, 1)}",
        f"#define PLANNER_W0 {_c_double(get('w0', 0.0))}",
        f"#define PLANNER_BIAS {_c_double(get('bias', 0.0))}",
        f"#define PLANNER_SAMPLE_PERIOD {_c_double(get('sample_period', 1.0))}",
        f"#define PLANNER_WIDTH {_c_double(get('width', 1.0))}",
        f"#define PLANNER_INPUT_SCALE {_c_double(get('input_scale', 1.0))}",
        f"#define PLANNER_RATE_SCALE {_c_double(get('rate_scale', 1.0))}",
        f"#define PLANNER_INPUT_OFFSET {_c_double(get('input_offset', 0.0))}",
        "", "#ifdef PLANNER_DEFINE_TABLES",
        f"static const double PLANNER_THRESHOLDS[PLANNER_MAX_OPERATORS] = {_c_array(get('thresholds', ()))};",
        f"static const double PLANNER_WEIGHTS[PLANNER_MAX_OPERATORS] = "
        f"{_c_array(get('weights', ()) if isinstance(model, PIModel) else ())};",
        f"static const double PLANNER_CENTERS[PLANNER_MAX_CENTERS] = {_c_array(get('centers', ()))};",
        f"static const double PLANNER_RBF_W[PLANNER_MAX_OPERATORS][PLANNER_MAX_CENTERS] = "
        f"{_c_matrix(get('W', ()) if isinstance(model, RBFPIModel) else (), j)};",
        f"static const double PLANNER_C[PLANNER_MAX_OPERATORS] = {_c_array(get('c', ()))};",
        f"static const double PLANNER_W_HX[PLANNER_MAX_HIDDEN][2] = {_c_matrix(get('w_hx', ()), 2)};",
        f"static const double PLANNER_ALPHA[PLANNER_MAX_HIDDEN] = {_c_array(get('alpha', ()))};",
        f"static const double PLANNER_BETA[PLANNER_MAX_HIDDEN] = {_c_array(get('beta', ()))};",
        f"static const double PLANNER_W[PLANNER_MAX_OPERATORS][PLANNER_MAX_HIDDEN] = "
        f"{_c_matrix(get('W', ()) if isinstance(model, DRNNPIModel) else (), m)};",
        f"static const double PLANNER_B_G[PLANNER_MAX_OPERATORS] = {_c_array(get('b_g', ()))};",
        "#endif", "", "#endif", ""]
    return "\n".join(lines)


def _readme(spec: ModelSpec, planner_name: str | None) -> str:
    model_c, model_h = MODEL_FILES[spec.model_name]
    planner = ""
    if spec.model_name == "GrindingController":
        planner = ("\nThe planner: planner_model = \"\" runs the static line p = (F + F_0)/(A 1e5); "
                   + (f"planner_model = \"{planner_name}\" runs the model baked into planner_data.h "
                      f"(generated from {planner_name}, kept beside it for reference; the binary reads no file)."
                      if planner_name else "no other model is baked into this FMU.")
                   + "\nAny other value is an error at fmi2ExitInitializationMode naming planner_model.\n")
    return f"""{spec.model_name}: the C-source twin of the Python-backed {spec.model_name} FMU (grindfmu).

Build the binary from these sources alone. In the folder the FMU was unzipped into
(binaries/linux64/ is part of the FMU), run this one line:

    {gcc_command(spec.model_name)}

then zip that folder again (modelDescription.xml at the top of the zip) to get the FMU.
-ffp-contract=off and no -ffast-math keep the arithmetic the Python twin's, bit for bit;
-fvisibility=hidden exports the fmi2 functions only.

Files:
  fmi2_framework.c/.h  the FMI 2.0 functions, state machine, argument checks, FMU states, logging
  {model_c:<20} the equations (fmu_src/ in C, in the same operation order)
  {model_h:<20} the model's state
  config.h             generated from the interface spec: identity, value references, sizes
  variables.h          generated: variable table, start values, parameter bounds
{"  planner_data.h       generated: the baked planner model" + chr(10) if spec.model_name == "GrindingController" else ""}  fmi2*.h              the FMI 2.0 headers
{planner}
Statuses: a refused call (misuse, a non-finite input, a bad step) returns fmi2Error with a
message naming the variable; the instance stays usable and the next good call continues.
"""


# --------------------------------------------------------------------------- the build

def _digest(spec: ModelSpec, planner_json: bytes, planner_name: str | None) -> str:
    h = hashlib.sha256()
    for path in sorted(C_SOURCE_DIR.iterdir()):
        if path.suffix in (".c", ".h"):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(repr(spec).encode())
    h.update(planner_json)
    h.update(repr(planner_name).encode())
    return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class CBuildPlan:
    """The files of one C FMU before compilation (``files``: path in the FMU -> bytes)."""

    spec: ModelSpec
    files: dict[str, bytes]
    digest: str
    guid: str


def shipped_planner(model_name: str) -> tuple[dict | None, str | None]:
    """The planner model every Python build of the FMU ships (``export.shipped_resources``), and its name.

    The C twin bakes it by default, so that ``planner_model`` selects the same models in
    both twins. None, None if the Python FMU ships none.
    """
    shipped = getattr(_export, "shipped_resources", lambda name: {})(model_name)
    models = {name: data for name, data in shipped.items() if name.endswith(".json")}
    if len(models) != 1:
        return None, None
    (name, data), = models.items()
    return json.loads(data), name


def plan_c_build(model_name: str, *, start_values: Mapping[str, object] | None = None,
                 planner: Mapping | None = None, planner_name: str = DEFAULT_PLANNER_NAME) -> CBuildPlan:
    """Resolve the spec, generate the model description and headers, and collect the sources.

    Without ``planner``, the controller bakes the planner the Python FMU ships
    (:func:`shipped_planner`), under its own file name.
    """
    if model_name not in SPECS:
        raise BuildError(f"unknown FMU {model_name!r}; choose one of {', '.join(SPECS)}")
    spec = with_start_values(SPECS[model_name], dict(start_values or {}))
    if planner is None and model_name == "GrindingController":
        planner, shipped_name = shipped_planner(model_name)
        planner_name = shipped_name or planner_name
    model = None
    planner_json = b""
    if planner is not None:
        if model_name != "GrindingController":
            raise BuildError(f"{model_name} has no planner; only GrindingController takes planner=")
        if not re.fullmatch(r"[A-Za-z0-9_.\-]{1,200}", planner_name or ""):
            raise BuildError(f"planner_name {planner_name!r} must be a plain file name (letters, digits, _ . -)")
        try:
            model = load_model(planner)
        except ValueError as exc:
            raise BuildError(f"planner: {exc}") from None
        planner_json = (json.dumps(model.to_dict(), indent=2, allow_nan=False) + "\n").encode()
    source_files = ("fmi2_framework.c", "backend_native.c", MODEL_FILES[model_name][0])
    xml = model_description_xml(spec, needs_execution_tool=False, source_files=source_files)
    guid = re.search(rb'guid="([^"]+)"', xml).group(1).decode()
    digest = _digest(spec, planner_json, planner_name if model is not None else None)
    files = {"modelDescription.xml": xml}
    for name in FRAMEWORK + MODEL_FILES[model_name]:
        files[f"sources/{name}"] = (C_SOURCE_DIR / name).read_bytes()
    for name in FMI_HEADERS:
        path = FMI_HEADER_DIR / name
        if not path.exists():
            raise BuildError(f"the FMI 2.0 header {path} is missing (it ships with fmpy)")
        files[f"sources/{name}"] = path.read_bytes()
    files["sources/config.h"] = config_header(spec, guid, digest).encode()
    files["sources/variables.h"] = variables_header(spec).encode()
    if model_name == "GrindingController":
        files["sources/planner_data.h"] = planner_header(model, planner_name).encode()
        if model is not None:
            files[f"sources/{planner_name}"] = planner_json
    files["sources/README.txt"] = _readme(spec, planner_name if model is not None else None).encode()
    return CBuildPlan(spec, files, digest, guid)


def compile_binary(folder: str | Path, model_name: str) -> str:
    """Run :func:`gcc_command` in an unzipped C FMU ``folder``; returns gcc's messages (warnings).

    Raises
    ------
    BuildError
        If gcc is missing or the compilation fails.
    """
    folder = Path(folder)
    (folder / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    if shutil.which("gcc") is None:
        raise BuildError("gcc is needed to build the C twin of the FMUs, and it is not on PATH")
    result = subprocess.run(shlex.split(gcc_command(model_name)), cwd=folder, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"gcc could not build {model_name}:\n{result.stderr.strip()}")
    return result.stderr


def pack_fmu(entries: Mapping[str, bytes], target: str | Path) -> Path:
    """Write ``entries`` as a zip with sorted names and fixed timestamps, atomically."""
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
            dst.writestr(info, entries[name])
    return Path(target)


def build_c_fmu(model_name: str, out_dir: str | Path, *, start_values: Mapping[str, object] | None = None,
                planner: Mapping | None = None, planner_name: str = DEFAULT_PLANNER_NAME) -> Path:
    """Build the C-source twin of one FMU.

    Parameters
    ----------
    model_name : str
        ``GrindingController`` or ``PneumaticPlant``.
    out_dir : path
        Folder for ``<model_name>.fmu`` (written atomically).
    start_values : mapping, optional
        Start values to change, by variable name; they go into the XML and into the
        generated ``config.h`` defaults. ``{"planner_model": planner_name}`` makes the
        baked planner the default.
    planner : dict, optional
        A hysteresis model's ``to_dict()`` (PI, RBF-PI or dRNN-PI; controller only),
        baked into ``sources/planner_data.h`` as C constants. ``planner_model =
        planner_name`` selects it at run time, ``""`` the static line. Without it, the
        controller bakes the planner the Python FMU ships (``drnn_pi.json``), under its name.
    planner_name : str
        The ``planner_model`` value that selects the baked model (when ``planner`` is given).

    Returns
    -------
    Path
        The FMU.

    Raises
    ------
    BuildError
        On an unknown FMU or variable, a bad planner, or a failed compilation.
    """
    plan = plan_c_build(model_name, start_values=start_values, planner=planner, planner_name=planner_name)
    with tempfile.TemporaryDirectory(prefix="grindfmu_c_build_") as tmp:
        stage = Path(tmp)
        for name, data in plan.files.items():
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / name).write_bytes(data)
        compile_binary(stage, model_name)
        binary = f"binaries/linux64/{model_name}.so"
        entries = dict(plan.files)
        entries[binary] = (stage / binary).read_bytes()
    return pack_fmu(entries, Path(out_dir) / f"{model_name}.fmu")


def built_c_digest(fmu_path: str | Path) -> str | None:
    """The build digest a C FMU carries in its ``sources/config.h``, or None if unreadable."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            text = z.read("sources/config.h").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    match = re.search(r'#define MODEL_BUILD_DIGEST "([0-9a-f]+)"', text)
    return match.group(1) if match else None


def ensure_c_fmus(cache_dir: str | Path) -> dict[str, Path]:
    """Both default C FMUs in ``cache_dir``, rebuilt only when missing or stale (their digest differs)."""
    return ensure_built(cache_dir, lambda name, path: built_c_digest(path) == plan_c_build(name).digest,
                        build_c_fmu)


def build_all_c(out_dir: str | Path, *, planner: str | Path | None = None) -> dict[str, Path]:
    """Build both C FMUs into ``out_dir``; returns model name -> path (``grindfmu build --runtime c``).

    Parameters
    ----------
    planner : path, optional
        A hysteresis-model JSON (``grindfmu identify``) to bake into the controller as
        ``planner.json`` and select, as :func:`build_tools.export.build_all` ships and selects
        it. The C controller bakes one model, so this one replaces the shipped default.
    """
    controller = {}
    if planner is not None:
        _, model = read_planner(planner)
        controller = {"start_values": {"planner_model": DEFAULT_PLANNER_NAME}, "planner": model.to_dict()}
    return {"GrindingController": build_c_fmu("GrindingController", out_dir, **controller),
            "PneumaticPlant": build_c_fmu("PneumaticPlant", out_dir)}
