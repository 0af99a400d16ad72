/* Physics of the brachiating robot plant. See docs/plant_fmu.md for the equations and laws. */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define NQ 4
enum { QX = 0, QY = 1, QT1 = 2, QT2 = 3 };
static const double PI = 3.14159265358979323846;

/* ------------------------------------------------------------------------------------------ */
/* Small fixed-size linear algebra (no allocation).                                            */

/* Cholesky solve of the n x n SPD system A x = b (A row-major, n <= 4). */
static bool chol_solve(int n, const double A[NQ][NQ], const double b[NQ], double x[NQ]) {
    double L[NQ][NQ] = {{0}};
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
    double y[NQ];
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

static void geo_for_root(const PlantParams *p, int root, PlantGeo *g) {
    if (root == GRIP_A) {
        *g = (PlantGeo){p->m1, p->m2, p->l1, p->l2, p->lc1, p->lc2, p->I1, p->I2, 1.0};
    } else {  /* hanging from B: B's link (2) is the root link, COMs measured from the far ends */
        *g = (PlantGeo){p->m2, p->m1, p->l2, p->l1, p->l2 - p->lc2, p->l1 - p->lc1, p->I2, p->I1,
                        -1.0};
    }
}

/* Physical link angles/rates/accelerations (ROBOT.md's theta1, theta2) from rooted ones. */
static void to_physical(const PlantState *s, const double r[2], double out[2], bool angles) {
    if (s->root == GRIP_A) {
        out[0] = r[0];
        out[1] = r[1];
    } else {
        out[0] = r[0] + r[1] + (angles ? s->th_offset - PI : 0.0);
        out[1] = -r[1];
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Kinematics                                                                                   */

typedef struct {
    double s1, c1, s12, c12;
    double J1[2][NQ], J2[2][NQ];  /* Jacobians of the link COM positions */
    double a1q[2], a2q[2];        /* velocity-product part of the COM accelerations */
} Kin;

static void kinematics(const PlantGeo *p, const double q[NQ], const double v[NQ], Kin *k) {
    const double t1 = q[QT1], t12 = q[QT1] + q[QT2];
    const double w1 = v[QT1], w12 = v[QT1] + v[QT2];
    k->s1 = sin(t1); k->c1 = cos(t1); k->s12 = sin(t12); k->c12 = cos(t12);
    /* COM1 = P + lc1 (s1, -c1);  COM2 = P + l1 (s1, -c1) + lc2 (s12, -c12) */
    double J1[2][NQ] = {{1, 0, p->lc1 * k->c1, 0}, {0, 1, p->lc1 * k->s1, 0}};
    double J2[2][NQ] = {{1, 0, p->l1 * k->c1 + p->lc2 * k->c12, p->lc2 * k->c12},
                        {0, 1, p->l1 * k->s1 + p->lc2 * k->s12, p->lc2 * k->s12}};
    memcpy(k->J1, J1, sizeof J1);
    memcpy(k->J2, J2, sizeof J2);
    k->a1q[0] = -p->lc1 * w1 * w1 * k->s1;
    k->a1q[1] = p->lc1 * w1 * w1 * k->c1;
    k->a2q[0] = -p->l1 * w1 * w1 * k->s1 - p->lc2 * w12 * w12 * k->s12;
    k->a2q[1] = p->l1 * w1 * w1 * k->c1 + p->lc2 * w12 * w12 * k->c12;
}

static void mass_matrix(const PlantGeo *p, const Kin *k, double M[NQ][NQ]) {
    for (int i = 0; i < NQ; i++)
        for (int j = 0; j < NQ; j++) {
            double s = 0.0;
            for (int r = 0; r < 2; r++)
                s += p->m1 * k->J1[r][i] * k->J1[r][j] + p->m2 * k->J2[r][i] * k->J2[r][j];
            M[i][j] = s;
        }
    /* rotational inertia: link 1 turns with theta1, link 2 with theta1 + theta2 */
    M[QT1][QT1] += p->I1 + p->I2;
    M[QT1][QT2] += p->I2;
    M[QT2][QT1] += p->I2;
    M[QT2][QT2] += p->I2;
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
    if (!m->v.u.motor_enable) { *I = *tau = *P = 0.0; return; }
    double u = m->v.u.motor_duty;
    u = u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
    const double emf = p->k_m * p->N_gear * w2;            /* back-EMF at the motor, V */
    double i = (u * p->V_supply - emf) / p->R_m;
    i = i > i_limit ? i_limit : (i < -i_limit ? -i_limit : i);
    *I = i;
    *tau = p->eta_gear * p->N_gear * p->k_m * i;            /* = eta (sigma u - psi w) unlimited */
    *P = (p->R_m * i + emf) * i;                            /* terminal voltage x current */
}

static bool coord_locked(const Plant *m, PlantMode mode, const bool stuck[2], int i) {
    switch (mode) {
    case MODE_HANG:
        if (i == QX || i == QY) return true;
        if (i == QT1) return stuck[0];
        return stuck[1] || m->v.p.elbow_locked;
    case MODE_FLIGHT:
        if (i == QT2) return stuck[1] || m->v.p.elbow_locked;
        return false;
    default:
        return true;
    }
}

/* The dynamics M qdd = Q + lambda with lambda the constraint forces of the locked coordinates. */
static void evaluate(const Plant *m, PlantMode mode, const bool stuck[2], const double q[NQ],
                     const double v[NQ], double i_limit, PlantEval *e) {
    const PlantParams *p = &m->v.p;
    const PlantGeo *G = &m->s.geo;
    Kin k;
    double M[NQ][NQ], Q[NQ];
    kinematics(G, q, v, &k);
    mass_matrix(G, &k, M);
    memset(e, 0, sizeof *e);
    e->ok = true;
    motor(m, G->sgn * v[QT2], i_limit, &e->current, &e->torque, &e->power);

    const double gv[2] = {0.0, -p->g};
    for (int i = 0; i < NQ; i++) {
        double s = 0.0;
        for (int r = 0; r < 2; r++)
            s += G->m1 * k.J1[r][i] * (gv[r] - k.a1q[r]) + G->m2 * k.J2[r][i] * (gv[r] - k.a2q[r]);
        Q[i] = s;
    }
    if (mode == MODE_HANG && !stuck[0]) Q[QT1] -= friction(p->Fc1, p->fv1, p->omega_th, v[QT1]);
    Q[QT2] += G->sgn * e->torque;
    if (!(stuck[1] || p->elbow_locked)) Q[QT2] -= friction(p->Fc2, p->fv2, p->omega_th, v[QT2]);

    if (mode == MODE_FROZEN) return;
    if (mode == MODE_CAUGHT) {
        /* Static three-hinge arch: pins at both grippers and the elbow, velocities zero.
         * Rows theta1, theta2 of Q + JE^T lamE = 0 give lamE; rows x, y then give lamR.
         * Regularised so that collinear links (indeterminate axial force) stay finite. */
        const double bx1 = G->l1 * k.c1 + G->l2 * k.c12, by1 = G->l1 * k.s1 + G->l2 * k.s12;
        const double bx2 = G->l2 * k.c12, by2 = G->l2 * k.s12;
        const double A00 = bx1 * bx1 + bx2 * bx2, A01 = bx1 * by1 + bx2 * by2;
        const double A11 = by1 * by1 + by2 * by2;
        const double eps = 1e-9 * (A00 + A11);
        const double r0 = -(bx1 * Q[QT1] + bx2 * Q[QT2]), r1 = -(by1 * Q[QT1] + by2 * Q[QT2]);
        const double det = (A00 + eps) * (A11 + eps) - A01 * A01;
        e->lamE[0] = ((A11 + eps) * r0 - A01 * r1) / det;
        e->lamE[1] = ((A00 + eps) * r1 - A01 * r0) / det;
        e->lamR[0] = -Q[QX] - e->lamE[0];
        e->lamR[1] = -Q[QY] - e->lamE[1];
        return;
    }
    int fi[NQ], nf = 0;
    for (int i = 0; i < NQ; i++)
        if (!coord_locked(m, mode, stuck, i)) fi[nf++] = i;
    double Mf[NQ][NQ], bf[NQ], af[NQ] = {0};
    for (int a = 0; a < nf; a++) {
        bf[a] = Q[fi[a]];
        for (int b = 0; b < nf; b++) Mf[a][b] = M[fi[a]][fi[b]];
    }
    if (nf > 0 && !chol_solve(nf, (const double (*)[NQ])Mf, bf, af)) { e->ok = false; return; }
    for (int a = 0; a < nf; a++) e->acc[fi[a]] = af[a];
    double lam[NQ];
    for (int i = 0; i < NQ; i++) {
        double s = -Q[i];
        for (int j = 0; j < NQ; j++) s += M[i][j] * e->acc[j];
        lam[i] = coord_locked(m, mode, stuck, i) ? s : 0.0;
    }
    e->lamR[0] = lam[QX];
    e->lamR[1] = lam[QY];
    e->hold[0] = lam[QT1];
    e->hold[1] = lam[QT2];
}

/* ------------------------------------------------------------------------------------------ */
/* Geometry of the line, the grippers and the obstacle                                         */

/* Gripper joints A, B (chain ends), elbow, and the jaw centres: B's jaw is at the end of link 2;
 * A's sits line_y above its joint (across the line), where the line is when A holds at the start. */
typedef struct { double x[2], y[2]; double ex, ey; double jx[2], jy[2]; } Points;

static void jaws(const PlantParams *p, Points *pt) {
    const double off = p->line_y * cos(p->line_slope);
    pt->jx[GRIP_A] = pt->x[GRIP_A] - off * sin(p->line_slope);
    pt->jy[GRIP_A] = pt->y[GRIP_A] + off * cos(p->line_slope);
    pt->jx[GRIP_B] = pt->x[GRIP_B];
    pt->jy[GRIP_B] = pt->y[GRIP_B];
}

static void points(const PlantParams *p, const PlantState *s, const double q[NQ], Points *pt) {
    const PlantGeo *G = &s->geo;
    const double rx = q[QX], ry = q[QY];
    pt->ex = rx + G->l1 * sin(q[QT1]);
    pt->ey = ry - G->l1 * cos(q[QT1]);
    const double tx = pt->ex + G->l2 * sin(q[QT1] + q[QT2]);
    const double ty = pt->ey - G->l2 * cos(q[QT1] + q[QT2]);
    const int r = s->root;
    pt->x[r] = rx; pt->y[r] = ry;
    pt->x[1 - r] = tx; pt->y[1 - r] = ty;
    jaws(p, pt);
}

/* Line frame: along = (r - r0).t, dist = -(r - r0).n (positive below the line). */
static void to_line(const PlantParams *p, double x, double y, double *along, double *dist) {
    const double ct = cos(p->line_slope), st = sin(p->line_slope);
    const double dx = x, dy = y - p->line_y;
    *along = dx * ct + dy * st;
    *dist = dx * st - dy * ct;
}

static double orthogonal(const PlantParams *p, const double f[2]) {
    return -f[0] * sin(p->line_slope) + f[1] * cos(p->line_slope);
}

/* Does the segment a->b (line frame) meet the rectangle [a0,a1] x [d0,d1]? (Liang-Barsky) */
static bool segment_hits_box(double a_a, double d_a, double a_b, double d_b, double a0, double a1,
                             double d0, double d1) {
    double t0 = 0.0, t1 = 1.0;
    const double da = a_b - a_a, dd = d_b - d_a;
    const double pp[4] = {-da, da, -dd, dd};
    const double qq[4] = {a_a - a0, a1 - a_a, d_a - d0, d1 - d_a};
    for (int i = 0; i < 4; i++) {
        if (pp[i] == 0.0) {
            if (qq[i] < 0.0) return false;
        } else {
            const double r = qq[i] / pp[i];
            if (pp[i] < 0.0) { if (r > t1) return false; if (r > t0) t0 = r; }
            else { if (r < t0) return false; if (r < t1) t1 = r; }
        }
    }
    return true;
}

static double contact_pos(const PlantParams *p) { return 1.0 - p->d_line / p->jaw_opening; }
static double capture_radius(const PlantParams *p) { return 0.5 * (p->jaw_opening - p->d_line); }
static bool grip_cmd(const Plant *m, int g) {
    return g == GRIP_A ? m->v.u.gripperA_cmd : m->v.u.gripper_cmd;
}
static const char *grip_name(int g) { return g == GRIP_A ? "gripper A" : "gripper B"; }

static void log_event(Plant *m, const char *fmt_what, double a, double b) {
    if (!m->log_event) return;
    char buf[256];
    snprintf(buf, sizeof buf, "t=%.6f s: ", m->s.time);
    size_t n = strlen(buf);
    snprintf(buf + n, sizeof buf - n, fmt_what, a, b);
    m->log_event(m->log_ctx, buf);
}

static void log_text(Plant *m, const char *what, const char *who) {
    if (!m->log_event) return;
    char buf[256];
    snprintf(buf, sizeof buf, "t=%.6f s: %s%s", m->s.time, who ? who : "", what);
    m->log_event(m->log_ctx, buf);
}

/* A gripper's jaw may touch the line when it can take it in (or holds it). */
static bool jaw_hits_line(const PlantParams *p, PlantState *s, int g, double d) {
    if (s->hold[g]) return false;
    if (s->leaving[g]) {
        if (fabs(d) <= capture_radius(p) + 0.5 * p->d_line) return false;
        s->leaving[g] = false;
    }
    const double gap = p->jaw_opening * (1.0 - s->grip[g]);
    return (gap < p->d_line && d < 0.5 * p->d_line) || d < -0.5 * p->jaw_opening;
}

static void check_collisions(Plant *m) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (s->collided || s->mode == MODE_FROZEN) return;
    Points pt;
    points(p, s, s->q, &pt);
    double aa[2], ad[2], ea, ed, ja, jd_jaw[2];
    for (int g = 0; g < 2; g++) {
        to_line(p, pt.x[g], pt.y[g], &aa[g], &ad[g]);
        to_line(p, pt.jx[g], pt.jy[g], &ja, &jd_jaw[g]);
    }
    to_line(p, pt.ex, pt.ey, &ea, &ed);
    const double r = 0.5 * p->d_line;
    const char *what = NULL;
    /* the line against each link up to its jaw (the last jaw_opening/2 at the gripper end) */
    const double len[2] = {p->l1, p->l2};
    for (int g = 0; g < 2 && !what; g++) {
        const double f = fmax(len[g] - 0.5 * p->jaw_opening, 0.0) / len[g];
        const double jd = ed + f * (ad[g] - ed);
        if (fmin(ed, jd) < r) what = g == GRIP_A ? "link 1 hit the line" : "link 2 hit the line";
        else if (jaw_hits_line(p, s, g, jd_jaw[g]))
            what = g == GRIP_A ? "gripper A hit the line" : "gripper B hit the line";
    }
    if (!what && p->obstacle_length > 0.0 && p->obstacle_height > 0.0) {
        const double a0 = p->obstacle_x - 0.5 * p->obstacle_length;
        const double a1 = p->obstacle_x + 0.5 * p->obstacle_length;
        if (segment_hits_box(aa[GRIP_A], ad[GRIP_A], ea, ed, a0, a1, 0.0, p->obstacle_height))
            what = "link 1 or gripper A hit the obstacle";
        else if (segment_hits_box(ea, ed, aa[GRIP_B], ad[GRIP_B], a0, a1, 0.0, p->obstacle_height))
            what = "link 2 or gripper B hit the obstacle";
    }
    if (what) {
        s->collided = true;
        log_text(m, what, "collision: ");
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Parameters                                                                                   */

bool plant_check_parameters(const PlantParams *p, char *msg, size_t n) {
    if (p->lc1 > p->l1) {
        snprintf(msg, n, "lc1 = %g must be in (0, l1 = %g]", p->lc1, p->l1);
        return false;
    }
    if (p->lc2 > p->l2) {
        snprintf(msg, n, "lc2 = %g must be in (0, l2 = %g]", p->lc2, p->l2);
        return false;
    }
    if (p->I_cont > p->I_peak) {
        snprintf(msg, n, "I_cont = %g must not exceed I_peak = %g", p->I_cont, p->I_peak);
        return false;
    }
    if (p->d_line >= p->jaw_opening) {
        snprintf(msg, n, "d_line = %g must be smaller than jaw_opening = %g", p->d_line,
                 p->jaw_opening);
        return false;
    }
    if (!p->elbow_locked && !(p->I2 + p->m2 * p->lc2 * p->lc2 > 0.0)) {
        snprintf(msg, n, "m2 = %g with I2 = %g leaves the elbow without inertia: "
                 "set elbow_locked or give link 2 a mass", p->m2, p->I2);
        return false;
    }
    return true;
}

/* ------------------------------------------------------------------------------------------ */
/* Outputs                                                                                      */

void plant_update_outputs(Plant *m) {
    const PlantParams *p = &m->v.p;
    const PlantState *s = &m->s;
    const PlantGeo *G = &s->geo;
    PlantOutputs *y = &m->v.y;
    PlantEval e;
    evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
    if (!e.ok) memset(e.acc, 0, sizeof e.acc);
    Kin k;
    double M[NQ][NQ];
    kinematics(G, s->q, s->v, &k);
    mass_matrix(G, &k, M);

    double th[2], w[2], al[2];
    to_physical(s, s->q + QT1, th, true);
    to_physical(s, s->v + QT1, w, false);
    to_physical(s, e.acc + QT1, al, false);
    y->theta1 = th[0];
    y->theta2 = th[1];
    y->omega1 = w[0];
    y->omega2 = w[1];
    y->alpha1 = al[0];
    y->alpha2 = al[1];
    y->motor_current = e.current;
    y->motor_torque = e.torque;
    y->P_elec = e.power;
    y->I_limit = s->i_limit;

    /* line forces per physical gripper */
    const double *fA = s->root == GRIP_A ? e.lamR : e.lamE;
    const double *fB = s->root == GRIP_A ? e.lamE : e.lamR;
    const double ct = cos(p->line_slope), st = sin(p->line_slope);
    y->F_x = fA[0];
    y->F_y = fA[1];
    y->F_parallel = fA[0] * ct + fA[1] * st;
    y->F_orthogonal = orthogonal(p, fA);
    y->FB_x = fB[0];
    y->FB_y = fB[1];
    y->FB_parallel = fB[0] * ct + fB[1] * st;
    y->FB_orthogonal = orthogonal(p, fB);

    Points pt;
    points(p, s, s->q, &pt);
    y->gripperA_x = pt.x[GRIP_A];
    y->gripperA_y = pt.y[GRIP_A];
    y->elbow_x = pt.ex;
    y->elbow_y = pt.ey;
    y->ee_x = pt.x[GRIP_B];
    y->ee_y = pt.y[GRIP_B];
    to_line(p, pt.jx[GRIP_B], pt.jy[GRIP_B], &y->line_along, &y->line_dist);
    to_line(p, pt.jx[GRIP_A], pt.jy[GRIP_A], &y->gripperA_line_along, &y->gripperA_line_dist);
    y->gripper_pos = s->grip[GRIP_B];
    y->gripperA_pos = s->grip[GRIP_A];

    double ek = 0.0;
    for (int i = 0; i < NQ; i++)
        for (int j = 0; j < NQ; j++) ek += 0.5 * s->v[i] * M[i][j] * s->v[j];
    y->E_kin = ek;
    const double yc1 = s->q[QY] - G->lc1 * k.c1;
    const double yc2 = s->q[QY] - G->l1 * k.c1 - G->lc2 * k.c12;
    y->E_pot = p->g * (G->m1 * yc1 + G->m2 * yc2);
    y->E_elec = s->E_elec;

    /* IMUs at the physical links' COMs: specific force a - g in the link frame
     * (x along the link from its proximal joint, y = z x x) */
    double a[2][2];  /* rooted links */
    for (int r = 0; r < 2; r++) {
        a[0][r] = k.a1q[r];
        a[1][r] = k.a2q[r];
        for (int j = 0; j < NQ; j++) {
            a[0][r] += k.J1[r][j] * e.acc[j];
            a[1][r] += k.J2[r][j] * e.acc[j];
        }
    }
    const double *a1 = s->root == GRIP_A ? a[0] : a[1];
    const double *a2 = s->root == GRIP_A ? a[1] : a[0];
    const double f1x = a1[0], f1y = a1[1] + p->g, f2x = a2[0], f2y = a2[1] + p->g;
    const double s1 = sin(th[0]), c1 = cos(th[0]), s12 = sin(th[0] + th[1]), c12 = cos(th[0] + th[1]);
    y->imu1_fx = f1x * s1 - f1y * c1;
    y->imu1_fy = f1x * c1 + f1y * s1;
    y->imu2_fx = f2x * s12 - f2y * c12;
    y->imu2_fy = f2x * c12 + f2y * s12;
    y->imu1_wz = w[0];
    y->imu2_wz = w[0] + w[1];

    y->holding_a = s->hold[GRIP_A];
    y->holding_b = s->hold[GRIP_B];
    y->caught = s->hold[GRIP_A] && s->hold[GRIP_B];
    y->detached = s->detached;
    y->collided = s->collided;
    y->stuck1 = s->stuck[0];
    y->stuck2 = s->stuck[1] || p->elbow_locked;
}

/* ------------------------------------------------------------------------------------------ */
/* Hand-over: re-root the chain at the other gripper, keeping the physical state               */

static void set_root(Plant *m, int root) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (root == s->root) return;
    Points pt;
    points(p, s, s->q, &pt);
    double th[2], w[2];
    to_physical(s, s->q + QT1, th, true);
    to_physical(s, s->v + QT1, w, false);
    /* translational velocity of the new root = that of the old end point */
    const PlantGeo *G = &s->geo;
    const double t1 = s->q[QT1], t12 = s->q[QT1] + s->q[QT2];
    const double w1 = s->v[QT1], w12 = s->v[QT1] + s->v[QT2];
    const double vx = s->v[QX] + G->l1 * cos(t1) * w1 + G->l2 * cos(t12) * w12;
    const double vy = s->v[QY] + G->l1 * sin(t1) * w1 + G->l2 * sin(t12) * w12;
    s->root = root;
    geo_for_root(&m->v.p, root, &s->geo);
    s->q[QX] = pt.x[root];
    s->q[QY] = pt.y[root];
    s->v[QX] = vx;
    s->v[QY] = vy;
    if (root == GRIP_A) {
        s->q[QT1] = th[0]; s->q[QT2] = th[1];
        s->v[QT1] = w[0]; s->v[QT2] = w[1];
        s->th_offset = 0.0;
    } else {
        const double t = th[0] + th[1] + PI;
        s->q[QT1] = t - 2.0 * PI * floor((t + PI) / (2.0 * PI));  /* wrapped to [-pi, pi) */
        s->q[QT2] = -th[1];
        s->v[QT1] = w[0] + w[1];
        s->v[QT2] = -w[1];
        s->th_offset = th[0] - (s->q[QT1] + s->q[QT2] - PI);
    }
    s->stuck[0] = false;
}

/* ------------------------------------------------------------------------------------------ */
/* Initialisation                                                                               */

static double i2t_max(const PlantParams *p) {
    return (p->I_peak * p->I_peak - p->I_cont * p->I_cont) * p->t_peak;
}

static double current_limit(const PlantParams *p, double i2t) {
    return i2t < i2t_max(p) ? p->I_peak : p->I_cont;
}

static bool in_jaw(const Plant *m, int g) {
    Points pt;
    double along, dist;
    points(&m->v.p, &m->s, m->s.q, &pt);
    to_line(&m->v.p, pt.jx[g], pt.jy[g], &along, &dist);
    return fabs(dist) <= capture_radius(&m->v.p);
}

static void stick_capture(Plant *m, const double v_before[NQ]);

void plant_initialize(Plant *m, double start_time) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    memset(s, 0, sizeof *s);
    s->root = GRIP_A;
    geo_for_root(p, GRIP_A, &s->geo);
    s->q[QT1] = p->theta1_0;
    s->q[QT2] = p->theta2_0;
    s->v[QT1] = p->omega1_0;
    s->v[QT2] = p->elbow_locked ? 0.0 : p->omega2_0;
    s->time = start_time;
    s->i_limit = current_limit(p, 0.0);
    const double pc = contact_pos(p);
    /* gripper A holds at the pivot by definition; a gripper closed at the start around the line
     * holds it too (starting caught, or hanging from B alone) */
    s->hold[GRIP_A] = m->v.u.gripperA_cmd;
    s->grip[GRIP_A] = m->v.u.gripperA_cmd ? pc : 0.0;
    s->grip[GRIP_B] = m->v.u.gripper_cmd ? 1.0 : 0.0;
    if (m->v.u.gripper_cmd && in_jaw(m, GRIP_B)) {
        s->hold[GRIP_B] = true;
        s->grip[GRIP_B] = pc;
    }
    if (s->hold[GRIP_A] && s->hold[GRIP_B]) {
        s->mode = MODE_CAUGHT;
        memset(s->v, 0, sizeof s->v);
    } else if (s->hold[GRIP_A]) {
        s->mode = MODE_HANG;
    } else if (s->hold[GRIP_B]) {
        set_root(m, GRIP_B);
        s->mode = MODE_HANG;
        s->v[QX] = s->v[QY] = 0.0;
    } else {
        s->mode = MODE_FLIGHT;
        s->detached = true;
    }
    const double zero[NQ] = {0};
    stick_capture(m, zero);  /* a joint at rest under less than its stiction starts stuck */
    check_collisions(m);
    plant_update_outputs(m);
}

/* ------------------------------------------------------------------------------------------ */
/* Time stepping                                                                                */

#define NY 10  /* q[4], v[4], E_elec, i2t */

static bool derivative(const Plant *m, const double y[NY], double dy[NY], PlantEval *e) {
    const PlantParams *p = &m->v.p;
    evaluate(m, m->s.mode, m->s.stuck, y, y + 4, m->s.i_limit, e);
    if (!e->ok) return false;
    for (int i = 0; i < 4; i++) {
        dy[i] = coord_locked(m, m->s.mode, m->s.stuck, i) ? 0.0 : y[4 + i];
        dy[4 + i] = e->acc[i];
    }
    dy[8] = e->power;
    dy[9] = e->current * e->current - p->I_cont * p->I_cont;
    return true;
}

/* Impulsive locking of coordinate j: the velocity change that zeroes v_j with an impulse on
 * coordinate j alone, i.e. the momenta of the other free coordinates are conserved. */
static bool lock_velocity(const Plant *m, int j, double v[NQ]) {
    Kin k;
    double M[NQ][NQ];
    kinematics(&m->s.geo, m->s.q, v, &k);
    mass_matrix(&m->s.geo, &k, M);
    int fi[NQ], nf = 0, jj = -1;
    for (int i = 0; i < NQ; i++)
        if (!coord_locked(m, m->s.mode, m->s.stuck, i) || i == j) {
            if (i == j) jj = nf;
            fi[nf++] = i;
        }
    double Mf[NQ][NQ], b[NQ] = {0}, w[NQ] = {0};
    for (int a = 0; a < nf; a++)
        for (int c = 0; c < nf; c++) Mf[a][c] = M[fi[a]][fi[c]];
    b[jj] = 1.0;
    if (!chol_solve(nf, (const double (*)[NQ])Mf, b, w)) return false;
    const double scale = -v[j] / w[jj];
    for (int a = 0; a < nf; a++) v[fi[a]] += scale * w[a];
    v[j] = 0.0;
    return true;
}

static double stiction(const PlantParams *p, int j) { return j == 0 ? p->Fs1 : p->Fs2; }

/* A slipping joint that stops (its speed inside the ramp, or reversed over the last sub-step)
 * sticks if the holding torque it would need stays within its static friction. */
static void stick_capture(Plant *m, const double v_before[NQ]) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (s->mode != MODE_HANG && s->mode != MODE_FLIGHT) return;
    for (int j = 0; j < 2; j++) {
        const int qi = QT1 + j;
        const double Fs = stiction(p, j);
        if (s->stuck[j] || Fs <= 0.0 || (j == 1 && p->elbow_locked)) continue;
        if (j == 0 && s->mode != MODE_HANG) continue;
        const double w = s->v[qi];
        if (!(fabs(w) < p->omega_th || w * v_before[qi] < 0.0)) continue;
        double v_new[NQ];
        memcpy(v_new, s->v, sizeof v_new);
        if (!lock_velocity(m, qi, v_new)) continue;
        bool stuck_try[2] = {s->stuck[0], s->stuck[1]};
        stuck_try[j] = true;
        PlantEval e;
        evaluate(m, s->mode, stuck_try, s->q, v_new, s->i_limit, &e);
        if (e.ok && fabs(e.hold[j]) <= Fs) {
            memcpy(s->v, v_new, sizeof v_new);
            s->stuck[j] = true;
            log_event(m, j == 0 ? "line joint sticks (holding torque %.4g N m <= Fs1 %.4g)"
                                : "elbow sticks (holding torque %.4g N m <= Fs2 %.4g)",
                      fabs(e.hold[j]), Fs);
        }
    }
}

/* A gripper lets go: what the robot hangs from next. */
static void let_go(Plant *m, int g, const char *why) {
    PlantState *s = &m->s;
    s->hold[g] = false;
    s->leaving[g] = true;
    log_text(m, why, grip_name(g));
    if (s->mode == MODE_CAUGHT) {
        const int other = 1 - g;
        if (other != s->root) set_root(m, other);  /* hand-over */
        memset(s->v, 0, sizeof s->v);
        s->mode = MODE_HANG;
        s->stuck[0] = s->stuck[1] = false;
        log_text(m, " now holds the robot alone", grip_name(other));
    } else {
        s->mode = MODE_FLIGHT;
        s->stuck[0] = false;
        s->detached = true;
        log_text(m, "the robot is in free flight", NULL);
    }
}

/* Pre-step events at the present state: breakaway, overload, opening of a holding gripper. */
static void events_before(Plant *m) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    PlantEval e;
    if (s->mode == MODE_HANG || s->mode == MODE_FLIGHT) {
        for (int iter = 0; iter < 2; iter++) {
            evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
            int worst = -1;
            double worst_ratio = 1.0;
            for (int j = 0; j < 2; j++) {
                if (!s->stuck[j]) continue;
                const double r = fabs(e.hold[j]) / stiction(p, j);
                if (r > worst_ratio) { worst_ratio = r; worst = j; }
            }
            if (worst < 0) break;
            s->stuck[worst] = false;
            log_event(m, worst == 0 ? "line joint breaks away (holding torque %.4g N m > Fs1 %.4g)"
                                    : "elbow breaks away (holding torque %.4g N m > Fs2 %.4g)",
                      fabs(e.hold[worst]), stiction(p, worst));
        }
    }
    if (s->mode != MODE_HANG && s->mode != MODE_CAUGHT) return;
    evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
    const int r = s->root;
    const double f_orth[2] = {r == GRIP_A ? orthogonal(p, e.lamR) : orthogonal(p, e.lamE),
                              r == GRIP_A ? orthogonal(p, e.lamE) : orthogonal(p, e.lamR)};
    bool go[2] = {false, false};
    for (int g = 0; g < 2; g++) {
        if (!s->hold[g]) continue;
        if (fabs(f_orth[g]) > p->F_hold_max) {
            go[g] = true;
            log_event(m, "overload: orthogonal force %.4g N > F_hold_max %.4g N", f_orth[g],
                      p->F_hold_max);
        } else if (!grip_cmd(m, g) && s->grip[g] < contact_pos(p)) {
            go[g] = true;
        }
    }
    if (go[0] && go[1]) {  /* both at once: released together */
        s->hold[GRIP_A] = s->hold[GRIP_B] = false;
        s->leaving[GRIP_A] = s->leaving[GRIP_B] = true;
        s->mode = MODE_FLIGHT;
        s->stuck[0] = false;
        s->detached = true;
        log_text(m, "both grippers let go: the robot is in free flight", NULL);
    } else {
        for (int g = 0; g < 2; g++)
            if (go[g]) let_go(m, g, " lets go of the line");
    }
}

