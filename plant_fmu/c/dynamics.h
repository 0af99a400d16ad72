/* Dynamics of the chain seen from its root gripper: see dynamics.c and docs/plant_fmu.md. */
#ifndef PLANT_DYNAMICS_H
#define PLANT_DYNAMICS_H

#include <stdbool.h>

#include "model.h"

#define DYN_NQ 4
enum { DYN_QX = 0, DYN_QY = 1, DYN_QT1 = 2, DYN_QT2 = 3 };  /* (x, y) of the root gripper, theta1', theta2' */
/* What PlantState.stuck[] holds by static friction */
enum { DYN_LOCK_T1 = 0, DYN_LOCK_T2 = 1, DYN_LOCK_LINE = 2, DYN_NLOCK = 3 };

typedef struct {
    double s1, c1, s12, c12;
    double J1[2][DYN_NQ], J2[2][DYN_NQ];  /* Jacobians of the link COM positions */
    double a1q[2], a2q[2];        /* velocity-product part of the COM accelerations */
} DynKin;

/* The rooted chain's parameters (links swap when rooted at B). */
void dyn_geo_for_root(const PlantParams *p, int root, PlantGeo *g);
/* Physical link angles (angles = true), rates or accelerations from rooted ones. */
void dyn_to_physical(const PlantState *s, const double r[2], double out[2], bool angles);
void dyn_kinematics(const PlantGeo *p, const double q[DYN_NQ], const double v[DYN_NQ], DynKin *k);
/* The same from sc = sin, cos of theta1' and of theta1' + theta2' (dyn_trig). */
void dyn_kinematics_sc(const PlantGeo *p, const double v[DYN_NQ], const double sc[4], DynKin *k);
/* Entry to a plant_ call: forget the fast path's trig base and constants (PlantTrig, PlantHang). */
void dyn_begin(Plant *m);
/* sc = (sin t1, cos t1, sin t12, cos t12) of q's rooted angles: on the fast path from the base
 * (m->trig) by angle addition when q is within 1/128 rad of it, else libm's (and q the base);
 * libm's every time with reference_solver. */
void dyn_trig_near(Plant *m, const double q[DYN_NQ], double sc[4]);
/* dyn_trig_near, with its commonest case inline: q is the base (a sub-step's start, asked for by
 * the events, the first stage and the collision test in turn). m->trig is valid only on the
 * fast path. */
static inline void dyn_trig(Plant *m, const double q[DYN_NQ], double sc[4]) {
    const PlantTrig *c = &m->trig;
    if (c->valid && q[DYN_QT1] - c->t1 == 0.0 && q[DYN_QT1] + q[DYN_QT2] - c->t12 == 0.0) {
        sc[0] = c->s1; sc[1] = c->c1; sc[2] = c->s12; sc[3] = c->c12;
        return;
    }
    dyn_trig_near(m, q, sc);
}
/* Make q's angles the base (a sub-step's start): the error of angle addition then grows over
 * one plant_ call's sub-steps only. */
static inline void dyn_trig_rebase(Plant *m, const double q[DYN_NQ]) {
    if (m->v.p.reference_solver) return;
    double sc[4];
    dyn_trig(m, q, sc);
    m->trig = (PlantTrig){q[DYN_QT1], q[DYN_QT1] + q[DYN_QT2], sc[0], sc[1], sc[2], sc[3], true};
}
void dyn_mass_matrix(const PlantGeo *p, const DynKin *k, double M[DYN_NQ][DYN_NQ]);
bool dyn_coord_locked(const PlantParams *p, PlantMode mode, const bool stuck[DYN_NLOCK], int i);
/* Does the root gripper slide along the line (hanging, mu_line > 0, not held)? */
static inline bool dyn_slides(const PlantParams *p, PlantMode mode, const bool stuck[DYN_NLOCK]) {
    return mode == PLANT_MODE_HANG && p->mu_line > 0.0 && !stuck[DYN_LOCK_LINE];
}
/* M qdd = Q + lambda with lambda the constraint forces of the locked coordinates (and, sliding,
 * the line's normal force and kinetic friction on the root). Hanging without sliding it takes
 * the reduced fast path (unless reference_solver): the same equations in closed form. */
void dyn_evaluate(Plant *m, PlantMode mode, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
              const double v[DYN_NQ], double i_limit, PlantEval *e);
/* dyn_evaluate for what an RK4 stage uses: acc, current, torque, power, ok (the fast path leaves
 * the reactions and holding torques zero). */
void dyn_evaluate_motion(Plant *m, PlantMode mode, const bool stuck[DYN_NLOCK], const double q[DYN_NQ],
                         const double v[DYN_NQ], double i_limit, PlantEval *e);
/* One RK4 sub-step of h on the fast path, hanging without sliding (x, y locked; mode, locks and
 * current limit those of m->s): q, v, E_elec, i2t advanced in place (false: singular, non-finite
 * or runaway, then partly written). e0: the first stage's evaluation if known, else NULL. The
 * stages' and the end state's sines and cosines come from the start's by angle addition; the end
 * state becomes dyn_trig's base. */
bool dyn_hang_substep(Plant *m, const PlantEval *e0, double h, double q[DYN_NQ],
                      double v[DYN_NQ], double *E_elec, double *i2t);
/* Zero v at the coordinates in `zero` by impulses on those coordinates alone (the other free
 * coordinates' momenta conserved), with the present mode's locks. */
bool dyn_lock_velocity(Plant *m, const bool zero[DYN_NQ], double v[DYN_NQ]);

#endif
