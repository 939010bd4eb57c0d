/* fmi2_functions.c: the FMI 2.0 front end of the framework (co-simulation).
 *
 * Each function of the standard checks its instance, converts its arguments and
 * calls the core (framework.c). The messages name the FMI 2.0 function.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "framework.h"

/* the FMI 2.0 logger's message is a printf format: pass the text with every '%' doubled */
static void escape(const char *text, char *out, size_t size) {
    size_t j = 0;
    for (; *text && j + 2 < size; text++) {
        if (*text == '%') out[j++] = '%';
        out[j++] = *text;
    }
    out[j] = '\0';
}

static void sink(ModelInstance *comp, fmi2Status status, const char *category, const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)comp->host_logger;
    escape(message, comp->escaped, sizeof comp->escaped);
    logger(comp->environment, comp->instance_name, status, category, comp->escaped);
}

/* file:///a%20b/c, file://localhost/a, file:/a -> /a b/c; 0 if it is not a local file URI */
static int uri_to_path(const char *uri, char *out, size_t size) {
    const char *p;
    size_t j = 0;
    if (uri == NULL) return 0;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    else return 0;
    for (; *p && j + 1 < size; p++) {
        unsigned hex;
        if (*p == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &hex) == 1) { out[j++] = (char)hex; p += 2; }
        else out[j++] = *p;
    }
    while (j > 1 && out[j - 1] == '/') j--;
    out[j] = '\0';
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const char *problem = NULL;
    char resources[4096];
    (void)visible;
    if (functions == NULL) {
        fprintf(stderr, "[%s] fmi2Instantiate: argument functions is NULL\n", MODEL_NAME);
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') problem = "argument instanceName is NULL or empty";
    else if (fmuType != fmi2CoSimulation) problem = "this FMU supports co-simulation only (fmuType is not fmi2CoSimulation)";
    else if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) problem = "argument fmuGUID does not match the GUID of this FMU " MODEL_GUID;
    if (problem != NULL) {
        char text[512], escaped[1024];
        snprintf(text, sizeof text, "%s cannot be instantiated: fmi2Instantiate: %s",
                 instanceName ? instanceName : "?", problem);
        escape(text, escaped, sizeof escaped);
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", escaped);
        fprintf(stderr, "[%s] %s\n", MODEL_NAME, text);
        return NULL;
    }
    return fw_instantiate(instanceName, 2, sink, (void (*)(void))functions->logger, functions->componentEnvironment,
                          functions->allocateMemory, functions->freeMemory, loggingOn,
                          uri_to_path(fmuResourceLocation, resources, sizeof resources) ? resources : NULL);
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (comp == NULL || comp->magic != INSTANCE_MAGIC) return;
    fw_free_instance(comp);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_COMPONENT(c);
    return fw_set_debug_logging(comp, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_COMPONENT(c);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!fw_allowed(comp, "fmi2SetupExperiment", FW_INSTANTIATED)) return fmi2Error;
    if (!(startTime - startTime == 0.0)) {
        fw_log(comp, fmi2Error, "fmi2SetupExperiment: startTime is not finite");
        return fmi2Error;
    }
    comp->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_COMPONENT(c);
    return fw_enter_initialization(comp, "fmi2EnterInitializationMode", comp->d.time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_COMPONENT(c);
    return fw_exit_initialization(comp, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_COMPONENT(c);
    return fw_terminate(comp, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_COMPONENT(c);
    return fw_reset(comp);
}

/* ======================================================================= get and set */

/* the checks every getter and setter starts with; on failure, return the status */
#define BEGIN_ACCESS(function, states, vr, nvr, value) \
    CHECK_COMPONENT(c); \
    if (!fw_allowed(comp, function, states)) return fmi2Error; \
    if (nvr == 0) return fmi2OK; \
    if (!fw_not_null(comp, function, vr, "vr") || !fw_not_null(comp, function, value, "value")) return fmi2Error

/* STORE(name, T, store, stored) defines name(comp, function, v, x), a `set` of SETTER for numbers: stored (an
 * expression of x) into v's slot of the store comp->d.values.<store>, then fw_value_set; fmi2OK */
#define STORE(name, T, store, stored) \
    static fmi2Status name(ModelInstance *comp, const char *function, const VariableInfo *v, T x) { \
        (void)function; \
        comp->d.values.store[v->index] = stored; \
        fw_value_set(comp, v); \
        return fmi2OK; \
    }
STORE(set_real, fmi2Real, r, x)
STORE(set_integer, fmi2Integer, i, x)
STORE(set_boolean, fmi2Boolean, b, x ? fmi2True : fmi2False)

/* GETTER(Name, T, types, fallback, store) defines fmi2Get<Name>: value[k] is the slot comp->d.values.<store> of
 * the variable behind vr[k] if its type is in types (a TYPE_BIT mask); else fallback, logged, and the status is
 * fmi2Error */
#define GETTER(Name, T, types, fallback, store) \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) { \
        size_t k; \
        fmi2Status status = fmi2OK; \
        BEGIN_ACCESS("fmi2Get" #Name, GET_STATES, vr, nvr, value); \
        for (k = 0; k < nvr; k++) { \
            const VariableInfo *v = fw_variable(comp, "fmi2Get" #Name, vr[k], types, #Name); \
            if (v == NULL) { value[k] = fallback; status = fmi2Error; continue; } \
            value[k] = comp->d.values.store[v->index]; \
        } \
        return status; \
    }

/* SETTER(Name, T, types, set) defines fmi2Set<Name>: set(comp, function, v, value[k]) puts the value into the
 * variable v behind vr[k] (fmi2OK, or fmi2Error logged) if its type is in types and it may be set now; every
 * refusal is logged and makes the status fmi2Error */
#define SETTER(Name, T, types, set) \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) { \
        size_t k; \
        fmi2Status status = fmi2OK; \
        BEGIN_ACCESS("fmi2Set" #Name, SET_STATES, vr, nvr, value); \
        for (k = 0; k < nvr; k++) { \
            const VariableInfo *v = fw_variable(comp, "fmi2Set" #Name, vr[k], types, #Name); \
            if (v == NULL || !fw_settable(comp, "fmi2Set" #Name, v, vr[k]) \
                || set(comp, "fmi2Set" #Name, v, value[k]) != fmi2OK) \
                status = fmi2Error; \
        } \
        return status; \
    }

#define INTEGERS (TYPE_BIT(TYPE_INTEGER) | TYPE_BIT(TYPE_ENUMERATION))  /* an FMI 2.0 Integer or Enumeration */
GETTER(Real, fmi2Real, TYPE_BIT(TYPE_REAL), NAN, r)
GETTER(Integer, fmi2Integer, INTEGERS, 0, i)
GETTER(Boolean, fmi2Boolean, TYPE_BIT(TYPE_BOOLEAN), fmi2False, b)
GETTER(String, fmi2String, TYPE_BIT(TYPE_STRING), "", s)
SETTER(Real, fmi2Real, TYPE_BIT(TYPE_REAL), set_real)
SETTER(Integer, fmi2Integer, INTEGERS, set_integer)
SETTER(Boolean, fmi2Boolean, TYPE_BIT(TYPE_BOOLEAN), set_boolean)
SETTER(String, fmi2String, TYPE_BIT(TYPE_STRING), fw_set_string)

/* ======================================================================= FMU states */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_COMPONENT(c);
    return fw_get_state(comp, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_COMPONENT(c);
    return fw_set_state(comp, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_COMPONENT(c);
    return fw_free_state(comp, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_COMPONENT(c);
    return fw_serialized_size(comp, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    CHECK_COMPONENT(c);
    return fw_serialize(comp, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK_COMPONENT(c);
    return fw_deserialize(comp, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_COMPONENT(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fw_not_provided(comp, "fmi2GetDirectionalDerivative", "not provided (providesDirectionalDerivative is false)");
}

/* ======================================================================= co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_COMPONENT(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fw_not_provided(comp, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK_COMPONENT(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fw_not_provided(comp, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK_COMPONENT(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    return fw_do_step(comp, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_COMPONENT(c);
    return fw_not_provided(comp, "fmi2CancelStep",
                           "fmi2DoStep never returns fmi2Pending, so there is no step to cancel");
}

/* the end of every status getter: fmi2Error if value is NULL, else fmi2Discard with why in the log */
static fmi2Status no_status(ModelInstance *comp, const char *function, const void *value, const char *why) {
    if (!fw_not_null(comp, function, value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "%s: %s", function, why);
    return fmi2Discard;
}

/* NO_STATUS(Kind, T, why) defines fmi2Get<Kind>Status, which has no status of any kind: no_status */
#define NO_STATUS(Kind, T, why) \
    fmi2Status fmi2Get##Kind##Status(fmi2Component c, const fmi2StatusKind s, T *value) { \
        CHECK_COMPONENT(c); \
        (void)s; \
        return no_status(comp, "fmi2Get" #Kind "Status", value, why); \
    }

/* ONE_STATUS(Kind, T, kind, known) defines fmi2Get<Kind>Status, which has the status kind only: *value = known
 * and fmi2OK for it, no_status for the others */
#define ONE_STATUS(Kind, T, kind, known) \
    fmi2Status fmi2Get##Kind##Status(fmi2Component c, const fmi2StatusKind s, T *value) { \
        CHECK_COMPONENT(c); \
        if (value != NULL && s == kind) { *value = known; return fmi2OK; } \
        return no_status(comp, "fmi2Get" #Kind "Status", value, "only " #kind " is available"); \
    }

NO_STATUS(, fmi2Status, "no status of this kind (fmi2DoStep is synchronous)")
ONE_STATUS(Real, fmi2Real, fmi2LastSuccessfulTime, comp->d.time)
NO_STATUS(Integer, fmi2Integer, "no Integer status is available")
ONE_STATUS(Boolean, fmi2Boolean, fmi2Terminated, fmi2False)
NO_STATUS(String, fmi2String, "no String status is available")
