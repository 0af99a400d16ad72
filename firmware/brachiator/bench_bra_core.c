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

#include "bra_fw.h"

static bra_fw_t fw;

static int16_t c16(double v)
{
    v = floor(v + 0.5);
    return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
}

static void make_frame(brp_sensors_t *s, uint32_t k)
{
    double t = 0.01 * k, W = 3.0, g = 9.81;
    double th1 = 0.4 * sin(W * t), w1 = 0.4 * W * cos(W * t), th2 = 0.3 + 0.3 * sin(W * t + 0.5);
    double w2 = 0.3 * W * cos(W * t + 0.5);
    memset(s, 0, sizeof *s);
    s->imu1_gyro.imu1_gz = c16(w1 / BRA_GYRO_LSB);
    s->imu2_gyro.imu2_gz = c16((w1 + w2) / BRA_GYRO_LSB);
    s->imu1_acc.imu1_ax = c16(-g * cos(th1) / BRA_ACC_LSB);
    s->imu1_acc.imu1_ay = c16(g * sin(th1) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ax = c16(-g * cos(th1 + th2) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ay = c16(g * sin(th1 + th2) / BRA_ACC_LSB);
    s->joints.pot_adc = (uint16_t)(BRA_POT_ZERO + (int)floor(th1 / BRA_POT_LSB + 0.5));
    s->joints.enc_counts = (int32_t)floor(th2 / BRA_ENC_LSB + 0.5);
    s->joints.motor_current_adc = BRA_CUR_ZERO;
    s->line_ir.ir_adc = 3475;
    s->sensor_sync.bench_time_us = k * 10000u;
    s->sensor_sync.seq = k;
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static void start(bra_config_t *c)
{
    brp_control_t ctl, reply;
    brp_sensors_t s;
    brp_actuators_t a;
    brp_telemetry_t t;
    bra_fw_init(&fw, c);
    make_frame(&s, 0);
    bra_fw_step(&fw, &s, &a, &t);
    bra_fw_step(&fw, &s, &a, &t);
    memset(&ctl, 0, sizeof ctl);
    ctl.id = BRP_START_ID;
    bra_fw_control(&fw, &ctl, &reply);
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
    bra_config_default(&c);
    c.mode = 1;
    c.init_frames = 1;
    c.pos_theta2_ref = 0.3f;
    for (k = 0; k < n; k++) {
        brp_msg_t msgs[BRP_SENSORS_NMSG];
        int m;
        make_frame(&frames[k], k + 2);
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
        start(&c);
        t0 = now_ns();
        for (k = 0; k < n; k++) {
            bra_fw_step(&fw, &frames[k], &a, &t);
            sink += a.actuator_cmd.motor_duty;
        }
        t_struct[r] = (now_ns() - t0) / n;
        start(&c);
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
