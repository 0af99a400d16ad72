/* The plant: modes, events (stiction, catch, hand-over, detachment, collisions), stepping and
 * outputs. The dynamics are in dynamics.c, the geometry in geometry.c; docs/plant_fmu.md. */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "dynamics.h"
#include "geometry.h"

static bool grip_cmd(const Plant *m, int g) {
    return g == PLANT_GRIP_A ? m->v.u.gripperA_cmd : m->v.u.gripper_cmd;
}
static const char *grip_name(int g) { return g == PLANT_GRIP_A ? "gripper A" : "gripper B"; }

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

/* The line's force on the root gripper along and across the line. */
static void line_force(const Plant *m, const double lam[2], double *along, double *across) {
    *along = lam[0] * m->call.line_cos + lam[1] * m->call.line_sin;
    *across = geom_orthogonal(m, lam);
}

/* How far any point of the robot can have moved from the state of m->clear to s's (the same
 * root): the root's own move plus each link's turn times its length (a chord is never longer
 * than its arc). */
static double moved_since_clear(const Plant *m) {
    const double *q = m->s.q, *c = m->clear.q;
    const double d1 = q[DYN_QT1] - c[DYN_QT1];
    const double d12 = (q[DYN_QT1] + q[DYN_QT2]) - (c[DYN_QT1] + c[DYN_QT2]);
    return fabs(q[DYN_QX] - c[DYN_QX]) + fabs(q[DYN_QY] - c[DYN_QY]) + m->s.geo.l1 * fabs(d1) +
           m->s.geo.l2 * fabs(d12);
}

/* Is s still clear by m->clear (the same holds, gripper positions and `leaving`, bit for bit,
 * and moved less than the room)? */
static bool still_clear(const Plant *m) {
    const PlantState *s = &m->s;
    const PlantClear *c = &m->clear;
    return c->valid && c->root == s->root && memcmp(c->grip, s->grip, sizeof c->grip) == 0 &&
           memcmp(c->hold, s->hold, sizeof c->hold) == 0 &&
           memcmp(c->leaving, s->leaving, sizeof c->leaving) == 0 && moved_since_clear(m) < c->room;
}

/* Keep a clear test's state and room in m->clear: the room less 1e-9 of the lengths the tests'
 * distances are made of (their rounding is ~1e-16 of them). */
static void keep_clear(Plant *m, double room) {
    const PlantState *s = &m->s;
    const PlantParams *p = &m->v.p;
    PlantClear *c = &m->clear;
    const double scale = 1.0 + fabs(s->q[DYN_QX]) + fabs(s->q[DYN_QY]) + p->l1 + p->l2 +
                         fabs(p->line_y) + fabs(p->obstacle_x) + p->obstacle_length +
                         p->obstacle_height + p->jaw_opening;
    memcpy(c->q, s->q, sizeof c->q);
    memcpy(c->grip, s->grip, sizeof c->grip);
    memcpy(c->hold, s->hold, sizeof c->hold);
    memcpy(c->leaving, s->leaving, sizeof c->leaving);
    c->root = s->root;
    c->room = room - 1e-9 * scale;
    c->valid = true;
}

/* The collision tests at the present state (a sampled test: after every sub-step). On the fast
 * path, skipped while the state is still clear by the last test that found it clear. */
