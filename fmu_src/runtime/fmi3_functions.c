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

/* FwStatus numbers its statuses as fmi3Status does */
static fmi3Status status3(FwStatus status) { return (fmi3Status)status; }

static void sink(const FwHost *host, const char *instance_name, FwStatus status, const char *category,
                 const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)host->logger;
    (void)instance_name;
    logger(host->environment, status3(status), category, message);
}

static const FwFrontEnd FMI3 = {
    3, sink, "instantiationToken", "instantiationToken", "valueReferences", "values",
    {"Float64", "Int32", "Enumeration", "Boolean", "String"},
};

/* a function this FMU does not provide: fmi3Error, with why in the log */
static fmi3Status not_provided(fmi3Instance instance, const char *function, const char *why) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_not_provided(comp, function, why));
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_set_debug_logging(comp, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
}

/* ======================================================================= instances */

/* an instantiation of a kind this FMU is not: refused before any instance exists */
static void refuse_kind(const char *function, fmi3String name, fmi3InstanceEnvironment environment,
                        fmi3LogMessageCallback logger) {
    FwHost host;
    host.logger = (void (*)(void))logger;
    host.environment = environment;
    fw_refuse_instantiation(&FMI3, &host, function, name, "this FMU supports co-simulation only");
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse_kind("fmi3InstantiateModelExchange", instanceName, instanceEnvironment, logMessage);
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
    char resources[4096];
    size_t n;
    FwInstantiation request;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    /* FMI 3.0 gives the resources folder as a path, with a trailing separator */
    if (resourcePath != NULL) {
        snprintf(resources, sizeof resources, "%s", resourcePath);
        n = strlen(resources);
        while (n > 1 && (resources[n - 1] == '/' || resources[n - 1] == '\\')) resources[--n] = '\0';
    }
    request.front = &FMI3;
    request.host.logger = (void (*)(void))logMessage;
    request.host.environment = instanceEnvironment;
    request.function = "fmi3InstantiateCoSimulation";
    request.instance_name = instanceName;
    request.token = instantiationToken;
    request.kind_problem = NULL;
    request.option_problem = eventModeUsed
                             ? "this FMU has no event mode (hasEventMode is false), so eventModeUsed must be false"
                             : nRequiredIntermediateVariables > 0 ? "this FMU provides no intermediate variables"
                             : NULL;
    request.allocate = NULL;
    request.release = NULL;
    request.logging_on = loggingOn;
    request.resources = resourcePath != NULL ? resources : NULL;
    return fw_instantiate(&request);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse_kind("fmi3InstantiateScheduledExecution", instanceName, instanceEnvironment, logMessage);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp != NULL) fw_free_instance(comp);
}

/* ======================================================================= the state machine */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ModelInstance *comp = fw_instance(instance);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (comp == NULL) return fmi3Error;
    return status3(fw_enter_initialization(comp, "fmi3EnterInitializationMode", startTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_exit_initialization(comp, "fmi3ExitInitializationMode"));  /* to step mode */
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterEventMode", "this FMU has no event mode (hasEventMode is false)");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_terminate(comp, "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_reset(comp, "fmi3Reset"));
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_enter_configuration(comp, "fmi3EnterConfigurationMode"));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_exit_configuration(comp, "fmi3ExitConfigurationMode"));
}

/* ======================================================================= get and set */

/* the independent variable time: fmi3GetFloat64 reads it as the FMU's time, fmi3SetFloat64 refuses it */
static FwStatus get_float64(ModelInstance *comp, const char *function, fmi3ValueReference vr, fmi3Float64 *value) {
    if (vr != VR_TIME) return fw_get_real(comp, function, vr, value);
    *value = comp->d.time;
    return FW_OK;
}

static FwStatus set_float64(ModelInstance *comp, const char *function, fmi3ValueReference vr, fmi3Float64 value) {
    if (vr != VR_TIME) return fw_set_real(comp, function, vr, value);
    fw_log(comp, FW_ERROR, "%s: the independent variable time (value reference %u) cannot be set; ignored",
           function, vr);
    return FW_ERROR;
}

/* the Int64 and Boolean getters, through the core's int */
static FwStatus get_int64(ModelInstance *comp, const char *function, fmi3ValueReference vr, fmi3Int64 *value) {
    int x;
    FwStatus status = fw_get_integer(comp, function, vr, TYPE_BIT(TYPE_ENUMERATION), "Int64", &x);
    *value = x;
    return status;
}

static FwStatus get_boolean(ModelInstance *comp, const char *function, fmi3ValueReference vr, fmi3Boolean *value) {
    int x;
    FwStatus status = fw_get_boolean(comp, function, vr, &x);
    *value = x ? fmi3True : fmi3False;
    return status;
}

/* ACCESSOR(Verb, Name, fn, values_parameter, element) defines fmi3<Verb><Name>: fw_begin_access (row fn of the
 * table of allowed states), then for each k the call `element` on vr[k] and values[k]; fmi3Error if any of them
 * failed */
#define ACCESSOR(Verb, Name, fn, values_parameter, element) \
    fmi3Status fmi3##Verb##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                                values_parameter, size_t nValues) { \
        const char *function = "fmi3" #Verb #Name; \
        FwStatus status = FW_OK; \
        size_t k; \
        ModelInstance *comp = fw_instance(instance); \
        if (comp == NULL) return fmi3Error; \
        if (!fw_begin_access(comp, fn, function, vr, nvr, values, nValues)) return fmi3Error; \
        for (k = 0; k < nvr; k++) \
            if (element != FW_OK) status = FW_ERROR; \
        return status3(status); \
    }

