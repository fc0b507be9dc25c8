/*
 * r3fmu_fmi3.c: every function of FMI 3.0 (fmi3Functions.h) mapped onto the robot3 FMU core.
 * Co-Simulation without event mode: Model Exchange, Scheduled Execution, clocks, configuration mode,
 * derivatives and the types the FMU has no variables of return fmi3Error with a log message.
 * All variables are scalars (see fmus/variables.py), so nValues must equal nValueReferences.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "r3fmu_glue.h"

#define R3FMU_INST(c) ((r3fmu_instance *)(c))
#define R3FMU_GUARD(c)                                                                                          \
    do {                                                                                                        \
        if (!r3fmu_valid(R3FMU_INST(c))) return fmi3Error;                                                      \
    } while (0)
#define R3FMU_UNSUP(fn, why) return (fmi3Status)r3fmu_unsupported(R3FMU_INST(instance), fn, why)

static void r3fmu3_logger(const r3fmu_instance *inst, int status, const char *category, const char *message) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)inst->cb;
    cb((fmi3InstanceEnvironment)inst->env, (fmi3Status)status, category, message);
}

static void *r3fmu3_calloc(size_t n, size_t size) { return calloc(n, size); }
static void r3fmu3_free(void *p) { free(p); }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_set_debug_logging(R3FMU_INST(instance), "fmi3SetDebugLogging", loggingOn, nCategories,
                                               categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: not supported: this FMU is Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: eventModeUsed = true is not supported (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: requiredIntermediateVariables are not supported "
                       "(providesIntermediateUpdate is false); pass none");
        return NULL;
    }
    return (fmi3Instance)r3fmu_new(3, "fmi3InstantiateCoSimulation", instanceName, instantiationToken,
                                   instanceEnvironment, r3fmu3_logger, (r3fmu_any_fn)logMessage, r3fmu3_calloc,
                                   r3fmu3_free, loggingOn);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: not supported: this FMU is Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { r3fmu_delete(R3FMU_INST(instance)); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    r3fmu_instance *inst = R3FMU_INST(instance);
    r3fmu_status st;
    (void)toleranceDefined; (void)tolerance;
    R3FMU_GUARD(instance);
    st = r3fmu_setup(inst, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime);
    if (st != R3FMU_OK) return (fmi3Status)st;
    return (fmi3Status)r3fmu_enter_init(inst, "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_exit_init(R3FMU_INST(instance), "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3EnterEventMode", "hasEventMode is false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_terminate(R3FMU_INST(instance), "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_reset(R3FMU_INST(instance), "fmi3Reset");
}

static int r3fmu3_bad_count(r3fmu_instance *inst, const char *fn, size_t nvr, size_t nValues) {
    if (nvr == nValues) return 0;
    r3fmu_log(inst, R3FMU_ERROR, "%s: nValues = %lu but nValueReferences = %lu (all variables are scalars)", fn,
              (unsigned long)nValues, (unsigned long)nvr);
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    R3FMU_GUARD(instance);
    if (r3fmu3_bad_count(R3FMU_INST(instance), "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)r3fmu_get(R3FMU_INST(instance), "fmi3GetFloat64", R3FMU_REAL, valueReferences,
                                 nValueReferences, values, NULL);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    R3FMU_GUARD(instance);
    if (r3fmu3_bad_count(R3FMU_INST(instance), "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)r3fmu_get(R3FMU_INST(instance), "fmi3GetInt32", R3FMU_INTEGER, valueReferences,
                                 nValueReferences, NULL, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    R3FMU_GUARD(instance);
    if (r3fmu3_bad_count(R3FMU_INST(instance), "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)r3fmu_set(R3FMU_INST(instance), "fmi3SetFloat64", R3FMU_REAL, valueReferences,
                                 nValueReferences, values, NULL);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    R3FMU_GUARD(instance);
    if (r3fmu3_bad_count(R3FMU_INST(instance), "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)r3fmu_set(R3FMU_INST(instance), "fmi3SetInt32", R3FMU_INTEGER, valueReferences,
                                 nValueReferences, NULL, values);
}

/* Types this FMU has no variables of: OK for an empty request, else Error naming the value reference. */
#define R3FMU3_NO_GET(NAME, T)                                                                                  \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,   \
                    T values[], size_t nValues) {                                                               \
        (void)values; (void)nValues;                                                                            \
        R3FMU_GUARD(instance);                                                                                  \
        return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), #NAME, valueReferences, nValueReferences);   \
    }
