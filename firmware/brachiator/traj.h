/* Trajectory tables the firmware tracks (docs/firmware.md, "Trajectory tables").
 *
 * A table is a time series of the optimised swing: joint angles (rad), rates (rad/s) and the
 * elbow torque (N m) at times t (s, from 0, ascending). catch_x, catch_y (m, pivot frame, y up)
 * is where the free gripper's jaw centre meets the line. The firmware tracks theta2(t) (collocated
 * PFL + PID on theta2, feed-forward theta2'' from finite differences of omega2) and fast-forwards
 * the reference to the point whose end-effector height matches the measured one.
 * Tables are generated into gen/ (gen/traj_tables.h declares them).
 */
#ifndef BRA_TRAJ_H
#define BRA_TRAJ_H

#include <stdint.h>

typedef struct { float t, theta1, theta2, omega1, omega2, tau; } bra_traj_point_t;
typedef struct { const char *name; uint32_t n; const bra_traj_point_t *points;
                 float catch_x, catch_y; } bra_traj_t;

#endif /* BRA_TRAJ_H */
