/*
 * fmi2_glue.c - the FMI 2.0 API (Model Exchange and Co-Simulation) of every nnpid-cosim FMU.
 *
 * Hand-written and model-independent: a thin layer over glue_core.c. FMI 2.0 value
 * references are the slots of the generated table (model_variables.h); Enumerations are
 * set and read as Integers. The model itself is in <model>_model.c.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "glue_core.h"

typedef struct {
    fmi2CallbackFunctions cb;
} Host2;

/* the logger is printf-like: pass the formatted text with every '%' doubled */
static void double_percent(const char *raw, char *msg, size_t n) {
    size_t i, j = 0;
    for (i = 0; raw[i] != '\0' && j + 2 < n; i++) {
        if (raw[i] == '%') msg[j++] = '%';
        msg[j++] = raw[i];
    }
    msg[j] = '\0';
}

static void emit2(Instance *s, Status status, const char *category, const char *message) {
    Host2 *h = (Host2 *)s->host;
    char msg[2048];
    if (h == NULL || h->cb.logger == NULL) return;
    double_percent(message, msg, sizeof msg);
    h->cb.logger(h->cb.componentEnvironment, s->name, (fmi2Status)status, category, msg);
}

static void log_early(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...)
    M_PRINTF(3, 4);
static void log_early(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...) {
    char raw[1024], msg[2048];
    va_list ap;
    if (cb == NULL || cb->logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    double_percent(raw, msg, sizeof msg);
    cb->logger(cb->componentEnvironment, name != NULL ? name : M_MODEL_IDENTIFIER, fmi2Error,
               "logStatusError", msg);
}

#define S ((Instance *)c)

static int interface_is(Instance *s, const char *function, Interface type) {
    if (s == NULL) return 0;
    if (s->type == type) return 1;
    fail(s, "%s is a %s function but the instance is %s", function,
         type == IF_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation",
         s->type == IF_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation");
    return 0;
}

/* ------------------------------------------------------------------ common functions */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[]) {
    return (fmi2Status)core_set_debug_logging(S, "fmi2SetDebugLogging", loggingOn, nCategories,
                                              categories);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *s;
    Host2 *host;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        log_early(functions, instanceName,
                  "fmi2Instantiate: the allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_early(functions, instanceName, "fmi2Instantiate: instanceName must be a non-empty "
                  "string");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, M_GUID) != 0) {
        log_early(functions, instanceName,
                  "fmi2Instantiate: wrong GUID \"%s\": this binary is %s with GUID %s (the "
                  "modelDescription.xml does not belong to this binary)",
                  fmuGUID != NULL ? fmuGUID : "(null)", M_MODEL_IDENTIFIER, M_GUID);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(fmuType == fmi2ModelExchange && M_HAS_MODEL_EXCHANGE)) {
        log_early(functions, instanceName, "fmi2Instantiate: fmuType %d is not offered by %s",
                  (int)fmuType, M_MODEL_IDENTIFIER);
        return NULL;
    }
    host = (Host2 *)functions->allocateMemory(1, sizeof(Host2));
    if (host == NULL) return NULL;
    host->cb = *functions;
    s = core_instantiate(instanceName,
                         fmuType == fmi2ModelExchange ? IF_MODEL_EXCHANGE : IF_CO_SIMULATION,
                         functions->allocateMemory, functions->freeMemory, emit2, host,
                         loggingOn ? 1 : 0);
    if (s == NULL) {
        functions->freeMemory(host);
        return NULL;
    }
    trace(s, "fmi2Instantiate(%s, %s)", instanceName,
          fmuType == fmi2ModelExchange ? "ModelExchange" : "CoSimulation");
    return s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    Instance *s = S;
    void *host;
    void (*release)(void *);
    if (s == NULL) return;
    trace(s, "fmi2FreeInstance");
    host = s->host;
    release = s->release;
    core_free(s);
    release(host);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *s = S;
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(s, "fmi2SetupExperiment", MODE_INSTANTIATED)) return fmi2Error;
    trace(s, "fmi2SetupExperiment(startTime=%.17g)", startTime);
    if (!isfinite(startTime)) return (fmi2Status)fail(s, "fmi2SetupExperiment: startTime is "
                                                      "not finite");
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return (fmi2Status)fail(s, "fmi2SetupExperiment: stopTime %.17g is before startTime "
                                "%.17g", stopTime, startTime);
    }
    s->d.time = startTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return (fmi2Status)core_enter_initialization(S, "fmi2EnterInitializationMode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)core_exit_initialization(S, "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *s = S;
    if (!allowed(s, "fmi2Terminate", MODES_RUNNING)) return fmi2Error;
    trace(s, "fmi2Terminate");
    s->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c) {
    Instance *s = S;
    if (!allowed(s, "fmi2Reset", MODES_ANY)) return fmi2Error;
    trace(s, "fmi2Reset");
    core_reset(s);
    return fmi2OK;
}

