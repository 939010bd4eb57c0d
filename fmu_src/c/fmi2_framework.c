/* fmi2_framework.c: FMI 2.0 co-simulation functions, state machine, argument checks and logging.
 *
 * The rules for values (RELIABILITY.md): inputs may be set at any time;
 * parameters before the end of initialization, tunable ones also later (taken
 * over at the next step); outputs never. A refused call is logged with a message
 * naming the variable and returns fmi2Error. A refused call changes nothing, and
 * the instance stays usable: the next good call continues. The back end (see
 * fmi2_framework.h) only computes: it never sees an FMI call it should refuse.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_framework.h"
#include "variables.h"

#define INSTANCE_MAGIC 0x47524e44u  /* "GRND" */
#define SERIAL_MAGIC "GRINDFMU"
#define SERIAL_VERSION 2u
#define GUID_FIELD 48
#define DIGEST_FIELD 24
#define HEADER_SIZE (8 + 4 + 4 + GUID_FIELD + DIGEST_FIELD)
/* a serialized state: header, Snapshot, the back end's byte count (8) and bytes, checksum (8) */
#define SERIAL_FIXED (HEADER_SIZE + sizeof(Snapshot) + 8 + 8)

/* log categories, in the order of modeldescription.writer.LOG_CATEGORIES */
static const char *const CATEGORIES[] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};
#define N_CATEGORIES 5
#define ALL_CATEGORIES ((1u << N_CATEGORIES) - 1u)
#define CATEGORY_ALL 4

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Enumeration", "Boolean", "String"};
static const char *const CAUSALITY_NAMES[] = {"parameter", "input", "output", "local"};
static const char *const VARIABILITY_NAMES[] = {"fixed", "tunable", "discrete", "continuous"};

/* ======================================================================= services */

static int category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return 0;
    case fmi2Discard: return 1;
    case fmi2Error: return 2;
    case fmi2Fatal: return 3;
    default: return CATEGORY_ALL;
    }
}

/* the logger's message is a printf format: pass the text with every '%' doubled */
static void escape(const char *text, char *out, size_t size) {
    size_t j = 0;
    for (; *text && j + 2 < size; text++) {
        if (*text == '%') out[j++] = '%';
        out[j++] = *text;
    }
    out[j] = '\0';
}

static void emit(ModelInstance *comp, fmi2Status status) {
    int category = category_of(status);
    if (comp->logger == NULL) return;
    if (status < fmi2Error) {
        if (!comp->logging_on) return;
        if (!(comp->categories & (1u << category)) && !(comp->categories & (1u << CATEGORY_ALL))) return;
    }
    escape(comp->message, comp->escaped, sizeof comp->escaped);
    comp->logger(comp->environment, comp->instance_name, status, CATEGORIES[category], comp->escaped);
}

FW_INTERNAL void fw_log(ModelInstance *comp, fmi2Status status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vsnprintf(comp->message, sizeof comp->message, format, args);
    va_end(args);
    emit(comp, status);
}

FW_INTERNAL void fw_report_error(ModelInstance *comp, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vsnprintf(comp->message, sizeof comp->message, format, args);
    va_end(args);
    emit(comp, fmi2Error);
    fprintf(stderr, "[%s] %s\n", MODEL_NAME, comp->message);
    fflush(stderr);
}

