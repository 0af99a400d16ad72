/* Randomised driver for the plant's FMI 2.0 co-simulation interface, built with
 * -fsanitize=address,undefined by tests/test_fmu_sanitizers.py (linked directly against the C
 * sources, no FMU unzipping).
 *
 *   fuzz_driver SEED RUNS [-v]
 *
 * Each run instantiates (or resets) the plant, sets random parameters (mostly valid, sometimes
 * extreme, sometimes invalid), random initial inputs, initialises, then steps with random inputs,
 * random step sizes, FMU-state save/restore/(de)serialisation and, now and then, a deliberately bad
 * call. It checks what the plant promises:
 *   - a refused value or call returns fmi2Error and logs a message (naming the variable for a value);
 *   - after any error, further calls (doStep, setters, init) are refused until reset or a restored
 *     FMU state;
 *   - every Real output is finite after every call that returned fmi2OK, and after a numerical
 *     failure too;
 *   - a restored (and a deserialised) state continues bit-identically.
 * Prints a summary line "fuzz: ..." and exits 0 when every check held, 1 otherwise (the sanitizers
 * abort on their own findings). */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant_vars.h"

/* ---------------------------------------------------------------- allocation counting
 * Linked with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc: every allocation made by the plant's
 * sources (and this driver) is counted, so doStep can be checked to allocate nothing. */
static long n_alloc = 0;
#ifdef COUNT_ALLOC
void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t size);
void *__real_realloc(void *p, size_t n);
void *__wrap_malloc(size_t n) { n_alloc++; return __real_malloc(n); }
void *__wrap_calloc(size_t n, size_t size) { n_alloc++; return __real_calloc(n, size); }
void *__wrap_realloc(void *p, size_t n) { n_alloc++; return __real_realloc(p, n); }
#endif

/* ---------------------------------------------------------------- deterministic PRNG (xorshift) */
static uint64_t rng = 88172645463325252ull;
static uint64_t next_u64(void) {
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}
static double unif(void) { return (double)(next_u64() >> 11) * 0x1.0p-53; }
static double urange(double a, double b) { return a + (b - a) * unif(); }
static int chance(double p) { return unif() < p; }

/* ---------------------------------------------------------------- logging and checks */
static int verbose = 0;
static char last_msg[1024];
static long n_messages = 0, n_error_messages = 0;
static int cur_run = -1;
static long cur_step = -1;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)name;
    /* the plant passes plain text ('%' neutralised): no formatting needed */
    snprintf(last_msg, sizeof last_msg, "%s", message ? message : "");
    n_messages++;
    if (status == fmi2Error) n_error_messages++;
    if (verbose) fprintf(stderr, "[%d] %s: %s\n", (int)status, category ? category : "", last_msg);
}

static void fail(const char *fmt, ...) {
    va_list ap;
    fprintf(stderr, "FAIL (run %d, step %ld): ", cur_run, cur_step);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\n  last FMU message: %s\n", last_msg);
    exit(1);
}

static void *cb_alloc(size_t n, size_t size) { return calloc(n, size); }
static void cb_free(void *p) { free(p); }

/* ---------------------------------------------------------------- variables from plant_vars.h */
static fmi2ValueReference out_real[PLANT_NUM_VR], out_bool[PLANT_NUM_VR];
static size_t n_out_real = 0, n_out_bool = 0;

static void collect_outputs(void) {
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++) {
        if (PLANT_VARS[vr].causality != PV_OUTPUT) continue;
        if (PLANT_VARS[vr].type == PV_FLOAT64) out_real[n_out_real++] = vr;
        else out_bool[n_out_bool++] = vr;
    }
}

static int in_bounds(const PlantVarInfo *vi, double x) {
    if (!isfinite(x)) return 0;
    if (!vi->bounded) return 1;
    if (vi->lo_excl ? !(x > vi->lo) : !(x >= vi->lo)) return 0;
    if (vi->hi_excl ? !(x < vi->hi) : !(x <= vi->hi)) return 0;
    return 1;
}

/* A value the plant must accept: near the default (a decade either way), sometimes far out. */
static double random_valid(const PlantVarInfo *vi, double def) {
    double x;
    if (strcmp(vi->name, "h_internal") == 0) return urange(0.05e-3, 1e-3);  /* keeps runs short */
    if (vi->bounded && isfinite(vi->hi) && chance(0.04))  /* the range's far end: no overflow */
        return vi->hi_excl ? vi->hi * (1.0 - 1e-12) : vi->hi;
    if (def > 0.0) {
        x = def * pow(10.0, chance(0.05) ? urange(-8.0, 8.0) : urange(-1.0, 1.0));
    } else if (vi->bounded && vi->lo == 0.0) {
        x = chance(0.5) ? 0.0 : urange(0.0, 5.0);
    } else {
        x = urange(-3.2, 3.2);
    }
    if (!in_bounds(vi, x)) x = in_bounds(vi, def) ? def : vi->lo + 1.0;
    return x;
}

