/* framework.c: the version-neutral core of the FMI framework: instance, state machine, checks, states, logging.
 *
 * The front ends (fmi2_functions.c, fmi3_functions.c) call it; it calls the back end.
 * The checks both versions share are here, once: the table of allowed states (ALLOWED),
 * the instantiation's arguments, and the getters' and setters' arguments and variables.
 * The rules for values (RELIABILITY.md): inputs may be set at any time;
 * parameters before the end of initialization, tunable ones also later (taken
 * over at the next step); outputs never. A refused call is logged with a message
 * naming the variable and returns FW_ERROR. A refused call changes nothing, and
 * the instance stays usable: the next good call continues. The back end (see
 * framework.h) only computes: it never sees an FMI call it should refuse.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "framework.h"
#include "variables.h"

#define SERIAL_MAGIC "GRINDFMU"
#define SERIAL_VERSION 2u
#define GUID_FIELD 48
#define DIGEST_FIELD 24
#define HEADER_SIZE (8 + 4 + 4 + GUID_FIELD + DIGEST_FIELD)
/* a serialized state: header, Snapshot, the back end's byte count (8) and bytes, checksum (8) */
#define SERIAL_FIXED (HEADER_SIZE + sizeof(Snapshot) + 8 + 8)

/* log categories, in the order of modeldescription.fmi2.LOG_CATEGORIES */
static const char *const CATEGORIES[] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};
#define N_CATEGORIES 5
#define ALL_CATEGORIES ((1u << N_CATEGORIES) - 1u)
#define CATEGORY_ALL 4

static const char *const CAUSALITY_NAMES[] = {"parameter", "input", "output", "local"};
static const char *const VARIABILITY_NAMES[] = {"fixed", "tunable", "discrete", "continuous"};

/* ======================================================================= the table of allowed states */

#define ANY_STATE (FW_INSTANTIATED | FW_CONFIGURATION | FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)
#define HAS_STATE (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)

/* The states each function of the core may be called in, for each FMI version (as Reference-FMUs'
 * MASK_ tables; 0: not a function of that version). Both front ends check here, and nowhere else. */
static const unsigned ALLOWED[FW_N_FUNCTIONS][2] = {
    /* function                   FMI 2.0                                              FMI 3.0 */
    [FW_SET_DEBUG_LOGGING]    = {ANY_STATE,                                          ANY_STATE},
    [FW_SETUP_EXPERIMENT]     = {FW_INSTANTIATED,                                    0},
    [FW_ENTER_CONFIGURATION]  = {0,                                                  FW_INSTANTIATED},
    [FW_EXIT_CONFIGURATION]   = {0,                                                  FW_CONFIGURATION},
    [FW_ENTER_INITIALIZATION] = {FW_INSTANTIATED,                                    FW_INSTANTIATED},
    [FW_EXIT_INITIALIZATION]  = {FW_INITIALIZATION,                                  FW_INITIALIZATION},
    [FW_TERMINATE]            = {FW_STEP_COMPLETE,                                   FW_STEP_COMPLETE},
    [FW_RESET]                = {ANY_STATE,                                          ANY_STATE},
    [FW_GET]                  = {FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED, ANY_STATE},
    [FW_SET]                  = {FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE,
                                 FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE},
    [FW_DO_STEP]              = {FW_STEP_COMPLETE,                                   FW_STEP_COMPLETE},
    [FW_GET_STATE]            = {HAS_STATE,                                          HAS_STATE},
    [FW_SET_STATE]            = {HAS_STATE,                                          HAS_STATE},
    [FW_FREE_STATE]           = {ANY_STATE,                                          ANY_STATE},
    [FW_SERIALIZED_SIZE]      = {ANY_STATE,                                          ANY_STATE},
    [FW_SERIALIZE]            = {ANY_STATE,                                          ANY_STATE},
    [FW_DESERIALIZE]          = {HAS_STATE,                                          HAS_STATE},
    [FW_GET_STATUS]           = {ANY_STATE,                                          0},
};
/* A parameter that is not tunable may be set in these states only (a tunable one whenever FW_SET allows). */
#define FIXED_PARAMETER_STATES (FW_INSTANTIATED | FW_INITIALIZATION | FW_CONFIGURATION)

