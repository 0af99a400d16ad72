/* The firmware core of bra_fw.h: sensor conversion, estimator, state machine, control. */
#include "bra_fw.h"

#include <math.h>
#include <string.h>

#include "gen/traj_tables.h"

#define BRA_PI 3.14159265f

const char *const bra_fault_names[BRA_FAULT_NKINDS] = {"none",      "no_catch",    "watchdog",
                                                       "estimator", "overcurrent", "control"};
const char *const bra_state_names[9] = {"INIT",  "WAIT_SWITCH", "DELAY", "RELEASE", "DETECT_FALL",
                                        "TRACK", "CATCH",       "DONE",  "FAULT"};

const bra_traj_t *bra_fw_default_trajectory(void) { return &bra_traj_damper; }

size_t bra_fw_state_size(void) { return sizeof(bra_fw_t); }

bra_config_t *bra_fw_config(void *st) { return &((bra_fw_t *)st)->cfg; }

void bra_fw_reset(bra_fw_t *fw)
{
    bra_config_t cfg = fw->cfg;
    const bra_traj_t *traj = fw->traj;
    memset(fw, 0, sizeof *fw);
    fw->cfg = cfg;
    fw->traj = traj;
    bra_est_reset(&fw->est);
    bra_pid_reset(&fw->pid);
    bra_motor_reset(&fw->motor, &fw->cfg);
    fw->st.state = BRA_ST_INIT;
    fw->st.gripper_cmd = 1.0f; /* held on the line until the release */
}

int bra_fw_set_trajectory(bra_fw_t *fw, const bra_traj_t *traj)
{
    uint32_t i;
    if (!traj || traj->n < 2 || traj->n > BRA_LQR_MAX || !traj->points)
        return -1;
    for (i = 1; i < traj->n; i++)
        if (!(traj->points[i].t > traj->points[i - 1].t))
            return -1;
    fw->traj = traj;
    fw->cursor = 0;
    return 0;
}

int bra_fw_init(void *st, const bra_config_t *cfg)
{
    bra_fw_t *fw = (bra_fw_t *)st;
    int bad;
    memset(fw, 0, sizeof *fw);
    if (cfg)
        fw->cfg = *cfg;
    else
        bra_config_default(&fw->cfg);
    bad = bra_config_check(&fw->cfg);
    if (bad)
        return -bad;
    fw->traj = &bra_traj_damper;
    bra_fw_reset(fw);
    return 0;
}

/* ---- sensors: counts -> SI, calibration ---------------------------------------------- */

static void correct_acc(const float C[9], const float b[3], int16_t x, int16_t y, int16_t z,
                        float lsb, float out[2])
{
    float v[3];
    v[0] = (float)x * lsb - b[0];
    v[1] = (float)y * lsb - b[1];
    v[2] = (float)z * lsb - b[2];
    out[0] = C[0] * v[0] + C[1] * v[1] + C[2] * v[2];
    out[1] = C[3] * v[0] + C[4] * v[1] + C[5] * v[2];
}

static void measure(const bra_config_t *c, const brp_sensors_t *s, bra_meas_t *m)
{
    float t1 = (float)s->imu1_gyro.imu1_temp * c->temp_lsb + c->temp_zero_c;
    float t2 = (float)s->imu2_gyro.imu2_temp * c->temp_lsb + c->temp_zero_c;
    m->theta1_pot = (float)((int32_t)s->joints.pot_adc - c->pot_zero) * c->pot_lsb;
    m->theta2_enc = (float)s->joints.enc_counts * c->enc_lsb + c->enc_zero_rad;
    m->gyro1_z = (float)s->imu1_gyro.imu1_gz * c->gyro_lsb -
                 (c->imu1_gyro_b0 + c->imu1_gyro_slope * t1);
    m->gyro2_z = (float)s->imu2_gyro.imu2_gz * c->gyro_lsb -
                 (c->imu2_gyro_b0 + c->imu2_gyro_slope * t2);
    correct_acc(c->imu1_acc_corr, c->imu1_acc_bias, s->imu1_acc.imu1_ax, s->imu1_acc.imu1_ay,
                s->imu1_acc.imu1_az, c->acc_lsb, m->acc1);
    correct_acc(c->imu2_acc_corr, c->imu2_acc_bias, s->imu2_acc.imu2_ax, s->imu2_acc.imu2_ay,
                s->imu2_acc.imu2_az, c->acc_lsb, m->acc2);
}

