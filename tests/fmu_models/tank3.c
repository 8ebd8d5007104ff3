/* Tank3: FMI 3.0 Model Exchange and Co-Simulation test model.
 * x[3] (array state): tau x' = k u - x, u[3] an array input; y32 = (float) x[1];
 * state event when z = x[1] - threshold changes sign: crossings += 1 (hysteresis 1e-6 m);
 * time event every `period` s: ticks += 1, flag = !flag;
 * n_out = 3 n_in (Int32 input, Int64 output, direct feedthrough); label = "tank".
 * Co-Simulation steps x exactly under a zero-order hold of u and counts the same events. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define TOKEN "{7a9c1d20-0000-4000-8000-000000000003}"

typedef struct {
    int cs;
    double time, x[3], u[3], k, tau, period, threshold, next_tick;
    int ticks, flag, n_in, crossings, above;
} Tank;

static Tank *make(fmi3String token, int cs) {
    if (strcmp(token, TOKEN) != 0) return NULL;
    Tank *t = (Tank*)calloc(1, sizeof(Tank));
    if (!t) return NULL;
    t->cs = cs; t->k = 1.0; t->tau = 0.1; t->period = 0.25; t->threshold = 0.5;
    return t;
}
const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    return make(token, 0);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    return make(token, 1);
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp, fmi3UnlockPreemptionCallback up) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 t1) {
    ((Tank*)c)->time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Tank *t = (Tank*)c; t->next_tick = t->time + t->period; t->above = t->x[1] > t->threshold;
    return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Tank *t = (Tank*)c; size_t j = 0;
    for (size_t i = 0; i < nvr; i++) switch (vr[i]) {
        case 0: v[j++] = t->time; break;
        case 1: for (int e = 0; e < 3; e++) v[j++] = t->x[e]; break;
        case 2: for (int e = 0; e < 3; e++) v[j++] = (t->k * t->u[e] - t->x[e]) / t->tau; break;
        case 3: for (int e = 0; e < 3; e++) v[j++] = t->u[e]; break;
        case 4: v[j++] = t->k; break;  case 5: v[j++] = t->tau; break;
        case 6: v[j++] = t->period; break;  case 12: v[j++] = t->x[1] - t->threshold; break;
        case 13: v[j++] = t->threshold; break;
        default: return fmi3Error;
    }
    return j == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[], size_t nv) {
    Tank *t = (Tank*)c; size_t j = 0;
    for (size_t i = 0; i < nvr; i++) switch (vr[i]) {
        case 1: for (int e = 0; e < 3; e++) t->x[e] = v[j++]; break;
        case 3: for (int e = 0; e < 3; e++) t->u[e] = v[j++]; break;
        case 4: t->k = v[j++]; break;  case 5: t->tau = v[j++]; break;
        case 6: t->period = v[j++]; break;  case 13: t->threshold = v[j++]; break;
        default: return fmi3Error;
    }
    return j == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float32 v[], size_t nv) {
    Tank *t = (Tank*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 11) return fmi3Error; v[i] = (fmi3Float32)t->x[1]; }
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv) {
    Tank *t = (Tank*)c;
    for (size_t i = 0; i < nvr; i++) switch (vr[i]) {
        case 7: v[i] = t->ticks; break;  case 9: v[i] = t->n_in; break;
        case 14: v[i] = t->crossings; break;
        default: return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[], size_t nv) {
    Tank *t = (Tank*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 9) return fmi3Error; t->n_in = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 v[], size_t nv) {
    Tank *t = (Tank*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 10) return fmi3Error; v[i] = 3 * (fmi3Int64)t->n_in; }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[], size_t nv) {
    Tank *t = (Tank*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 8) return fmi3Error; v[i] = t->flag; }
    return fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String v[], size_t nv) {
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 15) return fmi3Error; v[i] = "tank"; }
    return fmi3OK;
}

static void discrete_update(Tank *t) {
    /* the relation x[1] > threshold with a hysteresis of 1e-6 m: a root located just
     * before the crossing (within the solver's tolerance) still counts */
    double z = t->x[1] - t->threshold;
    if ((!t->above && z > -1e-6) || (t->above && z < 1e-6)) { t->crossings++; t->above = !t->above; }
    while (t->time >= t->next_tick - 1e-9) { t->ticks++; t->flag = !t->flag; t->next_tick += t->period; }
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* need, fmi3Boolean* term,
    fmi3Boolean* nominals, fmi3Boolean* values, fmi3Boolean* defined, fmi3Float64* next) {
    Tank *t = (Tank*)c;
    discrete_update(t);
    *need = fmi3False; *term = fmi3False; *nominals = fmi3False; *values = fmi3False;
    *defined = fmi3True; *next = t->next_tick;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean* enter, fmi3Boolean* term) {
    *enter = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) { ((Tank*)c)->time = time; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    Tank *t = (Tank*)c; if (n != 3) return fmi3Error; memcpy(t->x, x, sizeof t->x); return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    Tank *t = (Tank*)c; if (n != 3) return fmi3Error; memcpy(x, t->x, sizeof t->x); return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
    Tank *t = (Tank*)c; if (n != 3) return fmi3Error;
    for (int e = 0; e < 3; e++) dx[e] = (t->k * t->u[e] - t->x[e]) / t->tau;
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    Tank *t = (Tank*)c; if (n != 1) return fmi3Error; z[0] = t->x[1] - t->threshold; return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    for (size_t i = 0; i < n; i++) x[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) { *n = 1; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) { *n = 3; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 now, fmi3Float64 h, fmi3Boolean noSet,
    fmi3Boolean* event, fmi3Boolean* term, fmi3Boolean* early, fmi3Float64* last) {
    Tank *t = (Tank*)c;
    double a = exp(-h / t->tau);
    for (int e = 0; e < 3; e++) t->x[e] = a * t->x[e] + (1.0 - a) * t->k * t->u[e];
    t->time = now + h;
    discrete_update(t);
    *event = fmi3False; *term = fmi3False; *early = fmi3False; *last = t->time;
    return fmi3OK;
}
