/* FMI 2.0 co-simulation glue: thin wrappers over instance.c. Unsupported functions refuse. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

typedef struct {
    PlantInstance inst;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Fmi2Instance;

#define INST ((PlantInstance *)c)
#define CHECK_INSTANCE() do { if (!c) return fmi2Error; } while (0)

static fmi2Status to_fmi2(InstStatus s) {
    return s == INST_OK ? fmi2OK : (s == INST_WARNING ? fmi2Warning : fmi2Error);
}

static void log_fmi2(PlantInstance *inst, InstStatus st, const char *cat, const char *msg) {
    Fmi2Instance *f = (Fmi2Instance *)inst;
    if (!f->logger) return;
    /* the FMI 2.0 logger takes a printf format: pass the text with any '%' neutralised */
    char buf[512];
    size_t i = 0;
    for (; msg[i] && i < sizeof buf - 1; i++) buf[i] = msg[i] == '%' ? '_' : msg[i];
    buf[i] = '\0';
    f->logger(f->env, inst->name, to_fmi2(st), cat, buf);
}

static fmi2Status unsupported(fmi2Component c, const char *fn) {
    if (c) inst_error(INST, "%s is not supported by this co-simulation FMU", fn);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_INSTANCE();
    inst_set_debug_logging(INST, loggingOn != fmi2False, nCategories, categories);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    const char *name = instanceName ? instanceName : "plant";
    if (fmuType != fmi2CoSimulation) {
        if (logger) logger(env, name, fmi2Error, "logStatusError",
                           "this FMU supports co-simulation only");
        return NULL;
    }
    if (fmuGUID && strcmp(fmuGUID, PLANT_TOKEN_FMI2) != 0) {
        if (logger) logger(env, name, fmi2Error, "logStatusError",
                           "GUID does not match this binary");
        return NULL;
    }
    Fmi2Instance *f = calloc(1, sizeof *f);
    if (!f) return NULL;
    f->logger = logger;
    f->env = env;
    inst_init(&f->inst, name, loggingOn != fmi2False, log_fmi2, env);
    return (fmi2Component)f;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_INSTANCE();
    if (!inst_allowed(INST, INST_CALL_SETUP_EXPERIMENT, NULL)) return fmi2Error;
    if (!isfinite(startTime)) {
        inst_error(INST, "refused startTime = %g s: must be finite", startTime);
        return fmi2Error;
    }
    INST->plant.s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE();
    return to_fmi2(inst_enter_initialization(INST, INST->plant.s.time));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE();
    return to_fmi2(inst_exit_initialization(INST));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE();
    return to_fmi2(inst_terminate(INST));
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE();
    return to_fmi2(inst_reset(INST));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_get_float64(INST, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_set_float64(INST, vr, nvr, value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK_INSTANCE();
    for (size_t i = 0; i < nvr; i++) {
        bool b;
        if (inst_get_boolean(INST, &vr[i], 1, &b) != INST_OK) return fmi2Error;
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK_INSTANCE();
    for (size_t i = 0; i < nvr; i++) {
        const bool b = value[i] != fmi2False;
        if (inst_set_boolean(INST, &vr[i], 1, &b) != INST_OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_no_such_type(INST, vr, nvr, "Integer"));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_no_such_type(INST, vr, nvr, "Integer"));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_no_such_type(INST, vr, nvr, "String"));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK_INSTANCE();
    return to_fmi2(inst_no_such_type(INST, vr, nvr, "String"));
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE();
    return to_fmi2(inst_get_state(INST, (void **)FMUstate));
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE();
    return to_fmi2(inst_set_state(INST, FMUstate));
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    inst_free_state((void **)FMUstate);
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE();
    *size = inst_serialized_size();
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    CHECK_INSTANCE();
    return to_fmi2(inst_serialize_state(INST, FMUstate, (unsigned char *)serializedState, size));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE();
    return to_fmi2(inst_deserialize_state(INST, (const unsigned char *)serializedState, size,
                                          (void **)FMUstate));
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* Model-exchange functions */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return unsupported(c, "fmi2EnterEventMode"); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    return unsupported(c, "fmi2NewDiscreteStates");
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return unsupported(c, "fmi2EnterContinuousTimeMode");
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    return unsupported(c, "fmi2CompletedIntegratorStep");
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { return unsupported(c, "fmi2SetTime"); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return unsupported(c, "fmi2SetContinuousStates");
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    return unsupported(c, "fmi2GetDerivatives");
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    return unsupported(c, "fmi2GetEventIndicators");
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return unsupported(c, "fmi2GetContinuousStates");
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    return unsupported(c, "fmi2GetNominalsOfContinuousStates");
}

/* Co-simulation functions */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK_INSTANCE();
    return to_fmi2(inst_do_step(INST, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE();
    if (s == fmi2LastSuccessfulTime) { *value = INST->plant.s.time; return fmi2OK; }
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE();
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    return unsupported(c, "fmi2GetStringStatus");
}
