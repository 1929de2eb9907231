/*
 * FMI 3.0 runtime of the FMUs exported by afsmc_blocks (Model Exchange and Co-Simulation in one binary).
 *
 * Generic plumbing only: no model equation is written here. The model comes from "model.h", the same header
 * the FMI 2.0 runtime uses (the contract is in fmus/README.md), through afsmc_runtime.h.
 *
 * Every variable is a Float64; value references are indices in r[], and N_REAL is the independent variable
 * (time). Model Exchange has no events: the FMU is in Event Mode after initialization, fmi3UpdateDiscreteStates
 * reports nothing to do, and Continuous-Time Mode follows. Co-Simulation has no Event Mode either: fmi3DoStep
 * integrates with the classical RK4 on substeps no longer than the parameter rk4_step. Inputs are held over the
 * step unless the importer passed an intermediateUpdate callback: then the FMU calls it before every RK4 stage
 * with intermediateVariableSetRequested, and the importer may set the inputs for that time
 * (providesIntermediateUpdate; the inputs have intermediateUpdate="true"). That is how a master feeds
 * interpolated inputs in FMI 3.0, which has no fmi2SetRealInputDerivatives.
 *
 * Not provided (the functions exist and return fmi3Error with a message): variable types other than Float64
 * (with values to get or set), clocks, Scheduled Execution, configuration mode, dependency and derivative
 * queries, output derivatives.
 */

#include <stdarg.h>
#include <stdlib.h>

#include "fmi3Functions.h"

#include "afsmc_runtime.h"

#define VR_TIME N_REAL

typedef struct {
    Snapshot s;
    int co_simulation;
    int in_intermediate_update; /* inside the importer's intermediateUpdate callback (inputs may be set) */
    fmi3Boolean logging;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    fmi3IntermediateUpdateCallback intermediate_update;
    char instance_name[128];
} Instance;

static void logf_(Instance *inst, fmi3Status status, const char *format, ...) {
    char message[512];
    va_list args;
    if (!inst || !inst->log_message) return;
    if (status == fmi3OK && !inst->logging) return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->log_message(inst->environment, status, status == fmi3OK ? "logEvents" : "logStatusError", message);
}

static fmi3Status fail(Instance *inst, const char *function, const char *why) {
    logf_(inst, fmi3Error, "%s: %s", function, why);
    return fmi3Error;
}

static fmi3Status not_provided(fmi3Instance instance, const char *function) {
    return instance ? fail((Instance *)instance, function, "not provided by this FMU") : fmi3Error;
}

static fmi3Status evaluate_checked(Instance *inst, const char *function) {
    char why[256];
    if (snapshot_check(&inst->s, inst->s.time, why, sizeof why) == 0) return fmi3OK;
    return fail(inst, function, why);
}

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!instance) return fmi3Error;
    ((Instance *)instance)->logging = loggingOn;
    return fmi3OK;
}

static Instance *instantiate(fmi3String instanceName, fmi3String instantiationToken, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                             int co_simulation, const char *function) {
    Instance probe, *inst;
    memset(&probe, 0, sizeof probe);
    probe.environment = instanceEnvironment;
    probe.log_message = logMessage;
    snprintf(probe.instance_name, sizeof probe.instance_name, "%s", instanceName ? instanceName : "");
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        logf_(&probe, fmi3Error, "%s: instantiationToken mismatch (GUID): the binary is %s, the caller expects %s",
              function, MODEL_GUID, instantiationToken ? instantiationToken : "(null)");
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    *inst = probe;
    inst->co_simulation = co_simulation;
    inst->logging = loggingOn;
    snapshot_start(&inst->s);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 0,
                       "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *inst;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    if (eventModeUsed) {
        Instance probe;
        memset(&probe, 0, sizeof probe);
        probe.environment = instanceEnvironment;
        probe.log_message = logMessage;
        logf_(&probe, fmi3Error, "fmi3InstantiateCoSimulation: this FMU has no Event Mode (hasEventMode=false)");
        return NULL;
    }
    inst = instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 1,
                       "fmi3InstantiateCoSimulation");
    if (inst) inst->intermediate_update = intermediateUpdate;
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *inst = (Instance *)instance;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!inst) return fmi3Error;
    if (inst->s.phase != PHASE_INSTANTIATED) return fail(inst, "fmi3EnterInitializationMode", "not instantiated");
    inst->s.time = startTime;
    inst->s.phase = PHASE_INITIALIZATION;
    inst->s.dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    if (inst->s.phase != PHASE_INITIALIZATION) return fail(inst, "fmi3ExitInitializationMode", "not initializing");
    snapshot_refresh(&inst->s);
    inst->s.phase = PHASE_RUNNING; /* Event Mode (ME) or Step Mode (CS) */
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    inst->s.phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    snapshot_start(&inst->s);
    return fmi3OK;
}

