/*
 * fmi3_stubs.c - the FMI 3.0 functions that nnpid-cosim FMUs do not provide.
 *
 * Hand-written and model-independent, beside fmi3_glue.c. The typed accessors of the
 * types the FMUs have no variables of (Float32, the 8/16/64-bit and unsigned integers,
 * Boolean, String, Binary) succeed on empty requests and refuse anything else with a
 * message; clocks, variable dependencies, directional and adjoint derivatives and output
 * derivatives are refused with a message saying why.
 */

#include "fmi3Functions.h"
#include "glue_core.h"

#define S ((Instance *)instance)

/* ------------------------------------------------------------------ the other types */

#define NO_VARIABLES(function, ctype)                                                        \
    FMI3_Export fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[],    \
                                    size_t nvr, ctype values[], size_t nValues) {            \
        Instance *s = S;                                                                     \
        (void)vr;                                                                            \
        (void)values;                                                                        \
        (void)nValues;                                                                       \
        if (!allowed(s, #function, MODES_ANY)) return fmi3Error;                             \
        if (nvr == 0) return fmi3OK;                                                         \
        return (fmi3Status)fail(s, "%s: %s has no variables of this type (it has Float64, "   \
                                "Int64 and Enumeration variables only)", #function,          \
                                M_MODEL_IDENTIFIER);                                         \
    }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, fmi3Int16)
NO_VARIABLES(fmi3GetInt32, fmi3Int32)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES(fmi3GetBoolean, fmi3Boolean)
NO_VARIABLES(fmi3GetString, fmi3String)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES(fmi3SetInt32, const fmi3Int32)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES(fmi3SetBoolean, const fmi3Boolean)
NO_VARIABLES(fmi3SetString, const fmi3String)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                     size_t nvr, size_t valueSizes[], fmi3Binary values[],
                                     size_t nValues) {
    (void)valueSizes;
    return fmi3GetUInt8(instance, vr, nvr, (fmi3UInt8 *)(void *)values, nValues);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                     size_t nvr, const size_t valueSizes[],
                                     const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return fmi3SetUInt8(instance, vr, nvr, (const fmi3UInt8 *)(const void *)values, nValues);
}

#define NO_CLOCKS(function, ...)                                                             \
    FMI3_Export fmi3Status function(fmi3Instance instance, __VA_ARGS__) {                    \
        if (instance == NULL) return fmi3Error;                                              \
        return (fmi3Status)fail(S, "%s: %s has no clocks", #function, M_MODEL_IDENTIFIER);   \
    }

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
NO_CLOCKS(fmi3GetClock, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
NO_CLOCKS(fmi3SetClock, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
NO_CLOCKS(fmi3GetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr,
          fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t nvr,
          fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetShiftDecimal, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
NO_CLOCKS(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
          fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr,
          const fmi3Float64 intervals[])
NO_CLOCKS(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t nvr,
          const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t nvr,
          const fmi3Float64 shifts[])
NO_CLOCKS(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t nvr,
          const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3ActivateModelPartition, fmi3ValueReference clockReference,
          fmi3Float64 activationTime)

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies) {
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fail(S, "fmi3GetNumberOfVariableDependencies: not provided (the "
                            "dependencies are in the modelDescription.xml)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(
    fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
    fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
    fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fail(S, "fmi3GetVariableDependencies: not provided (the dependencies "
                            "are in the modelDescription.xml)");
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity) {
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fail(S, "fmi3GetAdjointDerivative: not provided "
                            "(providesAdjointDerivatives is false)");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                                const fmi3ValueReference vr[], size_t nvr,
                                                const fmi3Int32 orders[], fmi3Float64 values[],
                                                size_t nValues) {
    if (instance == NULL) return fmi3Error;
    return (fmi3Status)fail(S, "fmi3GetOutputDerivatives: not supported "
                            "(maxOutputDerivativeOrder is 0)");
}

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    if (instance == NULL) return fmi3Error;
    return fmi3OK; /* no discrete states */
}
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