static void check_collisions(Plant *m) {
    PlantState *s = &m->s;
    if (s->collided || s->mode == PLANT_MODE_FROZEN) return;
    const bool fast = !m->v.p.reference_solver;
    if (fast && still_clear(m)) return;
    double sc[4], room;
    dyn_trig(m, s->q, sc);
    const bool was_leaving[2] = {s->leaving[0], s->leaving[1]};
    const char *what = geom_find_collision(m, sc, &room);
    if (what) {
        s->collided = true;
        log_text(m, what, "collision: ");
        return;
    }
    m->clear.valid = false;
    /* a jaw that stopped leaving in this test had its link tested as leaving: test again */
    if (fast && s->leaving[0] == was_leaving[0] && s->leaving[1] == was_leaving[1])
        keep_clear(m, room);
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
    if (!p->elbow_locked && fabs(p->theta2_0) > p->theta2_max) {
        snprintf(msg, n, "theta2_0 = %g is beyond the elbow's stop theta2_max = %g", p->theta2_0,
                 p->theta2_max);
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

static void plant_begin(Plant *m);

void plant_update_outputs(Plant *m) {
    plant_begin(m);
    const PlantParams *p = &m->v.p;
    const PlantState *s = &m->s;
    const PlantGeo *G = &s->geo;
    PlantOutputs *y = &m->v.y;
    PlantEval e;
    dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
    if (!e.ok) memset(e.acc, 0, sizeof e.acc);
    DynKin k;
    double M[DYN_NQ][DYN_NQ], sc[4];
    dyn_trig(m, s->q, sc);
    dyn_kinematics_sc(G, s->v, sc, &k);
    dyn_mass_matrix(G, &k, M);

    double th[2], w[2], al[2];
    dyn_to_physical(s, s->q + DYN_QT1, th, true);
    dyn_to_physical(s, s->v + DYN_QT1, w, false);
    dyn_to_physical(s, e.acc + DYN_QT1, al, false);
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
    const double *fA = s->root == PLANT_GRIP_A ? e.lamR : e.lamE;
    const double *fB = s->root == PLANT_GRIP_A ? e.lamE : e.lamR;
    const double ct = m->call.line_cos, st = m->call.line_sin;
    y->F_x = fA[0];
    y->F_y = fA[1];
    y->F_parallel = fA[0] * ct + fA[1] * st;
    y->F_orthogonal = geom_orthogonal(m, fA);
    y->FB_x = fB[0];
    y->FB_y = fB[1];
    y->FB_parallel = fB[0] * ct + fB[1] * st;
    y->FB_orthogonal = geom_orthogonal(m, fB);

    GeomPoints pt;
    geom_points_sc(m, s->q, sc, &pt);
    y->gripperA_x = pt.x[PLANT_GRIP_A];
    y->gripperA_y = pt.y[PLANT_GRIP_A];
    y->elbow_x = pt.ex;
    y->elbow_y = pt.ey;
    y->ee_x = pt.x[PLANT_GRIP_B];
    y->ee_y = pt.y[PLANT_GRIP_B];
    geom_to_line(m, pt.jx[PLANT_GRIP_B], pt.jy[PLANT_GRIP_B], &y->line_along, &y->line_dist);
    geom_to_line(m, pt.jx[PLANT_GRIP_A], pt.jy[PLANT_GRIP_A], &y->gripperA_line_along, &y->gripperA_line_dist);
    y->gripper_pos = s->grip[PLANT_GRIP_B];
    y->gripperA_pos = s->grip[PLANT_GRIP_A];
    {   /* the free jaw: the one the chain does not hang from */
        const int f = 1 - s->root;
        double along, dist;
        geom_to_line(m, pt.jx[f], pt.jy[f], &along, &dist);
        y->catch_room = s->closed ? s->close_room : m->call.capture_radius - fabs(dist);
    }

    double ek = 0.0;
    for (int i = 0; i < DYN_NQ; i++)
        for (int j = 0; j < DYN_NQ; j++) ek += 0.5 * s->v[i] * M[i][j] * s->v[j];
    y->E_kin = ek;
    const double yc1 = s->q[DYN_QY] - G->lc1 * k.c1;
    const double yc2 = s->q[DYN_QY] - G->l1 * k.c1 - G->lc2 * k.c12;
    y->E_pot = p->g * (G->m1 * yc1 + G->m2 * yc2);
    y->E_elec = s->E_elec;

    /* IMUs at the physical links' COMs: specific force a - g in the link frame
     * (x along the link from its proximal joint, y = z x x) */
    double a[2][2];  /* rooted links */
    for (int r = 0; r < 2; r++) {
        a[0][r] = k.a1q[r];
        a[1][r] = k.a2q[r];
        for (int j = 0; j < DYN_NQ; j++) {
            a[0][r] += k.J1[r][j] * e.acc[j];
            a[1][r] += k.J2[r][j] * e.acc[j];
        }
    }
    const double *a1 = s->root == PLANT_GRIP_A ? a[0] : a[1];
    const double *a2 = s->root == PLANT_GRIP_A ? a[1] : a[0];
    const double f1x = a1[0], f1y = a1[1] + p->g, f2x = a2[0], f2y = a2[1] + p->g;
    const double s1 = sin(th[0]), c1 = cos(th[0]), s12 = sin(th[0] + th[1]), c12 = cos(th[0] + th[1]);
    y->imu1_fx = f1x * s1 - f1y * c1;
    y->imu1_fy = f1x * c1 + f1y * s1;
    y->imu2_fx = f2x * s12 - f2y * c12;
    y->imu2_fy = f2x * c12 + f2y * s12;
    y->imu1_wz = w[0];
    y->imu2_wz = w[0] + w[1];

    y->holding_a = s->hold[PLANT_GRIP_A];
    y->holding_b = s->hold[PLANT_GRIP_B];
    y->caught = s->hold[PLANT_GRIP_A] && s->hold[PLANT_GRIP_B];
    y->detached = s->detached;
    y->collided = s->collided;
    y->stuck1 = s->stuck[0];
    y->stuck2 = (s->stuck[1] && !s->at_stop) || p->elbow_locked;
    y->elbow_stop = s->at_stop;
    y->sliding = dyn_slides(p, s->mode, s->stuck);
}

const char *plant_nonfinite_output(const Plant *m) {
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++) {
        const PlantVarInfo *vi = &PLANT_VARS[vr];
        if (vi->causality != PV_OUTPUT || vi->type != PV_FLOAT64) continue;
        if (!isfinite(*(const double *)((const char *)&m->v + vi->offset))) return vi->name;
    }
    return NULL;
}

/* ------------------------------------------------------------------------------------------ */
/* Hand-over: re-root the chain at the other gripper, keeping the physical state               */

static void set_root(Plant *m, int root) {
    PlantState *s = &m->s;
    if (root == s->root) return;
    GeomPoints pt;
    geom_points(m, s->q, &pt);
    double th[2], w[2];
    dyn_to_physical(s, s->q + DYN_QT1, th, true);
    dyn_to_physical(s, s->v + DYN_QT1, w, false);
    /* translational velocity of the new root = that of the old end point */
    const PlantGeo *G = &s->geo;
    const double t1 = s->q[DYN_QT1], t12 = s->q[DYN_QT1] + s->q[DYN_QT2];
    const double w1 = s->v[DYN_QT1], w12 = s->v[DYN_QT1] + s->v[DYN_QT2];
    const double vx = s->v[DYN_QX] + G->l1 * cos(t1) * w1 + G->l2 * cos(t12) * w12;
    const double vy = s->v[DYN_QY] + G->l1 * sin(t1) * w1 + G->l2 * sin(t12) * w12;
    s->root = root;
    dyn_geo_for_root(&m->v.p, root, &s->geo);
    s->q[DYN_QX] = pt.x[root];
    s->q[DYN_QY] = pt.y[root];
    s->v[DYN_QX] = vx;
    s->v[DYN_QY] = vy;
    if (root == PLANT_GRIP_A) {
        s->q[DYN_QT1] = th[0]; s->q[DYN_QT2] = th[1];
        s->v[DYN_QT1] = w[0]; s->v[DYN_QT2] = w[1];
        s->th_offset = 0.0;
    } else {
        const double t = th[0] + th[1] + PLANT_PI;
        s->q[DYN_QT1] = t - 2.0 * PLANT_PI * floor((t + PLANT_PI) / (2.0 * PLANT_PI));  /* wrapped to [-pi, pi) */
        s->q[DYN_QT2] = -th[1];
        s->v[DYN_QT1] = w[0] + w[1];
        s->v[DYN_QT2] = -w[1];
        s->th_offset = th[0] - (s->q[DYN_QT1] + s->q[DYN_QT2] - PLANT_PI);
    }
    s->stuck[0] = false;
}

/* ------------------------------------------------------------------------------------------ */
/* Initialisation                                                                               */

static double i2t_max(const PlantParams *p) {
    return (p->I_peak * p->I_peak - p->I_cont * p->I_cont) * p->t_peak;
}

static double current_limit(const PlantParams *p, double i2t, double i2t_max) {
    return i2t < i2t_max ? p->I_peak : p->I_cont;
}

/* Entry to every plant_ call that evaluates (the parameters and inputs may have changed since
 * the last): m->call, and the fast path's caches forgotten. */
static void plant_begin(Plant *m) {
    geom_begin(m);
    dyn_begin(m);
    m->call.i2t_max = i2t_max(&m->v.p);
    m->call.servo_step = 0.0;
    m->clear.valid = false;
}

static bool in_jaw(const Plant *m, int g) {
    GeomPoints pt;
    double along, dist;
    geom_points(m, m->s.q, &pt);
    geom_to_line(m, pt.jx[g], pt.jy[g], &along, &dist);
    return fabs(dist) <= geom_capture_radius(&m->v.p);
}

static void stick_capture(Plant *m, const double v_before[DYN_NQ]);

bool plant_check_start(const Plant *m, char *msg, size_t n) {
    const PlantParams *p = &m->v.p;
    const int b = PLANT_GRIP_B;
    if (!(p->start_held && m->s.hold[b] && m->s.root == PLANT_GRIP_A) || in_jaw(m, b)) return true;
    Plant open = *m;                 /* the clamp's pose with B open: the state at the release */
    open.s.hold[b] = open.s.leaving[b] = false;
    open.s.grip[b] = 0.0;
    double sc[4];
    dyn_trig(&open, open.s.q, sc);
    const char *what = geom_find_collision(&open, sc, NULL);
    if (!what) return true;
    GeomPoints pt;
    double along, dist;
    geom_points(&open, open.s.q, &pt);
    geom_to_line(&open, pt.jx[b], pt.jy[b], &along, &dist);
    snprintf(msg, n, PLANT_START_REFUSED ": theta1_0 = %.6g rad, theta2_0 = %.6g rad puts gripper "
             "B's jaw %.4g m %s the line (it holds the line within %.4g m): %s as the clamp lets "
             "go (start_held)", p->theta1_0, p->theta2_0, fabs(dist), dist < 0.0 ? "above" : "below",
             geom_capture_radius(p), what);
    return false;
}

void plant_initialize(Plant *m, double start_time) {
    plant_begin(m);
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    memset(s, 0, sizeof *s);
    s->root = PLANT_GRIP_A;
    dyn_geo_for_root(p, PLANT_GRIP_A, &s->geo);
    s->q[DYN_QT1] = p->theta1_0;
    s->q[DYN_QT2] = p->theta2_0;
    s->v[DYN_QT1] = p->omega1_0;
    s->v[DYN_QT2] = p->elbow_locked ? 0.0 : p->omega2_0;
    s->time = start_time;
    s->i_limit = current_limit(p, 0.0, m->call.i2t_max);
    const double pc = m->call.contact_pos;
    /* gripper A holds at the pivot by definition; a gripper closed at the start around the line
     * holds it too (starting caught, or hanging from B alone) */
    s->hold[PLANT_GRIP_A] = m->v.u.gripperA_cmd;
    s->grip[PLANT_GRIP_A] = m->v.u.gripperA_cmd ? pc : 0.0;
    s->grip[PLANT_GRIP_B] = m->v.u.gripper_cmd ? 1.0 : 0.0;
    /* start_held: the clamp that holds the robot at its start pose until the release (Ch. 9) */
    if (m->v.u.gripper_cmd && (p->start_held || in_jaw(m, PLANT_GRIP_B))) {
        s->hold[PLANT_GRIP_B] = true;
        s->grip[PLANT_GRIP_B] = pc;
    }
    if (s->hold[PLANT_GRIP_A] && s->hold[PLANT_GRIP_B]) {
        s->mode = PLANT_MODE_CAUGHT;
        memset(s->v, 0, sizeof s->v);
    } else if (s->hold[PLANT_GRIP_A]) {
        s->mode = PLANT_MODE_HANG;
        s->stuck[DYN_LOCK_LINE] = p->mu_line > 0.0;
    } else if (s->hold[PLANT_GRIP_B]) {
        set_root(m, PLANT_GRIP_B);
        s->mode = PLANT_MODE_HANG;
        s->stuck[DYN_LOCK_LINE] = p->mu_line > 0.0;
        s->v[DYN_QX] = s->v[DYN_QY] = 0.0;
    } else {
        s->mode = PLANT_MODE_FLIGHT;
        s->detached = true;
    }
    const double zero[DYN_NQ] = {0};
    stick_capture(m, zero);  /* a joint at rest under less than its stiction starts stuck */
    if (s->stuck[DYN_LOCK_LINE]) {  /* and the gripper slides from the start if it must */
        PlantEval e;
        double fa, fo;
        dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
        line_force(m, e.lamR, &fa, &fo);
        if (fabs(fa) > p->mu_line * fabs(fo)) s->stuck[DYN_LOCK_LINE] = false;
    }
    check_collisions(m);
    plant_update_outputs(m);
}

/* ------------------------------------------------------------------------------------------ */
/* Time stepping                                                                                */

#define NY 10  /* q[4], v[4], E_elec, i2t */

/* The state derivative from an evaluation of the dynamics at y (false: singular); locked[i]:
 * dyn_coord_locked of the sub-step's mode and locks. */
static bool derivative_of(const Plant *m, const bool locked[DYN_NQ], const double y[NY],
                          const PlantEval *e, double dy[NY]) {
    if (!e->ok) return false;
    for (int i = 0; i < 4; i++) {
        dy[i] = locked[i] ? 0.0 : y[4 + i];
        dy[4 + i] = e->acc[i];
    }
    dy[8] = e->power;
    dy[9] = e->current * e->current - m->call.ic2;
    return true;
}

static bool derivative(Plant *m, const bool locked[DYN_NQ], const double y[NY], double dy[NY],
                       PlantEval *e) {
    dyn_evaluate_motion(m, m->s.mode, m->s.stuck, y, y + 4, m->s.i_limit, e);
    return derivative_of(m, locked, y, e, dy);
}

static double stiction(const PlantParams *p, int j) { return j == 0 ? p->Fs1 : p->Fs2; }

/* A slipping joint that stops (its speed inside the ramp, or reversed over the last sub-step)
 * sticks if the holding torque it would need stays within its static friction. */
static void stick_capture(Plant *m, const double v_before[DYN_NQ]) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (!(p->Fs1 > 0.0 || p->Fs2 > 0.0)) return;  /* no stiction */
    if (s->mode != PLANT_MODE_HANG && s->mode != PLANT_MODE_FLIGHT) return;
    for (int j = 0; j < 2; j++) {
        const int qi = DYN_QT1 + j;
        const double Fs = stiction(p, j);
        if (s->stuck[j] || Fs <= 0.0 || (j == 1 && p->elbow_locked)) continue;
        if (j == 0 && s->mode != PLANT_MODE_HANG) continue;
        const double w = s->v[qi];
        if (!(fabs(w) < p->omega_th || w * v_before[qi] < 0.0)) continue;
        double v_new[DYN_NQ];
        bool zero[DYN_NQ] = {false, false, false, false};
        zero[qi] = true;
        memcpy(v_new, s->v, sizeof v_new);
        if (!dyn_lock_velocity(m, zero, v_new)) continue;
        bool stuck_try[DYN_NLOCK] = {s->stuck[0], s->stuck[1], s->stuck[2]};
        stuck_try[j] = true;
        PlantEval e;
        dyn_evaluate(m, s->mode, stuck_try, s->q, v_new, s->i_limit, &e);
        if (e.ok && fabs(e.hold[j]) <= Fs) {
            memcpy(s->v, v_new, sizeof v_new);
            s->stuck[j] = true;
            log_event(m, j == 0 ? "line joint sticks (holding torque %.4g N m <= Fs1 %.4g)"
                                : "elbow sticks (holding torque %.4g N m <= Fs2 %.4g)",
                      fabs(e.hold[j]), Fs);
        }
    }
}

