/* State estimator: an EKF over both joints, run once per sensor frame (thesis §5.1: at 10 ms).
 *
 * State x = [theta1, omega1, alpha1, theta2, omega2, alpha2, b1, b2]: per joint angle, rate and
 * angular acceleration (a white-jerk kinematic model: no plant model, so friction and stiction
 * mismatch do not bias it), plus the residual z-gyro bias of each IMU (random walks, on top of
 * the calibrated bias(T) = b0 + slope T). Measurements, each a scalar sequential update:
 *   pot      theta1                        encoder  theta2
 *   gyro 1   omega1 + b1                   gyro 2   omega1 + omega2 + b2   (absolute rate)
 *   accel 1  specific force at link 1's COM in the link frame (x, y): gravity direction plus
 *            centripetal and tangential terms; accel 2 the same at link 2's COM.
 * The magnetometer is not used (optional in the issue; its field is uniform in the plane of
 * swing only by accident of the line's azimuth).
 */
#ifndef BRA_EST_H
#define BRA_EST_H

#include <stdint.h>

#include "bra_config.h"

#define BRA_NX 8
enum { BRA_X_T1, BRA_X_W1, BRA_X_A1, BRA_X_T2, BRA_X_W2, BRA_X_A2, BRA_X_B1, BRA_X_B2 };

/* One frame's measurements, SI, after calibration. */
typedef struct {
    float theta1_pot, theta2_enc;
    float gyro1_z, gyro2_z;       /* rad/s, calibrated bias(T) removed */
    float acc1[2], acc2[2];       /* m/s^2, link frame x (along), y (normal) */
} bra_meas_t;

typedef struct {
    float x[BRA_NX];
    float P[BRA_NX][BRA_NX];
    int initialised;
    int32_t bad_frames;      /* consecutive frames with an innovation beyond est_diverge_rad */
    int diverged;            /* latched: bad_frames reached the limit or the state went non-finite */
    float innov_pot, innov_enc;
} bra_est_t;

void bra_est_reset(bra_est_t *e);
/* Predict by dt (s) then update with m. */
void bra_est_step(bra_est_t *e, const bra_config_t *cfg, const bra_meas_t *m, float dt);

#endif /* BRA_EST_H */
