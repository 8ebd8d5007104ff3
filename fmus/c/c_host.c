/*
 * c_host.c - drive nnpid-cosim FMUs from plain C (no Python): dlopen, FMI 2.0 or 3.0 CS.
 *
 * An example and a test tool; it is not part of any FMU. It reads each FMU's
 * modelDescription.xml from the unzipped folder (fmiVersion, modelIdentifier, GUID or
 * instantiationToken, value references by name), so it needs no generated header:
 *
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -I<fmpy>/c-code c_host.c -o c_host -ldl
 *
 * Usage:
 *   c_host plant <RobotArm4 dir> <payload kg> <step s> [scheme substeps] < inputs
 *       stdin : one line per step: u[1..4] (V) and tau_d[1..4] (N m)
 *       stdout: "steps <n>", "t <time>", "x <q[1..4] qd[1..4] i[1..4]>" after the last
 *               step (%.17g), "us_per_step <mean wall time of set + doStep + get>"
 *   c_host loop <RobotArm4 dir> <controller dir> <payload kg> <step s> < inputs
 *       a closed loop: at t_k the controller gets r(t_k) and y = q(t_k), its u(t_k) goes
 *       to the plant, then both step from t_k to t_k + h
 *       stdin : one line per step: r[1..4] (rad) and tau_d[1..4] (N m)
 *       stdout: one line "q <t_k+1> <q[1..4]>" per step, then "us_per_step ..."
 * Exit status 0 when every FMI call returned OK, the time after step n is n*h and the
 * outputs stayed finite; 1 otherwise (the reason goes to stderr).
 */

#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_STEPS 1000000
#define MAX_PORT 8

/* ------------------------------------------------------------------ the model description */

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    long n;
    char *text;
    if (f == NULL) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = (char *)malloc((size_t)n + 1);
    if (text == NULL || fread(text, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(text);
        return NULL;
    }
    text[n] = '\0';
    fclose(f);
    return text;
}

/* The value of attribute `attr` in the first element from `from` on, copied into out. */
static int attribute(const char *from, const char *attr, char *out, size_t n) {
    char key[64];
    const char *p, *end, *stop = strchr(from, '>');
    snprintf(key, sizeof key, " %s=\"", attr);
    p = strstr(from, key);
    if (p == NULL || (stop != NULL && p > stop)) return 0;
    p += strlen(key);
    end = strchr(p, '"');
    if (end == NULL || (size_t)(end - p) >= n) return 0;
    memcpy(out, p, (size_t)(end - p));
    out[end - p] = '\0';
    return 1;
}

/* The value reference of the variable called `name`, or -1. */
static long value_reference(const char *xml, const char *name) {
    char key[128], vr[32];
    const char *p;
    snprintf(key, sizeof key, " name=\"%s\"", name);
    p = strstr(xml, key);
    if (p == NULL) return -1;
    while (p > xml && *p != '<') p--; /* the start of the element */
    if (!attribute(p, "valueReference", vr, sizeof vr)) return -1;
    return atol(vr);
}

/* ------------------------------------------------------------------ one FMU */

typedef struct {
    int version;
    void *lib;
    void *instance;
    char *xml;
    char id[128];
    /* FMI 2.0 */
    fmi2InstantiateTYPE *instantiate2;
    fmi2FreeInstanceTYPE *free2;
    fmi2SetupExperimentTYPE *setup2;
    fmi2EnterInitializationModeTYPE *enter2;
    fmi2ExitInitializationModeTYPE *exit2;
    fmi2SetRealTYPE *set_real2;
    fmi2GetRealTYPE *get_real2;
    fmi2SetIntegerTYPE *set_int2;
    fmi2DoStepTYPE *step2;
    fmi2TerminateTYPE *terminate2;
    /* FMI 3.0 */
    fmi3InstantiateCoSimulationTYPE *instantiate3;
    fmi3FreeInstanceTYPE *free3;
    fmi3EnterInitializationModeTYPE *enter3;
    fmi3ExitInitializationModeTYPE *exit3;
    fmi3SetFloat64TYPE *set_real3;
    fmi3GetFloat64TYPE *get_real3;
    fmi3SetInt64TYPE *set_int3;
    fmi3DoStepTYPE *step3;
    fmi3TerminateTYPE *terminate3;
} Fmu;

