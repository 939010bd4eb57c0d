/* fmi3_functions.c: the FMI 3.0 front end of the framework (co-simulation).
 *
 * Every function of the FMI 3.0 API is here. The co-simulation ones call the core
 * (framework.c), as the FMI 2.0 front end does, so both versions step the same back
 * end with the same checks and give the same numbers. Everything this FMU does not
 * have (model exchange, scheduled execution, event mode, clocks, directional
 * derivatives, arrays, and the variable types Float32, [U]Int8/16/32/64 other than the
 * Int64 of enumerations, Binary) returns fmi3Error with a log message that says so,
 * or NULL for an instantiation: never an abort.
 *
 * The mapping of the framework's types: Real = Float64, Integer = Int32, Enumeration
 * = Int64 (as FMI 3.0 accesses enumerations), Boolean = Boolean, String = String.
 * FMI 3.0 also wants an independent variable: `time`, value reference
 * NUMBER_OF_VARIABLES (after the spec's), which fmi3GetFloat64 reads as the FMU's time.
 *
 * The state machine is the standard's for co-simulation without event mode:
 * Instantiated -> (fmi3EnterConfigurationMode <-> fmi3ExitConfigurationMode) ->
 * fmi3EnterInitializationMode -> InitializationMode -> fmi3ExitInitializationMode ->
 * StepMode -> fmi3Terminate -> Terminated; fmi3Reset returns to Instantiated from
 * any state. The FMU has no structural parameters, so nothing can be set in
 * configuration mode.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"
#include "framework.h"

#define VR_TIME NUMBER_OF_VARIABLES  /* the independent variable (modeldescription/fmi3.py) */
#define GET_STATES_3 (FW_INSTANTIATED | FW_CONFIGURATION | FW_INITIALIZATION | FW_STEP_COMPLETE | FW_TERMINATED)
#define SET_STATES_3 (FW_INSTANTIATED | FW_INITIALIZATION | FW_STEP_COMPLETE)

static void sink(ModelInstance *comp, fmi2Status status, const char *category, const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)comp->host_logger;
    logger(comp->environment, (fmi3Status)status, category, message);
}

#define CHECK_INSTANCE(i) \
    if ((i) == NULL || ((ModelInstance *)(i))->magic != INSTANCE_MAGIC) return fmi3Error; \
    ModelInstance *comp = (ModelInstance *)(i)

