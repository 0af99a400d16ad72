#include "instance.h"
#include "snapshot.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void emit(PlantInstance *inst, InstStatus st, const char *cat, const char *msg) {
    if (inst->log) inst->log(inst, st, cat, msg);
}

void inst_error(PlantInstance *inst, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* FMI: after an error the simulation must not go on (reset, free or set a saved state) */
    if (!inst->failed) {
        inst->failed = true;
        snprintf(inst->failure, sizeof inst->failure, "%.150s", buf);
    }
    emit(inst, INST_ERROR, "logStatusError", buf);  /* errors are always reported */
}

/* Where each call is allowed: the phases, and whether the error state (after any fmiError)
 * still allows it. The one table every entry point checks, as the FMI state machines draw it. */
static const struct {
    const char *name;
    unsigned phases;   /* mask of InstPhase */
    bool in_error;     /* also allowed (in any phase) after an error */
} INST_CALLS[INST_CALL_COUNT] = {
    [INST_CALL_SETUP_EXPERIMENT] = {"setupExperiment", INST_INSTANTIATED, false},
    [INST_CALL_ENTER_INITIALIZATION] = {"enterInitializationMode", INST_INSTANTIATED, false},
    [INST_CALL_EXIT_INITIALIZATION] = {"exitInitializationMode", INST_INITIALIZATION, false},
    [INST_CALL_DO_STEP] = {"doStep", INST_STEP, false},
    [INST_CALL_TERMINATE] = {"terminate", INST_INITIALIZATION | INST_STEP, true},
    [INST_CALL_RESET] = {"reset", INST_ANY_PHASE, true},
    [INST_CALL_SET_PARAMETER] = {"setting parameter", INST_INSTANTIATED | INST_INITIALIZATION, false},
    [INST_CALL_SET_INPUT] = {"setting input", INST_INSTANTIATED | INST_INITIALIZATION | INST_STEP,
                             false},
    [INST_CALL_GET_VALUE] = {"getting", INST_ANY_PHASE, true},
    /* a snapshot of a failed instance would restore as a healthy one */
    [INST_CALL_GET_STATE] = {"getFMUState", INST_ANY_PHASE, false},
    /* restoring a good state is the FMI way out of an error */
    [INST_CALL_SET_STATE] = {"setFMUState", INST_ANY_PHASE, true},
    [INST_CALL_SERIALIZE_STATE] = {"serializeFMUState", INST_ANY_PHASE, true},
    [INST_CALL_DESERIALIZE_STATE] = {"deserializeFMUState", INST_ANY_PHASE, true},
};

static const char *phase_name(unsigned phase) {
    switch (phase) {
    case INST_INSTANTIATED: return "instantiated";
    case INST_INITIALIZATION: return "initialization mode";
    case INST_STEP: return "step mode";
    case INST_TERMINATED: return "terminated";
    default: return "unknown";
    }
}

static void list_phases(unsigned mask, char *buf, size_t n) {
    buf[0] = '\0';
    for (unsigned bit = INST_INSTANTIATED; bit <= INST_TERMINATED; bit <<= 1) {
        if (!(mask & bit)) continue;
        const size_t used = strlen(buf);
        snprintf(buf + used, n - used, "%s%s", used ? ", " : "", phase_name(bit));
    }
}

bool inst_allowed(PlantInstance *inst, InstCall call, const char *subject) {
    const char *name = INST_CALLS[call].name;
    const char *sep = subject ? " " : "";
    if (inst->failed) {
        if (INST_CALLS[call].in_error) return true;
        inst_error(inst, "%s%s%s refused: the instance is in the error state since \"%s\"; call "
                   "reset (or set a saved FMU state) to continue", name, sep, subject ? subject : "",
                   inst->failure);
        return false;
    }
    if (INST_CALLS[call].phases & (unsigned)inst->phase) return true;
    char allowed[96];
    list_phases(INST_CALLS[call].phases, allowed, sizeof allowed);
    inst_error(inst, "%s%s%s is not allowed when %s (only when %s)%s", name, sep,
               subject ? subject : "", phase_name((unsigned)inst->phase), allowed,
               inst->phase == INST_TERMINATED ? "; reset the instance first" : "");
    return false;
}