/* ---- trajectory reference ------------------------------------------------------------ */

static float table_y(const bra_fw_t *fw, uint32_t i)
{
    const bra_traj_point_t *p = &fw->traj->points[i];
    return bra_ee_y(&fw->cfg, p->theta1, p->theta2);
}

/* The table at time t: angles and rates interpolated, alpha2 the finite difference of omega2
 * over the interval, and where t falls (interval i, fraction u); at rest before and after it. */
typedef struct { float th1, th2, w1, w2, a2, u; uint32_t i; } bra_ref_t;

static void reference(bra_fw_t *fw, float t, bra_ref_t *r)
{
    const bra_traj_point_t *p = fw->traj->points;
    uint32_t n = fw->traj->n, i;
    float u;
    memset(r, 0, sizeof *r);
    if (t <= p[0].t || t >= p[n - 1].t) {
        const bra_traj_point_t *q = t <= p[0].t ? &p[0] : &p[n - 1];
        r->th1 = q->theta1;
        r->th2 = q->theta2;
        r->i = t <= p[0].t ? 0u : n - 1u;
        return;
    }
    if (fw->cursor >= n - 1 || p[fw->cursor].t > t)
        fw->cursor = 0;
    i = fw->cursor;
    while (i + 1 < n - 1 && p[i + 1].t <= t)
        i++;
    fw->cursor = i;
    u = (t - p[i].t) / (p[i + 1].t - p[i].t);
    r->th1 = p[i].theta1 + u * (p[i + 1].theta1 - p[i].theta1);
    r->th2 = p[i].theta2 + u * (p[i + 1].theta2 - p[i].theta2);
    r->w1 = p[i].omega1 + u * (p[i + 1].omega1 - p[i].omega1);
    r->w2 = p[i].omega2 + u * (p[i + 1].omega2 - p[i].omega2);
    r->a2 = (p[i + 1].omega2 - p[i].omega2) / (p[i + 1].t - p[i].t);
    r->i = i;
    r->u = u;
}

/* Fast-forward: the time of the table point, on the way down, whose gripper height matches y. */
static float fast_forward(const bra_fw_t *fw, float y)
{
    uint32_t n = fw->traj->n, i, imin = 0;
    float ymin = table_y(fw, 0);
    const bra_traj_point_t *p = fw->traj->points;
    for (i = 1; i < n; i++) {
        float yi = table_y(fw, i);
        if (yi < ymin) {
            ymin = yi;
            imin = i;
        }
    }
    for (i = 1; i <= imin; i++) {
        float y0 = table_y(fw, i - 1), y1 = table_y(fw, i);
        if (y1 <= y) {
            float u = (y0 - y1) > 0.0f ? (y0 - y) / (y0 - y1) : 1.0f;
            if (u < 0.0f)
                u = 0.0f;
            return p[i - 1].t + u * (p[i].t - p[i - 1].t);
        }
    }
    return p[imin].t;
}

static int lqr_mode(const bra_config_t *c) { return c->mode == 0 && c->ctrl_mode == 1; }

/* ---- state machine ------------------------------------------------------------------- */

static void enter(bra_fw_t *fw, bra_state_t s)
{
    fw->st.state = (int32_t)s;
    fw->t_entry = fw->st.t;
}

static void fault(bra_fw_t *fw, bra_fault_t why)
{
    if (fw->st.state == BRA_ST_FAULT)
        return;
    fw->st.fault = (int32_t)why;
    enter(fw, BRA_ST_FAULT);
}

static int running(const bra_fw_t *fw)
{
    return fw->st.state >= BRA_ST_DELAY && fw->st.state <= BRA_ST_CATCH;
}


/* The table's time at which its jaw, rising to the catch, is `below` under the catch height
 * (the last crossing; the end if it never is). */
static float table_time_below_catch(const bra_fw_t *fw, float below)
{
    const bra_traj_point_t *p = fw->traj->points;
    float y_aim = fw->traj->catch_y - below;
    uint32_t i = fw->traj->n - 1;
    while (i > 0 && table_y(fw, i) > y_aim)
        i--;
    if (i == fw->traj->n - 1)
        return p[i].t;
    {
        float y0 = table_y(fw, i), y1 = table_y(fw, i + 1);
        float u = y1 > y0 ? (y_aim - y0) / (y1 - y0) : 0.0f;
        return p[i].t + u * (p[i + 1].t - p[i].t);
    }
}

