/* The brachiating robot plant (ROBOT.md): physics only, no FMI types.
 *
 * Generalised coordinates q = (x, y, theta1, theta2): (x, y) the pivot gripper's position, fixed
 * at the origin while it holds the line. Holding the line, a stuck joint, elbow_locked and the
 * caught closed chain are all "locked coordinates": their accelerations are zero and the
 * constraint forces solved with the dynamics give the line's reaction and the stiction torques.
 */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

#include <stdbool.h>
#include <stddef.h>

#include "plant_vars.h"

#define PLANT_PI 3.14159265358979323846
/* Beyond these the integration has blown up (extreme parameters, a too-long h_internal): treated
 * as a numerical failure before squares of the state overflow into non-finite outputs. */
#define PLANT_SPEED_MAX 1e6     /* rad/s, m/s */
#define PLANT_POSITION_MAX 1e9  /* m, rad */

/* fmin and fmax of numbers (not NaN) inline: libm's are calls (their NaN rules keep the compiler
 * from inlining them); the same results, ties included (both return the second argument). */
static inline double plant_min(double a, double b) { return a < b ? a : b; }
static inline double plant_max(double a, double b) { return a > b ? a : b; }

typedef enum {
    PLANT_MODE_HANG = 0,   /* hanging from one gripper (the double pendulum of ROBOT.md §2) */
    PLANT_MODE_CAUGHT,     /* hanging from both grippers: closed chain, both links fixed */
    PLANT_MODE_FLIGHT,     /* no gripper holds: planar free body of two links and the elbow joint */
    PLANT_MODE_FROZEN      /* state held after a numerical failure; outputs stay finite */
} PlantMode;

enum { PLANT_GRIP_A = 0, PLANT_GRIP_B = 1 };  /* A: end of link 1 (the pivot at start); B: end of link 2 */

/* The chain as seen from its root gripper: link 1 is the link at the root. Rooted at A it is the
 * robot's own parameters; rooted at B (after a hand-over) links 1 and 2 swap. */
typedef struct { double m1, m2, l1, l2, lc1, lc2, I1, I2; double sgn; } PlantGeo;

/* What one evaluation of the dynamics yields besides the accelerations (rooted coordinates). */
typedef struct {
    double acc[4];     /* d2q/dt2 */
    double lamR[2];    /* force of the line on the root gripper (x, y) */
    double lamE[2];    /* force of the line on the end gripper (x, y), caught only */
    double hold[2];    /* torque a stuck joint's stiction must supply (generalised force) */
    double current;    /* motor current, A */
    double torque;     /* motor torque at the elbow, physical sign (increases theta2), N m */
    double power;      /* electrical power drawn, W */
    bool ok;           /* false: singular mass matrix */
} PlantEval;

typedef struct {
    double q[4], v[4]; /* rooted coordinates (x, y) of the root gripper, theta1', theta2' */
    double E_elec;     /* integral of electrical power, J */
    double i2t;        /* controller I2t accumulator, A^2 s, in [0, i2t_max] */
    double grip[2];    /* gripper positions 0 open .. 1 closed (A, B) */
    bool hold[2];      /* gripper holds the line (A, B) */
    bool leaving[2];   /* let go and still at the line: not a collision until clear of it */
    int root;          /* PLANT_GRIP_A or PLANT_GRIP_B: the gripper the chain hangs from */
    double th_offset;  /* rooted at B: physical theta1 = theta1' + theta2' - pi + th_offset */
    PlantGeo geo;
    double time;
    PlantMode mode;
    bool stuck[3];     /* held by static friction: the root gripper's line joint, the elbow (or its
                        * stop), the root gripper along the line (HANG with mu_line > 0 only) */
    bool at_stop;      /* the elbow rests against its mechanical stop (stuck[1] is its lock) */
    bool detached, collided;
    double i_limit;    /* current limit for the present sub-step */
    bool closed;       /* a free jaw has closed to the conductor's width (catch or miss) */
    double close_room; /* catch radius - |jaw centre's distance from the line| at that close */
} PlantState;

typedef void (*PlantEventLogger)(void *ctx, const char *message);

/* The fast path's sin and cos of the rooted angles theta1' and theta1' + theta2': those of a
 * base state (libm's, or carried from the previous base by angle addition), and the states near
 * it from them by angle addition (dyn_trig). Reset on entry to every plant_ call, so that a
 * call's results depend on the state it starts from, never on the calls before; not part of the
 * FMU state. */
typedef struct { double t1, t12, s1, c1, s12, c12; bool valid; } PlantTrig;