/* n values of one variable: FMI 2.0 scalars base[1..n] (or base if n == 0), FMI 3.0 one
 * array or scalar base */
typedef struct {
    unsigned int vr[MAX_PORT];
    size_t n_vr, n_values;
} Port;

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category, name, (int)status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)env;
    fprintf(stderr, "[%s] (status %d): %s\n", category, (int)status, message);
}

static void *symbol(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (p == NULL) {
        fprintf(stderr, "c_host: %s is not exported by %s: %s\n", name, f->id, dlerror());
        exit(1);
    }
    return p;
}

#define LOAD(field, name) *(void **)(&f->field) = symbol(f, name)

static int port(const Fmu *f, const char *base, size_t n, Port *p) {
    char name[128];
    size_t k;
    long vr;
    memset(p, 0, sizeof *p);
    if (f->version == 3 || n == 0) {
        vr = value_reference(f->xml, base);
        if (vr < 0) goto missing;
        p->vr[0] = (unsigned int)vr;
        p->n_vr = 1;
        p->n_values = n == 0 ? 1 : n;
        return 1;
    }
    for (k = 0; k < n && k < MAX_PORT; k++) {
        snprintf(name, sizeof name, "%s[%lu]", base, (unsigned long)k + 1);
        vr = value_reference(f->xml, name);
        if (vr < 0) goto missing;
        p->vr[k] = (unsigned int)vr;
    }
    p->n_vr = p->n_values = n;
    return 1;
missing:
    fprintf(stderr, "c_host: %s has no variable %s\n", f->id, base);
    return 0;
}

static int load(Fmu *f, const char *dir, const char *instance_name) {
    char path[4096], version[16], guid[128];
    fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};
    memset(f, 0, sizeof *f);
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f->xml = read_file(path);
    if (f->xml == NULL) {
        fprintf(stderr, "c_host: cannot read %s\n", path);
        return 0;
    }
    if (!attribute(strstr(f->xml, "<fmiModelDescription"), "fmiVersion", version,
                   sizeof version)
        || !attribute(strstr(f->xml, "<CoSimulation"), "modelIdentifier", f->id, sizeof f->id)) {
        fprintf(stderr, "c_host: %s is not a Co-Simulation model description\n", path);
        return 0;
    }
    f->version = version[0] == '3' ? 3 : 2;
    if (!attribute(strstr(f->xml, "<fmiModelDescription"),
                   f->version == 3 ? "instantiationToken" : "guid", guid, sizeof guid)) {
        fprintf(stderr, "c_host: %s has no GUID\n", path);
        return 0;
    }
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir,
             f->version == 3 ? "x86_64-linux" : "linux64", f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        fprintf(stderr, "c_host: dlopen failed: %s\n", dlerror());
        return 0;
    }
    if (f->version == 2) {
        LOAD(instantiate2, "fmi2Instantiate");
        LOAD(free2, "fmi2FreeInstance");
        LOAD(setup2, "fmi2SetupExperiment");
        LOAD(enter2, "fmi2EnterInitializationMode");
        LOAD(exit2, "fmi2ExitInitializationMode");
        LOAD(set_real2, "fmi2SetReal");
        LOAD(get_real2, "fmi2GetReal");
        LOAD(set_int2, "fmi2SetInteger");
        LOAD(step2, "fmi2DoStep");
        LOAD(terminate2, "fmi2Terminate");
        f->instance = f->instantiate2(instance_name, fmi2CoSimulation, guid, "", &callbacks2,
                                      fmi2False, fmi2False);
    } else {
        LOAD(instantiate3, "fmi3InstantiateCoSimulation");
        LOAD(free3, "fmi3FreeInstance");
        LOAD(enter3, "fmi3EnterInitializationMode");
        LOAD(exit3, "fmi3ExitInitializationMode");
        LOAD(set_real3, "fmi3SetFloat64");
        LOAD(get_real3, "fmi3GetFloat64");
        LOAD(set_int3, "fmi3SetInt64");
        LOAD(step3, "fmi3DoStep");
        LOAD(terminate3, "fmi3Terminate");
        f->instance = f->instantiate3(instance_name, guid, NULL, fmi3False, fmi3False, fmi3False,
                                      fmi3False, NULL, 0, NULL, logger3, NULL);
    }
    if (f->instance == NULL) {
        fprintf(stderr, "c_host: instantiating %s failed\n", f->id);
        return 0;
    }
    return 1;
}