/* ======================================================================= services */

static int category_of(FwStatus status) {
    switch (status) {
    case FW_WARNING: return 0;
    case FW_DISCARD: return 1;
    case FW_ERROR: return 2;
    case FW_FATAL: return 3;
    default: return CATEGORY_ALL;
    }
}

static void emit(ModelInstance *comp, FwStatus status) {
    int category = category_of(status);
    if (comp->host.logger == NULL) return;
    if (status < FW_ERROR) {
        if (!comp->logging_on) return;
        if (!(comp->categories & (1u << category)) && !(comp->categories & (1u << CATEGORY_ALL))) return;
    }
    comp->front->sink(&comp->host, comp->instance_name, status, CATEGORIES[category], comp->message);
}

FW_INTERNAL void fw_log(ModelInstance *comp, FwStatus status, const char *format, ...) {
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
    emit(comp, FW_ERROR);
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

/* 1 with "<causality> <name> = <value> is not finite" in why if one of the n variables vrs[k] (VARIABLES[k]
 * if vrs is NULL) that is a Real of this causality is NaN or +-inf, else 0 */
static int non_finite(const ModelInstance *comp, Causality causality, const unsigned *vrs, int n, char *why,
                      size_t size) {
    char a[REPR_LENGTH];
    int k;
    for (k = 0; k < n; k++) {
        const VariableInfo *v = &VARIABLES[vrs != NULL ? vrs[k] : (unsigned)k];
        double value;
        if (v->causality != causality || v->type != TYPE_REAL) continue;
        value = comp->d.values.r[v->index];
        if (value - value != 0.0) {  /* NaN or +-inf */
            snprintf(why, size, "%s %s = %s is not finite", CAUSALITY_NAMES[causality], v->name, fw_repr(value, a));
            return 1;
        }
    }
    return 0;
}

static int non_finite_input(const ModelInstance *comp, char *why, size_t size) {
    return non_finite(comp, CAUSALITY_INPUT, INPUT_VRS, N_INPUTS, why, size);
}

static int non_finite_output(const ModelInstance *comp, char *why, size_t size) {
    return non_finite(comp, CAUSALITY_OUTPUT, NULL, NUMBER_OF_VARIABLES, why, size);
}

FW_INTERNAL int fw_refuse_step(const ModelInstance *comp, double step_size, char *why, size_t size) {
    char a[REPR_LENGTH];
    size_t n;
    if (!(step_size > 0.0 && step_size < HUGE_VAL)) {
        snprintf(why, size, "communication step %s s must be positive and finite", fw_repr(step_size, a));
        return 1;
    }
    if (!non_finite_input(comp, why, size)) return 0;
    n = strlen(why);
    snprintf(why + n, size - n, "; the outputs hold their last values");
    return 1;
}

FW_INTERNAL void fw_warn_once(ModelInstance *comp, unsigned key, const char *format, ...) {
    va_list args;
    if (comp->warned & (1u << key)) return;
    comp->warned |= 1u << key;
    va_start(args, format);
    vsnprintf(comp->message, sizeof comp->message, format, args);
    va_end(args);
    emit(comp, FW_WARNING);
}

FW_INTERNAL void fw_clear_warning(ModelInstance *comp, unsigned key) {
    comp->warned &= ~(1u << key);
}

FW_INTERNAL void fw_fail(ModelInstance *comp, const char *message) {
    comp->d.failed = 1;
    comp->d.started = 0;
    snprintf(comp->d.failure, sizeof comp->d.failure, "%s", message);
    model_safe_outputs(comp);
    fw_log(comp, FW_ERROR, "%s", message);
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
    case FW_CONFIGURATION: return "configuration mode";
    }
    return "unknown";
}

FW_INTERNAL ModelInstance *fw_instance(void *handle) {
    ModelInstance *comp = (ModelInstance *)handle;
    return comp != NULL && comp->magic == INSTANCE_MAGIC ? comp : NULL;
}

