/* The bench's native lane (bench/loop/lane.py, docs/loop.md): lockstep frames at `sil` run in one
 * call, per frame  plant outputs -> sensor counts -> sensor payload -> the firmware core ->
 * answer and telemetry -> plant inputs -> one doStep, into the caller's arrays.
 *
 * It is a mirror of the Python path, which stays the reference: the same FMI calls with the same
 * arguments, the sensor models' frame_inputs() and the compiled frame's sums in the same order
 * (built with -ffp-contract=off, so no fused multiply-add changes a last bit), the payloads from
 * layouts the Python side derives from the protocol's generated tables. Whatever the mirror does
 * not cover it does not guess at: it stops, before the frame (nothing of it done) or after the
 * firmware call (the replies handed back), and the Python path takes that frame.
 *
 * The firmware is the in-process core (`sil`: a function pointer) or a program on a pty (`process`:
 * the pty's master descriptor, serial packets as protocols/c/brp_framing.c frames them).
 *
 * lane_start / lane_join run lane_run on a thread of its own, which holds no Python lock: the
 * loop's listeners hear the block before while the next one runs (bench/loop/engine.py).
 *
 * Built with the firmware (firmware/CMakeLists.txt), linking its protocol framing; the plant and
 * the core come in as function pointers. */
#define _POSIX_C_SOURCE 200809L /* clock_gettime, pthreads */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "brp_framing.h"

#define LANE_INPUT_LIMIT 16384.0 /* bench.sensors.frame_code.INPUT_LIMIT */
#define LANE_MAX_INPUTS 64
#define LANE_MAX_FIELDS 64
#define LANE_REPLY_CAP 1024 /* at least the lane_t's reply_cap */
#define LANE_CARRY_CAP 8192 /* bytes read from the pty and not yet taken */

/* Why lane_run returned (bench/loop/lane.py: DONE .. STEP_FAIL, in this order). */
enum {
    LANE_DONE = 0,     /* k_end reached */
    LANE_NOISE = 1,    /* the noise block is used up: draw the next, call again (frame not started) */
    LANE_PYTHON = 2,   /* the Python path takes frame k_done (nothing of it done) */
    LANE_REPLIED = 3,  /* frame k_done is half done: sent, the core's replies in `reply` */
    LANE_STEP_FAIL = 4 /* doStep of frame k_done failed (status in `status`) or asked to end */
};

/* Sensor models (bench.sensors.*.frame_inputs), their parameters in `p`, plant indices in `ix`. */
enum { M_IMU = 1, M_ENCODER = 2, M_POT = 3, M_IR = 4, M_CURRENT = 5 };

typedef int (*get_f64_t)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*get_bool_t)(void *, const uint32_t *, size_t, bool *, size_t);
typedef int (*get_i32_t)(void *, const uint32_t *, size_t, int32_t *, size_t);
typedef int (*set_f64_t)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*set_bool_t)(void *, const uint32_t *, size_t, const bool *, size_t);
typedef int (*do_step_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*core_step_t)(void *, const uint8_t *, size_t, uint8_t *, size_t, size_t *);

typedef struct {
    int32_t type;
    int32_t n_inputs; /* how many of u it gives */
    double p[16];
    int32_t ix[8];    /* plant output indices, -1 when absent */
} lane_model_t;

/* One frame kind's payload: a fixed template (header, ids) and its fields in the order of
 * codec.signals(kind). Field type: 1/2/4 bytes, signed when negative (-1, -2, -4). */
typedef struct {
    int32_t size;
    uint8_t tmpl[256];
    int32_t n_head;             /* bytes of tmpl that are not data: their positions */
    int16_t head[64];
    int32_t n_fields;
    int16_t off[LANE_MAX_FIELDS];
    int8_t width[LANE_MAX_FIELDS];
    int64_t raw_min[LANE_MAX_FIELDS], raw_max[LANE_MAX_FIELDS];
    int8_t scaled[LANE_MAX_FIELDS];
    double scale[LANE_MAX_FIELDS], offset[LANE_MAX_FIELDS];
    int32_t seq_field;          /* which field is the frame's seq (-1: none) */
} lane_layout_t;

