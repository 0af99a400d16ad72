/* The brachiator firmware core: estimation, control and the brachiation state machine, with no
 * I/O (docs/firmware.md). C11, no heap, no globals written, no libc beyond <math.h>, <string.h>.
 *
 * One bra_fw_t per instance, initialised from a bra_config_t, advanced by one call per sensor
 * frame, which fills one actuator frame (echoing the sensor frame's seq) and one telemetry
 * frame. Its only clock is the sensor frame's bench_time_us, so a lockstep run is
 * deterministic. Control frames (HELLO/START/STOP/RESET/HEARTBEAT) go to bra_fw_control.
 *
 * Two levels: structs of the generated codec (bra_fw_step, bra_fw_control: C tests, an MCU
 * main loop) and frame payloads as on the wire (bra_fw_*_wire: the shared library's in-process
 * API, the POSIX program).
 */
#ifndef BRA_FW_H
#define BRA_FW_H

#include <stddef.h>
#include <stdint.h>

#include "brp_messages.h"
#include "bra_config.h"
#include "bra_ctrl.h"
#include "bra_est.h"
#include "traj.h"

#ifdef __cplusplus
extern "C" {
#endif

/* States: the DBC's TELEM_STATE.fsm_state values (Fig 9.3). */
typedef enum {
    BRA_ST_INIT = BRP_TELEM_STATE_FSM_STATE_INIT,
    BRA_ST_WAIT_SWITCH = BRP_TELEM_STATE_FSM_STATE_WAIT_SWITCH,
    BRA_ST_DELAY = BRP_TELEM_STATE_FSM_STATE_DELAY,
    BRA_ST_RELEASE = BRP_TELEM_STATE_FSM_STATE_RELEASE,
    BRA_ST_DETECT_FALL = BRP_TELEM_STATE_FSM_STATE_DETECT_FALL,
    BRA_ST_TRACK = BRP_TELEM_STATE_FSM_STATE_TRACK,
    BRA_ST_CATCH = BRP_TELEM_STATE_FSM_STATE_CATCH,
    BRA_ST_DONE = BRP_TELEM_STATE_FSM_STATE_DONE,
    BRA_ST_FAULT = BRP_TELEM_STATE_FSM_STATE_FAULT
} bra_state_t;

/* Why the core is in FAULT. */
typedef enum {
    BRA_FAULT_NONE = 0,
    BRA_FAULT_NO_CATCH,    /* not DONE by catch_deadline_s after the release */
    BRA_FAULT_WATCHDOG,    /* frames missing for wd_periods periods while running */
    BRA_FAULT_ESTIMATOR,   /* EKF non-finite, or pot/encoder innovations persistently large */
    BRA_FAULT_OVERCURRENT, /* measured |current| > oc_limit_a for oc_frames frames */
    BRA_FAULT_CONTROL,     /* ctrl_mode 1: no finite LQR design for the table (at START) */
    BRA_FAULT_NKINDS
} bra_fault_t;

extern const char *const bra_fault_names[BRA_FAULT_NKINDS];
extern const char *const bra_state_names[9];

/* What the last frame did, for tests, logs and the binding (SI). */
typedef struct {
    int32_t state, fault, motor_enable, ncpfl_active;
    uint32_t frames, seq;
    float t, t_ref, ref_theta2, ref_omega2, ref_alpha2, v, tau, duty, current_model,
        current_meas, gripper_cmd, ee_y, ee_vy, i_limit;
} bra_fw_status_t;

typedef struct {
    bra_config_t cfg;
    const bra_traj_t *traj;
    bra_est_t est;
    bra_pid_t pid;
    bra_motor_t motor;
    bra_lqr_t lqr; /* ctrl_mode 1: gains along the table, designed at START */
    bra_fw_status_t st;
    int start_pending;
    int have_last;
    uint32_t last_seq, last_time_us;
    float t_entry, t_start, t_release, y_release;
    uint32_t cursor;
    int32_t oc_count;
    int ir_prev_blocked;
    uint32_t hb_counter;
    brp_msg_t msgs[BRP_SENSORS_NMSG + 4];
} bra_fw_t;

/* The vibration-damper table (gen/traj_damper.c), tracked unless bra_fw_set_trajectory. */
const bra_traj_t *bra_fw_default_trajectory(void);

size_t bra_fw_state_size(void);
/* cfg NULL = defaults. 0, or -(1 + index) of the first configuration field that fails its
 * check (bra_config_field). */
int bra_fw_init(void *st, const bra_config_t *cfg);
/* Power-up state again (RESET), keeping the configuration and trajectory. */
void bra_fw_reset(bra_fw_t *fw);
/* Track another table (n >= 2, t ascending, at most BRA_LQR_MAX points); -1 if it is not
 * usable. */
int bra_fw_set_trajectory(bra_fw_t *fw, const bra_traj_t *traj);

/* One sensor frame -> one actuator frame + one telemetry frame. */
void bra_fw_step(bra_fw_t *fw, const brp_sensors_t *in, brp_actuators_t *act,
                 brp_telemetry_t *tel);
/* One control message; 1 and *reply filled when it must be answered (HELLO, HEARTBEAT). */
int bra_fw_control(bra_fw_t *fw, const brp_control_t *in, brp_control_t *reply);
/* Watchdog: while running, a sensor frame whose seq jumps by more than wd_periods, or whose
 * time is more than (wd_periods + 0.5) periods after the last one, latches FAULT watchdog.
 * HAL watchdog without a frame: us since the last sensor frame (wall clock). When running and
 * it exceeds (wd_periods + 0.5) periods, latches FAULT watchdog, fills *act with the motor off and the
 * last seq, and returns 1 (send it); else 0. */
int bra_fw_idle(bra_fw_t *fw, uint32_t us_since_frame, brp_actuators_t *act);

/* Wire level. Payloads are frame payloads (brp_frame_pack format). Output: the reply frames,
 * each as u16 little-endian length + payload, into out[0..cap); *out_len = bytes used.
 * step: actuator frame then telemetry frame. control: a HELLO/HEARTBEAT reply or nothing.
 * Returns the number of frames written, or a BRP_ERR_* (the input is not a whole valid frame
 * of the kind: nothing changes) or BRP_ERR_SPACE. */
int bra_fw_step_wire(void *st, const uint8_t *payload, size_t n, uint8_t *out, size_t cap,
                     size_t *out_len);
int bra_fw_control_wire(void *st, const uint8_t *payload, size_t n, uint8_t *out, size_t cap,
                        size_t *out_len);
int bra_fw_idle_wire(void *st, uint32_t us_since_frame, uint8_t *out, size_t cap,
                     size_t *out_len);

/* Inspection. */
void bra_fw_get_status(const void *st, bra_fw_status_t *out);
void bra_fw_get_estimate(const void *st, float x[BRA_NX], float p_diag[BRA_NX]);
bra_config_t *bra_fw_config(void *st);

#ifdef __cplusplus
}
#endif

#endif /* BRA_FW_H */