/* Pre-actuation's time to the aim point, preact_aim_m below the line (the jaw should meet the
 * conductor there: inside the catch radius, and clear of link 2 grazing the conductor above
 * it): the table's (the reference runs on the plan's clock, so that is the plan's time left),
 * never less than the gripper's distance over its measured upward speed would say near the
 * line (at speed, far out, that kinematic guess ignores the deceleration the table knows). */
static float preact_time_to_line(const bra_fw_t *fw, float to_go)
{
    float aim = fw->cfg.preact_aim_m;
    float table = table_time_below_catch(fw, aim) - fw->st.t_ref;
    float kinematic = (to_go - aim) / fw->st.ee_vy;
    return table > kinematic ? table : kinematic;
}

static void fsm(bra_fw_t *fw, const brp_sensors_t *in, const bra_q_t *q, float dt)
{
    const bra_config_t *c = &fw->cfg;
    float in_state = fw->st.t - fw->t_entry;
    int blocked = (int32_t)in->line_ir.ir_adc < c->ir_threshold;
    int ir_edge = blocked && !fw->ir_prev_blocked;
    fw->ir_prev_blocked = blocked;
    fw->st.ee_y = bra_ee_y(c, q->th1, q->th2);
    fw->st.ee_vy = bra_ee_vy(c, q);
    switch ((bra_state_t)fw->st.state) {
    case BRA_ST_INIT:
        if (fw->st.frames >= (uint32_t)c->init_frames)
            enter(fw, BRA_ST_WAIT_SWITCH);
        break;
    case BRA_ST_WAIT_SWITCH:
        if (fw->start_pending) {
            fw->start_pending = 0;
            fw->t_start = fw->st.t;
            bra_pid_reset(&fw->pid);
            if (c->mode == 1 || c->mode == 2) { /* position, idle: no brachiation sequence */
                enter(fw, BRA_ST_TRACK);
            } else {
                enter(fw, BRA_ST_DELAY);
                if (lqr_mode(c) && bra_lqr_design(c, fw->traj, &fw->lqr) != 0)
                    fault(fw, BRA_FAULT_CONTROL);
            }
        }
        break;
    case BRA_ST_DELAY:
        if (in_state >= c->op_delay_s - 1e-6f) {
            fw->t_release = fw->st.t;
            fw->y_release = fw->st.ee_y;
            fw->st.t_ref = 0.0f;
            enter(fw, BRA_ST_RELEASE);
        }
        break;
    case BRA_ST_RELEASE: /* the open command went out with the previous frame */
        enter(fw, BRA_ST_DETECT_FALL);
        break;
    case BRA_ST_DETECT_FALL:
        if (fw->y_release - fw->st.ee_y > c->fall_threshold_m) {
            /* the thesis jumps to the table's point at the measured height; ctrl_mode 1 to
             * the point as far below the table's start as the robot has fallen since the
             * release (a start off the plan keeps the plan's start, at rest like the robot) */
            float y_ff = lqr_mode(c) && c->lqr_ff == 0
                             ? table_y(fw, 0) - (fw->y_release - fw->st.ee_y)
                             : fw->st.ee_y;
            fw->st.t_ref = fast_forward(fw, y_ff);
            enter(fw, BRA_ST_TRACK);
        }
        break;
    case BRA_ST_TRACK:
        if (c->mode == 1 || c->mode == 2)
            break;
        fw->st.t_ref += dt;
        if (fw->st.t_ref >= c->ir_arm_s) {
            float to_go = fw->traj->catch_y - fw->st.ee_y;
            if (ir_edge)
                enter(fw, BRA_ST_CATCH);
            else if (c->preact_enable && fw->st.ee_vy > 1e-3f && to_go < c->preact_window_m &&
                     preact_time_to_line(fw, to_go) < c->preact_lead_s)
                enter(fw, BRA_ST_CATCH);
        }
        break;
    case BRA_ST_CATCH:
        fw->st.t_ref += dt;
        if (in_state >= c->catch_hold_s - 1e-6f)
            enter(fw, BRA_ST_DONE);
        break;
    case BRA_ST_DONE:
    case BRA_ST_FAULT:
        break;
    }
    if (c->mode == 0 && fw->st.state >= BRA_ST_RELEASE && fw->st.state <= BRA_ST_TRACK &&
        fw->st.t - fw->t_release > c->catch_deadline_s)
        fault(fw, BRA_FAULT_NO_CATCH);
}