static double along_speed(const PlantParams *p, const double v[DYN_NQ]) {
    return v[DYN_QX] * cos(p->line_slope) + v[DYN_QY] * sin(p->line_slope);
}

/* A sliding root gripper whose slide reverses over the last sub-step stops on the line (x, y
 * zeroed by an impulse on them alone) if friction can then hold it: |F_par| <= mu |F_orth|.
 * Not on the sub-step that began from rest (just broke away: it would stick again at once). */
static void line_capture(Plant *m, const double v_before[DYN_NQ]) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (!dyn_slides(p, s->mode, s->stuck)) return;
    const double vt = along_speed(p, s->v), vt0 = along_speed(p, v_before);
    if (vt0 == 0.0 || vt * vt0 > 0.0) return;
    double v_new[DYN_NQ];
    const bool zero[DYN_NQ] = {true, true, false, false};
    memcpy(v_new, s->v, sizeof v_new);
    if (!dyn_lock_velocity(m, zero, v_new)) return;
    bool held[DYN_NLOCK] = {s->stuck[0], s->stuck[1], true};
    PlantEval e;
    double fa, fo;
    dyn_evaluate(m, s->mode, held, s->q, v_new, s->i_limit, &e);
    line_force(m, e.lamR, &fa, &fo);
    if (e.ok && fabs(fa) <= p->mu_line * fabs(fo)) {
        memcpy(s->v, v_new, sizeof v_new);
        s->stuck[DYN_LOCK_LINE] = true;
        log_event(m, "the gripper stops on the line (|F_parallel| %.4g N <= mu_line |F_orthogonal| %.4g N)",
                  fabs(fa), p->mu_line * fabs(fo));
    }
}

