"""Benchmark: the damper swing by direct collocation (casadi + IPOPT) against single shooting.

The baseline is the dissertation's method (ROBOT.md §9): piecewise-linear torque knots, the swing
simulated from the start pose (RK4 through the same model), cost ∫τ² and every constraint on the
simulated samples, scipy's SLSQP with finite-difference gradients, started from zero torque. Both
solve the same problem: the damper phase 1 with the swing time and catch distance fixed to the
collocation's free optimum (single shooting cannot free them cheaply), the same start pose and the
same limits. The collocation is also timed on its own full task (time and catch distance free,
coarse grid then the 10 ms grid). Every torque profile is then fed open-loop into the plant FMU
and the free jaw's miss at the swing's end is reported.

    .venv/bin/python benchmarks/bench_trajectory.py
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.trajectory import collocation as co  # noqa: E402
from bench.trajectory import openloop, scenarios, shooting, solve  # noqa: E402


def miss(pb, p, t, theta, tau, d):
    grid = np.arange(0.0, t[-1] + 1e-9, 0.01)
    table = {"t": grid, "theta1": np.full_like(grid, theta[0]),
             "theta2": np.full_like(grid, theta[1]), "tau": np.interp(grid, t, tau)}
    res = openloop.run(table, scenarios.effective_parameters(pb, p), pb.on_line(d),
                       pb.overshoot_speed)
    return res.miss


def main() -> int:
    p = scenarios.parameters()
    pb = scenarios.build("damper", p)
    rows = []
    t0 = time.perf_counter()
    full = solve.solve(pb)
    rows.append(("collocation, T and d free (the command's solve)", time.perf_counter() - t0,
                 full.cost, 0.0, full.status, len(full.t) - 1, full))
    T, d = full.T, full.d
    start = (float(full.x[0, 0]), float(full.x[1, 0]))
    fixed = replace(pb, time=T, catch_distance=d, start_pose=start)
    t0 = time.perf_counter()   # one cold solve on the 10 ms grid from the straight guess
    same = co.solve_nlp(fixed, len(full.t) - 1, solve.straight_guess(fixed, T, d), T=T,
                        max_iter=3000)
    rows.append(("collocation, same fixed-T, fixed-d problem", time.perf_counter() - t0,
                 same.cost, 0.0, same.status, len(same.t) - 1, same))
    for knots in (10, 15):
        r = shooting.solve_shooting(pb, T, d, start, knots=knots, dt=0.01, max_iter=300)
        rows.append((f"baseline: single shooting, {knots} linear torque segments, SLSQP",
                     r.seconds, r.cost, r.max_violation, r.message, knots, r))
    print(f"damper phase 1: T = {T:.2f} s, d = {d:.3f} m, plant defaults\n")
    print("| method | solve time (s) | cost ∫τ² (N²m²s) | max constraint violation | "
          "open-loop miss in the FMU (mm) | status |")
    print("|---|---:|---:|---:|---:|---|")
    base = rows[2][1]
    for name, secs, cost, viol, status, _n, r in rows:
        m = miss(pb, p, r.t, start, r.tau, d)
        print(f"| {name} | {secs:.2f} ({secs / base:.2f}x) | {cost:.3f} | {viol:.1e} | "
              f"{m * 1e3:.1f} | {status} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
