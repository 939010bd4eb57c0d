/* framework.h: the FMI co-simulation framework of every grindfmu FMU, one core for FMI 2.0 and 3.0.
 *
 * The framework owns everything FMI: the instance, the state machine, the argument
 * checks, the variable store, the FMU states and the logging. framework.c is the
 * version-neutral core; a front end per FMI version turns the standard's functions
 * into calls of it: fmi2_functions.c (FMI 2.0) and fmi3_functions.c (FMI 3.0). Behind
 * it sits one back end, which implements the hooks at the end of this file:
 *   - the native back end (backend_native.c with controller_model.c or plant_model.c):
 *     the C twins, plain C99 models;
 *   - the Python back end (backend_python.c): the models of fmu_src/, run by an
 *     embedded CPython through the slave classes of fmu_src/slaves/.
 * No back end knows which FMI version called it.
 *
 * config.h, generated from the interface spec (fmu_src/interface.py), gives the
 * value references, the store sizes and MODEL_HEADER, the header of the model's
 * own state (ModelData).
 *
 * Discipline of the framework and the native back end: one allocation per
 * instance (at instantiation, with the host's allocateMemory or calloc); the FMU
 * states live in a fixed pool inside it; no global mutable state; no file or OS
 * call in fmi2DoStep (messages go to the host's logger only). The Python back end
 * keeps its own data behind ModelInstance.backend.
 */
#ifndef FRAMEWORK_H
#define FRAMEWORK_H

#include <stddef.h>

/* The core and the back ends speak in the FMI 2.0 types (fmi2Status, fmi2Real, ...), which the
 * front ends convert; FMI 3.0 numbers its statuses the same way. */
#include "fmi2FunctionTypes.h"
#include "config.h"

/* Functions shared between the framework and the model files are hidden, so that
 * two C twins loaded into one process (even with RTLD_GLOBAL) never call each other's. */
#if defined(__GNUC__) && __GNUC__ >= 4
#define FW_INTERNAL __attribute__((visibility("hidden")))
#else
#define FW_INTERNAL
#endif

#ifndef MAX_FMU_STATES
#define MAX_FMU_STATES 16           /* FMU states an instance can hold at once */
#endif
#define MAX_STRING_LENGTH 256       /* longest String value, with its terminating NUL */
#define MESSAGE_LENGTH 4096         /* longest log message (a Python traceback fits) */
#define FAILURE_LENGTH 1024         /* longest failure message an FMU state keeps */
#define INSTANCE_NAME_LENGTH 128    /* longer instance names are truncated */
#define REPR_LENGTH 40              /* buffer for fw_repr */

#include MODEL_HEADER               /* ModelData: the model's own state */

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_ENUMERATION, TYPE_BOOLEAN, TYPE_STRING } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL } Causality;
typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } Variability;

/* One FMI variable, as the interface spec declares it (generated table VARIABLES). */
typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    Variability variability;
    int index;              /* slot in the store of its type */
} VariableInfo;

/* A parameter of a parameter dataclass with its declared bounds (generated). */
typedef struct {
    unsigned vr;
    int has_min;
    double min;
    int has_max;
    double max;
} ParameterBound;

typedef struct {
    const char *name;       /* the dataclass, e.g. "TrackerParams" */
    const ParameterBound *parameters;
    int count;
} ParameterGroup;

/* The values of every variable, by type. */
typedef struct {
    fmi2Real r[N_REALS_ALLOC];
    fmi2Integer i[N_INTEGERS_ALLOC];
    fmi2Boolean b[N_BOOLEANS_ALLOC];
    char s[N_STRINGS_ALLOC][MAX_STRING_LENGTH];
} Values;

/* Everything an FMU state saves: plain data, no pointers, so it serializes by memcpy. */
typedef struct {
    Values values;          /* every variable as the master set it or the model wrote it */
    Values active;          /* the parameters the model runs with (taken over once checked) */
    double time;            /* communication point after the last good step */
    int started;            /* the model was built at exitInitializationMode */
    int failed;             /* initialization (or a step) failed: every step is refused */
    int params_changed;     /* a tunable parameter was set; taken over at the next step */
    char failure[FAILURE_LENGTH];
    ModelData model;
} Snapshot;

typedef enum {
    FW_INSTANTIATED = 1, FW_INITIALIZATION = 2, FW_STEP_COMPLETE = 4, FW_TERMINATED = 8,
    FW_CONFIGURATION = 16   /* FMI 3.0 only */
} FmiState;

struct ModelInstance;
/* A front end's bridge to the host's logger: one finished message, not a format. */
typedef void (*FwSink)(struct ModelInstance *comp, fmi2Status status, const char *category, const char *message);