/* The elbow's mechanical stop: reaching |theta2| = theta2_max moving outwards, link 2 stops
 * there (an inelastic stop: theta2's velocity zeroed by an impulse on theta2 alone) and stays
 * until the torque on it pulls it away (events_before). A collision: the links meet. */
static void elbow_stop(Plant *m) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    if (p->elbow_locked || s->at_stop) return;
    if (s->mode != PLANT_MODE_HANG && s->mode != PLANT_MODE_FLIGHT) return;
    const double sg = s->geo.sgn, th2 = sg * s->q[DYN_QT2], w2 = sg * s->v[DYN_QT2];
    if (fabs(th2) < p->theta2_max || th2 * w2 < 0.0) return;
    const double side = th2 > 0.0 ? 1.0 : -1.0;
    s->q[DYN_QT2] = sg * side * p->theta2_max;
    const bool zero[DYN_NQ] = {false, false, false, true};
    double v_new[DYN_NQ];
    memcpy(v_new, s->v, sizeof v_new);
    if (!dyn_lock_velocity(m, zero, v_new)) v_new[DYN_QT2] = 0.0;  /* degenerate inertia */
    memcpy(s->v, v_new, sizeof v_new);
    s->stuck[DYN_LOCK_T2] = true;
    s->at_stop = true;
    log_event(m, "collision: the elbow hits its stop (theta2 %.4g rad, at %.4g rad/s)", th2, w2);
    s->collided = true;
}