typedef struct {
    /* the plant (FMI 3) */
    void *inst;
    get_f64_t get_f64;
    get_bool_t get_bool;
    get_i32_t get_i32;
    set_f64_t set_f64;
    set_bool_t set_bool;
    do_step_t do_step;
    int32_t n_real, n_bool, n_int;      /* outputs by type, in that order (OutputReader) */
    uint32_t vr_real[128], vr_bool[32], vr_int[32];
    int32_t n_out;
    int32_t order[192];                 /* truth[j] = by type[order[j]] */
    int32_t n_in_real, n_in_bool;       /* inputs motor_duty, motor_enable, gripper_cmd */
    uint32_t vr_in_real[4], vr_in_bool[4];
    int32_t in_real_src[4], in_bool_src[4];  /* 0 duty, 1 enable, 2 gripper */
    /* the firmware core */
    void *core;
    core_step_t core_step;
    /* the sensors */
    int32_t n_models, n_u, n_sig;
    lane_model_t models[8];
    double a[LANE_MAX_INPUTS * LANE_MAX_FIELDS];  /* counts per input, (n_u, n_sig) row-major */
    int64_t lo[LANE_MAX_FIELDS], hi[LANE_MAX_FIELDS], span[LANE_MAX_FIELDS]; /* span 0: clip */
    int8_t multi[LANE_MAX_FIELDS];
    /* the wire: each sensors field from a suite signal (>= 0), bench_time_us (-1) or seq (-2) */
    int32_t wire_src[LANE_MAX_FIELDS];
    lane_layout_t sensors, actuators, telemetry;
    int32_t act_duty, act_enable, act_gripper;   /* fields of the actuators layout */
    double frame_dt;
    int32_t reply_cap;           /* the core's output buffer (bench.firmware.core._OUT_CAP) */
    int32_t fd;                  /* `process`: the pty's master (-1: the in-process core) */
    int32_t wait_ms;             /* how long a frame waits here for its answer (then: Python) */
    int32_t version;             /* protocols.codec.PROTOCOL_VERSION */
} lane_t;

typedef struct {
    int64_t k0, k_from, k_end;  /* the buffers' row 0 is frame k0; this call starts at k_from */
    double plant_time;          /* in/out: the plant's communication point */
    const double *noise;        /* (noise_rows, n_sig), counts, offsets folded in */
    int64_t noise_rows, noise_next; /* noise_next in/out */
    double tol, top;
    /* out, one row per frame done (capacity k_end - k0) */
    double *truth;              /* (.., n_out) */
    int64_t *wire;              /* (.., sensors.n_fields) */
    double *act;                /* (.., actuators.n_fields) */
    double *tel;                /* (.., telemetry.n_fields) */
    uint8_t *has_tel;
    uint8_t *sent;              /* (.., sensors.size) */
    uint8_t *answer;            /* (.., actuators.size) */
    uint8_t *tel_payload;       /* (.., telemetry.size) */
    double *latency;            /* s from before the encode to after the core's call */
    /* out: how it ended */
    int64_t k_done;             /* frames completed: k0 .. k_done - 1 */
    int32_t status;             /* LANE_STEP_FAIL: the FMI status (or -1: terminate asked) */
    int32_t core_rc;
    uint8_t reply[LANE_REPLY_CAP];  /* LANE_REPLIED: the frame's replies ({len:u16, payload}*) */
    int64_t reply_len;
    /* `process`: telemetry of the frame before k0, if it arrives here (and whether the Python
     * path has seen one already); the bytes read and not yet taken (in and out); counts */
    uint8_t prev_seen, has_tel_prev;
    uint8_t tel_prev_payload[256];
    double tel_prev[64];
    uint8_t carry[LANE_CARRY_CAP];
    int64_t carry_len;
    int64_t bytes_out, bytes_in, packets_in;
} lane_io_t;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static double clip01(double x) { return x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x; }