/* A value the plant must refuse. */
static double random_invalid(const PlantVarInfo *vi) {
    const int k = (int)(next_u64() % 5);
    if (k == 0) return NAN;
    if (k == 1) return INFINITY;
    if (k == 2) return -INFINITY;
    if (vi->bounded && isfinite(vi->lo)) return vi->lo_excl ? vi->lo : vi->lo - 1.0 - fabs(vi->lo);
    if (vi->bounded && isfinite(vi->hi)) return vi->hi_excl ? vi->hi : vi->hi + 1.0 + fabs(vi->hi);
    return NAN;
}

/* ---------------------------------------------------------------- helpers */
static long n_steps = 0, n_refused_values = 0, n_refused_calls = 0, n_refused_init = 0;
static long n_numerical = 0, n_restores = 0, n_serialised = 0, n_events = 0, n_runs_ok = 0;
static long n_caught = 0, n_detached = 0, n_collided = 0, n_stuck = 0;

static void check_outputs_finite(fmi2Component c, const char *when) {
    fmi2Real y[PLANT_NUM_VR];
    /* getters stay allowed in the error state (values for inspection), so this always works */
    if (fmi2GetReal(c, out_real, n_out_real, y) != fmi2OK) fail("fmi2GetReal failed %s", when);
    for (size_t i = 0; i < n_out_real; i++)
        if (!isfinite(y[i]))
            fail("output %s = %g is not finite %s", PLANT_VARS[out_real[i]].name, y[i], when);
    fmi2Boolean b[PLANT_NUM_VR];
    if (fmi2GetBoolean(c, out_bool, n_out_bool, b) != fmi2OK) fail("fmi2GetBoolean failed %s", when);
}

static void expect_error_state(fmi2Component c, double t) {
    /* after an error: stepping and setting are refused */
    if (fmi2DoStep(c, t, 1e-3, fmi2True) != fmi2Error) fail("doStep accepted in the error state");
    if (!strstr(last_msg, "error state")) fail("error-state refusal does not say so");
    const fmi2ValueReference vr = VR_motor_duty;
    const fmi2Real u = 0.1;
    if (fmi2SetReal(c, &vr, 1, &u) != fmi2Error) fail("fmi2SetReal accepted in the error state");
}

static void set_bool(fmi2Component c, fmi2ValueReference vr, int on) {
    const fmi2Boolean b = on ? fmi2True : fmi2False;
    if (fmi2SetBoolean(c, &vr, 1, &b) != fmi2OK) fail("fmi2SetBoolean(%u) refused", vr);
}

static void random_inputs(fmi2Component c) {
    const fmi2ValueReference vr = VR_motor_duty;
    const fmi2Real u = chance(0.1) ? urange(-3.0, 3.0) : urange(-1.0, 1.0);
    if (fmi2SetReal(c, &vr, 1, &u) != fmi2OK) fail("motor_duty = %g refused", u);
    set_bool(c, VR_motor_enable, chance(0.7));
    set_bool(c, VR_gripper_cmd, chance(0.4));
    set_bool(c, VR_gripperA_cmd, chance(0.9));
}

static double get_real(fmi2Component c, fmi2ValueReference vr) {
    fmi2Real x;
    if (fmi2GetReal(c, &vr, 1, &x) != fmi2OK) fail("get %s", PLANT_VARS[vr].name);
    return x;
}

static void set_real(fmi2Component c, fmi2ValueReference vr, double x) {
    if (fmi2SetReal(c, &vr, 1, &x) != fmi2OK) fail("valid %s = %.17g refused", PLANT_VARS[vr].name, x);
}

/* Mostly satisfy the cross-variable rules, so that most runs get past initialisation. */
static void consistent_geometry(fmi2Component c) {
    set_real(c, VR_lc1, get_real(c, VR_l1) * urange(0.05, 1.0));
    set_real(c, VR_lc2, get_real(c, VR_l2) * urange(0.05, 1.0));
    set_real(c, VR_I_cont, get_real(c, VR_I_peak) * urange(0.05, 1.0));
    set_real(c, VR_d_line, get_real(c, VR_jaw_opening) * urange(0.05, 0.95));
}

