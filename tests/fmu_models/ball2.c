/* Ball2: FMI 2.0 Model Exchange test model.
 * h' = v, v' = -g; state event when h crosses 0 falling: v <- -e v, bounces += 1;
 * time event every `period` s: ticks += 1, lit = !lit;
 * step event at the first completed integrator step at or after `step_time`: step_events += 1;
 * n_out = 2 n_in + b_in (Integer and Boolean inputs, direct feedthrough); label = "ball";
 * fmi2GetDerivatives fails (logged, fmi2Error) from `fail_time` on. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
    double fail_time;
    double time, h, v, g, e, period, step_time, next_tick;
    int bounces, ticks, n_in, step_events, lit, b_in, step_done, step_pending;
} Ball;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (type != fmi2ModelExchange || strcmp(guid, "{b5a1c7e0-0000-4000-8000-000000000002}") != 0) return NULL;
    Ball *b = (Ball*)calloc(1, sizeof(Ball));
    if (!b) return NULL;
    b->cb = *cb; b->fail_time = 1e300;
    b->h = 1.0; b->g = 9.81; b->e = 0.7; b->period = 0.25; b->step_time = 0.5;
    return b;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    ((Ball*)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Ball *b = (Ball*)c; b->next_tick = b->time + b->period; return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = b->h; break;  case 1: v[i] = b->v; break;
        case 2: v[i] = b->v; break;  case 3: v[i] = -b->g; break;
        case 4: v[i] = b->g; break;  case 5: v[i] = b->e; break;
        case 6: v[i] = b->period; break;  case 7: v[i] = b->step_time; break;
        case 16: v[i] = b->fail_time; break;
        default: return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: b->h = v[i]; break;  case 2: b->v = v[i]; break;
        case 4: b->g = v[i]; break;  case 5: b->e = v[i]; break;
        case 6: b->period = v[i]; break;  case 7: b->step_time = v[i]; break;
        case 16: b->fail_time = v[i]; break;
        default: return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 8: v[i] = b->bounces; break;  case 9: v[i] = b->ticks; break;
        case 10: v[i] = b->n_in; break;    case 11: v[i] = 2 * b->n_in + b->b_in; break;
        case 12: v[i] = b->step_events; break;
        default: return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 10) return fmi2Error; b->n_in = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 13: v[i] = b->lit; break;  case 14: v[i] = b->b_in; break;
        default: return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Ball *b = (Ball*)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 14) return fmi2Error; b->b_in = v[i] != fmi2False; }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 15) return fmi2Error; v[i] = "ball"; }
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Ball *b = (Ball*)c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (b->h <= 0 && b->v < 0) {
        b->h = 0; b->v = -b->e * b->v; b->bounces++;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (b->time >= b->next_tick - 1e-9) {
        b->ticks++; b->lit = !b->lit; b->next_tick += b->period;
    }
    if (b->step_pending) { b->step_events++; b->step_pending = 0; }
    info->nextEventTimeDefined = fmi2True;
    info->nextEventTime = b->next_tick;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    Ball *b = (Ball*)c;
    *term = fmi2False; *enter = fmi2False;
    if (!b->step_done && b->time >= b->step_time) { b->step_done = 1; b->step_pending = 1; *enter = fmi2True; }
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Ball*)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Ball *b = (Ball*)c; if (n != 2) return fmi2Error; b->h = x[0]; b->v = x[1]; return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Ball *b = (Ball*)c; if (n != 2) return fmi2Error; x[0] = b->h; x[1] = b->v; return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Ball *b = (Ball*)c; if (n != 2) return fmi2Error;
    if (b->time >= b->fail_time) {
        b->cb.logger(b->cb.componentEnvironment, "Ball2", fmi2Error, "logError",
                     "deliberate failure of fmi2GetDerivatives at t = %g s", b->time);
        return fmi2Error;
    }
    dx[0] = b->v; dx[1] = -b->g; return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    Ball *b = (Ball*)c; if (n != 1) return fmi2Error; z[0] = b->h; return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    for (size_t i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}
