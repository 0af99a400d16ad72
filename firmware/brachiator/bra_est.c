/* EKF of bra_est.h. Float throughout (an M4F has a single-precision FPU); sequential scalar
 * updates need no matrix inverse; P is kept symmetric after each update. */
#include "bra_est.h"

#include <math.h>
#include <string.h>

void bra_est_reset(bra_est_t *e) { memset(e, 0, sizeof *e); }

static void init(bra_est_t *e, const bra_config_t *c, const bra_meas_t *m)
{
    int i;
    memset(e->x, 0, sizeof e->x);
    memset(e->P, 0, sizeof e->P);
    if (c->est_init_from_sensors) {
        e->x[BRA_X_T1] = m->theta1_pot;
        e->x[BRA_X_T2] = m->theta2_enc;
    } else {
        e->x[BRA_X_T1] = c->est_theta1_0;
        e->x[BRA_X_T2] = c->est_theta2_0;
    }
    for (i = 0; i < 2; i++) {
        int k = 3 * i;
        e->P[k][k] = c->est_p0_theta * c->est_p0_theta;
        e->P[k + 1][k + 1] = c->est_p0_omega * c->est_p0_omega;
        e->P[k + 2][k + 2] = 100.0f; /* (10 rad/s^2)^2 */
    }
    e->P[BRA_X_B1][BRA_X_B1] = e->P[BRA_X_B2][BRA_X_B2] = c->est_p0_bias * c->est_p0_bias;
    e->initialised = 1;
}

static void predict(bra_est_t *e, const bra_config_t *c, float dt)
{
    /* x <- F x and P <- F P F' + Q with F block-diagonal [[1 dt dt^2/2][0 1 dt][0 0 1]] per
     * joint and identity for the biases; Q of white jerk (spectral density q^2). */
    float h2 = 0.5f * dt * dt, q = c->est_q_jerk * c->est_q_jerk;
    float FP[BRA_NX][BRA_NX];
    int i, j, k;
    static const int blk[2] = {0, 3};
    for (k = 0; k < 2; k++) {
        int b = blk[k];
        e->x[b] += e->x[b + 1] * dt + e->x[b + 2] * h2;
        e->x[b + 1] += e->x[b + 2] * dt;
    }
    /* FP = F P */
    memcpy(FP, e->P, sizeof FP);
    for (k = 0; k < 2; k++) {
        int b = blk[k];
        for (j = 0; j < BRA_NX; j++) {
            FP[b][j] = e->P[b][j] + dt * e->P[b + 1][j] + h2 * e->P[b + 2][j];
            FP[b + 1][j] = e->P[b + 1][j] + dt * e->P[b + 2][j];
        }
    }
    /* P = FP F' */
    memcpy(e->P, FP, sizeof FP);
    for (k = 0; k < 2; k++) {
        int b = blk[k];
        for (i = 0; i < BRA_NX; i++) {
            e->P[i][b] = FP[i][b] + dt * FP[i][b + 1] + h2 * FP[i][b + 2];
            e->P[i][b + 1] = FP[i][b + 1] + dt * FP[i][b + 2];
        }
    }
    for (k = 0; k < 2; k++) {
        int b = blk[k];
        float d2 = dt * dt, d3 = d2 * dt, d4 = d3 * dt, d5 = d4 * dt;
        e->P[b][b] += q * d5 / 20.0f;
        e->P[b][b + 1] += q * d4 / 8.0f;
        e->P[b + 1][b] += q * d4 / 8.0f;
        e->P[b][b + 2] += q * d3 / 6.0f;
        e->P[b + 2][b] += q * d3 / 6.0f;
        e->P[b + 1][b + 1] += q * d3 / 3.0f;
        e->P[b + 1][b + 2] += q * d2 / 2.0f;
        e->P[b + 2][b + 1] += q * d2 / 2.0f;
        e->P[b + 2][b + 2] += q * dt;
    }
    e->P[BRA_X_B1][BRA_X_B1] += c->est_q_bias * c->est_q_bias * dt;
    e->P[BRA_X_B2][BRA_X_B2] += c->est_q_bias * c->est_q_bias * dt;
}

/* Scalar update with innovation y (measured - predicted), row H, variance r; returns y. */
static float update(bra_est_t *e, const float H[BRA_NX], float y, float r)
{
    float PH[BRA_NX], K[BRA_NX], s = r;
    int i, j;
    for (i = 0; i < BRA_NX; i++) {
        float acc = 0.0f;
        for (j = 0; j < BRA_NX; j++)
            acc += e->P[i][j] * H[j];
        PH[i] = acc;
    }
    for (i = 0; i < BRA_NX; i++)
        s += H[i] * PH[i];
    if (!(s > 0.0f))
        return y;
    for (i = 0; i < BRA_NX; i++) {
        K[i] = PH[i] / s;
        e->x[i] += K[i] * y;
    }
    for (i = 0; i < BRA_NX; i++)
        for (j = i; j < BRA_NX; j++) {
            float v = e->P[i][j] - K[i] * PH[j];
            e->P[i][j] = e->P[j][i] = v;
        }
    return y;
}

static void unit_row(float H[BRA_NX], int a, int b)
{
    memset(H, 0, sizeof(float) * BRA_NX);
    H[a] = 1.0f;
    if (b >= 0)
        H[b] = 1.0f;
}

