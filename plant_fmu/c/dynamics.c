/* Dynamics of the chain seen from its root gripper (ROBOT.md §2, §4, §5): dyn_kinematics, mass
 * matrix, friction, motor, and the constrained solve for accelerations and constraint forces. */
#define _GNU_SOURCE  /* sincos */
#include "dynamics.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------------------------------ */
/* Small fixed-size linear algebra (no allocation).                                            */

/* Cholesky solve of the n x n SPD system A x = b (A row-major, n <= 4). */
static bool chol_solve(int n, const double A[DYN_NQ][DYN_NQ], const double b[DYN_NQ], double x[DYN_NQ]) {
    double L[DYN_NQ][DYN_NQ] = {{0}};
    double scale = 0.0;
    for (int i = 0; i < n; i++) scale = fmax(scale, fabs(A[i][i]));
    if (!(scale > 0.0)) return false;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j <= i; j++) {
            double s = A[i][j];
            for (int k = 0; k < j; k++) s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > 1e-12 * scale)) return false;
                L[i][i] = sqrt(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    }
    double y[DYN_NQ];
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = y[i];
        for (int k = i + 1; k < n; k++) s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
    return true;
}

/* ------------------------------------------------------------------------------------------ */
/* The chain seen from its root gripper                                                        */

void dyn_geo_for_root(const PlantParams *p, int root, PlantGeo *g) {
    if (root == PLANT_GRIP_A) {
        *g = (PlantGeo){p->m1, p->m2, p->l1, p->l2, p->lc1, p->lc2, p->I1, p->I2, 1.0};
    } else {  /* hanging from B: B's link (2) is the root link, COMs measured from the far ends */
        *g = (PlantGeo){p->m2, p->m1, p->l2, p->l1, p->l2 - p->lc2, p->l1 - p->lc1, p->I2, p->I1,
                        -1.0};
    }
}

/* Physical link angles/rates/accelerations (ROBOT.md's theta1, theta2) from rooted ones. */
void dyn_to_physical(const PlantState *s, const double r[2], double out[2], bool angles) {
    if (s->root == PLANT_GRIP_A) {
        out[0] = r[0];
        out[1] = r[1];
    } else {
        out[0] = r[0] + r[1] + (angles ? s->th_offset - PLANT_PI : 0.0);
        out[1] = -r[1];
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Kinematics                                                                                   */



void dyn_begin(Plant *m) {
    const PlantParams *p = &m->v.p;
    PlantCall *c = &m->call;
    double u = m->v.u.motor_duty;
    u = u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
    c->drive_v = u * p->V_supply;
    c->emf_k = p->k_m * p->N_gear;
    c->torque_k = p->eta_gear * p->N_gear * p->k_m;
    c->ic2 = p->I_cont * p->I_cont;
    m->trig.valid = false;
    m->hang.valid = false;
    m->fixed.valid = false;
}

/* sin and cos of base + d from the base's (s0, c0), |d| <= TRIG_REACH: angle addition with the
 * Taylor series of the small increment to d^5 and d^6 (the first terms left out, d^7/7! and
 * d^8/8!, are below 4e-19), the base's values added last so that they keep their bits. */
#define TRIG_REACH (1.0 / 128.0)
static inline void rotate(double s0, double c0, double d, double *s, double *c) {
    const double d2 = d * d;
    const double sd = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0)));
    const double cm1 = -0.5 * d2 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0)));
    *s = s0 + (c0 * sd + s0 * cm1);
    *c = c0 + (c0 * cm1 - s0 * sd);
}

static void trig_fresh(double t1, double t12, double sc[4]) {
    sincos(t1, &sc[0], &sc[1]);
    sincos(t12, &sc[2], &sc[3]);
}

