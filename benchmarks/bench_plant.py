"""Plant steps per second at a 1 ms communication step: the FMU through bench.plant (every input
set and every output read each step) against a pure-numpy RK4 of the same model with the same
internal sub-steps (tests/reference_model.py), in the same process. Then the loop's 10 ms doStep
(40 RK4 sub-steps) alone: the fast path (the default) against the reference solver
(`reference_solver` = true) of the same FMU, and optionally another build (--baseline-fmu), on a
driven swing and on the caught robot.

    .venv/bin/python benchmarks/bench_plant.py [--rounds N] [--baseline-fmu OLD.fmu]
"""

from __future__ import annotations

import argparse
import atexit
import ctypes
import functools
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from statistics import median
from pathlib import Path

import numpy as np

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


LOOP_STEP = 1e-2  # the closed loop's frame: one doStep of 40 sub-steps at h_internal 0.25 ms
GOAL_US = 10.0  # issue 15: one 10 ms doStep of the swing
SWING = {"theta1_0": 0.6, "theta2_0": -0.3}
CAUGHT = {"start_held": True, "theta1_0": -1.0457502206550155,  # the damper's start pose
          "theta2_0": -0.9918112379244101}


class DoStepRun:
    """One plant, its 10 ms doStep timed alone (inputs set before, outside the timing), called
    through ctypes from Python as Plant.step calls it."""

    caller = "through ctypes"

    def __init__(self, label: str, fmu, parameters: dict, inputs: dict):
        self.label, self.k = f"{label}, {self.caller}", 0
        self.plant = Plant(fmu, step=LOOP_STEP, parameters=parameters,
                           inputs=dict(inputs, motor_enable=True))
        self.writer, self.step = self.plant.input_writer(("motor_duty",)), self.plant.step
        self.caught = bool(inputs.get("gripper_cmd"))

    def run(self, n: int) -> list[float]:
        """µs of each of n doSteps of the driven swing (the same duty sequence every variant)."""
        writer, step, clock, out = self.writer, self.step, time.perf_counter, []
        for k in range(self.k, self.k + n):
            writer.write((swing_duty(k),))
            t0 = clock()
            step()
            out.append((clock() - t0) * 1e6)
        self.k += n
        return out

    def phase_ok(self) -> bool:
        """Still in the phase it measures (hanging from A, or caught)."""
        out = self.plant.get(["holding_a", "caught", "detached"])
        return bool(out["caught"]) if self.caught else bool(out["holding_a"]) and not out["detached"]


class CDoStepRun(DoStepRun):
    """The same doSteps called from C (benchmarks/dostep_timer.c), as the loop's native lane
    calls the plant: without the Python call around each."""

    caller = "from C"

    def __init__(self, *args):
        super().__init__(*args)
        backend = self.plant._backend
        self._timer = _timer()
        self._args = (backend._inst, ctypes.cast(backend._doStep, ctypes.c_void_p),
                      ctypes.cast(backend._set["real"][0], ctypes.c_void_p),
                      self.plant.variables["motor_duty"].vr)

    def run(self, n: int) -> list[float]:
        duties = np.array([swing_duty(k) for k in range(self.k, self.k + n)])
        us = np.empty(n)
        t = ctypes.c_double(self.plant.time)
        done = self._timer(*self._args, duties.ctypes.data, n, ctypes.byref(t), LOOP_STEP,
                           us.ctypes.data)
        if done != n:
            raise SystemExit(f"bench_plant: {self.label}: doStep {self.k + done} failed")
        self.plant.time = t.value
        self.k += n
        return us.tolist()


@functools.lru_cache(maxsize=1)
def _timer():
    """dostep_timer.c's timed_steps, built into a temporary folder (removed at exit)."""
    folder = Path(tempfile.mkdtemp(prefix="bench-plant-timer-"))
    atexit.register(shutil.rmtree, folder, True)
    lib = folder / "dostep_timer.so"
    cc = os.environ.get("CC", "gcc")
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib),
                    str(Path(__file__).with_name("dostep_timer.c"))], check=True)
    fn = ctypes.CDLL(str(lib)).timed_steps
    fn.restype = ctypes.c_int
    fn.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32,
                   ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_double),
                   ctypes.c_double, ctypes.c_void_p)
    return fn


