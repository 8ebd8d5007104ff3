/*
 * casadi_unit.c - compiles the CasADi-generated maths (M_CASADI_SOURCE) into the FMU.
 *
 * The generated file (arm_casadi.c for RobotArm4, ctl_casadi.c for a controller) comes from
 * CasADi's CodeGenerator (see nnpid_cosim.fmus.generate) and is not edited. Two things are
 * set here, for that file only:
 *   - its symbols are hidden, so the shared library exports the fmi* functions alone,
 *     whatever the build system's visibility default;
 *   - -Wunused-parameter is silenced: every generated function has CasADi's fixed
 *     signature (arg, res, iw, w, mem) and not all of them use every argument. Every
 *     other warning of -Wall -Wextra stays on.
 * The system headers the generated file uses are included first, outside the hidden region.
 */

#include <math.h>

#include "model_variables.h"

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC visibility push(hidden)
#endif

#include M_CASADI_SOURCE

#if defined(__GNUC__)
#pragma GCC visibility pop
#pragma GCC diagnostic pop
#endif