/* Start with gripper B's jaw on the line (two-link inverse kinematics), often closed on it:
 * exercises catch, the caught chain and hand-overs. */
static void pose_at_line(fmi2Component c) {
    const double l1 = get_real(c, VR_l1), l2 = get_real(c, VR_l2), ly = get_real(c, VR_line_y);
    const double x = urange(-1.0, 1.0) * (l1 + l2), y = ly * cos(get_real(c, VR_line_slope));
    const double D = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    if (!(fabs(D) <= 1.0)) return;
    const double th2 = (chance(0.5) ? 1.0 : -1.0) * acos(D);
    const double th1 = atan2(x, -y) - atan2(l2 * sin(th2), l1 + l2 * cos(th2));
    set_real(c, VR_theta1_0, th1);
    set_real(c, VR_theta2_0, th2);
    set_real(c, VR_line_slope, 0.0);
    if (chance(0.6)) set_bool(c, VR_gripper_cmd, 1);
}

/* ---------------------------------------------------------------- one run */
typedef struct { fmi2FMUstate st; double t; int valid; } Saved;

static long n_corrupt = 0, n_corrupt_refused = 0;

/* A serialised state with a few random bytes changed: refused naming a field, or (when the
 * change happens to give another possible state, or hits padding) accepted, and then it must
 * step without memory errors and keep its outputs finite. */
static void corrupt_state(fmi2Component c, const fmi2Byte *good, size_t n, double t) {
    fmi2Byte *bad = malloc(n);
    if (!bad) fail("out of memory");
    memcpy(bad, good, n);
    const int flips = 1 + (int)(next_u64() % 4);
    for (int i = 0; i < flips; i++) bad[next_u64() % n] = (fmi2Byte)(next_u64() & 0xFF);
    fmi2FMUstate st = NULL;
    n_corrupt++;
    if (fmi2DeSerializeFMUstate(c, bad, n, &st) != fmi2OK) {
        if (!strstr(last_msg, "invalid FMU state") && !strstr(last_msg, "deserialize"))
            fail("a corrupted state was refused without saying why: %s", last_msg);
        n_corrupt_refused++;
    } else {
        if (fmi2SetFMUstate(c, st) != fmi2OK) fail("a deserialised state was refused by set");
        for (int i = 0; i < 5; i++)
            if (fmi2DoStep(c, t + i * 1e-3, 1e-3, fmi2True) != fmi2OK) break;
        /* outputs finite, or refused (a stale pre-initialisation state whose parameters now
         * break a cross-variable rule is refused when the outputs are first computed) */
        fmi2Real y[PLANT_NUM_VR];
        if (fmi2GetReal(c, out_real, n_out_real, y) == fmi2OK) {
            for (size_t i = 0; i < n_out_real; i++)
                if (!isfinite(y[i])) fail("output %s = %g is not finite after a corrupted state",
                                          PLANT_VARS[out_real[i]].name, y[i]);
        } else if (!strstr(last_msg, "invalid parameters")) {
            fail("outputs of an accepted corrupted state: %s", last_msg);
        }
        if (fmi2FreeFMUstate(c, &st) != fmi2OK) fail("free FMU state");
    }
    free(bad);
}