static void warn(PlantInstance *inst, const char *msg) {
    emit(inst, INST_WARNING, "logStatusWarning", msg);
}

static void on_plant_event(void *ctx, const char *message) {
    PlantInstance *inst = ctx;
    if (inst->logging_on && inst->log_events) emit(inst, INST_OK, "logEvents", message);
}

void inst_init(PlantInstance *inst, const char *name, bool logging_on, InstLogFn log, void *env) {
    memset(inst, 0, sizeof *inst);
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "plant");
    inst->logging_on = logging_on;
    inst->log_events = true;
    inst->log = log;
    inst->env = env;
    inst->plant.log_event = on_plant_event;
    inst->plant.log_ctx = inst;
    plant_set_start_values(&inst->plant.v);
    inst->phase = INST_INSTANTIATED;
    inst->init_dirty = true;
}

void inst_set_debug_logging(PlantInstance *inst, bool on, size_t n, const char *const cats[]) {
    inst->logging_on = on;
    if (n == 0) { inst->log_events = true; return; }
    inst->log_events = false;
    for (size_t i = 0; i < n; i++)
        if (cats[i] && strcmp(cats[i], "logEvents") == 0) inst->log_events = true;
}

static const PlantVarInfo *lookup(PlantInstance *inst, unsigned vr, PlantVarType type,
                                  const char *type_name) {
    if (vr >= PLANT_NUM_VR) {
        inst_error(inst, "unknown value reference %u", vr);
        return NULL;
    }
    const PlantVarInfo *vi = &PLANT_VARS[vr];
    if (vi->type != type) {
        inst_error(inst, "variable %s (value reference %u) is not of type %s", vi->name, vr,
                   type_name);
        return NULL;
    }
    return vi;
}

static bool may_set(PlantInstance *inst, const PlantVarInfo *vi) {
    if (vi->causality == PV_OUTPUT || vi->causality == PV_INDEPENDENT) {
        inst_error(inst, "variable %s cannot be set: it is %s", vi->name,
                   vi->causality == PV_OUTPUT ? "an output" : "the independent variable");
        return false;
    }
    return inst_allowed(inst, vi->causality == PV_PARAMETER ? INST_CALL_SET_PARAMETER
                                                            : INST_CALL_SET_INPUT, vi->name);
}

bool inst_value_in_bounds(const PlantVarInfo *vi, double x) {
    if (!isfinite(x)) return false;
    if (!vi->bounded) return true;
    if (vi->lo_excl ? !(x > vi->lo) : !(x >= vi->lo)) return false;
    if (vi->hi_excl ? !(x < vi->hi) : !(x <= vi->hi)) return false;
    return true;
}

void inst_describe_bounds(const PlantVarInfo *vi, char *buf, size_t n) {
    if (!vi->bounded || (isinf(vi->lo) && isinf(vi->hi))) {
        snprintf(buf, n, "must be finite");
    } else if (isinf(vi->hi)) {
        snprintf(buf, n, "must be %s %g", vi->lo_excl ? ">" : ">=", vi->lo);
    } else {
        snprintf(buf, n, "must be in %c%g, %g%c", vi->lo_excl ? '(' : '[', vi->lo, vi->hi,
                 vi->hi_excl ? ')' : ']');
    }
}

/* Parameters each within its range can still combine into overflowing outputs (huge speeds on
 * huge masses...): refused at initialisation, naming the output. */
static bool initial_outputs_finite(PlantInstance *inst) {
    const char *bad = plant_nonfinite_output(&inst->plant);
    if (!bad) return true;
    inst_error(inst, "invalid parameters: they give a non-finite initial %s (check the masses, "
               "lengths, inertias, speeds and motor constants)", bad);
    return false;
}