def swing_duty(k: int) -> float:
    """The motor's duty at 10 ms doStep k of a variant's drive."""
    return 0.15 * math.sin(2 * math.pi * 0.5 * k * LOOP_STEP)


def dostep_variants(baseline_fmu: str | None) -> list[DoStepRun]:
    fmu = default_fmu_path(3)
    runs = []
    for phase, inputs in (("swing", {}), ("caught", {"gripper_cmd": True})):
        params = dict(SWING if phase == "swing" else CAUGHT)
        for kind in (CDoStepRun, DoStepRun):
            runs.append(kind(f"{phase}: fast path", fmu, params, inputs))
            runs.append(kind(f"{phase}: reference solver", fmu,
                             dict(params, reference_solver=True), inputs))
            if baseline_fmu:
                runs.append(kind(f"{phase}: {Path(baseline_fmu).name}", baseline_fmu, params,
                                 inputs))
    return runs


def dostep_report(rounds: int, steps: int, baseline_fmu: str | None) -> None:
    runs = dostep_variants(baseline_fmu)
    times = {r.label: [] for r in runs}
    for _ in range(rounds):  # interleaved, so a load burst hits every variant alike
        for r in runs:
            times[r.label].extend(r.run(steps))
    bad = [r.label for r in runs if not r.phase_ok()]
    for r in runs:
        r.plant.close()
    if bad:
        raise SystemExit(f"bench_plant: left the phase it measures: {', '.join(bad)}")
    print(f"\n10 ms doStep (40 RK4 sub-steps), FMI 3.0, each step timed, called from C (as the "
          f"loop's lane calls it) and through ctypes (as Plant.step does); {rounds} interleaved "
          f"rounds of {steps} steps: median (10th percentile, mean) µs; the machine is shared, so "
          f"the median and the ratios are the figures")
    medians = {label: float(np.median(t)) for label, t in times.items()}
    for r in runs:
        t = np.asarray(times[r.label])
        phase = r.label.split(":")[0]
        med = medians[r.label]
        ref = medians[f"{phase}: reference solver, {r.caller}"]
        line = (f"{r.label:<44} {med:7.2f} µs/doStep  ({np.percentile(t, 10):6.2f}, "
                f"{t.mean():6.2f})  reference / this = {ref / med:5.2f}x")
        if baseline_fmu:
            base = medians[f"{phase}: {Path(baseline_fmu).name}, {r.caller}"]
            line += f", {Path(baseline_fmu).name} / this = {base / med:5.2f}x"
        print(line)
    swing, python = medians["swing: fast path, from C"], medians["swing: fast path, through ctypes"]
    print(f"goal (issue 15): one 10 ms swing doStep <= {GOAL_US:g} µs, called as the loop calls "
          f"it (from C): {swing:.2f} µs, {'met' if swing <= GOAL_US else 'NOT met'} at this load "
          f"(through ctypes from Python: {python:.2f} µs, {python - swing:.2f} µs of it the call)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5,
                    help="interleaved rounds (the machine is shared: best round counts)")
    ap.add_argument("--fmu-steps", type=int, default=5000, help="FMU steps per round")
    ap.add_argument("--numpy-steps", type=int, default=300, help="numpy steps per round")
    ap.add_argument("--dostep-steps", type=int, default=1000, help="10 ms doSteps per round")
    ap.add_argument("--baseline-fmu", help="another build's FMI 3.0 FMU to time beside (e.g. the "
                    "build before the fast path)")
    ap.add_argument("--only-dostep", action="store_true", help="the 10 ms doStep part only")
    args = ap.parse_args()
    if args.only_dostep:
        dostep_report(args.rounds, args.dostep_steps, args.baseline_fmu)
        return 0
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
    dostep_report(args.rounds, args.dostep_steps, args.baseline_fmu)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
