/* The benchmark's input, shared by the host timing (bench_bra_core.c) and the Cortex-M4 cycle
 * count (stm32/bench_m4.c): a swing's sensor frames, and the core started in position mode with
 * the motor on, so every frame runs the EKF, PFL, PID, dither and the motor inversion. */
#ifndef BENCH_FRAMES_H
#define BENCH_FRAMES_H

#include <math.h>
#include <string.h>

#include "bra_fw.h"

static int16_t bench_c16(double v)
{
    v = floor(v + 0.5);
    return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
}

static void bench_make_frame(brp_sensors_t *s, uint32_t k)
{
    double t = 0.01 * k, W = 3.0, g = 9.81;
    double th1 = 0.4 * sin(W * t), w1 = 0.4 * W * cos(W * t), th2 = 0.3 + 0.3 * sin(W * t + 0.5);
    double w2 = 0.3 * W * cos(W * t + 0.5);
    memset(s, 0, sizeof *s);
    s->imu1_gyro.imu1_gz = bench_c16(w1 / BRA_GYRO_LSB);
    s->imu2_gyro.imu2_gz = bench_c16((w1 + w2) / BRA_GYRO_LSB);
    s->imu1_acc.imu1_ax = bench_c16(-g * cos(th1) / BRA_ACC_LSB);
    s->imu1_acc.imu1_ay = bench_c16(g * sin(th1) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ax = bench_c16(-g * cos(th1 + th2) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ay = bench_c16(g * sin(th1 + th2) / BRA_ACC_LSB);
    s->joints.pot_adc = (uint16_t)(BRA_POT_ZERO + (int)floor(th1 / BRA_POT_LSB + 0.5));
    s->joints.enc_counts = (int32_t)floor(th2 / BRA_ENC_LSB + 0.5);
    s->joints.motor_current_adc = BRA_CUR_ZERO;
    s->line_ir.ir_adc = 3475;
    s->sensor_sync.bench_time_us = k * 10000u;
    s->sensor_sync.seq = k;
}

static void bench_start(bra_fw_t *fw, bra_config_t *c)
{
    brp_control_t ctl, reply;
    brp_sensors_t s;
    brp_actuators_t a;
    brp_telemetry_t t;
    bra_fw_init(fw, c);
    bench_make_frame(&s, 0);
    bra_fw_step(fw, &s, &a, &t);
    bra_fw_step(fw, &s, &a, &t);
    memset(&ctl, 0, sizeof ctl);
    ctl.id = BRP_START_ID;
    bra_fw_control(fw, &ctl, &reply);
}

/* The configuration both benchmarks run. */
static void bench_config(bra_config_t *c)
{
    bra_config_default(c);
    c->mode = 1;
    c->init_frames = 1;
    c->pos_theta2_ref = 0.3f;
}

#endif /* BENCH_FRAMES_H */