FW_INTERNAL int fw_allowed(ModelInstance *comp, FwFunction fn, const char *function) {
    const char *why;
    if (!(comp->state & ALLOWED[fn][comp->front->version == 3])) {
        fw_log(comp, FW_ERROR, "%s is not allowed in state %s", function, state_name(comp->state));
        return 0;
    }
    if (fn == FW_TERMINATE || (why = model_unavailable(comp)) == NULL) return 1;
    fw_log(comp, FW_ERROR, "%s: %s", function, why);
    return 0;
}

FW_INTERNAL int fw_not_null(ModelInstance *comp, const char *function, const void *pointer, const char *argument) {
    if (pointer != NULL) return 1;
    fw_log(comp, FW_ERROR, "%s: argument %s is NULL", function, argument);
    return 0;
}

FW_INTERNAL FwStatus fw_not_provided(ModelInstance *comp, const char *function, const char *why) {
    fw_log(comp, FW_ERROR, "%s: %s", function, why);
    return FW_ERROR;
}

static void release(ModelInstance *comp) {
    void (*free_memory)(void *) = comp->free_memory;
    comp->magic = 0;
    if (free_memory) free_memory(comp);
    else free(comp);
}

FW_INTERNAL void fw_refuse_instantiation(const FwFrontEnd *front, const FwHost *host, const char *function,
                                         const char *instance_name, const char *problem) {
    char text[512];
    const char *name = instance_name != NULL ? instance_name : "?";
    snprintf(text, sizeof text, "%s cannot be instantiated: %s: %s", name, function, problem);
    if (host->logger != NULL) front->sink(host, name, FW_ERROR, "logStatusError", text);
    fprintf(stderr, "[%s] %s\n", MODEL_NAME, text);
}

/* why the request cannot be instantiated, or NULL; in the order: name, kind, token, options */
static const char *instantiation_problem(const FwInstantiation *request, char *out, size_t size) {
    if (request->instance_name == NULL || request->instance_name[0] == '\0')
        return "argument instanceName is NULL or empty";
    if (request->kind_problem != NULL) return request->kind_problem;
    if (request->token == NULL || strcmp(request->token, MODEL_GUID) != 0) {
        snprintf(out, size, "argument %s does not match the %s of this FMU %s", request->front->token_argument,
                 request->front->token_name, MODEL_GUID);
        return out;
    }
    return request->option_problem;
}

FW_INTERNAL ModelInstance *fw_instantiate(const FwInstantiation *request) {
    char text[256];
    const char *problem = instantiation_problem(request, text, sizeof text);
    int own_memory = request->allocate != NULL && request->release != NULL;
    ModelInstance *comp;
    if (problem != NULL) {
        fw_refuse_instantiation(request->front, &request->host, request->function, request->instance_name, problem);
        return NULL;
    }
    /* the one allocation of the instance: everything below lives inside it */
    comp = own_memory ? (ModelInstance *)request->allocate(1, sizeof(ModelInstance))
                      : (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (comp == NULL) {
        fprintf(stderr, "[%s] %s cannot be instantiated: out of memory\n", MODEL_NAME, request->instance_name);
        return NULL;
    }
    memset(comp, 0, sizeof *comp);
    comp->magic = INSTANCE_MAGIC;
    comp->front = request->front;
    snprintf(comp->instance_name, sizeof comp->instance_name, "%s", request->instance_name);
    comp->host = request->host;
    comp->free_memory = own_memory ? request->release : NULL;
    comp->logging_on = request->logging_on;
    comp->categories = ALL_CATEGORIES;
    comp->state = FW_INSTANTIATED;
    set_start_values(comp);
    if (model_instantiate(comp, request->resources) != 0) {
        release(comp);
        return NULL;
    }
    return comp;
}

FW_INTERNAL void fw_free_instance(ModelInstance *comp) {
    if (model_free(comp) == 0) release(comp);
    else comp->magic = 0;  /* kept, but no longer an instance */
}

FW_INTERNAL FwStatus fw_set_debug_logging(ModelInstance *comp, const char *function, int logging_on,
                                          size_t n_categories, const char *const categories[]) {
    size_t k;
    int j;
    unsigned mask = 0;
    if (!fw_allowed(comp, FW_SET_DEBUG_LOGGING, function)) return FW_ERROR;
    if (n_categories > 0 && !fw_not_null(comp, function, categories, "categories")) return FW_ERROR;
    for (k = 0; k < n_categories; k++) {
        int found = 0;
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] != NULL && strcmp(categories[k], CATEGORIES[j]) == 0) { mask |= 1u << j; found = 1; }
        if (!found) {
            fw_log(comp, FW_ERROR, "%s: %s is not a log category of %s; logging unchanged", function,
                   categories[k] ? categories[k] : "NULL", MODEL_NAME);
            return FW_ERROR;
        }
    }
    comp->logging_on = logging_on;
    comp->categories = n_categories == 0 ? ALL_CATEGORIES : mask;
    return FW_OK;
}