/* A gripper lets go: what the robot hangs from next. */
static void let_go(Plant *m, int g, const char *why) {
    PlantState *s = &m->s;
    s->hold[g] = false;
    s->leaving[g] = true;
    log_text(m, why, grip_name(g));
    if (s->mode == PLANT_MODE_CAUGHT) {
        const int other = 1 - g;
        if (other != s->root) set_root(m, other);  /* hand-over */
        memset(s->v, 0, sizeof s->v);
        s->mode = PLANT_MODE_HANG;
        s->stuck[0] = s->stuck[1] = s->at_stop = false;
        s->stuck[DYN_LOCK_LINE] = m->v.p.mu_line > 0.0;
        log_text(m, " now holds the robot alone", grip_name(other));
    } else {
        s->mode = PLANT_MODE_FLIGHT;
        s->stuck[0] = s->stuck[DYN_LOCK_LINE] = false;
        s->detached = true;
        log_text(m, "the robot is in free flight", NULL);
    }
}

/* Can a lock break away (a stuck joint not at its stop, or the gripper held on the line)? */
static bool may_break_away(const PlantParams *p, const PlantState *s) {
    return s->stuck[DYN_LOCK_T1] || (s->stuck[DYN_LOCK_T2] && !s->at_stop) ||
           (s->mode == PLANT_MODE_HANG && p->mu_line > 0.0 && s->stuck[DYN_LOCK_LINE]);
}

/* Pre-step events at the present state: breakaway, overload, opening of a holding gripper.
 * Returns true when *e is the dynamics of the state it leaves (its mode, locks and i_limit):
 * the fast path's first RK4 stage then need not evaluate them again. */
static bool events_before(Plant *m, PlantEval *out) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    PlantEval e;
    if (s->mode == PLANT_MODE_HANG || s->mode == PLANT_MODE_FLIGHT) {
        if (s->at_stop) {  /* the stop only pushes: it lets go when the elbow is pulled away */
            dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
            const double side = s->geo.sgn * s->q[DYN_QT2] > 0.0 ? 1.0 : -1.0;
            if (side * s->geo.sgn * e.hold[1] > 0.0) {
                s->at_stop = s->stuck[DYN_LOCK_T2] = false;
                log_event(m, "the elbow leaves its stop (torque %.4g N m away from it, theta2 %.4g rad)",
                          fabs(e.hold[1]), s->geo.sgn * s->q[DYN_QT2]);
            }
        }
        for (int iter = 0; iter < 3; iter++) {
            /* nothing to break away: the evaluation would decide nothing (the reference makes it) */
            if (!p->reference_solver && !may_break_away(p, s)) break;
            dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
            int worst = -1;
            double worst_ratio = 1.0;
            for (int j = 0; j < 2; j++) {
                if (!s->stuck[j] || (j == DYN_LOCK_T2 && s->at_stop)) continue;
                const double r = fabs(e.hold[j]) / stiction(p, j);
                if (r > worst_ratio) { worst_ratio = r; worst = j; }
            }
            double fa = 0.0, fo = 0.0;
            if (s->mode == PLANT_MODE_HANG && p->mu_line > 0.0 && s->stuck[DYN_LOCK_LINE]) {
                line_force(m, e.lamR, &fa, &fo);
                const double r = fabs(fa) > p->mu_line * fabs(fo)
                                     ? (fo != 0.0 ? fabs(fa) / (p->mu_line * fabs(fo)) : HUGE_VAL)
                                     : 0.0;
                if (r > worst_ratio) { worst_ratio = r; worst = DYN_LOCK_LINE; }
            }
            if (worst < 0) break;
            s->stuck[worst] = false;
            if (worst == DYN_LOCK_LINE)
                log_event(m, "the gripper slides along the line (|F_parallel| %.4g N > mu_line |F_orthogonal| %.4g N)",
                          fabs(fa), p->mu_line * fabs(fo));
            else
                log_event(m, worst == 0 ? "line joint breaks away (holding torque %.4g N m > Fs1 %.4g)"
                                        : "elbow breaks away (holding torque %.4g N m > Fs2 %.4g)",
                          fabs(e.hold[worst]), stiction(p, worst));
        }
    }
    if (s->mode != PLANT_MODE_HANG && s->mode != PLANT_MODE_CAUGHT) return false;
    dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, out);
    const int r = s->root;
    const double f_orth[2] = {geom_orthogonal(m, r == PLANT_GRIP_A ? out->lamR : out->lamE),
                              geom_orthogonal(m, r == PLANT_GRIP_A ? out->lamE : out->lamR)};
    bool go[2] = {false, false};
    for (int g = 0; g < 2; g++) {
        if (!s->hold[g]) continue;
        if (fabs(f_orth[g]) > p->F_hold_max) {
            go[g] = true;
            log_event(m, "overload: orthogonal force %.4g N > F_hold_max %.4g N", f_orth[g],
                      p->F_hold_max);
        } else if (!grip_cmd(m, g) && s->grip[g] < m->call.contact_pos) {
            go[g] = true;
        }
    }
    if (go[0] && go[1]) {  /* both at once: released together */
        s->hold[PLANT_GRIP_A] = s->hold[PLANT_GRIP_B] = false;
        s->leaving[PLANT_GRIP_A] = s->leaving[PLANT_GRIP_B] = true;
        s->mode = PLANT_MODE_FLIGHT;
        s->stuck[0] = s->stuck[DYN_LOCK_LINE] = false;
        s->detached = true;
        log_text(m, "both grippers let go: the robot is in free flight", NULL);
        return false;
    }
    bool unchanged = true;
    for (int g = 0; g < 2; g++)
        if (go[g]) {
            let_go(m, g, " lets go of the line");
            unchanged = false;
        }
    return unchanged;
}

