/* benchmarks/bench_plant.py's timer: 10 ms doSteps of an FMI 3.0 instance called from C, as the
 * loop's native lane calls them (firmware/lane/bench_lane.c), each timed alone; the motor's duty
 * is set before each step, outside its timing. Built by the benchmark (gcc -O2 -shared). */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

typedef int (*do_step_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*set_f64_t)(void *, const uint32_t *, size_t, const double *, size_t);

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

/* n steps of h from *t (advanced as the Python facade advances it): duty[k] set, then step k
 * timed into us[k]. Returns the steps done; a status above warning, or the FMU asking to end,
 * stops it. */
int timed_steps(void *inst, do_step_t step, set_f64_t set, uint32_t vr, const double *duty, int n,
                double *t, double h, double *us)
{
    bool event, terminate, early;
    double last;
    for (int k = 0; k < n; k++) {
        if (set(inst, &vr, 1, &duty[k], 1) > 1)
            return k;
        const double t0 = now_us();
        const int rc = step(inst, *t, h, true, &event, &terminate, &early, &last);
        us[k] = now_us() - t0;
        if (rc > 1 || terminate)
            return k;
        *t += h;
    }
    return n;
}
