/* fmi2_functions.c: the FMI 2.0 front end of the framework (co-simulation).
 *
 * Each function of the standard finds its instance (fw_instance), converts its arguments
 * and calls the core (framework.c), which checks the call; the messages name the FMI 2.0
 * function. What is FMI 2.0's own: the logger's printf-style message, the resources
 * folder as a file URI, fmuType, and the status getters.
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

/* FwStatus numbers its statuses as fmi2Status does */
static fmi2Status status2(FwStatus status) { return (fmi2Status)status; }

static void sink(const FwHost *host, const char *instance_name, FwStatus status, const char *category,
                 const char *message) {
    char escaped[2 * MESSAGE_LENGTH];
    fmi2CallbackLogger logger = (fmi2CallbackLogger)host->logger;
    escape(message, escaped, sizeof escaped);
    logger(host->environment, instance_name, status2(status), category, escaped);
}

static const FwFrontEnd FMI2 = {
    2, sink, "fmuGUID", "GUID", "vr", "value", {"Real", "Integer", "Enumeration", "Boolean", "String"},
};

/* file:///a%20b/c, file://localhost/a, file:/a -> /a b/c; 0 if it is not a local file URI.
 * On Windows a drive's URI, file:///C:/a, is the path C:/a. */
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
#ifdef _WIN32
    if (j >= 3 && out[0] == '/' && out[2] == ':' && ((out[1] | 0x20) >= 'a' && (out[1] | 0x20) <= 'z'))
        memmove(out, out + 1, j);
