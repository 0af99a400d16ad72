/* Control laws of bra_ctrl.h. */
#include "bra_ctrl.h"

#include <math.h>
#include <string.h>

static float friction(float w, float fv, float fc, float w_th, int coulomb)
{
    float f = fv * w;
    if (coulomb) /* continuous ramp through zero below w_th (ROBOT.md §4) */
        f += fabsf(w) >= w_th ? copysignf(fc, w) : fc * w / w_th;
    return f;
}

void bra_model(const bra_config_t *c, const bra_q_t *q, float M[2][2], float h[2])
{
    float c2 = cosf(q->th2), s2 = sinf(q->th2), k = c->m2 * c->l1 * c->lc2;
    float g1, g2;
    M[0][0] = c->I1 + c->I2 + c->m1 * c->lc1 * c->lc1 +
              c->m2 * (c->l1 * c->l1 + c->lc2 * c->lc2 + 2.0f * c->l1 * c->lc2 * c2);
    M[0][1] = M[1][0] = c->I2 + c->m2 * (c->lc2 * c->lc2 + c->l1 * c->lc2 * c2);
    M[1][1] = c->I2 + c->m2 * c->lc2 * c->lc2;
    g2 = c->m2 * c->lc2 * c->g * sinf(q->th1 + q->th2);
    g1 = (c->m1 * c->lc1 + c->m2 * c->l1) * c->g * sinf(q->th1) + g2;
    /* C11 = -k s2 w2, C12 = -k s2 (w1 + w2), C21 = k s2 w1, C22 = 0 */
    h[0] = -k * s2 * q->w2 * q->w1 - k * s2 * (q->w1 + q->w2) * q->w2 + g1 +
           friction(q->w1, c->fv1, c->fc1, c->omega_th, c->pfl_coulomb);
    h[1] = k * s2 * q->w1 * q->w1 + g2 +
           friction(q->w2, c->fv2, c->fc2, c->omega_th, c->pfl_coulomb);
}

float bra_pfl_torque(const bra_config_t *c, const bra_q_t *q, float v)
{
    float M[2][2], h[2], a1;
    bra_model(c, q, M, h);
    a1 = -(M[0][1] * v + h[0]) / M[0][0];
    return M[1][0] * a1 + M[1][1] * v + h[1];
}

float bra_pfl_accel1(const bra_config_t *c, const bra_q_t *q, float v)
{
    float M[2][2], h[2];
    bra_model(c, q, M, h);
    return -(M[0][1] * v + h[0]) / M[0][0];
}

/* ---- time-varying LQR ------------------------------------------------------------------ */

#define NS 4 /* theta1, theta2, omega1, omega2 */

static void mat_mul(float a[NS][NS], float b[NS][NS], float out[NS][NS])
{
    int i, j, k;
    for (i = 0; i < NS; i++)
        for (j = 0; j < NS; j++) {
            float s = 0.0f;
            for (k = 0; k < NS; k++)
                s += a[i][k] * b[k][j];
            out[i][j] = s;
        }
}

/* The PFL'd robot linearised at table point (q, v): continuous A (rows theta, omega) and B.
 * Only theta1'' depends on the state beyond the kinematic rows; central differences of the
 * model (affine in v, so its v-derivative is exact). */
static void linearise(const bra_config_t *c, const bra_q_t *q, float v, float A[NS][NS],
                      float B[NS])
{
    static const float step[NS] = {1e-3f, 1e-3f, 1e-2f, 1e-2f};
    int j;
    memset(A, 0, sizeof(float) * NS * NS);
    A[0][2] = A[1][3] = 1.0f;
    for (j = 0; j < NS; j++) {
        bra_q_t hi = *q, lo = *q;
        float *ph = j == 0 ? &hi.th1 : j == 1 ? &hi.th2 : j == 2 ? &hi.w1 : &hi.w2;
        float *pl = j == 0 ? &lo.th1 : j == 1 ? &lo.th2 : j == 2 ? &lo.w1 : &lo.w2;
        *ph += step[j];
        *pl -= step[j];
        A[2][j] = (bra_pfl_accel1(c, &hi, v) - bra_pfl_accel1(c, &lo, v)) / (2.0f * step[j]);
    }
    B[0] = B[1] = 0.0f;
    B[2] = bra_pfl_accel1(c, q, v + 1.0f) - bra_pfl_accel1(c, q, v);
    B[3] = 1.0f;
}

