/* The shared library's exports: the core's API (bra_fw.h, bra_config.h) plus plain-C views
 * the ctypes binding needs (sizes and layouts of the status struct). Everything else is the core's
 * own code, linked from bra_core. */
#include "bra_fw.h"

size_t bra_fw_status_size(void) { return sizeof(bra_fw_status_t); }

/* Struct-level helpers for bindings that have no codec: the model's PFL torque, the PID and
 * the motor inversion, exactly the functions the core runs. */
float bra_shared_pfl_torque(const bra_config_t *c, float th1, float th2, float w1, float w2,
                            float v)
{
    bra_q_t q;
    q.th1 = th1;
    q.th2 = th2;
    q.w1 = w1;
    q.w2 = w2;
    return bra_pfl_torque(c, &q, v);
}

float bra_shared_ncpfl_torque(const bra_config_t *c, float th1, float th2, float w1, float w2,
                              float vy)
{
    bra_q_t q;
    int ok;
    q.th1 = th1;
    q.th2 = th2;
    q.w1 = w1;
    q.w2 = w2;
    return bra_ncpfl_torque(c, &q, vy, &ok);
}

size_t bra_pid_size(void) { return sizeof(bra_pid_t); }
size_t bra_motor_size(void) { return sizeof(bra_motor_t); }
