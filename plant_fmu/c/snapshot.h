/* FMU state snapshots: what getFMUState copies, serialisation writes byte for byte, and every
 * deserialised or restored state is checked against before any of it is used. */
#ifndef PLANT_SNAPSHOT_H
#define PLANT_SNAPSHOT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "instance.h"

#define SNAP_MAGIC 0x33415242u  /* "BRA3" in memory: layout 3 (+ the line lock, the elbow stop) */

typedef struct {
    uint32_t magic;
    uint32_t size;
    char token[40];   /* instantiation token of the build that wrote it */
    PlantValues v;
    PlantState s;
    InstPhase phase;
    bool init_dirty, duty_warned;
} InstSnapshot;

/* Copy the instance into `snap` (padding zeroed, so equal states serialise to equal bytes). */
void snap_take(const PlantInstance *inst, InstSnapshot *snap);
/* Is every field of `snap` one this build can be in? Else false with a message naming the
 * first bad field, in the struct's own terms ("s.root = 7 ...", "v.p.m1 = -1 ..."). */
bool snap_check(const InstSnapshot *snap, char *msg, size_t n);
/* Put a checked snapshot back into the instance. */
void snap_restore(PlantInstance *inst, const InstSnapshot *snap);

#endif