FW_INTERNAL const char *fw_repr(double x, char buffer[REPR_LENGTH]) {
    char tmp[REPR_LENGTH], digits[24];
    int precision, exponent, n = 0, i;
    const char *p;
    char *out = buffer;
    if (x != x) { strcpy(buffer, "nan"); return buffer; }
    if (x > 1.7976931348623157e308) { strcpy(buffer, "inf"); return buffer; }
    if (x < -1.7976931348623157e308) { strcpy(buffer, "-inf"); return buffer; }
    if (x == 0.0) { strcpy(buffer, signbit(x) ? "-0.0" : "0.0"); return buffer; }
    for (precision = 1; precision <= 17; precision++) {
        snprintf(tmp, sizeof tmp, "%.*e", precision - 1, x);
        if (strtod(tmp, NULL) == x) break;
    }
    for (p = tmp; *p && *p != 'e'; p++)
        if (*p >= '0' && *p <= '9') digits[n++] = *p;
    digits[n] = '\0';
    exponent = atoi(p + 1);
    if (x < 0.0) *out++ = '-';
    if (exponent >= -4 && exponent < 16) {          /* Python's repr: fixed notation */
        if (exponent < 0) {
            *out++ = '0'; *out++ = '.';
            for (i = 0; i < -exponent - 1; i++) *out++ = '0';
            for (i = 0; i < n; i++) *out++ = digits[i];
        } else {
            for (i = 0; i <= exponent; i++) *out++ = i < n ? digits[i] : '0';
            *out++ = '.';
            if (n > exponent + 1) for (i = exponent + 1; i < n; i++) *out++ = digits[i];
            else *out++ = '0';
        }
        *out = '\0';
    } else {                                        /* exponent notation, at least 2 exponent digits */
        *out++ = digits[0];
        if (n > 1) { *out++ = '.'; for (i = 1; i < n; i++) *out++ = digits[i]; }
        sprintf(out, "e%c%02d", exponent < 0 ? '-' : '+', exponent < 0 ? -exponent : exponent);
    }
    return buffer;
}

FW_INTERNAL void fw_append(char *out, size_t size, const char *format, ...) {
    size_t used = strlen(out);
    va_list args;
    if (used > 0 && used + 2 < size) { strcpy(out + used, "; "); used += 2; }
    if (used + 1 >= size) return;
    va_start(args, format);
    vsnprintf(out + used, size - used, format, args);
    va_end(args);
}

FW_INTERNAL int fw_check_bounds(const ModelInstance *comp, int group, char *out, size_t size) {
    const ParameterGroup *g = &PARAMETER_GROUPS[group];
    int k, count = 0;
    char value_text[REPR_LENGTH], bound_text[REPR_LENGTH];
    for (k = 0; k < g->count; k++) {
        const ParameterBound *b = &g->parameters[k];
        const VariableInfo *v = &VARIABLES[b->vr];
        double value;
        if (v->type == TYPE_REAL) {
            value = comp->d.values.r[v->index];
            fw_repr(value, value_text);
        } else if (v->type == TYPE_INTEGER || v->type == TYPE_ENUMERATION) {
            value = comp->d.values.i[v->index];
            sprintf(value_text, "%d", (int)comp->d.values.i[v->index]);
        } else {
            continue;   /* Booleans and Strings have no bounds (check_bounds skips them) */
        }
        if (value - value != 0.0) {
            fw_append(out, size, "parameter %s = %s is not finite", v->name, value_text);
            count++;
            continue;
        }
        if (b->has_min && value < b->min) {
            fw_append(out, size, "parameter %s = %s is below its minimum %s", v->name, value_text,
                      fw_repr(b->min, bound_text));
            count++;
        }
        if (b->has_max && value > b->max) {
            fw_append(out, size, "parameter %s = %s is above its maximum %s", v->name, value_text,
                      fw_repr(b->max, bound_text));
            count++;
        }
    }
    return count;
}

FW_INTERNAL void fw_apply_group(ModelInstance *comp, int group) {
    const ParameterGroup *g = &PARAMETER_GROUPS[group];
    int k;
    for (k = 0; k < g->count; k++) {
        const VariableInfo *v = &VARIABLES[g->parameters[k].vr];
        switch (v->type) {
        case TYPE_REAL: comp->d.active.r[v->index] = comp->d.values.r[v->index]; break;
        case TYPE_INTEGER:
        case TYPE_ENUMERATION: comp->d.active.i[v->index] = comp->d.values.i[v->index]; break;
        case TYPE_BOOLEAN: comp->d.active.b[v->index] = comp->d.values.b[v->index]; break;
        case TYPE_STRING: memcpy(comp->d.active.s[v->index], comp->d.values.s[v->index], MAX_STRING_LENGTH); break;
        }
    }
}

