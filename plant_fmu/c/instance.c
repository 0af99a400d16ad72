#include "instance.h"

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
    emit(inst, ST_ERROR, "logStatusError", buf);  /* errors are always reported */
}

bool inst_refuse_if_failed(PlantInstance *inst, const char *fn) {
    if (!inst->failed) return false;
    inst_error(inst, "%s refused: the instance is in the error state since \"%s\"; call reset "
               "(or set a saved FMU state) to continue", fn, inst->failure);
    return true;
}

static void warn(PlantInstance *inst, const char *msg) {
    emit(inst, ST_WARNING, "logStatusWarning", msg);
}

static void on_plant_event(void *ctx, const char *message) {
    PlantInstance *inst = ctx;
    if (inst->logging_on && inst->log_events) emit(inst, ST_OK, "logEvents", message);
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
    inst->phase = IS_INSTANTIATED;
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
    if (inst->phase == IS_TERMINATED) {
        inst_error(inst, "cannot set %s: the instance is terminated (reset it first)", vi->name);
        return false;
    }
    if (vi->causality == PV_PARAMETER && inst->phase == IS_STEP) {
        inst_error(inst, "parameter %s can only be set before initialisation is finished "
                   "(reset the instance to change it)", vi->name);
        return false;
    }
    return true;
}

static bool in_bounds(const PlantVarInfo *vi, double x) {
    if (!isfinite(x)) return false;
    if (!vi->bounded) return true;
    if (vi->lo_excl ? !(x > vi->lo) : !(x >= vi->lo)) return false;
    if (vi->hi_excl ? !(x < vi->hi) : !(x <= vi->hi)) return false;
    return true;
}

static void describe_bounds(const PlantVarInfo *vi, char *buf, size_t n) {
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
        return ST_ERROR;
    }
    plant_initialize(&inst->plant, inst->plant.s.time);
    if (!initial_outputs_finite(inst)) return ST_ERROR;
    inst->init_dirty = false;
    inst->outputs_dirty = false;
    return ST_OK;
}

/* Outputs before the first step come from the initial state of the present parameters. */
static InstStatus ensure_initial_outputs(PlantInstance *inst) {
    if (inst->phase == IS_STEP || inst->phase == IS_TERMINATED) {
        /* direct feedthrough: motor current, torque, accelerations, forces follow the inputs */
        if (inst->outputs_dirty) plant_update_outputs(&inst->plant);
        inst->outputs_dirty = false;
        return ST_OK;
    }
    if (!inst->init_dirty) {
        if (inst->outputs_dirty) plant_update_outputs(&inst->plant);
        inst->outputs_dirty = false;
        return ST_OK;
    }
    return apply_initialization(inst);
}

InstStatus inst_set_float64(PlantInstance *inst, const unsigned vr[], size_t n, const double x[]) {
    if (inst_refuse_if_failed(inst, "setting a Float64")) return ST_ERROR;
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_FLOAT64, "Float64");
        if (!vi || !may_set(inst, vi)) return ST_ERROR;
        if (!in_bounds(vi, x[i])) {
            char b[96];
            describe_bounds(vi, b, sizeof b);
            const bool unit = *vi->unit && strcmp(vi->unit, "1") != 0;
            inst_error(inst, "refused %s = %g%s%s (value reference %u): %s%s", vi->name, x[i],
                       unit ? " " : "", unit ? vi->unit : "", vr[i],
                       isfinite(x[i]) ? "" : "not a finite number; ", b);
            return ST_ERROR;
        }
        if (vr[i] == VR_motor_duty && fabs(x[i]) > 1.0 && !inst->duty_warned) {
            inst->duty_warned = true;
            warn(inst, "motor_duty outside [-1, 1] is clamped (reported once per run)");
        }
        *(double *)((char *)&inst->plant.v + vi->offset) = x[i];
        if (vi->causality == PV_PARAMETER) inst->init_dirty = true;
        if (vi->causality == PV_INPUT) inst->outputs_dirty = true;
    }
    return ST_OK;
}

InstStatus inst_set_boolean(PlantInstance *inst, const unsigned vr[], size_t n, const bool x[]) {
    if (inst_refuse_if_failed(inst, "setting a Boolean")) return ST_ERROR;
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_BOOLEAN, "Boolean");
        if (!vi || !may_set(inst, vi)) return ST_ERROR;
        *(bool *)((char *)&inst->plant.v + vi->offset) = x[i];
        if (vi->causality == PV_PARAMETER) inst->init_dirty = true;
        if ((vr[i] == VR_gripper_cmd || vr[i] == VR_gripperA_cmd) && inst->phase != IS_STEP)
            inst->init_dirty = true;
        if (vi->causality == PV_INPUT) inst->outputs_dirty = true;
    }
    return ST_OK;
}

