/* Dynamics of the chain seen from its root gripper: see dynamics.c and docs/plant_fmu.md. */
#ifndef PLANT_DYNAMICS_H
#define PLANT_DYNAMICS_H

#include <stdbool.h>

#include "model.h"

#define NQ 4
enum { QX = 0, QY = 1, QT1 = 2, QT2 = 3 };  /* (x, y) of the root gripper, theta1', theta2' */
#define PLANT_PI 3.14159265358979323846

typedef struct {
    double s1, c1, s12, c12;
    double J1[2][NQ], J2[2][NQ];  /* Jacobians of the link COM positions */
    double a1q[2], a2q[2];        /* velocity-product part of the COM accelerations */
} Kin;

/* The rooted chain's parameters (links swap when rooted at B). */
void geo_for_root(const PlantParams *p, int root, PlantGeo *g);
/* Physical link angles (angles = true), rates or accelerations from rooted ones. */
void to_physical(const PlantState *s, const double r[2], double out[2], bool angles);
void kinematics(const PlantGeo *p, const double q[NQ], const double v[NQ], Kin *k);
void mass_matrix(const PlantGeo *p, const Kin *k, double M[NQ][NQ]);
bool coord_locked(const Plant *m, PlantMode mode, const bool stuck[2], int i);
/* M qdd = Q + lambda with lambda the constraint forces of the locked coordinates. */
void evaluate(const Plant *m, PlantMode mode, const bool stuck[2], const double q[NQ],
              const double v[NQ], double i_limit, PlantEval *e);
/* Zero v[j] by an impulse on coordinate j alone (other free momenta conserved). */
bool lock_velocity(const Plant *m, int j, double v[NQ]);

#endif