void dyn_trig_near(Plant *m, const double q[DYN_NQ], double sc[4]) {
    const double t1 = q[DYN_QT1], t12 = q[DYN_QT1] + q[DYN_QT2];
    PlantTrig *c = &m->trig;
    if (m->v.p.reference_solver) { trig_fresh(t1, t12, sc); return; }
    const double d1 = t1 - c->t1, d12 = t12 - c->t12;  /* NaN when invalid or a NaN angle */
    if (c->valid && d1 == 0.0 && d12 == 0.0) {
        sc[0] = c->s1; sc[1] = c->c1; sc[2] = c->s12; sc[3] = c->c12;
    } else if (c->valid && fabs(d1) <= TRIG_REACH && fabs(d12) <= TRIG_REACH) {
        rotate(c->s1, c->c1, d1, &sc[0], &sc[1]);
        rotate(c->s12, c->c12, d12, &sc[2], &sc[3]);
    } else {
        trig_fresh(t1, t12, sc);
        *c = (PlantTrig){t1, t12, sc[0], sc[1], sc[2], sc[3], true};
    }
}

void dyn_kinematics_sc(const PlantGeo *p, const double v[DYN_NQ], const double sc[4], DynKin *k) {
    const double w1 = v[DYN_QT1], w12 = v[DYN_QT1] + v[DYN_QT2];
    k->s1 = sc[0]; k->c1 = sc[1]; k->s12 = sc[2]; k->c12 = sc[3];
    /* COM1 = P + lc1 (s1, -c1);  COM2 = P + l1 (s1, -c1) + lc2 (s12, -c12) */
    double J1[2][DYN_NQ] = {{1, 0, p->lc1 * k->c1, 0}, {0, 1, p->lc1 * k->s1, 0}};
    double J2[2][DYN_NQ] = {{1, 0, p->l1 * k->c1 + p->lc2 * k->c12, p->lc2 * k->c12},
                        {0, 1, p->l1 * k->s1 + p->lc2 * k->s12, p->lc2 * k->s12}};
    memcpy(k->J1, J1, sizeof J1);
    memcpy(k->J2, J2, sizeof J2);
    k->a1q[0] = -p->lc1 * w1 * w1 * k->s1;
    k->a1q[1] = p->lc1 * w1 * w1 * k->c1;
    k->a2q[0] = -p->l1 * w1 * w1 * k->s1 - p->lc2 * w12 * w12 * k->s12;
    k->a2q[1] = p->l1 * w1 * w1 * k->c1 + p->lc2 * w12 * w12 * k->c12;
}

void dyn_kinematics(const PlantGeo *p, const double q[DYN_NQ], const double v[DYN_NQ], DynKin *k) {
    const double t1 = q[DYN_QT1], t12 = q[DYN_QT1] + q[DYN_QT2];
    const double sc[4] = {sin(t1), cos(t1), sin(t12), cos(t12)};
    dyn_kinematics_sc(p, v, sc, k);
}

/* Column i of the two COM Jacobians: J1[0][i], J1[1][i], J2[0][i], J2[1][i]. The formulas below
 * take columns as values so that the fast path can pass the constant 0s and 1s as literals (the
 * compiler then folds only what IEEE arithmetic makes exact: x * 1, not x * 0 or 0 + x). */
typedef struct { double x1, y1, x2, y2; } JCol;

static inline JCol jcol(const DynKin *k, int i) {
    return (JCol){k->J1[0][i], k->J1[1][i], k->J2[0][i], k->J2[1][i]};
}

/* One entry of m1 J1^T J1 + m2 J2^T J2 (without the rotational inertia). */
static inline double mass_cols(const PlantGeo *p, JCol a, JCol b) {
    double s = 0.0;
    s += p->m1 * a.x1 * b.x1 + p->m2 * a.x2 * b.x2;
    s += p->m1 * a.y1 * b.y1 + p->m2 * a.y2 * b.y2;
    return s;
}

/* Gravity and velocity-product generalised force on a coordinate: m J^T (g - Jdot qdot) summed. */
static inline double force_col(const PlantGeo *G, JCol a, const double a1q[2], const double a2q[2],
                               double g) {
    const double gv[2] = {0.0, -g};
    double s = 0.0;
    s += G->m1 * a.x1 * (gv[0] - a1q[0]) + G->m2 * a.x2 * (gv[0] - a2q[0]);
    s += G->m1 * a.y1 * (gv[1] - a1q[1]) + G->m2 * a.y2 * (gv[1] - a2q[1]);
    return s;
}