/* Post-step events: gripper servos and catch, stick capture, collisions. */
static void events_after(Plant *m, double h, const double v_before[NQ]) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    const double pc = contact_pos(p), step = h / p->t_close;
    for (int g = 0; g < 2; g++) {
        /* servo: constant speed, a full stroke in t_close; the conductor stops a holding jaw */
        const double g0 = s->grip[g], target = grip_cmd(m, g) ? 1.0 : 0.0;
        s->grip[g] = target > g0 ? fmin(target, g0 + step) : fmax(target, g0 - step);
        if (s->hold[g] && s->grip[g] > pc) s->grip[g] = pc;
        if (s->mode != MODE_HANG || s->hold[g] || !(g0 < pc && s->grip[g] >= pc)) continue;
        Points pt;
        double along, dist;
        points(p, s, s->q, &pt);
        to_line(p, pt.jx[g], pt.jy[g], &along, &dist);
        if (fabs(dist) <= capture_radius(p)) {
            s->hold[g] = true;
            s->mode = MODE_CAUGHT;
            s->grip[g] = pc;
            memset(s->v, 0, sizeof s->v);
            s->stuck[0] = s->stuck[1] = false;
            log_event(m, "catch: the jaw closes on the line (jaw centre %.4g m from the axis, "
                      "at %.4g m along)", dist, along);
        } else {
            log_event(m, "miss: the jaw closes beside the line (jaw centre %.4g m from the "
                      "axis, at %.4g m along)", dist, along);
        }
    }
    stick_capture(m, v_before);
    check_collisions(m);
}