typedef struct ModelInstance {
    unsigned magic;
    int fmi_version;                        /* 2 or 3: the front end that made the instance */
    char instance_name[INSTANCE_NAME_LENGTH];
    FwSink sink;
    void (*host_logger)(void);              /* the host's logger, called by sink with its own signature */
    void *environment;                      /* the host's environment pointer, passed back to it */
    void (*free_memory)(void *);            /* NULL: allocated with calloc */
    int logging_on;
    unsigned categories;                    /* one bit per log category */
    FmiState state;
    unsigned warned;                        /* warn_once keys (not part of an FMU state) */
    Snapshot d;
    Snapshot pool[MAX_FMU_STATES];          /* the FMU states handed out by fmi2GetFMUstate */
    unsigned char pool_used[MAX_FMU_STATES];
    Snapshot pool_check;                    /* a deserialized state, checked before it is taken */
    char message[MESSAGE_LENGTH];
    char escaped[2 * MESSAGE_LENGTH];       /* scratch of the sink */
    void *backend;                          /* the back end's own data (NULL in the native back end) */
} ModelInstance;

/* Store access by variable name, e.g. VALUE_R(comp, pressure), PARAM_R(comp, kp). */
#define VALUE_R(comp, name) ((comp)->d.values.r[R_##name])
#define VALUE_I(comp, name) ((comp)->d.values.i[I_##name])
#define VALUE_B(comp, name) ((comp)->d.values.b[B_##name])
#define VALUE_S(comp, name) ((comp)->d.values.s[S_##name])
#define PARAM_R(comp, name) ((comp)->d.active.r[R_##name])
#define PARAM_I(comp, name) ((comp)->d.active.i[I_##name])
#define PARAM_B(comp, name) ((comp)->d.active.b[B_##name])

/* ------------------------------------------------------------------ framework services */

/* Log a printf-style message. Errors always reach the host's logger; warnings and
 * information only with logging on and their category enabled. Never writes a file. */
FW_INTERNAL void fw_log(ModelInstance *comp, fmi2Status status, const char *format, ...);

/* fw_log for an error outside fmi2DoStep: also on stderr, so that it is visible with logging off. */
FW_INTERNAL void fw_report_error(ModelInstance *comp, const char *format, ...);

/* Python's repr() of a float (shortest round-trip digits), for messages that read as
 * the Python twin's. Returns buffer. */
FW_INTERNAL const char *fw_repr(double x, char buffer[REPR_LENGTH]);

/* Append a message to a "; "-separated list in out (as Python's "; ".join). */
FW_INTERNAL void fw_append(char *out, size_t size, const char *format, ...);

/* fmu_src.parameters.check_bounds over one parameter group, on the current values:
 * appends one message per parameter that is not finite or outside its bounds; returns their count. */
FW_INTERNAL int fw_check_bounds(const ModelInstance *comp, int group, char *out, size_t size);

/* Copy one parameter group from the current values to the active parameters. */
FW_INTERNAL void fw_apply_group(ModelInstance *comp, int group);

/* SpecSlave.refuse_step: why the step cannot be taken (a step size that is not
 * positive, a non-finite input), or 0 if it can. */
FW_INTERNAL int fw_refuse_step(const ModelInstance *comp, double step_size, char *why, size_t size);

/* SpecSlave.warn_once / clear_warning, with one bit per key. */
FW_INTERNAL void fw_warn_once(ModelInstance *comp, unsigned key, const char *format, ...);
FW_INTERNAL void fw_clear_warning(ModelInstance *comp, unsigned key);

/* SpecSlave.fail: refuse every further step with message; safe outputs; log the error. */
FW_INTERNAL void fw_fail(ModelInstance *comp, const char *message);

/* ------------------------------------------------------------------ the core, for the front ends */

/* NULL or not an instance of this FMU: nothing to log to */
#define CHECK_COMPONENT(c) \
    if ((c) == NULL || ((ModelInstance *)(c))->magic != INSTANCE_MAGIC) return fmi2Error; \
    ModelInstance *comp = (ModelInstance *)(c)
#define INSTANCE_MAGIC 0x47524e44u  /* "GRND" */

#define GET_STATES (FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)
#define SET_STATES (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE)
#define STATE_STATES (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)
#define TYPE_BIT(t) (1u << (t))

/* A new instance with the start values, its back end instantiated; NULL after logging why.
 * allocate/release: the host's memory functions, or NULL for calloc/free. resources: the
 * FMU's resources folder (a path), or NULL. */
FW_INTERNAL ModelInstance *fw_instantiate(const char *instance_name, int fmi_version, FwSink sink,
                                          void (*host_logger)(void), void *environment,
                                          void *(*allocate)(size_t, size_t), void (*release)(void *),
                                          int logging_on, const char *resources);
FW_INTERNAL void fw_free_instance(ModelInstance *comp);
/* log "function is not allowed in state ..." unless the instance is in one of states */
FW_INTERNAL int fw_allowed(ModelInstance *comp, const char *function, unsigned states);
FW_INTERNAL int fw_not_null(ModelInstance *comp, const char *function, const void *pointer, const char *argument);
FW_INTERNAL fmi2Status fw_set_debug_logging(ModelInstance *comp, const char *function, int logging_on,
                                            size_t n_categories, const char *const categories[]);
