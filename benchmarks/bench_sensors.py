"""Sensor-model speed: one frame per call (the HIL loop's use) and batches (Monte-Carlo, sysid).

Figures are ratios against baselines run in the same process, cases interleaved over rounds
(best round each, the machine being shared):
- in the closed loop (damper at sil, lockstep): the sensors' share of a frame (PlantSide's
  sensor_values, which Loop.profile calls "sensors": SensorSuite.sample and the plant dict around
  it), median frame, against the same runs with the compiled frame off (every frame by the
  matrix product, as sample() ran before bench.sensors.frame_code);
- sample() with the damper scenario's suite on the plant samples of a damper run, against the
  same suite with the compiled frame off;
- per-frame SensorSuite.sample() (the fast path) against the general path on one-sample batches,
  SensorSuite.measure(row, t), which is what sample() ran before the fast path (the speed-up);
- sample() against protocols.codec.encode() + serial framing of the same frame, the other
  per-frame costs on the bench side of the wire, and the three together against the 50 µs a
  frame may take for the `sil` aim (>= 200x real time at 100 Hz frames);
- batched SensorSuite.measure() per frame against per-frame sample();
- sample() with five active sensor faults against sample() without.
Run: .venv/bin/python benchmarks/bench_sensors.py
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout, uninstalled

from bench.firmware.settings import firmware_config  # noqa: E402
from bench.loop.engine import Loop, LoopConfig  # noqa: E402
from bench.loop.plant_side import PlantSide  # noqa: E402
from bench.loop.rungs import open_rung  # noqa: E402
from bench.plant import Plant, default_fmu_path  # noqa: E402
from bench.scenario.builtin import load_scenario  # noqa: E402
from bench.sensors import SensorSuite  # noqa: E402
from bench.sensors.synthetic import swing  # noqa: E402
from protocols import codec, frames  # noqa: E402
from protocols.serial_framing import encode_packet  # noqa: E402

N = 2000
ROUNDS = 5
FRAME_BUDGET = 50e-6  # s per frame for >= 200x real time at 100 Hz
FAULTS = [{"kind": k, "target": tg, **f} for k, tg, f in (
    ("noise_scale", "pot", {"factor": 3.0}), ("bias", "imu1.gyro", {"value": 0.01}),
    ("spike", "imu2.accel", {"counts": 50, "probability": 0.1}),
    ("dropout", "imu2.mag", {"probability": 0.2}), ("ir_false_positive", "ir", {}))]


SCENARIO = "damper"
LOOP_ROUNDS = 5


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def product_path(suite: SensorSuite) -> SensorSuite:
    """The suite with its compiled frame off: every frame by the matrix product (numpy)."""
    suite._frame = lambda *args: None
    return suite


def loop_run(product: bool, capture: list | None = None) -> tuple[float, float]:
    """One lockstep SCENARIO run at sil: (median frame, mean frame) of the sensors' share, s."""
    scn = load_scenario(SCENARIO)
    plant = Plant(default_fmu_path(), step=scn.plant_step, parameters=scn.plant_parameters,
                  inputs={"gripper_cmd": True})
    suite = scn.sensor_suite()
    if product:
        product_path(suite)
    if capture is not None:  # the plant samples sample() is given, for the micro-benchmark
        inner_sample = suite.sample
        suite.sample = lambda p, t: capture.append((dict(p), t)) or inner_sample(p, t)
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        link = open_rung("sil", firmware_config(scn.firmware), tmp)
        try:
            side = PlantSide(plant, suite, 0.01)
            inner = side.sensor_values

            def sensor_values(t, k):
                t0 = time.perf_counter()
                values = inner(t, k)
                times.append(time.perf_counter() - t0)
                return values

            side.sensor_values = sensor_values
            result = Loop(side, link, LoopConfig(frame_rate=100.0, duration=scn.duration)).run()
        finally:
            link.close()
            plant.close()
    if result.lost:
        raise SystemExit(f"bench_sensors: {SCENARIO}: {result.reason}")
    return statistics.median(times), result.profile["sensors"] / result.frames


def in_the_loop() -> list[tuple]:
    """The sensors' share of a loop frame, compiled frame against the matrix product."""
    med = {False: [], True: []}
    mean = {False: [], True: []}
    for _ in range(LOOP_ROUNDS):
        for product in (False, True):
            a, b = loop_run(product)
            med[product].append(a)
            mean[product].append(b)
    return [(statistics.median(med[p]), statistics.median(mean[p])) for p in (False, True)]