#define R3FMU3_NO_SET(NAME, T)                                                                                  \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,   \
                    const T values[], size_t nValues) {                                                         \
        (void)values; (void)nValues;                                                                            \
        R3FMU_GUARD(instance);                                                                                  \
        return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), #NAME, valueReferences, nValueReferences);   \
    }

R3FMU3_NO_GET(fmi3GetFloat32, fmi3Float32)
R3FMU3_NO_GET(fmi3GetInt8, fmi3Int8)
R3FMU3_NO_GET(fmi3GetUInt8, fmi3UInt8)
R3FMU3_NO_GET(fmi3GetInt16, fmi3Int16)
R3FMU3_NO_GET(fmi3GetUInt16, fmi3UInt16)
R3FMU3_NO_GET(fmi3GetUInt32, fmi3UInt32)
R3FMU3_NO_GET(fmi3GetInt64, fmi3Int64)
R3FMU3_NO_GET(fmi3GetUInt64, fmi3UInt64)
R3FMU3_NO_GET(fmi3GetBoolean, fmi3Boolean)
R3FMU3_NO_GET(fmi3GetString, fmi3String)
R3FMU3_NO_SET(fmi3SetFloat32, fmi3Float32)
R3FMU3_NO_SET(fmi3SetInt8, fmi3Int8)
R3FMU3_NO_SET(fmi3SetUInt8, fmi3UInt8)
R3FMU3_NO_SET(fmi3SetInt16, fmi3Int16)
R3FMU3_NO_SET(fmi3SetUInt16, fmi3UInt16)
R3FMU3_NO_SET(fmi3SetUInt32, fmi3UInt32)
R3FMU3_NO_SET(fmi3SetInt64, fmi3Int64)
R3FMU3_NO_SET(fmi3SetUInt64, fmi3UInt64)
R3FMU3_NO_SET(fmi3SetBoolean, fmi3Boolean)
R3FMU3_NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), "fmi3GetBinary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), "fmi3SetBinary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)values;
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), "fmi3GetClock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)values;
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_no_such_type(R3FMU_INST(instance), "fmi3SetClock", valueReferences, nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetNumberOfVariableDependencies", "dependencies are declared in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetVariableDependencies", "dependencies are declared in modelDescription.xml only");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_get_state(R3FMU_INST(instance), "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_set_state(R3FMU_INST(instance), "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_free_state(R3FMU_INST(instance), "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_serialized_size_of(R3FMU_INST(instance), "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_serialize(R3FMU_INST(instance), "fmi3SerializeFMUState", FMUState,
                                       (char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    R3FMU_GUARD(instance);
    return (fmi3Status)r3fmu_deserialize(R3FMU_INST(instance), "fmi3DeserializeFMUState",
                                         (const char *)serializedState, size, FMUState);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives is false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetIntervalDecimal", "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetIntervalFraction", "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetShiftDecimal", "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetShiftFraction", "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetIntervalDecimal", "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetIntervalFraction", "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetShiftDecimal", "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetShiftFraction", "no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3EvaluateDiscreteStates", "no event mode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3UpdateDiscreteStates", "no event mode");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3EnterContinuousTimeMode", "Model Exchange function");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3CompletedIntegratorStep", "Model Exchange function");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetTime", "Model Exchange function");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3SetContinuousStates", "Model Exchange function");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetContinuousStateDerivatives", "Model Exchange function");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetEventIndicators", "Model Exchange function");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetContinuousStates", "Model Exchange function");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetNominalsOfContinuousStates", "Model Exchange function");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetNumberOfEventIndicators", "Model Exchange function");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetNumberOfContinuousStates", "Model Exchange function");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3EnterStepMode", "no event mode: exitInitializationMode enters Step Mode directly");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    r3fmu_instance *inst = R3FMU_INST(instance);
    r3fmu_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    R3FMU_GUARD(instance);
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL)
        return (fmi3Status)r3fmu_log(inst, R3FMU_ERROR, "fmi3DoStep: an output argument pointer is NULL");
    st = r3fmu_do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->d.time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    R3FMU_GUARD(instance);
    R3FMU_UNSUP("fmi3ActivateModelPartition", "Scheduled Execution function");
}