FW_INTERNAL int fw_refuse_step(const ModelInstance *comp, double step_size, char *why, size_t size) {
    char a[REPR_LENGTH];
    int k;
    if (!(step_size > 0.0 && step_size < HUGE_VAL)) {
        snprintf(why, size, "communication step %s s must be positive and finite", fw_repr(step_size, a));
        return 1;
    }
    for (k = 0; k < N_INPUTS; k++) {
        const VariableInfo *v = &VARIABLES[INPUT_VRS[k]];
        double value = comp->d.values.r[v->index];
        if (value - value != 0.0) {  /* NaN or +-inf */
            snprintf(why, size, "input %s = %s is not finite; the outputs hold their last values",
                     v->name, fw_repr(value, a));
            return 1;
        }
    }
    return 0;
}

FW_INTERNAL void fw_warn_once(ModelInstance *comp, unsigned key, const char *format, ...) {
    va_list args;
    if (comp->warned & (1u << key)) return;
    comp->warned |= 1u << key;
    va_start(args, format);
    vsnprintf(comp->message, sizeof comp->message, format, args);
    va_end(args);
    emit(comp, fmi2Warning);
}

FW_INTERNAL void fw_clear_warning(ModelInstance *comp, unsigned key) {
    comp->warned &= ~(1u << key);
}

FW_INTERNAL void fw_fail(ModelInstance *comp, const char *message) {
    comp->d.failed = 1;
    comp->d.started = 0;
    snprintf(comp->d.failure, sizeof comp->d.failure, "%s", message);
    model_safe_outputs(comp);
    fw_log(comp, fmi2Error, "%s", message);
}

/* ======================================================================= instance */

static void set_start_values(ModelInstance *comp) {
    int k;
    memset(&comp->d, 0, sizeof comp->d);
    for (k = 0; k < N_REALS; k++) comp->d.values.r[k] = REAL_START[k];
    for (k = 0; k < N_INTEGERS; k++) comp->d.values.i[k] = INTEGER_START[k];
    for (k = 0; k < N_BOOLEANS; k++) comp->d.values.b[k] = BOOLEAN_START[k];
    for (k = 0; k < N_STRINGS; k++) snprintf(comp->d.values.s[k], MAX_STRING_LENGTH, "%s", STRING_START[k]);
    comp->d.active = comp->d.values;
}

static const char *state_name(FmiState state) {
    switch (state) {
    case FW_INSTANTIATED: return "instantiated";
    case FW_INITIALIZATION: return "initialization mode";
    case FW_STEP_COMPLETE: return "step complete";
    case FW_TERMINATED: return "terminated";
    }
    return "unknown";
}

/* NULL or not an instance of this FMU: nothing to log to */
#define CHECK_COMPONENT(c) \
    if ((c) == NULL || ((ModelInstance *)(c))->magic != INSTANCE_MAGIC) return fmi2Error; \
    ModelInstance *comp = (ModelInstance *)(c)

static int allowed(ModelInstance *comp, const char *function, unsigned states) {
    if (comp->state & states) return 1;
    fw_log(comp, fmi2Error, "%s is not allowed in state %s", function, state_name(comp->state));
    return 0;
}

static int not_null(ModelInstance *comp, const char *function, const void *pointer, const char *argument) {
    if (pointer != NULL) return 1;
    fw_log(comp, fmi2Error, "%s: argument %s is NULL", function, argument);
    return 0;
}