/* The hanging pendulum's constant products of the rooted parameters (dyn_evaluate's fast path):
 * M = [[ka + 2 kb cos th2', kd + kb cos th2'], [., kd]], gravity torques g1 sin th1' +
 * g2 sin th12', link moments p1 = m1 lc1 + m2 l1, p2 = m2 lc2, weight gm. Valid for `root`,
 * reset with PlantTrig. */
typedef struct { double ka, kb, kd, g1, g2, p1, p2, gm; int root; bool valid; } PlantHang;

/* What holds over one plant_ call, formed on entry to it (plant_begin; a restored state brings
 * its own parameters): the products of the parameters and inputs that the sub-steps use, each
 * formed with the same operations in the same order as where it is used, so the same bits as
 * forming it there. Not part of the FMU state. */
typedef struct {
    double line_cos, line_sin;  /* of v.p.line_slope */
    double emf_k;       /* k_m N_gear: back-EMF per rad/s of the elbow */
    double torque_k;    /* eta_gear N_gear k_m: elbow torque per A */
    double drive_v;     /* the duty, clamped to [-1, 1], times V_supply */
    double ic2;         /* I_cont^2 */
    double i2t_max;     /* the I2t budget (I_peak^2 - I_cont^2) t_peak */
    double contact_pos, capture_radius;  /* geom_contact_pos, geom_capture_radius */
    double release_dist;  /* a leaving jaw is clear of the line beyond this distance */
    double link_f[2];   /* fraction of link 1 / 2 up to its jaw (the link's part of the line test) */
    double servo_step;  /* gripper travel per sub-step (plant_advance; 0 elsewhere) */
} PlantCall;

/* The fixed (caught) robot's last evaluation on the fast path: its q and v do not move, so while
 * they, its locks and the current limit stay, the next evaluation is this one. Reset with
 * PlantTrig. */
typedef struct {
    double q[4], v[4], i_limit;
    bool stuck[3];
    int root;
    PlantEval e;
    bool valid;
} PlantFixed;

/* The last collision test that found the robot clear, on the fast path: the state it left (the
 * test clears `leaving`) and its room, less an allowance for rounding. While the grippers' holds,
 * positions and `leaving` stay, a state whose every point has moved less than the room from that
 * one is clear too (check_collisions). Reset with PlantTrig. */
typedef struct {
    double q[4], grip[2];
    bool hold[2], leaving[2];
    int root;
    double room;       /* m */
    bool valid;
} PlantClear;

typedef struct {
    PlantValues v;     /* parameters, inputs, outputs (generated from variables.py) */
    PlantState s;
    PlantCall call;
    PlantTrig trig;    /* fast path only (v.p.reference_solver false) */
    PlantHang hang;    /* fast path only */
    PlantFixed fixed;  /* fast path only */
    PlantClear clear;  /* fast path only */
    PlantEventLogger log_event;  /* may be NULL */
    void *log_ctx;
} Plant;

/* Cross-variable parameter rules; per-variable bounds are checked on set from PLANT_VARS.
 * Returns true if fine, else writes a message naming the variable(s) and value(s). */
bool plant_check_parameters(const PlantParams *p, char *msg, size_t n);

/* Initial state from the parameters, outputs computed. */
void plant_initialize(Plant *m, double start_time);

/* After plant_initialize: is the start pose one the robot can be in? A start clamp (start_held)
 * may hold gripper B off the line, but not where B, open as at the release, or link 2 would be
 * through the line or the obstacle. Returns true, else writes a message that starts with
 * PLANT_START_REFUSED. */
#define PLANT_START_REFUSED "impossible start pose"
bool plant_check_start(const Plant *m, char *msg, size_t n);

/* Advance by h (> 0) in equal sub-steps no longer than h_internal. Returns false (state restored
 * to the start of the failing sub-step, mode frozen, msg written) on a numerical failure. */
bool plant_advance(Plant *m, double h, char *msg, size_t n);

/* Is `s` a state the plant can be in with parameters `p` (every field in its range, the mode
 * consistent with the grippers, the rooted geometry that of `p`)? A state read from outside (a
 * deserialised FMU state) is checked before it is used: a bad index would be an out-of-bounds
 * access. Returns true, else writes a message naming the first bad field ("s.root = 7 ..."). */
bool plant_check_state(const PlantParams *p, const PlantState *s, char *msg, size_t n);

/* Recompute the outputs from the present state and inputs. */
void plant_update_outputs(Plant *m);

/* The name of the first Float64 output that is not finite, or NULL when all are. */
const char *plant_nonfinite_output(const Plant *m);

#endif