InstStatus inst_get_float64(PlantInstance *inst, const unsigned vr[], size_t n, double x[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_time) { x[i] = inst->plant.s.time; continue; }
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_FLOAT64, "Float64");
        if (!vi) return ST_ERROR;
        if (vi->causality == PV_OUTPUT && ensure_initial_outputs(inst) != ST_OK) return ST_ERROR;
        x[i] = *(const double *)((const char *)&inst->plant.v + vi->offset);
    }
    return ST_OK;
}

InstStatus inst_get_boolean(PlantInstance *inst, const unsigned vr[], size_t n, bool x[]) {
    for (size_t i = 0; i < n; i++) {
        const PlantVarInfo *vi = lookup(inst, vr[i], PV_BOOLEAN, "Boolean");
        if (!vi) return ST_ERROR;
        if (vi->causality == PV_OUTPUT && ensure_initial_outputs(inst) != ST_OK) return ST_ERROR;
        x[i] = *(const bool *)((const char *)&inst->plant.v + vi->offset);
    }
    return ST_OK;
}

InstStatus inst_no_such_type(PlantInstance *inst, const unsigned vr[], size_t n, const char *type) {
    if (n == 0) return inst->failed ? ST_ERROR : ST_OK;
    if (vr[0] < PLANT_NUM_VR)
        inst_error(inst, "variable %s (value reference %u) is not of type %s",
                   PLANT_VARS[vr[0]].name, vr[0], type);
    else
        inst_error(inst, "unknown value reference %u (the plant has no %s variables)", vr[0], type);
    return ST_ERROR;
}

InstStatus inst_enter_initialization(PlantInstance *inst, double start_time) {
    if (inst_refuse_if_failed(inst, "enterInitializationMode")) return ST_ERROR;
    if (inst->phase != IS_INSTANTIATED) {
        inst_error(inst, "enterInitializationMode is only allowed after instantiation or reset");
        return ST_ERROR;
    }
    if (!isfinite(start_time)) {
        inst_error(inst, "refused start time %g: must be finite", start_time);
        return ST_ERROR;
    }
    inst->plant.s.time = start_time;
    inst->phase = IS_INITIALIZATION;
    inst->init_dirty = true;
    return ST_OK;
}

InstStatus inst_exit_initialization(PlantInstance *inst) {
    if (inst_refuse_if_failed(inst, "exitInitializationMode")) return ST_ERROR;
    if (inst->phase != IS_INITIALIZATION) {
        inst_error(inst, "exitInitializationMode called outside initialization mode");
        return ST_ERROR;
    }
    if (apply_initialization(inst) != ST_OK) return ST_ERROR;
    inst->phase = IS_STEP;
    return ST_OK;
}

/* A doStep needing more internal sub-steps than this is refused (it would hang the importer). */
#define MAX_SUBSTEPS_PER_STEP 1e7

InstStatus inst_do_step(PlantInstance *inst, double t, double h) {
    if (inst_refuse_if_failed(inst, "doStep")) return ST_ERROR;
    if (inst->phase != IS_STEP) {
        inst_error(inst, "doStep called before initialisation finished or after terminate");
        return ST_ERROR;
    }
    const double now = inst->plant.s.time;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        inst_error(inst, "refused communication step: currentCommunicationPoint = %.17g s, "
                   "communicationStepSize = %.17g s (the step size must be finite and > 0)", t, h);
        return ST_ERROR;
    }
    const double h_int = inst->plant.v.p.h_internal;
    if (!(h / h_int <= MAX_SUBSTEPS_PER_STEP) || !isfinite(t + h)) {
        inst_error(inst, "refused communicationStepSize = %.17g s: it needs more than %.0f "
                   "internal sub-steps of h_internal = %g s; use shorter communication steps",
                   h, MAX_SUBSTEPS_PER_STEP, h_int);
        return ST_ERROR;
    }
    if (fabs(t - now) > 1e-9 * fmax(1.0, fabs(now))) {
        inst_error(inst, "refused non-monotonic communication time: doStep from t = %.17g s but "
                   "the plant is at t = %.17g s", t, now);
        return ST_ERROR;
    }
    inst->plant.s.time = t;  /* absorbs the importer's rounding */
    char msg[256];
    inst->outputs_dirty = false;  /* plant_advance recomputes them */
    if (!plant_advance(&inst->plant, h, msg, sizeof msg)) {
        inst_error(inst, "%s", msg);
        return ST_ERROR;
    }
    return ST_OK;
}