/* The specific-force model at the present estimate: the point each update linearises about. */
typedef struct { float t1, w1, a1, t2, w2, a2, s1, c1, s2, c2, sp, cp, W, A; } acc_point_t;

static void acc_point(const bra_est_t *e, acc_point_t *p)
{
    p->t1 = e->x[BRA_X_T1], p->w1 = e->x[BRA_X_W1], p->a1 = e->x[BRA_X_A1];
    p->t2 = e->x[BRA_X_T2], p->w2 = e->x[BRA_X_W2], p->a2 = e->x[BRA_X_A2];
    p->s1 = sinf(p->t1), p->c1 = cosf(p->t1), p->s2 = sinf(p->t2), p->c2 = cosf(p->t2);
    p->sp = sinf(p->t1 + p->t2), p->cp = cosf(p->t1 + p->t2);
    p->W = p->w1 + p->w2, p->A = p->a1 + p->a2;
}

/* Four sequential scalar updates: each one's innovation and row are taken at the estimate the
 * previous one left (a sequential EKF; the state before the first would count the same
 * correction again in every later update). */
static void update_accel(bra_est_t *e, const bra_config_t *c, const bra_meas_t *m)
{
    float H[BRA_NX], r = c->est_r_acc * c->est_r_acc, g = c->g;
    acc_point_t p;
    /* link 1 at its COM: fx = -lc1 w1^2 - g cos t1, fy = lc1 a1 + g sin t1 */
    acc_point(e, &p);
    memset(H, 0, sizeof H);
    H[BRA_X_T1] = g * p.s1;
    H[BRA_X_W1] = -2.0f * c->lc1 * p.w1;
    update(e, H, m->acc1[0] - (-c->lc1 * p.w1 * p.w1 - g * p.c1), r);
    acc_point(e, &p);
    memset(H, 0, sizeof H);
    H[BRA_X_T1] = g * p.c1;
    H[BRA_X_A1] = c->lc1;
    update(e, H, m->acc1[1] - (c->lc1 * p.a1 + g * p.s1), r);
    /* link 2 at its COM (phi = t1 + t2): the elbow's acceleration plus the COM's about it */
    acc_point(e, &p);
    memset(H, 0, sizeof H);
    H[BRA_X_T1] = g * p.sp;
    H[BRA_X_T2] = c->l1 * (p.a1 * p.c2 + p.w1 * p.w1 * p.s2) + g * p.sp;
    H[BRA_X_W1] = -2.0f * c->l1 * p.w1 * p.c2 - 2.0f * c->lc2 * p.W;
    H[BRA_X_W2] = -2.0f * c->lc2 * p.W;
    H[BRA_X_A1] = c->l1 * p.s2;
    update(e, H, m->acc2[0] - (c->l1 * (p.a1 * p.s2 - p.w1 * p.w1 * p.c2) - c->lc2 * p.W * p.W -
                               g * p.cp), r);
    acc_point(e, &p);
    memset(H, 0, sizeof H);
    H[BRA_X_T1] = g * p.cp;
    H[BRA_X_T2] = c->l1 * (-p.a1 * p.s2 + p.w1 * p.w1 * p.c2) + g * p.cp;
    H[BRA_X_W1] = 2.0f * c->l1 * p.w1 * p.s2;
    H[BRA_X_A1] = c->l1 * p.c2 + c->lc2;
    H[BRA_X_A2] = c->lc2;
    update(e, H, m->acc2[1] - (c->l1 * (p.a1 * p.c2 + p.w1 * p.w1 * p.s2) + c->lc2 * p.A +
                               g * p.sp), r);
}

void bra_est_step(bra_est_t *e, const bra_config_t *c, const bra_meas_t *m, float dt)
{
    float H[BRA_NX];
    int i, bad;
    if (!e->initialised) {
        init(e, c, m);
        dt = 0.0f;
    }
    if (dt > 0.0f)
        predict(e, c, dt);
    unit_row(H, BRA_X_T1, -1);
    e->innov_pot = update(e, H, m->theta1_pot - e->x[BRA_X_T1], c->est_r_pot * c->est_r_pot);
    unit_row(H, BRA_X_T2, -1);
    e->innov_enc = update(e, H, m->theta2_enc - e->x[BRA_X_T2], c->est_r_enc * c->est_r_enc);
    unit_row(H, BRA_X_W1, BRA_X_B1);
    update(e, H, m->gyro1_z - (e->x[BRA_X_W1] + e->x[BRA_X_B1]), c->est_r_gyro * c->est_r_gyro);
    memset(H, 0, sizeof H);
    H[BRA_X_W1] = H[BRA_X_W2] = H[BRA_X_B2] = 1.0f;
    update(e, H, m->gyro2_z - (e->x[BRA_X_W1] + e->x[BRA_X_W2] + e->x[BRA_X_B2]),
           c->est_r_gyro * c->est_r_gyro);
    if (c->est_use_acc)
        update_accel(e, c, m);
    bad = fabsf(e->innov_pot) > c->est_diverge_rad || fabsf(e->innov_enc) > c->est_diverge_rad;
    e->bad_frames = bad ? e->bad_frames + 1 : 0;
    for (i = 0; i < BRA_NX; i++)
        if (!isfinite(e->x[i]) || !isfinite(e->P[i][i]) || e->P[i][i] < 0.0f)
            e->diverged = 1;
    if (e->bad_frames >= c->est_diverge_frames)
        e->diverged = 1;
}