/* ------------------------------------------------------------------ getting and setting values */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst) return fmi3Error;
    if (nValues != nValueReferences) return fail(inst, "fmi3GetFloat64", "every variable is a scalar: nValues must be "
                                                 "nValueReferences");
    for (k = 0; k < nValueReferences; k++)
        if (valueReferences[k] > VR_TIME) return fail(inst, "fmi3GetFloat64", "unknown value reference");
    if (nValueReferences) snapshot_refresh(&inst->s);
    for (k = 0; k < nValueReferences; k++)
        values[k] = valueReferences[k] == VR_TIME ? inst->s.time : inst->s.r[valueReferences[k]];
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    const char *why;
    if (!inst) return fmi3Error;
    if (nValues != nValueReferences) return fail(inst, "fmi3SetFloat64", "every variable is a scalar: nValues must be "
                                                 "nValueReferences");
    for (k = 0; k < nValueReferences; k++) {
        why = snapshot_refuses(&inst->s, valueReferences[k]);
        if (!why && inst->in_intermediate_update && CAUSALITY[valueReferences[k]] != VAR_INPUT)
            why = "cannot be set in Intermediate Update Mode (only inputs can)";
        if (why) {
            logf_(inst, fmi3Error, "fmi3SetFloat64: %s %s",
                  valueReferences[k] < N_REAL ? NAMES[valueReferences[k]] : "", why);
            return fmi3Error;
        }
    }
    for (k = 0; k < nValueReferences; k++) inst->s.r[valueReferences[k]] = values[k];
    if (nValueReferences) inst->s.dirty = 1;
    return fmi3OK;
}

static fmi3Status no_values(fmi3Instance instance, const char *function, size_t nValueReferences) {
    if (!instance) return fmi3Error;
    return nValueReferences ? fail((Instance *)instance, function, "this FMU has only Float64 variables") : fmi3OK;
}

