/* Time per frame of the brachiator core (benchmarks/bench_firmware_core.py runs it).
 *
 *   bench_bra_core [FRAMES] [REPEATS]
 *
 * Pre-builds FRAMES sensor frames of a swing (both as codec structs and as wire payloads), then
 * times bra_fw_step (struct level) and bra_fw_step_wire (decode + step + encode) with the core in
 * position mode, motor on (EKF + PFL + PID + dither + motor inversion every frame). Prints one
 * JSON line: median ns per frame over REPEATS runs, and the sizes. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_frames.h"
#include "bra_fw.h"

static bra_fw_t fw;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    uint32_t n = argc > 1 ? (uint32_t)strtoul(argv[1], NULL, 10) : 20000u;
    int reps = argc > 2 ? atoi(argv[2]) : 5, r;
    brp_sensors_t *frames = malloc(sizeof *frames * n);
    uint8_t(*payloads)[128] = malloc(128u * n);
    size_t *plen = malloc(sizeof *plen * n);
    double *t_struct = malloc(sizeof(double) * (size_t)reps), *t_wire = malloc(sizeof(double) * (size_t)reps);
    bra_config_t c;
    uint32_t k;
    volatile int sink = 0;
    if (!frames || !payloads || !plen || !t_struct || !t_wire || n < 10 || reps < 1) {
        fprintf(stderr, "usage: bench_bra_core [FRAMES >= 10] [REPEATS >= 1]\n");
        return 2;
    }
    bench_config(&c);
    for (k = 0; k < n; k++) {
        brp_msg_t msgs[BRP_SENSORS_NMSG];
        int m;
        bench_make_frame(&frames[k], k + 2);
        m = brp_sensors_encode(&frames[k], msgs);
        plen[k] = (size_t)brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, (size_t)m,
                                         payloads[k], 128);
    }
    for (r = 0; r < reps; r++) {
        brp_actuators_t a;
        brp_telemetry_t t;
        uint8_t out[256];
        size_t out_len;
        double t0;
        bench_start(&fw, &c);
        t0 = now_ns();
        for (k = 0; k < n; k++) {
            bra_fw_step(&fw, &frames[k], &a, &t);
            sink += a.actuator_cmd.motor_duty;
        }
        t_struct[r] = (now_ns() - t0) / n;
        bench_start(&fw, &c);
        t0 = now_ns();
        for (k = 0; k < n; k++)
            sink += bra_fw_step_wire(&fw, payloads[k], plen[k], out, sizeof out, &out_len);
        t_wire[r] = (now_ns() - t0) / n;
    }
    qsort(t_struct, (size_t)reps, sizeof(double), cmp);
    qsort(t_wire, (size_t)reps, sizeof(double), cmp);
    printf("{\"frames\": %u, \"repeats\": %d, \"step_ns\": %.1f, \"step_wire_ns\": %.1f, "
           "\"state_bytes\": %u, \"config_bytes\": %u, \"motor_on\": %d, \"sink\": %d}\n",
           n, reps, t_struct[reps / 2], t_wire[reps / 2], (unsigned)sizeof(bra_fw_t),
           (unsigned)sizeof(bra_config_t), fw.st.motor_enable, sink & 1);
    free(frames);
    free(payloads);
    free(plen);
    free(t_struct);
    free(t_wire);
    return 0;
}
