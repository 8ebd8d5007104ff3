/*
 * glue_core.c - the FMI-version-independent core of every nnpid-cosim FMU (see glue_core.h).
 *
 * Hand-written; no maths here. Checks (modes, ranges, finiteness), storage, logging and
 * FMU-state handling shared by fmi2_glue.c and fmi3_glue.c.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define M_DEFINE_TABLES
#include "glue_core.h"

#define SERIAL_MAGIC "NNPIDFMU"
typedef struct {
    char magic[8];
    char guid[64];
    unsigned long size;
} SerialHeader;

static Status integer_in_range(Instance *s, const char *function, size_t slot, long value);

/* ------------------------------------------------------------------ logging */

static void vemit(Instance *s, Status status, const char *category, const char *fmt,
                  va_list ap) {
    char msg[1024];
    if (s == NULL || s->emit == NULL) return;
    vsnprintf(msg, sizeof msg, fmt, ap);
    s->emit(s, status, category, msg);
}

Status fail(Instance *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vemit(s, ST_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
    return ST_ERROR;
}

void warn(Instance *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vemit(s, ST_WARNING, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void trace(Instance *s, const char *fmt, ...) {
    va_list ap;
    if (s == NULL || !(s->logging_on && s->log_calls)) return;
    va_start(ap, fmt);
    vemit(s, ST_OK, "logCalls", fmt, ap);
    va_end(ap);
}

const char *mode_name(int mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INITIALIZATION: return "InitializationMode";
    case MODE_STEP_COMPLETE: return "StepComplete";
    case MODE_EVENT: return "EventMode";
    case MODE_CONTINUOUS: return "ContinuousTimeMode";
    case MODE_TERMINATED: return "Terminated";
    case MODE_CONFIGURATION: return "ConfigurationMode";
    default: return "unknown";
    }
}

int allowed(Instance *s, const char *function, int modes) {
    if (s == NULL) return 0;
    if (s->d.mode & modes) return 1;
    fail(s, "%s is not allowed in %s", function, mode_name(s->d.mode));
    return 0;
}

/* ------------------------------------------------------------------ life cycle */

static void set_defaults(Instance *s) {
    int k;
    memset(&s->d, 0, sizeof s->d);
    for (k = 0; k < M_N_REAL; k++) s->d.real[k] = M_REAL_START[k];
    for (k = 0; k < M_N_INTEGER; k++) s->d.integer[k] = M_INTEGER_START[k];
    s->d.mode = MODE_INSTANTIATED;
    model_initial_state(s);
}

Instance *core_instantiate(const char *name, Interface type, void *(*alloc)(size_t, size_t),
                           void (*release)(void *), EmitFunction emit, void *host,
                           int logging_on) {
    Instance *s = (Instance *)alloc(1, sizeof(Instance));
    size_t len = strlen(name);
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->name = (char *)alloc(len + 1, 1);
    if (s->name == NULL) {
        release(s);
        return NULL;
    }
    memcpy(s->name, name, len + 1);
    s->type = type;
    s->alloc = alloc;
    s->release = release;
    s->emit = emit;
    s->host = host;
    s->logging_on = logging_on;
    s->log_calls = 1;
    set_defaults(s);
    return s;
}

void core_free(Instance *s) {
    void (*release)(void *);
    if (s == NULL) return;
    release = s->release;
    release(s->name);
    release(s);
}

void core_reset(Instance *s) { set_defaults(s); }

Status core_set_debug_logging(Instance *s, const char *function, int on, size_t n,
                              const char *const categories[]) {
    size_t k;
    int log_calls = 0;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    for (k = 0; k < n; k++) {
        if (categories == NULL || categories[k] == NULL) {
            return fail(s, "%s: category %u is NULL", function, (unsigned)k);
        }
        if (strcmp(categories[k], "logCalls") == 0) log_calls = 1;
        else if (strcmp(categories[k], "logStatusError") != 0
                 && strcmp(categories[k], "logStatusWarning") != 0) {
            return fail(s, "%s: unknown log category \"%s\" (accepted: logStatusError, "
                        "logStatusWarning, logCalls)", function, categories[k]);
        }
    }
    s->logging_on = on ? 1 : 0;
    s->log_calls = n == 0 ? 1 : log_calls;
    return ST_OK;
}

Status core_enter_initialization(Instance *s, const char *function) {
    if (!allowed(s, function, MODE_INSTANTIATED)) return ST_ERROR;
    trace(s, "%s", function);
    model_initial_state(s);
    s->d.mode = MODE_INITIALIZATION;
    return ST_OK;
}

Status core_exit_initialization(Instance *s, const char *function) {
    int k;
    if (!allowed(s, function, MODE_INITIALIZATION)) return ST_ERROR;
    trace(s, "%s", function);
    /* every Integer parameter once more (a restored FMU state bypasses the setters) */
    for (k = 0; k < M_N_INTEGER; k++) {
        if (integer_in_range(s, function, (size_t)k, s->d.integer[k]) != ST_OK) return ST_ERROR;
    }
    if (model_check_parameters(s) != ST_OK) return ST_ERROR;
    model_initial_state(s);
    s->d.mode = s->type == IF_CO_SIMULATION ? MODE_STEP_COMPLETE : MODE_EVENT;
    return ST_OK;
}

Status core_do_step(Instance *s, const char *function, double t, double h) {
    const double tolerance_time = 1e-9 * (1.0 + fabs(s != NULL ? s->d.time : 0.0));
    if (s == NULL) return ST_ERROR;
    if (s->type != IF_CO_SIMULATION) {
        return fail(s, "%s is a Co-Simulation function but the instance is Model Exchange",
                    function);
    }
    if (!allowed(s, function, MODE_STEP_COMPLETE)) return ST_ERROR;
    trace(s, "%s(%.17g, %.17g)", function, t, h);
    if (!(h > 0.0) || !isfinite(h)) {
        return fail(s, "%s: communicationStepSize = %g must be positive and finite", function, h);
    }
    if (!(fabs(t - s->d.time) <= tolerance_time)) {
        return fail(s, "%s: currentCommunicationPoint = %.17g but the FMU is at t = %.17g "
                    "(use the FMU-state functions to go back in time)", function, t, s->d.time);
    }
    if (model_do_step(s, t, h) != ST_OK) return ST_ERROR;
    s->d.time = t + h; /* as given by the master: never accumulated inside the FMU */
    s->d.derivatives_valid = 0;
    return ST_OK;
}

/* ------------------------------------------------------------------ variables */

/* slot >= n, written as a call so that n = 0 (no variables of a type) does not warn */
static int beyond(size_t slot, size_t n) { return slot >= n; }

static int real_accepts(size_t slot, double value) {
    if (!isfinite(value)) return 0;
    if (value < M_REAL_MIN[slot] || value > M_REAL_MAX[slot]) return 0;
    if (M_REAL_MIN_OPEN[slot] && value == M_REAL_MIN[slot]) return 0;
    if (M_REAL_MAX_OPEN[slot] && value == M_REAL_MAX[slot]) return 0;
    return 1;
}

static const char *range_text(size_t slot, char *buf, size_t n) {
    const char *left = M_REAL_MIN_OPEN[slot] ? "(" : "[";
    const char *right = M_REAL_MAX_OPEN[slot] ? ")" : "]";
    if (isinf(M_REAL_MAX[slot])) {
        if (isinf(M_REAL_MIN[slot])) snprintf(buf, n, "any finite value");
        else snprintf(buf, n, "%s%g, inf)", left, M_REAL_MIN[slot]);
    } else if (isinf(M_REAL_MIN[slot])) {
        snprintf(buf, n, "(-inf, %g%s", M_REAL_MAX[slot], right);
    } else {
        snprintf(buf, n, "%s%g, %g%s", left, M_REAL_MIN[slot], M_REAL_MAX[slot], right);
    }
    return buf;
}

Status core_check_real(Instance *s, const char *function, size_t slot, double value) {
    char buf[64];
    if (beyond(slot, (size_t)M_N_REAL)) {
        return fail(s, "%s: unknown value reference %lu (%d Real variables)", function,
                    (unsigned long)slot, M_N_REAL);
    }
    switch (M_REAL_KIND[slot]) {
    case M_KIND_INPUT:
        if (!isfinite(value)) {
            return fail(s, "%s: input %s = %g refused: inputs must be finite (the value was "
                        "not applied)", function, M_REAL_NAME[slot], value);
        }
        return ST_OK;
    case M_KIND_PARAMETER:
        if (!(s->d.mode & MODES_SETUP)) {
            return fail(s, "%s: %s is a fixed parameter; set it before the end of "
                        "initialization", function, M_REAL_NAME[slot]);
        }
        if (!real_accepts(slot, value)) {
            return fail(s, "%s: parameter %s = %g %s is out of range; accepted: %s %s", function,
                        M_REAL_NAME[slot], value, M_REAL_UNIT[slot],
                        range_text(slot, buf, sizeof buf), M_REAL_UNIT[slot]);
        }
        return ST_OK;
    default:
        return fail(s, "%s: %s is calculated by the FMU and cannot be set%s", function,
                    M_REAL_NAME[slot],
                    M_REAL_KIND[slot] == M_KIND_STATE
                        ? " (set the initial-value parameters; Model Exchange importers set "
                          "continuous states with the SetContinuousStates function)"
                        : "");
    }
}

void core_store_real(Instance *s, size_t slot, double value) { s->d.real[slot] = value; }

static Status integer_in_range(Instance *s, const char *function, size_t slot, long value) {
    if (value < M_INTEGER_MIN[slot] || value > M_INTEGER_MAX[slot]) {
        return fail(s, "%s: parameter %s = %ld is out of range; accepted: %d..%d%s", function,
                    M_INTEGER_NAME[slot], value, M_INTEGER_MIN[slot], M_INTEGER_MAX[slot],
                    M_INTEGER_CHOICES[slot]);
    }
    return ST_OK;
}

Status core_check_integer(Instance *s, const char *function, size_t slot, long value) {
    if (beyond(slot, (size_t)M_N_INTEGER)) {
        return fail(s, "%s: unknown value reference %lu (%d Integer variables)", function,
                    (unsigned long)slot, M_N_INTEGER);
    }
    if (M_INTEGER_STRUCTURAL[slot]) {
        if (!(s->d.mode & (MODE_INSTANTIATED | MODE_CONFIGURATION))) {
            return fail(s, "%s: %s is a structural parameter; set it before initialization "
                        "(Instantiated or Configuration Mode)", function, M_INTEGER_NAME[slot]);
        }
    } else if (!(s->d.mode & MODES_SETUP)) {
        return fail(s, "%s: %s is a fixed parameter; set it before the end of initialization",
                    function, M_INTEGER_NAME[slot]);
    }
    return integer_in_range(s, function, slot, value);
}

void core_store_integer(Instance *s, size_t slot, long value) { s->d.integer[slot] = (int)value; }

void core_after_set(Instance *s) {
    if (s->d.mode & MODES_SETUP) model_initial_state(s); /* initial values may have changed */
    s->d.derivatives_valid = 0;
    s->d.outputs_valid = 0;
    s->d.pending_valid = 0;
}

Status core_get_real(Instance *s, const char *function, size_t slot, double *value) {
    if (beyond(slot, (size_t)M_N_REAL)) {
        return fail(s, "%s: unknown value reference %lu (%d Real variables)", function,
                    (unsigned long)slot, M_N_REAL);
    }
    if (M_REAL_KIND[slot] == M_KIND_DERIVATIVE && !s->d.derivatives_valid) {
        if (model_derivatives(s) != ST_OK) return ST_ERROR;
        s->d.derivatives_valid = 1;
    }
    if (M_REAL_KIND[slot] == M_KIND_OUTPUT && !s->d.outputs_valid) {
        if (model_outputs(s) != ST_OK) return ST_ERROR;
        s->d.outputs_valid = 1;
    }
    *value = s->d.real[slot];
    return ST_OK;
}

Status core_get_integer(Instance *s, const char *function, size_t slot, int *value) {
    if (beyond(slot, (size_t)M_N_INTEGER)) {
        return fail(s, "%s: unknown value reference %lu (%d Integer variables)", function,
                    (unsigned long)slot, M_N_INTEGER);
    }
    *value = s->d.integer[slot];
    return ST_OK;
}

/* ------------------------------------------------------------------ Model Exchange */

static Status check_states(Instance *s, const char *function, const void *x, size_t nx) {
    if (M_N_STATES == 0 || s->type != IF_MODEL_EXCHANGE) {
        if (nx == 0) return ST_OK;
        return fail(s, "%s: %s has no continuous states in this interface", function,
                    M_MODEL_IDENTIFIER);
    }
    if (nx != (size_t)M_N_STATES || x == NULL) {
        return fail(s, "%s: expected %d states, got %lu", function, M_N_STATES, (unsigned long)nx);
    }
    return ST_OK;
}

Status core_set_time(Instance *s, const char *function, double t) {
    if (!allowed(s, function, MODE_EVENT | MODE_CONTINUOUS)) return ST_ERROR;
    if (!isfinite(t)) return fail(s, "%s: time is not finite", function);
    s->d.time = t;
    s->d.derivatives_valid = 0;
    return ST_OK;
}

#if M_N_STATES > 0
#define STATE_PTR(s) (&(s)->d.real[M_VR_X])
#define DERIVATIVE_PTR(s) (&(s)->d.real[M_VR_DX])
#else
#define STATE_PTR(s) ((s)->d.real)
#define DERIVATIVE_PTR(s) ((s)->d.real)
#endif

Status core_set_states(Instance *s, const char *function, const double x[], size_t nx) {
    size_t k;
    if (!allowed(s, function, MODE_EVENT | MODE_CONTINUOUS)) return ST_ERROR;
    if (check_states(s, function, x, nx) != ST_OK) return ST_ERROR;
    for (k = 0; k < nx; k++) {
        if (!isfinite(x[k])) {
            return fail(s, "%s: state %s = %g refused: states must be finite", function,
                        M_REAL_NAME[k + (size_t)(STATE_PTR(s) - s->d.real)], x[k]);
        }
    }
    if (nx > 0) memcpy(STATE_PTR(s), x, nx * sizeof(double));
    s->d.derivatives_valid = 0;
    s->d.outputs_valid = 0;
    return ST_OK;
}

Status core_get_states(Instance *s, const char *function, double x[], size_t nx) {
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (check_states(s, function, x, nx) != ST_OK) return ST_ERROR;
    if (nx > 0) memcpy(x, STATE_PTR(s), nx * sizeof(double));
    return ST_OK;
}

Status core_get_derivatives(Instance *s, const char *function, double dx[], size_t nx) {
    size_t k;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (check_states(s, function, dx, nx) != ST_OK) return ST_ERROR;
    if (nx == 0) return ST_OK;
    if (!s->d.derivatives_valid) {
        if (model_derivatives(s) != ST_OK) return ST_ERROR;
        for (k = 0; k < nx; k++) {
            if (!isfinite(DERIVATIVE_PTR(s)[k])) {
                return fail(s, "%s: a derivative is not finite at t = %.17g", function,
                            s->d.time);
            }
        }
        s->d.derivatives_valid = 1;
    }
    memcpy(dx, DERIVATIVE_PTR(s), nx * sizeof(double));
    return ST_OK;
}

Status core_get_nominals(Instance *s, const char *function, double x[], size_t nx) {
    size_t k;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (check_states(s, function, x, nx) != ST_OK) return ST_ERROR;
    for (k = 0; k < nx; k++) x[k] = M_REAL_NOMINAL[k + (size_t)(STATE_PTR(s) - s->d.real)];
    return ST_OK;
}

/* ------------------------------------------------------------------ directional derivatives */

Status core_directional_derivative(Instance *s, const char *function, const size_t unknown[],
                                   size_t n_unknown, const size_t known[], size_t n_known,
                                   const double dv_known[], double dv_unknown[]) {
    size_t i, j;
    if (!allowed(s, function, MODE_INITIALIZATION | MODES_RUNNING)) return ST_ERROR;
    if (!M_HAS_JACOBIAN) {
        return fail(s, "%s: not provided (%s has no Jacobian)", function, M_MODEL_IDENTIFIER);
    }
    if ((n_unknown > 0 && (unknown == NULL || dv_unknown == NULL))
        || (n_known > 0 && (known == NULL || dv_known == NULL))) {
        return fail(s, "%s: NULL array", function);
    }
    for (i = 0; i < n_unknown; i++) {
        if (beyond(unknown[i], (size_t)M_N_REAL) || M_REAL_JAC_ROW[unknown[i]] < 0) {
            return fail(s, "%s: %s is not an unknown of the Jacobian (an output or a state "
                        "derivative)", function,
                        beyond(unknown[i], (size_t)M_N_REAL) ? "the value reference"
                                                              : M_REAL_NAME[unknown[i]]);
        }
    }
    for (j = 0; j < n_known; j++) {
        if (beyond(known[j], (size_t)M_N_REAL) || M_REAL_JAC_COL[known[j]] < 0) {
            return fail(s, "%s: %s is not a known of the Jacobian (an input or a continuous "
                        "state)", function,
                        beyond(known[j], (size_t)M_N_REAL) ? "the value reference"
                                                            : M_REAL_NAME[known[j]]);
        }
        if (!isfinite(dv_known[j])) {
            return fail(s, "%s: the seed of %s is not finite", function, M_REAL_NAME[known[j]]);
        }
    }
    if (model_jacobian(s) != ST_OK) return ST_ERROR;
    for (i = 0; i < n_unknown; i++) {
        double sum = 0.0;
        int row = M_REAL_JAC_ROW[unknown[i]];
        for (j = 0; j < n_known; j++) {
            sum += s->jac[(size_t)M_REAL_JAC_COL[known[j]] * (size_t)M_ARRAY_LEN(M_JAC_ROWS)
                          + (size_t)row] * dv_known[j];
        }
        dv_unknown[i] = sum;
    }
    return ST_OK;
}

/* ------------------------------------------------------------------ FMU state */

Status core_get_state(Instance *s, const char *function, void **state) {
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (state == NULL) return fail(s, "%s: FMUstate is NULL", function);
    if (*state == NULL) {
        *state = s->alloc(1, sizeof(ModelData));
        if (*state == NULL) return fail(s, "%s: out of memory", function);
    }
    memcpy(*state, &s->d, sizeof(ModelData));
    return ST_OK;
}

Status core_set_state(Instance *s, const char *function, const void *state) {
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (state == NULL) return fail(s, "%s: FMUstate is NULL", function);
    memcpy(&s->d, state, sizeof(ModelData));
    return ST_OK;
}

Status core_free_state(Instance *s, const char *function, void **state) {
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (state == NULL) return ST_OK;
    if (*state != NULL) s->release(*state);
    *state = NULL;
    return ST_OK;
}

size_t core_serialized_size(void) { return sizeof(SerialHeader) + sizeof(ModelData); }

Status core_serialize(Instance *s, const char *function, const void *state, char *bytes,
                      size_t size) {
    SerialHeader header;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (state == NULL || bytes == NULL) return fail(s, "%s: NULL argument", function);
    if (size < core_serialized_size()) {
        return fail(s, "%s: buffer of %lu bytes is too small (%lu needed)", function,
                    (unsigned long)size, (unsigned long)core_serialized_size());
    }
    memset(&header, 0, sizeof header);
    memcpy(header.magic, SERIAL_MAGIC, sizeof header.magic);
    strncpy(header.guid, M_GUID, sizeof header.guid - 1);
    header.size = (unsigned long)sizeof(ModelData);
    memcpy(bytes, &header, sizeof header);
    memcpy(bytes + sizeof header, state, sizeof(ModelData));
    return ST_OK;
}

Status core_deserialize(Instance *s, const char *function, const char *bytes, size_t size,
                        void **state) {
    SerialHeader header;
    if (!allowed(s, function, MODES_ANY)) return ST_ERROR;
    if (bytes == NULL || state == NULL) return fail(s, "%s: NULL argument", function);
    if (size != core_serialized_size()) {
        return fail(s, "%s: %lu bytes is not a %s state (%lu expected)", function,
                    (unsigned long)size, M_MODEL_IDENTIFIER,
                    (unsigned long)core_serialized_size());
    }
    memcpy(&header, bytes, sizeof header);
    if (memcmp(header.magic, SERIAL_MAGIC, sizeof header.magic) != 0
        || strncmp(header.guid, M_GUID, sizeof header.guid) != 0
        || header.size != (unsigned long)sizeof(ModelData)) {
        return fail(s, "%s: the bytes are not a state of this %s build (GUID %s)", function,
                    M_MODEL_IDENTIFIER, M_GUID);
    }
    if (*state == NULL) {
        *state = s->alloc(1, sizeof(ModelData));
        if (*state == NULL) return fail(s, "%s: out of memory", function);
    }
    memcpy(*state, bytes + sizeof header, sizeof(ModelData));
    return ST_OK;
}
