/*
 * FMI 2.0 runtime of the FMUs exported by afsmc_blocks (Model Exchange and Co-Simulation in one binary).
 *
 * Generic plumbing only: no model equation is written here. The model comes from "model.h", which
 * afsmc_blocks.fmi generates from the symbolic definitions (the contract is in fmus/README.md), through
 * afsmc_runtime.h, the part of the runtime shared with fmi3_template.c.
 *
 * Co-Simulation: fmi2DoStep integrates with the classical RK4 on substeps no longer than the parameter
 * rk4_step. Inputs are held over the step, or extrapolated linearly when the master gave their first
 * derivatives with fmi2SetRealInputDerivatives (canInterpolateInputs); those derivatives apply to the next
 * fmi2DoStep only, after which the inputs hold their extrapolated end-of-step values.
 */

#include <stdarg.h>
#include <stdlib.h>

#include "fmi2Functions.h"

#include "afsmc_runtime.h"

typedef struct {
    Snapshot s;
    fmi2Type type;
    fmi2Boolean logging;
    const fmi2CallbackFunctions *callbacks;
    char instance_name[128];
} Instance;

static void logf_(Instance *inst, fmi2Status status, const char *category, const char *format, ...) {
    char message[512];
    va_list args;
    if (!inst || !inst->callbacks || !inst->callbacks->logger) return;
    if (status == fmi2OK && !inst->logging) return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    /* pass the formatted text as an argument: the message may contain '%' */
    inst->callbacks->logger(inst->callbacks->componentEnvironment, inst->instance_name, status, category, "%s",
                            message);
}

static fmi2Status fail(Instance *inst, const char *function, const char *why) {
    logf_(inst, fmi2Error, "logStatusError", "%s: %s", function, why);
    return fmi2Error;
}

/* evaluate and check (afsmc_runtime.h); a failure is logged */
static fmi2Status evaluate_checked(Instance *inst, const char *function) {
    char why[256];
    if (snapshot_check(&inst->s, inst->s.time, why, sizeof why) == 0) return fmi2OK;
    logf_(inst, fmi2Error, "logStatusError", "%s: %s", function, why);
    return fmi2Error;
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    Instance probe;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&probe, 0, sizeof probe);
    probe.callbacks = functions;
    snprintf(probe.instance_name, sizeof probe.instance_name, "%s", instanceName ? instanceName : "");
    if (!functions || !functions->logger) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        logf_(&probe, fmi2Error, "logStatusError", "fmi2Instantiate: GUID mismatch: the binary is %s, the caller "
              "expects %s", MODEL_GUID, fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        logf_(&probe, fmi2Error, "logStatusError", "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    *inst = probe;
    inst->type = fmuType;
    inst->logging = loggingOn;
    snapshot_start(&inst->s);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!inst) return fmi2Error;
    if (inst->s.phase != PHASE_INSTANTIATED) return fail(inst, "fmi2SetupExperiment", "call it before initialization");
    inst->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (inst->s.phase != PHASE_INSTANTIATED) return fail(inst, "fmi2EnterInitializationMode", "not instantiated");
    inst->s.phase = PHASE_INITIALIZATION;
    inst->s.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (inst->s.phase != PHASE_INITIALIZATION) return fail(inst, "fmi2ExitInitializationMode", "not initializing");
    snapshot_refresh(&inst->s);
    inst->s.phase = PHASE_RUNNING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    inst->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    snapshot_start(&inst->s);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!inst) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (vr[k] >= N_REAL) return fail(inst, "fmi2GetReal", "unknown value reference");
    if (nvr) snapshot_refresh(&inst->s);
    for (k = 0; k < nvr; k++) value[k] = inst->s.r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    const char *why;
    if (!inst) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        why = snapshot_refuses(&inst->s, vr[k]);
        if (why) {
            logf_(inst, fmi2Error, "logStatusError", "fmi2SetReal: %s %s", vr[k] < N_REAL ? NAMES[vr[k]] : "", why);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; k++) inst->s.r[vr[k]] = value[k];
    if (nvr) inst->s.dirty = 1;
    return fmi2OK;
}

static fmi2Status no_values(Instance *inst, const char *function, size_t nvr) {
    if (!inst) return fmi2Error;
    return nvr ? fail(inst, function, "this FMU has only Real variables") : fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2GetInteger", nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2GetBoolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2GetString", nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2SetInteger", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2SetBoolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_values((Instance *)c, "fmi2SetString", nvr);
}