static inline double gen_force(const PlantGeo *G, const DynKin *k, double g, int i) {
    return force_col(G, jcol(k, i), k->a1q, k->a2q, g);
}

void dyn_mass_matrix(const PlantGeo *p, const DynKin *k, double M[DYN_NQ][DYN_NQ]) {
    for (int i = 0; i < DYN_NQ; i++)
        for (int j = 0; j < DYN_NQ; j++) M[i][j] = mass_cols(p, jcol(k, i), jcol(k, j));
    /* rotational inertia: link 1 turns with theta1, link 2 with theta1 + theta2 */
    M[DYN_QT1][DYN_QT1] += p->I1 + p->I2;
    M[DYN_QT1][DYN_QT2] += p->I2;
    M[DYN_QT2][DYN_QT1] += p->I2;
    M[DYN_QT2][DYN_QT2] += p->I2;
}

/* Coulomb + viscous friction, Coulomb part on a linear ramp inside |w| < omega_th (ROBOT.md §4). */
static double friction(double Fc, double fv, double w_th, double w) {
    const double ramp = fabs(w) < w_th ? w / w_th : (w > 0 ? 1.0 : -1.0);
    return Fc * ramp + fv * w;
}

/* Motor and controller (ROBOT.md §5): quasi-static armature, current clamped to the limit.
 * w2 is the physical elbow rate; tau the physical elbow torque. */
static void motor(const Plant *m, double w2, double i_limit, double *I, double *tau, double *P) {
    const PlantParams *p = &m->v.p;
    const PlantCall *c = &m->call;  /* the duty clamped to [-1, 1] (dyn_begin) */
    if (!m->v.u.motor_enable) { *I = *tau = *P = 0.0; return; }
    const double emf = c->emf_k * w2;                       /* back-EMF at the motor, V */
    double i = (c->drive_v - emf) / p->R_m;
    i = i > i_limit ? i_limit : (i < -i_limit ? -i_limit : i);
    *I = i;
    *tau = c->torque_k * i;                                 /* = eta (sigma u - psi w) unlimited */
    *P = (p->R_m * i + emf) * i;                            /* terminal voltage x current */
}

bool dyn_coord_locked(const PlantParams *p, PlantMode mode, const bool stuck[DYN_NLOCK], int i) {
    switch (mode) {
    case PLANT_MODE_HANG:
        if (i == DYN_QX || i == DYN_QY) return !dyn_slides(p, mode, stuck);
        if (i == DYN_QT1) return stuck[DYN_LOCK_T1];
        return stuck[DYN_LOCK_T2] || p->elbow_locked;
    case PLANT_MODE_FLIGHT:
        if (i == DYN_QT2) return stuck[DYN_LOCK_T2] || p->elbow_locked;
        return false;
    default:
        return true;
    }
}

/* ------------------------------------------------------------------------------------------ */
/* The fast path: the robot hanging from a gripper that holds the line without sliding           */

/* PlantHang for the present root (the products dyn_mass_matrix and gen_force form term by term). */
static const PlantHang *hang_constants(Plant *m) {
    PlantHang *h = &m->hang;
    if (h->valid && h->root == m->s.root) return h;
    const PlantGeo *G = &m->s.geo;
    const double g = m->v.p.g;
    h->kb = G->m2 * G->l1 * G->lc2;
    h->kd = G->m2 * G->lc2 * G->lc2 + G->I2;
    h->ka = G->m1 * G->lc1 * G->lc1 + G->m2 * (G->l1 * G->l1 + G->lc2 * G->lc2) + G->I1 + G->I2;
    h->p1 = G->m1 * G->lc1 + G->m2 * G->l1;
    h->p2 = G->m2 * G->lc2;
    h->g1 = g * h->p1;
    h->g2 = g * h->p2;
    h->gm = g * (G->m1 + G->m2);
    h->root = m->s.root;
    h->valid = true;
    return h;
}