/* ---- control --------------------------------------------------------------------------- */

static void control(bra_fw_t *fw, const bra_q_t *q, float dt)
{
    const bra_config_t *c = &fw->cfg;
    bra_fw_status_t *s = &fw->st;
    /* idle (mode 2): estimate and report, never drive the motor. Off from the release until the
     * fall is seen (Ch. 9): a torque there would swing the robot before the gripper has let go,
     * the very thing the fall detection waits for. */
    int on = c->mode != 2 && (s->state == BRA_ST_TRACK || s->state == BRA_ST_CATCH);
    float tau = 0.0f, t_end = fw->traj->points[fw->traj->n - 1].t;
    bra_ref_t r;
    s->ncpfl_active = 0;
    reference(fw, s->t_ref, &r);
    if (c->mode == 1) {
        s->ref_theta2 = c->pos_theta2_ref;
        s->ref_omega2 = s->ref_alpha2 = 0.0f;
    } else {
        s->ref_theta2 = r.th2;
        s->ref_omega2 = r.w2;
        s->ref_alpha2 = r.a2;
    }
    if (on) {
        float v;
        if (lqr_mode(c)) {
            /* v = theta2''_table - K e on the whole state, K interpolated along the table */
            const float e[4] = {q->th1 - r.th1, q->th2 - r.th2, q->w1 - r.w1, q->w2 - r.w2};
            uint32_t j = r.i + 1 < fw->lqr.n ? r.i + 1 : r.i;
            float fb = 0.0f;
            int k;
            for (k = 0; k < 4; k++)
                fb -= (fw->lqr.K[r.i][k] + r.u * (fw->lqr.K[j][k] - fw->lqr.K[r.i][k])) * e[k];
            fb = fb > c->lqr_v_max ? c->lqr_v_max : fb < -c->lqr_v_max ? -c->lqr_v_max : fb;
            v = fb;
        } else {
            v = bra_pid_step(&fw->pid, c, s->ref_theta2 - q->th2, dt) +
                c->pid_kv * (s->ref_omega2 - q->w2);
        }
        if (c->ff_enable)
            v += s->ref_alpha2;
        s->v = v;
        tau = bra_pfl_torque(c, q, v);
        if (c->mode == 0 && c->ncpfl_enable && s->t_ref >= t_end - c->ncpfl_window_s) {
            /* eq 7.13-7.17 on the gripper height, toward the table's height at t_ref */
            float th1r, th2r, dy, yr, yr2, vy;
            int ok;
            uint32_t i = fw->cursor;
            th1r = fw->traj->points[i].theta1;
            th2r = fw->traj->points[i].theta2;
            yr = bra_ee_y(c, th1r, th2r);
            yr2 = i + 1 < fw->traj->n ? table_y(fw, i + 1) : yr;
            dy = i + 1 < fw->traj->n ? (yr2 - yr) / (fw->traj->points[i + 1].t -
                                                     fw->traj->points[i].t) : 0.0f;
            if (s->t_ref >= t_end) {
                yr = fw->traj->catch_y;
                dy = 0.0f;
            }
            vy = c->ncpfl_kp * (yr - s->ee_y) + c->ncpfl_kd * (dy - s->ee_vy);
            {
                float t_nc = bra_ncpfl_torque(c, q, vy, &ok);
                if (ok) {
                    tau = t_nc;
                    s->ncpfl_active = 1;
                }
            }
        }
        if (c->dither_amp > 0.0f)
            tau += c->dither_amp * sinf(2.0f * BRA_PI * c->dither_hz * (s->t - fw->t_start));
        s->duty = bra_motor_duty(&fw->motor, c, tau, q->w2, dt, &s->tau, &s->current_model);
        s->motor_enable = 1;
    } else {
        s->v = 0.0f;
        s->tau = s->duty = s->current_model = 0.0f;
        s->motor_enable = 0;
        bra_motor_duty(&fw->motor, c, 0.0f, 0.0f, dt, &tau, &tau); /* the I2t budget cools */
    }
    s->i_limit = fw->motor.i_limit;
    switch ((bra_state_t)s->state) {
    case BRA_ST_RELEASE:
    case BRA_ST_DETECT_FALL:
    case BRA_ST_TRACK:
        s->gripper_cmd = 0.0f;
        break;
    case BRA_ST_CATCH:
    case BRA_ST_DONE:
        s->gripper_cmd = 1.0f;
        break;
    case BRA_ST_INIT:
    case BRA_ST_WAIT_SWITCH:
    case BRA_ST_DELAY:
        s->gripper_cmd = c->mode == 0 ? 1.0f : 0.0f;
        break;
    case BRA_ST_FAULT:
        break; /* keep the gripper where it is */
    }
}