/* FMU state: a plain copy of the snapshot (no pointers inside, so it serializes as bytes) */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!inst || !FMUstate) return fmi2Error;
    if (!*FMUstate) *FMUstate = calloc(1, sizeof(Snapshot));
    if (!*FMUstate) return fail(inst, "fmi2GetFMUstate", "out of memory");
    memcpy(*FMUstate, &inst->s, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    if (!inst || !FMUstate) return fmi2Error;
    memcpy(&inst->s, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!c || !size) return fmi2Error;
    *size = sizeof(Snapshot) + sizeof(MODEL_GUID);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *inst = (Instance *)c;
    if (!inst || !FMUstate) return fmi2Error;
    if (size != sizeof(Snapshot) + sizeof(MODEL_GUID)) return fail(inst, "fmi2SerializeFMUstate", "wrong size");
    memcpy(serializedState, MODEL_GUID, sizeof(MODEL_GUID));
    memcpy(serializedState + sizeof(MODEL_GUID), FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!inst || !FMUstate) return fmi2Error;
    if (size != sizeof(Snapshot) + sizeof(MODEL_GUID) || memcmp(serializedState, MODEL_GUID, sizeof(MODEL_GUID)))
        return fail(inst, "fmi2DeSerializeFMUstate", "the bytes are not a state of this FMU");
    if (!*FMUstate) *FMUstate = calloc(1, sizeof(Snapshot));
    if (!*FMUstate) return fail(inst, "fmi2DeSerializeFMUstate", "out of memory");
    memcpy(*FMUstate, serializedState + sizeof(MODEL_GUID), sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)c, "fmi2GetDirectionalDerivative", "not provided (providesDirectionalDerivative=false)");
}

/* ------------------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    if (!c || !eventInfo) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    if (!c) return fmi2Error;
    ((Instance *)c)->s.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!inst) return fmi2Error;
    if (nx != N_STATES) return fail(inst, "fmi2SetContinuousStates", "wrong number of states");
    if (inst->s.phase != PHASE_RUNNING) return fail(inst, "fmi2SetContinuousStates", "initialize the FMU first");
    for (k = 0; k < nx; k++) inst->s.r[STATE_VR[k]] = x[k];
    inst->s.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    Instance *inst = (Instance *)c;
    size_t k;
    fmi2Status status;
    if (!inst) return fmi2Error;
    if (nx != N_STATES) return fail(inst, "fmi2GetDerivatives", "wrong number of states");
    status = evaluate_checked(inst, "fmi2GetDerivatives");
    for (k = 0; k < nx; k++) derivatives[k] = inst->s.r[DERIVATIVE_VR[k]];
    return status;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    if (!c) return fmi2Error;
    return ni ? fail((Instance *)c, "fmi2GetEventIndicators", "this FMU has no event indicators") : fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!inst) return fmi2Error;
    if (nx != N_STATES) return fail(inst, "fmi2GetContinuousStates", "wrong number of states");
    snapshot_refresh(&inst->s);
    for (k = 0; k < nx; k++) x[k] = inst->s.r[STATE_VR[k]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t k;
    if (!c) return fmi2Error;
    if (nx != N_STATES) return fail((Instance *)c, "fmi2GetNominalsOfContinuousStates", "wrong number of states");
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!inst) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= N_REAL || CAUSALITY[vr[k]] != VAR_INPUT)
            return fail(inst, "fmi2SetRealInputDerivatives", "not an input");
        if (order[k] != 1) return fail(inst, "fmi2SetRealInputDerivatives", "only first derivatives are used");
    }
    for (k = 0; k < nvr; k++) inst->s.input_derivative[vr[k]] = value[k];
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)c, "fmi2GetRealOutputDerivatives", "not provided (maxOutputDerivativeOrder=0)");
}

/* inputs over the step: their step-start values u0, extrapolated with the derivatives the master gave */
typedef struct {
    fmi2Real u0[N_INPUTS + 1];
} Extrapolation;

static int extrapolate(Snapshot *s, void *context, double tau) {
    const Extrapolation *e = (const Extrapolation *)context;
    int k;
    for (k = 0; k < N_INPUTS; k++) s->r[INPUT_VR[k]] = e->u0[k] + s->input_derivative[INPUT_VR[k]] * tau;
    return 0;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    Extrapolation e;
    char why[256];
    double failed_at;
    int k;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi2Error;
    if (inst->type != fmi2CoSimulation) return fail(inst, "fmi2DoStep", "instantiated for Model Exchange");
    if (inst->s.phase != PHASE_RUNNING) return fail(inst, "fmi2DoStep", "initialize the FMU first");
    for (k = 0; k < N_INPUTS; k++) e.u0[k] = inst->s.r[INPUT_VR[k]];
    inst->s.time = currentCommunicationPoint;
    if (snapshot_advance(&inst->s, communicationStepSize, extrapolate, &e, why, sizeof why, &failed_at) != 0) {
        inst->s.phase = PHASE_ERROR;
        logf_(inst, fmi2Error, "logStatusError", "fmi2DoStep: failed in the substep from t = %g: %s", failed_at, why);
        return fmi2Error;
    }
    extrapolate(&inst->s, &e, communicationStepSize); /* the inputs hold their end-of-step values */
    for (k = 0; k < N_INPUTS; k++) inst->s.input_derivative[INPUT_VR[k]] = 0.0;
    inst->s.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((Instance *)c, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (!inst || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}