/* u of one model, as its frame_inputs() computes them (same operations, same order). */
static int model_inputs(const lane_model_t *m, const double *y, double t, double *u)
{
    const double *p = m->p;
    const int32_t *ix = m->ix;
    switch (m->type) {
    case M_IMU: { /* p: shake, omega, phase, hold_threshold, link, temp_mode, ambient, warmup, tau */
        /* ix: gripper_pos, holding_b, theta1, theta2, wz, fx, fy, temperature */
        bool holding = (ix[0] >= 0 ? y[ix[0]] : 0.0) >= p[3];
        double shake, phi, temp;
        if (!holding && ix[1] >= 0)
            holding = y[ix[1]] > 0.5;
        shake = holding ? p[0] * sin(p[1] * t + p[2]) : 0.0;
        phi = y[ix[2]];
        if (p[4] == 2.0)
            phi = phi + y[ix[3]];
        if (ix[7] >= 0)
            temp = y[ix[7]];
        else if (p[7] == 0.0)
            temp = p[6] + 0.0;
        else
            temp = p[6] + p[7] * (1.0 - exp(-t / p[8]));
        u[0] = y[ix[4]];
        u[1] = temp;
        u[2] = y[ix[5]];
        u[3] = y[ix[6]];
        u[4] = shake;
        u[5] = sin(phi);
        u[6] = cos(phi);
        return 7;
    }
    case M_ENCODER: /* p: zero; ix: theta2 */
        u[0] = y[ix[0]] - p[0];
        return 1;
    case M_POT: /* p: hum on, hum amplitude (lsb*hum_lsb), omega, sign; ix: theta1 */
        u[0] = p[0] == 0.0 ? y[ix[0]] : y[ix[0]] + p[3] * (p[1] * sin(p[2] * t));
        return 1;
    case M_IR: { /* p: height, w, r, width, obstacle on, top, x0, half, lost_at, ramp, v_blocked,
                  * v_range, flicker, omega; ix: line_dist, line_along, gripper_pos */
        double d = y[ix[0]] - p[0], w = p[1], a = d + p[2], b = d - p[2], clear, align, v;
        clear = 1.0 - clip01(((w < a ? w : a) - (-w > b ? -w : b)) / p[3]);
        if (p[4] != 0.0) {
            double overlap;
            a = d + w;
            b = d - w;
            overlap = (p[5] < a ? p[5] : a) - (0.0 > b ? 0.0 : b);
            if (fabs(y[ix[1]] - p[6]) <= p[7])
                clear = clear * (1.0 - clip01(overlap / p[3]));
        }
        align = clip01((p[8] - y[ix[2]]) / p[9]);
        v = p[10] + p[11] * (clear * align);
        if (p[12] != 0.0)
            v = v + p[12] * sin(p[13] * t);
        u[0] = v;
        return 1;
    }
    case M_CURRENT: { /* p: top; ix: motor_current */
        double top = p[0], amps = y[ix[0]];
        amps = -top > amps ? -top : amps;
        u[0] = top < amps ? top : amps;
        return 1;
    }
    default:
        return -1;
    }
}

static int64_t floor_mod(int64_t a, int64_t m)
{
    int64_t r = a % m;
    return r < 0 ? r + m : r;
}

/* The frame's counts (compiled frame: bench.sensors.frame_code); 0 when the Python path must
 * take it (a multi-term sum near a whole count, a count beyond int64). */
static int within_limit(const lane_t *L, const double *u)
{
    double s = 0.0;
    int32_t j;
    for (j = 0; j < L->n_u; j++)
        s += fabs(u[j]);
    return s <= LANE_INPUT_LIMIT;   /* false for a NaN or inf too */
}

static int sensor_counts(const lane_t *L, const double *u, const double *noise, double tol,
                         double top, int64_t *counts)
{
    int32_t j, c;
    for (c = 0; c < L->n_sig; c++) {
        double x = 0.0, f;
        int terms = 0;
        int64_t v;
        for (j = 0; j < L->n_u; j++) {
            double a = L->a[j * L->n_sig + c];
            if (a != 0.0) {
                x = terms ? x + u[j] * a : u[j] * a;
                terms++;
            }
        }
        x = terms ? x + noise[c] : noise[c];
        f = floor(x);
        if (L->multi[c] && !(tol < x - f && x - f < top))
            return 0;
        if (!(f > -9.0e18 && f < 9.0e18))
            return 0;
        v = (int64_t)f;
        if (L->span[c])
            v = floor_mod(v - L->lo[c], L->span[c]) + L->lo[c];
        else
            v = v < L->lo[c] ? L->lo[c] : v > L->hi[c] ? L->hi[c] : v;
        counts[c] = v;
    }
    return 1;
}

