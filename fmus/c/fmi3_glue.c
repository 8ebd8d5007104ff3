/*
 * fmi3_glue.c - the FMI 3.0 API (Model Exchange and Co-Simulation) of every nnpid-cosim FMU.
 *
 * Hand-written and model-independent: a thin layer over glue_core.c, like fmi2_glue.c.
 * Value reference 0 is the independent variable time; every other value reference is a
 * scalar or an array of consecutive slots (the generated M3_TYPE, M3_FIRST, M3_COUNT
 * tables); values of arrays are passed flattened. Enumerations are accessed with the Int64
 * functions (as FMI 3.0 says). Only Float64, Int64 and Enumeration variables exist: the
 * other typed accessors succeed on empty requests and refuse anything else with a message.
 */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "glue_core.h"

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Host3;

static void emit3(Instance *s, Status status, const char *category, const char *message) {
    Host3 *h = (Host3 *)s->host;
    if (h == NULL || h->log == NULL) return;
    h->log(h->environment, (fmi3Status)status, category, message);
}

#define S ((Instance *)instance)

/* Expand value references of one type into slots; checks the type and the value count. */
static Status expand(Instance *s, const char *function, int type, const fmi3ValueReference vr[],
                     size_t nvr, size_t nValues, size_t *total) {
    size_t k, n = 0;
    if (nvr > 0 && vr == NULL) return fail(s, "%s: NULL array", function);
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= (fmi3ValueReference)M3_N_VARIABLES) {
            return fail(s, "%s: unknown value reference %u", function, (unsigned)vr[k]);
        }
        if (M3_TYPE[vr[k]] != type
            && !(type == M3_TYPE_INT64 && M3_TYPE[vr[k]] == M3_TYPE_ENUMERATION)) {
            return fail(s, "%s: variable %s (value reference %u) is not of this type", function,
                        M3_NAME[vr[k]], (unsigned)vr[k]);
        }
        n += (size_t)M3_COUNT[vr[k]];
    }
    if (n != nValues) {
        return fail(s, "%s: the value references hold %lu values, nValues is %lu", function,
                    (unsigned long)n, (unsigned long)nValues);
    }
    *total = n;
    return ST_OK;
}

/* ------------------------------------------------------------------ common functions */

FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[]) {
    return (fmi3Status)core_set_debug_logging(S, "fmi3SetDebugLogging", loggingOn, nCategories,
                                              categories);
}

static void *calloc_checked(size_t n, size_t size) { return calloc(n, size); }

static fmi3Instance instantiate(fmi3String instanceName, fmi3String instantiationToken,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage, Interface type) {
    Instance *s;
    Host3 *host;
    char msg[512];
    const char *name = instanceName != NULL ? instanceName : "";
    if (instanceName == NULL || instanceName[0] == '\0') {
        if (logMessage != NULL) {
            logMessage(environment, fmi3Error, "logStatusError",
                       "fmi3Instantiate: instanceName must be a non-empty string");
        }
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, M_GUID) != 0) {
        if (logMessage != NULL) {
            snprintf(msg, sizeof msg, "fmi3Instantiate: wrong instantiationToken \"%s\": this "
                     "binary is %s with token %s (the modelDescription.xml does not belong to "
                     "this binary)", instantiationToken != NULL ? instantiationToken : "(null)",
                     M_MODEL_IDENTIFIER, M_GUID);
            logMessage(environment, fmi3Error, "logStatusError", msg);
        }
        return NULL;
    }
    if (type == IF_MODEL_EXCHANGE && !M_HAS_MODEL_EXCHANGE) {
        if (logMessage != NULL) {
            logMessage(environment, fmi3Error, "logStatusError",
                       "fmi3InstantiateModelExchange: this FMU offers Co-Simulation only");
        }
        return NULL;
    }
    host = (Host3 *)calloc(1, sizeof(Host3));
    if (host == NULL) return NULL;
    host->environment = environment;
    host->log = logMessage;
    s = core_instantiate(name, type, calloc_checked, free, emit3, host, loggingOn ? 1 : 0);
    if (s == NULL) {
        free(host);
        return NULL;
    }
    trace(s, "fmi3Instantiate%s(%s)", type == IF_MODEL_EXCHANGE ? "ModelExchange" : "CoSimulation",
          name);
    return s;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, IF_MODEL_EXCHANGE);
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode and intermediate variables are "
                       "not supported (hasEventMode and providesIntermediateUpdate are false)");
        }
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage, IF_CO_SIMULATION);
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: Scheduled Execution is not offered");
    }
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) {
    Instance *s = S;
    void *host;
    if (s == NULL) return;
    trace(s, "fmi3FreeInstance");
    host = s->host;
    core_free(s);
    free(host);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                   fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime) {
    Instance *s = S;
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(s, "fmi3EnterInitializationMode", MODE_INSTANTIATED)) return fmi3Error;
    if (!isfinite(startTime)) {
        return (fmi3Status)fail(s, "fmi3EnterInitializationMode: startTime is not finite");
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return (fmi3Status)fail(s, "fmi3EnterInitializationMode: stopTime %.17g is before "
                                "startTime %.17g", stopTime, startTime);
    }
    s->d.time = startTime;
    return (fmi3Status)core_enter_initialization(s, "fmi3EnterInitializationMode");
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)core_exit_initialization(S, "fmi3ExitInitializationMode");
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    Instance *s = S;
    if (s == NULL) return fmi3Error;
    if (s->type != IF_MODEL_EXCHANGE) {
        return (fmi3Status)fail(s, "fmi3EnterEventMode: event mode is not used in this "
                                "Co-Simulation instance");
    }
    if (!allowed(s, "fmi3EnterEventMode", MODE_EVENT | MODE_CONTINUOUS)) return fmi3Error;
    s->d.mode = MODE_EVENT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *s = S;
    if (!allowed(s, "fmi3Terminate", MODES_RUNNING)) return fmi3Error;
    trace(s, "fmi3Terminate");
    s->d.mode = MODE_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *s = S;
    if (!allowed(s, "fmi3Reset", MODES_ANY)) return fmi3Error;
    core_reset(s);
    return fmi3OK;
}

