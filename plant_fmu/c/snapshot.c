#include "snapshot.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void snap_take(const PlantInstance *inst, InstSnapshot *snap) {
    memset(snap, 0, sizeof *snap);
    snap->magic = SNAP_MAGIC;
    snap->size = (uint32_t)sizeof *snap;
    snprintf(snap->token, sizeof snap->token, "%s", PLANT_TOKEN_FMI3);
    snap->v = inst->plant.v;
    snap->s = inst->plant.s;
    snap->phase = inst->phase;
    snap->init_dirty = inst->init_dirty;
    snap->duty_warned = inst->duty_warned;
}

#define SNAP_FAIL(...) do { snprintf(msg, n, __VA_ARGS__); return false; } while (0)

/* The byte of a bool from outside: only 0 and 1 are bools (reading others as bool is UB). */
static unsigned bool_byte(const bool *b) {
    unsigned char c;
    memcpy(&c, b, 1);
    return c;
}

/* Every parameter, input and output: Booleans are bools; Float64 parameters and inputs within
 * their accepted ranges, outputs finite. */
static bool check_values(const PlantValues *v, char *msg, size_t n) {
    static const char part[] = {[PV_PARAMETER] = 'p', [PV_INPUT] = 'u', [PV_OUTPUT] = 'y'};
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++) {
        const PlantVarInfo *vi = &PLANT_VARS[vr];
        const char *at = (const char *)v + vi->offset;
        if (vi->type == PV_BOOLEAN) {
            const unsigned c = bool_byte((const bool *)at);
            if (c > 1) SNAP_FAIL("v.%c.%s = %u is not a Boolean", part[vi->causality], vi->name, c);
            continue;
        }
        double x;
        memcpy(&x, at, sizeof x);
        if (vi->causality == PV_OUTPUT) {
            if (!isfinite(x)) SNAP_FAIL("v.y.%s = %g is not finite", vi->name, x);
        } else if (!inst_value_in_bounds(vi, x)) {
            char b[96];
            inst_describe_bounds(vi, b, sizeof b);
            SNAP_FAIL("v.%c.%s = %g: %s", part[vi->causality], vi->name, x, b);
        }
    }
    return true;
}

bool snap_check(const InstSnapshot *snap, char *msg, size_t n) {
    if (snap->magic != SNAP_MAGIC) SNAP_FAIL("magic = 0x%08x: not a state of this FMU", snap->magic);
    if (snap->size != sizeof *snap)
        SNAP_FAIL("size = %u: this build's states are %zu bytes", snap->size, sizeof *snap);
    if (memchr(snap->token, '\0', sizeof snap->token) == NULL ||
        strcmp(snap->token, PLANT_TOKEN_FMI3) != 0)
        SNAP_FAIL("token: the state was not written by this FMU build");
    const unsigned phase = (unsigned)snap->phase;
    if (phase != INST_INSTANTIATED && phase != INST_INITIALIZATION && phase != INST_STEP &&
        phase != INST_TERMINATED)
        SNAP_FAIL("phase = %u is not an instance phase", phase);
    if (bool_byte(&snap->init_dirty) > 1)
        SNAP_FAIL("init_dirty = %u is not a Boolean", bool_byte(&snap->init_dirty));
    if (bool_byte(&snap->duty_warned) > 1)
        SNAP_FAIL("duty_warned = %u is not a Boolean", bool_byte(&snap->duty_warned));
    if (!check_values(&snap->v, msg, n)) return false;
    if (!(snap->s.time >= -1e300 && snap->s.time <= 1e300))
        SNAP_FAIL("s.time = %g is not finite", snap->s.time);
    /* Before initialisation with changed parameters the physics state is recomputed from the
     * parameters before any use (enterInitializationMode and output getters do it): only then
     * may it be stale. Otherwise it is live: the whole state and the parameter rules hold. */
    const bool stale = snap->init_dirty && (phase == INST_INSTANTIATED ||
                                            phase == INST_INITIALIZATION);
    if (stale) return true;
    char why[256];
    if (!plant_check_parameters(&snap->v.p, why, sizeof why)) SNAP_FAIL("v.p: %s", why);
    return plant_check_state(&snap->v.p, &snap->s, msg, n);
}

void snap_restore(PlantInstance *inst, const InstSnapshot *snap) {
    inst->plant.v = snap->v;
    inst->plant.s = snap->s;
    inst->phase = snap->phase;
    inst->init_dirty = snap->init_dirty;
    inst->duty_warned = snap->duty_warned;
    inst->outputs_dirty = true;  /* recomputed on the next get: the same function of the state */
    inst->failed = false;        /* restoring a good state is the FMI way out of an error */
    inst->failure[0] = '\0';
}