ACCESSOR(Get, Float64, FW_GET, fmi3Float64 values[], get_float64(comp, function, vr[k], &values[k]))
ACCESSOR(Get, Int32, FW_GET, fmi3Int32 values[], fw_get_integer(comp, function, vr[k], TYPE_BIT(TYPE_INTEGER),
                                                                "Int32", &values[k]))
ACCESSOR(Get, Int64, FW_GET, fmi3Int64 values[], get_int64(comp, function, vr[k], &values[k]))
ACCESSOR(Get, Boolean, FW_GET, fmi3Boolean values[], get_boolean(comp, function, vr[k], &values[k]))
ACCESSOR(Get, String, FW_GET, fmi3String values[], fw_get_string(comp, function, vr[k], &values[k]))
ACCESSOR(Set, Float64, FW_SET, const fmi3Float64 values[], set_float64(comp, function, vr[k], values[k]))
ACCESSOR(Set, Int32, FW_SET, const fmi3Int32 values[], fw_set_integer(comp, function, vr[k], TYPE_BIT(TYPE_INTEGER),
                                                                      "Int32", values[k]))
ACCESSOR(Set, Int64, FW_SET, const fmi3Int64 values[], fw_set_integer(comp, function, vr[k],
                                                                      TYPE_BIT(TYPE_ENUMERATION), "Int64", values[k]))
ACCESSOR(Set, Boolean, FW_SET, const fmi3Boolean values[], fw_set_boolean(comp, function, vr[k], values[k]))
ACCESSOR(Set, String, FW_SET, const fmi3String values[], fw_set_string(comp, function, vr[k], values[k]))

/* The types this FMU has no variables of: every value reference is an error naming what it is. */
static fmi3Status no_variables_of(fmi3Instance instance, const char *function, const char *type, FwFunction fn,
                                  const fmi3ValueReference vr[], size_t nvr, const void *values, size_t nValues,
                                  void (*clear)(void *values, size_t k)) {
    size_t k;
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    if (!fw_begin_access(comp, fn, function, vr, nvr, values, nValues)) return fmi3Error;
    for (k = 0; k < nvr; k++) {
        fw_no_variable(comp, function, vr[k], type);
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
        return no_variables_of(instance, "fmi3Get" #Name, #Name, FW_GET, vr, nvr, values, nValues, clear_##T); \
    }
#define UNUSED_SETTER(Name, T) \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const T values[], \
                             size_t nValues) { \
        return no_variables_of(instance, "fmi3Set" #Name, #Name, FW_SET, vr, nvr, values, nValues, NULL); \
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
    fmi3Status status = no_variables_of(instance, "fmi3GetBinary", "Binary", FW_GET, vr, nvr, values, nValues, NULL);
    if (values != NULL && valueSizes != NULL && nValues == nvr)
        for (k = 0; k < nvr; k++) { values[k] = NULL; valueSizes[k] = 0; }
    return status;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables_of(instance, "fmi3SetBinary", "Binary", FW_SET, vr, nvr, values, nValues, NULL);
}

/* ======================================================================= dependencies and derivatives */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies",
                        "not provided (providesPerElementDependencies is false; ModelStructure lists the dependencies)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies",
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
        return not_provided(instance, "fmi3Get" #Kind "Derivative", why); \
    }

NO_DERIVATIVE(Directional, "not provided (providesDirectionalDerivatives is false)")
NO_DERIVATIVE(Adjoint, "not provided (providesAdjointDerivatives is false)")

/* ======================================================================= FMU states */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_get_state(comp, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_set_state(comp, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_free_state(comp, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_serialized_size(comp, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_serialize(comp, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ModelInstance *comp = fw_instance(instance);
    if (comp == NULL) return fmi3Error;
    return status3(fw_deserialize(comp, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ======================================================================= clocks and discrete states */

/* NO_CLOCK(Name, unused, ...) defines fmi3<Name>(instance, vr, nvr, ...), a function of clocks with the further
 * parameters ...: fmi3Error with "this FMU has no clocks" in the log; unused voids those further parameters */
#define NO_CLOCK(Name, unused, ...) \
    fmi3Status fmi3##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, __VA_ARGS__) { \
        (void)vr; (void)nvr; unused; \
        return not_provided(instance, "fmi3" #Name, "this FMU has no clocks"); \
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
    return not_provided(instance, "fmi3EvaluateDiscreteStates", "this FMU has no event mode (hasEventMode is false)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return not_provided(instance, "fmi3UpdateDiscreteStates", "this FMU has no event mode (hasEventMode is false)");
}

/* ======================================================================= model exchange (not provided) */

#define ME_ONLY "this FMU is not a model-exchange FMU"

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterContinuousTimeMode", ME_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return not_provided(instance, "fmi3CompletedIntegratorStep", ME_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return not_provided(instance, "fmi3SetTime", ME_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3SetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStateDerivatives", ME_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return not_provided(instance, "fmi3GetEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNominalsOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return not_provided(instance, "fmi3GetNumberOfEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNumberOfContinuousStates", ME_ONLY);
}

/* ======================================================================= co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterStepMode", "this FMU has no event mode: fmi3ExitInitializationMode enters step mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    FwStatus status;
    ModelInstance *comp = fw_instance(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (comp == NULL) return fmi3Error;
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
    return status3(status);
}

/* ======================================================================= scheduled execution (not provided) */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", "this FMU supports co-simulation only");
}
