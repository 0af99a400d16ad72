/* Geometry of the line, the grippers and the obstacle: see geometry.c, docs/plant_fmu.md. */
#ifndef PLANT_GEOMETRY_H
#define PLANT_GEOMETRY_H

#include "model.h"

/* Gripper joints A, B (chain ends), elbow, and the jaw centres: B's jaw is at the end of link 2;
 * A's sits line_y above its joint (across the line), where the line is when A holds at the start. */
typedef struct { double x[2], y[2]; double ex, ey; double jx[2], jy[2]; } GeomPoints;

/* Entry to a plant_ call: m->call's line frame and geometry (line_cos ... link_f). */
void geom_begin(Plant *m);
void geom_points(const Plant *m, const double q[4], GeomPoints *pt);
/* The same from sc = sin, cos of theta1' and theta1' + theta2' at q (dyn_trig). */
void geom_points_sc(const Plant *m, const double q[4], const double sc[4], GeomPoints *pt);
/* Line frame: along = (r - r0).t, dist = -(r - r0).n (positive below the line). */
void geom_to_line(const Plant *m, double x, double y, double *along, double *dist);
/* Component of a force normal to the line (up +). */
static inline double geom_orthogonal(const Plant *m, const double f[2]) {
    return -f[0] * m->call.line_sin + f[1] * m->call.line_cos;
}
/* Gripper position at which the jaw gap equals the conductor diameter. */
double geom_contact_pos(const PlantParams *p);
/* Largest jaw-centre distance from the line axis that still catches. */
double geom_capture_radius(const PlantParams *p);
/* What collides with the line or the obstacle (NULL: nothing); updates s->leaving. *room (if
 * not NULL; 0 on a collision): how far, in metres, every point of the robot may move, with the
 * grippers' positions, holds and `leaving` as they are now, before any of the tests could decide
 * otherwise (the smallest margin of the tests passed, less nothing for rounding). */
const char *geom_find_collision(Plant *m, const double sc[4], double *room);

#endif