/* ------------------------------------------------------------------ getters and setters */

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[]) {
    Instance *s = S;
    size_t k;
    if (!allowed(s, "fmi2GetReal", MODES_ANY)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return (fmi2Status)fail(s, "fmi2GetReal: NULL "
                                                                          "array");
    for (k = 0; k < nvr; k++) {
        if (core_get_real(s, "fmi2GetReal", vr[k], &value[k]) != ST_OK) return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {
    Instance *s = S;
    size_t k;
    if (!allowed(s, "fmi2SetReal", MODES_SETUP | MODES_RUNNING)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return (fmi2Status)fail(s, "fmi2SetReal: NULL "
                                                                          "array");
    for (k = 0; k < nvr; k++) {  /* check every value first: a refused call stores nothing */
        if (core_check_real(s, "fmi2SetReal", vr[k], value[k]) != ST_OK) return fmi2Error;
    }
    for (k = 0; k < nvr; k++) core_store_real(s, vr[k], value[k]);
    if (nvr > 0) core_after_set(s);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Integer value[]) {
    Instance *s = S;
    size_t k;
    if (!allowed(s, "fmi2GetInteger", MODES_ANY)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        return (fmi2Status)fail(s, "fmi2GetInteger: NULL array");
    }
    for (k = 0; k < nvr; k++) {
        if (core_get_integer(s, "fmi2GetInteger", vr[k], &value[k]) != ST_OK) return fmi2Error;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Integer value[]) {
    Instance *s = S;
    size_t k;
    if (!allowed(s, "fmi2SetInteger", MODES_SETUP | MODES_RUNNING)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        return (fmi2Status)fail(s, "fmi2SetInteger: NULL array");
    }
    for (k = 0; k < nvr; k++) {
        if (core_check_integer(s, "fmi2SetInteger", vr[k], value[k]) != ST_OK) return fmi2Error;
    }
    for (k = 0; k < nvr; k++) core_store_integer(s, vr[k], value[k]);
    if (nvr > 0) core_after_set(s);
    return fmi2OK;
}

/* No Boolean and no String variables: only empty requests succeed. */
#define EMPTY_ONLY(function, ctype)                                                           \
    FMI2_Export fmi2Status function(fmi2Component c, const fmi2ValueReference vr[],          \
                                    size_t nvr, ctype value[]) {                              \
        Instance *s = S;                                                                      \
        (void)vr;                                                                             \
        (void)value;                                                                          \
        if (!allowed(s, #function, MODES_ANY)) return fmi2Error;                              \
        if (nvr == 0) return fmi2OK;                                                          \
        return (fmi2Status)fail(s, "%s: %s has no variables of this type", #function,         \
                                M_MODEL_IDENTIFIER);                                          \
    }
EMPTY_ONLY(fmi2GetBoolean, fmi2Boolean)
EMPTY_ONLY(fmi2SetBoolean, const fmi2Boolean)
EMPTY_ONLY(fmi2GetString, fmi2String)
EMPTY_ONLY(fmi2SetString, const fmi2String)

/* ------------------------------------------------------------------ FMU state */

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)core_get_state(S, "fmi2GetFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)core_set_state(S, "fmi2SetFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)core_free_state(S, "fmi2FreeFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate,
                                                  size_t *size) {
    Instance *s = S;
    (void)FMUstate;
    if (!allowed(s, "fmi2SerializedFMUstateSize", MODES_ANY)) return fmi2Error;
    if (size == NULL) return (fmi2Status)fail(s, "fmi2SerializedFMUstateSize: size is NULL");
    *size = core_serialized_size();
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)core_serialize(S, "fmi2SerializeFMUstate", FMUstate, serializedState,
                                      size);
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *FMUstate) {
    return (fmi2Status)core_deserialize(S, "fmi2DeSerializeFMUstate", serializedState, size,
                                        FMUstate);
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                    const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown,
                                                    const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[],
                                                    fmi2Real dvUnknown[]) {
    Instance *s = S;
    size_t k, *slots;
    Status status;
    if (s == NULL) return fmi2Error;
    if ((nUnknown > 0 && vUnknown_ref == NULL) || (nKnown > 0 && vKnown_ref == NULL)) {
        return (fmi2Status)fail(s, "fmi2GetDirectionalDerivative: NULL array");
    }
    /* value references are slots: widen them for the core */
    slots = (size_t *)s->alloc(nUnknown + nKnown + 1, sizeof(size_t));
    if (slots == NULL) return (fmi2Status)fail(s, "fmi2GetDirectionalDerivative: out of memory");
    for (k = 0; k < nUnknown; k++) slots[k] = vUnknown_ref[k];
    for (k = 0; k < nKnown; k++) slots[nUnknown + k] = vKnown_ref[k];
    status = core_directional_derivative(s, "fmi2GetDirectionalDerivative", slots, nUnknown,
                                         slots + nUnknown, nKnown, dvKnown, dvUnknown);
    s->release(slots);
    return (fmi2Status)status;
}

/* ------------------------------------------------------------------ Model Exchange */

FMI2_Export fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Instance *s = S;
    if (!interface_is(s, "fmi2EnterEventMode", IF_MODEL_EXCHANGE)) return fmi2Error;
    if (!allowed(s, "fmi2EnterEventMode", MODE_EVENT | MODE_CONTINUOUS)) return fmi2Error;
    trace(s, "fmi2EnterEventMode at t = %.17g", s->d.time);
    s->d.mode = MODE_EVENT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    Instance *s = S;
    if (!interface_is(s, "fmi2NewDiscreteStates", IF_MODEL_EXCHANGE)) return fmi2Error;
    if (!allowed(s, "fmi2NewDiscreteStates", MODE_EVENT)) return fmi2Error;
    if (eventInfo == NULL) return (fmi2Status)fail(s, "fmi2NewDiscreteStates: eventInfo is NULL");
    /* no discrete states, no state or time events of its own */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Instance *s = S;
    if (!interface_is(s, "fmi2EnterContinuousTimeMode", IF_MODEL_EXCHANGE)) return fmi2Error;
    if (!allowed(s, "fmi2EnterContinuousTimeMode", MODE_EVENT)) return fmi2Error;
    s->d.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                                   fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminateSimulation) {
    Instance *s = S;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!interface_is(s, "fmi2CompletedIntegratorStep", IF_MODEL_EXCHANGE)) return fmi2Error;
    if (!allowed(s, "fmi2CompletedIntegratorStep", MODE_CONTINUOUS)) return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return (fmi2Status)fail(s, "fmi2CompletedIntegratorStep: NULL argument");
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    if (!interface_is(S, "fmi2SetTime", IF_MODEL_EXCHANGE)) return fmi2Error;
    return (fmi2Status)core_set_time(S, "fmi2SetTime", time);
}

FMI2_Export fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (!interface_is(S, "fmi2SetContinuousStates", IF_MODEL_EXCHANGE)) return fmi2Error;
    return (fmi2Status)core_set_states(S, "fmi2SetContinuousStates", x, nx);
}

FMI2_Export fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    return (fmi2Status)core_get_derivatives(S, "fmi2GetDerivatives", derivatives, nx);
}

FMI2_Export fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[],
                                              size_t ni) {
    Instance *s = S;
    (void)eventIndicators;
    if (!allowed(s, "fmi2GetEventIndicators", MODES_ANY)) return fmi2Error;
    if (ni != 0) {
        return (fmi2Status)fail(s, "fmi2GetEventIndicators: %s has no event indicators",
                                M_MODEL_IDENTIFIER);
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return (fmi2Status)core_get_states(S, "fmi2GetContinuousStates", x, nx);
}

FMI2_Export fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                                         size_t nx) {
    return (fmi2Status)core_get_nominals(S, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}

/* ------------------------------------------------------------------ Co-Simulation */

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[],
                                                   const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2SetRealInputDerivatives: not supported "
                            "(canInterpolateInputs is false; inputs are held over each step)");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t nvr, const fmi2Integer order[],
                                                    fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2GetRealOutputDerivatives: not supported "
                            "(maxOutputDerivativeOrder is 0)");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    return (fmi2Status)core_do_step(S, "fmi2DoStep", currentCommunicationPoint,
                                    communicationStepSize);
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2CancelStep: fmi2DoStep is synchronous, there is nothing "
                            "to cancel");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind,
                                     fmi2Status *value) {
    (void)value;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2GetStatus(%d): not available (fmi2DoStep never returns "
                            "fmi2Pending)", (int)kind);
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind,
                                         fmi2Real *value) {
    Instance *s = S;
    if (!allowed(s, "fmi2GetRealStatus", MODES_ANY)) return fmi2Error;
    if (kind != fmi2LastSuccessfulTime || value == NULL) {
        return (fmi2Status)fail(s, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is "
                                "available");
    }
    *value = s->d.time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind,
                                            fmi2Integer *value) {
    (void)value;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2GetIntegerStatus(%d): not available", (int)kind);
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind,
                                            fmi2Boolean *value) {
    Instance *s = S;
    if (!allowed(s, "fmi2GetBooleanStatus", MODES_ANY)) return fmi2Error;
    if (kind != fmi2Terminated || value == NULL) {
        return (fmi2Status)fail(s, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    }
    *value = fmi2False; /* the FMU never asks to terminate */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind,
                                           fmi2String *value) {
    (void)value;
    if (c == NULL) return fmi2Error;
    return (fmi2Status)fail(S, "fmi2GetStringStatus(%d): not available", (int)kind);
}
