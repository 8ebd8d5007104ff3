/*
 * glue_core.h - the FMI-version-independent core shared by every FMU of nnpid-cosim.
 *
 * Hand-written. The pattern is that of the Modelica Reference-FMUs: the FMI 2.0 and FMI 3.0
 * API files (fmi2_glue.c, fmi3_glue.c) are thin layers over this core, and a small model
 * file (robotarm4_model.c, controller_model.c) implements the model_* functions below by
 * calling C that CasADi generated. The variable table comes from the generated
 * model_variables.h (slots, start values, ranges, GUID).
 *
 * Storage: every Real scalar has a slot in d.real[], every Integer/Enumeration scalar a
 * slot in d.integer[]; the FMI 2.0 value reference is the slot, FMI 3.0 maps a value
 * reference to (type, first slot, count) with the M3_* tables.
 *
 * Rules kept by the core: a refused call changes nothing (values are checked before any
 * is stored; a failed step leaves state and time as they were); errors and warnings are
 * always reported through the logger, the call trace (logCalls) only with debug logging.
 */

#ifndef GLUE_CORE_H
#define GLUE_CORE_H

#include <stddef.h>

#include "model_variables.h"

/* Status codes: the same numbers as fmi2Status and fmi3Status. */
typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

typedef enum { IF_MODEL_EXCHANGE = 0, IF_CO_SIMULATION = 1 } Interface;

enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INITIALIZATION = 1 << 1,
    MODE_STEP_COMPLETE = 1 << 2, /* Co-Simulation */
    MODE_EVENT = 1 << 3,         /* Model Exchange */
    MODE_CONTINUOUS = 1 << 4,    /* Model Exchange */
    MODE_TERMINATED = 1 << 5,
    MODE_CONFIGURATION = 1 << 6  /* FMI 3.0 */
};
#define MODES_ANY (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP_COMPLETE | MODE_EVENT \
                   | MODE_CONTINUOUS | MODE_TERMINATED | MODE_CONFIGURATION)
#define MODES_RUNNING (MODE_STEP_COMPLETE | MODE_EVENT | MODE_CONTINUOUS)
#define MODES_SETUP (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_CONFIGURATION)

#define M_ARRAY_LEN(n) ((n) > 0 ? (n) : 1)

/* Everything that makes up the FMU state: plain data, no pointers (copied by get/set
 * FMU state and serialized byte for byte). */
typedef struct {
    double real[M_ARRAY_LEN(M_N_REAL)];
    int integer[M_ARRAY_LEN(M_N_INTEGER)];
    double internal[M_ARRAY_LEN(M_N_INTERNAL)]; /* model state that is not a variable */
    double pending[M_ARRAY_LEN(M_N_INTERNAL)];  /* its next value, while outputs_valid */
    double time;
    int mode;
    int derivatives_valid;
    int outputs_valid;
    int pending_valid; /* d.pending belongs to the current internal state and inputs */
    long samples;      /* committed samples (sampled models) */
} ModelData;

typedef struct Instance Instance;
typedef void (*EmitFunction)(Instance *s, Status status, const char *category,
                             const char *message);

struct Instance {
    ModelData d;
    Interface type;
    char *name;
    void *(*alloc)(size_t n, size_t size);
    void (*release)(void *p);
    EmitFunction emit;   /* the API layer's logger bridge */
    void *host;          /* the API layer's callback data */
    int logging_on;
    int log_calls;
    /* CasADi scratch space */
    const double *arg[M_SZ_ARG];
    double *res[M_SZ_RES];
    int iw[M_SZ_IW];
    double w[M_SZ_W];
    /* the model's Jacobian d unknowns / d knowns (column-major), for directional derivatives */
    double jac[M_ARRAY_LEN(M_JAC_ROWS * M_JAC_COLS)];
};

#if defined(__GNUC__)
#define M_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define M_PRINTF(f, a)
#endif

/* logging */
Status fail(Instance *s, const char *fmt, ...) M_PRINTF(2, 3);
void warn(Instance *s, const char *fmt, ...) M_PRINTF(2, 3);
void trace(Instance *s, const char *fmt, ...) M_PRINTF(2, 3);
int allowed(Instance *s, const char *function, int modes);
const char *mode_name(int mode);

/* life cycle */
Instance *core_instantiate(const char *name, Interface type, void *(*alloc)(size_t, size_t),
                           void (*release)(void *), EmitFunction emit, void *host,
                           int logging_on);
void core_free(Instance *s);
void core_reset(Instance *s);
Status core_enter_initialization(Instance *s, const char *function);
Status core_exit_initialization(Instance *s, const char *function);
Status core_do_step(Instance *s, const char *function, double t, double h);
Status core_set_debug_logging(Instance *s, const char *function, int on, size_t n,
                              const char *const categories[]);

/* variables by slot; check every value first (check_*), then store all (store_*),
 * then call core_after_set once */
Status core_check_real(Instance *s, const char *function, size_t slot, double value);
void core_store_real(Instance *s, size_t slot, double value);
Status core_check_integer(Instance *s, const char *function, size_t slot, long value);
void core_store_integer(Instance *s, size_t slot, long value);
void core_after_set(Instance *s);
Status core_get_real(Instance *s, const char *function, size_t slot, double *value);
Status core_get_integer(Instance *s, const char *function, size_t slot, int *value);

/* Model Exchange */
Status core_set_time(Instance *s, const char *function, double t);
Status core_set_states(Instance *s, const char *function, const double x[], size_t nx);
Status core_get_states(Instance *s, const char *function, double x[], size_t nx);
Status core_get_derivatives(Instance *s, const char *function, double dx[], size_t nx);
Status core_get_nominals(Instance *s, const char *function, double x[], size_t nx);

/* directional derivatives: dv_unknown = J[unknown, known] dv_known (by slots) */
Status core_directional_derivative(Instance *s, const char *function, const size_t unknown[],
                                   size_t n_unknown, const size_t known[], size_t n_known,
                                   const double dv_known[], double dv_unknown[]);

/* FMU state */
Status core_get_state(Instance *s, const char *function, void **state);
Status core_set_state(Instance *s, const char *function, const void *state);
Status core_free_state(Instance *s, const char *function, void **state);
size_t core_serialized_size(void);
Status core_serialize(Instance *s, const char *function, const void *state, char *bytes,
                      size_t size);
Status core_deserialize(Instance *s, const char *function, const char *bytes, size_t size,
                        void **state);

/* ------------------------------------------------------------------ the model file */

/* the initial continuous/internal state from the parameters (setup modes) */
void model_initial_state(Instance *s);
/* cross-parameter checks at the end of initialization */
Status model_check_parameters(Instance *s);
/* the derivative slots (Model Exchange; models without states return ST_OK) */
Status model_derivatives(Instance *s);
/* the calculated outputs (called before a calculated slot is read, if !outputs_valid) */
Status model_outputs(Instance *s);
/* the Jacobian d unknowns / d knowns of the current state and inputs into s->jac
 * (column-major, M_JAC_ROWS x M_JAC_COLS; models without one return ST_ERROR) */
Status model_jacobian(Instance *s);
/* advance from t by h; on failure nothing may change; it says whether the outputs
 * (d.outputs_valid) still hold after the step */
Status model_do_step(Instance *s, double t, double h);

#endif /* GLUE_CORE_H */
