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

/* The table the instance tracks, for bindings (tests follow it; tools plot it). */
uint32_t bra_shared_traj_n(const void *st) { return ((const bra_fw_t *)st)->traj->n; }

int bra_shared_traj_point(const void *st, uint32_t i, float out[6])
{
    const bra_traj_t *t = ((const bra_fw_t *)st)->traj;
    const bra_traj_point_t *p;
    if (i >= t->n)
        return -1;
    p = &t->points[i];
    out[0] = p->t;
    out[1] = p->theta1;
    out[2] = p->theta2;
    out[3] = p->omega1;
    out[4] = p->omega2;
    out[5] = p->tau;
    return 0;
}

void bra_shared_traj_catch(const void *st, float out[2])
{
    const bra_traj_t *t = ((const bra_fw_t *)st)->traj;
    out[0] = t->catch_x;
    out[1] = t->catch_y;
}

/* ctrl_mode 1's gains for the instance's table under configuration c (what START designs):
 * K row-major [n][4] into out (cap floats); returns n, or -1 (no design, or cap too small). */
int bra_shared_lqr_gains(const void *st, const bra_config_t *c, float *out, uint32_t cap)
{
    bra_lqr_t lqr; /* 8 kB of host stack: a binding helper, not the core */
    uint32_t k;
    int j;
    if (bra_lqr_design(c, ((const bra_fw_t *)st)->traj, &lqr) != 0 || cap < 4u * lqr.n)
        return -1;
    for (k = 0; k < lqr.n; k++)
        for (j = 0; j < 4; j++)
            out[4u * k + (uint32_t)j] = lqr.K[k][j];
    return (int)lqr.n;
}