/* The hanging pendulum's accelerations, motor current and power at the angles' sines and
 * cosines sc (x, y are locked; one joint, or none, free if stuck), in closed form:
 *   M [a1 a2]^T = Q,  M11 = ka + 2 kb c2, M12 = kd + kb c2, M22 = kd,
 *   Q1 = -g1 s1 - g2 s12 + kb s2 (w12^2 - w1^2) - friction,  Q2 = -g2 s12 - kb s2 w1^2 + motor,
 * solved by the 2 x 2 inverse (1 x 1 with a stuck joint): the general solve's equations with the
 * zero rows and columns of the locked x, y left out, not its bits (docs/plant_fmu.md). Returns
 * false when M is not positive definite as chol_solve requires. Writes acc, current, torque,
 * power, and Q, M for the reactions. */
typedef struct { double M11, M12, M22, Q1, Q2; } HangRows;

static inline bool hang_core(const Plant *m, const PlantHang *h, bool free1, bool free2,
                             const double sc[4], double w1, double w2, double i_limit,
                             PlantEval *e, HangRows *r) {
    const PlantParams *p = &m->v.p;
    const double s1 = sc[0], c1 = sc[1], s12 = sc[2], c12 = sc[3];
    const double c2 = c12 * c1 + s12 * s1, s2 = s12 * c1 - c12 * s1;  /* of theta2' */
    const double w12 = w1 + w2, w1s = w1 * w1;
    motor(m, m->s.geo.sgn * w2, i_limit, &e->current, &e->torque, &e->power);
    const double M11 = h->ka + 2.0 * h->kb * c2, M12 = h->kd + h->kb * c2, M22 = h->kd;
    double Q1 = -h->g1 * s1 - h->g2 * s12 + h->kb * s2 * (w12 * w12 - w1s);
    double Q2 = -h->g2 * s12 - h->kb * s2 * w1s + m->s.geo.sgn * e->torque;
    if (free1) Q1 -= friction(p->Fc1, p->fv1, p->omega_th, w1);
    if (free2) Q2 -= friction(p->Fc2, p->fv2, p->omega_th, w2);
    double a1 = 0.0, a2 = 0.0;
    if (free1 && free2) {
        /* Cholesky's pivots M11 and det / M11 against 1e-12 of the larger diagonal entry */
        const double scale = M11 > M22 ? M11 : M22, det = M11 * M22 - M12 * M12;
        if (!(M11 > 1e-12 * scale) || !(det > 1e-12 * scale * M11)) return false;
        a1 = (M22 * Q1 - M12 * Q2) / det;
        a2 = (M11 * Q2 - M12 * Q1) / det;
    } else if (free1) {
        if (!(M11 > 0.0)) return false;
        a1 = Q1 / M11;
    } else if (free2) {
        if (!(M22 > 0.0)) return false;
        a2 = Q2 / M22;
    }
    e->acc[DYN_QT1] = a1;
    e->acc[DYN_QT2] = a2;
    *r = (HangRows){M11, M12, M22, Q1, Q2};
    return true;
}

static inline bool free1_of(const bool stuck[DYN_NLOCK]) { return !stuck[DYN_LOCK_T1]; }
static inline bool free2_of(const PlantParams *p, const bool stuck[DYN_NLOCK]) {
    return !(stuck[DYN_LOCK_T2] || p->elbow_locked);
}

/* dyn_evaluate for PLANT_MODE_HANG without sliding (hang_core), with the line's reaction and
 * the holding torques unless !reactions. */
static void hang_evaluate(Plant *m, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
                          const double v[DYN_NQ], double i_limit, bool reactions, PlantEval *e) {
    const PlantHang *h = hang_constants(m);
    const bool free1 = free1_of(stuck), free2 = free2_of(&m->v.p, stuck);
    double sc[4];
    dyn_trig(m, q, sc);
    *e = (PlantEval){.ok = true};
    HangRows r;
    if (!hang_core(m, h, free1, free2, sc, v[DYN_QT1], v[DYN_QT2], i_limit, e, &r)) {
        e->ok = false;
        return;
    }
    if (!reactions) return;
    /* the line's reaction, rows x, y of M qdd - Q: the links' moments times their COM
     * accelerations (tangential and centripetal), plus the weight */
    const double s1 = sc[0], c1 = sc[1], s12 = sc[2], c12 = sc[3];
    const double a1 = e->acc[DYN_QT1], a12 = a1 + e->acc[DYN_QT2];
    const double w1s = v[DYN_QT1] * v[DYN_QT1], w12 = v[DYN_QT1] + v[DYN_QT2], w12s = w12 * w12;
    e->lamR[0] = h->p1 * (c1 * a1 - s1 * w1s) + h->p2 * (c12 * a12 - s12 * w12s);
    e->lamR[1] = h->p1 * (s1 * a1 + c1 * w1s) + h->p2 * (s12 * a12 + c12 * w12s) + h->gm;
    /* a stuck joint's row of M qdd - Q */
    if (!free1) e->hold[0] = r.M11 * a1 + r.M12 * e->acc[DYN_QT2] - r.Q1;
    if (!free2) e->hold[1] = r.M12 * a1 + r.M22 * e->acc[DYN_QT2] - r.Q2;
}