/* A field of `width` bytes (negative: signed), little-endian, by protocols/c's framing helpers. */
static int64_t get_field(const uint8_t *p, int width)
{
    switch (width) {
    case 1: return p[0];
    case -1: return brp_s8(p[0]);
    case 2: return brp_get_u16(p);
    case -2: return brp_s16(brp_get_u16(p));
    case 4: return brp_get_u32(p);
    case -4: return brp_s32(brp_get_u32(p));
    default: return 0;
    }
}

static void put_field(uint8_t *p, int width, int64_t v)
{
    switch (width < 0 ? -width : width) {
    case 1: p[0] = (uint8_t)v; break;
    case 2: brp_put_u16(p, (uint16_t)v); break;
    case 4: brp_put_u32(p, (uint32_t)v); break;
    default: break;
    }
}

/* The sensor payload from the wire values; 0 when a value does not fit its field (the Python
 * path then raises the codec's EncodeError). */
static int encode(const lane_layout_t *lay, const int64_t *wire, uint8_t *out)
{
    int32_t i;
    memcpy(out, lay->tmpl, (size_t)lay->size);
    for (i = 0; i < lay->n_fields; i++) {
        if (wire[i] < lay->raw_min[i] || wire[i] > lay->raw_max[i])
            return 0;
        put_field(out + lay->off[i], lay->width[i], wire[i]);
    }
    return 1;
}

/* One reply payload of `lay`'s kind into physical values (the generated decoder's arithmetic);
 * 0 unless it is exactly that layout, every raw value in range, and its seq is `seq`. */
static int decode(const lane_layout_t *lay, const uint8_t *p, size_t n, uint32_t seq, double *v)
{
    int32_t i;
    if (n != (size_t)lay->size)
        return 0;
    for (i = 0; i < lay->n_head; i++)
        if (p[lay->head[i]] != lay->tmpl[lay->head[i]])
            return 0;
    for (i = 0; i < lay->n_fields; i++) {
        int64_t r = get_field(p + lay->off[i], lay->width[i]);
        if (r < lay->raw_min[i] || r > lay->raw_max[i])
            return 0;
        if (i == lay->seq_field && (uint32_t)r != seq)
            return 0;
        v[i] = !lay->scaled[i] ? (double)r
               : lay->offset[i] != 0.0 ? (double)r * lay->scale[i] + lay->offset[i]
                                       : (double)r * lay->scale[i];
    }
    return 1;
}

static int read_outputs(const lane_t *L, double *truth)
{
    double cat[192];
    bool b[32];
    int32_t ints[32], i;
    if (L->n_real && L->get_f64(L->inst, L->vr_real, (size_t)L->n_real, cat, (size_t)L->n_real) > 1)
        return 0;
    if (L->n_bool) {
        if (L->get_bool(L->inst, L->vr_bool, (size_t)L->n_bool, b, (size_t)L->n_bool) > 1)
            return 0;
        for (i = 0; i < L->n_bool; i++)
            cat[L->n_real + i] = b[i] ? 1.0 : 0.0;
    }
    if (L->n_int) {
        if (L->get_i32(L->inst, L->vr_int, (size_t)L->n_int, ints, (size_t)L->n_int) > 1)
            return 0;
        for (i = 0; i < L->n_int; i++)
            cat[L->n_real + L->n_bool + i] = (double)ints[i];
    }
    for (i = 0; i < L->n_out; i++)
        truth[i] = cat[L->order[i]];
    return 1;
}

