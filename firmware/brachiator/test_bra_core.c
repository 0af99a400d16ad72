/* C tests of the brachiator core (run by tests/test_firmware_brachiator.py, plain and under
 * ASan + UBSan). Prints one line per check; exit 1 on the first failure. The plant signals are
 * written here from ROBOT.md's kinematics, not taken from the core. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bra_fw.h"

static int failures;
#define CHECK(cond, ...)                                   \
    do {                                                   \
        if (!(cond)) {                                     \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);    \
            printf(__VA_ARGS__);                           \
            printf("\n");                                  \
            failures++;                                    \
        }                                                  \
    } while (0)

static bra_fw_t fw;

static int16_t clamp16(double v)
{
    v = floor(v + 0.5);
    return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
}

/* Sensor frame of the robot at (th1, th2) moving with (w1, w2, a1, a2): exact IMU specific
 * forces at the COMs, gyro biases b1/b2 (rad/s) added; no noise, calibration identity. */
static void frame_at(brp_sensors_t *s, double th1, double th2, double w1, double w2, double a1,
                     double a2, double b1, double b2, uint32_t t_us, uint32_t seq)
{
    const double l1 = 0.798, lc1 = 0.379, lc2 = 0.634, g = 9.81;
    double u1[2] = {sin(th1), -cos(th1)}, n1[2] = {cos(th1), sin(th1)};
    double phi = th1 + th2, u2[2] = {sin(phi), -cos(phi)}, n2[2] = {cos(phi), sin(phi)};
    double acc1[2], acc2[2], f1[2], f2[2];
    int k;
    for (k = 0; k < 2; k++) {
        double elbow = l1 * (a1 * n1[k] - w1 * w1 * u1[k]);
        acc1[k] = lc1 * (a1 * n1[k] - w1 * w1 * u1[k]);
        acc2[k] = elbow + lc2 * ((a1 + a2) * n2[k] - (w1 + w2) * (w1 + w2) * u2[k]);
    }
    f1[0] = acc1[0];
    f1[1] = acc1[1] + g;
    f2[0] = acc2[0];
    f2[1] = acc2[1] + g;
    memset(s, 0, sizeof *s);
    s->imu1_gyro.imu1_gz = clamp16((w1 + b1) / BRA_GYRO_LSB);
    s->imu2_gyro.imu2_gz = clamp16((w1 + w2 + b2) / BRA_GYRO_LSB);
    s->imu1_acc.imu1_ax = clamp16((f1[0] * u1[0] + f1[1] * u1[1]) / BRA_ACC_LSB);
    s->imu1_acc.imu1_ay = clamp16((f1[0] * n1[0] + f1[1] * n1[1]) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ax = clamp16((f2[0] * u2[0] + f2[1] * u2[1]) / BRA_ACC_LSB);
    s->imu2_acc.imu2_ay = clamp16((f2[0] * n2[0] + f2[1] * n2[1]) / BRA_ACC_LSB);
    s->joints.pot_adc = (uint16_t)(BRA_POT_ZERO + (int)floor(th1 / BRA_POT_LSB + 0.5));
    s->joints.enc_counts = (int32_t)floor(th2 / BRA_ENC_LSB + 0.5);
    s->joints.motor_current_adc = BRA_CUR_ZERO;
    s->line_ir.ir_adc = 3475;
    s->sensor_sync.bench_time_us = t_us;
    s->sensor_sync.seq = seq;
}

static void identity_calibration(bra_config_t *c)
{
    static const float I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(c->imu1_acc_corr, I, sizeof I);
    memcpy(c->imu2_acc_corr, I, sizeof I);
    memset(c->imu1_acc_bias, 0, sizeof c->imu1_acc_bias);
    memset(c->imu2_acc_bias, 0, sizeof c->imu2_acc_bias);
    c->imu1_gyro_b0 = c->imu2_gyro_b0 = c->imu1_gyro_slope = c->imu2_gyro_slope = 0.0f;
}

static void test_config(void)
{
    bra_config_t c;
    double v;
    bra_config_default(&c);
    CHECK(bra_config_check(&c) == 0, "defaults pass their own check");
    CHECK(bra_config_set(&c, "m1", 0, 5.0) == 0 && fabsf(c.m1 - 5.0f) < 1e-6f, "set m1");
    CHECK(bra_config_set(&c, "nope", 0, 1.0) == -1, "unknown name");
    CHECK(bra_config_set(&c, "m1", 1, 1.0) == -2, "index out of range");
    CHECK(bra_config_set(&c, "mode", 0, 0.5) == -3, "int field refuses 0.5");
    CHECK(bra_config_set(&c, "imu1_acc_corr", 8, 2.0) == 0 && c.imu1_acc_corr[8] == 2.0f,
          "array element");
    CHECK(bra_config_get(&c, "wd_periods", 0, &v) == 0 && v == 5.0, "get int");
    c.lc1 = 2.0f;
    CHECK(bra_config_check(&c) > 0 &&
              strcmp(bra_config_field((size_t)bra_config_check(&c) - 1)->name, "lc1") == 0,
          "lc1 > l1 refused, named");
    CHECK(bra_fw_init(&fw, &c) < 0, "init refuses a bad config");
    printf("ok config (%u fields, bra_fw_t %u bytes)\n", (unsigned)bra_config_field_count(),
           (unsigned)sizeof(bra_fw_t));
}

/* EKF from a wrong start, with an uncalibrated gyro bias, along a swing. */
static void test_ekf(void)
{
    bra_config_t c;
    brp_sensors_t s;
    brp_actuators_t a;
    brp_telemetry_t t;
    float x[BRA_NX], p[BRA_NX];
    const double b1 = 0.02, b2 = -0.015, W = 3.0;
    double err_t1 = 0, err_w1 = 0, err_w2 = 0;
    int k, n = 0;
    bra_config_default(&c);
    identity_calibration(&c);
    c.est_init_from_sensors = 0;
    c.est_theta1_0 = 0.3f; /* truth starts at 0 */
    c.est_theta2_0 = -0.2f;
    CHECK(bra_fw_init(&fw, &c) == 0, "init");
    for (k = 0; k < 1000; k++) {
        double tt = 0.01 * k;
        double th1 = 0.4 * sin(W * tt), w1 = 0.4 * W * cos(W * tt), a1 = -0.4 * W * W * sin(W * tt);
        double th2 = 0.3 * sin(W * tt + 0.5), w2 = 0.3 * W * cos(W * tt + 0.5),
               a2 = -0.3 * W * W * sin(W * tt + 0.5);
        frame_at(&s, th1, th2, w1, w2, a1, a2, b1, b2, (uint32_t)(k * 10000), (uint32_t)k);
        bra_fw_step(&fw, &s, &a, &t);
        if (k >= 500) {
            err_t1 += (fw.est.x[BRA_X_T1] - th1) * (fw.est.x[BRA_X_T1] - th1);
            err_w1 += (fw.est.x[BRA_X_W1] - w1) * (fw.est.x[BRA_X_W1] - w1);
            err_w2 += (fw.est.x[BRA_X_W2] - w2) * (fw.est.x[BRA_X_W2] - w2);
            n++;
        }
    }
    bra_fw_get_estimate(&fw, x, p);
    err_t1 = sqrt(err_t1 / n);
    err_w1 = sqrt(err_w1 / n);
    err_w2 = sqrt(err_w2 / n);
    CHECK(err_t1 < 2e-3, "theta1 rms error %.2e", err_t1);
    CHECK(err_w1 < 0.02 && err_w2 < 0.03, "omega rms errors %.2e %.2e", err_w1, err_w2);
    CHECK(fabs(x[BRA_X_B1] - b1) < 3e-3 && fabs(x[BRA_X_B2] - b2) < 3e-3,
          "gyro biases %.4f %.4f (true %.4f %.4f)", x[BRA_X_B1], x[BRA_X_B2], b1, b2);
    CHECK(p[BRA_X_B1] > 0 && p[BRA_X_B1] < 1e-5f, "bias variance %.2e", p[BRA_X_B1]);
    CHECK(fw.st.state != BRA_ST_FAULT, "no fault");
    printf("ok ekf: theta1 rms %.2e rad, omega rms %.2e %.2e rad/s, biases %.4f %.4f\n", err_t1,
           err_w1, err_w2, x[BRA_X_B1], x[BRA_X_B2]);
}

/* Specific forces at the two COMs in their link frames (x along, y normal), from ROBOT.md's
 * kinematics: what the accelerometers read, as frame_at writes them. */
static void specific_forces(double th1, double th2, double w1, double w2, double a1, double a2,
                            double out[4])
{
    const double l1 = 0.798, lc1 = 0.379, lc2 = 0.634, g = 9.81;
    double u1[2] = {sin(th1), -cos(th1)}, n1[2] = {cos(th1), sin(th1)};
    double phi = th1 + th2, u2[2] = {sin(phi), -cos(phi)}, n2[2] = {cos(phi), sin(phi)};
    double f1[2], f2[2];
    int k;
    for (k = 0; k < 2; k++) {
        double elbow = l1 * (a1 * n1[k] - w1 * w1 * u1[k]);
        f1[k] = lc1 * (a1 * n1[k] - w1 * w1 * u1[k]) + (k ? g : 0.0);
        f2[k] = elbow + lc2 * ((a1 + a2) * n2[k] - (w1 + w2) * (w1 + w2) * u2[k]) + (k ? g : 0.0);
    }
    out[0] = f1[0] * u1[0] + f1[1] * u1[1];
    out[1] = f1[0] * n1[0] + f1[1] * n1[1];
    out[2] = f2[0] * u2[0] + f2[1] * u2[1];
    out[3] = f2[0] * n2[0] + f2[1] * n2[1];
}

/* The accelerometer updates are sequential: each starts from the estimate the previous one
 * left. With only the angular accelerations uncertain, the specific forces are linear in what
 * the updates move, so four sequential updates must equal one batch Kalman update (computed
 * here in double); innovations taken at the state before the first update count the first
 * correction again in every later one. */
static void test_ekf_sequential_accel_updates(void)
{
    bra_config_t c;
    bra_est_t e;
    bra_meas_t m;
    const double t1 = 0.4, w1 = 0.5, a1 = 1.0, t2 = -0.3, w2 = 0.8, a2 = -0.5, var = 4.0;
    const double a1_true = 4.0, a2_true = -2.5;
    double z[4], h0[4], H[4][2], info[2][2], rhs[2], det, post[2], r;
    int i;
    bra_config_default(&c);
    r = (double)c.est_r_acc * (double)c.est_r_acc;
    bra_est_reset(&e);
    e.initialised = 1;
    e.x[BRA_X_T1] = (float)t1, e.x[BRA_X_W1] = (float)w1, e.x[BRA_X_A1] = (float)a1;
    e.x[BRA_X_T2] = (float)t2, e.x[BRA_X_W2] = (float)w2, e.x[BRA_X_A2] = (float)a2;
    e.P[BRA_X_A1][BRA_X_A1] = e.P[BRA_X_A2][BRA_X_A2] = (float)var;
    m.theta1_pot = (float)t1, m.theta2_enc = (float)t2;
    m.gyro1_z = (float)w1, m.gyro2_z = (float)(w1 + w2);
    specific_forces(t1, t2, w1, w2, a1_true, a2_true, z);
    m.acc1[0] = (float)z[0], m.acc1[1] = (float)z[1], m.acc2[0] = (float)z[2], m.acc2[1] = (float)z[3];
    /* batch: rows by differences (exact: linear in a1, a2), information form */
    specific_forces(t1, t2, w1, w2, a1, a2, h0);
    for (i = 0; i < 4; i++) {
        double h1[4], h2[4];
        specific_forces(t1, t2, w1, w2, a1 + 1.0, a2, h1);
        specific_forces(t1, t2, w1, w2, a1, a2 + 1.0, h2);
        H[i][0] = h1[i] - h0[i];
        H[i][1] = h2[i] - h0[i];
    }
    info[0][0] = info[1][1] = 1.0 / var;
    info[0][1] = info[1][0] = 0.0;
    rhs[0] = rhs[1] = 0.0;
    for (i = 0; i < 4; i++) {
        int a, b;
        for (a = 0; a < 2; a++) {
            for (b = 0; b < 2; b++)
                info[a][b] += H[i][a] * H[i][b] / r;
            rhs[a] += H[i][a] * (z[i] - h0[i]) / r;
        }
    }
    det = info[0][0] * info[1][1] - info[0][1] * info[1][0];
    post[0] = a1 + (info[1][1] * rhs[0] - info[0][1] * rhs[1]) / det;
    post[1] = a2 + (info[0][0] * rhs[1] - info[1][0] * rhs[0]) / det;
    bra_est_step(&e, &c, &m, 0.0f);
    CHECK(fabs(e.x[BRA_X_A1] - post[0]) < 1e-3 * (1 + fabs(post[0])) &&
              fabs(e.x[BRA_X_A2] - post[1]) < 1e-3 * (1 + fabs(post[1])),
          "sequential accel updates %.4f %.4f, batch update %.4f %.4f", e.x[BRA_X_A1],
          e.x[BRA_X_A2], post[0], post[1]);
    CHECK(e.x[BRA_X_T1] == (float)t1 && e.x[BRA_X_W2] == (float)w2, "certain states unmoved");
    printf("ok ekf sequential updates: alpha %.4f %.4f (batch %.4f %.4f)\n", e.x[BRA_X_A1],
           e.x[BRA_X_A2], post[0], post[1]);
}

/* With the nominal model, the PFL torque gives theta2'' = v (solved here independently). */
static void test_pfl(void)
{
    bra_config_t c;
    int k, worst = 0;
    double maxerr = 0;
    bra_config_default(&c);
    srand(7);
    for (k = 0; k < 200; k++) {
        double th1 = (rand() / (double)RAND_MAX - 0.5) * 3, th2 = (rand() / (double)RAND_MAX - 0.5) * 5;
        double w1 = (rand() / (double)RAND_MAX - 0.5) * 6, w2 = (rand() / (double)RAND_MAX - 0.5) * 8;
        double v = (rand() / (double)RAND_MAX - 0.5) * 100;
        bra_q_t q = {(float)th1, (float)th2, (float)w1, (float)w2};
        double tau = bra_pfl_torque(&c, &q, (float)v);
        double m11 = 0.1085 + 0.1829 + 4.071 * 0.379 * 0.379 +
                     2.188 * (0.798 * 0.798 + 0.634 * 0.634 + 2 * 0.798 * 0.634 * cos(th2));
        double m12 = 0.1829 + 2.188 * (0.634 * 0.634 + 0.798 * 0.634 * cos(th2));
        double m22 = 0.1829 + 2.188 * 0.634 * 0.634, hh = 2.188 * 0.798 * 0.634 * sin(th2);
        double h1 = -hh * w2 * w1 - hh * (w1 + w2) * w2 + (4.071 * 0.379 + 2.188 * 0.798) * 9.81 * sin(th1) +
                    2.188 * 0.634 * 9.81 * sin(th1 + th2) + 0.15 * w1;
        double h2 = hh * w1 * w1 + 2.188 * 0.634 * 9.81 * sin(th1 + th2) + 0.25 * w2;
        double det = m11 * m22 - m12 * m12;
        double a2 = (m11 * (tau - h2) - m12 * (-h1)) / det;
        double e = fabs(a2 - v) / (1 + fabs(v));
        if (e > maxerr) {
            maxerr = e;
            worst = k;
        }
    }
    CHECK(maxerr < 1e-4, "theta2'' - v relative error %.2e (case %d)", maxerr, worst);
    printf("ok pfl: max |theta2'' - v|/(1+|v|) = %.2e over 200 states\n", maxerr);
}

static int state_after(brp_sensors_t *s, uint32_t *k, double th1, double th2)
{
    brp_actuators_t a;
    brp_telemetry_t t;
    frame_at(s, th1, th2, 0, 0, 0, 0, 0, 0, *k * 10000u, *k);
    bra_fw_step(&fw, s, &a, &t);
    (*k)++;
    CHECK(a.actuator_sync.seq == t.telem_state.seq && a.actuator_sync.seq == *k - 1, "seq echo");
    CHECK(t.telem_state.fsm_state == fw.st.state, "telemetry state");
    CHECK(fw.st.state != BRA_ST_FAULT || a.actuator_cmd.motor_enable == 0, "FAULT: motor off");
    return fw.st.state;
}

static void test_fsm_and_watchdog(void)
{
    bra_config_t c;
    brp_sensors_t s;
    brp_control_t ctl = {0}, reply;
    brp_actuators_t a;
    const bra_traj_t *tr = bra_fw_default_trajectory();
    double th1 = tr->points[0].theta1, th2 = tr->points[0].theta2;
    uint32_t k = 0, i;
    bra_config_default(&c);
    identity_calibration(&c);
    c.dither_amp = 0.0f;
    CHECK(bra_fw_init(&fw, &c) == 0, "init");
    CHECK(state_after(&s, &k, th1, th2) == BRA_ST_INIT, "INIT");
    for (i = 0; i < 10; i++)
        state_after(&s, &k, th1, th2);
    CHECK(fw.st.state == BRA_ST_WAIT_SWITCH, "WAIT_SWITCH after init_frames: %d", fw.st.state);
    ctl.id = BRP_HELLO_ID;
    CHECK(bra_fw_control(&fw, &ctl, &reply) == 1 && reply.m.hello.protocol_version ==
              BRP_PROTOCOL_VERSION && reply.m.hello.role == BRP_HELLO_ROLE_FIRMWARE, "HELLO");
    ctl.id = BRP_START_ID;
    CHECK(bra_fw_control(&fw, &ctl, &reply) == 0, "START");
    CHECK(state_after(&s, &k, th1, th2) == BRA_ST_DELAY, "DELAY");
    for (i = 0; i < 100 && fw.st.state == BRA_ST_DELAY; i++)
        state_after(&s, &k, th1, th2);
    CHECK(fw.st.state == BRA_ST_RELEASE && fw.st.gripper_cmd == 0.0f && i == 100,
          "RELEASE after the 1 s delay (%u frames), gripper open", i);
    CHECK(state_after(&s, &k, th1, th2) == BRA_ST_DETECT_FALL, "DETECT_FALL");
    CHECK(state_after(&s, &k, th1, th2) == BRA_ST_DETECT_FALL, "no fall yet");
    /* the robot falls along the table (poses and rates of its first 0.3 s): the fall is seen
     * once the gripper is fall_threshold_m lower, and the reference jumps to the table time
     * of the measured height */
    for (i = 0; i < 30 && fw.st.state == BRA_ST_DETECT_FALL; i++) {
        const bra_traj_point_t *p = &tr->points[i];
        brp_actuators_t a2;
        brp_telemetry_t t2;
        th1 = p->theta1;
        th2 = p->theta2;
        frame_at(&s, th1, th2, p->omega1, p->omega2, 0, 0, 0, 0, k * 10000u, k);
        bra_fw_step(&fw, &s, &a2, &t2);
        k++;
    }
    printf("  fall seen at table time %.2f s: gripper height %.4f m, reference at %.3f s\n",
           tr->points[i - 1].t, fw.st.ee_y, fw.st.t_ref);
    CHECK(fw.st.state == BRA_ST_TRACK && fabsf(fw.st.t_ref - tr->points[i - 1].t) < 0.05f,
          "TRACK, fast-forwarded to %.3f s", fw.st.t_ref);
    /* frames missing: seq jumps by 10 -> watchdog, motor off */
    k += 10;
    CHECK(state_after(&s, &k, th1, th2) == BRA_ST_FAULT && fw.st.fault == BRA_FAULT_WATCHDOG,
          "watchdog fault after a seq gap");
    ctl.id = BRP_RESET_ID;
    bra_fw_control(&fw, &ctl, &reply);
    CHECK(fw.st.state == BRA_ST_INIT && fw.st.fault == BRA_FAULT_NONE, "RESET -> INIT");
    /* HAL idle watchdog */
    for (i = 0; i < 12; i++)
        state_after(&s, &k, th1, th2);
    ctl.id = BRP_START_ID;
    bra_fw_control(&fw, &ctl, &reply);
    state_after(&s, &k, th1, th2);
    CHECK(bra_fw_idle(&fw, 20000u, &a) == 0, "idle 20 ms: fine");
    CHECK(bra_fw_idle(&fw, 60000u, &a) == 1 && a.actuator_cmd.motor_enable == 0 &&
              fw.st.fault == BRA_FAULT_WATCHDOG, "idle 60 ms: watchdog, motor off");
    printf("ok fsm + watchdog\n");
}

static void test_wire(void)
{
    brp_sensors_t s;
    brp_msg_t msgs[BRP_SENSORS_NMSG];
    uint8_t payload[BRP_MAX_PAYLOAD], out[512];
    size_t out_len = 0, off;
    int n, plen, frames = 0;
    CHECK(bra_fw_init(&fw, NULL) == 0, "init defaults");
    frame_at(&s, 0.1, 0.2, 0, 0, 0, 0, 0, 0, 1000u, 42u);
    n = brp_sensors_encode(&s, msgs);
    plen = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, (size_t)n, payload, sizeof payload);
    CHECK(bra_fw_step_wire(&fw, payload, (size_t)plen, out, sizeof out, &out_len) == 2, "2 frames");
    for (off = 0; off + 2 <= out_len; frames++) {
        size_t len = brp_get_u16(out + off), cnt;
        brp_msg_t rm[4];
        CHECK(brp_frame_unpack((uint8_t)BRP_PROTOCOL_VERSION, out + off + 2, len, rm, 4, &cnt) == 0,
              "reply unpacks");
        if (frames == 0) {
            brp_actuators_t a;
            CHECK(brp_actuators_decode(&a, rm, cnt) == 0 && a.actuator_sync.seq == 42u,
                  "actuator frame echoes seq");
        } else {
            brp_telemetry_t t;
            CHECK(brp_telemetry_decode(&t, rm, cnt) == 0 && t.telem_state.seq == 42u,
                  "telemetry frame");
        }
        off += 2 + len;
    }
    CHECK(frames == 2, "two reply frames");
    CHECK(bra_fw_step_wire(&fw, payload, (size_t)plen - 1, out, sizeof out, &out_len) < 0,
          "a truncated frame is refused");
    CHECK(bra_fw_step_wire(&fw, payload, (size_t)plen, out, 10, &out_len) == BRP_ERR_SPACE,
          "no room: refused before any state change");
    printf("ok wire\n");
}

int main(void)
{
    test_config();
    test_ekf();
    test_ekf_sequential_accel_updates();
    test_pfl();
    test_fsm_and_watchdog();
    test_wire();
    if (failures) {
        printf("%d check(s) failed\n", failures);
        return 1;
    }
    printf("all passed\n");
    return 0;
}