/* sc of the angles (t1, t12) near the base's (b1, b12, bsc): angle addition, or libm's beyond
 * TRIG_REACH. */
static inline void trig_near(double b1, double b12, const double bsc[4], double t1, double t12,
                             double sc[4]) {
    const double d1 = t1 - b1, d12 = t12 - b12;
    if (fabs(d1) <= TRIG_REACH && fabs(d12) <= TRIG_REACH) {
        rotate(bsc[0], bsc[1], d1, &sc[0], &sc[1]);
        rotate(bsc[2], bsc[3], d12, &sc[2], &sc[3]);
    } else {
        trig_fresh(t1, t12, sc);
    }
}

bool dyn_hang_substep(Plant *m, const PlantEval *e0, double h, double q[DYN_NQ],
                      double v[DYN_NQ], double *E_elec, double *i2t) {
    const PlantParams *p = &m->v.p;
    const PlantState *s = &m->s;
    const PlantHang *hc = hang_constants(m);
    const bool free1 = free1_of(s->stuck), free2 = free2_of(p, s->stuck);
    const double il = s->i_limit, ic2 = m->call.ic2;
    /* y = (theta1', theta2', omega1', omega2', E_elec, i2t); a stuck joint's angle stays */
    const double y0[6] = {q[DYN_QT1], q[DYN_QT2], v[DYN_QT1], v[DYN_QT2], *E_elec, *i2t};
    double sc0[4];
    dyn_trig(m, q, sc0);
    const double b1 = y0[0], b12 = y0[0] + y0[1];
    double k[4][6], sc[4];
    PlantEval e;
    HangRows r;
    const PlantEval *ek = e0;
    for (int st = 0; st < 4; st++) {
        double y[6];
        if (st == 0) {
            memcpy(y, y0, sizeof y);
            memcpy(sc, sc0, sizeof sc);
        } else {
            const double c = st == 3 ? h : 0.5 * h;
            for (int i = 0; i < 6; i++) y[i] = y0[i] + c * k[st - 1][i];
            trig_near(b1, b12, sc0, y[0], y[0] + y[1], sc);
        }
        if (st > 0 || !e0) {  /* hang_core writes all that is read below */
            if (!hang_core(m, hc, free1, free2, sc, y[2], y[3], il, &e, &r)) return false;
            ek = &e;
        }
        k[st][0] = free1 ? y[2] : 0.0;
        k[st][1] = free2 ? y[3] : 0.0;
        k[st][2] = ek->acc[DYN_QT1];
        k[st][3] = ek->acc[DYN_QT2];
        k[st][4] = ek->power;
        k[st][5] = ek->current * ek->current - ic2;
    }
    double y[6];
    for (int i = 0; i < 6; i++) {
        y[i] = y0[i] + h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        if (!isfinite(y[i])) return false;
    }
    for (int i = 0; i < 2; i++)
        if (!(fabs(y[i]) <= PLANT_POSITION_MAX && fabs(y[2 + i]) <= PLANT_SPEED_MAX)) return false;
    q[DYN_QT1] = y[0]; q[DYN_QT2] = y[1];
    v[DYN_QT1] = y[2]; v[DYN_QT2] = y[3];
    *E_elec = y[4];
    *i2t = y[5];
    /* the end state's sines and cosines from the start's: the next sub-step's base */
    const double t12 = y[0] + y[1];
    trig_near(b1, b12, sc0, y[0], t12, sc);
    m->trig = (PlantTrig){y[0], t12, sc[0], sc[1], sc[2], sc[3], true};
    return true;
}