static int write_inputs(const lane_t *L, const double *act)
{
    double src[3], real[4];
    bool flags[4];
    int32_t i;
    src[0] = act[L->act_duty];
    src[1] = act[L->act_enable] > 0.5 ? 1.0 : 0.0;
    src[2] = act[L->act_gripper] > 0.5 ? 1.0 : 0.0;
    for (i = 0; i < L->n_in_real; i++)
        real[i] = src[L->in_real_src[i]];
    for (i = 0; i < L->n_in_bool; i++)
        flags[i] = src[L->in_bool_src[i]] != 0.0;
    if (L->n_in_real &&
        L->set_f64(L->inst, L->vr_in_real, (size_t)L->n_in_real, real, (size_t)L->n_in_real) > 1)
        return 0;
    if (L->n_in_bool &&
        L->set_bool(L->inst, L->vr_in_bool, (size_t)L->n_in_bool, flags, (size_t)L->n_in_bool) > 1)
        return 0;
    return 1;
}

/* What frame k (row i) took from the firmware: each flag an accept() set, to undo on a hand-back. */
typedef struct {
    uint8_t *flags[2];
    int n;
} taken_t;

/* One payload from the firmware in frame k (buffer row k - k0): 1 the answer to k (act filled),
 * 0 telemetry of k or of k - 1 taken (once each), -1 anything else. */
static int accept(const lane_t *L, lane_io_t *io, const uint8_t *p, size_t n, int64_t k,
                  double *act, taken_t *taken)
{
    int64_t i = k - io->k0;
    const lane_layout_t *tl = &L->telemetry;
    if (n == (size_t)L->actuators.size && decode(&L->actuators, p, n, (uint32_t)k, act)) {
        memcpy(io->answer + i * L->actuators.size, p, n);
        return 1;
    }
    if (n != (size_t)tl->size)
        return -1;
    if (!io->has_tel[i] && decode(tl, p, n, (uint32_t)k, io->tel + i * tl->n_fields)) {
        memcpy(io->tel_payload + i * tl->size, p, n);
        io->has_tel[i] = 1;
        taken->flags[taken->n++] = &io->has_tel[i];
        return 0;
    }
    if (k == 0)
        return -1;
    if (i > 0) {
        if (!io->has_tel[i - 1] &&
            decode(tl, p, n, (uint32_t)(k - 1), io->tel + (i - 1) * tl->n_fields)) {
            memcpy(io->tel_payload + (i - 1) * tl->size, p, n);
            io->has_tel[i - 1] = 1;
            taken->flags[taken->n++] = &io->has_tel[i - 1];
            return 0;
        }
    } else if (!io->prev_seen && !io->has_tel_prev &&
               decode(tl, p, n, (uint32_t)(k - 1), io->tel_prev)) {
        memcpy(io->tel_prev_payload, p, n);
        io->has_tel_prev = 1;
        taken->flags[taken->n++] = &io->has_tel_prev;
        return 0;
    }
    return -1;
}

static void untake(taken_t *taken)
{
    int j;
    for (j = 0; j < taken->n; j++)
        *taken->flags[j] = 0;
    taken->n = 0;
}

/* `sil`: the core's output buffer, replies in order; 1 when they were the answer to k and its
 * telemetry, else the whole buffer stays in io->reply for the Python path (-1). */
static int exchange_core(const lane_t *L, lane_io_t *io, const uint8_t *sent, int64_t k,
                         double *act)
{
    size_t out_len = 0, at = 0;
    int answered = 0, rc;
    taken_t taken = {{0, 0}, 0};
    io->has_tel[k - io->k0] = 0;
    rc = L->core_step(L->core, sent, (size_t)L->sensors.size, io->reply, (size_t)L->reply_cap,
                      &out_len);
    io->core_rc = rc;
    io->reply_len = rc < 0 ? 0 : (int64_t)out_len;
    if (rc < 0)
        return -1;
    while (at + 2 <= out_len) {
        size_t n = (size_t)(io->reply[at] | io->reply[at + 1] << 8);
        int r;
        if (at + 2 + n > out_len)
            break;
        r = accept(L, io, io->reply + at + 2, n, k, act, &taken);
        if (r < 0 || (r == 1 && answered))
            break;
        answered |= r == 1;
        at += 2 + n;
    }
    if (answered && at == out_len)
        return 1;
    untake(&taken);
    return -1;
}