static bool substep(Plant *m, double h) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    events_before(m);
    s->i_limit = current_limit(p, s->i2t);
    double v_before[NQ];
    memcpy(v_before, s->v, sizeof v_before);
    if (s->mode == MODE_CAUGHT || s->mode == MODE_FROZEN) {
        /* fixed robot: only the motor's electrical integrals advance (stalled, w2 = 0) */
        PlantEval e;
        evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
        s->E_elec += e.power * h;
        s->i2t += (e.current * e.current - p->I_cont * p->I_cont) * h;
    } else {
        double y0[NY], yt[NY], k1[NY], k2[NY], k3[NY], k4[NY];
        PlantEval e;
        memcpy(y0, s->q, sizeof s->q);
        memcpy(y0 + 4, s->v, sizeof s->v);
        y0[8] = s->E_elec;
        y0[9] = s->i2t;
        if (!derivative(m, y0, k1, &e)) return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + 0.5 * h * k1[i];
        if (!derivative(m, yt, k2, &e)) return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + 0.5 * h * k2[i];
        if (!derivative(m, yt, k3, &e)) return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + h * k3[i];
        if (!derivative(m, yt, k4, &e)) return false;
        for (int i = 0; i < NY; i++) {
            yt[i] = y0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            if (!isfinite(yt[i])) return false;
        }
        memcpy(s->q, yt, sizeof s->q);
        memcpy(s->v, yt + 4, sizeof s->v);
        s->E_elec = yt[8];
        s->i2t = yt[9];
    }
    s->i2t = fmin(fmax(s->i2t, 0.0), i2t_max(p));
    s->time += h;
    events_after(m, h, v_before);
    return true;
}

bool plant_advance(Plant *m, double h, char *msg, size_t n) {
    const PlantParams *p = &m->v.p;
    const double t_end = m->s.time + h;
    double nsub = ceil(h / p->h_internal - 1e-9);
    if (nsub < 1.0) nsub = 1.0;
    const long N = (long)nsub;
    const double dt = h / (double)N;
    for (long i = 0; i < N; i++) {
        PlantState saved = m->s;
        if (!substep(m, dt)) {
            m->s = saved;
            m->s.mode = MODE_FROZEN;
            memset(m->s.v, 0, sizeof m->s.v);
            snprintf(msg, n, "numerical failure at t = %.9g s (singular mass matrix or non-finite "
                     "state); the plant is frozen, reset to continue", saved.time);
            plant_update_outputs(m);
            return false;
        }
    }
    m->s.time = t_end;
    plant_update_outputs(m);
    return true;
}
