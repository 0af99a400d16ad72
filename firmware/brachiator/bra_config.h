/* Configuration of the brachiator firmware core: one struct, SI units, defaults from
 * ROBOT.md (§3 plant, §5 actuator, §7 sensors, §8 controller) and the generated sensor tables.
 *
 * Every field is listed once, in BRA_CONFIG_FIELDS below: the struct, the defaults, the
 * name table (bra_config_set, the POSIX program's --set/--config, the Python binding's keyword
 * names) and the docs' table all come from that list. Scalars are float or int32; a few fields
 * are float arrays (the IMU calibration).
 */
#ifndef BRA_CONFIG_H
#define BRA_CONFIG_H

#include <stddef.h>
#include <stdint.h>

#include "gen/sensor_tables.h"

#ifdef __cplusplus
extern "C" {
#endif

/* X(type, name, default, unit, description) for scalars; type is F (float) or I (int32).
 * A(name, count, unit, description) for float arrays (defaults set in bra_config_default). */
#define BRA_CONFIG_FIELDS(X, A) \
    X(F, period_s, 0.01f, "s", "nominal frame period (thesis: EKF and control at 10 ms)") \
    /* plant (ROBOT.md §3, plant_fmu/variables.py defaults) */ \
    X(F, m1, 4.071f, "kg", "mass of link 1") \
    X(F, m2, 2.188f, "kg", "mass of link 2") \
    X(F, l1, 0.798f, "m", "length of link 1") \
    X(F, l2, 1.0f, "m", "length of link 2 (elbow to gripper jaw centre)") \
    X(F, lc1, 0.379f, "m", "pivot to COM of link 1 (IMU 1 sits there)") \
    X(F, lc2, 0.634f, "m", "elbow to COM of link 2 (IMU 2 sits there)") \
    X(F, I1, 0.1085f, "kg m^2", "inertia of link 1 about its COM") \
    X(F, I2, 0.1829f, "kg m^2", "inertia of link 2 about its COM") \
    X(F, g, 9.81f, "m/s^2", "gravity") \
    X(F, fv1, 0.15f, "N m s/rad", "pivot viscous friction (model)") \
    X(F, fv2, 0.25f, "N m s/rad", "elbow viscous friction (model)") \
    X(F, fc1, 0.255f, "N m", "pivot Coulomb friction (used only with pfl_coulomb)") \
    X(F, fc2, 0.3f, "N m", "elbow Coulomb friction (used only with pfl_coulomb)") \
    X(F, omega_th, 0.01f, "rad/s", "Coulomb ramp threshold speed") \
    X(I, pfl_coulomb, 0, "0/1", "add Coulomb friction to the PFL model (thesis: viscous only, §2.5)") \
    X(F, line_y, 0.05f, "m", "line axis height above the pivot") \
    /* actuator (ROBOT.md §5) */ \
    X(F, k_m, 0.0277f, "N m/A", "motor torque constant") \
    X(F, r_m, 0.39f, "ohm", "motor terminal resistance") \
    X(F, n_gear, 74.0f, "1", "gearbox ratio") \
    X(F, eta, 0.72f, "1", "gearbox efficiency") \
    X(F, v_supply, 48.0f, "V", "supply voltage") \
    X(F, i_peak, 15.0f, "A", "controller peak current (measured: 0.5-1 s)") \
    X(F, i_cont, 3.7f, "A", "controller continuous current (measured)") \
    X(F, t_peak, 0.75f, "s", "time I_peak may be drawn from cold (I2t budget)") \
    X(F, i_margin, 0.9f, "1", "command at most this fraction of the present current limit") \
    X(F, oc_limit_a, 14.5f, "A", "measured |current| above this for oc_frames -> FAULT over-current") \
    X(I, oc_frames, 5, "frames", "consecutive over-current frames for the fault") \
    /* sensors: counts -> SI (gen/sensor_tables.h, from bench.sensors) */ \
    X(F, gyro_lsb, BRA_GYRO_LSB, "rad/s/count", "gyro scale (both IMUs)") \
    X(F, acc_lsb, BRA_ACC_LSB, "m/s^2/count", "accelerometer scale (both IMUs)") \
    X(F, temp_lsb, BRA_TEMP_LSB, "degC/count", "IMU temperature scale") \
    X(F, temp_zero_c, BRA_TEMP_SI_ZERO, "degC", "IMU temperature at count 0") \
    X(F, enc_lsb, BRA_ENC_LSB, "rad/count", "encoder scale (signed: direction)") \
    X(F, enc_zero_rad, 0.0f, "rad", "theta2 at encoder count 0") \
    X(F, pot_lsb, BRA_POT_LSB, "rad/count", "potentiometer scale (signed: direction)") \
    X(I, pot_zero, BRA_POT_ZERO, "count", "pot count at theta1 = 0") \
    X(F, cur_lsb, BRA_CUR_LSB, "A/count", "current monitor scale") \
    X(I, cur_zero, BRA_CUR_ZERO, "count", "current monitor count at 0 A") \
    A(imu1_acc_corr, 9, "1", "IMU 1 accel correction M^-1, row-major (bench sensors calibrate: accel.correction)") \
    A(imu1_acc_bias, 3, "m/s^2", "IMU 1 accel bias b (accel.bias)") \
    X(F, imu1_gyro_b0, BRA_IMU1_GYRO_B0, "rad/s", "IMU 1 gyro z bias at 0 degC (gyro.bias_0c[2])") \
    X(F, imu1_gyro_slope, BRA_IMU1_GYRO_SLOPE, "rad/s/degC", "IMU 1 gyro z bias slope (gyro.slope[2])") \
    A(imu2_acc_corr, 9, "1", "IMU 2 accel correction M^-1, row-major") \
    A(imu2_acc_bias, 3, "m/s^2", "IMU 2 accel bias b") \
    X(F, imu2_gyro_b0, BRA_IMU2_GYRO_B0, "rad/s", "IMU 2 gyro z bias at 0 degC") \
    X(F, imu2_gyro_slope, BRA_IMU2_GYRO_SLOPE, "rad/s/degC", "IMU 2 gyro z bias slope") \
    /* estimator (EKF, docs/firmware.md) */ \
    X(I, est_init_from_sensors, 1, "0/1", "start the EKF at the first pot/encoder reading (0: at est_theta*_0)") \
    X(F, est_theta1_0, 0.0f, "rad", "initial theta1 estimate when not from sensors") \
    X(F, est_theta2_0, 0.0f, "rad", "initial theta2 estimate when not from sensors") \
    X(F, est_p0_theta, 0.1f, "rad", "initial angle standard deviation") \
    X(F, est_p0_omega, 0.5f, "rad/s", "initial rate standard deviation") \
    X(F, est_p0_bias, 0.02f, "rad/s", "initial gyro-bias standard deviation") \
    X(F, est_q_jerk, 300.0f, "rad/s^3/sqrt(Hz)", "process noise: white angular jerk per joint") \
    X(F, est_q_bias, 1e-4f, "rad/s/sqrt(s)", "process noise: gyro-bias random walk") \
    X(F, est_r_pot, 2.5e-3f, "rad", "pot noise (1.5 LSB + quantisation)") \
    X(F, est_r_enc, 1.0e-3f, "rad", "encoder noise (0.18 deg quantisation / sqrt 12)") \
    X(F, est_r_gyro, 2.0e-3f, "rad/s", "gyro noise (+ quantisation)") \
    X(F, est_r_acc, 0.5f, "m/s^2", "accelerometer noise (+ servo vibration, model error)") \
    X(I, est_use_acc, 1, "0/1", "use the accelerometers") \
    X(F, est_diverge_rad, 0.2f, "rad", "pot or encoder innovation above this ...") \
    X(I, est_diverge_frames, 10, "frames", "... for this many frames in a row -> FAULT estimator") \
    /* control (ROBOT.md §8) */ \
    X(I, mode, 0, "0/1/2", "0 brachiate (Fig 9.3), 1 position control (theta2 set-point), 2 idle (estimate and report, motor off)") \
    X(F, pos_theta2_ref, 0.0f, "rad", "position mode: theta2 set-point (a step at START)") \
    X(F, pid_kd, 1.4f, "s", "eq 7.19 as extracted: C(s) = gain (kd s^2 + kp s + ki) / (tf s^2 + s)") \
    X(F, pid_kp, 24.0f, "1", "eq 7.19 s coefficient") \
    X(F, pid_ki, 1.0f, "1/s", "eq 7.19 constant coefficient") \
    X(F, pid_tf, 0.05f, "s", "eq 7.19 derivative filter time constant") \
    X(F, pid_gain, 10.0f, "1", "factor on eq 7.19 (1 = as extracted: ~200 ms rise; 10 = the text's ~60 ms)") \
    X(F, pid_kv, 20.0f, "1/s", "rate feedback v += kv (omega2_ref - omega2_est) (bench addition: eq 7.19 alone is nearly undamped; 0 = the thesis's law)") \
    X(I, ff_enable, 1, "0/1", "feed-forward theta2'' of the table") \
    X(I, ctrl_mode, 1, "0/1", "brachiation law: 0 the thesis's (eq 7.19 PID on theta2, fast-forward by height), 1 time-varying LQR on the whole state along the table") \
    X(F, lqr_q_theta1, 40.0f, "1/rad^2", "ctrl_mode 1: weight of the theta1 error (the passive joint)") \
    X(F, lqr_q_theta2, 400.0f, "1/rad^2", "ctrl_mode 1: weight of the theta2 error") \
    X(F, lqr_q_omega1, 0.4f, "s^2/rad^2", "ctrl_mode 1: weight of the omega1 error") \
    X(F, lqr_q_omega2, 4.0f, "s^2/rad^2", "ctrl_mode 1: weight of the omega2 error") \
    X(F, lqr_r, 1e-4f, "s^4/rad^2", "ctrl_mode 1: weight of the feedback theta2'' (v)") \
    X(F, lqr_qf_height, 1e6f, "1/m^2", "ctrl_mode 1: terminal weight of the free gripper's height error at the table's end") \
    X(F, lqr_v_max, 300.0f, "rad/s^2", "ctrl_mode 1: bound on the feedback part of theta2''") \
    X(I, lqr_ff, 0, "0/1", "ctrl_mode 1: fast-forward once the fall is seen to the table time of 0 the gripper's drop since the release, 1 its height (the thesis's)") \
    X(F, dither_amp, 2.5f, "N m", "10 Hz dither torque amplitude (Table 7.2; 0 = off)") \
    X(F, dither_hz, 10.0f, "Hz", "dither frequency") \
    X(I, ncpfl_enable, 0, "0/1", "non-collocated PFL on the gripper height at the end of the swing (eq 7.13-7.17)") \
    X(F, ncpfl_window_s, 0.2f, "s", "NC-PFL runs for the last this-many seconds of the table") \
    X(F, ncpfl_kp, 100.0f, "1/s^2", "NC-PFL height PD, proportional") \
    X(F, ncpfl_kd, 20.0f, "1/s", "NC-PFL height PD, derivative") \
    /* brachiation state machine (Fig 9.3) */ \
    X(I, init_frames, 10, "frames", "frames in INIT before WAIT_SWITCH (estimator settles)") \
    X(F, op_delay_s, 1.0f, "s", "operator delay after START") \
    X(F, fall_threshold_m, 0.01f, "m", "gripper height drop that proves the fall") \
    X(F, catch_deadline_s, 3.0f, "s", "from the release: not DONE by then -> FAULT no catch") \
    X(I, ir_threshold, 1900, "count", "IR ADC below this = beam blocked") \
    X(F, ir_arm_s, 0.7f, "s", "IR edges count only once the reference time passed this (the damper blocks the beam too)") \
    X(F, catch_hold_s, 0.2f, "s", "time in CATCH (gripper closing) before DONE") \
    X(I, preact_enable, 0, "0/1", "close the gripper early from the estimated height and time-to-line") \
    X(F, preact_lead_s, 0.133f, "s", "pre-actuation: close when the time to the line is below this") \
    X(F, preact_window_m, 0.3f, "m", "pre-actuation acts only once the gripper is this close to the line") \
    X(F, preact_aim_m, 0.008f, "m", "pre-actuation times the jaw to reach the conductor this far below the line (within the catch radius)") \
    X(I, wd_periods, 5, "periods", "frames missing for this many periods while running -> FAULT watchdog")

#define BRA_CFG_TYPE_F float
#define BRA_CFG_TYPE_I int32_t
#define BRA_CFG_MEMBER(t, n, d, u, doc) BRA_CFG_TYPE_##t n;
#define BRA_CFG_ARRAY(n, c, u, doc) float n[c];
typedef struct {
    BRA_CONFIG_FIELDS(BRA_CFG_MEMBER, BRA_CFG_ARRAY)
} bra_config_t;
#undef BRA_CFG_MEMBER
#undef BRA_CFG_ARRAY

/* Field types for the name table. */
#define BRA_FIELD_FLOAT 0
#define BRA_FIELD_INT 1

typedef struct {
    const char *name, *unit, *doc;
    uint16_t offset;
    uint8_t type;  /* BRA_FIELD_* */
    uint8_t count; /* 1 for scalars */
} bra_config_field_t;

void bra_config_default(bra_config_t *cfg);
size_t bra_config_size(void);
/* The name table, for HALs and bindings. */
size_t bra_config_field_count(void);
const bra_config_field_t *bra_config_field(size_t i);
const bra_config_field_t *bra_config_find(const char *name);
/* Set element `index` of a field by name: 0, -1 unknown name, -2 index out of range,
 * -3 not finite or (int fields) not an integer. */
int bra_config_set(bra_config_t *cfg, const char *name, uint32_t index, double value);
int bra_config_get(const bra_config_t *cfg, const char *name, uint32_t index, double *value);
/* Cross-field checks (positive masses and lengths, lc <= l, ...): 0 or the index+1 of the
 * first offending field. */
int bra_config_check(const bra_config_t *cfg);

#ifdef __cplusplus
}
#endif

#endif /* BRA_CONFIG_H */