/* ---- frames ------------------------------------------------------------------------------ */

static int16_t sat16(float v, float scale, int32_t lo, int32_t hi)
{
    float r = v / scale;
    if (!(r == r))
        return 0;
    r = r < 0.0f ? r - 0.5f : r + 0.5f;
    if (r <= (float)lo)
        return (int16_t)lo;
    if (r >= (float)hi)
        return (int16_t)hi;
    return (int16_t)(int32_t)r;
}

static void fill_frames(const bra_fw_t *fw, uint32_t seq, brp_actuators_t *act,
                        brp_telemetry_t *tel)
{
    const bra_fw_status_t *s = &fw->st;
    int on = s->motor_enable && s->state != BRA_ST_FAULT;
    memset(act, 0, sizeof *act);
    act->actuator_cmd.motor_duty =
        on ? sat16(s->duty, (float)BRP_ACTUATOR_CMD_MOTOR_DUTY_SCALE, BRP_ACTUATOR_CMD_MOTOR_DUTY_MIN,
                   BRP_ACTUATOR_CMD_MOTOR_DUTY_MAX)
           : 0;
    act->actuator_cmd.drive_cmd = 0;
    act->actuator_cmd.gripper_cmd = s->gripper_cmd > 0.5f ? (uint8_t)BRP_ACTUATOR_CMD_GRIPPER_CMD_MAX : 0u;
    act->actuator_cmd.motor_enable = on ? 1u : 0u;
    act->actuator_sync.seq = seq;
    if (!tel)
        return;
    memset(tel, 0, sizeof *tel);
    tel->telem_est.est_theta1 = sat16(fw->est.x[BRA_X_T1], (float)BRP_TELEM_EST_EST_THETA1_SCALE, -32768, 32767);
    tel->telem_est.est_theta2 = sat16(fw->est.x[BRA_X_T2], (float)BRP_TELEM_EST_EST_THETA2_SCALE, -32768, 32767);
    tel->telem_est.est_omega1 = sat16(fw->est.x[BRA_X_W1], (float)BRP_TELEM_EST_EST_OMEGA1_SCALE, -32768, 32767);
    tel->telem_est.est_omega2 = sat16(fw->est.x[BRA_X_W2], (float)BRP_TELEM_EST_EST_OMEGA2_SCALE, -32768, 32767);
    tel->telem_ctrl.ref_theta2 = sat16(s->ref_theta2, (float)BRP_TELEM_CTRL_REF_THETA2_SCALE, -32768, 32767);
    tel->telem_ctrl.ref_omega2 = sat16(s->ref_omega2, (float)BRP_TELEM_CTRL_REF_OMEGA2_SCALE, -32768, 32767);
    tel->telem_ctrl.ctrl_torque = sat16(on ? s->tau : 0.0f, (float)BRP_TELEM_CTRL_CTRL_TORQUE_SCALE, -32768, 32767);
    tel->telem_ctrl.ctrl_duty = sat16(on ? s->duty : 0.0f, (float)BRP_TELEM_CTRL_CTRL_DUTY_SCALE,
                                      BRP_TELEM_CTRL_CTRL_DUTY_MIN, BRP_TELEM_CTRL_CTRL_DUTY_MAX);
    tel->telem_state.seq = seq;
    tel->telem_state.fsm_state = (uint8_t)s->state;
}

