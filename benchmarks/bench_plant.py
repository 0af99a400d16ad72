"""Plant steps per second at a 1 ms communication step: the FMU through bench.plant (every input
set and every output read each step) against a pure-numpy RK4 of the same model with the same
internal sub-steps (tests/reference_model.py), in the same process.

    .venv/bin/python benchmarks/bench_plant.py [--rounds N]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from statistics import median
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.plant import Plant, default_fmu_path  # noqa: E402
from tests.reference_model import Model, RK4Plant  # noqa: E402

STEP = 1e-3
START = {"theta1_0": 0.6, "theta2_0": -0.3}


def duty(k: int) -> float:
    return 0.3 * math.sin(2 * math.pi * k * STEP)


class FmuRun:
    """One open plant and its per-step work: all inputs set, one step, all outputs read."""

    def __init__(self, fmi: int, fast: bool):
        self.plant = Plant(default_fmu_path(fmi), step=STEP, parameters=START)
        self.fast, self.k = fast, 0
        self.label = (f"FMU FMI {fmi} via bench.plant, "
                      + ("cached writer/reader" if fast else "set_inputs()/get() dicts"))
        self.n_outputs = len(self.plant.output_names)
        self.n_inputs = len(self.plant.input_names)

    def run(self, n: int) -> float:
        p, names = self.plant, self.plant.output_names
        k0 = self.k
        # every input, each step: the duty varies, the others are held at enabled/defaults
        others = {n: p.variables[n].default() for n in p.input_names if n != "motor_duty"}
        others["motor_enable"] = True
        inputs = ("motor_duty",) + tuple(others)
        rest = tuple(others.values())
        if self.fast:  # the cached paths: one FMI call per type, reused buffers
            writer = p.input_writer(inputs)
            reader, step = p.output_reader(names), p.step
            t0 = time.perf_counter()
            for k in range(k0, k0 + n):
                writer.write((duty(k),) + rest)
                step()
                reader.read()
        else:
            t0 = time.perf_counter()
            for k in range(k0, k0 + n):
                p.set_inputs(dict(others, motor_duty=duty(k)))
                p.step()
                p.get(names)
        self.k += n
        return n / (time.perf_counter() - t0)


class NumpyRun:
    """The reference model's numpy RK4, with the FMU's parameters and sub-step count."""

    label = "numpy RK4 reference model"

    def __init__(self):
        with Plant(default_fmu_path(3)) as p:  # the FMU's defaults, so the same model
            params = dict(p.parameters, **START)
        self.sim = RK4Plant(Model(params), step=STEP)
        self.sim.enable, self.k = True, 0

    def run(self, n: int) -> float:
        sim, k0 = self.sim, self.k
        t0 = time.perf_counter()
        for k in range(k0, k0 + n):
            sim.u = duty(k)
            sim.step()
            sim.outputs()
        self.k += n
        return n / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5,
                    help="interleaved rounds (the machine is shared: best round counts)")
    ap.add_argument("--fmu-steps", type=int, default=5000, help="FMU steps per round")
    ap.add_argument("--numpy-steps", type=int, default=300, help="numpy steps per round")
    args = ap.parse_args()
    ref = NumpyRun()
    runs = [FmuRun(fmi, fast) for fmi in (3, 2) for fast in (True, False)]
    rates = {r.label: [] for r in [ref] + runs}
    for _ in range(args.rounds):  # interleaved, so a load burst hits every variant alike
        rates[ref.label].append(ref.run(args.numpy_steps))
        for r in runs:
            rates[r.label].append(r.run(args.fmu_steps))
    for r in runs:
        r.plant.close()
    base = max(rates[ref.label])
    print(f"1 ms communication step, best of {args.rounds} interleaved rounds "
          f"(median in brackets)")
    print(f"{ref.label} ({ref.sim.n_sub} RK4 sub-steps/step, outputs computed): "
          f"{base:9,.0f} steps/s  [{median(rates[ref.label]):9,.0f}]")
    for r in runs:
        best = max(rates[r.label])
        print(f"{r.label:<52} ({r.n_inputs} inputs, {r.n_outputs} outputs): {best:9,.0f} steps/s  "
              f"[{median(rates[r.label]):9,.0f}]  = {best / base:6.1f}x numpy, "
              f"{best * STEP:5.1f}x real time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