/* a function this FMU does not provide: fmi3Error, with why in the log */
#define NOT_PROVIDED(instance, function, why) \
    CHECK_INSTANCE(instance); \
    return (fmi3Status)fw_not_provided(comp, function, why)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_set_debug_logging(comp, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

/* ======================================================================= instances */

static void refuse_instance(const char *function, fmi3String name, fmi3InstanceEnvironment environment,
                            fmi3LogMessageCallback logger, const char *problem) {
    char text[512];
    snprintf(text, sizeof text, "%s cannot be instantiated: %s: %s", name ? name : "?", function, problem);
    if (logger != NULL) logger(environment, fmi3Error, "logStatusError", text);
    fprintf(stderr, "[%s] %s\n", MODEL_NAME, text);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse_instance("fmi3InstantiateModelExchange", instanceName, instanceEnvironment, logMessage,
                    "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    const char *problem = NULL;
    char resources[4096];
    size_t n;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (instanceName == NULL || instanceName[0] == '\0') problem = "argument instanceName is NULL or empty";
    else if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0)
        problem = "argument instantiationToken does not match the instantiationToken of this FMU " MODEL_GUID;
    else if (eventModeUsed) problem = "this FMU has no event mode (hasEventMode is false), so eventModeUsed must be false";
    else if (nRequiredIntermediateVariables > 0) problem = "this FMU provides no intermediate variables";
    if (problem != NULL) {
        refuse_instance("fmi3InstantiateCoSimulation", instanceName, instanceEnvironment, logMessage, problem);
        return NULL;
    }
    /* FMI 3.0 gives the resources folder as a path, with a trailing separator */
    if (resourcePath != NULL) {
        snprintf(resources, sizeof resources, "%s", resourcePath);
        n = strlen(resources);
        while (n > 1 && resources[n - 1] == '/') resources[--n] = '\0';
    }
    return fw_instantiate(instanceName, 3, sink, (void (*)(void))logMessage, instanceEnvironment, NULL, NULL,
                          loggingOn, resourcePath != NULL ? resources : NULL);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse_instance("fmi3InstantiateScheduledExecution", instanceName, instanceEnvironment, logMessage,
                    "this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    ModelInstance *comp = (ModelInstance *)instance;
    if (comp == NULL || comp->magic != INSTANCE_MAGIC) return;
    fw_free_instance(comp);
}

/* ======================================================================= the state machine */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CHECK_INSTANCE(instance);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi3Status)fw_enter_initialization(comp, "fmi3EnterInitializationMode", startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_exit_initialization(comp, "fmi3ExitInitializationMode");  /* to step mode */
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterEventMode", "this FMU has no event mode (hasEventMode is false)");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_terminate(comp, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_reset(comp);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    CHECK_INSTANCE(instance);
    if (comp->state == FW_STEP_COMPLETE)
        return (fmi3Status)fw_not_provided(comp, "fmi3EnterConfigurationMode",
                                           "this FMU has no tunable structural parameters to reconfigure");
    if (!fw_allowed(comp, "fmi3EnterConfigurationMode", FW_INSTANTIATED)) return fmi3Error;
    comp->state = FW_CONFIGURATION;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    CHECK_INSTANCE(instance);
    if (!fw_allowed(comp, "fmi3ExitConfigurationMode", FW_CONFIGURATION)) return fmi3Error;
    comp->state = FW_INSTANTIATED;
    return fmi3OK;
}

/* ======================================================================= get and set */

/* the checks every getter and setter starts with */
static int begin_access(ModelInstance *comp, const char *function, unsigned states, const fmi3ValueReference *vr,
                        size_t nvr, const void *values, size_t n_values) {
    if (!fw_allowed(comp, function, states)) return 0;
    if (nvr == 0) return 1;
    if (!fw_not_null(comp, function, vr, "valueReferences") || !fw_not_null(comp, function, values, "values"))
        return 0;
    if (n_values != nvr) {
        fw_log(comp, fmi2Error, "%s: nValues = %lu but nValueReferences = %lu; this FMU has no arrays",
               function, (unsigned long)n_values, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* the independent variable time, tried before the variables of the spec: fmi3GetFloat64 reads it as the FMU's
 * time, fmi3SetFloat64 refuses it; the other types have no such variable (NO_TIME) */
#define TIME_READ if (vr[k] == VR_TIME) { values[k] = comp->d.time; continue; }
#define TIME_REFUSED \
    if (vr[k] == VR_TIME) { \
        fw_log(comp, fmi2Error, "fmi3SetFloat64: the independent variable time (value reference %u) cannot be " \
               "set; ignored", vr[k]); \
        status = fmi3Error; \
        continue; \
    }
#define NO_TIME

/* ACCESSOR(Verb, Name, values_parameter, states, type, time, element) defines fmi3<Verb><Name>, a getter or setter:
 * the checks of begin_access, then for each k `time`, then v = the variable behind vr[k] if it is of the store type
 * `type` (else NULL, logged), then the statement `element`, which sets status to fmi3Error on a failure */
#define ACCESSOR(Verb, Name, values_parameter, states, type, time, element) \
    fmi3Status fmi3##Verb##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                                values_parameter, size_t nValues) { \
        size_t k; \
        fmi3Status status = fmi3OK; \
        CHECK_INSTANCE(instance); \
        if (!begin_access(comp, "fmi3" #Verb #Name, states, vr, nvr, values, nValues)) return fmi3Error; \
        for (k = 0; k < nvr; k++) { \
            const VariableInfo *v; \
            time \
            v = fw_variable(comp, "fmi3" #Verb #Name, vr[k], TYPE_BIT(type), #Name); \
            element; \
        } \
        return status; \
    }

/* GETTER(Name, T, type, fallback, read, time) defines fmi3Get<Name>: values[k] = read, an expression of v; or
 * fallback where v is NULL */
#define GETTER(Name, T, type, fallback, read, time) \
    ACCESSOR(Get, Name, T values[], GET_STATES_3, type, time, \
             if (v == NULL) { values[k] = fallback; status = fmi3Error; continue; } values[k] = read)

/* SETTER(Name, T, type, store, time) defines fmi3Set<Name>: store(comp, function, v, values[k]) puts the value
 * into v (fmi2OK, or fmi2Error logged) if v may be set now (fw_settable, which logs why not) */
#define SETTER(Name, T, type, store, time) \
    ACCESSOR(Set, Name, const T values[], SET_STATES_3, type, time, \
             if (v == NULL || !fw_settable(comp, "fmi3Set" #Name, v, vr[k]) \
                 || store(comp, "fmi3Set" #Name, v, values[k]) != fmi2OK) status = fmi3Error)

/* the stores of SETTER: a value into the store of v, then fw_value_set */
static fmi2Status set_real(ModelInstance *comp, const char *function, const VariableInfo *v, double value) {
    (void)function;
    comp->d.values.r[v->index] = value;
    fw_value_set(comp, v);
    return fmi2OK;
}

/* an Int32 or Int64 value into the int store, refusing what does not fit */
static fmi2Status set_integer(ModelInstance *comp, const char *function, const VariableInfo *v, long long value) {
    if (value < -2147483647LL - 1 || value > 2147483647LL) {
        fw_log(comp, fmi2Error, "%s: %lld is out of range for %s; ignored", function, value, v->name);
        return fmi2Error;
    }
    comp->d.values.i[v->index] = (int)value;
    fw_value_set(comp, v);
    return fmi2OK;
}

static fmi2Status set_boolean(ModelInstance *comp, const char *function, const VariableInfo *v, fmi3Boolean value) {
    (void)function;
    comp->d.values.b[v->index] = value ? fmi2True : fmi2False;
    fw_value_set(comp, v);
    return fmi2OK;
}

GETTER(Float64, fmi3Float64, TYPE_REAL, NAN, comp->d.values.r[v->index], TIME_READ)
GETTER(Int32, fmi3Int32, TYPE_INTEGER, 0, comp->d.values.i[v->index], NO_TIME)
GETTER(Int64, fmi3Int64, TYPE_ENUMERATION, 0, comp->d.values.i[v->index], NO_TIME)
GETTER(Boolean, fmi3Boolean, TYPE_BOOLEAN, fmi3False, comp->d.values.b[v->index] ? fmi3True : fmi3False, NO_TIME)
GETTER(String, fmi3String, TYPE_STRING, "", comp->d.values.s[v->index], NO_TIME)
SETTER(Float64, fmi3Float64, TYPE_REAL, set_real, TIME_REFUSED)
SETTER(Int32, fmi3Int32, TYPE_INTEGER, set_integer, NO_TIME)
SETTER(Int64, fmi3Int64, TYPE_ENUMERATION, set_integer, NO_TIME)
SETTER(Boolean, fmi3Boolean, TYPE_BOOLEAN, set_boolean, NO_TIME)
SETTER(String, fmi3String, TYPE_STRING, fw_set_string, NO_TIME)

/* The types this FMU has no variables of: every value reference is an error naming what it is. */
static fmi3Status no_variables_of(fmi3Instance instance, const char *function, const char *type, unsigned states,
                                  const fmi3ValueReference vr[], size_t nvr, const void *values, size_t nValues,
                                  void (*clear)(void *values, size_t k)) {
    size_t k;
    CHECK_INSTANCE(instance);
    if (!begin_access(comp, function, states, vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; k++) {
        fw_variable(comp, function, vr[k], 0u, type);  /* logs what vr[k] is instead */
        if (clear != NULL) clear((void *)values, k);
    }
    return nvr > 0 ? fmi3Error : fmi3OK;
}

#define CLEAR(T) static void clear_##T(void *values, size_t k) { ((T *)values)[k] = 0; }
CLEAR(fmi3Float32)
CLEAR(fmi3Int8)
CLEAR(fmi3UInt8)
CLEAR(fmi3Int16)
CLEAR(fmi3UInt16)
CLEAR(fmi3UInt32)
CLEAR(fmi3UInt64)

#define UNUSED_GETTER(Name, T) \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], \
                             size_t nValues) { \
        return no_variables_of(instance, "fmi3Get" #Name, #Name, GET_STATES_3, vr, nvr, values, nValues, clear_##T); \
    }
#define UNUSED_SETTER(Name, T) \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const T values[], \
                             size_t nValues) { \
        return no_variables_of(instance, "fmi3Set" #Name, #Name, SET_STATES_3, vr, nvr, values, nValues, NULL); \
    }
UNUSED_GETTER(Float32, fmi3Float32)
UNUSED_GETTER(Int8, fmi3Int8)
UNUSED_GETTER(UInt8, fmi3UInt8)
UNUSED_GETTER(Int16, fmi3Int16)
UNUSED_GETTER(UInt16, fmi3UInt16)
UNUSED_GETTER(UInt32, fmi3UInt32)
UNUSED_GETTER(UInt64, fmi3UInt64)
UNUSED_SETTER(Float32, fmi3Float32)
UNUSED_SETTER(Int8, fmi3Int8)
UNUSED_SETTER(UInt8, fmi3UInt8)
UNUSED_SETTER(Int16, fmi3Int16)
UNUSED_SETTER(UInt16, fmi3UInt16)
UNUSED_SETTER(UInt32, fmi3UInt32)
UNUSED_SETTER(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    size_t k;
    fmi3Status status = no_variables_of(instance, "fmi3GetBinary", "Binary", GET_STATES_3, vr, nvr, values,
                                        nValues, NULL);
    if (values != NULL && valueSizes != NULL && nValues == nvr)
        for (k = 0; k < nvr; k++) { values[k] = NULL; valueSizes[k] = 0; }
    return status;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables_of(instance, "fmi3SetBinary", "Binary", SET_STATES_3, vr, nvr, values, nValues, NULL);
}

/* ======================================================================= dependencies and derivatives */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    NOT_PROVIDED(instance, "fmi3GetNumberOfVariableDependencies",
                 "not provided (providesPerElementDependencies is false; ModelStructure lists the dependencies)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    NOT_PROVIDED(instance, "fmi3GetVariableDependencies",
                 "not provided (providesPerElementDependencies is false; ModelStructure lists the dependencies)");
}

/* NO_DERIVATIVE(Kind, why) defines fmi3Get<Kind>Derivative, a derivative this FMU does not provide: fmi3Error with
 * why in the log */
#define NO_DERIVATIVE(Kind, why) \
    fmi3Status fmi3Get##Kind##Derivative(fmi3Instance instance, const fmi3ValueReference unknowns[], \
                                         size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, \
                                         const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], \
                                         size_t nSensitivity) { \
        (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; \
        (void)nSensitivity; \
        NOT_PROVIDED(instance, "fmi3Get" #Kind "Derivative", why); \
    }

NO_DERIVATIVE(Directional, "not provided (providesDirectionalDerivatives is false)")
NO_DERIVATIVE(Adjoint, "not provided (providesAdjointDerivatives is false)")

/* ======================================================================= FMU states */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_get_state(comp, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_set_state(comp, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_free_state(comp, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_serialized_size(comp, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_serialize(comp, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    CHECK_INSTANCE(instance);
    return (fmi3Status)fw_deserialize(comp, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ======================================================================= clocks and discrete states */

/* NO_CLOCK(Name, unused, ...) defines fmi3<Name>(instance, vr, nvr, ...), a function of clocks with the further
 * parameters ...: fmi3Error with "this FMU has no clocks" in the log; unused voids those further parameters */
#define NO_CLOCK(Name, unused, ...) \
    fmi3Status fmi3##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, __VA_ARGS__) { \
        (void)vr; (void)nvr; unused; \
        NOT_PROVIDED(instance, "fmi3" #Name, "this FMU has no clocks"); \
    }

NO_CLOCK(GetClock, (void)values, fmi3Clock values[])
NO_CLOCK(SetClock, (void)values, const fmi3Clock values[])
NO_CLOCK(GetIntervalDecimal, (void)intervals; (void)qualifiers,
         fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
NO_CLOCK(GetIntervalFraction, (void)counters; (void)resolutions; (void)qualifiers,
         fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCK(GetShiftDecimal, (void)shifts, fmi3Float64 shifts[])
NO_CLOCK(GetShiftFraction, (void)counters; (void)resolutions, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NO_CLOCK(SetIntervalDecimal, (void)intervals, const fmi3Float64 intervals[])
NO_CLOCK(SetIntervalFraction, (void)counters; (void)resolutions,
         const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NO_CLOCK(SetShiftDecimal, (void)shifts, const fmi3Float64 shifts[])
NO_CLOCK(SetShiftFraction, (void)counters; (void)resolutions,
         const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EvaluateDiscreteStates", "this FMU has no event mode (hasEventMode is false)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    NOT_PROVIDED(instance, "fmi3UpdateDiscreteStates", "this FMU has no event mode (hasEventMode is false)");
}

/* ======================================================================= model exchange (not provided) */

#define ME_ONLY "this FMU is not a model-exchange FMU"

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterContinuousTimeMode", ME_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    NOT_PROVIDED(instance, "fmi3CompletedIntegratorStep", ME_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    NOT_PROVIDED(instance, "fmi3SetTime", ME_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    NOT_PROVIDED(instance, "fmi3SetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    NOT_PROVIDED(instance, "fmi3GetContinuousStateDerivatives", ME_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    NOT_PROVIDED(instance, "fmi3GetEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    NOT_PROVIDED(instance, "fmi3GetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    NOT_PROVIDED(instance, "fmi3GetNominalsOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    NOT_PROVIDED(instance, "fmi3GetNumberOfEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    NOT_PROVIDED(instance, "fmi3GetNumberOfContinuousStates", ME_ONLY);
}

/* ======================================================================= co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterStepMode", "this FMU has no event mode: fmi3ExitInitializationMode enters step mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    NOT_PROVIDED(instance, "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    fmi2Status status;
    CHECK_INSTANCE(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fw_not_null(comp, "fmi3DoStep", eventHandlingNeeded, "eventHandlingNeeded")
        || !fw_not_null(comp, "fmi3DoStep", terminateSimulation, "terminateSimulation")
        || !fw_not_null(comp, "fmi3DoStep", earlyReturn, "earlyReturn")
        || !fw_not_null(comp, "fmi3DoStep", lastSuccessfulTime, "lastSuccessfulTime"))
        return fmi3Error;
    status = fw_do_step(comp, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = comp->d.time;
    return (fmi3Status)status;
}

/* ======================================================================= scheduled execution (not provided) */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    NOT_PROVIDED(instance, "fmi3ActivateModelPartition", "this FMU supports co-simulation only");
}