def scenario_sample(rows: list) -> tuple[float, float]:
    """Best-round sample() per frame on a run's plant samples: compiled, then matrix product."""
    scn = load_scenario(SCENARIO)
    best = [float("inf"), float("inf")]
    for _ in range(ROUNDS * 2):
        for j, product in enumerate((False, True)):
            suite = scn.sensor_suite()
            sample = (product_path(suite) if product else suite).sample
            t0 = time.perf_counter()
            for p, t in rows:
                sample(p, t)
            best[j] = min(best[j], (time.perf_counter() - t0) / len(rows))
    return best[0], best[1]


def main() -> None:
    rows_run: list = []
    loop_run(False, capture=rows_run)
    (lm, la), (pm, pa) = in_the_loop()
    print(f"in the loop ({SCENARIO} at sil, {LOOP_ROUNDS} rounds, median of rounds):")
    print(f"sensors: sensor_values per frame, median frame {lm * 1e6:8.1f} us  (mean {la * 1e6:.1f} us)")
    print(f"baseline: compiled frame off (matrix product) {pm * 1e6:6.1f} us  (mean {pa * 1e6:.1f} us)")
    print(f"  speed-up in the loop (median frames)       {pm / lm:8.2f}x")
    print(f"  share of the {FRAME_BUDGET * 1e6:.0f} us a frame may take       {lm / FRAME_BUDGET:8.0%}")
    cs, cp = scenario_sample(rows_run)
    print(f"sample() with the {SCENARIO} suite, on its run's {len(rows_run)} plant samples:")
    print(f"sensors: sample() per frame (compiled frame)  {cs * 1e6:7.1f} us")
    print(f"baseline: compiled frame off (matrix product) {cp * 1e6:6.1f} us")
    print(f"  speed-up                                   {cp / cs:8.2f}x")
    print("synthetic swing (benchmarks' plant samples):")
    t = np.arange(N) * 1e-2
    plant = swing(t, motor_current=1.0, line_dist=0.1)
    rows = [{k: float(v[i]) for k, v in plant.items()} for i in range(N)]
    frames_ = [SensorSuite(seed=1).sample(rows[i], t[i]) | {"bench_time_us": i * 10_000, "seq": i}
               for i in range(N)]
    times = t.tolist()

    def per_frame(faults=()):
        suite = SensorSuite(seed=1, faults=faults)
        return lambda: [suite.sample(rows[i], times[i]) for i in range(N)]

    def one_sample_batches():
        suite = SensorSuite(seed=1)
        return lambda: [suite.measure(rows[i], times[i]) for i in range(N)]

    cases = {
        "sample": per_frame(),
        "general": one_sample_batches(),
        "sample_faults": per_frame(FAULTS),
        "encode": lambda: [codec.encode("sensors", f) for f in frames_],
        "framing": lambda: [encode_packet(frames.pack(codec.encode("sensors", f)))
                            for f in frames_],
        "batch": lambda: [SensorSuite(seed=1).measure(plant, t) for _ in range(10)],
    }
    per = {k: N for k in cases} | {"batch": 10 * N}
    best = {k: float("inf") for k in cases}
    for r in range(ROUNDS):
        for name, fn in cases.items():
            best[name] = min(best[name], timed(fn) / per[name])
        print(f"round {r + 1}/{ROUNDS} done", file=sys.stderr)
    s, g, f, e, w, b = (best[k] for k in ("sample", "general", "sample_faults", "encode",
                                          "framing", "batch"))
    print(f"sensors: sample() per frame (fast path)     {s * 1e6:8.1f} us  ({1 / s:9.0f} frames/s)")
    print(f"baseline: general path, 1-sample measure()  {g * 1e6:8.1f} us")
    print(f"  speed-up of sample() over the general path {g / s:8.1f}x")
    print(f"baseline: codec.encode per frame            {e * 1e6:8.1f} us")
    print(f"baseline: encode + pack + COBS/CRC packet   {w * 1e6:8.1f} us")
    print(f"  ratio sample / (encode + framing)         {s / w:8.2f}")
    print(f"  sample + encode + framing per frame       {(s + w) * 1e6:8.1f} us "
          f"({(s + w) / FRAME_BUDGET:.0%} of the {FRAME_BUDGET * 1e6:.0f} us sil budget)")
    print(f"sensors: measure() batch, per frame         {b * 1e6:8.2f} us  ({1 / b:9.0f} frames/s)")
    print(f"  batch speed-up over sample()              {s / b:8.1f}x")
    print(f"sensors: sample() with 5 active faults      {f * 1e6:8.1f} us")
    print(f"  ratio faults / no faults                  {f / s:8.2f}")


if __name__ == "__main__":
    main()