FW_INTERNAL fmi2Status fw_enter_initialization(ModelInstance *comp, const char *function, double start_time);
FW_INTERNAL fmi2Status fw_exit_initialization(ModelInstance *comp, const char *function);
FW_INTERNAL fmi2Status fw_terminate(ModelInstance *comp, const char *function);
FW_INTERNAL fmi2Status fw_reset(ModelInstance *comp);
FW_INTERNAL fmi2Status fw_do_step(ModelInstance *comp, const char *function, double current_time, double step_size);
/* the variable behind vr if its type is in types (TYPE_BIT masks), else NULL after logging that it
 * is not a `wanted` variable */
FW_INTERNAL const VariableInfo *fw_variable(ModelInstance *comp, const char *function, unsigned vr,
                                            unsigned types, const char *wanted);
/* whether v may be set now (logs why not) */
FW_INTERNAL int fw_settable(ModelInstance *comp, const char *function, const VariableInfo *v, unsigned vr);
/* after a value was set: a parameter set after initialization is taken over at the next step */
FW_INTERNAL void fw_value_set(ModelInstance *comp, const VariableInfo *v);
/* set a String variable, checking its length; fmi2OK or fmi2Error (logged) */
FW_INTERNAL fmi2Status fw_set_string(ModelInstance *comp, const char *function, const VariableInfo *v,
                                     const char *value);
/* FMU states: the pool of the instance */
FW_INTERNAL fmi2Status fw_get_state(ModelInstance *comp, const char *function, void **state);
FW_INTERNAL fmi2Status fw_set_state(ModelInstance *comp, const char *function, void *state);
FW_INTERNAL fmi2Status fw_free_state(ModelInstance *comp, const char *function, void **state);
FW_INTERNAL fmi2Status fw_serialized_size(ModelInstance *comp, const char *function, void *state, size_t *size);
FW_INTERNAL fmi2Status fw_serialize(ModelInstance *comp, const char *function, void *state, unsigned char *out,
                                    size_t size);
FW_INTERNAL fmi2Status fw_deserialize(ModelInstance *comp, const char *function, const unsigned char *in,
                                      size_t size, void **state);
/* log that function is not provided, with why, and return fmi2Error */
FW_INTERNAL fmi2Status fw_not_provided(ModelInstance *comp, const char *function, const char *why);

/* ------------------------------------------------------------------ back-end hooks */

/* Instantiation, after the framework has set the start values: 0, or 1 after logging why.
 * resources: the FMU's resources folder (a path, not a URI), or NULL if the host gave none. */
FW_INTERNAL int model_instantiate(ModelInstance *comp, const char *resources);

/* Freeing, before the instance's memory is released: 0, or 1 if the memory must be kept
 * (leaked) because the back end could not make sure that nothing refers to it any more. */
FW_INTERNAL int model_free(ModelInstance *comp);

/* Reset, after the framework has set the start values: fmi2OK, or fmi2Error after logging why. */
FW_INTERNAL fmi2Status model_reset(ModelInstance *comp);

/* FMU states. The framework copies comp->d (a Snapshot) into pool[slot] and back; a back end
 * whose model state lives outside the Snapshot keeps it beside the slot with these hooks.
 * Each returns 0, or 1 after logging why (the framework then undoes its own part). */
FW_INTERNAL int model_state_save(ModelInstance *comp, int slot);       /* comp->d was copied to pool[slot] */
FW_INTERNAL int model_state_restore(ModelInstance *comp, int slot);    /* pool[slot] was copied to comp->d */
FW_INTERNAL void model_state_free(ModelInstance *comp, int slot);      /* the slot is released */
/* the back end's bytes of a saved state, for serialization (none: size 0) */
FW_INTERNAL void model_state_bytes(ModelInstance *comp, int slot, const unsigned char **data, size_t *size);
/* take over the back end's bytes of a deserialized state for pool[slot], checking them */
FW_INTERNAL int model_state_load(ModelInstance *comp, int slot, const unsigned char *data, size_t size);

/* exitInitializationMode: check the parameters, build the model, compute the initial
 * outputs. Returns 0 on success, else 1 with the reason in why (naming the parameter). */
FW_INTERNAL int model_start(ModelInstance *comp, char *why, size_t size);

/* A tunable parameter changed: check and take over the parameters. 0, or 1 with why. */
FW_INTERNAL int model_apply_params(ModelInstance *comp, char *why, size_t size);

/* One communication step of the model, after the framework's checks. */
FW_INTERNAL fmi2Status model_do_step(ModelInstance *comp, double current_time, double step_size);

/* Put the outputs in their safe state (after a failure). */
FW_INTERNAL void model_safe_outputs(ModelInstance *comp);

#endif
