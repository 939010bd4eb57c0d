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

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2GetReal", GET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2GetReal", vr[k], TYPE_BIT(TYPE_REAL), "Real");
        if (v == NULL) { value[k] = NAN; status = fmi2Error; continue; }
        value[k] = comp->d.values.r[v->index];
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2GetInteger", GET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2GetInteger", vr[k],
                                            TYPE_BIT(TYPE_INTEGER) | TYPE_BIT(TYPE_ENUMERATION), "Integer");
        if (v == NULL) { value[k] = 0; status = fmi2Error; continue; }
        value[k] = comp->d.values.i[v->index];
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2GetBoolean", GET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2GetBoolean", vr[k], TYPE_BIT(TYPE_BOOLEAN), "Boolean");
        if (v == NULL) { value[k] = fmi2False; status = fmi2Error; continue; }
        value[k] = comp->d.values.b[v->index];
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2GetString", GET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2GetString", vr[k], TYPE_BIT(TYPE_STRING), "String");
        if (v == NULL) { value[k] = ""; status = fmi2Error; continue; }
        value[k] = comp->d.values.s[v->index];
    }
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2SetReal", SET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2SetReal", vr[k], TYPE_BIT(TYPE_REAL), "Real");
        if (v == NULL || !fw_settable(comp, "fmi2SetReal", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.r[v->index] = value[k];
        fw_value_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2SetInteger", SET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2SetInteger", vr[k],
                                            TYPE_BIT(TYPE_INTEGER) | TYPE_BIT(TYPE_ENUMERATION), "Integer");
        if (v == NULL || !fw_settable(comp, "fmi2SetInteger", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.i[v->index] = value[k];
        fw_value_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2SetBoolean", SET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2SetBoolean", vr[k], TYPE_BIT(TYPE_BOOLEAN), "Boolean");
        if (v == NULL || !fw_settable(comp, "fmi2SetBoolean", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.b[v->index] = value[k] ? fmi2True : fmi2False;
        fw_value_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    BEGIN_ACCESS("fmi2SetString", SET_STATES, vr, nvr, value);
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = fw_variable(comp, "fmi2SetString", vr[k], TYPE_BIT(TYPE_STRING), "String");
        if (v == NULL || !fw_settable(comp, "fmi2SetString", v, vr[k])
            || fw_set_string(comp, "fmi2SetString", v, value[k]) != fmi2OK)
            status = fmi2Error;
    }
    return status;
}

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

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!fw_not_null(comp, "fmi2GetStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetStatus: no status of this kind (fmi2DoStep is synchronous)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_COMPONENT(c);
    if (!fw_not_null(comp, "fmi2GetRealStatus", value, "value")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = comp->d.time; return fmi2OK; }
    fw_log(comp, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!fw_not_null(comp, "fmi2GetIntegerStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetIntegerStatus: no Integer status is available");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_COMPONENT(c);
    if (!fw_not_null(comp, "fmi2GetBooleanStatus", value, "value")) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    fw_log(comp, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!fw_not_null(comp, "fmi2GetStringStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetStringStatus: no String status is available");
    return fmi2Discard;
}