/* Post-step events: gripper servos and catch, stick capture, collisions. */
static void events_after(Plant *m, const double v_before[DYN_NQ]) {
    PlantState *s = &m->s;
    const double pc = m->call.contact_pos, step = m->call.servo_step;
    for (int g = 0; g < 2; g++) {
        /* servo: constant speed, a full stroke in t_close; the conductor stops a holding jaw */
        const double g0 = s->grip[g], target = grip_cmd(m, g) ? 1.0 : 0.0;
        s->grip[g] = target > g0 ? plant_min(target, g0 + step) : plant_max(target, g0 - step);
        if (s->hold[g] && s->grip[g] > pc) s->grip[g] = pc;
        if (s->mode != PLANT_MODE_HANG || s->hold[g] || !(g0 < pc && s->grip[g] >= pc)) continue;
        GeomPoints pt;
        double along, dist;
        geom_points(m, s->q, &pt);
        geom_to_line(m, pt.jx[g], pt.jy[g], &along, &dist);
        s->closed = true;
        s->close_room = m->call.capture_radius - fabs(dist);
        if (fabs(dist) <= m->call.capture_radius) {
            s->hold[g] = true;
            s->mode = PLANT_MODE_CAUGHT;
            s->grip[g] = pc;
            memset(s->v, 0, sizeof s->v);
            s->stuck[0] = s->stuck[1] = s->stuck[DYN_LOCK_LINE] = s->at_stop = false;
            log_event(m, "catch: the jaw closes on the line (jaw centre %.4g m from the axis, "
                      "at %.4g m along)", dist, along);
        } else {
            log_event(m, "miss: the jaw closes beside the line (jaw centre %.4g m from the "
                      "axis, at %.4g m along)", dist, along);
        }
    }
    stick_capture(m, v_before);
    line_capture(m, v_before);
    elbow_stop(m);
    check_collisions(m);
}