static int put_reply(lane_io_t *io, const uint8_t *p, size_t n)
{
    if (io->reply_len + 2 + (int64_t)n > LANE_REPLY_CAP)
        return 0;
    io->reply[io->reply_len] = (uint8_t)n;
    io->reply[io->reply_len + 1] = (uint8_t)(n >> 8);
    memcpy(io->reply + io->reply_len + 2, p, n);
    io->reply_len += 2 + (int64_t)n;
    return 1;
}

/* The first whole, valid packet in carry: its payload (length; 0 none yet), or -1 for what the
 * Python decoder must judge (an empty, oversized or damaged packet). */
static int next_packet(const lane_t *L, lane_io_t *io, uint8_t *payload, size_t *used)
{
    uint8_t raw[BRP_MAX_ENCODED];
    const uint8_t *z = memchr(io->carry, 0, (size_t)io->carry_len);
    size_t len;
    int m;
    if (!z)
        return io->carry_len > (int64_t)BRP_MAX_ENCODED ? -1 : 0;
    len = (size_t)(z - io->carry);
    if (len == 0 || len > BRP_MAX_ENCODED)
        return -1;
    m = brp_cobs_decode(io->carry, len, raw, sizeof raw);
    if (m < (int)(BRP_FRAME_HEADER + BRP_CRC_SIZE) || m > (int)(BRP_MAX_PAYLOAD + BRP_CRC_SIZE) ||
        brp_crc16(raw, (size_t)m) != 0 || raw[0] != (uint8_t)L->version)
        return -1;
    memcpy(payload, raw, (size_t)m - BRP_CRC_SIZE);
    *used = len + 1;
    return m - (int)BRP_CRC_SIZE;
}

static void drop_carry(lane_io_t *io, size_t n)
{
    memmove(io->carry, io->carry + n, (size_t)io->carry_len - n);
    io->carry_len -= (int64_t)n;
}

/* `process`: the sensor payload as a packet on the pty, then packets until the answer to k.
 * 1 on the answer (what followed it stays in carry); -1 hands the frame back: every payload of
 * this frame in io->reply, the bytes after them in carry (the Python path's decoder takes them). */
static int exchange_fd(const lane_t *L, lane_io_t *io, const uint8_t *sent, int64_t k,
                       double *act)
{
    uint8_t packet[BRP_MAX_PACKET], payload[BRP_MAX_PAYLOAD + BRP_CRC_SIZE];
    int len = brp_packet_encode(sent, (size_t)L->sensors.size, packet, sizeof packet), off = 0;
    double deadline = now_s() + L->wait_ms * 1e-3;
    taken_t taken = {{0, 0}, 0};
    int64_t packets = 0;
    io->has_tel[k - io->k0] = 0;
    io->reply_len = 0;
    io->core_rc = 0;
    if (len < 0)
        return -1;
    while (off < len) {   /* a frame is far below the pty's buffer: one write, as a rule */
        ssize_t w = write(L->fd, packet + off, (size_t)(len - off));
        if (w > 0) {
            off += (int)w;
            continue;
        }
        if (w < 0 && errno != EAGAIN && errno != EINTR)
            return -1;   /* not sent whole: the Python path's write says why */
        {
            struct pollfd pw = {L->fd, POLLOUT, 0};
            poll(&pw, 1, 10);
        }
    }
    io->bytes_out += len;
    for (;;) {
        size_t used = 0;
        int n = next_packet(L, io, payload, &used), r;
        if (n > 0) {
            r = accept(L, io, payload, (size_t)n, k, act, &taken);
            if (!put_reply(io, payload, (size_t)n))
                r = -1;
            else
                drop_carry(io, used);
            if (r < 0)
                break;
            packets++;
            if (r == 1) {
                io->packets_in += packets;
                return 1;
            }
            continue;
        }
        if (n < 0)
            break;
        {
            struct pollfd pr = {L->fd, POLLIN, 0};
            double left = deadline - now_s();
            ssize_t got;
            if (left <= 0 || poll(&pr, 1, (int)(left * 1e3) + 1) <= 0)
                break;   /* no answer yet: the Python path waits on, as patient as ever */
            got = read(L->fd, io->carry + io->carry_len, (size_t)(LANE_CARRY_CAP - io->carry_len));
            if (got <= 0)
                break;   /* gone, or a hang-up: the Python path's read reports it */
            io->carry_len += got;
            io->bytes_in += got;
        }
    }
    untake(&taken);
    return -1;
}