#endif
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char resources[4096];
    FwInstantiation request;
    (void)visible;
    if (functions == NULL) {
        fprintf(stderr, "[%s] fmi2Instantiate: argument functions is NULL\n", MODEL_NAME);
        return NULL;
    }
    request.front = &FMI2;
    request.host.logger = (void (*)(void))functions->logger;
    request.host.environment = functions->componentEnvironment;
    request.function = "fmi2Instantiate";
    request.instance_name = instanceName;
    request.token = fmuGUID;
    request.kind_problem = fmuType != fmi2CoSimulation
                           ? "this FMU supports co-simulation only (fmuType is not fmi2CoSimulation)" : NULL;
    request.option_problem = NULL;
    request.allocate = functions->allocateMemory;
    request.release = functions->freeMemory;
    request.logging_on = loggingOn;
    request.resources = uri_to_path(fmuResourceLocation, resources, sizeof resources) ? resources : NULL;
    return fw_instantiate(&request);
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = fw_instance(c);
    if (comp != NULL) fw_free_instance(comp);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_set_debug_logging(comp, "fmi2SetDebugLogging", loggingOn, nCategories, categories));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *comp = fw_instance(c);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (comp == NULL) return fmi2Error;
    return status2(fw_setup_experiment(comp, "fmi2SetupExperiment", startTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_enter_initialization(comp, "fmi2EnterInitializationMode", comp->d.time));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_exit_initialization(comp, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_terminate(comp, "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_reset(comp, "fmi2Reset"));
}

/* ======================================================================= get and set */

#define INTEGERS (TYPE_BIT(TYPE_INTEGER) | TYPE_BIT(TYPE_ENUMERATION))  /* an FMI 2.0 Integer or Enumeration */

/* ACCESSOR(Verb, Name, fn, values_parameter, element) defines fmi2<Verb><Name>: fw_begin_access (row fn of the
 * table of allowed states), then for each k the call `element` of the core on vr[k] and value[k]; fmi2Error if
 * any of them failed */
#define ACCESSOR(Verb, Name, fn, values_parameter, element) \
    fmi2Status fmi2##Verb##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, values_parameter) { \
        const char *function = "fmi2" #Verb #Name; \
        FwStatus status = FW_OK; \
        size_t k; \
        ModelInstance *comp = fw_instance(c); \
        if (comp == NULL) return fmi2Error; \
        if (!fw_begin_access(comp, fn, function, vr, nvr, value, nvr)) return fmi2Error; \
        for (k = 0; k < nvr; k++) \
            if (element != FW_OK) status = FW_ERROR; \
        return status2(status); \
    }

ACCESSOR(Get, Real, FW_GET, fmi2Real value[], fw_get_real(comp, function, vr[k], &value[k]))
ACCESSOR(Get, Integer, FW_GET, fmi2Integer value[], fw_get_integer(comp, function, vr[k], INTEGERS, "Integer",
                                                                   &value[k]))
ACCESSOR(Get, Boolean, FW_GET, fmi2Boolean value[], fw_get_boolean(comp, function, vr[k], &value[k]))
ACCESSOR(Get, String, FW_GET, fmi2String value[], fw_get_string(comp, function, vr[k], &value[k]))
ACCESSOR(Set, Real, FW_SET, const fmi2Real value[], fw_set_real(comp, function, vr[k], value[k]))
ACCESSOR(Set, Integer, FW_SET, const fmi2Integer value[], fw_set_integer(comp, function, vr[k], INTEGERS, "Integer",
                                                                         value[k]))
ACCESSOR(Set, Boolean, FW_SET, const fmi2Boolean value[], fw_set_boolean(comp, function, vr[k], value[k]))
ACCESSOR(Set, String, FW_SET, const fmi2String value[], fw_set_string(comp, function, vr[k], value[k]))

/* ======================================================================= FMU states */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_get_state(comp, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_set_state(comp, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_free_state(comp, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_serialized_size(comp, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_serialize(comp, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_deserialize(comp, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                  FMUstate));
}

/* a function this FMU does not provide: fmi2Error, with why in the log */
static fmi2Status not_provided(fmi2Component c, const char *function, const char *why) {
    ModelInstance *comp = fw_instance(c);
    if (comp == NULL) return fmi2Error;
    return status2(fw_not_provided(comp, function, why));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return not_provided(c, "fmi2GetDirectionalDerivative", "not provided (providesDirectionalDerivative is false)");
}

/* ======================================================================= co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(c, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(c, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *comp = fw_instance(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (comp == NULL) return fmi2Error;
    return status2(fw_do_step(comp, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return not_provided(c, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending, so there is no step to cancel");
}

/* The status getters. fmi2DoStep is synchronous, so only two statuses exist: fmi2LastSuccessfulTime
 * (the FMU's time) and fmi2Terminated (never). Any other: fmi2Error if value is NULL, else fmi2Discard,
 * with why in the log. */
static fmi2Status no_status(ModelInstance *comp, const char *function, const void *value, const char *why) {
    if (!fw_not_null(comp, function, value, "value")) return fmi2Error;
    fw_log(comp, FW_DISCARD, "%s: %s", function, why);
    return fmi2Discard;
}

/* STATUS(Kind, T, kind, known, why) defines fmi2Get<Kind>Status: *value = known and fmi2OK for the status kind
 * `kind` (none: -1, which no kind the host passes matches), no_status with why for the others */
#define STATUS(Kind, T, kind, known, why) \
    fmi2Status fmi2Get##Kind##Status(fmi2Component c, const fmi2StatusKind s, T *value) { \
        const char *function = "fmi2Get" #Kind "Status"; \
        ModelInstance *comp = fw_instance(c); \
        if (comp == NULL) return fmi2Error; \
        if (!fw_allowed(comp, FW_GET_STATUS, function)) return fmi2Error; \
        if (value != NULL && (kind) >= 0 && (int)s == (kind)) { \
            *value = known; \
            return fmi2OK; \
        } \
        return no_status(comp, function, value, why); \
    }

STATUS(, fmi2Status, -1, fmi2OK, "no status of this kind (fmi2DoStep is synchronous)")
STATUS(Real, fmi2Real, fmi2LastSuccessfulTime, comp->d.time, "only fmi2LastSuccessfulTime is available")
STATUS(Integer, fmi2Integer, -1, 0, "no Integer status is available")
STATUS(Boolean, fmi2Boolean, fmi2Terminated, fmi2False, "only fmi2Terminated is available")
STATUS(String, fmi2String, -1, "", "no String status is available")