static void do_run(fmi2Component c, int run) {
    cur_run = run;
    cur_step = -1;
    if (fmi2Reset(c) != fmi2OK) fail("reset failed");
    /* parameters */
    const int poison = chance(0.12);
    for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++) {
        const PlantVarInfo *vi = &PLANT_VARS[vr];
        if (vi->causality != PV_PARAMETER) continue;
        if (vi->type == PV_BOOLEAN) {
            if (chance(0.15)) set_bool(c, vr, 1);
            continue;
        }
        if (!chance(0.4)) continue;
        fmi2Real def;
        if (fmi2GetReal(c, &vr, 1, &def) != fmi2OK) fail("get default of %s", vi->name);
        const fmi2Real x = random_valid(vi, def);
        if (fmi2SetReal(c, &vr, 1, &x) != fmi2OK) fail("valid %s = %.17g refused", vi->name, x);
    }
    if (chance(0.85)) consistent_geometry(c);
    if (chance(0.3)) random_inputs(c);
    if (chance(0.3)) pose_at_line(c);
    if (poison) {
        unsigned vr;
        do vr = 1 + (unsigned)(next_u64() % (PLANT_NUM_VR - 1));
        while (PLANT_VARS[vr].type != PV_FLOAT64 || PLANT_VARS[vr].causality == PV_OUTPUT);
        const fmi2Real x = random_invalid(&PLANT_VARS[vr]);
        if (in_bounds(&PLANT_VARS[vr], x)) return;  /* an unbounded variable: nothing to refuse */
        if (fmi2SetReal(c, &vr, 1, &x) != fmi2Error)
            fail("invalid %s = %g accepted", PLANT_VARS[vr].name, x);
        if (!strstr(last_msg, PLANT_VARS[vr].name))
            fail("refusal of %s does not name it", PLANT_VARS[vr].name);
        n_refused_values++;
        if (fmi2EnterInitializationMode(c) != fmi2Error) fail("init accepted in the error state");
        return;
    }
    const double t0 = chance(0.5) ? 0.0 : urange(-10.0, 10.0);
    if (fmi2SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0) != fmi2OK) fail("setup");
    if (fmi2EnterInitializationMode(c) != fmi2OK) fail("enter init");
    if (chance(0.3)) random_inputs(c);
    if (fmi2ExitInitializationMode(c) != fmi2OK) {
        /* a cross-variable rule (lc1 <= l1, ...) refused the parameter set */
        if (!strstr(last_msg, "invalid parameters")) fail("init refused without saying why");
        n_refused_init++;
        expect_error_state(c, t0);
        return;
    }
    check_outputs_finite(c, "after initialisation");

    Saved saved = {NULL, 0.0, 0};
    double t = t0;
    const long steps = 200 + (long)(next_u64() % 1800);
    for (long k = 0; k < steps; k++) {
        cur_step = k;
        if (chance(0.02)) random_inputs(c);
        if (chance(0.003)) {
            /* a bad call: refused, and the instance then stays in the error state */
            const int kind = (int)(next_u64() % 5);
            double tt = t, hh = 1e-3;
            if (kind == 0) tt = t - 0.5;
            else if (kind == 1) hh = 0.0;
            else if (kind == 2) hh = -1e-3;
            else if (kind == 3) hh = NAN;
            else hh = 1e9;
            if (fmi2DoStep(c, tt, hh, fmi2True) != fmi2Error)
                fail("bad doStep (t = %g, h = %g) accepted", tt, hh);
            n_refused_calls++;
            check_outputs_finite(c, "after a refused doStep");
            expect_error_state(c, t);
            if (!saved.valid || chance(0.3)) break;
            if (fmi2SetFMUstate(c, saved.st) != fmi2OK) fail("restoring a saved state");
            t = saved.t;
            n_restores++;
            continue;
        }
        if (chance(0.01)) {
            if (fmi2GetFMUstate(c, &saved.st) != fmi2OK) fail("get FMU state");
            saved.t = t;
            saved.valid = 1;
            if (chance(0.5)) {
                /* serialise, deserialise into a fresh state, and check both continue alike */
                size_t n = 0;
                if (fmi2SerializedFMUstateSize(c, saved.st, &n) != fmi2OK || n == 0)
                    fail("serialised size");
                fmi2Byte *buf = malloc(n);
                if (!buf) fail("out of memory");
                if (fmi2SerializeFMUstate(c, saved.st, buf, n) != fmi2OK) fail("serialise");
                fmi2FMUstate copy = NULL;
                if (fmi2DeSerializeFMUstate(c, buf, n, &copy) != fmi2OK) fail("deserialise");
                fmi2Real ya[PLANT_NUM_VR], yb[PLANT_NUM_VR];
                const int nstep = 1 + (int)(next_u64() % 20);
                int ok = 1;
                for (int i = 0; i < nstep && ok; i++) ok = fmi2DoStep(c, t + i * 1e-3, 1e-3, fmi2True) == fmi2OK;
                if (ok) {
                    if (fmi2GetReal(c, out_real, n_out_real, ya) != fmi2OK) fail("get");
                    if (fmi2SetFMUstate(c, copy) != fmi2OK) fail("set deserialised state");
                    for (int i = 0; i < nstep; i++)
                        if (fmi2DoStep(c, t + i * 1e-3, 1e-3, fmi2True) != fmi2OK)
                            fail("deserialised state does not continue like the original");
                    if (fmi2GetReal(c, out_real, n_out_real, yb) != fmi2OK) fail("get");
                    if (memcmp(ya, yb, n_out_real * sizeof ya[0]) != 0)
                        fail("deserialised state continued differently");
                    n_serialised++;
                }
                if (fmi2FreeFMUstate(c, &copy) != fmi2OK || copy) fail("free FMU state");
                corrupt_state(c, buf, n, t);
                free(buf);
                if (fmi2SetFMUstate(c, saved.st) != fmi2OK) fail("restore after serialising");
            }
        }
        double h = 1e-3;
        if (chance(0.1)) h = pow(10.0, urange(-6.0, -1.3));
        const long alloc_before = n_alloc;
        const fmi2Status st = fmi2DoStep(c, t, h, fmi2True);
        if (n_alloc != alloc_before) fail("doStep allocated memory (%ld calls)", n_alloc - alloc_before);
        n_steps++;
        if (st != fmi2OK) {
            /* a numerical failure (singular or overflowing dynamics with extreme parameters):
             * refused cleanly, outputs finite, the instance in the error state */
            if (st != fmi2Error) fail("doStep returned status %d", (int)st);
            if (!strstr(last_msg, "numerical failure") && !strstr(last_msg, "sub-steps"))
                fail("unexpected doStep error");
            n_numerical++;
            if (getenv("FUZZ_DUMP")) {
                fprintf(stderr, "numerical failure at run %d step %ld h %g: %s\n", run, k, h, last_msg);
                for (unsigned vr = 1; vr < PLANT_NUM_VR; vr++)
                    if (PLANT_VARS[vr].causality != PV_OUTPUT && PLANT_VARS[vr].type == PV_FLOAT64)
                        fprintf(stderr, "  %s=%.6g", PLANT_VARS[vr].name, get_real(c, vr));
                fprintf(stderr, "\n");
            }
            check_outputs_finite(c, "after a numerical failure");
            expect_error_state(c, t + h);
            break;
        }
        t += h;
        check_outputs_finite(c, "after doStep");
        if (k % 25 == 0) {
            fmi2Boolean b[PLANT_NUM_VR];
            fmi2GetBoolean(c, out_bool, n_out_bool, b);
            for (size_t i = 0; i < n_out_bool; i++) {
                const unsigned vr = out_bool[i];
                if (!b[i]) continue;
                if (vr == VR_caught) n_caught++;
                if (vr == VR_detached) n_detached++;
                if (vr == VR_collided) n_collided++;
                if (vr == VR_stuck1 || (vr == VR_stuck2)) n_stuck++;
            }
        }
        if (k == steps - 1) n_runs_ok++;
    }
    if (saved.st) fmi2FreeFMUstate(c, &saved.st);
    if (chance(0.5)) fmi2Terminate(c);
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s SEED RUNS [-v]\n", argv[0]);
        return 2;
    }
    rng ^= strtoull(argv[1], NULL, 10) * 0x9E3779B97F4A7C15ull;
    if (rng == 0) rng = 1;
    const int runs = atoi(argv[2]);
    verbose = argc > 3 && strcmp(argv[3], "-v") == 0;
    collect_outputs();
    fmi2CallbackFunctions cb = {logger, cb_alloc, cb_free, NULL, NULL};
    fmi2Component c = NULL, other = NULL;
    for (int run = 0; run < runs; run++) {
        if (!c || chance(0.1)) {  /* sometimes a fresh instance, sometimes two alive at once */
            if (c && chance(0.5)) {
                if (other) fmi2FreeInstance(other);
                other = c;
            } else if (c) {
                fmi2FreeInstance(c);
            }
            c = fmi2Instantiate("fuzz", fmi2CoSimulation, PLANT_TOKEN_FMI2, "", &cb, fmi2False,
                                chance(0.5) ? fmi2True : fmi2False);
            if (!c) fail("instantiate failed");
        }
        do_run(c, run);
        if (other && chance(0.3)) do_run(other, run);
    }
    if (c) fmi2FreeInstance(c);
    if (other) fmi2FreeInstance(other);
    if (fmi2Instantiate("bad", fmi2CoSimulation, "{not-the-token}", "", &cb, fmi2False, fmi2False))
        fail("instantiated with a wrong GUID");
#ifdef COUNT_ALLOC
    /* the wrapping works: FMU states and instances are counted */
    if (n_alloc == 0) fail("allocation counting is not active");
#endif
    printf("fuzz: allocs=%ld runs=%d steps=%ld ok_runs=%ld refused_values=%ld refused_calls=%ld "
           "refused_init=%ld numerical_failures=%ld restores=%ld serialised=%ld caught=%ld "
           "detached=%ld collided=%ld stuck=%ld messages=%ld errors=%ld corrupted=%ld "
           "corrupted_refused=%ld nan=0\n",
           n_alloc, runs, n_steps, n_runs_ok, n_refused_values, n_refused_calls, n_refused_init,
           n_numerical, n_restores, n_serialised, n_caught, n_detached, n_collided, n_stuck,
           n_messages, n_error_messages, n_corrupt, n_corrupt_refused);
    (void)n_events;
    return 0;
}