void bra_fw_step(bra_fw_t *fw, const brp_sensors_t *in, brp_actuators_t *act,
                 brp_telemetry_t *tel)
{
    const bra_config_t *c = &fw->cfg;
    bra_meas_t m;
    bra_q_t q;
    uint32_t now = in->sensor_sync.bench_time_us, seq = in->sensor_sync.seq;
    float dt = c->period_s, cur;
    if (fw->have_last) {
        uint32_t dus = now - fw->last_time_us; /* wraps with the counter */
        uint32_t dseq = seq - fw->last_seq;
        /* wd_periods frames missing = a gap of wd_periods + 1 periods; half a period of jitter */
        float limit_us = ((float)c->wd_periods + 0.5f) * c->period_s * 1e6f;
        dt = (float)dus * 1e-6f;
        if (running(fw) && ((float)dus > limit_us || dseq > (uint32_t)c->wd_periods))
            fault(fw, BRA_FAULT_WATCHDOG);
        if (dt > 10.0f * c->period_s)
            dt = 10.0f * c->period_s; /* the estimator's model is for short steps */
    }
    fw->have_last = 1;
    fw->last_time_us = now;
    fw->last_seq = seq;
    fw->st.t += dt;
    fw->st.frames++;
    fw->st.seq = seq;

    measure(c, in, &m);
    bra_est_step(&fw->est, c, &m, dt);
    if (fw->est.diverged && fw->st.state != BRA_ST_DONE)
        fault(fw, BRA_FAULT_ESTIMATOR);
    cur = (float)((int32_t)in->joints.motor_current_adc - c->cur_zero) * c->cur_lsb;
    fw->st.current_meas = cur;
    fw->oc_count = fabsf(cur) > c->oc_limit_a ? fw->oc_count + 1 : 0;
    if (fw->oc_count >= c->oc_frames)
        fault(fw, BRA_FAULT_OVERCURRENT);

    q.th1 = fw->est.x[BRA_X_T1];
    q.th2 = fw->est.x[BRA_X_T2];
    q.w1 = fw->est.x[BRA_X_W1];
    q.w2 = fw->est.x[BRA_X_W2];
    fsm(fw, in, &q, dt);
    control(fw, &q, dt);
    fill_frames(fw, seq, act, tel);
}

int bra_fw_control(bra_fw_t *fw, const brp_control_t *in, brp_control_t *reply)
{
    switch (in->id) {
    case BRP_HELLO_ID:
        reply->id = BRP_HELLO_ID;
        reply->m.hello.protocol_version = (uint8_t)BRP_PROTOCOL_VERSION;
        reply->m.hello.role = (uint8_t)BRP_HELLO_ROLE_FIRMWARE;
        return 1;
    case BRP_HEARTBEAT_ID:
        reply->id = BRP_HEARTBEAT_ID;
        reply->m.heartbeat.hb_counter = fw->hb_counter++;
        reply->m.heartbeat.role = (uint8_t)BRP_HEARTBEAT_ROLE_FIRMWARE;
        return 1;
    case BRP_START_ID:
        if (fw->st.state == BRA_ST_INIT || fw->st.state == BRA_ST_WAIT_SWITCH)
            fw->start_pending = 1;
        return 0;
    case BRP_STOP_ID:
        if (fw->st.state != BRA_ST_FAULT && fw->st.state != BRA_ST_INIT) {
            enter(fw, BRA_ST_WAIT_SWITCH);
            fw->st.motor_enable = 0;
            fw->st.duty = fw->st.tau = 0.0f;
        }
        fw->start_pending = 0;
        return 0;
    case BRP_RESET_ID:
        bra_fw_reset(fw);
        return 0;
    default:
        return BRP_ERR_UNKNOWN_ID;
    }
}

int bra_fw_idle(bra_fw_t *fw, uint32_t us_since_frame, brp_actuators_t *act)
{
    const bra_config_t *c = &fw->cfg;
    if (!running(fw) ||
        (float)us_since_frame <= ((float)c->wd_periods + 0.5f) * c->period_s * 1e6f)
        return 0;
    fault(fw, BRA_FAULT_WATCHDOG);
    fw->st.motor_enable = 0;
    fill_frames(fw, fw->last_seq, act, NULL);
    return 1;
}

/* ---- wire level ------------------------------------------------------------------------- */

static int put_frame(uint8_t *out, size_t cap, size_t *used, const brp_msg_t *msgs, size_t n)
{
    int len;
    if (*used + 2u > cap)
        return BRP_ERR_SPACE;
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, n, out + *used + 2u,
                         cap - *used - 2u);
    if (len < 0)
        return len;
    brp_put_u16(out + *used, (uint16_t)len);
    *used += 2u + (size_t)len;
    return BRP_OK;
}

