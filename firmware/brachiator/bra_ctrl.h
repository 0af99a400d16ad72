/* Model-based control: the double pendulum's model (ROBOT.md §2), collocated and
 * non-collocated PFL (eq 7.5-7.17), the PID on the double integrator (eq 7.19), the dither
 * (§7.4) and the motor inversion with current limits (§5, §6.3). Parameters: bra_config_t. */
#ifndef BRA_CTRL_H
#define BRA_CTRL_H

#include <stdint.h>

#include "bra_config.h"
#include "traj.h"

typedef struct { float th1, th2, w1, w2; } bra_q_t;

/* M(q) and h = C q' + G + F (friction viscous, plus Coulomb with pfl_coulomb). */
void bra_model(const bra_config_t *c, const bra_q_t *q, float M[2][2], float h[2]);

/* Collocated PFL: the elbow torque that makes theta2'' = v (eq 7.5-7.12). */
float bra_pfl_torque(const bra_config_t *c, const bra_q_t *q, float v);

/* Under collocated PFL (theta2'' = v) the passive joint's acceleration the model predicts:
 * theta1'' = -(M12 v + h1) / M11 (eq 7.8). */
float bra_pfl_accel1(const bra_config_t *c, const bra_q_t *q, float v);

/* Time-varying LQR along a table (ctrl_mode 1, docs/firmware.md): the PFL'd robot, state
 * e = (theta1, theta2, omega1, omega2) - table, input v = theta2'', linearised about every table
 * point with the model of c, discretised over each interval, and the discrete Riccati equation
 * run backwards from the terminal cost (lqr_q_* and the jaw-height weight lqr_qf_height).
 * K[k] is the gain at point k: v = v_table - K[k] e. */
#define BRA_LQR_MAX 512u /* 5.1 s at 100 Hz */
typedef struct {
    float K[BRA_LQR_MAX][4];
    uint32_t n; /* points designed (the table's n); 0: not designed */
} bra_lqr_t;
/* 0, or -1 if the table is longer than BRA_LQR_MAX or a gain is not finite (lqr->n = 0). */
int bra_lqr_design(const bra_config_t *c, const bra_traj_t *tr, bra_lqr_t *lqr);

/* Free gripper height y = -(l1 cos th1 + l2 cos(th1 + th2)), its rate, and x. */
float bra_ee_y(const bra_config_t *c, float th1, float th2);
float bra_ee_x(const bra_config_t *c, float th1, float th2);
float bra_ee_vy(const bra_config_t *c, const bra_q_t *q);

/* Non-collocated PFL: the elbow torque that makes y'' = vy (eq 7.13-7.17); *ok = 0 when the
 * output is not controllable here (|J M^-1 B| tiny) and 0 torque is returned. */
float bra_ncpfl_torque(const bra_config_t *c, const bra_q_t *q, float vy, int *ok);

/* eq 7.19: C(s) = gain (kd s^2 + kp s + ki) / (tf s^2 + s) = Ki/s + D + P/(tf s + 1), run with
 * an exact integrator and an exact first-order hold-free low-pass per step. */
typedef struct { float integ, lp; } bra_pid_t;
void bra_pid_reset(bra_pid_t *p);
float bra_pid_step(bra_pid_t *p, const bra_config_t *c, float err, float dt);

/* Motor: tau = eta (sigma u - psi w) (eq 2.30-2.32); current I = (V u - N k_m w) / R. */
typedef struct {
    float i2t;     /* (A^2 s) above i_cont^2 drawn so far; the peak budget is (ipk^2-icont^2) t_peak */
    float i_limit; /* present limit (A) */
} bra_motor_t;
void bra_motor_reset(bra_motor_t *m, const bra_config_t *c);
/* Duty for torque tau at elbow rate w, clamped to [-1, 1] and the present current limit; the
 * torque the duty gives and the current are returned through tau_out and i_out. Advances the
 * I2t budget by dt. */
float bra_motor_duty(bra_motor_t *m, const bra_config_t *c, float tau, float w, float dt,
                     float *tau_out, float *i_out);

#endif /* BRA_CTRL_H */