/* Sliding: the free coordinates (x, y among them) under M a = Q + W lambda_n, where the line's
 * force on the root is lambda_n n plus kinetic friction mu |lambda_n| along t, against the
 * slide; and n . a_xy = 0 (the gripper stays on the line). The slide's direction is that of the
 * sub-step's start (m->s.v, frozen over the sub-step like the mode), or from rest the way the
 * held robot pushes. With lambda_n's sign unknown both are tried; neither consistent (the
 * Painlevé case) holds the gripper instead. Returns false to evaluate as held. */
static bool slide_solve(Plant *m, PlantMode mode, const bool stuck[DYN_NLOCK],
                        const double q[DYN_NQ], const double v[DYN_NQ], double i_limit,
                        int nf, const int fi[DYN_NQ], const double Mf[DYN_NQ][DYN_NQ],
                        const double bf[DYN_NQ], double af[DYN_NQ]) {
    const PlantParams *p = &m->v.p;
    const double tx = cos(p->line_slope), ty = sin(p->line_slope), nx = -ty, ny = tx;
    const double vt0 = m->s.v[DYN_QX] * tx + m->s.v[DYN_QY] * ty;
    double dir;  /* sign of the friction force on the robot along t */
    if (vt0 != 0.0) {
        dir = vt0 > 0.0 ? -1.0 : 1.0;
    } else {
        bool held[DYN_NLOCK] = {stuck[0], stuck[1], true};
        PlantEval h;
        dyn_evaluate(m, mode, held, q, v, i_limit, &h);
        const double ft = h.lamR[0] * tx + h.lamR[1] * ty;
        dir = ft > 0.0 ? 1.0 : (ft < 0.0 ? -1.0 : 0.0);
    }
    double a0[DYN_NQ] = {0};
    if (!chol_solve(nf, Mf, bf, a0)) return false;
    for (int sn = 1; sn >= -1; sn -= 2) {
        const double wx = nx + p->mu_line * dir * sn * tx, wy = ny + p->mu_line * dir * sn * ty;
        double w[DYN_NQ] = {0}, b[DYN_NQ] = {0};
        for (int a = 0; a < nf; a++) w[a] = fi[a] == DYN_QX ? wx : (fi[a] == DYN_QY ? wy : 0.0);
        if (!chol_solve(nf, Mf, w, b)) return false;
        /* x and y are the first two free coordinates (fi is ascending) */
        const double den = nx * b[0] + ny * b[1], num = -(nx * a0[0] + ny * a0[1]);
        if (!(den > 0.0)) continue;
        const double lam = num / den;
        if (lam * sn < 0.0) continue;
        for (int a = 0; a < nf; a++) af[a] = a0[a] + lam * b[a];
        return true;
    }
    return false;
}

/* Is m->fixed the evaluation of this caught state (the same bits of q, v and i_limit, the same
 * locks and root)? */
static bool fixed_is(const Plant *m, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
                     const double v[DYN_NQ], double i_limit) {
    const PlantFixed *f = &m->fixed;
    return f->valid && f->root == m->s.root && memcmp(f->q, q, sizeof f->q) == 0 &&
           memcmp(f->v, v, sizeof f->v) == 0 && memcmp(&f->i_limit, &i_limit, sizeof i_limit) == 0 &&
           memcmp(f->stuck, stuck, sizeof f->stuck) == 0;
}

static void fixed_keep(Plant *m, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
                       const double v[DYN_NQ], double i_limit, const PlantEval *e) {
    PlantFixed *f = &m->fixed;
    memcpy(f->q, q, sizeof f->q);
    memcpy(f->v, v, sizeof f->v);
    memcpy(f->stuck, stuck, sizeof f->stuck);
    f->i_limit = i_limit;
    f->root = m->s.root;
    f->e = *e;
    f->valid = true;
}

