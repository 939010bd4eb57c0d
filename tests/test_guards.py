"""Every guard of the runtime and of the twins, crossed: each test steps over one bound and checks the status
and that the message names the variable or the fault (docs/reliability.md, "Guards").

The bounds: value references beyond the last variable, for every FMI 2.0 and FMI 3.0 type; the range of an
integer and the length of a string; NULL arguments; the states a function may be called in; the checks of a
serialized FMU state (crafted bytes with their checksum recomputed as framework.c computes it); the pool of
FMU states; the clamps and refusals of both twins, measured in their outputs. Every test runs on both runtimes.
"""
import ctypes
import json
import math
import re
import zipfile
from pathlib import Path

import pytest
from fmi_harness import DISCARD, ERROR, OK, WARNING, H, Slave, unzip
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import fmi3LogMessageCallback

from grindfmu.build_tools.cosim.instance import FmuInstance
from grindfmu.build_tools.export.c_fmu import build_c_fmu
from grindfmu.fmu_src.controller.planner_files import SHIPPED
from grindfmu.fmu_src.controller.trackers import TRACKERS
from grindfmu.fmu_src.registry import MODELS

pytestmark = pytest.mark.integration

CONTROLLER, PLANT = MODELS["controller"], MODELS["plant"]
MASK64 = (1 << 64) - 1
VR_MAX = 2**32 - 1  # the largest value reference a host can pass
#: fmi2StatusKind: fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = range(4)


#: FMU path -> the folder it was extracted into once, shared by this module's instances
_UNZIPPED = {}


@pytest.fixture(scope="module", autouse=True)
def _extracted_once(tmp_path_factory):
    _UNZIPPED["root"] = tmp_path_factory.mktemp("unzipped")
    yield
    _UNZIPPED.clear()


def make(slaves, path, name="test", **options):
    """An instance of the FMU at ``path`` (freed after the test), from the module's one extracted copy."""
    if path not in _UNZIPPED:
        _UNZIPPED[path] = unzip(path, _UNZIPPED["root"] / f"{len(_UNZIPPED)}-{Path(path).stem}")
    s = Slave(path, name=name, unzipdir=_UNZIPPED[path], **options)
    slaves.append(s)
    return s


def raw(s, function, *args):
    """Call an FMI function of ``s``'s library with C arguments (no fmpy wrapper); its status."""
    f = s.fmu.dll[function]  # a fresh function pointer, without fmpy's argument types
    f.restype = ctypes.c_int
    return f(ctypes.c_void_p(s.fmu.component), *args)


def refs(*vrs):
    return (ctypes.c_uint32 * len(vrs))(*vrs)


def last(s, status=ERROR):
    """The last message logged with ``status``."""
    return [m for st, m in s.messages if st == status][-1]


# ------------------------------------------------------------------ the instance handle
#: the functions that take no instance (or make or free one)
NO_INSTANCE = {"GetVersion", "GetTypesPlatform", "Instantiate", "InstantiateModelExchange", "InstantiateCoSimulation",
               "InstantiateScheduledExecution", "FreeInstance"}


def _no_instance_is_an_error_for_every_function(s, fmi):
    names = sorted(n for n in dir(s.fmu) if re.fullmatch(rf"fmi{fmi}[A-Z]\w+", n) and n[4:] not in NO_INSTANCE)
    assert len(names) >= (30 if fmi == 2 else 70), names
    other = ctypes.create_string_buffer(4096)  # memory that is not an instance of this FMU
    for name in names:
        function = getattr(s.fmu.dll, name)  # with fmpy's argument types
        args = [t() for t in function.argtypes[1:]]  # 0, false, NULL
        for handle in (None, ctypes.addressof(other)):
            assert function(handle, *args) == ERROR, (name, handle)
    for handle in (None, ctypes.addressof(other)):
        getattr(s.fmu.dll, f"fmi{fmi}FreeInstance")(handle)  # a no-op
    assert s.start() == OK and s.step() != ERROR  # the FMU's own instance is untouched


def test_fmi2_every_function_given_no_instance_or_a_pointer_to_something_else_is_an_error(runtime_fmus, slaves):
    _no_instance_is_an_error_for_every_function(make(slaves, runtime_fmus["controller"]), 2)


def test_fmi3_every_function_given_no_instance_or_a_pointer_to_something_else_is_an_error(runtime_fmus3, slaves):
    _no_instance_is_an_error_for_every_function(make(slaves, runtime_fmus3["controller"]), 3)


# ------------------------------------------------------------------ value references, FMI 2.0
#: FMI 2.0 type -> (ctypes type of a value, a value to set, what a refused getter gives)
FMI2_TYPES = {"Real": (ctypes.c_double, 1.0, None), "Integer": (ctypes.c_int, 1, 0),
              "Boolean": (ctypes.c_int, 1, 0), "String": (ctypes.c_char_p, b"x", b"")}


@pytest.mark.parametrize("model", list(MODELS))
def test_fmi2_value_references_beyond_the_last_variable_are_errors_for_every_type(runtime_fmus, slaves, model):
    entry = MODELS[model]
    s = make(slaves, runtime_fmus[model])
    assert s.start() == OK
    n = len(entry.spec.variables)
    for type_name, (ctype, value, refused) in FMI2_TYPES.items():
        for vr in (n, n + 1, VR_MAX):
            out = (ctype * 1)(value if ctype is not ctypes.c_char_p else b"junk")
            assert raw(s, f"fmi2Get{type_name}", refs(vr), ctypes.c_size_t(1), out) == ERROR
            assert last(s) == f"fmi2Get{type_name}: value reference {vr} is not a variable of {entry.name}"
            if refused is None:
                assert math.isnan(out[0])
            else:
                assert out[0] == refused  # NaN, 0, false or "": never the stale buffer
            assert raw(s, f"fmi2Set{type_name}", refs(vr), ctypes.c_size_t(1), (ctype * 1)(value)) == ERROR
            assert last(s) == f"fmi2Set{type_name}: value reference {vr} is not a variable of {entry.name}"
    final = entry.spec.variables[-1]  # the last value reference is a variable
    assert s.get(final.name) == final.start


# ------------------------------------------------------------------ value references, FMI 3.0
#: the FMI 3.0 types the FMUs have: name -> (ctypes type, a value to set)
FMI3_TYPES = {"Float64": (ctypes.c_double, 1.0), "Int32": (ctypes.c_int32, 1), "Int64": (ctypes.c_int64, 1),
              "Boolean": (ctypes.c_bool, True), "String": (ctypes.c_char_p, b"x")}
#: ... and the ones they have no variables of
FMI3_ABSENT = {"Float32": ctypes.c_float, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16,
               "UInt16": ctypes.c_uint16, "UInt32": ctypes.c_uint32, "UInt64": ctypes.c_uint64}


@pytest.mark.parametrize("model", list(MODELS))
def test_fmi3_value_references_beyond_the_last_variable_are_errors_for_every_type(runtime_fmus3, slaves, model):
    entry = MODELS[model]
    s = make(slaves, runtime_fmus3[model])
    assert s.start() == OK
    n = len(entry.spec.variables)  # n is the independent variable time
    one = ctypes.c_size_t(1)
    for type_name, (ctype, value) in FMI3_TYPES.items():
        for vr in (n + 1, VR_MAX) if type_name == "Float64" else (n, n + 1, VR_MAX):
            for verb in ("Get", "Set"):
                assert raw(s, f"fmi3{verb}{type_name}", refs(vr), one, (ctype * 1)(value), one) == ERROR
                assert last(s) == f"fmi3{verb}{type_name}: value reference {vr} is not a variable of {entry.name}"
    for type_name, ctype in {**FMI3_ABSENT, "Binary": None}.items():
        for vr in (n + 1, VR_MAX):
            for verb in ("Get", "Set"):
                if ctype is None:
                    sizes, values = (ctypes.c_size_t * 1)(3), (ctypes.c_void_p * 1)(1)
                    assert raw(s, f"fmi3{verb}Binary", refs(vr), one, sizes, values, one) == ERROR
                else:
                    assert raw(s, f"fmi3{verb}{type_name}", refs(vr), one, (ctype * 1)(1), one) == ERROR
                assert last(s) == f"fmi3{verb}{type_name}: value reference {vr} is not a variable of {entry.name}"
    # the independent variable: read as the FMU's time, never set
    assert s.fmu.getFloat64([n]) == [0.0]
    assert raw(s, "fmi3SetFloat64", refs(n), one, (ctypes.c_double * 1)(1.0), one) == ERROR
    assert last(s) == f"fmi3SetFloat64: the independent variable time (value reference {n}) cannot be set; ignored"
    assert s.call("doStep", 0.0, 1e-3) == (False, False, False, 1e-3)  # fmpy's fmi3DoStep: the output arguments
    assert s.fmu.getFloat64([n]) == [1e-3]