size_t lane_sizeof(void) { return sizeof(lane_t); }
size_t lane_io_sizeof(void) { return sizeof(lane_io_t); }

int lane_run(const lane_t *L, lane_io_t *io)
{
    int64_t k;
    io->k_done = io->k_from;
    for (k = io->k_from; k < io->k_end; k++) {
        int64_t i = k - io->k0, counts[LANE_MAX_FIELDS], *wire = io->wire + i * L->sensors.n_fields;
        double t = (double)k * L->frame_dt, u[LANE_MAX_INPUTS], *truth = io->truth + i * L->n_out;
        double *act = io->act + i * L->actuators.n_fields, t0, t2;
        uint8_t *sent = io->sent + i * L->sensors.size;
        int32_t m, j, rc, got, nu = 0;
        bool event, terminate, early;
        double last;
        if (!read_outputs(L, truth))
            return LANE_PYTHON;   /* the Python path raises the plant's error */
        for (m = 0; m < L->n_models; m++) {
            int given = model_inputs(&L->models[m], truth, t, u + nu);
            if (given < 0)
                return LANE_PYTHON;
            nu += given;
        }
        if (nu != L->n_u || !within_limit(L, u))
            return LANE_PYTHON;   /* before the noise: the general path draws its own way */
        if (io->noise_next >= io->noise_rows)
            return LANE_NOISE;
        if (!sensor_counts(L, u, io->noise + io->noise_next * L->n_sig, io->tol, io->top, counts))
            return LANE_PYTHON;
        for (j = 0; j < L->sensors.n_fields; j++) {
            int32_t s = L->wire_src[j];
            wire[j] = s >= 0 ? counts[s]
                      : s == -1 ? (int64_t)((uint32_t)(int64_t)llrint(t * 1e6))
                                : (int64_t)(uint32_t)k;
        }
        t0 = now_s();
        if (!encode(&L->sensors, wire, sent))
            return LANE_PYTHON;
        io->noise_next++;
        /* -- from here the frame is the firmware's: it is finished here or handed back -- */
        got = L->fd < 0 ? exchange_core(L, io, sent, k, act) : exchange_fd(L, io, sent, k, act);
        t2 = now_s();
        io->k_done = k;
        if (got != 1)
            return LANE_REPLIED;
        io->latency[i] = t2 - t0;
        if (!write_inputs(L, act))
            return LANE_REPLIED;   /* the Python path sets them again and raises the error */
        rc = L->do_step(L->inst, io->plant_time, L->frame_dt, true, &event, &terminate, &early,
                        &last);
        if (rc > 1 || terminate) {
            io->status = rc > 1 ? rc : -1;
            io->k_done = k;
            return LANE_STEP_FAIL;
        }
        io->plant_time += L->frame_dt;
        io->k_done = k + 1;
    }
    return LANE_DONE;
}

/* lane_run on a thread of its own: lane_start begins it (0, or pthread_create's error: then
 * nothing runs), lane_join waits for it and returns lane_run's code. Between the two the caller
 * touches neither L's plant and core nor io. */
typedef struct {
    pthread_t thread;
    const lane_t *L;
    lane_io_t *io;
    int rc;
} lane_async_t;

size_t lane_async_sizeof(void) { return sizeof(lane_async_t); }

static void *lane_thread(void *arg)
{
    lane_async_t *a = arg;
    a->rc = lane_run(a->L, a->io);
    return NULL;
}

int lane_start(lane_async_t *a, const lane_t *L, lane_io_t *io)
{
    sigset_t all, old;
    int rc;
    a->L = L;
    a->io = io;
    a->rc = -1;
    /* the thread blocks every signal (it inherits the mask): they stay the main thread's, where
     * Python handles them, and the lane's poll on a pty is not cut short by one */
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    rc = pthread_create(&a->thread, NULL, lane_thread, a);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    return rc;
}

int lane_join(lane_async_t *a)
{
    pthread_join(a->thread, NULL);
    return a->rc;
}