/* The dynamics M qdd = Q + lambda with lambda the constraint forces of the locked coordinates. */
void dyn_evaluate(Plant *m, PlantMode mode, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
                     const double v[DYN_NQ], double i_limit, PlantEval *e) {
    const PlantParams *p = &m->v.p;
    const bool fast = !p->reference_solver;
    if (fast && mode == PLANT_MODE_HANG && !dyn_slides(p, mode, stuck)) {
        hang_evaluate(m, stuck, q, v, i_limit, true, e);
        return;
    }
    if (fast && mode == PLANT_MODE_CAUGHT && fixed_is(m, stuck, q, v, i_limit)) {
        *e = m->fixed.e;
        return;
    }
    const PlantGeo *G = &m->s.geo;
    DynKin k;
    double M[DYN_NQ][DYN_NQ], Q[DYN_NQ], sc[4];
    dyn_trig(m, q, sc);
    dyn_kinematics_sc(G, v, sc, &k);
    /* the fixed robot (caught, frozen) needs no mass matrix */
    if (!fast || (mode != PLANT_MODE_CAUGHT && mode != PLANT_MODE_FROZEN)) dyn_mass_matrix(G, &k, M);
    memset(e, 0, sizeof *e);
    e->ok = true;
    motor(m, G->sgn * v[DYN_QT2], i_limit, &e->current, &e->torque, &e->power);

    for (int i = 0; i < DYN_NQ; i++) Q[i] = gen_force(G, &k, p->g, i);
    if (mode == PLANT_MODE_HANG && !stuck[0]) Q[DYN_QT1] -= friction(p->Fc1, p->fv1, p->omega_th, v[DYN_QT1]);
    Q[DYN_QT2] += G->sgn * e->torque;
    if (!(stuck[1] || p->elbow_locked)) Q[DYN_QT2] -= friction(p->Fc2, p->fv2, p->omega_th, v[DYN_QT2]);

    if (mode == PLANT_MODE_FROZEN) return;
    if (mode == PLANT_MODE_CAUGHT) {
        /* Static three-hinge arch: pins at both grippers and the elbow, velocities zero.
         * Rows theta1, theta2 of Q + JE^T lamE = 0 give lamE; rows x, y then give lamR.
         * Regularised so that collinear links (indeterminate axial force) stay finite. */
        const double bx1 = G->l1 * k.c1 + G->l2 * k.c12, by1 = G->l1 * k.s1 + G->l2 * k.s12;
        const double bx2 = G->l2 * k.c12, by2 = G->l2 * k.s12;
        const double A00 = bx1 * bx1 + bx2 * bx2, A01 = bx1 * by1 + bx2 * by2;
        const double A11 = by1 * by1 + by2 * by2;
        const double eps = 1e-9 * (A00 + A11);
        const double r0 = -(bx1 * Q[DYN_QT1] + bx2 * Q[DYN_QT2]), r1 = -(by1 * Q[DYN_QT1] + by2 * Q[DYN_QT2]);
        const double det = (A00 + eps) * (A11 + eps) - A01 * A01;
        e->lamE[0] = ((A11 + eps) * r0 - A01 * r1) / det;
        e->lamE[1] = ((A00 + eps) * r1 - A01 * r0) / det;
        e->lamR[0] = -Q[DYN_QX] - e->lamE[0];
        e->lamR[1] = -Q[DYN_QY] - e->lamE[1];
        if (fast) fixed_keep(m, stuck, q, v, i_limit, e);
        return;
    }
    int fi[DYN_NQ], nf = 0;
    for (int i = 0; i < DYN_NQ; i++)
        if (!dyn_coord_locked(&m->v.p, mode, stuck, i)) fi[nf++] = i;
    double Mf[DYN_NQ][DYN_NQ], bf[DYN_NQ], af[DYN_NQ] = {0};
    for (int a = 0; a < nf; a++) {
        bf[a] = Q[fi[a]];
        for (int b = 0; b < nf; b++) Mf[a][b] = M[fi[a]][fi[b]];
    }
    const bool sliding = dyn_slides(p, mode, stuck);
    if (sliding && !slide_solve(m, mode, stuck, q, v, i_limit, nf, fi,
                                (const double (*)[DYN_NQ])Mf, bf, af)) {
        bool held[DYN_NLOCK] = {stuck[0], stuck[1], true};
        dyn_evaluate(m, mode, held, q, v, i_limit, e);
        return;
    }
    if (!sliding && nf > 0 && !chol_solve(nf, (const double (*)[DYN_NQ])Mf, bf, af)) { e->ok = false; return; }
    for (int a = 0; a < nf; a++) e->acc[fi[a]] = af[a];
    double lam[DYN_NQ];
    for (int i = 0; i < DYN_NQ; i++) {
        double s = -Q[i];
        for (int j = 0; j < DYN_NQ; j++) s += M[i][j] * e->acc[j];
        /* sliding, rows x, y carry the line's force on the root: normal force and friction */
        lam[i] = dyn_coord_locked(&m->v.p, mode, stuck, i) || (sliding && i <= DYN_QY) ? s : 0.0;
    }
    e->lamR[0] = lam[DYN_QX];
    e->lamR[1] = lam[DYN_QY];
    e->hold[0] = lam[DYN_QT1];
    e->hold[1] = lam[DYN_QT2];
}


