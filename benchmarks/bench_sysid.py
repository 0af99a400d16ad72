"""Benchmark: fitting a 60 s, 100 Hz single-pendulum release (Coulomb + viscous pivot friction).

The bench's grey-box fit (the plant FMU as the model, one instance reset between candidates,
40 ms communication step read between samples as Hermite splines through the plant's rates,
4 ms internal RK4: the settings `bench sysid pendulum-release` uses) against the naive way: the same equations as a
Python right-hand side under scipy's solve_ivp (RK45, rtol 1e-8) inside the same least-squares
loop, on the same data, in the same process (2 interleaved rounds, best of each). Prints times, their ratio and both
estimates.

    .venv/bin/python benchmarks/bench_sysid.py
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.sysid import pendulum_release as pr  # noqa: E402
from bench.sysid.simulators import (RELEASE_H_INTERNAL, NaiveSingleLinkSimulator,  # noqa: E402
                                    PlantSimulator, release_step)

TRUTH = {"Fc1": 0.105, "fv1": 0.05}
ROUNDS = 2


def timed_fit(sim, t, theta, base):
    t0 = time.perf_counter()
    prob, res = pr.fit_model(sim, base, t, theta, "coulomb_viscous", n_starts=1, seed=0)
    return time.perf_counter() - t0, res


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        print("simulating a 60 s release at 100 Hz on the plant (pot model, seed 1) ...", flush=True)
        info = pr.simulate(Path(d), seed=1, theta0_deg=30.0, duration=60.0, truth=TRUTH)
        log = pr.read(info["log"])
    t, theta, _ = pr._trimmed(log)
    base = pr.single_link_parameters()
    makers = (("plant FMU (bench)", lambda: PlantSimulator(step=release_step(0.01),
                                                           h_internal=RELEASE_H_INTERNAL)),
              ("solve_ivp in the loop (naive)", lambda: NaiveSingleLinkSimulator(step=0.01)))
    best: dict = {}
    # interleaved rounds, best of each: the machine is shared, a round can be slowed by others
    for rnd in range(ROUNDS):
        for label, make in makers:
            print(f"round {rnd + 1}/{ROUNDS}: fitting with {label} ...", flush=True)
            sim = make()
            secs, res = timed_fit(sim, t, theta, base)
            sim.close()
            if label not in best or secs < best[label][0]:
                best[label] = (secs, sim.runs, res)
    rows = [(label, *best[label]) for label, _ in makers]
    print()
    print(f"{'model':<32} {'time [s]':>9} {'sims':>6} {'ms/sim':>8} {'Fc1':>18} {'fv1':>18} "
          f"{'RMS [deg]':>10}")
    for label, secs, runs, res in rows:
        v, s = res.values, res.sigmas
        rms = math.degrees(math.sqrt(2 * res.cost / res.n_obs) * pr.sensing.pot_sigma_rad())
        print(f"{label:<32} {secs:>9.2f} {runs:>6d} {1e3 * secs / runs:>8.1f} "
              f"{v['Fc1']:>9.5f} ± {s['Fc1']:.1e} {v['fv1']:>9.5f} ± {s['fv1']:.1e} {rms:>10.4f}")
    (_, fast, fast_runs, _), (_, slow, slow_runs, _) = rows
    print()
    print(f"truth: Fc1 = {TRUTH['Fc1']}, fv1 = {TRUTH['fv1']}; {len(t)} samples")
    print(f"speed-up of the bench fit over the naive fit: {slow / fast:.2f}x "
          f"(per simulation: {(slow / slow_runs) / (fast / fast_runs):.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