InstStatus inst_terminate(PlantInstance *inst) {
    if (inst->failed) {  /* ends a failed simulation; still failed until reset */
        inst->phase = IS_TERMINATED;
        return ST_OK;
    }
    if (inst->phase != IS_STEP && inst->phase != IS_INITIALIZATION) {
        inst_error(inst, "terminate called in a state that does not allow it");
        return ST_ERROR;
    }
    inst->phase = IS_TERMINATED;
    return ST_OK;
}

InstStatus inst_reset(PlantInstance *inst) {
    plant_set_start_values(&inst->plant.v);
    memset(&inst->plant.s, 0, sizeof inst->plant.s);
    inst->phase = IS_INSTANTIATED;
    inst->init_dirty = true;
    inst->duty_warned = false;
    inst->outputs_dirty = false;
    inst->failed = false;
    inst->failure[0] = '\0';
    return ST_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state                                                                                    */

#define SNAPSHOT_MAGIC 0x42524143u  /* "BRAC" */

typedef struct {
    uint32_t magic;
    uint32_t size;
    char token[40];   /* instantiation token of the build that wrote it */
    PlantValues v;
    PlantState s;
    InstPhase phase;
    bool init_dirty, duty_warned;
} Snapshot;

static void take(const PlantInstance *inst, Snapshot *snap) {
    memset(snap, 0, sizeof *snap);
    snap->magic = SNAPSHOT_MAGIC;
    snap->size = (uint32_t)sizeof *snap;
    snprintf(snap->token, sizeof snap->token, "%s", PLANT_TOKEN_FMI3);
    snap->v = inst->plant.v;
    snap->s = inst->plant.s;
    snap->phase = inst->phase;
    snap->init_dirty = inst->init_dirty;
    snap->duty_warned = inst->duty_warned;
}

static bool valid(const Snapshot *snap) {
    return snap->magic == SNAPSHOT_MAGIC && snap->size == sizeof *snap &&
           strncmp(snap->token, PLANT_TOKEN_FMI3, sizeof snap->token) == 0;
}

InstStatus inst_get_state(PlantInstance *inst, void **state) {
    if (!state) {
        inst_error(inst, "getFMUState: NULL state pointer");
        return ST_ERROR;
    }
    /* a snapshot of a failed instance would restore as a healthy one */
    if (inst_refuse_if_failed(inst, "getFMUState")) return ST_ERROR;
    if (!*state) {
        *state = malloc(sizeof(Snapshot));
        if (!*state) {
            inst_error(inst, "out of memory for an FMU state");
            return ST_ERROR;
        }
    }
    take(inst, (Snapshot *)*state);
    return ST_OK;
}

InstStatus inst_set_state(PlantInstance *inst, const void *state) {
    const Snapshot *snap = state;
    if (!snap || !valid(snap)) {
        inst_error(inst, "invalid FMU state (not from this FMU build)");
        return ST_ERROR;
    }
    inst->plant.v = snap->v;
    inst->plant.s = snap->s;
    inst->phase = snap->phase;
    inst->init_dirty = snap->init_dirty;
    inst->duty_warned = snap->duty_warned;
    inst->outputs_dirty = true;  /* recomputed on the next get: the same function of the state */
    inst->failed = false;        /* restoring a good state is the FMI way out of an error */
    inst->failure[0] = '\0';
    return ST_OK;
}

void inst_free_state(void **state) {
    if (state && *state) {
        free(*state);
        *state = NULL;
    }
}

size_t inst_serialized_size(void) { return sizeof(Snapshot); }

InstStatus inst_serialize_state(PlantInstance *inst, const void *state, unsigned char *buf,
                                size_t size) {
    if (!state || !valid(state) || size < sizeof(Snapshot)) {
        inst_error(inst, "cannot serialize: invalid FMU state or buffer of %zu bytes "
                   "(needs %zu)", size, sizeof(Snapshot));
        return ST_ERROR;
    }
    memcpy(buf, state, sizeof(Snapshot));
    return ST_OK;
}

InstStatus inst_deserialize_state(PlantInstance *inst, const unsigned char *buf, size_t size,
                                  void **state) {
    Snapshot snap;
    if (!buf || size != sizeof snap) {
        inst_error(inst, "cannot deserialize an FMU state of %zu bytes (this build writes %zu)",
                   size, sizeof snap);
        return ST_ERROR;
    }
    memcpy(&snap, buf, sizeof snap);
    if (!valid(&snap)) {
        inst_error(inst, "cannot deserialize: the FMU state was not written by this FMU build");
        return ST_ERROR;
    }
    if (!*state && !(*state = malloc(sizeof snap))) {
        inst_error(inst, "out of memory for an FMU state");
        return ST_ERROR;
    }
    memcpy(*state, &snap, sizeof snap);
    return ST_OK;
}
