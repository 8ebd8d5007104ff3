/*
 * c_host.c - drive the RobotArm4 FMU binary from plain C (no Python): dlopen, FMI 2.0 CS.
 *
 * An example and a test tool; it is not part of the FMU. Build it against the FMI headers
 * and the FMU's generated sources/RobotArm4_variables.h (value references, GUID):
 *
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -I<fmi headers> -I<fmu>/sources c_host.c \
 *       -o c_host -ldl
 *
 * Usage: c_host <path to RobotArm4.so> <payload kg> <step size s> [scheme substeps] < inputs
 *   stdin : one line per communication step: u[1..4] (V) and tau_d[1..4] (N m)
 *   stdout: "t <time>", "x <q[1..4] qd[1..4] i[1..4]>" after the last step (%.17g), and
 *           "us_per_step <mean wall time of set inputs + fmi2DoStep + get outputs>"
 * Exit status 0 when every FMI call returned fmi2OK, the time after step n is n*h and the
 * state stayed finite; 1 otherwise (the reason goes to stderr).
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
#include "RobotArm4_variables.h"

#define MAX_STEPS 1000000

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category, name, (int)status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *load(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "c_host: %s is not exported: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}

#define LOAD(type, name) type *name; *(void **)(&name) = load(lib, #name)
#define CHECK(call)                                                                           \
    do {                                                                                      \
        fmi2Status status_ = (call);                                                          \
        if (status_ != fmi2OK) {                                                              \
            fprintf(stderr, "c_host: %s returned %d\n", #call, (int)status_);               \
            return 1;                                                                         \
        }                                                                                     \
    } while (0)

int main(int argc, char **argv) {
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference vr_in[2 * RA4_N_JOINTS], vr_x[RA4_N_STATES];
    fmi2ValueReference vr_payload = RA4_REAL_payload;
    fmi2ValueReference vr_int[2] = {RA4_INTEGER_scheme, RA4_INTEGER_substeps};
    fmi2Integer ints[2] = {0, 0};
    fmi2Real in[2 * RA4_N_JOINTS], x[RA4_N_STATES] = {0.0}, payload, h, t = 0.0;
    struct timespec t0, t1;
    double busy = 0.0;
    long n = 0;
    int k;

    if (argc != 4 && argc != 6) {
        fprintf(stderr, "usage: c_host <RobotArm4.so> <payload kg> <step size s> "
                        "[scheme substeps] < inputs\n");
        return 1;
    }
    payload = atof(argv[2]);
    h = atof(argv[3]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "c_host: dlopen failed: %s\n", dlerror());
        return 1;
    }
    {
        LOAD(fmi2InstantiateTYPE, fmi2Instantiate);
        LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance);
        LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment);
        LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
        LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode);
        LOAD(fmi2SetRealTYPE, fmi2SetReal);
        LOAD(fmi2SetIntegerTYPE, fmi2SetInteger);
        LOAD(fmi2GetRealTYPE, fmi2GetReal);
        LOAD(fmi2DoStepTYPE, fmi2DoStep);
        LOAD(fmi2TerminateTYPE, fmi2Terminate);

        for (k = 0; k < 2 * RA4_N_JOINTS; k++) vr_in[k] = RA4_VR_U + k; /* u, then tau_d */
        for (k = 0; k < RA4_N_STATES; k++) vr_x[k] = RA4_VR_X + k;

        c = fmi2Instantiate("c_host", fmi2CoSimulation, RA4_GUID, "", &callbacks, fmi2False,
                            fmi2False);
        if (c == NULL) {
            fprintf(stderr, "c_host: fmi2Instantiate returned NULL\n");
            return 1;
        }
        CHECK(fmi2SetReal(c, &vr_payload, 1, &payload));
        if (argc == 6) {
            ints[0] = atoi(argv[4]);
            ints[1] = atoi(argv[5]);
            CHECK(fmi2SetInteger(c, vr_int, 2, ints));
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2ExitInitializationMode(c));
        for (;;) {
            int read = 0;
            for (k = 0; k < 2 * RA4_N_JOINTS; k++) read += scanf("%lf", &in[k]);
            if (read <= 0) break;
            if (read != 2 * RA4_N_JOINTS || n >= MAX_STEPS) {
                fprintf(stderr, "c_host: bad input line %ld\n", n + 1);
                return 1;
            }
            clock_gettime(CLOCK_MONOTONIC, &t0);
            CHECK(fmi2SetReal(c, vr_in, 2 * RA4_N_JOINTS, in));
            CHECK(fmi2DoStep(c, t, h, fmi2True));
            CHECK(fmi2GetReal(c, vr_x, RA4_N_STATES, x));
            clock_gettime(CLOCK_MONOTONIC, &t1);
            busy += (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
            n++;
            t = (double)n * h; /* time as n*h: never accumulated */
            for (k = 0; k < RA4_N_STATES; k++) {
                if (!isfinite(x[k])) {
                    fprintf(stderr, "c_host: state %d is not finite after step %ld\n", k, n);
                    return 1;
                }
            }
        }
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
    dlclose(lib);
    printf("steps %ld\nt %.17g\nx", n, t);
    for (k = 0; k < RA4_N_STATES; k++) printf(" %.17g", x[k]);
    printf("\nus_per_step %.4f\n", n > 0 ? 1e6 * busy / (double)n : 0.0);
    return n > 0 ? 0 : 1;
}