/* ------------------------------------------------------------------ Float64 and Int64 */

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, fmi3Float64 values[], size_t nValues) {
    Instance *s = S;
    size_t k, i, n = 0;
    if (!allowed(s, "fmi3GetFloat64", MODES_ANY)) return fmi3Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        return (fmi3Status)fail(s, "fmi3GetFloat64: NULL array");
    }
    for (k = 0; k < nvr; k++) { /* time (value reference 0) is a Float64 too */
        if (vr[k] >= (fmi3ValueReference)M3_N_VARIABLES
            || (M3_TYPE[vr[k]] != M3_TYPE_FLOAT64 && M3_TYPE[vr[k]] != M3_TYPE_TIME)) {
            return (fmi3Status)fail(s, "fmi3GetFloat64: value reference %u is not a Float64 "
                                    "variable", (unsigned)vr[k]);
        }
        n += (size_t)M3_COUNT[vr[k]];
    }
    if (n != nValues) {
        return (fmi3Status)fail(s, "fmi3GetFloat64: the value references hold %lu values, "
                                "nValues is %lu", (unsigned long)n, (unsigned long)nValues);
    }
    for (k = 0, n = 0; k < nvr; k++) {
        if (M3_TYPE[vr[k]] == M3_TYPE_TIME) {
            values[n++] = s->d.time;
            continue;
        }
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++) {
            if (core_get_real(s, "fmi3GetFloat64", (size_t)M3_FIRST[vr[k]] + i, &values[n++])
                != ST_OK) {
                return fmi3Error;
            }
        }
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, const fmi3Float64 values[], size_t nValues) {
    Instance *s = S;
    size_t k, i, n, total;
    if (!allowed(s, "fmi3SetFloat64", MODES_SETUP | MODES_RUNNING)) return fmi3Error;
    if (expand(s, "fmi3SetFloat64", M3_TYPE_FLOAT64, vr, nvr, nValues, &total) != ST_OK) {
        return fmi3Error;
    }
    if (total > 0 && values == NULL) return (fmi3Status)fail(s, "fmi3SetFloat64: NULL array");
    for (k = 0, n = 0; k < nvr; k++) { /* check every value first: a refusal stores nothing */
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++, n++) {
            if (core_check_real(s, "fmi3SetFloat64", (size_t)M3_FIRST[vr[k]] + i, values[n])
                != ST_OK) {
                return fmi3Error;
            }
        }
    }
    for (k = 0, n = 0; k < nvr; k++) {
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++, n++) {
            core_store_real(s, (size_t)M3_FIRST[vr[k]] + i, values[n]);
        }
    }
    if (total > 0) core_after_set(s);
    return fmi3OK;
}

