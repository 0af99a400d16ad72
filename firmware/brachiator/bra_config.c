/* Defaults, the name table and checks of bra_config_t (bra_config.h). */
#include "bra_config.h"

#include <math.h>
#include <string.h>

void bra_config_default(bra_config_t *cfg)
{
    static const float c1[9] = BRA_IMU1_ACC_CORR, b1[3] = BRA_IMU1_ACC_BIAS;
    static const float c2[9] = BRA_IMU2_ACC_CORR, b2[3] = BRA_IMU2_ACC_BIAS;
    memset(cfg, 0, sizeof *cfg);
#define BRA_CFG_DEF(t, n, d, u, doc) cfg->n = d;
#define BRA_CFG_NONE(n, c, u, doc)
    BRA_CONFIG_FIELDS(BRA_CFG_DEF, BRA_CFG_NONE)
#undef BRA_CFG_DEF
#undef BRA_CFG_NONE
    memcpy(cfg->imu1_acc_corr, c1, sizeof c1);
    memcpy(cfg->imu1_acc_bias, b1, sizeof b1);
    memcpy(cfg->imu2_acc_corr, c2, sizeof c2);
    memcpy(cfg->imu2_acc_bias, b2, sizeof b2);
}

size_t bra_config_size(void) { return sizeof(bra_config_t); }

