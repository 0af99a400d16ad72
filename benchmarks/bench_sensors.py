"""Sensor-model speed: one frame per call (the HIL loop's use) and batches (Monte-Carlo, sysid).

Figures are ratios against baselines run in the same process, cases interleaved over rounds
(best round each, the machine being shared):
- per-frame SensorSuite.sample() against protocols.codec.encode() of the same frame, the other
  per-frame cost on the bench side of the wire;
- batched SensorSuite.measure() per frame against per-frame sample() (the batch speed-up);
- sample() with five active sensor faults against sample() without.
Run: .venv/bin/python benchmarks/bench_sensors.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout, uninstalled

from bench.sensors import SensorSuite  # noqa: E402
from bench.sensors.synthetic import swing  # noqa: E402
from protocols import codec  # noqa: E402

N = 1000
ROUNDS = 5
FAULTS = [{"kind": k, "target": tg, **f} for k, tg, f in (
    ("noise_scale", "pot", {"factor": 3.0}), ("bias", "imu1.gyro", {"value": 0.01}),
    ("spike", "imu2.accel", {"counts": 50, "probability": 0.1}),
    ("dropout", "imu2.mag", {"probability": 0.2}), ("ir_false_positive", "ir", {}))]


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    t = np.arange(N) * 1e-3
    plant = swing(t, motor_current=1.0, line_dist=0.1)
    rows = [{k: float(v[i]) for k, v in plant.items()} for i in range(N)]
    frames = [SensorSuite(seed=1).sample(rows[i], t[i]) | {"bench_time_us": i * 1000, "seq": i}
              for i in range(N)]

    def per_frame(faults=()):
        suite = SensorSuite(seed=1, faults=faults)
        return lambda: [suite.sample(rows[i], t[i]) for i in range(N)]

    cases = {
        "sample": per_frame(),
        "sample_faults": per_frame(FAULTS),
        "encode": lambda: [codec.encode("sensors", f) for f in frames],
        "batch": lambda: [SensorSuite(seed=1).measure(plant, t) for _ in range(10)],
    }
    per = {"sample": N, "sample_faults": N, "encode": N, "batch": 10 * N}
    best = {k: float("inf") for k in cases}
    for r in range(ROUNDS):
        for name, fn in cases.items():
            best[name] = min(best[name], timed(fn) / per[name])
        print(f"round {r + 1}/{ROUNDS} done", file=sys.stderr)
    s, e, b, f = (best[k] for k in ("sample", "encode", "batch", "sample_faults"))
    print(f"sensors: sample() per frame          {s * 1e6:8.1f} us  ({1 / s:9.0f} frames/s)")
    print(f"baseline: codec.encode per frame     {e * 1e6:8.1f} us  ({1 / e:9.0f} frames/s)")
    print(f"  ratio sample / encode              {s / e:8.1f}")
    print(f"sensors: measure() batch, per frame  {b * 1e6:8.2f} us  ({1 / b:9.0f} frames/s)")
    print(f"  batch speed-up over sample()       {s / b:8.1f}x")
    print(f"sensors: sample() with 5 faults      {f * 1e6:8.1f} us")
    print(f"  ratio faults / no faults           {f / s:8.2f}")
    print(f"  sample() share of a 1 kHz tick     {s / 1e-3:8.1%}")


if __name__ == "__main__":
    main()