static bool substep(Plant *m, double h) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    PlantEval e0;
    const double i_limit_before = s->i_limit;
    dyn_trig_rebase(m, s->q);
    const bool have_e0 = events_before(m, &e0);
    s->i_limit = current_limit(p, s->i2t, m->call.i2t_max);
    /* fast path: the events' evaluation is the first stage's when the current limit holds */
    const bool reuse = have_e0 && !p->reference_solver && s->i_limit == i_limit_before;
    double v_before[DYN_NQ];
    memcpy(v_before, s->v, sizeof v_before);
    if (s->mode == PLANT_MODE_CAUGHT || s->mode == PLANT_MODE_FROZEN) {
        /* fixed robot: only the motor's electrical integrals advance (stalled, w2 = 0) */
        PlantEval e;
        if (reuse) e = e0;
        else dyn_evaluate(m, s->mode, s->stuck, s->q, s->v, s->i_limit, &e);
        s->E_elec += e.power * h;
        s->i2t += (e.current * e.current - m->call.ic2) * h;
    } else if (!p->reference_solver && s->mode == PLANT_MODE_HANG && !dyn_slides(p, s->mode, s->stuck)) {
        /* the hanging pendulum's own RK4 (dynamics.c), x and y locked; a failed sub-step's
         * state is restored by plant_advance */
        if (!dyn_hang_substep(m, reuse ? &e0 : NULL, h, s->q, s->v, &s->E_elec, &s->i2t))
            return false;
    } else {
        double y0[NY], yt[NY], k1[NY], k2[NY], k3[NY], k4[NY];
        PlantEval e;
        memcpy(y0, s->q, sizeof s->q);
        memcpy(y0 + 4, s->v, sizeof s->v);
        y0[8] = s->E_elec;
        y0[9] = s->i2t;
        bool locked[DYN_NQ];  /* the mode and the locks hold over the sub-step */
        for (int i = 0; i < DYN_NQ; i++) locked[i] = dyn_coord_locked(p, s->mode, s->stuck, i);
        if (reuse ? !derivative_of(m, locked, y0, &e0, k1) : !derivative(m, locked, y0, k1, &e))
            return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + 0.5 * h * k1[i];
        if (!derivative(m, locked, yt, k2, &e)) return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + 0.5 * h * k2[i];
        if (!derivative(m, locked, yt, k3, &e)) return false;
        for (int i = 0; i < NY; i++) yt[i] = y0[i] + h * k3[i];
        if (!derivative(m, locked, yt, k4, &e)) return false;
        for (int i = 0; i < NY; i++) {
            yt[i] = y0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            if (!isfinite(yt[i])) return false;
        }
        for (int i = 0; i < 4; i++)
            if (!(fabs(yt[i]) <= PLANT_POSITION_MAX && fabs(yt[4 + i]) <= PLANT_SPEED_MAX)) return false;
        if (dyn_slides(p, s->mode, s->stuck)) {
            /* the root stays on the line: only the along-line parts of the step are kept */
            const double tx = cos(p->line_slope), ty = sin(p->line_slope);
            const double da = (yt[DYN_QX] - y0[DYN_QX]) * tx + (yt[DYN_QY] - y0[DYN_QY]) * ty;
            const double va = yt[4 + DYN_QX] * tx + yt[4 + DYN_QY] * ty;
            yt[DYN_QX] = y0[DYN_QX] + da * tx;
            yt[DYN_QY] = y0[DYN_QY] + da * ty;
            yt[4 + DYN_QX] = va * tx;
            yt[4 + DYN_QY] = va * ty;
        }
        memcpy(s->q, yt, sizeof s->q);
        memcpy(s->v, yt + 4, sizeof s->v);
        s->E_elec = yt[8];
        s->i2t = yt[9];
    }
    s->i2t = plant_min(plant_max(s->i2t, 0.0), m->call.i2t_max);
    s->time += h;
    events_after(m, v_before);
    return true;
}

bool plant_advance(Plant *m, double h, char *msg, size_t n) {
    plant_begin(m);
    const PlantParams *p = &m->v.p;
    const double t_end = m->s.time + h;
    double nsub = ceil(h / p->h_internal - 1e-9);
    if (nsub < 1.0) nsub = 1.0;
    const long N = (long)nsub;
    const double dt = h / (double)N;
    m->call.servo_step = dt / p->t_close;
    const PlantState at_start = m->s;
    for (long i = 0; i < N; i++) {
        PlantState saved = m->s;
        if (!substep(m, dt)) {
            m->s = saved;
            m->s.mode = PLANT_MODE_FROZEN;
            memset(m->s.v, 0, sizeof m->s.v);
            snprintf(msg, n, "numerical failure at t = %.9g s (singular mass matrix or non-finite "
                     "or runaway state); the plant is frozen, reset to continue", saved.time);
            plant_update_outputs(m);
            return false;
        }
    }
    m->s.time = t_end;
    plant_update_outputs(m);
    const char *bad = plant_nonfinite_output(m);
    if (bad) {  /* a finite state whose outputs overflow: back to the step's start, frozen */
        m->s = at_start;
        m->s.mode = PLANT_MODE_FROZEN;
        memset(m->s.v, 0, sizeof m->s.v);
        snprintf(msg, n, "numerical failure at t = %.9g s (output %s is not finite); the plant "
                 "is frozen, reset to continue", at_start.time, bad);
        plant_update_outputs(m);
        return false;
    }
    return true;
}

/* ------------------------------------------------------------------------------------------ */
/* A state from outside: every field checked before any of it is used                          */

/* A bool read from foreign bytes: anything but 0 or 1 is not a bool (and reading it as one is
 * undefined behaviour), so its byte is inspected. */
static bool bool_ok(const bool *b) {
    unsigned char c;
    memcpy(&c, b, 1);
    return c <= 1;
}

#define STATE_FAIL(...) do { snprintf(msg, n, __VA_ARGS__); return false; } while (0)

static bool check_bools(const bool *b, int count, const char *field, char *msg, size_t n) {
    for (int i = 0; i < count; i++)
        if (!bool_ok(&b[i])) {
            unsigned char c;
            memcpy(&c, &b[i], 1);
            if (count == 1) STATE_FAIL("%s = %u is not a Boolean", field, c);
            STATE_FAIL("%s[%d] = %u is not a Boolean", field, i, c);
        }
    return true;
}

static bool check_range(const double *x, int count, const char *field, double lo, double hi,
                        char *msg, size_t n) {
    for (int i = 0; i < count; i++)
        if (!(x[i] >= lo && x[i] <= hi)) {
            if (count == 1) STATE_FAIL("%s = %g is outside [%g, %g]", field, x[i], lo, hi);
            STATE_FAIL("%s[%d] = %g is outside [%g, %g]", field, i, x[i], lo, hi);
        }
    return true;
}