/* Checks the parameters as a whole and computes the initial state and outputs from them. */
static InstStatus apply_initialization(PlantInstance *inst) {
    char msg[256];
    if (!plant_check_parameters(&inst->plant.v.p, msg, sizeof msg)) {
        inst_error(inst, "invalid parameters: %s", msg);
        return INST_ERROR;
    }
    plant_initialize(&inst->plant, inst->plant.s.time);
    if (!plant_check_start(&inst->plant, msg, sizeof msg)) {
        inst_error(inst, "%s", msg);
        return INST_ERROR;
    }
    if (!initial_outputs_finite(inst)) return INST_ERROR;
    inst->init_dirty = false;
    inst->outputs_dirty = false;
    return INST_OK;
}

/* Outputs before the first step come from the initial state of the present parameters. */
static InstStatus ensure_initial_outputs(PlantInstance *inst) {
    if (inst->phase == INST_STEP || inst->phase == INST_TERMINATED) {
        /* direct feedthrough: motor current, torque, accelerations, forces follow the inputs */
        if (inst->outputs_dirty) plant_update_outputs(&inst->plant);
        inst->outputs_dirty = false;
        return INST_OK;
    }
    if (!inst->init_dirty) {
        if (inst->outputs_dirty) plant_update_outputs(&inst->plant);
        inst->outputs_dirty = false;
        return INST_OK;
    }
    return apply_initialization(inst);
}

InstStatus inst_set_float64(PlantInstance *inst, const unsigned vr[], size_t n, const double x[]) {
    if (n > 0 && inst->failed && !inst_allowed(inst, INST_CALL_SET_INPUT, "a Float64"))
        return INST_ERROR;
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_FLOAT64, "Float64");
        if (!vi || !may_set(inst, vi)) return INST_ERROR;
        if (!inst_value_in_bounds(vi, x[i])) {
            char b[96];
            inst_describe_bounds(vi, b, sizeof b);
            const bool unit = *vi->unit && strcmp(vi->unit, "1") != 0;
            inst_error(inst, "refused %s = %g%s%s (value reference %u): %s%s", vi->name, x[i],
                       unit ? " " : "", unit ? vi->unit : "", vr[i],
                       isfinite(x[i]) ? "" : "not a finite number; ", b);
            return INST_ERROR;
        }
        if (vr[i] == VR_motor_duty && fabs(x[i]) > 1.0 && !inst->duty_warned) {
            inst->duty_warned = true;
            warn(inst, "motor_duty outside [-1, 1] is clamped (reported once per run)");
        }
        *(double *)((char *)&inst->plant.v + vi->offset) = x[i];
        if (vi->causality == PV_PARAMETER) inst->init_dirty = true;
        if (vi->causality == PV_INPUT) inst->outputs_dirty = true;
    }
    return INST_OK;
}

InstStatus inst_set_boolean(PlantInstance *inst, const unsigned vr[], size_t n, const bool x[]) {
    if (n > 0 && inst->failed && !inst_allowed(inst, INST_CALL_SET_INPUT, "a Boolean"))
        return INST_ERROR;
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_BOOLEAN, "Boolean");
        if (!vi || !may_set(inst, vi)) return INST_ERROR;
        *(bool *)((char *)&inst->plant.v + vi->offset) = x[i];
        if (vi->causality == PV_PARAMETER) inst->init_dirty = true;
        if ((vr[i] == VR_gripper_cmd || vr[i] == VR_gripperA_cmd) && inst->phase != INST_STEP)
            inst->init_dirty = true;
        if (vi->causality == PV_INPUT) inst->outputs_dirty = true;
    }
    return INST_OK;
}

InstStatus inst_get_float64(PlantInstance *inst, const unsigned vr[], size_t n, double x[]) {
    if (!inst_allowed(inst, INST_CALL_GET_VALUE, NULL)) return INST_ERROR;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_time) { x[i] = inst->plant.s.time; continue; }
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_FLOAT64, "Float64");
        if (!vi) return INST_ERROR;
        if (vi->causality == PV_OUTPUT && ensure_initial_outputs(inst) != INST_OK) return INST_ERROR;
        x[i] = *(const double *)((const char *)&inst->plant.v + vi->offset);
    }
    return INST_OK;
}

