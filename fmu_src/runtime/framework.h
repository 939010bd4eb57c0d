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
 *     embedded CPython through the slave classes of fmu_src/<model>/slave.py.
 * The core speaks its own types (FwStatus, double, int). What differs between the
 * versions is data: the front end's FwFrontEnd (the names of types and arguments, the
 * logger's signature) and the table of allowed states in framework.c. No back end
 * knows which FMI version called it. README.md beside this file says where a new FMI
 * function goes.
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

/* The statuses of the core, numbered as both FMI 2.0 and FMI 3.0 number theirs. */
typedef enum { FW_OK = 0, FW_WARNING = 1, FW_DISCARD = 2, FW_ERROR = 3, FW_FATAL = 4 } FwStatus;

#include MODEL_HEADER               /* ModelData: the model's own state */

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_ENUMERATION, TYPE_BOOLEAN, TYPE_STRING } VariableType;
#define N_VARIABLE_TYPES 5
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL } Causality;
typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } Variability;
#define TYPE_BIT(t) (1u << (t))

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

/* The values of every variable, by type: Real as double, Integer and Enumeration as int,
 * Boolean as int (0 or 1), String as NUL-terminated bytes. */
typedef struct {
    double r[N_REALS_ALLOC];
    int i[N_INTEGERS_ALLOC];
    int b[N_BOOLEANS_ALLOC];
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

/* The functions of the core that a front end calls, one row each in the table of allowed
 * states (ALLOWED in framework.c). A function the FMU does not provide has no row: it
 * fails in every state (fw_not_provided). */
typedef enum {
    FW_SET_DEBUG_LOGGING, FW_SETUP_EXPERIMENT, FW_ENTER_CONFIGURATION, FW_EXIT_CONFIGURATION,
    FW_ENTER_INITIALIZATION, FW_EXIT_INITIALIZATION, FW_TERMINATE, FW_RESET, FW_GET, FW_SET, FW_DO_STEP,
    FW_GET_STATE, FW_SET_STATE, FW_FREE_STATE, FW_SERIALIZED_SIZE, FW_SERIALIZE, FW_DESERIALIZE, FW_GET_STATUS,
    FW_N_FUNCTIONS
} FwFunction;

/* The host's logger, as a front end got it: called only by that front end's sink, with its own signature. */
typedef struct {
    void (*logger)(void);   /* NULL: the host gave none */
    void *environment;      /* the host's environment pointer, passed back to it */
} FwHost;

/* A front end's bridge to the host's logger: one finished message, not a format. */
typedef void (*FwSink)(const FwHost *host, const char *instance_name, FwStatus status, const char *category,
                       const char *message);

/* What the core needs to know of an FMI version: the front end describes itself once. */
typedef struct {
    int version;                                /* 2 or 3: the column of the table of allowed states */
    FwSink sink;
    const char *token_argument;                 /* the instantiation's argument: fmuGUID, instantiationToken */
    const char *token_name;                     /* what the model description calls it: GUID, instantiationToken */
    const char *vr_argument;                    /* the getters' and setters' arguments */
    const char *values_argument;
    const char *type_names[N_VARIABLE_TYPES];   /* VariableType in this version's terms */
} FwFrontEnd;

typedef struct ModelInstance {
    unsigned magic;
    const FwFrontEnd *front;                /* the front end that made the instance */
    char instance_name[INSTANCE_NAME_LENGTH];
    FwHost host;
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
FW_INTERNAL void fw_log(ModelInstance *comp, FwStatus status, const char *format, ...);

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

#define INSTANCE_MAGIC 0x47524e44u  /* "GRND" */

/* The instance behind a host's handle, or NULL if it is none (NULL, freed, or not of this FMU):
 * every FMI function but the instantiation starts with it, and returns an error on NULL. */
FW_INTERNAL ModelInstance *fw_instance(void *handle);

/* An instantiation, as a front end received it. */
typedef struct {
    const FwFrontEnd *front;
    FwHost host;
    const char *function;           /* the FMI function, for the messages */
    const char *instance_name;
    const char *token;              /* the GUID or instantiationToken the host passed */
    const char *kind_problem;       /* why this FMU is not the kind of instance asked for, or NULL */
    const char *option_problem;     /* an option this FMU does not have that was asked for, or NULL */
    void *(*allocate)(size_t, size_t);  /* the host's memory functions, or NULL for calloc/free */
    void (*release)(void *);
    int logging_on;
    const char *resources;          /* the FMU's resources folder (a path), or NULL */
} FwInstantiation;

/* A new instance with the start values, its back end instantiated; NULL after logging why
 * (the name, the kind, the token and the options are checked, in this order). */
FW_INTERNAL ModelInstance *fw_instantiate(const FwInstantiation *request);
/* Refuse an instantiation before any instance exists: log "<name> cannot be instantiated:
 * <function>: <problem>" to the host's logger (if any) and to stderr. */
FW_INTERNAL void fw_refuse_instantiation(const FwFrontEnd *front, const FwHost *host, const char *function,
                                         const char *instance_name, const char *problem);
FW_INTERNAL void fw_free_instance(ModelInstance *comp);
/* 1 if the table of allowed states lets `function` (row fn) run in the instance's state; else 0,
 * after logging "function is not allowed in state ..." */
FW_INTERNAL int fw_allowed(ModelInstance *comp, FwFunction fn, const char *function);
FW_INTERNAL int fw_not_null(ModelInstance *comp, const char *function, const void *pointer, const char *argument);
FW_INTERNAL FwStatus fw_set_debug_logging(ModelInstance *comp, const char *function, int logging_on,
                                          size_t n_categories, const char *const categories[]);
FW_INTERNAL FwStatus fw_setup_experiment(ModelInstance *comp, const char *function, double start_time);
FW_INTERNAL FwStatus fw_enter_configuration(ModelInstance *comp, const char *function);
FW_INTERNAL FwStatus fw_exit_configuration(ModelInstance *comp, const char *function);
FW_INTERNAL FwStatus fw_enter_initialization(ModelInstance *comp, const char *function, double start_time);
FW_INTERNAL FwStatus fw_exit_initialization(ModelInstance *comp, const char *function);
FW_INTERNAL FwStatus fw_terminate(ModelInstance *comp, const char *function);
FW_INTERNAL FwStatus fw_reset(ModelInstance *comp, const char *function);
FW_INTERNAL FwStatus fw_do_step(ModelInstance *comp, const char *function, double current_time, double step_size);

/* Getters and setters. fw_begin_access is their common start (fn: FW_GET or FW_SET): 1 if the
 * function may go on to its n_vr elements, 0 after logging why not (state, NULL arrays,
 * n_values != n_vr). Then each element is one call below: the variable behind vr must be of the
 * type asked for (types: TYPE_BIT mask, wanted: its name) and, for a setter, settable now; else
 * FW_ERROR, logged (a getter then gives NaN, 0, false or ""). */
FW_INTERNAL int fw_begin_access(ModelInstance *comp, FwFunction fn, const char *function, const void *vr,
                                size_t n_vr, const void *values, size_t n_values);
FW_INTERNAL FwStatus fw_get_real(ModelInstance *comp, const char *function, unsigned vr, double *value);
FW_INTERNAL FwStatus fw_get_integer(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted, int *value);
FW_INTERNAL FwStatus fw_get_boolean(ModelInstance *comp, const char *function, unsigned vr, int *value);
FW_INTERNAL FwStatus fw_get_string(ModelInstance *comp, const char *function, unsigned vr, const char **value);
FW_INTERNAL FwStatus fw_set_real(ModelInstance *comp, const char *function, unsigned vr, double value);
/* a value outside the int store's range is refused */
FW_INTERNAL FwStatus fw_set_integer(ModelInstance *comp, const char *function, unsigned vr, unsigned types,
                                    const char *wanted, long long value);
FW_INTERNAL FwStatus fw_set_boolean(ModelInstance *comp, const char *function, unsigned vr, int value);
/* a NULL value or one longer than MAX_STRING_LENGTH - 1 is refused */
FW_INTERNAL FwStatus fw_set_string(ModelInstance *comp, const char *function, unsigned vr, const char *value);
/* log what the variable behind vr is, for a type this FMU has no variables of (FMI 3.0's Float32, ...) */
FW_INTERNAL void fw_no_variable(ModelInstance *comp, const char *function, unsigned vr, const char *wanted);

/* FMU states: the pool of the instance */
FW_INTERNAL FwStatus fw_get_state(ModelInstance *comp, const char *function, void **state);
FW_INTERNAL FwStatus fw_set_state(ModelInstance *comp, const char *function, void *state);
FW_INTERNAL FwStatus fw_free_state(ModelInstance *comp, const char *function, void **state);
FW_INTERNAL FwStatus fw_serialized_size(ModelInstance *comp, const char *function, void *state, size_t *size);
FW_INTERNAL FwStatus fw_serialize(ModelInstance *comp, const char *function, void *state, unsigned char *out,
                                  size_t size);
FW_INTERNAL FwStatus fw_deserialize(ModelInstance *comp, const char *function, const unsigned char *in,
                                    size_t size, void **state);
/* log that function is not provided, with why, and return FW_ERROR */
FW_INTERNAL FwStatus fw_not_provided(ModelInstance *comp, const char *function, const char *why);

/* ------------------------------------------------------------------ back-end hooks */

/* Instantiation, after the framework has set the start values: 0, or 1 after logging why.
 * resources: the FMU's resources folder (a path, not a URI), or NULL if the host gave none. */
FW_INTERNAL int model_instantiate(ModelInstance *comp, const char *resources);

/* Freeing, before the instance's memory is released: 0, or 1 if the memory must be kept
 * (leaked) because the back end could not make sure that nothing refers to it any more. */
FW_INTERNAL int model_free(ModelInstance *comp);

/* NULL if the back end can still run the instance, else why not (the Python back end: the host
 * finalized the interpreter). Then every function but Terminate and FreeInstance is refused with
 * that message; FreeInstance still calls model_free, which must not need what is gone. */
FW_INTERNAL const char *model_unavailable(ModelInstance *comp);

/* Reset, after the framework has set the start values: FW_OK, or FW_ERROR after logging why. */
FW_INTERNAL FwStatus model_reset(ModelInstance *comp);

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
FW_INTERNAL FwStatus model_do_step(ModelInstance *comp, double current_time, double step_size);

/* Put the outputs in their safe state (after a failure). */
FW_INTERNAL void model_safe_outputs(ModelInstance *comp);

#endif
