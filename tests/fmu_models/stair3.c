/* Stair3: FMI 3.0 Model Exchange and Co-Simulation test model without continuous states:
 * the Int32 output counter starts at 1 and goes up by one at every time event, each
 * `period` s (Co-Simulation: at the communication points at or after each event time). */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define TOKEN "{51a13000-0000-4000-8000-000000000004}"

typedef struct { double time, period, next; int counter; } Stair;

static Stair *make(fmi3String token) {
    if (strcmp(token, TOKEN) != 0) return NULL;
    Stair *s = (Stair*)calloc(1, sizeof(Stair));
    if (s) { s->period = 1.0; s->counter = 1; }
    return s;
}
const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    return make(token);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    return make(token);
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp, fmi3UnlockPreemptionCallback up) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 t1) {
    ((Stair*)c)->time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Stair *s = (Stair*)c; s->next = s->time + s->period; return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Stair *s = (Stair*)c;
    for (size_t i = 0; i < nvr; i++) switch (vr[i]) {
        case 0: v[i] = s->time; break;  case 2: v[i] = s->period; break;
        default: return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[], size_t nv) {
    Stair *s = (Stair*)c;
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 2) return fmi3Error; s->period = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv) {
    for (size_t i = 0; i < nvr; i++) { if (vr[i] != 1) return fmi3Error; v[i] = ((Stair*)c)->counter; }
    return fmi3OK;
}
static void update(Stair *s) { while (s->time >= s->next - 1e-9) { s->counter++; s->next += s->period; } }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* need, fmi3Boolean* term,
    fmi3Boolean* nominals, fmi3Boolean* values, fmi3Boolean* defined, fmi3Float64* next) {
    Stair *s = (Stair*)c; update(s);
    *need = fmi3False; *term = fmi3False; *nominals = fmi3False; *values = fmi3False;
    *defined = fmi3True; *next = s->next;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean* enter, fmi3Boolean* term) {
    *enter = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) { ((Stair*)c)->time = time; return fmi3OK; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) { *n = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) { *n = 0; return fmi3OK; }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 now, fmi3Float64 h, fmi3Boolean noSet,
    fmi3Boolean* event, fmi3Boolean* term, fmi3Boolean* early, fmi3Float64* last) {
    Stair *s = (Stair*)c; s->time = now + h; update(s);
    *event = fmi3False; *term = fmi3False; *early = fmi3False; *last = s->time;
    return fmi3OK;
}