InstStatus inst_get_boolean(PlantInstance *inst, const unsigned vr[], size_t n, bool x[]) {
    if (!inst_allowed(inst, INST_CALL_GET_VALUE, NULL)) return INST_ERROR;
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_BOOLEAN, "Boolean");
        if (!vi) return INST_ERROR;
        if (vi->causality == PV_OUTPUT && ensure_initial_outputs(inst) != INST_OK) return INST_ERROR;
        x[i] = *(const bool *)((const char *)&inst->plant.v + vi->offset);
    }
    return INST_OK;
}

InstStatus inst_no_such_type(PlantInstance *inst, const unsigned vr[], size_t n, const char *type) {
    if (n == 0) return inst->failed ? INST_ERROR : INST_OK;
    if (vr[0] < PLANT_NUM_VR)
        inst_error(inst, "variable %s (value reference %u) is not of type %s",
                   PLANT_VARS[vr[0]].name, vr[0], type);
    else
        inst_error(inst, "unknown value reference %u (the plant has no %s variables)", vr[0], type);
    return INST_ERROR;
}

InstStatus inst_enter_initialization(PlantInstance *inst, double start_time) {
    if (!inst_allowed(inst, INST_CALL_ENTER_INITIALIZATION, NULL)) return INST_ERROR;
    if (!isfinite(start_time)) {
        inst_error(inst, "refused start time %g: must be finite", start_time);
        return INST_ERROR;
    }
    inst->plant.s.time = start_time;
    inst->phase = INST_INITIALIZATION;
    inst->init_dirty = true;
    return INST_OK;
}

InstStatus inst_exit_initialization(PlantInstance *inst) {
    if (!inst_allowed(inst, INST_CALL_EXIT_INITIALIZATION, NULL)) return INST_ERROR;
    if (apply_initialization(inst) != INST_OK) return INST_ERROR;
    inst->phase = INST_STEP;
    return INST_OK;
}

/* A doStep needing more internal sub-steps than this is refused (it would hang the importer). */
#define MAX_SUBSTEPS_PER_STEP 1e7

InstStatus inst_do_step(PlantInstance *inst, double t, double h) {
    if (!inst_allowed(inst, INST_CALL_DO_STEP, NULL)) return INST_ERROR;
    const double now = inst->plant.s.time;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        inst_error(inst, "refused communication step: currentCommunicationPoint = %.17g s, "
                   "communicationStepSize = %.17g s (the step size must be finite and > 0)", t, h);
        return INST_ERROR;
    }
    const double h_int = inst->plant.v.p.h_internal;
    if (!(h / h_int <= MAX_SUBSTEPS_PER_STEP) || !isfinite(t + h)) {
        inst_error(inst, "refused communicationStepSize = %.17g s: it needs more than %.0f "
                   "internal sub-steps of h_internal = %g s; use shorter communication steps",
                   h, MAX_SUBSTEPS_PER_STEP, h_int);
        return INST_ERROR;
    }
    if (fabs(t - now) > 1e-9 * fmax(1.0, fabs(now))) {
        inst_error(inst, "refused non-monotonic communication time: doStep from t = %.17g s but "
                   "the plant is at t = %.17g s", t, now);
        return INST_ERROR;
    }
    inst->plant.s.time = t;  /* absorbs the importer's rounding */
    char msg[256];
    inst->outputs_dirty = false;  /* plant_advance recomputes them */
    if (!plant_advance(&inst->plant, h, msg, sizeof msg)) {
        inst_error(inst, "%s", msg);
        return INST_ERROR;
    }
    return INST_OK;
}