@pytest.mark.parametrize("model", list(MODELS))
def test_fmi3_getters_of_types_without_variables_name_the_variable_and_zero_the_values(runtime_fmus3, slaves,
                                                                                       model):
    s = make(slaves, runtime_fmus3[model])
    assert s.start() == OK
    first = MODELS[model].spec.variables[0]  # a Float64 input of both FMUs
    vr, one = refs(0, 0), ctypes.c_size_t(2)
    # the host's arrays are the two values in the middle of four: the ends (5 and 9) are not the FMU's to write
    middle = lambda array: ctypes.byref(array, ctypes.sizeof(array) // 4)  # noqa: E731
    for type_name, ctype in FMI3_ABSENT.items():
        out = (ctype * 4)(5, 7, 7, 5)
        assert raw(s, f"fmi3Get{type_name}", vr, one, middle(out), one) == ERROR
        assert list(out) == [5, 0, 0, 5], type_name
        assert last(s) == (f"fmi3Get{type_name}: variable {first.name} (value reference 0) is a Float64, "
                           f"not a{'n' if type_name[0] in 'AEIO' else ''} {type_name} variable")
        assert raw(s, f"fmi3Set{type_name}", vr, one, out, one) == ERROR
        assert raw(s, f"fmi3Get{type_name}", vr, ctypes.c_size_t(0), out, ctypes.c_size_t(0)) == OK  # none asked
    sizes, values = (ctypes.c_size_t * 4)(9, 3, 3, 9), (ctypes.c_void_p * 4)(9, 1, 1, 9)
    assert raw(s, "fmi3GetBinary", vr, one, middle(sizes), middle(values), one) == ERROR
    assert list(sizes) == [9, 0, 0, 9] and list(values) == [9, None, None, 9]
    assert "is a Float64, not a Binary variable" in last(s)
    assert raw(s, "fmi3SetBinary", vr, one, sizes, values, one) == ERROR


def test_fmi3_variables_of_the_other_integer_types_are_refused_by_name(runtime_fmus3, slaves):
    p = make(slaves, runtime_fmus3["plant"])
    assert p.start() == OK
    vr = {v.name: v.valueReference for v in p.description.modelVariables}
    one = ctypes.c_size_t(1)
    assert raw(p, "fmi3GetInt64", refs(vr["noise_seed"]), one, (ctypes.c_int64 * 1)(), one) == ERROR
    assert last(p) == f"fmi3GetInt64: variable noise_seed (value reference {vr['noise_seed']}) is an Int32, not an " \
                      "Int64 variable"
    assert raw(p, "fmi3GetInt32", refs(vr["contact_mode"]), one, (ctypes.c_int32 * 1)(), one) == ERROR
    assert last(p) == f"fmi3GetInt32: variable contact_mode (value reference {vr['contact_mode']}) is an " \
                      "Enumeration, not an Int32 variable"
    assert p.fmu.getInt32([vr["noise_seed"]]) == [1] and p.fmu.getInt64([vr["contact_mode"]]) == [0]


# ------------------------------------------------------------------ ranges, lengths, NULL arrays
def test_a_boolean_is_stored_as_0_or_1_whatever_true_the_host_passes(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    vr, one = refs(c.vr("angle_compensation")), ctypes.c_size_t(1)
    for given, stored in ((2, 1), (-1, 1), (0, 0)):
        assert raw(c, "fmi2SetBoolean", vr, one, (ctypes.c_int * 1)(given)) == OK
        assert c.enter_initialization() == OK
        out = (ctypes.c_int * 1)(7)
        assert raw(c, "fmi2GetBoolean", vr, one, out) == OK and out[0] == stored
        assert c.call("reset") == OK


def test_a_string_start_value_is_the_value_after_instantiation_and_after_reset(tmp_path, slaves):
    """A controller built with planner_model = the shipped planner's file (the C twin: the framework's start values
    are the same code in both runtimes; its build takes about 3 s of CPU)."""
    c = make(slaves, build_c_fmu("controller", tmp_path, start_values={"planner_model": SHIPPED.name},
                                 platforms="host"))
    for _ in range(2):  # as instantiated, then after a reset from another value
        assert c.enter_initialization() == OK and c.get("planner_model") == SHIPPED.name.encode()
        assert c.set(planner_model="") == OK and c.get("planner_model") == b""
        assert c.reset() == OK


def _strings_too_long_or_null_are_refused(c, setter, *count):
    """planner_model set to 255 characters, to 256 and to NULL (``count``: FMI 3.0's nValues)."""
    assert c.set(planner_model="a" * 255) == OK
    assert c.set(planner_model="b" * 256) == ERROR
    assert last(c) == f"{setter}: the value of planner_model is longer than 255 characters; ignored"
    one, null = ctypes.c_size_t(1), (ctypes.c_char_p * 1)(None)
    assert raw(c, setter, refs(c.vr("planner_model")), one, null, *count) == ERROR
    assert last(c) == f"{setter}: the value of planner_model is NULL; ignored"


def test_fmi2_a_string_too_long_or_null_is_refused_naming_the_variable(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    _strings_too_long_or_null_are_refused(c, "fmi2SetString")
    assert c.enter_initialization() == OK and c.get("planner_model") == b"a" * 255  # the longest one was set


def test_fmi3_an_integer_beyond_the_int_range_and_a_bad_string_are_refused_naming_the_variable(runtime_fmus3,
                                                                                               slaves):
    c = make(slaves, runtime_fmus3["controller"])
    for value in (2**31, -2**31 - 1, 2**40):  # only Int64 carries a value beyond the int the framework stores
        assert c.call("setInt64", [c.vr("tracker")], [value]) == ERROR
        assert last(c) == f"fmi3SetInt64: {value} is out of range for tracker; ignored"
    for value in (2**31 - 1, -2**31):
        assert c.call("setInt64", [c.vr("tracker")], [value]) == OK
        assert c.fmu.getInt64([c.vr("tracker")]) == [value]
    _strings_too_long_or_null_are_refused(c, "fmi3SetString", ctypes.c_size_t(1))
    assert c.get("planner_model") == "a" * 255


def _null_arrays_are_refused(s, get, set_, extra, vr_name, values_name):
    one, d = ctypes.c_size_t(1), (ctypes.c_double * 2)()
    for function in (get, set_):
        assert raw(s, function, None, one, d, *extra) == ERROR
        assert last(s) == f"{function}: argument {vr_name} is NULL"
        assert raw(s, function, refs(1), one, None, *extra) == ERROR
        assert last(s) == f"{function}: argument {values_name} is NULL"
        assert raw(s, function, None, ctypes.c_size_t(0), None, *[ctypes.c_size_t(0)] * len(extra)) == OK  # none


def test_fmi2_null_arrays_are_errors_naming_the_argument(runtime_fmus, slaves):
    s = make(slaves, runtime_fmus["controller"])
    assert s.start() == OK
    _null_arrays_are_refused(s, "fmi2GetReal", "fmi2SetReal", (), "vr", "value")


def test_fmi3_null_arrays_and_a_count_mismatch_are_errors_naming_the_argument(runtime_fmus3, slaves):
    s = make(slaves, runtime_fmus3["controller"])
    assert s.start() == OK
    one, d = ctypes.c_size_t(1), (ctypes.c_double * 2)()
    _null_arrays_are_refused(s, "fmi3GetFloat64", "fmi3SetFloat64", (one,), "valueReferences", "values")
    assert raw(s, "fmi3GetFloat64", refs(1), one, d, ctypes.c_size_t(2)) == ERROR
    assert last(s) == "fmi3GetFloat64: nValues = 2 but nValueReferences = 1; this FMU has no arrays"
    assert raw(s, "fmi3GetFloat32", refs(1), one, d, ctypes.c_size_t(2)) == ERROR
    assert last(s) == "fmi3GetFloat32: nValues = 2 but nValueReferences = 1; this FMU has no arrays"


# ------------------------------------------------------------------ the states a call may be made in
def test_each_call_outside_its_states_is_refused_naming_the_state_and_the_instance_goes_on(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    assert c.call("setupExperiment", startTime=math.nan) == ERROR
    assert last(c) == "fmi2SetupExperiment: startTime is not finite"
    assert c.call("setupExperiment", startTime=2.5) == OK
    assert c.set(force_ref=40.0, pressure=1.0) == OK  # inputs and parameters before initialization
    assert c.call("enterInitializationMode") == OK
    assert c.call("setupExperiment", startTime=0.0) == ERROR
    assert last(c) == "fmi2SetupExperiment is not allowed in state initialization mode"
    assert c.step(2.5) == ERROR
    assert last(c) == "doStep at t = 2.5 refused: exitInitializationMode was not called"
    assert c.call("enterInitializationMode") == ERROR
    assert last(c) == "fmi2EnterInitializationMode is not allowed in state initialization mode"
    assert c.call("exitInitializationMode") == OK
    assert c.call("exitInitializationMode") == ERROR
    assert last(c) == "fmi2ExitInitializationMode is not allowed in state step complete"
    t = ctypes.c_double()
    assert raw(c, "fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, ctypes.byref(t)) == OK and t.value == 2.5
    assert c.step(2.5) == OK and c.step(2.501, 0.0) == ERROR  # a refused step does not advance the time
    assert raw(c, "fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, ctypes.byref(t)) == OK and t.value == 2.501
    assert c.call("terminate") == OK
    assert c.call("terminate") == ERROR and last(c) == "fmi2Terminate is not allowed in state terminated"
    assert c.step(2.501) == ERROR and last(c) == "fmi2DoStep is not allowed in state terminated"
    assert c.set(force_ref=1.0) == ERROR and last(c) == "fmi2SetReal is not allowed in state terminated"
    assert c.get("force_ref") == 40.0  # getters still work
    assert c.call("reset") == OK  # instantiated again, with the start values
    assert c.call("getReal", [c.vr("force_ref")]) == ERROR
    assert last(c) == "fmi2GetReal is not allowed in state instantiated"
    assert c.start() == OK and c.get("force_ref") == 0.0 and c.step() == OK


def test_fmi3_start_time_configuration_mode_and_step_outputs_are_guarded(runtime_fmus3, slaves):
    c = make(slaves, runtime_fmus3["controller"])
    time_vr = len(CONTROLLER.spec.variables)
    assert c.fmu.getFloat64([c.vr("force_ref")]) == [0.0]  # FMI 3.0 reads in every state
    assert c.call("enterInitializationMode", startTime=math.inf) == ERROR
    assert last(c) == "fmi3EnterInitializationMode: startTime is not finite"
    assert c.call("exitConfigurationMode") == ERROR
    assert last(c) == "fmi3ExitConfigurationMode is not allowed in state instantiated"
    assert c.call("enterConfigurationMode") == OK
    assert c.call("setFloat64", [c.vr("kp")], [5.0]) == ERROR  # no structural parameters to configure
    assert last(c) == "fmi3SetFloat64 is not allowed in state configuration mode"
    assert c.call("getFMUState") == ERROR and last(c) == "fmi3GetFMUState is not allowed in state configuration mode"
    assert c.call("enterInitializationMode", startTime=0.0) == ERROR
    assert c.call("exitConfigurationMode") == OK
    assert c.call("enterInitializationMode", startTime=1.5) == OK and c.call("exitInitializationMode") == OK
    assert c.fmu.getFloat64([time_vr]) == [1.5]
    flags = [ctypes.c_bool(True) for _ in range(3)] + [ctypes.c_double(-1.0)]
    pointers = [ctypes.byref(f) for f in flags]
    for k, argument in enumerate(("eventHandlingNeeded", "terminateSimulation", "earlyReturn", "lastSuccessfulTime")):
        args = pointers[:k] + [None] + pointers[k + 1:]
        assert raw(c, "fmi3DoStep", ctypes.c_double(1.5), ctypes.c_double(H), ctypes.c_bool(True), *args) == ERROR
        assert last(c) == f"fmi3DoStep: argument {argument} is NULL"
    assert c.fmu.getFloat64([time_vr]) == [1.5]  # no step was taken
    assert raw(c, "fmi3DoStep", ctypes.c_double(1.5), ctypes.c_double(H), ctypes.c_bool(True), *pointers) == OK
    assert [f.value for f in flags] == [False, False, False, 1.5 + H]
    assert raw(c, "fmi3DoStep", ctypes.c_double(1.501), ctypes.c_double(-H), ctypes.c_bool(True), *pointers) == ERROR
    assert flags[3].value == 1.5 + H  # the last successful time, not the refused step's end
    assert c.call("enterConfigurationMode") == ERROR
    assert last(c) == "fmi3EnterConfigurationMode: this FMU has no tunable structural parameters to reconfigure"


def test_fmi3_logging_booleans_and_fmu_states_go_through_the_fmi3_functions(runtime_fmus3, slaves):
    quiet = make(slaves, runtime_fmus3["controller"], "quiet", logging_on=False)
    c = make(slaves, runtime_fmus3["controller"], "loud")
    assert c.fmu.getBoolean([c.vr("angle_compensation")]) == [True]
    assert c.call("setBoolean", [c.vr("angle_compensation")], [False]) == OK
    assert c.fmu.getBoolean([c.vr("angle_compensation")]) == [False]
    for s in (quiet, c):
        assert s.start(pressure=1.0, paper_configuration=True) == OK  # the voltage moves at the reference's step
        s.set(force_ref=-1.0)
        assert s.step() != ERROR
    assert not [m for st, m in quiet.messages if st == WARNING]  # logging off: the clamp's warning stays in
    assert [m for st, m in c.messages if st == WARNING] == [
        "t = 0.0: input force_ref = -1.0 N is negative (a contact force cannot pull); using 0 N"]
    state = c.get_state()
    size = ctypes.c_size_t()
    assert raw(c, "fmi3SerializedFMUStateSize", state, ctypes.byref(size)) == OK
    blob = c.serialize(state)
    assert len(blob) == size.value and blob[:8] == b"GRINDFMU"
    assert raw(c, "fmi3SerializedFMUStateSize", state, None) == ERROR
    assert last(c) == "fmi3SerializedFMUStateSize: argument size is NULL"
    buffer = ctypes.create_string_buffer(size.value)
    assert raw(c, "fmi3SerializeFMUState", state, buffer, ctypes.c_size_t(size.value - 1)) == ERROR
    assert last(c).startswith(f"fmi3SerializeFMUState: argument size = {size.value - 1} is below")
    assert c.deserialize(blob[:-1]) == ERROR
    assert last(c).startswith("fmi3DeserializeFMUState: the serialized state is refused: ")
    assert raw(c, "fmi3GetFMUState", None) == ERROR and last(c) == "fmi3GetFMUState: argument FMUstate is NULL"
    voltage = c.get("voltage")
    c.set(force_ref=40.0)
    assert c.step(H) != ERROR and c.get("voltage") != voltage
    restored = c.deserialize(blob)
    assert c.set_state(restored) == OK and c.get("voltage") == voltage
    foreign = quiet.get_state()
    assert c.set_state(foreign) == ERROR and last(c).startswith("fmi3SetFMUState: argument FMUstate is not a state")
    assert c.free_state(foreign) == ERROR and last(c).startswith("fmi3FreeFMUState: argument FMUstate is not a state")
    assert c.free_state(restored) == OK and c.free_state(state) == OK


def test_fmi2_status_getters_give_the_two_statuses_there_are_and_discard_the_others(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    status, real, integer, boolean = ctypes.c_int(7), ctypes.c_double(-1.0), ctypes.c_int(7), ctypes.c_int(1)
    string = ctypes.c_char_p(b"junk")
    assert raw(c, "fmi2GetBooleanStatus", TERMINATED, ctypes.byref(boolean)) == OK and boolean.value == 0
    assert raw(c, "fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, ctypes.byref(real)) == OK and real.value == 0.0
    for function, kind, value, why in (
            ("fmi2GetStatus", DO_STEP_STATUS, status, "no status of this kind (fmi2DoStep is synchronous)"),
            ("fmi2GetRealStatus", TERMINATED, real, "only fmi2LastSuccessfulTime is available"),
            ("fmi2GetIntegerStatus", LAST_SUCCESSFUL_TIME, integer, "no Integer status is available"),
            ("fmi2GetBooleanStatus", LAST_SUCCESSFUL_TIME, boolean, "only fmi2Terminated is available"),
            ("fmi2GetStringStatus", PENDING_STATUS, string, "no String status is available")):
        for asked in (kind, -1, 4):  # and kinds that do not exist
            assert raw(c, function, asked, ctypes.byref(value)) == DISCARD, (function, asked)
            assert last(c, DISCARD) == f"{function}: {why}"
        assert raw(c, function, kind, None) == ERROR and last(c) == f"{function}: argument value is NULL"
    assert raw(c, "fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, None) == ERROR


@pytest.mark.parametrize("function, args, why", [
    ("fmi2CancelStep", (), "fmi2DoStep never returns fmi2Pending, so there is no step to cancel"),
    ("fmi2SetRealInputDerivatives", (None, 0, None, None), "not supported (canInterpolateInputs is false)"),
    ("fmi2GetRealOutputDerivatives", (None, 0, None, None), "not supported (maxOutputDerivativeOrder is 0)"),
    ("fmi2GetDirectionalDerivative", (None, 0, None, 0, None, None),
     "not provided (providesDirectionalDerivative is false)"),
])
def test_fmi2_functions_the_fmus_do_not_provide_are_errors_saying_why(runtime_fmus, slaves, function, args, why):
    c = make(slaves, runtime_fmus["controller"])
    assert c.start() == OK
    assert raw(c, function, *[ctypes.c_size_t(a) if isinstance(a, int) else a for a in args]) == ERROR
    assert last(c) == f"{function}: {why}"
    assert c.step() == OK


# ------------------------------------------------------------------ logging
def test_warnings_reach_the_logger_only_with_logging_on_and_their_category_and_errors_always(runtime_fmus, slaves):
    quiet = make(slaves, runtime_fmus["controller"], "quiet", logging_on=False)
    c = make(slaves, runtime_fmus["controller"], "loud")
    for s in (quiet, c):
        assert s.start(pressure=1.0) == OK

    def warned(s, k):
        """Start a new episode of force_ref < 0 (one warning each) and say whether it reached the logger."""
        s.set(force_ref=1.0, pressure=1.0)
        assert s.step(2 * k * H) == OK
        before = len(s.messages)
        s.set(force_ref=-1.0)
        assert s.step((2 * k + 1) * H) == OK
        return any(st == WARNING and "force_ref = -1.0 N is negative" in m for st, m in s.messages[before:])

    def discarded(s):
        before = len(s.messages)
        assert raw(s, "fmi2GetStatus", DO_STEP_STATUS, ctypes.byref(ctypes.c_int())) == DISCARD
        return len(s.messages) > before

    assert not warned(quiet, 0) and not discarded(quiet)
    assert quiet.step(0.0, 0.0) == ERROR and "communication step 0.0 s" in last(quiet)  # errors always
    assert warned(c, 0) and discarded(c)  # logging on, every category
    for categories, warning, discard in ((["logStatusError"], False, False), (["logStatusWarning"], True, False),
                                         (["logStatusDiscard", "logStatusFatal"], False, True),
                                         (["logAll"], True, True), ([], True, True)):
        assert c.call("setDebugLogging", True, categories) == OK
        assert warned(c, len(c.messages)) == warning and discarded(c) == discard, categories
        assert c.step(0.0, -1.0) == ERROR and "communication step -1.0 s" in last(c)
    assert c.call("setDebugLogging", True, ["logNothing"]) == ERROR
    assert last(c) == "fmi2SetDebugLogging: logNothing is not a log category of GrindingController; logging unchanged"
    assert warned(c, 900)  # unchanged: every category
    assert raw(c, "fmi2SetDebugLogging", 1, ctypes.c_size_t(1), None) == ERROR
    assert last(c) == "fmi2SetDebugLogging: argument categories is NULL"
    assert raw(c, "fmi2SetDebugLogging", 1, ctypes.c_size_t(2), (ctypes.c_char_p * 2)(b"logAll", None)) == ERROR
    assert last(c) == "fmi2SetDebugLogging: NULL is not a log category of GrindingController; logging unchanged"
    assert c.call("setDebugLogging", False, []) == OK and not warned(c, 950)


def test_the_host_logger_gets_the_category_of_each_status(runtime_fmus):
    c = Slave(runtime_fmus["controller"], name="categories")
    got, environment = [], ctypes.c_int(42)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: got.append(
        (env, name, status, category)))
    callbacks.componentEnvironment = ctypes.cast(ctypes.byref(environment), ctypes.c_void_p)
    callbacks.allocateMemory, callbacks.freeMemory = c.callbacks.allocateMemory, c.callbacks.freeMemory
    lib = c.fmu.dll
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    try:
        uri = (Path(c.unzipdir) / "resources").as_uri().encode()
        handle = ctypes.c_void_p(lib.fmi2Instantiate(b"mine", 1, c.description.guid.encode(), uri,
                                                     ctypes.byref(callbacks), 0, 1))
        assert handle.value
        lib.fmi2SetupExperiment(handle, 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0.0))
        lib.fmi2EnterInitializationMode(handle)
        lib.fmi2ExitInitializationMode(handle)
        vr, value = refs(c.vr("force_ref")), (ctypes.c_double * 1)(-1.0)
        assert lib.fmi2SetReal(handle, vr, ctypes.c_size_t(1), value) == OK
        assert lib.fmi2DoStep(handle, ctypes.c_double(0.0), ctypes.c_double(H), 1) == OK
        assert lib.fmi2GetStatus(handle, DO_STEP_STATUS, ctypes.byref(ctypes.c_int())) == DISCARD
        assert lib.fmi2DoStep(handle, ctypes.c_double(0.0), ctypes.c_double(0.0), 1) == ERROR
        env = ctypes.addressof(environment)  # the host's environment comes back with every message
        assert got == [(env, b"mine", WARNING, b"logStatusWarning"), (env, b"mine", DISCARD, b"logStatusDiscard"),
                       (env, b"mine", ERROR, b"logStatusError")]
        lib.fmi2FreeInstance(handle)
    finally:
        c.free()


# ------------------------------------------------------------------ instantiation
def _fmi2_instantiate(c, name, resource_uri, *, kind=1, guid=None, callbacks=None, planner=False):
    """Whether the controller instantiates from this resource URI (with ``planner``: and initializes with the
    planner model it ships in its resources folder, read from there by the Python runtime)."""
    lib = c.fmu.dll
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    for function in ("fmi2FreeInstance", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode"):
        getattr(lib, function).argtypes = [ctypes.c_void_p]
    handle = lib.fmi2Instantiate(name, kind, (guid or c.description.guid).encode(), resource_uri,
                                 ctypes.byref(callbacks or c.callbacks), 0, 0)
    if not handle:
        return False
    try:
        if not planner:
            return True
        model = (ctypes.c_char_p * 1)(SHIPPED.name.encode())
        return (lib.fmi2SetString(ctypes.c_void_p(handle), refs(c.vr("planner_model")), ctypes.c_size_t(1), model),
                lib.fmi2EnterInitializationMode(handle), lib.fmi2ExitInitializationMode(handle)) == (OK, OK, OK)
    finally:
        lib.fmi2FreeInstance(handle)


def test_fmi2_instantiation_takes_every_local_resource_uri_and_refuses_a_missing_name(runtime_fmus, slaves,
                                                                                     tmp_path, capfd):
    c = make(slaves, runtime_fmus["controller"])
    resources = Path(c.unzipdir).resolve() / "resources"
    python = "sources/backend_python.c" in zipfile.ZipFile(c.path).namelist()
    forms = [resources.as_uri(), resources.as_uri() + "//", "file://localhost" + str(resources),
             "file:" + str(resources), resources.as_uri().replace("/resources", "/%72esources"),
             resources.as_uri() + "%2F"]
    for uri in forms:  # the Python runtime reads the planner model from the folder the URI names
        assert _fmi2_instantiate(c, b"uri", uri.encode(), planner=True), uri
    for uri in ("file:" + str(resources.parent), resources.as_uri() + "%2"):  # another folder, a bad escape
        assert _fmi2_instantiate(c, b"uri", uri.encode(), planner=True) != python, uri
    for uri in (b"http://example.com/resources", None):  # not a local file: only the Python runtime needs one
        assert _fmi2_instantiate(c, b"uri", uri) != python
    if python:
        assert "the host gave no resources folder (a local file)" in capfd.readouterr().err
    for name in (b"", None):
        assert not _fmi2_instantiate(c, name, forms[0].encode())
        assert c.messages[-1] == (ERROR, "? cannot be instantiated: fmi2Instantiate: argument instanceName is NULL or "
                                         "empty" if name is None else " cannot be instantiated: fmi2Instantiate: "
                                         "argument instanceName is NULL or empty")
    spaced = unzip(c.path, tmp_path / "a folder with spaces")  # fmpy passes it as file:///.../a%20folder...
    s = FmuInstance(c.path, "spaced", unzipdir=spaced)
    try:
        assert s.start() == OK and s.step() == OK
    finally:
        s.free()
    callbacks = fmi2CallbackFunctions()  # no memory functions of the host's: the FMU takes calloc and free
    callbacks.logger = c.callbacks.logger
    assert _fmi2_instantiate(c, b"calloc", forms[0].encode(), callbacks=callbacks)
    silent = fmi2CallbackFunctions()  # no logger either: refusals are still statuses (and stderr)
    lib = c.fmu.dll
    handle = ctypes.c_void_p(lib.fmi2Instantiate(b"silent", 1, c.description.guid.encode(), forms[0].encode(),
                                                 ctypes.byref(silent), 0, 1))
    assert handle.value
    assert lib.fmi2DoStep(handle, ctypes.c_double(0.0), ctypes.c_double(H), 1) == ERROR
    assert lib.fmi2SetReal(handle, refs(10_000), ctypes.c_size_t(1), (ctypes.c_double * 1)(1.0)) == ERROR
    lib.fmi2FreeInstance(handle)
    assert not _fmi2_instantiate(c, b"silent", forms[0].encode(), guid="{wrong}", callbacks=silent)
    assert "silent cannot be instantiated: fmi2Instantiate: argument fmuGUID does not match" in capfd.readouterr().err
    lib.fmi2Instantiate.argtypes = None
    assert lib.fmi2Instantiate(b"none", 1, c.description.guid.encode(), forms[0].encode(), None, 0, 0) is None
    assert "[GrindingController] fmi2Instantiate: argument functions is NULL" in capfd.readouterr().err
    long = (resources.as_uri() + "/" + "x" * 5000).encode()  # beyond the FMU's 4 kB for a path: cut, never overrun
    assert _fmi2_instantiate(c, b"long", long, planner=True) != python


def test_fmi2_a_uri_of_the_root_folder_is_the_root_and_never_the_working_directory(fmus, slaves, tmp_path,
                                                                                   monkeypatch):
    """file:///, file:/ and file://localhost/ name the folder /: the slash that is left is the root, not a trailing
    one to strip (that would leave the path "", and the Python runtime would read its resources from the host's
    working directory). The working directory here holds the planner file; the root does not."""
    c = make(slaves, fmus["controller"])
    assert not (Path("/") / SHIPPED.name).exists()
    (tmp_path / SHIPPED.name).write_bytes((Path(c.unzipdir) / "resources" / SHIPPED.name).read_bytes())
    monkeypatch.chdir(tmp_path)
    assert _fmi2_instantiate(c, b"here", b"file:" + str(tmp_path).encode(), planner=True)  # the file is good
    for uri in (b"file:///", b"file:/", b"file://localhost/"):
        assert not _fmi2_instantiate(c, b"root", uri, planner=True), uri
        assert f"resource {SHIPPED.name!r}: No such file or directory" in c.messages[-1][1], uri
    # a folder of a one-letter name, with and without trailing slashes: only the slashes are stripped (its parent
    # holds no planner file)
    (tmp_path / "links").mkdir()
    (tmp_path / "links" / "r").symlink_to(Path(c.unzipdir) / "resources", target_is_directory=True)
    for tail in ("", "/", "//"):
        assert _fmi2_instantiate(c, b"r", f"file:{tmp_path}/links/r{tail}".encode(), planner=True), tail


def test_the_instance_memory_comes_from_the_host_and_goes_back_to_it_at_free(runtime_fmus):
    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    taken, given_back = [], []

    def allocate(n, size):
        taken.append(libc.calloc(n, size))
        return taken[-1]
    c = Slave(runtime_fmus["controller"], name="memory")
    try:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = c.callbacks.logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: (given_back.append(p), libc.free(p)))
        for _ in range(3):
            assert _fmi2_instantiate(c, b"memory", (Path(c.unzipdir) / "resources").as_uri().encode(),
                                     callbacks=callbacks)
        assert len(taken) == 3 and given_back == taken  # each instance's one allocation, released at free
    finally:
        c.free()


def test_fmi3_instantiation_refuses_event_mode_intermediate_variables_and_a_wrong_token(runtime_fmus3, slaves,
                                                                                        tmp_path):
    c = make(slaves, runtime_fmus3["controller"])
    messages, environment = [], ctypes.c_int(42)
    log = fmi3LogMessageCallback(lambda env, status, category, message: messages.append(
        (status, message.decode(), env, category)))
    f = c.fmu.dll["fmi3InstantiateCoSimulation"]
    f.restype = ctypes.c_void_p
    lib = c.fmu.dll
    for function in ("fmi3FreeInstance", "fmi3ExitInitializationMode"):
        getattr(lib, function).argtypes = [ctypes.c_void_p]
    token = c.description.guid.encode()
    path = (str(Path(c.unzipdir).resolve() / "resources") + "/").encode()
    python = "sources/backend_python.c" in zipfile.ZipFile(c.path).namelist()

    def instantiate(name=b"x", token=token, path=path, event_mode=False, required=0, planner=False):
        """Whether it instantiates (with ``planner``: and initializes with the planner model of its resources)."""
        handle = f(name, token, path, ctypes.c_bool(False), ctypes.c_bool(False), ctypes.c_bool(event_mode),
                   ctypes.c_bool(False), refs(0), ctypes.c_size_t(required), ctypes.byref(environment), log, None)
        if not handle:
            return False
        try:
            model = (ctypes.c_char_p * 1)(SHIPPED.name.encode())
            one = ctypes.c_size_t(1)
            return not planner or (
                lib.fmi3SetString(ctypes.c_void_p(handle), refs(c.vr("planner_model")), one, model, one),
                lib.fmi3EnterInitializationMode(ctypes.c_void_p(handle), ctypes.c_bool(False), ctypes.c_double(0.0),
                                                ctypes.c_double(0.0), ctypes.c_bool(False), ctypes.c_double(0.0)),
                lib.fmi3ExitInitializationMode(handle)) == (OK, OK, OK)
        finally:
            lib.fmi3FreeInstance(handle)
    for resources in (path, path + b"//", path[:-1]):  # the folder, with or without trailing separators
        assert instantiate(path=resources, planner=True), resources
    (tmp_path / "r").symlink_to(Path(c.unzipdir) / "resources", target_is_directory=True)
    for tail in (b"", b"/", b"//"):  # a folder of a one-letter name: only the separators are stripped
        assert instantiate(path=str(tmp_path / "r").encode() + tail, planner=True), tail
    assert instantiate(path=path + b"x" * 5000, planner=True) != python  # beyond 4 kB: cut, never overrun
    assert instantiate(path=path + b"../", planner=True) != python  # the FMU's folder: no planner there
    for kwargs, why in (({"event_mode": True}, "this FMU has no event mode (hasEventMode is false), so eventModeUsed "
                                               "must be false"),
                        ({"required": 1}, "this FMU provides no intermediate variables"),
                        ({"token": b"{not the token}"}, "argument instantiationToken does not match the "
                                                        f"instantiationToken of this FMU {token.decode()}"),
                        ({"name": b""}, "argument instanceName is NULL or empty")):
        assert not instantiate(**kwargs)
        assert messages[-1][1].endswith(f"fmi3InstantiateCoSimulation: {why}"), messages[-1]
        assert messages[-1][0] == ERROR and messages[-1][2:] == (ctypes.addressof(environment), b"logStatusError")
    assert instantiate(path=None) != python  # only the Python runtime reads its resources


# ------------------------------------------------------------------ FMU states: the pool
def test_the_pool_of_fmu_states_is_bounded_and_foreign_or_freed_states_are_refused(runtime_fmus, slaves):
    c, other = make(slaves, runtime_fmus["controller"], "c"), make(slaves, runtime_fmus["controller"], "other")
    for s in (c, other):
        assert s.start(pressure=1.0) == OK
    states = [c.get_state() for _ in range(16)]
    assert len({s.value for s in states}) == 16
    blob = c.serialize(states[0])
    assert c.call("getFMUstate") == ERROR
    assert last(c) == ("fmi2GetFMUstate: all 16 FMU states of this instance are in use; free some with "
                       "fmi2FreeFMUstate")
    assert c.call("deSerializeFMUstate", blob) == ERROR and "all 16 FMU states" in last(c)
    foreign = other.get_state()
    assert c.set_state(foreign) == ERROR
    assert last(c) == "fmi2SetFMUstate: argument FMUstate is not a state of this instance; the instance keeps its " \
                      "current state"
    assert c.free_state(foreign) == ERROR
    assert last(c) == "fmi2FreeFMUstate: argument FMUstate is not a state of this instance"
    assert raw(c, "fmi2SerializedFMUstateSize", foreign, ctypes.byref(ctypes.c_size_t())) == ERROR
    assert last(c) == "fmi2SerializedFMUstateSize: argument FMUstate is not a state of this instance"
    inside = ctypes.c_void_p(states[5].value + 8)  # inside the pool, but not where a state starts
    assert c.set_state(inside) == ERROR and "is not a state of this instance" in last(c)
    # one past the pool's end, where a 17th state would start (the bytes there are the next field's: a restore
    # copies the current values into it, force_ref = 40.1 among them, so they are not zero)
    addresses = sorted(s.value for s in states)
    c.set(force_ref=40.1)
    assert c.set_state(states[0]) == OK
    one_past = addresses[0] + 16 * (addresses[1] - addresses[0])
    assert c.set_state(ctypes.c_void_p(one_past)) == ERROR and "is not a state of this instance" in last(c)
    freed = ctypes.c_void_p(states[3].value)
    assert c.free_state(states[3]) == OK and states[3].value is None
    assert c.set_state(freed) == ERROR and "is not a state of this instance" in last(c)  # freed: no longer one
    assert c.free_state(states[3]) == OK  # freeing NULL is a no-op
    again = c.get_state()
    assert again.value == freed.value  # the freed slot is used again
    for s in states[:3] + states[4:] + [again]:
        assert c.free_state(s) == OK


def test_fmu_state_arguments_null_or_too_small_are_errors_naming_them(runtime_fmus, slaves):
    c = make(slaves, runtime_fmus["controller"])
    assert c.start(pressure=1.0, paper_configuration=True) == OK  # the voltage moves at the reference's step
    state = c.get_state()
    size = ctypes.c_size_t()
    assert raw(c, "fmi2SerializedFMUstateSize", state, ctypes.byref(size)) == OK
    assert size.value == len(c.serialize(state))
    assert raw(c, "fmi2SerializedFMUstateSize", state, None) == ERROR
    assert last(c) == "fmi2SerializedFMUstateSize: argument size is NULL"
    buffer = ctypes.create_string_buffer(size.value)
    assert raw(c, "fmi2SerializeFMUstate", state, buffer, ctypes.c_size_t(size.value - 1)) == ERROR
    assert last(c) == (f"fmi2SerializeFMUstate: argument size = {size.value - 1} is below the {size.value} bytes the "
                       "size function gives")
    assert raw(c, "fmi2SerializeFMUstate", state, None, size) == ERROR
    assert last(c) == "fmi2SerializeFMUstate: argument serializedState is NULL"
    assert raw(c, "fmi2SerializeFMUstate", state, buffer, size) == OK and buffer.raw == c.serialize(state)
    assert raw(c, "fmi2GetFMUstate", None) == ERROR and last(c) == "fmi2GetFMUstate: argument FMUstate is NULL"
    assert raw(c, "fmi2FreeFMUstate", None) == ERROR and last(c) == "fmi2FreeFMUstate: argument FMUstate is NULL"
    assert raw(c, "fmi2DeSerializeFMUstate", None, size, ctypes.byref(ctypes.c_void_p())) == ERROR
    assert last(c) == "fmi2DeSerializeFMUstate: argument serializedState is NULL"
    assert raw(c, "fmi2DeSerializeFMUstate", buffer, size, None) == ERROR
    assert last(c) == "fmi2DeSerializeFMUstate: argument FMUstate is NULL"
    # a state given back to fmi2GetFMUstate is overwritten in place
    c.set(force_ref=40.0)
    assert c.step() == OK
    later = ctypes.c_void_p(state.value)
    assert raw(c, "fmi2GetFMUstate", ctypes.byref(later)) == OK and later.value == state.value
    voltage = c.get("voltage")
    assert c.step(H) == OK and c.get("voltage") != voltage
    assert c.set_state(state) == OK and c.get("voltage") == voltage  # the overwritten one, not the first
    blob = c.serialize(state)
    assert c.step(2 * H) == OK
    again = ctypes.c_void_p(state.value)  # deserialized into a state it has: that one is replaced
    assert raw(c, "fmi2DeSerializeFMUstate", blob, ctypes.c_size_t(len(blob)), ctypes.byref(again)) == OK
    assert again.value == state.value and c.set_state(again) == OK and c.get("voltage") == voltage


# ------------------------------------------------------------------ FMU states: the serialized bytes
HEADER = 8 + 4 + 4 + 48 + 24  # magic, version, payload size, GUID, build digest (framework.c)


def fnv1a(data: bytes) -> int:
    """The 64-bit FNV-1a hash framework.c checksums a serialized state with."""
    h = 14695981039346656037
    for byte in data:
        h = ((h ^ byte) * 1099511628211) & MASK64
    return h


def sealed(body: bytes) -> bytes:
    """``body`` (a serialized state without its checksum) with the checksum framework.c would write."""
    return body + fnv1a(body).to_bytes(8, "little")


def patch(blob: bytes, offset: int, data: bytes) -> bytes:
    """``blob`` with ``data`` written at ``offset`` and its checksum recomputed."""
    body = blob[:-8]
    return sealed(body[:offset] + data + body[offset + len(data):])


@pytest.fixture
def layout(runtime_fmus, slaves):
    """A running controller, a serialized state of it, and where its Snapshot keeps its fields.

    The offsets come from states of the same build: the failure message of an instance whose initialization
    failed (Snapshot.failure, with the flags and the time before it), and a String value set to a marker.
    """
    failed = make(slaves, runtime_fmus["controller"], "failed")
    assert failed.start(planner_model="Z" * 200) == ERROR
    failed_blob = failed.serialize(failed.get_state())
    failure = failed_blob.index(b"initialization failed: ")
    string = failed_blob.index(b"Z" * 200)
    c = make(slaves, runtime_fmus["controller"])
    assert c.start(pressure=1.0, planner_model=SHIPPED.name) == OK
    for k in range(5):
        c.set(force_ref=40.0, pressure=1.0 + 0.01 * k)
        assert c.step(k * H) == OK
    blob = c.serialize(c.get_state())
    payload = int.from_bytes(blob[12:16], "little")
    values = (failure - HEADER - 20) // 2  # Snapshot: values, active, time, 3 flags, failure
    fields = {"payload": payload, "values": values, "time": HEADER + 2 * values,
              "flags": HEADER + 2 * values + 8, "failure": failure, "string": string,
              "active string": string + values, "fixed": HEADER + payload + 16}
    # the layout holds: the time, the flags of a started instance and the String value in both stores
    assert ctypes.c_double.from_buffer_copy(blob, fields["time"]).value == pytest.approx(5 * H)
    assert [int.from_bytes(blob[fields["flags"] + 4 * k:fields["flags"] + 4 * k + 4], "little") for k in range(3)] \
        == [1, 0, 0]
    assert blob[string:string + len(SHIPPED.name) + 1] == SHIPPED.name.encode() + b"\0"
    start = MODELS["controller"].start_values()["planner_model"]  # no parameter group takes planner_model over:
    assert blob[fields["active string"]:fields["active string"] + len(start) + 1] == start.encode() + b"\0"
    return c, blob, fields


def _corruptions(blob: bytes, f: dict, python: bool):
    """(what, crafted bytes, the reason the runtime must give), each with its checksum recomputed."""
    record = HEADER + f["payload"]
    extra = int.from_bytes(blob[record:record + 8], "little")
    body = blob[:-8]
    yield "magic", patch(blob, 0, b"GRINDFMV"), "it is not a serialized grindfmu state"
    yield "version", patch(blob, 8, (3).to_bytes(4, "little")), "it has another version or layout"
    yield "payload", patch(blob, 12, (f["payload"] + 8).to_bytes(4, "little")), "it has another version or layout"
    yield "GUID", patch(blob, 17, b"0" if blob[17:18] != b"0" else b"1"), "it was made by an FMU with another GUID"
    other = b"0" if blob[64:65] != b"0" else b"1"  # a digit of the build digest, changed whatever it is
    yield "build", patch(blob, 64, other), "it was made by another build of this FMU"
    yield "checksum", body + bytes([blob[-8] ^ 1]) + blob[-7:], "its checksum does not match (corrupt)"
    yield "shorter", sealed(body[:f["fixed"] - 9]), "it is shorter than a serialized state of this FMU"
    yield "one byte more", sealed(body + b"!"), "its size does not match the size it records (truncated?)"
    yield "one byte less", sealed(body[:-1]), ("its size does not match the size it records (truncated?)" if python
                                               else "it is shorter than a serialized state of this FMU")
    yield "recorded size", patch(blob, record, (extra + 1).to_bytes(8, "little")), \
        "its size does not match the size it records (truncated?)"
    for k, flag in enumerate(("started", "failed", "params_changed")):
        yield flag, patch(blob, f["flags"] + 4 * k, (2).to_bytes(4, "little")), "a flag is neither 0 nor 1"
    yield "failure", patch(blob, f["failure"], b"x" * 1024), "the failure message is not terminated"
    for key in ("string", "active string"):  # the last Boolean of each store is the int before its first String
        yield f"Boolean before the {key}", patch(blob, f[key] - 4, (2).to_bytes(4, "little")), \
            "a Boolean value is neither 0 nor 1"
    for key in ("string", "active string"):
        yield key, patch(blob, f[key], b"y" * 256), "a String value is not terminated"


def test_a_serialized_state_failing_any_check_is_refused_naming_the_check_and_the_state_is_kept(layout):
    c, blob, fields = layout
    python = len(blob) > fields["fixed"]  # the Python runtime's states carry the slave's bytes
    kept = c.serialize(c.get_state())
    for what, crafted, reason in _corruptions(blob, fields, python):
        assert c.deserialize(crafted) == ERROR, what
        assert last(c) == (f"fmi2DeSerializeFMUstate: the serialized state is refused: {reason}; the instance keeps "
                           "its current state"), what
    assert c.serialize(c.get_state()) == kept
    restored = c.deserialize(patch(blob, HEADER + 8, b"\0"))  # a byte of the values that checks nothing: accepted
    assert isinstance(restored, ctypes.c_void_p) and c.set_state(restored) == OK


def test_a_state_with_the_right_checksum_and_records_but_bytes_the_back_end_refuses_is_refused(layout):
    c, blob, fields = layout
    record, python = HEADER + fields["payload"], len(blob) > fields["fixed"]
    body = blob[:-8]
    grown = sealed(body[:record] + (len(body) - record - 8 + 1).to_bytes(8, "little") + body[record + 8:] + b"!")
    assert c.deserialize(grown) == ERROR
    if python:  # the slave's part of the state is checked by the slave
        assert "the model state in the serialized state is refused: not a serialized slave state (Extra data" \
               in c.errors()[-2]
        assert last(c) == "fmi2DeSerializeFMUstate: the serialized state is refused; the instance keeps its current " \
                          "state"
        empty = sealed(body[:record] + (0).to_bytes(8, "little"))  # the fixed part alone
        assert len(empty) == fields["fixed"] and c.deserialize(empty) == ERROR
        assert "not a serialized slave state" in c.errors()[-2]
        for other in ({"format": "grindfmu-slave-state-0", "model": None}, {"format": "grindfmu-slave-state-1"},
                      {"format": "grindfmu-slave-state-1", "model": [1]}, ["grindfmu-slave-state-1"]):
            data = json.dumps(other).encode()  # JSON, but not a state this runtime made
            crafted = sealed(body[:record] + len(data).to_bytes(8, "little") + data)
            assert c.deserialize(crafted) == ERROR
            assert c.errors()[-2] == "the model state in the serialized state is refused: not a serialized slave " \
                                     "state of this runtime", other
        data = json.dumps({"format": "grindfmu-slave-state-1", "model": None}).encode()  # a state before the start
        assert isinstance(c.deserialize(sealed(body[:record] + len(data).to_bytes(8, "little") + data)),
                          ctypes.c_void_p)
    else:  # a native state has no back-end bytes
        assert c.errors()[-2] == "a native FMU state carries no back-end bytes, this one has 1"
        assert len(blob) == fields["fixed"]


# ------------------------------------------------------------------ the controller's clamps and refusals
#: the paper's configuration on the static line: the plan follows its inputs sample by sample (no reference shaper,
#: no trim), so a clamp shows in the first samples
PLAIN = {"paper_configuration": True, "planner_model": ""}


def running(slaves, path, name="c", **start):
    c = make(slaves, path, name)
    assert c.start(**{"pressure": 1.0, **start}) == OK
    return c


def run(c, steps, first=0, **inputs):
    for k in range(first, first + steps):
        c.set(**inputs)
        assert c.step(k * H) == OK, c.errors()[-1:]
    return c


def test_the_controller_clamps_pressure_below_its_range_and_warns_once_per_episode(runtime_fmus, slaves):
    c = running(slaves, runtime_fmus["controller"])
    same = running(slaves, runtime_fmus["controller"], "same")
    run(c, 3, force_ref=40.0, pressure=-1.0)
    run(same, 3, force_ref=40.0, pressure=0.0)
    assert c.get("voltage") == same.get("voltage")  # -1 bar is read as p_min = 0 bar
    warnings = [m for st, m in c.messages if st == WARNING]
    assert warnings == ["t = 0.0: input pressure = -1.0 bar is outside the valve range [0.0, 6.5] bar; clamped"]
    run(c, 1, 3, pressure=6.5)  # in range, at the bound: no warning, the episode ends
    run(c, 2, 4, pressure=6.6)
    run(c, 1, 6, force_ref=0.0, pressure=0.0)  # both bounds themselves are in range
    run(c, 1, 7, force_ref=-1e-300, pressure=1.0)
    warnings = [m for st, m in c.messages if st == WARNING]
    assert warnings[1:] == ["t = 0.004: input pressure = 6.6 bar is outside the valve range [0.0, 6.5] bar; clamped",
                            "t = 0.007: input force_ref = -1e-300 N is negative (a contact force cannot pull); using "
                            "0 N"]
    assert c.call("reset") == OK and c.start(pressure=1.0) == OK  # a reset starts a new episode
    run(c, 1, force_ref=-1e-300, pressure=1.0)
    assert [m for st, m in c.messages if st == WARNING][-1].startswith("t = 0.0: input force_ref = -1e-300 N")


def test_the_controller_refuses_a_step_of_more_than_1e15_periods_and_one_off_the_period_grid(runtime_fmus, slaves):
    c = running(slaves, runtime_fmus["controller"])
    assert c.step(0.0, 1e13) == ERROR
    assert "communication step 10000000000000.0 s is more than 1e15 controller periods; voltage held at" in last(c)
    assert c.step(0.0, H * (1 + 0.9e-6)) == OK  # within the relative tolerance 1e-6 of the step
    assert c.step(H, H * (1 + 1.1e-6)) == ERROR
    assert "is not a positive multiple of the controller period T = 0.001 s" in last(c)
    assert c.step(H, 0.4 * H) == ERROR and "is not a positive multiple" in last(c)  # rounds to 0 periods


@pytest.mark.parametrize("angle", [4.0, -3.5, 123456.789, 1e15 + 0.5, 1e16, -1.2345678901234567e16, 1.5e300,
                                   math.nextafter(3.2, 4.0), 7e22, 1e-5 + 4.0, 1.7976931348623157e308])
def test_the_messages_give_each_value_as_its_shortest_repr(runtime_fmus, slaves, angle):
    c = running(slaves, runtime_fmus["controller"])
    c.set(angle=angle)
    assert c.step() == ERROR
    assert f"input angle = {angle!r} rad is outside [-pi, pi]" in last(c)
    assert last(c).endswith(f"voltage held at {c.get('voltage')!r} V")


def test_a_non_finite_input_at_initialization_is_refused_naming_it(runtime_fmus, slaves):
    for model in MODELS:
        for name in MODELS[model].spec.names("input"):
            s = make(slaves, runtime_fmus[model], f"{model}-{name}")
            s.set(**{name: math.nan})
            assert s.start() == ERROR, (model, name)
            assert last(s) == f"initialization failed: input {name} = nan is not finite", (model, name)
            assert s.step() == ERROR
            s.set(**{name: 0.0})
            assert s.call("reset") == OK and s.start() == OK and s.step() == OK


def test_finite_inputs_that_drive_an_output_to_nan_fail_the_step_naming_it_and_the_voltage_goes_safe(runtime_fmus,
                                                                                                        slaves):
    # the lead overflows: the planned force is inf, and the dRNN-PI's weights of both signs make inf - inf of it
    c = running(slaves, runtime_fmus["controller"], paper_configuration=True, lead_time=1e308, lead_limit=1e308)
    run(c, 10, force_ref=40.0, pressure=1.0, force=30.0)
    state = c.get_state()
    status = OK
    for k in range(10, 20):
        c.set(force_ref=1.7e308, force=-1.7e308)
        status = c.step(k * H)
        if status != OK:
            break
    assert status == ERROR
    assert last(c) == f"doStep at t = {k * H!r} failed: output voltage = nan is not finite"
    assert c.get("voltage") == 0.0  # the valve vents
    c.set(force_ref=40.0, force=30.0)
    assert c.step((k + 1) * H) == ERROR and "refused: doStep at t = " in last(c)
    assert c.set_state(state) == OK and c.step(10 * H) == OK and math.isfinite(c.get("voltage"))


@pytest.mark.parametrize("tracker", TRACKERS)
def test_every_tracker_clamps_its_voltage_to_u_min_and_u_max(runtime_fmus, slaves, tracker):
    k = TRACKERS.index(tracker)
    up = running(slaves, runtime_fmus["controller"], "up", tracker=k, u_max=4.0)
    down = running(slaves, runtime_fmus["controller"], "down", tracker=k, u_min=5.0, pressure=6.5)
    run(up, 100, force_ref=120.0, pressure=0.0)  # 4 bar planned, none measured: full opening
    run(down, 100, force_ref=0.0, pressure=6.5)  # 0.7 bar planned, 6.5 bar measured: venting
    assert up.get("voltage") == 4.0 and down.get("voltage") == 5.0


def test_the_initial_voltage_is_the_holding_voltage_clamped_to_the_valve_range(runtime_fmus, slaves):
    assert running(slaves, runtime_fmus["controller"], "high", pressure=9.0).get("voltage") == 10.0
    assert running(slaves, runtime_fmus["controller"], "capped", pressure=3.0, u_max=4.0).get("voltage") == 4.0
    assert running(slaves, runtime_fmus["controller"], "low", pressure=-1.0).get("voltage") == 0.0
    assert running(slaves, runtime_fmus["controller"], "lifted", pressure=0.3, u_min=1.0).get("voltage") == 1.0
    assert running(slaves, runtime_fmus["controller"], "held", pressure=3.0).get("voltage") == pytest.approx(5.0)


def test_the_planned_pressure_is_clamped_to_p_min_and_p_max(runtime_fmus, slaves):
    high = run(running(slaves, runtime_fmus["controller"], "high", **PLAIN), 3, force_ref=1000.0, pressure=1.0)
    assert high.get("pressure_ref") == 6.5  # (1000 N + F0 - m g) / A = 30 bar
    capped = run(running(slaves, runtime_fmus["controller"], "capped", p_max=3.0, **PLAIN), 3, force_ref=1000.0,
                 pressure=1.0)
    assert capped.get("pressure_ref") == 3.0
    heavy = run(running(slaves, runtime_fmus["controller"], "heavy", m_l=10.0, **PLAIN), 3, force_ref=0.0,
                pressure=1.0)
    assert heavy.get("pressure_ref") == 0.0 and heavy.get("cylinder_force_ref") < -60.0  # below F0: negative
    floor = run(running(slaves, runtime_fmus["controller"], "floor", p_min=2.0, **PLAIN), 3, force_ref=0.0,
                pressure=2.0)
    assert floor.get("pressure_ref") == 2.0


def test_the_lead_and_the_trim_integral_are_clamped_to_their_limits(runtime_fmus, slaves):
    def cylinder_force(name, force_refs, force=0.0, **start):
        c = running(slaves, runtime_fmus["controller"], name, **start)
        for k, force_ref in enumerate(force_refs):
            run(c, 1, k, force_ref=force_ref, force=force)
        return c.get("cylinder_force_ref")
    for jump in ((0.0, 40.0), (40.0, 0.0)):  # 800 N of lead asked for, either way
        five, six = (cylinder_force(f"lead{limit}", jump, lead_limit=limit, **PLAIN) for limit in (5.0, 6.0))
        assert six - five == pytest.approx(math.copysign(1.0, jump[1] - jump[0]), abs=1e-12)
    # the trim on a reference the shaper passes within a sample (no bound to speak of), the lead and filters off
    no_lead = {"lead_time": 0.0, "force_filter_time": 0.0, "force_rate_limit": 1e12, "force_time_constant": 1e-6}
    for force, sign in ((0.0, 1.0), (80.0, -1.0)):  # a force error of 40 N either way
        plain = cylinder_force("plain", [40.0] * 5, force, force_trim_gain=0.0, **no_lead)
        trimmed = cylinder_force("trimmed", [40.0] * 5, force, force_trim_gain=1e6, trim_limit=3.0, **no_lead)
        assert trimmed - plain == pytest.approx(sign * 3.0, abs=1e-12)


# ------------------------------------------------------------------ the plant's clamps and refusals
def plant(slaves, path, name="p", **start):
    p = make(slaves, path, name)
    assert p.start(**start) == OK
    return p


def test_the_plant_saturates_the_voltage_to_u_min_and_u_max(runtime_fmus, slaves):
    outputs = PLANT.spec.names("output")
    for beyond, bound in ((12.0, 10.0), (-3.0, 0.0), (7.0, 6.0)):
        limits = {"u_max": 6.0} if bound == 6.0 else {}
        a, b = plant(slaves, runtime_fmus["plant"], "a", **limits), plant(slaves, runtime_fmus["plant"], "b", **limits)
        for k in range(20):
            for p, u in ((a, beyond), (b, bound)):
                p.set(voltage=u)
                assert p.step(k * H) == OK
        assert [a.get(n) for n in outputs] == [b.get(n) for n in outputs]
        assert (a.get("pressure") > 1.0) == (bound > 0.0)  # it moved: the saturated voltage drove it


def test_the_plant_pressure_stays_within_p_min_and_p_supply(runtime_fmus, slaves):
    full = plant(slaves, runtime_fmus["plant"], "full")
    empty = plant(slaves, runtime_fmus["plant"], "empty")
    for k in range(30):  # d_m of +-3000 bar/s^2 asks the valve for 7.9 bar and for -1.9 bar
        full.set(voltage=10.0, valve_disturbance=-3000.0)
        empty.set(voltage=0.0, valve_disturbance=3000.0)
        assert full.step(k * 0.01, 0.01) == OK and empty.step(k * 0.01, 0.01) == OK
    assert full.get("pressure") == 6.5 and empty.get("pressure") == 0.0


def test_the_equilibrium_start_pressure_is_clamped_to_the_valve_range(runtime_fmus, slaves):
    assert plant(slaves, runtime_fmus["plant"], "heavy", m_l=100.0).get("pressure") == 0.0
    assert plant(slaves, runtime_fmus["plant"], "floor", m_l=100.0, p_min=0.5).get("pressure") == 0.5
    assert plant(slaves, runtime_fmus["plant"], "preloaded", f_0=1000.0).get("pressure") == 6.5
    p = make(slaves, runtime_fmus["plant"], "upside down")
    p.set(angle=math.pi)  # the load hangs from the rod: (F0 + m g) / A
    assert p.start() == OK and p.get("pressure") == pytest.approx((60.0 + 3.5 * 9.81) / 35.0, rel=1e-12)


def test_the_end_stops_hold_the_load_end_between_x_min_and_x_max(runtime_fmus, slaves):
    out = plant(slaves, runtime_fmus["plant"], "out", surface_offset=0.05, equilibrium_start=False)
    back = plant(slaves, runtime_fmus["plant"], "back")
    for k in range(40):
        out.set(voltage=10.0, surface_offset=0.05)  # the work is beyond the stroke: the rod meets x_max first
        back.set(voltage=0.0, angle=math.pi)  # the weight pulls the load off the work, back onto x_min
        assert out.step(k * 0.01, 0.01) == OK and back.step(k * 0.01, 0.01) == OK
    assert 0.02 < out.get("position") < 0.0205 and out.get("force") == 0.0
    assert -0.0101 < back.get("position") < -0.01


def test_the_plant_refuses_a_step_needing_more_than_1e9_substeps_and_keeps_its_outputs(runtime_fmus, slaves):
    p = plant(slaves, runtime_fmus["plant"])
    p.set(voltage=3.0)
    assert p.step() == OK
    before = [p.get(n) for n in PLANT.spec.names("output")]
    assert p.step(H, 1e6) == ERROR  # 4e9 substeps of internal_step
    assert last(p).startswith("doStep at t = 0.001 refused: ")
    assert last(p).endswith("1000000.0 s step needs more than 1e9 RK4 substeps; the outputs hold their last values") \
        or last(p).endswith("communication step 1000000.0 s needs more than 1e9 RK4 substeps; the outputs hold their "
                            "last values")
    assert [p.get(n) for n in PLANT.spec.names("output")] == before
    assert p.step(H) == OK


@pytest.mark.parametrize("model, values, match", [
    ("plant", {"sensor_noise": 5}, "parameter sensor_noise = 5 is not 0 (off) or 1 (gaussian)"),
    ("plant", {"p_min": 6.5}, "parameter p_min = 6.5 must be below p_supply = 6.5"),
    ("plant", {"x_min": 0.02}, "parameter x_min = 0.02 must be below x_max = 0.02"),
    ("plant", {"u_min": 10.0}, "parameter u_min = 10.0 must be below u_max = 10.0"),
    ("plant", {"fs_ratio": 0.99}, "parameter fs_ratio = 0.99 is below its minimum 1.0"),
    ("controller", {"p_min": 6.5}, "parameter p_min = 6.5 must be below p_max = 6.5"),
    ("controller", {"u_max": 10.5}, "parameter u_max = 10.5 is above its maximum 10.0"),
    ("controller", {"tracker": 3, "classic_ki": 0.0}, "parameter classic_ki = 0.0 must be positive for the classic "
                                                      "PSMC (its proxy holds the voltage)"),
    ("controller", {"tracker": -1}, "parameter tracker = -1 is not one of 0 (psmc)"),
    ("controller", {"kp": 0.0, "ki": 0.0, "kd": 0.0, "tau_lead": 0.0},
     "parameters kp, ki, kd and tau_lead are all 0: the PSMC's proxy is tied to nothing"),
])
def test_a_parameter_relation_or_bound_crossed_fails_initialization_naming_it(runtime_fmus, slaves, model, values,
                                                                              match):
    s = make(slaves, runtime_fmus[model])
    assert s.start(**values) == ERROR
    assert last(s).startswith("initialization failed: ") and match in last(s), last(s)


@pytest.mark.parametrize("model, values", [
    ("plant", {"fs_ratio": 1.0, "p_min": 6.4, "x_min": 0.0199, "u_min": 9.99, "sensor_noise": 1, "noise_seed": 0}),
    ("controller", {"kp": 0.0, "T": 1e-6, "u_min": 10.0 - 1e-9, "u_max": 10.0, "p_min": 6.49, "tracker": 3,
                    "classic_ki": 1e-9}),
])
def test_parameters_at_their_bounds_are_accepted(runtime_fmus, slaves, model, values):
    assert make(slaves, runtime_fmus[model]).start(**values) == OK