/* Int64 variables and Enumerations (accessed as Int64) are both integer slots */
static Status get_integers(Instance *s, const char *function, int type,
                           const fmi3ValueReference vr[], size_t nvr, void *values,
                           size_t nValues) {
    size_t k, i, n, total;
    int v;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (expand(s, function, type, vr, nvr, nValues, &total) != ST_OK) return ST_ERROR;
    if (total > 0 && values == NULL) return fail(s, "%s: NULL array", function);
    for (k = 0, n = 0; k < nvr; k++) {
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++, n++) {
            if (core_get_integer(s, function, (size_t)M3_FIRST[vr[k]] + i, &v) != ST_OK) {
                return ST_ERROR;
            }
            ((fmi3Int64 *)values)[n] = v;
        }
    }
    return ST_OK;
}

static Status set_integers(Instance *s, const char *function, int type,
                           const fmi3ValueReference vr[], size_t nvr, const void *values,
                           size_t nValues) {
    size_t k, i, n, total;
    if (!allowed(s, function, MODES_SETUP | MODES_RUNNING)) return ST_ERROR;
    if (expand(s, function, type, vr, nvr, nValues, &total) != ST_OK) return ST_ERROR;
    if (total > 0 && values == NULL) return fail(s, "%s: NULL array", function);
    for (k = 0, n = 0; k < nvr; k++) { /* check every value first: a refusal stores nothing */
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++, n++) {
            long v = (long)((const fmi3Int64 *)values)[n];
            if (((const fmi3Int64 *)values)[n] > 2147483647LL
                || ((const fmi3Int64 *)values)[n] < -2147483647LL) {
                return fail(s, "%s: value %lld of %s is out of range", function,
                            (long long)((const fmi3Int64 *)values)[n], M3_NAME[vr[k]]);
            }
            if (core_check_integer(s, function, (size_t)M3_FIRST[vr[k]] + i, v) != ST_OK) {
                return ST_ERROR;
            }
        }
    }
    for (k = 0, n = 0; k < nvr; k++) {
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++, n++) {
            long v = (long)((const fmi3Int64 *)values)[n];
            core_store_integer(s, (size_t)M3_FIRST[vr[k]] + i, v);
        }
    }
    if (total > 0) core_after_set(s);
    return ST_OK;
}

/* Int64 variables and Enumerations are read and written with the Int64 functions */
FMI3_Export fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, fmi3Int64 values[], size_t nValues) {
    return (fmi3Status)get_integers(S, "fmi3GetInt64", M3_TYPE_INT64, vr, nvr, values,
                                    nValues);
}

FMI3_Export fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int64 values[], size_t nValues) {
    return (fmi3Status)set_integers(S, "fmi3SetInt64", M3_TYPE_INT64, vr, nvr, values,
                                    nValues);
}

/* ------------------------------------------------------------------ directional derivatives */

/* the slots of Float64 value references (arrays expanded), into slots[0..n) */
static Status float64_slots(Instance *s, const char *function, const fmi3ValueReference vr[],
                            size_t nvr, size_t n, size_t slots[]) {
    size_t k, i, m = 0;
    if (expand(s, function, M3_TYPE_FLOAT64, vr, nvr, n, &m) != ST_OK) return ST_ERROR;
    for (k = 0, m = 0; k < nvr; k++) {
        for (i = 0; i < (size_t)M3_COUNT[vr[k]]; i++) slots[m++] = (size_t)M3_FIRST[vr[k]] + i;
    }
    return ST_OK;
}

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity) {
    static const char *function = "fmi3GetDirectionalDerivative";
    Instance *s = S;
    size_t *slots;
    Status status;
    if (!allowed(s, function, MODES_ANY)) return fmi3Error;
    slots = (size_t *)calloc(nSensitivity + nSeed + 1, sizeof(size_t));
    if (slots == NULL) return (fmi3Status)fail(s, "%s: out of memory", function);
    status = float64_slots(s, function, unknowns, nUnknowns, nSensitivity, slots);
    if (status == ST_OK) {
        status = float64_slots(s, function, knowns, nKnowns, nSeed, slots + nSensitivity);
    }
    if (status == ST_OK) {
        status = core_directional_derivative(s, function, slots, nSensitivity,
                                             slots + nSensitivity, nSeed, seed, sensitivity);
    }
    free(slots);
    return (fmi3Status)status;
}