static int set_reals(Fmu *f, const Port *p, const double *values) {
    if (f->version == 2) return f->set_real2(f->instance, p->vr, p->n_vr, values) == fmi2OK;
    return f->set_real3(f->instance, p->vr, p->n_vr, values, p->n_values) == fmi3OK;
}

static int get_reals(Fmu *f, const Port *p, double *values) {
    if (f->version == 2) return f->get_real2(f->instance, p->vr, p->n_vr, values) == fmi2OK;
    return f->get_real3(f->instance, p->vr, p->n_vr, values, p->n_values) == fmi3OK;
}

static int set_int(Fmu *f, const char *name, int value) {
    long vr = value_reference(f->xml, name);
    unsigned int r = (unsigned int)vr;
    if (vr < 0) return 0;
    fmi3Int64 wide = value;
    if (f->version == 2) return f->set_int2(f->instance, &r, 1, &value) == fmi2OK;
    return f->set_int3(f->instance, &r, 1, &wide, 1) == fmi3OK;
}

static int initialize(Fmu *f) {
    if (f->version == 2) {
        return f->setup2(f->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK
               && f->enter2(f->instance) == fmi2OK && f->exit2(f->instance) == fmi2OK;
    }
    return f->enter3(f->instance, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK
           && f->exit3(f->instance) == fmi3OK;
}

static int step(Fmu *f, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    if (f->version == 2) return f->step2(f->instance, t, h, fmi2True) == fmi2OK;
    return f->step3(f->instance, t, h, fmi3True, &event, &terminate, &early, &last) == fmi3OK;
}

static void unload(Fmu *f) {
    if (f->instance != NULL) {
        if (f->version == 2) {
            f->terminate2(f->instance);
            f->free2(f->instance);
        } else {
            f->terminate3(f->instance);
            f->free3(f->instance);
        }
    }
    if (f->lib != NULL) dlclose(f->lib);
    free(f->xml);
}

#define CHECK(call)                                                                           \
    do {                                                                                      \
        if (!(call)) {                                                                        \
            fprintf(stderr, "c_host: %s failed\n", #call);                                   \
            return 1;                                                                         \
        }                                                                                     \
    } while (0)

static double seconds(const struct timespec *a, const struct timespec *b) {
    return (double)(b->tv_sec - a->tv_sec) + 1e-9 * (double)(b->tv_nsec - a->tv_nsec);
}

static int read_line(double *values, int n, long line) {
    int k, got = 0;
    for (k = 0; k < n; k++) got += scanf("%lf", &values[k]);
    if (got <= 0) return 0;
    if (got != n || line >= MAX_STEPS) {
        fprintf(stderr, "c_host: bad input line %ld\n", line + 1);
        exit(1);
    }
    return 1;
}

/* ------------------------------------------------------------------ the two programs */

static int run_plant(int argc, char **argv) {
    Fmu arm;
    Port u, tau, q, qd, i, payload_port;
    double in[8], x[12], payload = atof(argv[3]), h = atof(argv[4]), t = 0.0, busy = 0.0;
    struct timespec t0, t1;
    long n = 0;
    int k;
    CHECK(load(&arm, argv[2], "arm"));
    CHECK(port(&arm, "u", 4, &u) && port(&arm, "tau_d", 4, &tau) && port(&arm, "q", 4, &q)
          && port(&arm, "qd", 4, &qd) && port(&arm, "i", 4, &i)
          && port(&arm, "payload", 0, &payload_port));
    CHECK(set_reals(&arm, &payload_port, &payload));
    if (argc == 7) CHECK(set_int(&arm, "scheme", atoi(argv[5]))
                         && set_int(&arm, "substeps", atoi(argv[6])));
    CHECK(initialize(&arm));
    while (read_line(in, 8, n)) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        CHECK(set_reals(&arm, &u, in) && set_reals(&arm, &tau, in + 4));
        CHECK(step(&arm, t, h));
        CHECK(get_reals(&arm, &q, x) && get_reals(&arm, &qd, x + 4) && get_reals(&arm, &i, x + 8));
        clock_gettime(CLOCK_MONOTONIC, &t1);
        busy += seconds(&t0, &t1);
        n++;
        t = (double)n * h; /* time as n*h: never accumulated */
        for (k = 0; k < 12; k++) {
            if (!isfinite(x[k])) {
                fprintf(stderr, "c_host: output %d is not finite after step %ld\n", k, n);
                return 1;
            }
        }
    }
    unload(&arm);
    printf("steps %ld\nt %.17g\nx", n, t);
    for (k = 0; k < 12; k++) printf(" %.17g", x[k]);
    printf("\nus_per_step %.4f\n", n > 0 ? 1e6 * busy / (double)n : 0.0);
    return n > 0 ? 0 : 1;
}

static int run_loop(char **argv) {
    Fmu arm, ctl;
    Port arm_u, arm_tau, arm_q, arm_payload, ctl_r, ctl_y, ctl_u;
    double in[8], q[4], u[4], payload = atof(argv[4]), h = atof(argv[5]), t = 0.0, busy = 0.0;
    struct timespec t0, t1;
    long n = 0;
    int k;
    CHECK(load(&arm, argv[2], "arm") && load(&ctl, argv[3], "controller"));
    CHECK(port(&arm, "u", 4, &arm_u) && port(&arm, "tau_d", 4, &arm_tau)
          && port(&arm, "q", 4, &arm_q) && port(&arm, "payload", 0, &arm_payload));
    CHECK(port(&ctl, "r", 4, &ctl_r) && port(&ctl, "y", 4, &ctl_y) && port(&ctl, "u", 4, &ctl_u));
    CHECK(set_reals(&arm, &arm_payload, &payload));
    CHECK(initialize(&arm) && initialize(&ctl));
    CHECK(get_reals(&arm, &arm_q, q));
    while (read_line(in, 8, n)) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        CHECK(set_reals(&ctl, &ctl_r, in) && set_reals(&ctl, &ctl_y, q));
        CHECK(get_reals(&ctl, &ctl_u, u));     /* direct feedthrough: sample k's output */
        CHECK(set_reals(&arm, &arm_u, u) && set_reals(&arm, &arm_tau, in + 4));
        CHECK(step(&ctl, t, h) && step(&arm, t, h));
        CHECK(get_reals(&arm, &arm_q, q));
        clock_gettime(CLOCK_MONOTONIC, &t1);
        busy += seconds(&t0, &t1);
        n++;
        t = (double)n * h;
        printf("q %.17g", t);
        for (k = 0; k < 4; k++) {
            if (!isfinite(q[k])) {
                fprintf(stderr, "c_host: q[%d] is not finite after step %ld\n", k + 1, n);
                return 1;
            }
            printf(" %.17g", q[k]);
        }
        printf("\n");
    }
    unload(&ctl);
    unload(&arm);
    printf("us_per_step %.4f\n", n > 0 ? 1e6 * busy / (double)n : 0.0);
    return n > 0 ? 0 : 1;
}

int main(int argc, char **argv) {
    if (argc >= 5 && strcmp(argv[1], "plant") == 0 && (argc == 5 || argc == 7)) {
        return run_plant(argc, argv);
    }
    if (argc == 6 && strcmp(argv[1], "loop") == 0) return run_loop(argv);
    fprintf(stderr, "usage: c_host plant <RobotArm4 dir> <payload kg> <step s> "
                    "[scheme substeps] < inputs\n"
                    "       c_host loop <RobotArm4 dir> <controller dir> <payload kg> "
                    "<step s> < inputs\n");
    return 1;
}