#define BRA_TYPE_F BRA_FIELD_FLOAT
#define BRA_TYPE_I BRA_FIELD_INT
#define BRA_CFG_ROW(t, n, d, u, doc) \
    {#n, u, doc, (uint16_t)offsetof(bra_config_t, n), BRA_TYPE_##t, 1u},
#define BRA_CFG_AROW(n, c, u, doc) \
    {#n, u, doc, (uint16_t)offsetof(bra_config_t, n), BRA_FIELD_FLOAT, (uint8_t)(c)},
static const bra_config_field_t fields[] = {BRA_CONFIG_FIELDS(BRA_CFG_ROW, BRA_CFG_AROW)};
#define NFIELDS (sizeof fields / sizeof fields[0])

size_t bra_config_field_count(void) { return NFIELDS; }

const bra_config_field_t *bra_config_field(size_t i) { return i < NFIELDS ? &fields[i] : NULL; }

const bra_config_field_t *bra_config_find(const char *name)
{
    size_t i;
    for (i = 0; i < NFIELDS; i++)
        if (strcmp(fields[i].name, name) == 0)
            return &fields[i];
    return NULL;
}

int bra_config_set(bra_config_t *cfg, const char *name, uint32_t index, double value)
{
    const bra_config_field_t *f = bra_config_find(name);
    unsigned char *base = (unsigned char *)cfg;
    if (!f)
        return -1;
    if (index >= f->count)
        return -2;
    if (!isfinite(value))
        return -3;
    if (f->type == BRA_FIELD_INT) {
        int32_t v;
        if (value != floor(value) || value < -2147483648.0 || value > 2147483647.0)
            return -3;
        v = (int32_t)value;
        memcpy(base + f->offset, &v, sizeof v);
    } else {
        float v = (float)value;
        if (!isfinite(v))
            return -3;
        memcpy(base + f->offset + index * sizeof(float), &v, sizeof v);
    }
    return 0;
}

int bra_config_get(const bra_config_t *cfg, const char *name, uint32_t index, double *value)
{
    const bra_config_field_t *f = bra_config_find(name);
    const unsigned char *base = (const unsigned char *)cfg;
    if (!f)
        return -1;
    if (index >= f->count)
        return -2;
    if (f->type == BRA_FIELD_INT) {
        int32_t v;
        memcpy(&v, base + f->offset, sizeof v);
        *value = (double)v;
    } else {
        float v;
        memcpy(&v, base + f->offset + index * sizeof(float), sizeof v);
        *value = (double)v;
    }
    return 0;
}

static int field_index(const char *name)
{
    size_t i;
    for (i = 0; i < NFIELDS; i++)
        if (strcmp(fields[i].name, name) == 0)
            return (int)i + 1;
    return -1;
}

int bra_config_check(const bra_config_t *c)
{
#define BRA_REQ(cond, name) \
    do { if (!(cond)) return field_index(#name); } while (0)
    BRA_REQ(c->period_s > 0.0f, period_s);
    BRA_REQ(c->m1 > 0.0f, m1);
    BRA_REQ(c->m2 > 0.0f, m2);
    BRA_REQ(c->l1 > 0.0f, l1);
    BRA_REQ(c->l2 > 0.0f, l2);
    BRA_REQ(c->lc1 > 0.0f && c->lc1 <= c->l1, lc1);
    BRA_REQ(c->lc2 > 0.0f && c->lc2 <= c->l2, lc2);
    BRA_REQ(c->I1 >= 0.0f, I1);
    BRA_REQ(c->I2 >= 0.0f, I2);
    BRA_REQ(c->fv1 >= 0.0f, fv1);
    BRA_REQ(c->fv2 >= 0.0f, fv2);
    BRA_REQ(c->omega_th > 0.0f, omega_th);
    BRA_REQ(c->k_m > 0.0f, k_m);
    BRA_REQ(c->r_m > 0.0f, r_m);
    BRA_REQ(c->n_gear > 0.0f, n_gear);
    BRA_REQ(c->eta > 0.0f && c->eta <= 1.0f, eta);
    BRA_REQ(c->v_supply > 0.0f, v_supply);
    BRA_REQ(c->i_cont > 0.0f, i_cont);
    BRA_REQ(c->i_peak >= c->i_cont, i_peak);
    BRA_REQ(c->t_peak >= 0.0f, t_peak);
    BRA_REQ(c->i_margin > 0.0f && c->i_margin <= 1.0f, i_margin);
    BRA_REQ(c->oc_frames >= 1, oc_frames);
    BRA_REQ(c->est_p0_theta > 0.0f, est_p0_theta);
    BRA_REQ(c->est_p0_omega > 0.0f, est_p0_omega);
    BRA_REQ(c->est_p0_bias > 0.0f, est_p0_bias);
    BRA_REQ(c->est_q_jerk > 0.0f, est_q_jerk);
    BRA_REQ(c->est_q_bias >= 0.0f, est_q_bias);
    BRA_REQ(c->est_r_pot > 0.0f, est_r_pot);
    BRA_REQ(c->est_r_enc > 0.0f, est_r_enc);
    BRA_REQ(c->est_r_gyro > 0.0f, est_r_gyro);
    BRA_REQ(c->est_r_acc > 0.0f, est_r_acc);
    BRA_REQ(c->est_diverge_frames >= 1, est_diverge_frames);
    BRA_REQ(c->mode >= 0 && c->mode <= 2, mode);
    BRA_REQ(c->pid_tf > 0.0f, pid_tf);
    BRA_REQ(c->ctrl_mode == 0 || c->ctrl_mode == 1, ctrl_mode);
    BRA_REQ(c->lqr_q_theta1 >= 0.0f, lqr_q_theta1);
    BRA_REQ(c->lqr_q_theta2 >= 0.0f, lqr_q_theta2);
    BRA_REQ(c->lqr_q_omega1 >= 0.0f, lqr_q_omega1);
    BRA_REQ(c->lqr_q_omega2 >= 0.0f, lqr_q_omega2);
    BRA_REQ(c->lqr_r > 0.0f, lqr_r);
    BRA_REQ(c->lqr_qf_height >= 0.0f, lqr_qf_height);
    BRA_REQ(c->lqr_v_max >= 0.0f, lqr_v_max);
    BRA_REQ(c->lqr_ff == 0 || c->lqr_ff == 1, lqr_ff);
    BRA_REQ(c->dither_amp >= 0.0f, dither_amp);
    BRA_REQ(c->dither_hz >= 0.0f, dither_hz);
    BRA_REQ(c->ncpfl_window_s >= 0.0f, ncpfl_window_s);
    BRA_REQ(c->init_frames >= 0, init_frames);
    BRA_REQ(c->op_delay_s >= 0.0f, op_delay_s);
    BRA_REQ(c->fall_threshold_m > 0.0f, fall_threshold_m);
    BRA_REQ(c->catch_deadline_s > 0.0f, catch_deadline_s);
    BRA_REQ(c->ir_threshold >= 0 && c->ir_threshold <= 4096, ir_threshold);
    BRA_REQ(c->catch_hold_s >= 0.0f, catch_hold_s);
    BRA_REQ(c->preact_lead_s >= 0.0f, preact_lead_s);
    BRA_REQ(c->preact_aim_m >= 0.0f && c->preact_aim_m < c->preact_window_m, preact_aim_m);
    BRA_REQ(c->wd_periods >= 1, wd_periods);
#undef BRA_REQ
    return 0;
}