int bra_lqr_design(const bra_config_t *c, const bra_traj_t *tr, bra_lqr_t *lqr)
{
    const bra_traj_point_t *p = tr->points;
    const float q[NS] = {c->lqr_q_theta1, c->lqr_q_theta2, c->lqr_q_omega1, c->lqr_q_omega2};
    float P[NS][NS];
    uint32_t n = tr->n, k;
    int i, j;
    lqr->n = 0;
    if (n < 2 || n > BRA_LQR_MAX)
        return -1;
    /* terminal cost: the state weights plus the jaw's height y = -(l1 c1 + l2 c12), through
     * its angle gradient (the catch needs the line in the jaw, wherever along it) */
    {
        float t1 = p[n - 1].theta1, t12 = p[n - 1].theta1 + p[n - 1].theta2;
        float dy[NS] = {c->l1 * sinf(t1) + c->l2 * sinf(t12), c->l2 * sinf(t12), 0.0f, 0.0f};
        for (i = 0; i < NS; i++)
            for (j = 0; j < NS; j++)
                P[i][j] = (i == j ? q[i] : 0.0f) + c->lqr_qf_height * dy[i] * dy[j];
    }
    for (k = n - 1; k-- > 0;) {
        float dt = p[k + 1].t - p[k].t, A[NS][NS], A2[NS][NS], B[NS], Ad[NS][NS], Bd[NS];
        float PA[NS][NS], BPA[NS], g, S[NS][NS];
        float v = (p[k + 1].omega2 - p[k].omega2) / dt;
        bra_q_t x;
        x.th1 = p[k].theta1, x.th2 = p[k].theta2, x.w1 = p[k].omega1, x.w2 = p[k].omega2;
        linearise(c, &x, v, A, B);
        mat_mul(A, A, A2);
        /* zero-order hold to second order: Ad = I + A dt + A^2 dt^2/2, Bd = (I dt + A dt^2/2) B */
        for (i = 0; i < NS; i++) {
            float ab = 0.0f;
            for (j = 0; j < NS; j++) {
                Ad[i][j] = (i == j ? 1.0f : 0.0f) + A[i][j] * dt + 0.5f * A2[i][j] * dt * dt;
                ab += A[i][j] * B[j];
            }
            Bd[i] = B[i] * dt + 0.5f * ab * dt * dt;
        }
        /* K = (r + Bd' P Bd)^-1 Bd' P Ad;  P <- Q + Ad' P Ad - Ad' P Bd K */
        mat_mul(P, Ad, PA);
        g = c->lqr_r;
        for (i = 0; i < NS; i++)
            for (j = 0; j < NS; j++)
                g += Bd[i] * P[i][j] * Bd[j];
        for (j = 0; j < NS; j++) {
            float s = 0.0f;
            for (i = 0; i < NS; i++)
                s += Bd[i] * PA[i][j];
            BPA[j] = s;
            lqr->K[k][j] = s / g;
        }
        for (i = 0; i < NS; i++)
            for (j = 0; j < NS; j++) {
                int m;
                float s = 0.0f;
                for (m = 0; m < NS; m++)
                    s += Ad[m][i] * PA[m][j];
                S[i][j] = s - BPA[i] * BPA[j] / g + (i == j ? q[i] : 0.0f);
            }
        for (i = 0; i < NS; i++)
            for (j = 0; j < NS; j++)
                P[i][j] = 0.5f * (S[i][j] + S[j][i]);
    }
    for (j = 0; j < NS; j++)
        lqr->K[n - 1][j] = lqr->K[n - 2][j];
    for (k = 0; k < n; k++)
        for (j = 0; j < NS; j++)
            if (!isfinite(lqr->K[k][j]))
                return -1;
    lqr->n = n;
    return 0;
}

float bra_ee_y(const bra_config_t *c, float th1, float th2)
{
    return -(c->l1 * cosf(th1) + c->l2 * cosf(th1 + th2));
}

float bra_ee_x(const bra_config_t *c, float th1, float th2)
{
    return c->l1 * sinf(th1) + c->l2 * sinf(th1 + th2);
}

float bra_ee_vy(const bra_config_t *c, const bra_q_t *q)
{
    float sp = sinf(q->th1 + q->th2);
    return (c->l1 * sinf(q->th1) + c->l2 * sp) * q->w1 + c->l2 * sp * q->w2;
}

