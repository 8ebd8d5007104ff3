/* Switch3: FMI 3.0 Model Exchange test model with one time event inside a step:
 * x' = 1 until the time event at t_switch (s), then x' = 0; so x(t) = min(t - t0, t_switch - t0)
 * when the event is handled at t_switch, and a larger x when it is handled late. */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define TOKEN "{5a17c300-0000-4000-8000-000000000005}"

typedef struct { double time, x, t_switch; int switched; } Switch;

const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    if (strcmp(token, TOKEN) != 0) return NULL;
    Switch *s = (Switch*)calloc(1, sizeof(Switch));
    if (s) s->t_switch = 0.25;
    return s;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) { return NULL; }
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp, fmi3UnlockPreemptionCallback up) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 t1) {
    ((Switch*)c)->time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
static double rate(const Switch *s) { return s->switched ? 0.0 : 1.0; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Switch *s = (Switch*)c;
    for (size_t i = 0; i < nvr; i++) switch (vr[i]) {
        case 0: v[i] = s->time; break;  case 1: v[i] = s->x; break;
        case 2: v[i] = rate(s); break;  case 3: v[i] = s->t_switch; break;
        default: return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[], size_t nv) {
    Switch *s = (Switch*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 3) return fmi3Error; s->t_switch = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* need, fmi3Boolean* term,
    fmi3Boolean* nominals, fmi3Boolean* values, fmi3Boolean* defined, fmi3Float64* next) {
    Switch *s = (Switch*)c;
    if (s->time >= s->t_switch - 1e-9) s->switched = 1;
    *need = fmi3False; *term = fmi3False; *nominals = fmi3False; *values = fmi3False;
    *defined = s->switched ? fmi3False : fmi3True; *next = s->t_switch;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean* enter, fmi3Boolean* term) {
    *enter = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) { ((Switch*)c)->time = time; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    if (n != 1) return fmi3Error;
    ((Switch*)c)->x = x[0];
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    if (n != 1) return fmi3Error;
    x[0] = ((Switch*)c)->x;
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
    if (n != 1) return fmi3Error;
    dx[0] = rate((Switch*)c);
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    for (size_t i = 0; i < n; i++) x[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) { *n = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) { *n = 1; return fmi3OK; }