static void release(ModelInstance *comp) {
    fmi2CallbackFreeMemory free_memory = comp->free_memory;
    comp->magic = 0;
    if (free_memory) free_memory(comp);
    else free(comp);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance *comp;
    const char *problem = NULL;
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
    /* the one allocation of the instance: everything below lives inside it */
    if (functions->allocateMemory != NULL && functions->freeMemory != NULL)
        comp = (ModelInstance *)functions->allocateMemory(1, sizeof(ModelInstance));
    else
        comp = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (comp == NULL) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                              "fmi2Instantiate: out of memory");
        fprintf(stderr, "[%s] %s cannot be instantiated: out of memory\n", MODEL_NAME, instanceName);
        return NULL;
    }
    memset(comp, 0, sizeof *comp);
    comp->magic = INSTANCE_MAGIC;
    snprintf(comp->instance_name, sizeof comp->instance_name, "%s", instanceName);
    comp->logger = functions->logger;
    comp->free_memory = (functions->allocateMemory != NULL && functions->freeMemory != NULL)
                        ? functions->freeMemory : NULL;
    comp->environment = functions->componentEnvironment;
    comp->logging_on = loggingOn;
    comp->categories = ALL_CATEGORIES;
    comp->state = FW_INSTANTIATED;
    set_start_values(comp);
    if (model_instantiate(comp, fmuResourceLocation) != 0) {
        release(comp);
        return NULL;
    }
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (comp == NULL || comp->magic != INSTANCE_MAGIC) return;
    if (model_free(comp) == 0) release(comp);
    else comp->magic = 0;  /* kept, but no longer an instance */
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t k;
    int j;
    unsigned mask = 0;
    CHECK_COMPONENT(c);
    if (nCategories > 0 && !not_null(comp, "fmi2SetDebugLogging", categories, "categories")) return fmi2Error;
    for (k = 0; k < nCategories; k++) {
        int found = 0;
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] != NULL && strcmp(categories[k], CATEGORIES[j]) == 0) { mask |= 1u << j; found = 1; }
        if (!found) {
            fw_log(comp, fmi2Error, "fmi2SetDebugLogging: %s is not a log category of %s; logging unchanged",
                   categories[k] ? categories[k] : "NULL", MODEL_NAME);
            return fmi2Error;
        }
    }
    comp->logging_on = loggingOn;
    comp->categories = nCategories == 0 ? ALL_CATEGORIES : mask;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_COMPONENT(c);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(comp, "fmi2SetupExperiment", FW_INSTANTIATED)) return fmi2Error;
    if (!(startTime - startTime == 0.0)) {
        fw_log(comp, fmi2Error, "fmi2SetupExperiment: startTime is not finite");
        return fmi2Error;
    }
    comp->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2EnterInitializationMode", FW_INSTANTIATED)) return fmi2Error;
    comp->state = FW_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    char why[MESSAGE_LENGTH] = "";
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2ExitInitializationMode", FW_INITIALIZATION)) return fmi2Error;
    comp->state = FW_STEP_COMPLETE;
    comp->d.params_changed = 0;
    comp->d.failed = 0;
    comp->d.failure[0] = '\0';
    if (model_start(comp, why, sizeof why) != 0) {
        comp->d.failed = 1;
        comp->d.started = 0;
        snprintf(comp->d.failure, sizeof comp->d.failure, "initialization failed: %s", why);
        model_safe_outputs(comp);
        fw_report_error(comp, "initialization failed: %s", why);
        return fmi2Error;
    }
    comp->d.started = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2Terminate", FW_STEP_COMPLETE)) return fmi2Error;
    comp->state = FW_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_COMPONENT(c);
    comp->state = FW_INSTANTIATED;
    comp->warned = 0;
    set_start_values(comp);
    return model_reset(comp);
}

/* ======================================================================= get and set */

#define GET_STATES (FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)
#define SET_STATES (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE)

/* the variable behind vr if it has one of the call's types, else NULL (logged) */
static const VariableInfo *variable_for(ModelInstance *comp, const char *function, fmi2ValueReference vr,
                                        VariableType type, VariableType also) {
    const VariableInfo *v;
    if (vr >= NUMBER_OF_VARIABLES) {
        fw_log(comp, fmi2Error, "%s: value reference %u is not a variable of %s", function, vr, MODEL_NAME);
        return NULL;
    }
    v = &VARIABLES[vr];
    if (v->type != type && v->type != also) {
        fw_log(comp, fmi2Error, "%s: variable %s (value reference %u) is a%s %s, not a%s %s variable",
               function, v->name, vr, v->type == TYPE_INTEGER || v->type == TYPE_ENUMERATION ? "n" : "",
               TYPE_NAMES[v->type], type == TYPE_INTEGER ? "n" : "", TYPE_NAMES[type]);
        return NULL;
    }
    return v;
}

