/* The loop's 10 ms doStep in C alone, for profiling (perf, callgrind) and for a bit-for-bit
 * fingerprint of a trajectory (to check that a speed change keeps every bit):
 *
 *   step_driver PHASE STEPS [reference]
 *
 * PHASE: swing (hanging from A, theta1(0) = 0.6, theta2(0) = -0.3, duty 0.15 sin(pi t): the
 * swing of benchmarks/bench_plant.py) or caught (the damper's start pose held by start_held,
 * gripper B closing). Every output is read after each step, as the loop does. Prints the mean
 * wall time per doStep and an FNV-1a hash of every Float64 output's bits over all steps. */
#define _POSIX_C_SOURCE 199309L  /* clock_gettime */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "instance.h"
#include "plant_vars.h"

static void set_real(PlantInstance *inst, unsigned vr, double x) {
    if (inst_set_float64(inst, &vr, 1, &x) != INST_OK) fprintf(stderr, "set %u refused\n", vr);
}

static void set_bool(PlantInstance *inst, unsigned vr, bool x) {
    if (inst_set_boolean(inst, &vr, 1, &x) != INST_OK) fprintf(stderr, "set %u refused\n", vr);
}

static void log_fn(PlantInstance *inst, InstStatus st, const char *cat, const char *msg) {
    (void)inst;
    if (st == INST_ERROR) fprintf(stderr, "%s: %s\n", cat, msg);
}

static uint64_t fnv(uint64_t h, const void *p, size_t n) {
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) h = (h ^ b[i]) * 1099511628211ull;
    return h;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: step_driver swing|caught STEPS [reference]\n");
        return 2;
    }
    const bool caught = strcmp(argv[1], "caught") == 0;
    const long steps = atol(argv[2]);
    const bool reference = argc > 3 && strcmp(argv[3], "reference") == 0;
    static PlantInstance inst;
    inst_init(&inst, "step_driver", false, log_fn, NULL);
    if (caught) {
        set_bool(&inst, VR_start_held, true);
        set_real(&inst, VR_theta1_0, -1.0457502206550155);
        set_real(&inst, VR_theta2_0, -0.9918112379244101);
        set_bool(&inst, VR_gripper_cmd, true);
    } else {
        set_real(&inst, VR_theta1_0, 0.6);
        set_real(&inst, VR_theta2_0, -0.3);
    }
    set_bool(&inst, VR_reference_solver, reference);
    set_bool(&inst, VR_motor_enable, true);
    if (inst_enter_initialization(&inst, 0.0) != INST_OK || inst_exit_initialization(&inst) != INST_OK)
        return 1;
    unsigned outs[PLANT_NUM_VR];
    size_t n_out = 0;
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++)
        if (PLANT_VARS[vr].causality == PV_OUTPUT && PLANT_VARS[vr].type == PV_FLOAT64) outs[n_out++] = vr;
    double y[PLANT_NUM_VR];
    uint64_t hash = 14695981039346656037ull;
    double busy = 0.0;
    for (long k = 0; k < steps; k++) {
        set_real(&inst, VR_motor_duty, 0.15 * sin(2.0 * 3.14159265358979323846 * 0.5 * k * 0.01));
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        if (inst_do_step(&inst, inst.plant.s.time, 0.01) != INST_OK) return 1;
        inst_get_float64(&inst, outs, n_out, y);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        busy += (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        hash = fnv(hash, y, n_out * sizeof y[0]);
    }
    printf("%s%s: %ld doSteps, %.3f us per doStep + outputs, hash %016llx\n", argv[1],
           reference ? " (reference)" : "", steps, 1e6 * busy / steps, (unsigned long long)hash);
    return 0;
}
