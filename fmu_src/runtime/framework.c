/* framework.c: the version-neutral core of the FMI framework: instance, state machine, checks, states, logging.
 *
 * The front ends (fmi2_functions.c, fmi3_functions.c) call it; it calls the back end.
 * The rules for values (RELIABILITY.md): inputs may be set at any time;
 * parameters before the end of initialization, tunable ones also later (taken
 * over at the next step); outputs never. A refused call is logged with a message
 * naming the variable and returns fmi2Error. A refused call changes nothing, and
 * the instance stays usable: the next good call continues. The back end (see
 * framework.h) only computes: it never sees an FMI call it should refuse.
 */
#include <math.h>
#include <stdarg.h>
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

/* the names of the variable types in each FMI version's terms */
static const char *const TYPE_NAMES_2[] = {"Real", "Integer", "Enumeration", "Boolean", "String"};
static const char *const TYPE_NAMES_3[] = {"Float64", "Int32", "Enumeration", "Boolean", "String"};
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

static void emit(ModelInstance *comp, fmi2Status status) {
    int category = category_of(status);
    if (comp->host_logger == NULL) return;
    if (status < fmi2Error) {
        if (!comp->logging_on) return;
        if (!(comp->categories & (1u << category)) && !(comp->categories & (1u << CATEGORY_ALL))) return;
    }
    comp->sink(comp, status, CATEGORIES[category], comp->message);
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
    case FW_CONFIGURATION: return "configuration mode";
    }
    return "unknown";
}

FW_INTERNAL int fw_allowed(ModelInstance *comp, const char *function, unsigned states) {
    if (comp->state & states) return 1;
    fw_log(comp, fmi2Error, "%s is not allowed in state %s", function, state_name(comp->state));
    return 0;
}

FW_INTERNAL int fw_not_null(ModelInstance *comp, const char *function, const void *pointer, const char *argument) {
    if (pointer != NULL) return 1;
    fw_log(comp, fmi2Error, "%s: argument %s is NULL", function, argument);
    return 0;
}

FW_INTERNAL fmi2Status fw_not_provided(ModelInstance *comp, const char *function, const char *why) {
    fw_log(comp, fmi2Error, "%s: %s", function, why);
    return fmi2Error;
}

static void release(ModelInstance *comp) {
    void (*free_memory)(void *) = comp->free_memory;
    comp->magic = 0;
    if (free_memory) free_memory(comp);
    else free(comp);
}

FW_INTERNAL ModelInstance *fw_instantiate(const char *instance_name, int fmi_version, FwSink sink,
                                          void (*host_logger)(void), void *environment,
                                          void *(*allocate)(size_t, size_t), void (*release_memory)(void *),
                                          int logging_on, const char *resources) {
    /* the one allocation of the instance: everything below lives inside it */
    ModelInstance *comp = allocate != NULL && release_memory != NULL
                          ? (ModelInstance *)allocate(1, sizeof(ModelInstance))
                          : (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (comp == NULL) {
        fprintf(stderr, "[%s] %s cannot be instantiated: out of memory\n", MODEL_NAME, instance_name);
        return NULL;
    }
    memset(comp, 0, sizeof *comp);
    comp->magic = INSTANCE_MAGIC;
    comp->fmi_version = fmi_version;
    snprintf(comp->instance_name, sizeof comp->instance_name, "%s", instance_name);
    comp->sink = sink;
    comp->host_logger = host_logger;
    comp->environment = environment;
    comp->free_memory = allocate != NULL && release_memory != NULL ? release_memory : NULL;
    comp->logging_on = logging_on;
    comp->categories = ALL_CATEGORIES;
    comp->state = FW_INSTANTIATED;
    set_start_values(comp);
    if (model_instantiate(comp, resources) != 0) {
        release(comp);
        return NULL;
    }
    return comp;
}

FW_INTERNAL void fw_free_instance(ModelInstance *comp) {
    if (model_free(comp) == 0) release(comp);
    else comp->magic = 0;  /* kept, but no longer an instance */
}

FW_INTERNAL fmi2Status fw_set_debug_logging(ModelInstance *comp, const char *function, int logging_on,
                                            size_t n_categories, const char *const categories[]) {
    size_t k;
    int j;
    unsigned mask = 0;
    if (n_categories > 0 && !fw_not_null(comp, function, categories, "categories")) return fmi2Error;
    for (k = 0; k < n_categories; k++) {
        int found = 0;
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] != NULL && strcmp(categories[k], CATEGORIES[j]) == 0) { mask |= 1u << j; found = 1; }
        if (!found) {
            fw_log(comp, fmi2Error, "%s: %s is not a log category of %s; logging unchanged", function,
                   categories[k] ? categories[k] : "NULL", MODEL_NAME);
            return fmi2Error;
        }
    }
    comp->logging_on = logging_on;
    comp->categories = n_categories == 0 ? ALL_CATEGORIES : mask;
    return fmi2OK;
}