#define NO_GET(Name, Type)                                                                                          \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],                      \
                             size_t nValueReferences, Type values[], size_t nValues) {                               \
        (void)valueReferences;                                                                                       \
        (void)values;                                                                                                \
        (void)nValues;                                                                                               \
        return no_values(instance, "fmi3Get" #Name, nValueReferences);                                               \
    }
#define NO_SET(Name, Type)                                                                                          \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[],                      \
                             size_t nValueReferences, const Type values[], size_t nValues) {                         \
        (void)valueReferences;                                                                                       \
        (void)values;                                                                                                \
        (void)nValues;                                                                                               \
        return no_values(instance, "fmi3Set" #Name, nValueReferences);                                               \
    }

NO_GET(Float32, fmi3Float32)
NO_GET(Int8, fmi3Int8)
NO_GET(UInt8, fmi3UInt8)
NO_GET(Int16, fmi3Int16)
NO_GET(UInt16, fmi3UInt16)
NO_GET(Int32, fmi3Int32)
NO_GET(UInt32, fmi3UInt32)
NO_GET(Int64, fmi3Int64)
NO_GET(UInt64, fmi3UInt64)
NO_GET(Boolean, fmi3Boolean)
NO_GET(String, fmi3String)
NO_SET(Float32, fmi3Float32)
NO_SET(Int8, fmi3Int8)
NO_SET(UInt8, fmi3UInt8)
NO_SET(Int16, fmi3Int16)
NO_SET(UInt16, fmi3UInt16)
NO_SET(Int32, fmi3Int32)
NO_SET(UInt32, fmi3UInt32)
NO_SET(Int64, fmi3Int64)
NO_SET(UInt64, fmi3UInt64)
NO_SET(Boolean, fmi3Boolean)
NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_values(instance, "fmi3GetBinary", nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_values(instance, "fmi3SetBinary", nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences;
    (void)values;
    return no_values(instance, "fmi3GetClock", nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences;
    (void)values;
    return no_values(instance, "fmi3SetClock", nValueReferences);
}

/* ------------------------------------------------------------------ dependencies, FMU state, derivatives */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies");
}

/* FMU state: a plain copy of the snapshot (no pointers inside, so it serializes as bytes) */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *inst = (Instance *)instance;
    if (!inst || !FMUState) return fmi3Error;
    if (!*FMUState) *FMUState = calloc(1, sizeof(Snapshot));
    if (!*FMUState) return fail(inst, "fmi3GetFMUState", "out of memory");
    memcpy(*FMUState, &inst->s, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *inst = (Instance *)instance;
    if (!inst || !FMUState) return fmi3Error;
    memcpy(&inst->s, FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState;
    if (!instance || !size) return fmi3Error;
    *size = sizeof(Snapshot) + sizeof(MODEL_GUID);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    Instance *inst = (Instance *)instance;
    if (!inst || !FMUState) return fmi3Error;
    if (size != sizeof(Snapshot) + sizeof(MODEL_GUID)) return fail(inst, "fmi3SerializeFMUState", "wrong size");
    memcpy(serializedState, MODEL_GUID, sizeof(MODEL_GUID));
    memcpy(serializedState + sizeof(MODEL_GUID), FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    Instance *inst = (Instance *)instance;
    if (!inst || !FMUState) return fmi3Error;
    if (size != sizeof(Snapshot) + sizeof(MODEL_GUID) || memcmp(serializedState, MODEL_GUID, sizeof(MODEL_GUID)))
        return fail(inst, "fmi3DeserializeFMUState", "the bytes are not a state of this FMU");
    if (!*FMUState) *FMUState = calloc(1, sizeof(Snapshot));
    if (!*FMUState) return fail(inst, "fmi3DeserializeFMUState", "out of memory");
    memcpy(*FMUState, serializedState + sizeof(MODEL_GUID), sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative (providesDirectionalDerivatives=false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative (providesAdjointDerivatives=false)");
}

/* ------------------------------------------------------------------ configuration mode, clocks, events */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode (no structural parameters)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3ExitConfigurationMode (no structural parameters)");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal (no clocks)");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction (no clocks)");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal (no clocks)");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction (no clocks)");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal (no clocks)");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction (no clocks)");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal (no clocks)");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction (no clocks)");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    if (!instance || !discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return fmi3Error;
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!instance || !enterEventMode || !terminateSimulation) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    if (!instance) return fmi3Error;
    ((Instance *)instance)->s.time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst) return fmi3Error;
    if (nContinuousStates != N_STATES) return fail(inst, "fmi3SetContinuousStates", "wrong number of states");
    if (inst->s.phase != PHASE_RUNNING) return fail(inst, "fmi3SetContinuousStates", "initialize the FMU first");
    for (k = 0; k < nContinuousStates; k++) inst->s.r[STATE_VR[k]] = continuousStates[k];
    inst->s.dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    Instance *inst = (Instance *)instance;
    size_t k;
    fmi3Status status;
    if (!inst) return fmi3Error;
    if (nContinuousStates != N_STATES)
        return fail(inst, "fmi3GetContinuousStateDerivatives", "wrong number of states");
    status = evaluate_checked(inst, "fmi3GetContinuousStateDerivatives");
    for (k = 0; k < nContinuousStates; k++) derivatives[k] = inst->s.r[DERIVATIVE_VR[k]];
    return status;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators;
    if (!instance) return fmi3Error;
    return nEventIndicators ? fail((Instance *)instance, "fmi3GetEventIndicators", "this FMU has no event indicators")
                            : fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst) return fmi3Error;
    if (nContinuousStates != N_STATES) return fail(inst, "fmi3GetContinuousStates", "wrong number of states");
    snapshot_refresh(&inst->s);
    for (k = 0; k < nContinuousStates; k++) continuousStates[k] = inst->s.r[STATE_VR[k]];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    size_t k;
    if (!instance) return fmi3Error;
    if (nContinuousStates != N_STATES)
        return fail((Instance *)instance, "fmi3GetNominalsOfContinuousStates", "wrong number of states");
    for (k = 0; k < nContinuousStates; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (!instance || !nEventIndicators) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (!instance || !nContinuousStates) return fmi3Error;
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder=0)");
}

/* the inputs at each RK4 stage: held, or whatever the importer sets from its intermediateUpdate callback */
static int intermediate_inputs(Snapshot *s, void *context, double tau) {
    Instance *inst = (Instance *)context;
    fmi3Boolean early = fmi3False;
    fmi3Float64 early_time = 0.0;
    (void)s;
    if (!inst->intermediate_update) return 0;
    inst->in_intermediate_update = 1;
    inst->intermediate_update(inst->environment, inst->s.time + tau, fmi3True, fmi3False, fmi3False, fmi3False,
                              &early, &early_time);
    inst->in_intermediate_update = 0;
    return 0;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = (Instance *)instance;
    char why[256];
    double failed_at;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || !eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) return fmi3Error;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = currentCommunicationPoint;
    if (!inst->co_simulation) return fail(inst, "fmi3DoStep", "instantiated for Model Exchange");
    if (inst->s.phase != PHASE_RUNNING) return fail(inst, "fmi3DoStep", "initialize the FMU first");
    inst->s.time = currentCommunicationPoint;
    if (snapshot_advance(&inst->s, communicationStepSize, intermediate_inputs, inst, why, sizeof why, &failed_at)) {
        inst->s.phase = PHASE_ERROR;
        *lastSuccessfulTime = failed_at;
        logf_(inst, fmi3Error, "fmi3DoStep: failed in the substep from t = %g: %s", failed_at, why);
        return fmi3Error;
    }
    *lastSuccessfulTime = inst->s.time;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Scheduled Execution */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition (no Scheduled Execution)");
}