/* ------------------------------------------------------------------ configuration, state */

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    Instance *s = S;
    if (!allowed(s, "fmi3EnterConfigurationMode", MODE_INSTANTIATED)) return fmi3Error;
    s->d.mode = MODE_CONFIGURATION;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    Instance *s = S;
    if (!allowed(s, "fmi3ExitConfigurationMode", MODE_CONFIGURATION)) return fmi3Error;
    s->d.mode = MODE_INSTANTIATED;
    model_initial_state(s);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)core_get_state(S, "fmi3GetFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)core_set_state(S, "fmi3SetFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)core_free_state(S, "fmi3FreeFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                                  size_t *size) {
    Instance *s = S;
    (void)FMUState;
    if (!allowed(s, "fmi3SerializedFMUStateSize", MODES_ANY)) return fmi3Error;
    if (size == NULL) return (fmi3Status)fail(s, "fmi3SerializedFMUStateSize: size is NULL");
    *size = core_serialized_size();
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                             fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)core_serialize(S, "fmi3SerializeFMUState", FMUState,
                                      (char *)serializedState, size);
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                               const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState) {
    return (fmi3Status)core_deserialize(S, "fmi3DeserializeFMUState",
                                        (const char *)serializedState, size, FMUState);
}

/* ------------------------------------------------------------------ Model Exchange */

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime) {
    Instance *s = S;
    if (!allowed(s, "fmi3UpdateDiscreteStates", MODE_EVENT)) return fmi3Error;
    /* no discrete states, no time or state events of its own */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    Instance *s = S;
    if (!allowed(s, "fmi3EnterContinuousTimeMode", MODE_EVENT)) return fmi3Error;
    if (s->type != IF_MODEL_EXCHANGE) {
        return (fmi3Status)fail(s, "fmi3EnterContinuousTimeMode is a Model Exchange function");
    }
    s->d.mode = MODE_CONTINUOUS;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation) {
    Instance *s = S;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(s, "fmi3CompletedIntegratorStep", MODE_CONTINUOUS)) return fmi3Error;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return (fmi3Status)fail(s, "fmi3CompletedIntegratorStep: NULL argument");
    }
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return (fmi3Status)core_set_time(S, "fmi3SetTime", time);
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates) {
    return (fmi3Status)core_set_states(S, "fmi3SetContinuousStates", continuousStates,
                                       nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates) {
    return (fmi3Status)core_get_derivatives(S, "fmi3GetContinuousStateDerivatives", derivatives,
                                            nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance,
                                              fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators) {
    Instance *s = S;
    (void)eventIndicators;
    if (!allowed(s, "fmi3GetEventIndicators", MODES_ANY)) return fmi3Error;
    if (nEventIndicators != 0) {
        return (fmi3Status)fail(s, "fmi3GetEventIndicators: %s has no event indicators",
                                M_MODEL_IDENTIFIER);
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                               fmi3Float64 continuousStates[],
                                               size_t nContinuousStates) {
    return (fmi3Status)core_get_states(S, "fmi3GetContinuousStates", continuousStates,
                                       nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                                         fmi3Float64 nominals[],
                                                         size_t nContinuousStates) {
    return (fmi3Status)core_get_nominals(S, "fmi3GetNominalsOfContinuousStates", nominals,
                                         nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                      size_t *nEventIndicators) {
    Instance *s = S;
    if (!allowed(s, "fmi3GetNumberOfEventIndicators", MODES_ANY)) return fmi3Error;
    if (nEventIndicators == NULL) return (fmi3Status)fail(s, "fmi3GetNumberOfEventIndicators: "
                                                          "NULL argument");
    *nEventIndicators = 0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                       size_t *nContinuousStates) {
    Instance *s = S;
    if (!allowed(s, "fmi3GetNumberOfContinuousStates", MODES_ANY)) return fmi3Error;
    if (nContinuousStates == NULL) return (fmi3Status)fail(s, "fmi3GetNumberOfContinuousStates: "
                                                           "NULL argument");
    *nContinuousStates = s->type == IF_MODEL_EXCHANGE ? (size_t)M_N_STATES : 0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fail(S, "fmi3EnterStepMode: event mode is not used (hasEventMode is "
                            "false); the instance is in Step Mode after initialization");
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime) {
    Instance *s = S;
    Status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    status = core_do_step(s, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime && s != NULL) *lastSuccessfulTime = s->d.time;
    return (fmi3Status)status;
}