FW_INTERNAL fmi2Status fw_enter_initialization(ModelInstance *comp, const char *function, double start_time) {
    if (!fw_allowed(comp, function, FW_INSTANTIATED)) return fmi2Error;
    if (!(start_time - start_time == 0.0)) {
        fw_log(comp, fmi2Error, "%s: startTime is not finite", function);
        return fmi2Error;
    }
    comp->d.time = start_time;
    comp->state = FW_INITIALIZATION;
    return fmi2OK;
}

FW_INTERNAL fmi2Status fw_exit_initialization(ModelInstance *comp, const char *function) {
    char why[MESSAGE_LENGTH] = "";
    if (!fw_allowed(comp, function, FW_INITIALIZATION)) return fmi2Error;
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

FW_INTERNAL fmi2Status fw_terminate(ModelInstance *comp, const char *function) {
    if (!fw_allowed(comp, function, FW_STEP_COMPLETE)) return fmi2Error;
    comp->state = FW_TERMINATED;
    return fmi2OK;
}

FW_INTERNAL fmi2Status fw_reset(ModelInstance *comp) {
    comp->state = FW_INSTANTIATED;
    comp->warned = 0;
    set_start_values(comp);
    return model_reset(comp);
}

FW_INTERNAL fmi2Status fw_do_step(ModelInstance *comp, const char *function, double current_time, double step_size) {
    char t[REPR_LENGTH], why[MESSAGE_LENGTH] = "";
    fmi2Status status;
    if (comp->state & (FW_INSTANTIATED | FW_INITIALIZATION)) {
        fw_log(comp, fmi2Error, "doStep at t = %s refused: exitInitializationMode was not called",
               fw_repr(current_time, t));
        return fmi2Error;
    }
    if (!fw_allowed(comp, function, FW_STEP_COMPLETE)) return fmi2Error;
    if (comp->d.failed || !comp->d.started) {
        fw_log(comp, fmi2Error, "doStep at t = %s refused: %s", fw_repr(current_time, t),
               comp->d.failed ? comp->d.failure : "exitInitializationMode was not called");
        return fmi2Error;
    }
    if (comp->d.params_changed) {
        if (model_apply_params(comp, why, sizeof why) != 0) {  /* refused until the value is fixed */
            fw_log(comp, fmi2Error, "doStep at t = %s: %s", fw_repr(current_time, t), why);
            return fmi2Error;
        }
        comp->d.params_changed = 0;
    }
    status = model_do_step(comp, current_time, step_size);
    if (status == fmi2OK) comp->d.time = current_time + step_size;
    return status;
}

/* ======================================================================= get and set */

FW_INTERNAL const VariableInfo *fw_variable(ModelInstance *comp, const char *function, unsigned vr,
                                            unsigned types, const char *wanted) {
    const char *const *names = comp->fmi_version == 3 ? TYPE_NAMES_3 : TYPE_NAMES_2;
    const VariableInfo *v;
    const char *have;
    if (vr >= NUMBER_OF_VARIABLES) {
        fw_log(comp, fmi2Error, "%s: value reference %u is not a variable of %s", function, vr, MODEL_NAME);
        return NULL;
    }
    v = &VARIABLES[vr];
    if (!(types & TYPE_BIT(v->type))) {
        have = names[v->type];
        fw_log(comp, fmi2Error, "%s: variable %s (value reference %u) is a%s %s, not a%s %s variable",
               function, v->name, vr, strchr("AEIO", have[0]) ? "n" : "", have,
               strchr("AEIO", wanted[0]) ? "n" : "", wanted);
        return NULL;
    }
    return v;
}

FW_INTERNAL int fw_settable(ModelInstance *comp, const char *function, const VariableInfo *v, unsigned vr) {
    if (v->causality == CAUSALITY_INPUT) return 1;
    if (v->causality != CAUSALITY_PARAMETER) {
        fw_log(comp, fmi2Error, "%s: %s %s (value reference %u) cannot be set; ignored", function,
               CAUSALITY_NAMES[v->causality], v->name, vr);
        return 0;
    }
    if (v->variability != VARIABILITY_TUNABLE && !(comp->state & (FW_INSTANTIATED | FW_INITIALIZATION | FW_CONFIGURATION))) {
        fw_log(comp, fmi2Error, "%s: %s parameter %s (value reference %u) cannot be set after initialization; ignored",
               function, VARIABILITY_NAMES[v->variability], v->name, vr);
        return 0;
    }
    return 1;
}

FW_INTERNAL void fw_value_set(ModelInstance *comp, const VariableInfo *v) {
    if (v->causality == CAUSALITY_PARAMETER && comp->d.started) comp->d.params_changed = 1;
}

FW_INTERNAL fmi2Status fw_set_string(ModelInstance *comp, const char *function, const VariableInfo *v,
                                     const char *value) {
    if (value == NULL) {
        fw_log(comp, fmi2Error, "%s: the value of %s is NULL; ignored", function, v->name);
        return fmi2Error;
    }
    if (strlen(value) >= MAX_STRING_LENGTH) {
        fw_log(comp, fmi2Error, "%s: the value of %s is longer than %d characters; ignored", function, v->name,
               MAX_STRING_LENGTH - 1);
        return fmi2Error;
    }
    snprintf(comp->d.values.s[v->index], MAX_STRING_LENGTH, "%s", value);
    fw_value_set(comp, v);
    return fmi2OK;
}

/* ======================================================================= FMU states */

/* index of a state of this instance's pool, or -1 */
static int slot_of(const ModelInstance *comp, const void *state) {
    const Snapshot *s = (const Snapshot *)state;
    ptrdiff_t k;
    if (s < comp->pool || s >= comp->pool + MAX_FMU_STATES) return -1;
    k = s - comp->pool;
    if ((const void *)&comp->pool[k] != state || !comp->pool_used[k]) return -1;
    return (int)k;
}

/* index of the state FMUstate of this instance's pool, or -1 after logging that it is not one */
static int slot_of_argument(ModelInstance *comp, const char *function, const void *FMUstate) {
    int k = slot_of(comp, FMUstate);
    if (k < 0) fw_log(comp, fmi2Error, "%s: argument FMUstate is not a state of this instance", function);
    return k;
}

/* a slot for an FMU state: *state if it is one of ours, else a free one (-1 if none, logged) */
static int slot_for(ModelInstance *comp, const char *function, void **state) {
    int k = *state != NULL ? slot_of(comp, *state) : -1;
    if (k >= 0) return k;
    for (k = 0; k < MAX_FMU_STATES; k++)
        if (!comp->pool_used[k]) return k;
    fw_log(comp, fmi2Error, "%s: all %d FMU states of this instance are in use; free some with fmi2FreeFMUstate",
           function, MAX_FMU_STATES);
    return -1;
}

FW_INTERNAL fmi2Status fw_get_state(ModelInstance *comp, const char *function, void **FMUstate) {
    int k;
    if (!fw_allowed(comp, function, STATE_STATES)) return fmi2Error;
    if (!fw_not_null(comp, function, FMUstate, "FMUstate")) return fmi2Error;
    k = slot_for(comp, function, FMUstate);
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

FW_INTERNAL fmi2Status fw_set_state(ModelInstance *comp, const char *function, void *FMUstate) {
    int k;
    if (!fw_allowed(comp, function, STATE_STATES)) return fmi2Error;
    k = slot_of(comp, FMUstate);
    if (k < 0) {
        fw_log(comp, fmi2Error, "%s: argument FMUstate is not a state of this instance; "
               "the instance keeps its current state", function);
        return fmi2Error;
    }
    memcpy(&comp->pool_check, &comp->d, sizeof(Snapshot));  /* to undo a restore the back end refuses */
    memcpy(&comp->d, &comp->pool[k], sizeof(Snapshot));
    if (model_state_restore(comp, k) != 0) {
        memcpy(&comp->d, &comp->pool_check, sizeof(Snapshot));
        fw_log(comp, fmi2Error, "%s: the instance keeps its current state", function);
        return fmi2Error;
    }
    return fmi2OK;
}

FW_INTERNAL fmi2Status fw_free_state(ModelInstance *comp, const char *function, void **FMUstate) {
    int k;
    if (!fw_not_null(comp, function, FMUstate, "FMUstate")) return fmi2Error;
    if (*FMUstate == NULL) return fmi2OK;
    k = slot_of_argument(comp, function, *FMUstate);
    if (k < 0) return fmi2Error;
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

FW_INTERNAL fmi2Status fw_serialized_size(ModelInstance *comp, const char *function, void *FMUstate, size_t *size) {
    int k;
    if (!fw_not_null(comp, function, size, "size")) return fmi2Error;
    k = slot_of_argument(comp, function, FMUstate);
    if (k < 0) return fmi2Error;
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

FW_INTERNAL fmi2Status fw_serialize(ModelInstance *comp, const char *function, void *FMUstate, unsigned char *out,
                                    size_t size) {
    const unsigned char *extra;
    unsigned long long checksum, extra_size;
    size_t n, total;
    int k;
    if (!fw_not_null(comp, function, out, "serializedState")) return fmi2Error;
    k = slot_of_argument(comp, function, FMUstate);
    if (k < 0) return fmi2Error;
    model_state_bytes(comp, k, &extra, &n);
    total = SERIAL_FIXED + n;
    if (size < total) {
        fw_log(comp, fmi2Error, "%s: argument size = %lu is below the %lu bytes the size function gives",
               function, (unsigned long)size, (unsigned long)total);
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

FW_INTERNAL fmi2Status fw_deserialize(ModelInstance *comp, const char *function, const unsigned char *in,
                                      size_t size, void **FMUstate) {
    unsigned char header[HEADER_SIZE];
    unsigned long long checksum, extra_size = 0;
    const char *problem = NULL;
    int k;
    if (!fw_allowed(comp, function, STATE_STATES)) return fmi2Error;
    if (!fw_not_null(comp, function, in, "serializedState") || !fw_not_null(comp, function, FMUstate, "FMUstate"))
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
        fw_log(comp, fmi2Error, "%s: the serialized state is refused: %s; the instance keeps its current state",
               function, problem);
        return fmi2Error;
    }
    k = slot_for(comp, function, FMUstate);
    if (k < 0) return fmi2Error;
    if (comp->pool_used[k]) {
        model_state_free(comp, k);
        comp->pool_used[k] = 0;
    }
    if (model_state_load(comp, k, in + HEADER_SIZE + sizeof(Snapshot) + 8, (size_t)extra_size) != 0) {
        fw_log(comp, fmi2Error, "%s: the serialized state is refused; the instance keeps its current state",
               function);
        return fmi2Error;
    }
    memcpy(&comp->pool[k], &comp->pool_check, sizeof(Snapshot));
    comp->pool_used[k] = 1;
    *FMUstate = &comp->pool[k];
    return fmi2OK;
}