/* SpecSlave._refusal: whether v may be set now; logs why not */
static int settable(ModelInstance *comp, const char *function, const VariableInfo *v, fmi2ValueReference vr) {
    if (v->causality == CAUSALITY_INPUT) return 1;
    if (v->causality != CAUSALITY_PARAMETER) {
        fw_log(comp, fmi2Error, "%s: %s %s (value reference %u) cannot be set; ignored", function,
               CAUSALITY_NAMES[v->causality], v->name, vr);
        return 0;
    }
    if (v->variability != VARIABILITY_TUNABLE && !(comp->state & (FW_INSTANTIATED | FW_INITIALIZATION))) {
        fw_log(comp, fmi2Error, "%s: %s parameter %s (value reference %u) cannot be set after initialization; ignored",
               function, VARIABILITY_NAMES[v->variability], v->name, vr);
        return 0;
    }
    return 1;
}

static void parameter_set(ModelInstance *comp, const VariableInfo *v) {
    if (v->causality == CAUSALITY_PARAMETER && comp->d.started) comp->d.params_changed = 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2GetReal", GET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2GetReal", vr, "vr") || !not_null(comp, "fmi2GetReal", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2GetReal", vr[k], TYPE_REAL, TYPE_REAL);
        if (v == NULL) { value[k] = NAN; status = fmi2Error; continue; }
        value[k] = comp->d.values.r[v->index];
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2GetInteger", GET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2GetInteger", vr, "vr") || !not_null(comp, "fmi2GetInteger", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2GetInteger", vr[k], TYPE_INTEGER, TYPE_ENUMERATION);
        if (v == NULL) { value[k] = 0; status = fmi2Error; continue; }
        value[k] = comp->d.values.i[v->index];
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2GetBoolean", GET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2GetBoolean", vr, "vr") || !not_null(comp, "fmi2GetBoolean", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2GetBoolean", vr[k], TYPE_BOOLEAN, TYPE_BOOLEAN);
        if (v == NULL) { value[k] = fmi2False; status = fmi2Error; continue; }
        value[k] = comp->d.values.b[v->index];
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2GetString", GET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2GetString", vr, "vr") || !not_null(comp, "fmi2GetString", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2GetString", vr[k], TYPE_STRING, TYPE_STRING);
        if (v == NULL) { value[k] = ""; status = fmi2Error; continue; }
        value[k] = comp->d.values.s[v->index];
    }
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2SetReal", SET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2SetReal", vr, "vr") || !not_null(comp, "fmi2SetReal", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2SetReal", vr[k], TYPE_REAL, TYPE_REAL);
        if (v == NULL || !settable(comp, "fmi2SetReal", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.r[v->index] = value[k];
        parameter_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2SetInteger", SET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2SetInteger", vr, "vr") || !not_null(comp, "fmi2SetInteger", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2SetInteger", vr[k], TYPE_INTEGER, TYPE_ENUMERATION);
        if (v == NULL || !settable(comp, "fmi2SetInteger", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.i[v->index] = value[k];
        parameter_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2SetBoolean", SET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2SetBoolean", vr, "vr") || !not_null(comp, "fmi2SetBoolean", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2SetBoolean", vr[k], TYPE_BOOLEAN, TYPE_BOOLEAN);
        if (v == NULL || !settable(comp, "fmi2SetBoolean", v, vr[k])) { status = fmi2Error; continue; }
        comp->d.values.b[v->index] = value[k] ? fmi2True : fmi2False;
        parameter_set(comp, v);
    }
    return status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t k;
    fmi2Status status = fmi2OK;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2SetString", SET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(comp, "fmi2SetString", vr, "vr") || !not_null(comp, "fmi2SetString", value, "value")) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v = variable_for(comp, "fmi2SetString", vr[k], TYPE_STRING, TYPE_STRING);
        if (v == NULL || !settable(comp, "fmi2SetString", v, vr[k])) { status = fmi2Error; continue; }
        if (value[k] == NULL) {
            fw_log(comp, fmi2Error, "fmi2SetString: the value of %s is NULL; ignored", v->name);
            status = fmi2Error;
            continue;
        }
        if (strlen(value[k]) >= MAX_STRING_LENGTH) {
            fw_log(comp, fmi2Error, "fmi2SetString: the value of %s is longer than %d characters; ignored",
                   v->name, MAX_STRING_LENGTH - 1);
            status = fmi2Error;
            continue;
        }
        snprintf(comp->d.values.s[v->index], MAX_STRING_LENGTH, "%s", value[k]);
        parameter_set(comp, v);
    }
    return status;
}

/* ======================================================================= FMU states */

#define STATE_STATES (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)

/* index of a state of this instance's pool, or -1 */
static int slot_of(const ModelInstance *comp, const void *state) {
    const Snapshot *s = (const Snapshot *)state;
    ptrdiff_t k;
    if (s < comp->pool || s >= comp->pool + MAX_FMU_STATES) return -1;
    k = s - comp->pool;
    if ((const void *)&comp->pool[k] != state || !comp->pool_used[k]) return -1;
    return (int)k;
}

/* a slot for an FMU state: *state if it is one of ours, else a free one (-1 if none, logged) */
static int slot_for(ModelInstance *comp, const char *function, fmi2FMUstate *state) {
    int k = *state != NULL ? slot_of(comp, *state) : -1;
    if (k >= 0) return k;
    for (k = 0; k < MAX_FMU_STATES; k++)
        if (!comp->pool_used[k]) return k;
    fw_log(comp, fmi2Error, "%s: all %d FMU states of this instance are in use; free some with fmi2FreeFMUstate",
           function, MAX_FMU_STATES);
    return -1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    int k;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2GetFMUstate", STATE_STATES)) return fmi2Error;
    if (!not_null(comp, "fmi2GetFMUstate", FMUstate, "FMUstate")) return fmi2Error;
    k = slot_for(comp, "fmi2GetFMUstate", FMUstate);
    if (k < 0) return fmi2Error;
    if (comp->pool_used[k]) {  /* the master overwrites one of its states */
        model_state_free(comp, k);
        comp->pool_used[k] = 0;
    }
    memcpy(&comp->pool[k], &comp->d, sizeof(Snapshot));
    if (model_state_save(comp, k) != 0) return fmi2Error;
    comp->pool_used[k] = 1;
    *FMUstate = &comp->pool[k];
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    int k;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2SetFMUstate", STATE_STATES)) return fmi2Error;
    k = slot_of(comp, FMUstate);
    if (k < 0) {
        fw_log(comp, fmi2Error, "fmi2SetFMUstate: argument FMUstate is not a state of this instance; "
               "the instance keeps its current state");
        return fmi2Error;
    }
    memcpy(&comp->pool_check, &comp->d, sizeof(Snapshot));  /* to undo a restore the back end refuses */
    memcpy(&comp->d, &comp->pool[k], sizeof(Snapshot));
    if (model_state_restore(comp, k) != 0) {
        memcpy(&comp->d, &comp->pool_check, sizeof(Snapshot));
        fw_log(comp, fmi2Error, "fmi2SetFMUstate: the instance keeps its current state");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    int k;
    CHECK_COMPONENT(c);
    if (!not_null(comp, "fmi2FreeFMUstate", FMUstate, "FMUstate")) return fmi2Error;
    if (*FMUstate == NULL) return fmi2OK;
    k = slot_of(comp, *FMUstate);
    if (k < 0) {
        fw_log(comp, fmi2Error, "fmi2FreeFMUstate: argument FMUstate is not a state of this instance");
        return fmi2Error;
    }
    model_state_free(comp, k);
    comp->pool_used[k] = 0;
    *FMUstate = NULL;
    return fmi2OK;
}

static size_t serialized_size(ModelInstance *comp, int k) {
    const unsigned char *data;
    size_t extra;
    model_state_bytes(comp, k, &data, &extra);
    return SERIAL_FIXED + extra;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    int k;
    CHECK_COMPONENT(c);
    if (!not_null(comp, "fmi2SerializedFMUstateSize", size, "size")) return fmi2Error;
    k = slot_of(comp, FMUstate);
    if (k < 0) {
        fw_log(comp, fmi2Error, "fmi2SerializedFMUstateSize: argument FMUstate is not a state of this instance");
        return fmi2Error;
    }
    *size = serialized_size(comp, k);
    return fmi2OK;
}

static unsigned long long fnv1a(const unsigned char *data, size_t size) {
    unsigned long long h = 14695981039346656037ull;
    size_t k;
    for (k = 0; k < size; k++) { h ^= data[k]; h *= 1099511628211ull; }
    return h;
}

static void write_header(unsigned char *out) {
    unsigned version = SERIAL_VERSION, payload = (unsigned)sizeof(Snapshot);
    char guid[GUID_FIELD] = {0}, digest[DIGEST_FIELD] = {0};
    strncpy(guid, MODEL_GUID, GUID_FIELD - 1);
    strncpy(digest, MODEL_BUILD_DIGEST, DIGEST_FIELD - 1);
    memcpy(out, SERIAL_MAGIC, 8);
    memcpy(out + 8, &version, 4);
    memcpy(out + 12, &payload, 4);
    memcpy(out + 16, guid, GUID_FIELD);
    memcpy(out + 16 + GUID_FIELD, digest, DIGEST_FIELD);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    unsigned char *out = (unsigned char *)serializedState;
    const unsigned char *extra;
    unsigned long long checksum, extra_size;
    size_t n, total;
    int k;
    CHECK_COMPONENT(c);
    if (!not_null(comp, "fmi2SerializeFMUstate", serializedState, "serializedState")) return fmi2Error;
    k = slot_of(comp, FMUstate);
    if (k < 0) {
        fw_log(comp, fmi2Error, "fmi2SerializeFMUstate: argument FMUstate is not a state of this instance");
        return fmi2Error;
    }
    model_state_bytes(comp, k, &extra, &n);
    total = SERIAL_FIXED + n;
    if (size < total) {
        fw_log(comp, fmi2Error, "fmi2SerializeFMUstate: argument size = %lu is below the %lu bytes "
               "fmi2SerializedFMUstateSize gives", (unsigned long)size, (unsigned long)total);
        return fmi2Error;
    }
    write_header(out);
    memcpy(out + HEADER_SIZE, &comp->pool[k], sizeof(Snapshot));
    extra_size = n;
    memcpy(out + HEADER_SIZE + sizeof(Snapshot), &extra_size, 8);
    if (n > 0) memcpy(out + HEADER_SIZE + sizeof(Snapshot) + 8, extra, n);
    checksum = fnv1a(out, total - 8);
    memcpy(out + total - 8, &checksum, 8);
    return fmi2OK;
}

static int terminated_within(const char *text, size_t size) {
    return memchr(text, '\0', size) != NULL;
}

/* plausibility of a deserialized snapshot beyond its checksum */
static const char *snapshot_problem(const Snapshot *s) {
    int k;
    if ((s->started != 0 && s->started != 1) || (s->failed != 0 && s->failed != 1)
        || (s->params_changed != 0 && s->params_changed != 1))
        return "a flag is neither 0 nor 1";
    if (!terminated_within(s->failure, sizeof s->failure)) return "the failure message is not terminated";
    for (k = 0; k < N_STRINGS; k++)
        if (!terminated_within(s->values.s[k], MAX_STRING_LENGTH) || !terminated_within(s->active.s[k], MAX_STRING_LENGTH))
            return "a String value is not terminated";
    return NULL;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    const unsigned char *in = (const unsigned char *)serializedState;
    unsigned char header[HEADER_SIZE];
    unsigned long long checksum, extra_size = 0;
    const char *problem = NULL;
    int k;
    CHECK_COMPONENT(c);
    if (!allowed(comp, "fmi2DeSerializeFMUstate", STATE_STATES)) return fmi2Error;
    if (!not_null(comp, "fmi2DeSerializeFMUstate", serializedState, "serializedState")
        || !not_null(comp, "fmi2DeSerializeFMUstate", FMUstate, "FMUstate"))
        return fmi2Error;
    write_header(header);
    if (size < SERIAL_FIXED) problem = "it is shorter than a serialized state of this FMU";
    else if (memcmp(in, header, 8) != 0) problem = "it is not a serialized grindfmu state";
    else if (memcmp(in + 8, header + 8, 8) != 0) problem = "it has another version or layout";
    else if (memcmp(in + 16, header + 16, GUID_FIELD) != 0) problem = "it was made by an FMU with another GUID";
    else if (memcmp(in + 16 + GUID_FIELD, header + 16 + GUID_FIELD, DIGEST_FIELD) != 0)
        problem = "it was made by another build of this FMU";
    else {
        memcpy(&extra_size, in + HEADER_SIZE + sizeof(Snapshot), 8);
        if (extra_size != size - SERIAL_FIXED) problem = "its size does not match the size it records (truncated?)";
    }
    if (problem == NULL) {
        memcpy(&checksum, in + size - 8, 8);
        if (checksum != fnv1a(in, size - 8)) problem = "its checksum does not match (corrupt)";
    }
    if (problem == NULL) {
        memcpy(&comp->pool_check, in + HEADER_SIZE, sizeof(Snapshot));
        problem = snapshot_problem(&comp->pool_check);
    }
    if (problem != NULL) {
        fw_log(comp, fmi2Error, "fmi2DeSerializeFMUstate: the serialized state is refused: %s; "
               "the instance keeps its current state", problem);
        return fmi2Error;
    }
    k = slot_for(comp, "fmi2DeSerializeFMUstate", FMUstate);
    if (k < 0) return fmi2Error;
    if (comp->pool_used[k]) {
        model_state_free(comp, k);
        comp->pool_used[k] = 0;
    }
    if (model_state_load(comp, k, in + HEADER_SIZE + sizeof(Snapshot) + 8, (size_t)extra_size) != 0) {
        fw_log(comp, fmi2Error, "fmi2DeSerializeFMUstate: the serialized state is refused; "
               "the instance keeps its current state");
        return fmi2Error;
    }
    memcpy(&comp->pool[k], &comp->pool_check, sizeof(Snapshot));
    comp->pool_used[k] = 1;
    *FMUstate = &comp->pool[k];
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_COMPONENT(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    fw_log(comp, fmi2Error, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
    return fmi2Error;
}

/* ======================================================================= co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_COMPONENT(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log(comp, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK_COMPONENT(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log(comp, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char t[REPR_LENGTH], why[MESSAGE_LENGTH] = "";
    fmi2Status status;
    CHECK_COMPONENT(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (comp->state & (FW_INSTANTIATED | FW_INITIALIZATION)) {
        fw_log(comp, fmi2Error, "doStep at t = %s refused: exitInitializationMode was not called",
               fw_repr(currentCommunicationPoint, t));
        return fmi2Error;
    }
    if (!allowed(comp, "fmi2DoStep", FW_STEP_COMPLETE)) return fmi2Error;
    if (comp->d.failed || !comp->d.started) {
        fw_log(comp, fmi2Error, "doStep at t = %s refused: %s", fw_repr(currentCommunicationPoint, t),
               comp->d.failed ? comp->d.failure : "exitInitializationMode was not called");
        return fmi2Error;
    }
    if (comp->d.params_changed) {
        if (model_apply_params(comp, why, sizeof why) != 0) {  /* refused until the value is fixed */
            fw_log(comp, fmi2Error, "doStep at t = %s: %s", fw_repr(currentCommunicationPoint, t), why);
            return fmi2Error;
        }
        comp->d.params_changed = 0;
    }
    status = model_do_step(comp, currentCommunicationPoint, communicationStepSize);
    if (status == fmi2OK) comp->d.time = currentCommunicationPoint + communicationStepSize;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_COMPONENT(c);
    fw_log(comp, fmi2Error, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, so there is no step to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!not_null(comp, "fmi2GetStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetStatus: no status of this kind (fmi2DoStep is synchronous)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_COMPONENT(c);
    if (!not_null(comp, "fmi2GetRealStatus", value, "value")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = comp->d.time; return fmi2OK; }
    fw_log(comp, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!not_null(comp, "fmi2GetIntegerStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetIntegerStatus: no Integer status is available");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_COMPONENT(c);
    if (!not_null(comp, "fmi2GetBooleanStatus", value, "value")) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    fw_log(comp, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_COMPONENT(c);
    (void)s;
    if (!not_null(comp, "fmi2GetStringStatus", value, "value")) return fmi2Error;
    fw_log(comp, fmi2Discard, "fmi2GetStringStatus: no String status is available");
    return fmi2Discard;
}