float bra_ncpfl_torque(const bra_config_t *c, const bra_q_t *q, float vy, int *ok)
{
    /* y'' = J q'' + Jdot q', q'' = M^-1 (B tau - h)  =>  tau = (vy - Jdot q' + J M^-1 h) / (J M^-1 B) */
    float M[2][2], h[2], det, Mi[2][2], J[2], Jdq, a, b;
    float s1 = sinf(q->th1), c1 = cosf(q->th1), sp = sinf(q->th1 + q->th2),
          cp = cosf(q->th1 + q->th2), W = q->w1 + q->w2;
    bra_model(c, q, M, h);
    det = M[0][0] * M[1][1] - M[0][1] * M[1][0];
    Mi[0][0] = M[1][1] / det;
    Mi[1][1] = M[0][0] / det;
    Mi[0][1] = -M[0][1] / det;
    Mi[1][0] = -M[1][0] / det;
    J[0] = c->l1 * s1 + c->l2 * sp;
    J[1] = c->l2 * sp;
    Jdq = c->l1 * c1 * q->w1 * q->w1 + c->l2 * cp * W * W;
    b = J[0] * Mi[0][1] + J[1] * Mi[1][1];
    a = J[0] * (Mi[0][0] * h[0] + Mi[0][1] * h[1]) + J[1] * (Mi[1][0] * h[0] + Mi[1][1] * h[1]);
    if (!(fabsf(b) > 1e-3f) || !isfinite(det)) {
        *ok = 0;
        return 0.0f;
    }
    *ok = 1;
    return (vy - Jdq + a) / b;
}

void bra_pid_reset(bra_pid_t *p) { memset(p, 0, sizeof *p); }

float bra_pid_step(bra_pid_t *p, const bra_config_t *c, float err, float dt)
{
    /* Partial fractions of (kd s^2 + kp s + ki)/(s (tf s + 1)):
     *   ki/s + kd/tf + (kp - ki tf - kd/tf)/(tf s + 1) */
    float k = c->pid_gain, d = c->pid_kd / c->pid_tf;
    float pgain = c->pid_kp - c->pid_ki * c->pid_tf - d;
    float a = expf(-dt / c->pid_tf);
    p->integ += k * c->pid_ki * err * dt;
    p->lp = a * p->lp + (1.0f - a) * err;
    return p->integ + k * d * err + k * pgain * p->lp;
}

void bra_motor_reset(bra_motor_t *m, const bra_config_t *c)
{
    m->i2t = 0.0f;
    m->i_limit = c->i_peak;
}

float bra_motor_duty(bra_motor_t *m, const bra_config_t *c, float tau, float w, float dt,
                     float *tau_out, float *i_out)
{
    float sigma = c->n_gear * c->k_m * c->v_supply / c->r_m;
    float psi = c->n_gear * c->n_gear * c->k_m * c->k_m / c->r_m;
    float emf = c->n_gear * c->k_m * w; /* back-EMF, V */
    float ilim = m->i_limit * c->i_margin;
    float u = (tau / c->eta + psi * w) / sigma;
    float lo = (emf - c->r_m * ilim) / c->v_supply, hi = (emf + c->r_m * ilim) / c->v_supply;
    float i, budget;
    if (!isfinite(u))
        u = 0.0f;
    if (u < lo)
        u = lo;
    if (u > hi)
        u = hi;
    if (u < -1.0f)
        u = -1.0f;
    if (u > 1.0f)
        u = 1.0f;
    i = (c->v_supply * u - emf) / c->r_m;
    /* I2t: the peak lasts t_peak from cold, then i_cont until the excess has cooled off */
    m->i2t += (i * i - c->i_cont * c->i_cont) * dt;
    if (m->i2t < 0.0f)
        m->i2t = 0.0f;
    budget = (c->i_peak * c->i_peak - c->i_cont * c->i_cont) * c->t_peak;
    if (m->i2t >= budget)
        m->i_limit = c->i_cont;
    else if (m->i2t <= 0.5f * budget) /* hysteresis: no chatter at the budget's edge */
        m->i_limit = c->i_peak;
    *tau_out = c->eta * (sigma * u - psi * w);
    *i_out = i;
    return u;
}