void dyn_evaluate_motion(Plant *m, PlantMode mode, const bool stuck[DYN_NLOCK],
                         const double q[DYN_NQ], const double v[DYN_NQ], double i_limit,
                         PlantEval *e) {
    if (!m->v.p.reference_solver && mode == PLANT_MODE_HANG && !dyn_slides(&m->v.p, mode, stuck))
        hang_evaluate(m, stuck, q, v, i_limit, false, e);
    else
        dyn_evaluate(m, mode, stuck, q, v, i_limit, e);
}

/* Impulsive locking of the coordinates in `zero`: the velocity change that zeroes them with
 * impulses on those coordinates alone, i.e. the momenta of the other free coordinates are
 * conserved (one coordinate: a stick; x and y together: the root gripper stops on the line). */
bool dyn_lock_velocity(Plant *m, const bool zero[DYN_NQ], double v[DYN_NQ]) {
    DynKin k;
    double M[DYN_NQ][DYN_NQ];
    dyn_kinematics(&m->s.geo, m->s.q, v, &k);
    dyn_mass_matrix(&m->s.geo, &k, M);
    int fi[DYN_NQ], nf = 0, jj[2] = {-1, -1}, nz = 0;
    for (int i = 0; i < DYN_NQ; i++)
        if (!dyn_coord_locked(&m->v.p, m->s.mode, m->s.stuck, i) || zero[i]) {
            if (zero[i]) {
                if (nz == 2) return false;
                jj[nz++] = nf;
            }
            fi[nf++] = i;
        }
    if (nz == 0) return true;
    double Mf[DYN_NQ][DYN_NQ], w[2][DYN_NQ] = {{0}};
    for (int a = 0; a < nf; a++)
        for (int c = 0; c < nf; c++) Mf[a][c] = M[fi[a]][fi[c]];
    for (int z = 0; z < nz; z++) {
        double b[DYN_NQ] = {0};
        b[jj[z]] = 1.0;
        if (!chol_solve(nf, (const double (*)[DYN_NQ])Mf, b, w[z])) return false;
    }
    if (nz == 1) {
        const double scale = -v[fi[jj[0]]] / w[0][jj[0]];
        for (int a = 0; a < nf; a++) v[fi[a]] += scale * w[0][a];
    } else {  /* impulses P solving W_zz P = -v_z (2 x 2) */
        const double a11 = w[0][jj[0]], a12 = w[1][jj[0]], a21 = w[0][jj[1]], a22 = w[1][jj[1]];
        const double det = a11 * a22 - a12 * a21;
        if (!(fabs(det) > 0.0)) return false;
        const double r1 = -v[fi[jj[0]]], r2 = -v[fi[jj[1]]];
        const double P1 = (a22 * r1 - a12 * r2) / det, P2 = (a11 * r2 - a21 * r1) / det;
        for (int a = 0; a < nf; a++) v[fi[a]] += P1 * w[0][a] + P2 * w[1][a];
    }
    for (int i = 0; i < DYN_NQ; i++)
        if (zero[i]) v[i] = 0.0;
    return true;
}