InstStatus inst_terminate(PlantInstance *inst) {
    /* also ends a failed simulation, which stays failed until reset */
    if (!inst_allowed(inst, INST_CALL_TERMINATE, NULL)) return INST_ERROR;
    inst->phase = INST_TERMINATED;
    return INST_OK;
}

InstStatus inst_reset(PlantInstance *inst) {
    if (!inst_allowed(inst, INST_CALL_RESET, NULL)) return INST_ERROR;
    plant_set_start_values(&inst->plant.v);
    memset(&inst->plant.s, 0, sizeof inst->plant.s);
    inst->phase = INST_INSTANTIATED;
    inst->init_dirty = true;
    inst->duty_warned = false;
    inst->outputs_dirty = false;
    inst->failed = false;
    inst->failure[0] = '\0';
    return INST_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state: snapshots are taken, checked and restored by snapshot.c                         */

InstStatus inst_get_state(PlantInstance *inst, void **state) {
    if (!inst_allowed(inst, INST_CALL_GET_STATE, NULL)) return INST_ERROR;
    if (!state) {
        inst_error(inst, "getFMUState: NULL state pointer");
        return INST_ERROR;
    }
    if (!*state) {
        *state = malloc(sizeof(InstSnapshot));
        if (!*state) {
            inst_error(inst, "out of memory for an FMU state");
            return INST_ERROR;
        }
    }
    snap_take(inst, (InstSnapshot *)*state);
    return INST_OK;
}

/* Refuses (error status, a message naming the field) a snapshot that is not a state this build
 * can be in: a state from outside is never trusted. */
static bool snapshot_usable(PlantInstance *inst, const InstSnapshot *snap, const char *doing) {
    char why[300];
    if (snap_check(snap, why, sizeof why)) return true;
    inst_error(inst, "%s: invalid FMU state, refused: %s", doing, why);
    return false;
}

InstStatus inst_set_state(PlantInstance *inst, const void *state) {
    if (!inst_allowed(inst, INST_CALL_SET_STATE, NULL)) return INST_ERROR;
    if (!state) {
        inst_error(inst, "setFMUState: NULL state");
        return INST_ERROR;
    }
    if (!snapshot_usable(inst, state, "setFMUState")) return INST_ERROR;
    snap_restore(inst, state);
    return INST_OK;
}

void inst_free_state(void **state) {
    if (state && *state) {
        free(*state);
        *state = NULL;
    }
}

size_t inst_serialized_size(void) { return sizeof(InstSnapshot); }

InstStatus inst_serialize_state(PlantInstance *inst, const void *state, unsigned char *buf,
                                size_t size) {
    if (!inst_allowed(inst, INST_CALL_SERIALIZE_STATE, NULL)) return INST_ERROR;
    if (!state || !buf || size < sizeof(InstSnapshot)) {
        inst_error(inst, "cannot serialize: no FMU state, or a buffer of %zu bytes (needs %zu)",
                   size, sizeof(InstSnapshot));
        return INST_ERROR;
    }
    if (!snapshot_usable(inst, state, "serializeFMUState")) return INST_ERROR;
    memcpy(buf, state, sizeof(InstSnapshot));
    return INST_OK;
}

InstStatus inst_deserialize_state(PlantInstance *inst, const unsigned char *buf, size_t size,
                                  void **state) {
    if (!inst_allowed(inst, INST_CALL_DESERIALIZE_STATE, NULL)) return INST_ERROR;
    InstSnapshot snap;
    if (!buf || !state || size != sizeof snap) {
        inst_error(inst, "cannot deserialize an FMU state of %zu bytes (this build writes %zu)",
                   size, sizeof snap);
        return INST_ERROR;
    }
    memcpy(&snap, buf, sizeof snap);
    if (!snapshot_usable(inst, &snap, "deserializeFMUState")) return INST_ERROR;
    if (!*state && !(*state = malloc(sizeof snap))) {
        inst_error(inst, "out of memory for an FMU state");
        return INST_ERROR;
    }
    memcpy(*state, &snap, sizeof snap);
    return INST_OK;
}
