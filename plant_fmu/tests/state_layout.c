/* Prints where each field of a serialised FMU state sits, one per line:
 *     NAME OFFSET SIZE KIND        (KIND: u32 token f64 bool int)
 * then "size N". tests/test_fmu_state.py corrupts each field in turn through the real FMUs and
 * expects the state to be refused naming NAME; bytes no field covers must be padding (flipping
 * them changes nothing). The PlantState list is written here by hand, independently of the
 * checks in snapshot.c / model.c: a field added to PlantState but not here shows up as
 * non-padding bytes that the test flips. */
#include <stddef.h>
#include <stdio.h>

#include "snapshot.h"

#define FIELD(name, member, kind) \
    printf("%s %zu %zu %s\n", name, offsetof(InstSnapshot, member), \
           sizeof(((InstSnapshot *)0)->member), kind)

static void array(const char *name, size_t off, size_t elem, int n, const char *kind) {
    for (int i = 0; i < n; i++) printf("%s[%d] %zu %zu %s\n", name, i, off + i * elem, elem, kind);
}

#define ARRAY(name, member, kind) \
    array(name, offsetof(InstSnapshot, member), sizeof(((InstSnapshot *)0)->member[0]), \
          (int)(sizeof(((InstSnapshot *)0)->member) / sizeof(((InstSnapshot *)0)->member[0])), kind)

int main(void) {
    FIELD("magic", magic, "u32");
    FIELD("size", size, "u32");
    FIELD("token", token, "token");
    static const char part[] = {[PV_PARAMETER] = 'p', [PV_INPUT] = 'u', [PV_OUTPUT] = 'y'};
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++) {
        const PlantVarInfo *vi = &PLANT_VARS[vr];
        printf("v.%c.%s %zu %zu %s\n", part[vi->causality], vi->name,
               offsetof(InstSnapshot, v) + vi->offset,
               vi->type == PV_FLOAT64 ? sizeof(double) : sizeof(bool),
               vi->type == PV_FLOAT64 ? "f64" : "bool");
    }
    ARRAY("s.q", s.q, "f64");
    ARRAY("s.v", s.v, "f64");
    FIELD("s.E_elec", s.E_elec, "f64");
    FIELD("s.i2t", s.i2t, "f64");
    ARRAY("s.grip", s.grip, "f64");
    ARRAY("s.hold", s.hold, "bool");
    ARRAY("s.leaving", s.leaving, "bool");
    FIELD("s.root", s.root, "int");
    FIELD("s.th_offset", s.th_offset, "f64");
    FIELD("s.geo.m1", s.geo.m1, "f64");
    FIELD("s.geo.m2", s.geo.m2, "f64");
    FIELD("s.geo.l1", s.geo.l1, "f64");
    FIELD("s.geo.l2", s.geo.l2, "f64");
    FIELD("s.geo.lc1", s.geo.lc1, "f64");
    FIELD("s.geo.lc2", s.geo.lc2, "f64");
    FIELD("s.geo.I1", s.geo.I1, "f64");
    FIELD("s.geo.I2", s.geo.I2, "f64");
    FIELD("s.geo.sgn", s.geo.sgn, "f64");
    FIELD("s.time", s.time, "f64");
    FIELD("s.mode", s.mode, "int");
    ARRAY("s.stuck", s.stuck, "bool");
    FIELD("s.at_stop", s.at_stop, "bool");
    FIELD("s.detached", s.detached, "bool");
    FIELD("s.collided", s.collided, "bool");
    FIELD("s.i_limit", s.i_limit, "f64");
    FIELD("s.closed", s.closed, "bool");
    FIELD("s.close_room", s.close_room, "f64");
    FIELD("phase", phase, "int");
    FIELD("init_dirty", init_dirty, "bool");
    FIELD("duty_warned", duty_warned, "bool");
    printf("size %zu\n", sizeof(InstSnapshot));
    return 0;
}