/* the start time of an experiment, if it is finite (else logged) */
static int finite_start(ModelInstance *comp, const char *function, double start_time) {
    if (start_time - start_time == 0.0) return 1;
    fw_log(comp, FW_ERROR, "%s: startTime is not finite", function);
    return 0;
}

FW_INTERNAL FwStatus fw_setup_experiment(ModelInstance *comp, const char *function, double start_time) {
    if (!fw_allowed(comp, FW_SETUP_EXPERIMENT, function)) return FW_ERROR;
    if (!finite_start(comp, function, start_time)) return FW_ERROR;
    comp->d.time = start_time;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_enter_configuration(ModelInstance *comp, const char *function) {
    if (comp->state == FW_STEP_COMPLETE)
        return fw_not_provided(comp, function, "this FMU has no tunable structural parameters to reconfigure");
    if (!fw_allowed(comp, FW_ENTER_CONFIGURATION, function)) return FW_ERROR;
    comp->state = FW_CONFIGURATION;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_exit_configuration(ModelInstance *comp, const char *function) {
    if (!fw_allowed(comp, FW_EXIT_CONFIGURATION, function)) return FW_ERROR;
    comp->state = FW_INSTANTIATED;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_enter_initialization(ModelInstance *comp, const char *function, double start_time) {
    if (!fw_allowed(comp, FW_ENTER_INITIALIZATION, function)) return FW_ERROR;
    if (!finite_start(comp, function, start_time)) return FW_ERROR;
    comp->d.time = start_time;
    comp->state = FW_INITIALIZATION;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_exit_initialization(ModelInstance *comp, const char *function) {
    char why[MESSAGE_LENGTH] = "";
    if (!fw_allowed(comp, FW_EXIT_INITIALIZATION, function)) return FW_ERROR;
    comp->state = FW_STEP_COMPLETE;
    comp->d.params_changed = 0;
    comp->d.failed = 0;
    comp->d.failure[0] = '\0';
    /* the model starts from its inputs: a non-finite one would give non-finite outputs */
    if (non_finite_input(comp, why, sizeof why) || model_start(comp, why, sizeof why) != 0
        || non_finite_output(comp, why, sizeof why)) {
        comp->d.failed = 1;
        comp->d.started = 0;
        snprintf(comp->d.failure, sizeof comp->d.failure, "initialization failed: %s", why);
        model_safe_outputs(comp);
        fw_report_error(comp, "initialization failed: %s", why);
        return FW_ERROR;
    }
    comp->d.started = 1;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_terminate(ModelInstance *comp, const char *function) {
    if (!fw_allowed(comp, FW_TERMINATE, function)) return FW_ERROR;
    comp->state = FW_TERMINATED;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_reset(ModelInstance *comp, const char *function) {
    if (!fw_allowed(comp, FW_RESET, function)) return FW_ERROR;
    comp->state = FW_INSTANTIATED;
    comp->warned = 0;
    set_start_values(comp);
    return model_reset(comp);
}

FW_INTERNAL FwStatus fw_do_step(ModelInstance *comp, const char *function, double current_time, double step_size) {
    char t[REPR_LENGTH], why[MESSAGE_LENGTH];
    FwStatus status;
    why[0] = '\0';  /* not = "": that would clear all 4 kB on every step */
    if (comp->state & (FW_INSTANTIATED | FW_INITIALIZATION)) {
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: exitInitializationMode was not called",
               fw_repr(current_time, t));
        return FW_ERROR;
    }
    if (!fw_allowed(comp, FW_DO_STEP, function)) return FW_ERROR;
    if (comp->d.failed || !comp->d.started) {
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: %s", fw_repr(current_time, t),
               comp->d.failed ? comp->d.failure : "exitInitializationMode was not called");
        return FW_ERROR;
    }
    if (comp->d.params_changed) {
        if (model_apply_params(comp, why, sizeof why) != 0) {  /* refused until the value is fixed */
            fw_log(comp, FW_ERROR, "doStep at t = %s: %s", fw_repr(current_time, t), why);
            return FW_ERROR;
        }
        comp->d.params_changed = 0;
    }
    status = model_do_step(comp, current_time, step_size);
    if (status == FW_OK && non_finite_output(comp, why, sizeof why)) {  /* finite inputs beyond the model's range */
        char message[MESSAGE_LENGTH + 64];
        snprintf(message, sizeof message, "doStep at t = %s failed: %s", fw_repr(current_time, t), why);
        fw_fail(comp, message);  /* safe outputs; refused until reset or setFMUstate */
        return FW_ERROR;
    }
    if (status == FW_OK) comp->d.time = current_time + step_size;
    return status;
}

/* ======================================================================= get and set */

FW_INTERNAL int fw_begin_access(ModelInstance *comp, FwFunction fn, const char *function, const void *vr,
                                size_t n_vr, const void *values, size_t n_values) {
    if (!fw_allowed(comp, fn, function)) return 0;
    if (n_vr == 0) return 1;
    if (!fw_not_null(comp, function, vr, comp->front->vr_argument)
        || !fw_not_null(comp, function, values, comp->front->values_argument))
        return 0;
    if (n_values != n_vr) {
        fw_log(comp, FW_ERROR, "%s: nValues = %lu but nValueReferences = %lu; this FMU has no arrays",
               function, (unsigned long)n_values, (unsigned long)n_vr);
        return 0;
    }
    return 1;
}

/* the variable behind vr if its type is in types (TYPE_BIT masks), else NULL after logging that it is
 * not a `wanted` variable */
static const VariableInfo *variable(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted) {
    const VariableInfo *v;
    const char *have;
    if (vr >= NUMBER_OF_VARIABLES) {
        fw_log(comp, FW_ERROR, "%s: value reference %u is not a variable of %s", function, vr, MODEL_NAME);
        return NULL;
    }
    v = &VARIABLES[vr];
    if (!(types & TYPE_BIT(v->type))) {
        have = comp->front->type_names[v->type];
        fw_log(comp, FW_ERROR, "%s: variable %s (value reference %u) is a%s %s, not a%s %s variable",
               function, v->name, vr, strchr("AEIO", have[0]) ? "n" : "", have,
               strchr("AEIO", wanted[0]) ? "n" : "", wanted);
        return NULL;
    }
    return v;
}

FW_INTERNAL void fw_no_variable(ModelInstance *comp, const char *function, unsigned vr, const char *wanted) {
    variable(comp, function, vr, 0u, wanted);
}

/* the variable behind vr if it is of a type in types and may be set now, else NULL (logged why) */
static const VariableInfo *settable(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted) {
    const VariableInfo *v = variable(comp, function, vr, types, wanted);
    if (v == NULL || v->causality == CAUSALITY_INPUT) return v;
    if (v->causality != CAUSALITY_PARAMETER) {
        fw_log(comp, FW_ERROR, "%s: %s %s (value reference %u) cannot be set; ignored", function,
               CAUSALITY_NAMES[v->causality], v->name, vr);
        return NULL;
    }
    if (v->variability != VARIABILITY_TUNABLE && !(comp->state & FIXED_PARAMETER_STATES)) {
        fw_log(comp, FW_ERROR, "%s: %s parameter %s (value reference %u) cannot be set after initialization; ignored",
               function, VARIABILITY_NAMES[v->variability], v->name, vr);
        return NULL;
    }
    return v;
}

/* after a value was set: a parameter set after initialization is taken over at the next step */
static FwStatus value_set(ModelInstance *comp, const VariableInfo *v) {
    if (v->causality == CAUSALITY_PARAMETER && comp->d.started) comp->d.params_changed = 1;
    return FW_OK;
}

FW_INTERNAL FwStatus fw_get_real(ModelInstance *comp, const char *function, unsigned vr, double *value) {
    const VariableInfo *v = variable(comp, function, vr, TYPE_BIT(TYPE_REAL), comp->front->type_names[TYPE_REAL]);
    *value = v != NULL ? comp->d.values.r[v->index] : NAN;
    return v != NULL ? FW_OK : FW_ERROR;
}

FW_INTERNAL FwStatus fw_get_integer(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted, int *value) {
    const VariableInfo *v = variable(comp, function, vr, types, wanted);
    *value = v != NULL ? comp->d.values.i[v->index] : 0;
    return v != NULL ? FW_OK : FW_ERROR;
}

FW_INTERNAL FwStatus fw_get_boolean(ModelInstance *comp, const char *function, unsigned vr, int *value) {
    const VariableInfo *v = variable(comp, function, vr, TYPE_BIT(TYPE_BOOLEAN),
                                     comp->front->type_names[TYPE_BOOLEAN]);
    *value = v != NULL ? comp->d.values.b[v->index] : 0;
    return v != NULL ? FW_OK : FW_ERROR;
}

FW_INTERNAL FwStatus fw_get_string(ModelInstance *comp, const char *function, unsigned vr, const char **value) {
    const VariableInfo *v = variable(comp, function, vr, TYPE_BIT(TYPE_STRING), comp->front->type_names[TYPE_STRING]);
    *value = v != NULL ? comp->d.values.s[v->index] : "";
    return v != NULL ? FW_OK : FW_ERROR;
}

FW_INTERNAL FwStatus fw_set_real(ModelInstance *comp, const char *function, unsigned vr, double value) {
    const VariableInfo *v = settable(comp, function, vr, TYPE_BIT(TYPE_REAL), comp->front->type_names[TYPE_REAL]);
    if (v == NULL) return FW_ERROR;
    comp->d.values.r[v->index] = value;
    return value_set(comp, v);
}

FW_INTERNAL FwStatus fw_set_integer(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted, long long value) {
    const VariableInfo *v = settable(comp, function, vr, types, wanted);
    if (v == NULL) return FW_ERROR;
    if (value < -2147483647LL - 1 || value > 2147483647LL) {
        fw_log(comp, FW_ERROR, "%s: %lld is out of range for %s; ignored", function, value, v->name);
        return FW_ERROR;
    }
    comp->d.values.i[v->index] = (int)value;
    return value_set(comp, v);
}

FW_INTERNAL FwStatus fw_set_boolean(ModelInstance *comp, const char *function, unsigned vr, int value) {
    const VariableInfo *v = settable(comp, function, vr, TYPE_BIT(TYPE_BOOLEAN), comp->front->type_names[TYPE_BOOLEAN]);
    if (v == NULL) return FW_ERROR;
    comp->d.values.b[v->index] = value ? 1 : 0;
    return value_set(comp, v);
}

FW_INTERNAL FwStatus fw_set_string(ModelInstance *comp, const char *function, unsigned vr, const char *value) {
    const VariableInfo *v = settable(comp, function, vr, TYPE_BIT(TYPE_STRING), comp->front->type_names[TYPE_STRING]);
    if (v == NULL) return FW_ERROR;
    if (value == NULL) {
        fw_log(comp, FW_ERROR, "%s: the value of %s is NULL; ignored", function, v->name);
        return FW_ERROR;
    }
    if (strlen(value) >= MAX_STRING_LENGTH) {
        fw_log(comp, FW_ERROR, "%s: the value of %s is longer than %d characters; ignored", function, v->name,
               MAX_STRING_LENGTH - 1);
        return FW_ERROR;
    }
    snprintf(comp->d.values.s[v->index], MAX_STRING_LENGTH, "%s", value);
    return value_set(comp, v);
}

/* ======================================================================= FMU states */

/* index of a state of this instance's pool, or -1: by address, so that a pointer into the middle of a state
 * is none (a pointer difference would divide as if the offset were a whole number of states) */
static int slot_of(const ModelInstance *comp, const void *state) {
    uintptr_t address = (uintptr_t)state, first = (uintptr_t)comp->pool;
    size_t k;
    if (address < first || address - first >= sizeof comp->pool || (address - first) % sizeof(Snapshot) != 0)
        return -1;
    k = (address - first) / sizeof(Snapshot);
    return comp->pool_used[k] ? (int)k : -1;
}

/* index of the state FMUstate of this instance's pool, or -1 after logging that it is not one */
static int slot_of_argument(ModelInstance *comp, const char *function, const void *FMUstate) {
    int k = slot_of(comp, FMUstate);
    if (k < 0) fw_log(comp, FW_ERROR, "%s: argument FMUstate is not a state of this instance", function);
    return k;
}

/* a slot for an FMU state: *state if it is one of ours, else a free one (-1 if none, logged) */
static int slot_for(ModelInstance *comp, const char *function, void **state) {
    int k = *state != NULL ? slot_of(comp, *state) : -1;
    if (k >= 0) return k;
    for (k = 0; k < MAX_FMU_STATES; k++)
        if (!comp->pool_used[k]) return k;
    fw_log(comp, FW_ERROR, "%s: all %d FMU states of this instance are in use; free some with fmi2FreeFMUstate",
           function, MAX_FMU_STATES);
    return -1;
}

FW_INTERNAL FwStatus fw_get_state(ModelInstance *comp, const char *function, void **FMUstate) {
    int k;
    if (!fw_allowed(comp, FW_GET_STATE, function)) return FW_ERROR;
    if (!fw_not_null(comp, function, FMUstate, "FMUstate")) return FW_ERROR;
    k = slot_for(comp, function, FMUstate);
    if (k < 0) return FW_ERROR;
    if (comp->pool_used[k]) {  /* the master overwrites one of its states */
        model_state_free(comp, k);
        comp->pool_used[k] = 0;
    }
    memcpy(&comp->pool[k], &comp->d, sizeof(Snapshot));
    if (model_state_save(comp, k) != 0) return FW_ERROR;
    comp->pool_used[k] = 1;
    *FMUstate = &comp->pool[k];
    return FW_OK;
}

FW_INTERNAL FwStatus fw_set_state(ModelInstance *comp, const char *function, void *FMUstate) {
    int k;
    if (!fw_allowed(comp, FW_SET_STATE, function)) return FW_ERROR;
    k = slot_of(comp, FMUstate);
    if (k < 0) {
        fw_log(comp, FW_ERROR, "%s: argument FMUstate is not a state of this instance; "
               "the instance keeps its current state", function);
        return FW_ERROR;
    }
    memcpy(&comp->pool_check, &comp->d, sizeof(Snapshot));  /* to undo a restore the back end refuses */
    memcpy(&comp->d, &comp->pool[k], sizeof(Snapshot));
    if (model_state_restore(comp, k) != 0) {
        memcpy(&comp->d, &comp->pool_check, sizeof(Snapshot));
        fw_log(comp, FW_ERROR, "%s: the instance keeps its current state", function);
        return FW_ERROR;
    }
    return FW_OK;
}

FW_INTERNAL FwStatus fw_free_state(ModelInstance *comp, const char *function, void **FMUstate) {
    int k;
    if (!fw_allowed(comp, FW_FREE_STATE, function)) return FW_ERROR;
    if (!fw_not_null(comp, function, FMUstate, "FMUstate")) return FW_ERROR;
    if (*FMUstate == NULL) return FW_OK;
    k = slot_of_argument(comp, function, *FMUstate);
    if (k < 0) return FW_ERROR;
    model_state_free(comp, k);
    comp->pool_used[k] = 0;
    *FMUstate = NULL;
    return FW_OK;
}

static size_t serialized_size(ModelInstance *comp, int k) {
    const unsigned char *data;
    size_t extra;
    model_state_bytes(comp, k, &data, &extra);
    return SERIAL_FIXED + extra;
}

FW_INTERNAL FwStatus fw_serialized_size(ModelInstance *comp, const char *function, void *FMUstate, size_t *size) {
    int k;
    if (!fw_allowed(comp, FW_SERIALIZED_SIZE, function)) return FW_ERROR;
    if (!fw_not_null(comp, function, size, "size")) return FW_ERROR;
    k = slot_of_argument(comp, function, FMUstate);
    if (k < 0) return FW_ERROR;
    *size = serialized_size(comp, k);
    return FW_OK;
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

FW_INTERNAL FwStatus fw_serialize(ModelInstance *comp, const char *function, void *FMUstate, unsigned char *out,
                                    size_t size) {
    const unsigned char *extra;
    unsigned long long checksum, extra_size;
    size_t n, total;
    int k;
    if (!fw_allowed(comp, FW_SERIALIZE, function)) return FW_ERROR;
    if (!fw_not_null(comp, function, out, "serializedState")) return FW_ERROR;
    k = slot_of_argument(comp, function, FMUstate);
    if (k < 0) return FW_ERROR;
    model_state_bytes(comp, k, &extra, &n);
    total = SERIAL_FIXED + n;
    if (size < total) {
        fw_log(comp, FW_ERROR, "%s: argument size = %lu is below the %lu bytes the size function gives",
               function, (unsigned long)size, (unsigned long)total);
        return FW_ERROR;
    }
    write_header(out);
    memcpy(out + HEADER_SIZE, &comp->pool[k], sizeof(Snapshot));
    extra_size = n;
    memcpy(out + HEADER_SIZE + sizeof(Snapshot), &extra_size, 8);
    if (n > 0) memcpy(out + HEADER_SIZE + sizeof(Snapshot) + 8, extra, n);
    checksum = fnv1a(out, total - 8);
    memcpy(out + total - 8, &checksum, 8);
    return FW_OK;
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
    for (k = 0; k < N_BOOLEANS_ALLOC; k++)  /* fmi2GetBoolean would hand the host any other int */
        if ((s->values.b[k] != 0 && s->values.b[k] != 1) || (s->active.b[k] != 0 && s->active.b[k] != 1))
            return "a Boolean value is neither 0 nor 1";
    for (k = 0; k < N_STRINGS; k++)
        if (!terminated_within(s->values.s[k], MAX_STRING_LENGTH) || !terminated_within(s->active.s[k], MAX_STRING_LENGTH))
            return "a String value is not terminated";
    return NULL;
}

FW_INTERNAL FwStatus fw_deserialize(ModelInstance *comp, const char *function, const unsigned char *in,
                                      size_t size, void **FMUstate) {
    unsigned char header[HEADER_SIZE];
    unsigned long long checksum, extra_size = 0;
    const char *problem = NULL;
    int k;
    if (!fw_allowed(comp, FW_DESERIALIZE, function)) return FW_ERROR;
    if (!fw_not_null(comp, function, in, "serializedState") || !fw_not_null(comp, function, FMUstate, "FMUstate"))
        return FW_ERROR;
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
        fw_log(comp, FW_ERROR, "%s: the serialized state is refused: %s; the instance keeps its current state",
               function, problem);
        return FW_ERROR;
    }
    k = slot_for(comp, function, FMUstate);
    if (k < 0) return FW_ERROR;
    if (comp->pool_used[k]) {
        model_state_free(comp, k);
        comp->pool_used[k] = 0;
    }
    if (model_state_load(comp, k, in + HEADER_SIZE + sizeof(Snapshot) + 8, (size_t)extra_size) != 0) {
        fw_log(comp, FW_ERROR, "%s: the serialized state is refused; the instance keeps its current state",
               function);
        return FW_ERROR;
    }
    memcpy(&comp->pool[k], &comp->pool_check, sizeof(Snapshot));
    comp->pool_used[k] = 1;
    *FMUstate = &comp->pool[k];
    return FW_OK;
}