bool plant_check_state(const PlantParams *p, const PlantState *s, char *msg, size_t n) {
    const double big = PLANT_POSITION_MAX;
    /* indices and enumerations first: everything below may index with them */
    if (s->root != PLANT_GRIP_A && s->root != PLANT_GRIP_B)
        STATE_FAIL("s.root = %d is not a gripper (0 = A, 1 = B)", s->root);
    const int mode = (int)s->mode;
    if (mode < PLANT_MODE_HANG || mode > PLANT_MODE_FROZEN)
        STATE_FAIL("s.mode = %d is not a mode (0 .. 3)", mode);
    if (!check_bools(s->hold, 2, "s.hold", msg, n) ||
        !check_bools(s->leaving, 2, "s.leaving", msg, n) ||
        !check_bools(s->stuck, DYN_NLOCK, "s.stuck", msg, n) ||
        !check_bools(&s->at_stop, 1, "s.at_stop", msg, n) ||
        !check_bools(&s->detached, 1, "s.detached", msg, n) ||
        !check_bools(&s->collided, 1, "s.collided", msg, n) ||
        !check_bools(&s->closed, 1, "s.closed", msg, n))
        return false;
    if (!check_range(s->q, DYN_NQ, "s.q", -big, big, msg, n) ||
        !check_range(s->v, DYN_NQ, "s.v", -PLANT_SPEED_MAX, PLANT_SPEED_MAX, msg, n) ||
        !check_range(&s->E_elec, 1, "s.E_elec", -1e300, 1e300, msg, n) ||
        !check_range(&s->i2t, 1, "s.i2t", 0.0, i2t_max(p), msg, n) ||
        !check_range(s->grip, 2, "s.grip", 0.0, 1.0, msg, n) ||
        !check_range(&s->th_offset, 1, "s.th_offset", -big, big, msg, n) ||
        !check_range(&s->time, 1, "s.time", -1e300, 1e300, msg, n) ||
        !check_range(&s->close_room, 1, "s.close_room", -big, big, msg, n))
        return false;
    if (s->root == PLANT_GRIP_A && s->th_offset != 0.0)
        STATE_FAIL("s.th_offset = %g must be 0 while the chain hangs from gripper A", s->th_offset);
    if (s->i_limit != p->I_peak && s->i_limit != p->I_cont)
        STATE_FAIL("s.i_limit = %g is neither I_peak = %g nor I_cont = %g", s->i_limit, p->I_peak,
                   p->I_cont);
    /* the rooted geometry is a function of the parameters and the root */
    PlantGeo g;
    dyn_geo_for_root(p, s->root, &g);
    static const char *const geo_names[] = {"m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2",
                                            "sgn"};
    const double *have = &s->geo.m1, *want = &g.m1;
    for (int i = 0; i < 9; i++)
        if (!(have[i] == want[i]))
            STATE_FAIL("s.geo.%s = %g does not match the parameters (%g with s.root = %d)",
                       geo_names[i], have[i], want[i], s->root);
    /* the mode follows from which grippers hold */
    const bool a = s->hold[PLANT_GRIP_A], b = s->hold[PLANT_GRIP_B];
    switch (s->mode) {
    case PLANT_MODE_HANG:
        if (!s->hold[s->root] || s->hold[1 - s->root])
            STATE_FAIL("s.mode = hanging but s.hold = {%d, %d} with s.root = %d", a, b, s->root);
        break;
    case PLANT_MODE_CAUGHT:
        if (!(a && b)) STATE_FAIL("s.mode = caught but s.hold = {%d, %d}", a, b);
        break;
    case PLANT_MODE_FLIGHT:
        if (a || b) STATE_FAIL("s.mode = free flight but s.hold = {%d, %d}", a, b);
        if (!s->detached) STATE_FAIL("s.detached = 0 in free flight");
        break;
    default:
        break;
    }
    /* the line lock exists only for a gripper hanging alone that can slide */
    if (s->stuck[DYN_LOCK_LINE] && !(s->mode == PLANT_MODE_HANG && p->mu_line > 0.0))
        STATE_FAIL("s.stuck[2] = 1: only a gripper hanging alone with mu_line > 0 is held on the line");
    if (s->at_stop) {
        const double th2 = s->geo.sgn * s->q[DYN_QT2];
        if (s->mode != PLANT_MODE_HANG && s->mode != PLANT_MODE_FLIGHT)
            STATE_FAIL("s.at_stop = 1 with s.mode = %d: the elbow's stop acts only while it can move",
                       (int)s->mode);
        if (!s->stuck[DYN_LOCK_T2]) STATE_FAIL("s.at_stop = 1 but s.stuck[1] = 0: the stop locks the elbow");
        if (fabs(th2) != p->theta2_max)
            STATE_FAIL("s.at_stop = 1 at theta2 = %.17g, not at the stop theta2_max = %.17g", th2,
                       p->theta2_max);
    }
    /* locked coordinates do not move; a sliding gripper moves along the line only */
    for (int i = 0; i < DYN_NQ; i++)
        if (dyn_coord_locked(p, s->mode, s->stuck, i) &&
            s->v[i] != 0.0)
            STATE_FAIL("s.v[%d] = %g: that coordinate is locked in this mode", i, s->v[i]);
    if (dyn_slides(p, s->mode, s->stuck)) {
        const double vn = -s->v[DYN_QX] * sin(p->line_slope) + s->v[DYN_QY] * cos(p->line_slope);
        if (!(fabs(vn) <= 1e-9 * (1.0 + fabs(s->v[DYN_QX]) + fabs(s->v[DYN_QY]))))
            STATE_FAIL("s.v = (%g, %g): a sliding gripper moves along the line, not off it",
                       s->v[DYN_QX], s->v[DYN_QY]);
    }
    return true;
}