/* One actuator frame, encoded and appended as a reply record. */
static int put_actuators(const brp_actuators_t *act, uint8_t *out, size_t cap, size_t *used)
{
    brp_msg_t msgs[BRP_ACTUATORS_NMSG];
    int rc = brp_actuators_encode(act, msgs);
    if (rc < 0)
        return rc;
    return put_frame(out, cap, used, msgs, (size_t)rc);
}

static int unpack(bra_fw_t *fw, const uint8_t *payload, size_t n, size_t *count)
{
    return brp_frame_unpack((uint8_t)BRP_PROTOCOL_VERSION, payload, n, fw->msgs,
                            sizeof fw->msgs / sizeof fw->msgs[0], count);
}

int bra_fw_step_wire(void *st, const uint8_t *payload, size_t n, uint8_t *out, size_t cap,
                     size_t *out_len)
{
    bra_fw_t *fw = (bra_fw_t *)st;
    brp_sensors_t in;
    brp_actuators_t act;
    brp_telemetry_t tel;
    brp_msg_t msgs[BRP_TELEMETRY_NMSG];
    size_t count = 0, used = 0;
    int rc;
    *out_len = 0;
    if (cap < 2u * (2u + BRP_FRAME_HEADER + 3u * (BRP_MSG_OVERHEAD + BRP_MAX_DLC)))
        return BRP_ERR_SPACE; /* room for both replies, checked before the state changes */
    rc = unpack(fw, payload, n, &count);
    if (rc != BRP_OK)
        return rc;
    rc = brp_sensors_decode(&in, fw->msgs, count);
    if (rc != BRP_OK)
        return rc;
    bra_fw_step(fw, &in, &act, &tel);
    rc = put_actuators(&act, out, cap, &used);
    if (rc != BRP_OK)
        return rc;
    rc = brp_telemetry_encode(&tel, msgs);
    if (rc < 0)
        return rc;
    rc = put_frame(out, cap, &used, msgs, (size_t)rc);
    if (rc != BRP_OK)
        return rc;
    *out_len = used;
    return 2;
}

int bra_fw_control_wire(void *st, const uint8_t *payload, size_t n, uint8_t *out, size_t cap,
                        size_t *out_len)
{
    bra_fw_t *fw = (bra_fw_t *)st;
    brp_control_t in, reply;
    brp_msg_t msg;
    size_t count = 0, used = 0;
    int rc;
    *out_len = 0;
    if (cap < 2u + BRP_FRAME_HEADER + BRP_MSG_OVERHEAD + BRP_MAX_DLC)
        return BRP_ERR_SPACE;
    rc = unpack(fw, payload, n, &count);
    if (rc != BRP_OK)
        return rc;
    rc = brp_control_decode(&in, fw->msgs, count);
    if (rc != BRP_OK)
        return rc;
    rc = bra_fw_control(fw, &in, &reply);
    if (rc <= 0)
        return rc;
    rc = brp_control_encode(&reply, &msg);
    if (rc < 0)
        return rc;
    rc = put_frame(out, cap, &used, &msg, 1u);
    if (rc != BRP_OK)
        return rc;
    *out_len = used;
    return 1;
}

int bra_fw_idle_wire(void *st, uint32_t us_since_frame, uint8_t *out, size_t cap,
                     size_t *out_len)
{
    bra_fw_t *fw = (bra_fw_t *)st;
    brp_actuators_t act;
    size_t used = 0;
    int rc;
    *out_len = 0;
    if (!bra_fw_idle(fw, us_since_frame, &act))
        return 0;
    rc = put_actuators(&act, out, cap, &used);
    if (rc != BRP_OK)
        return rc;
    *out_len = used;
    return 1;
}

void bra_fw_get_status(const void *st, bra_fw_status_t *out)
{
    *out = ((const bra_fw_t *)st)->st;
}

void bra_fw_get_estimate(const void *st, float x[BRA_NX], float p_diag[BRA_NX])
{
    const bra_fw_t *fw = (const bra_fw_t *)st;
    int i;
    for (i = 0; i < BRA_NX; i++) {
        x[i] = fw->est.x[i];
        p_diag[i] = fw->est.P[i][i];
    }
}
