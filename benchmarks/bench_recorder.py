"""The recorder's speed (issue 10's figures), as ratios against baselines run in the same process.

    python benchmarks/bench_recorder.py [--seconds 60] [--rounds 3]

1. Throughput sustained for --seconds: McapRecorder (JSON encoding of every row, SI channels,
   chunk flush policy, the full-disk-safe sink) fed one loop frame after another (plant, sensors,
   actuators, telemetry rows and three wire frames), against the `mcap` package's Writer writing
   the same messages bare (the recorder's own encoded bytes, same chunk size and compression).
   Messages/s and MB/s of message payload.
2. Live logging's per-frame cost in the loop: a lockstep run against the Python firmware over
   inproc at 100 Hz and at 1 kHz frames, with the recorder and without, interleaved over rounds in
   the same run (medians).
A markdown table is printed (docs/PERFORMANCE.md keeps it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mcap.writer import CompressionType, Writer  # noqa: E402

from bench.record import McapRecorder  # noqa: E402
from bench.record import schemas as S  # noqa: E402
from bench.record.recorder import CHUNK_BYTES  # noqa: E402
from protocols import codec, frames  # noqa: E402


def _frame_set(n=1000):
    """n frames of realistic rows (sizes as the loop's) and wire payloads."""
    from bench.plant import Plant, default_fmu_path
    with Plant(default_fmu_path()) as p:
        plant_names = tuple(p.output_names)
    sens_names = tuple(codec.signals("sensors"))
    tel_names = tuple(codec.signals("telemetry"))
    act_names = ("motor_duty", "drive_cmd", "gripper_cmd", "motor_enable", "answered")
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        plant = np.sin(0.01 * k + np.arange(len(plant_names)))
        sens = [int(x) for x in rng.integers(0, 4096, len(sens_names))]
        tel = [float(x) for x in rng.normal(size=len(tel_names))]
        act = [0.1, 0.0, 1.0, 1.0, 1.0]
        wire = [("to_firmware", "sensors", frames.pack(codec.encode("sensors", dict(zip(sens_names, sens))))),
                ("from_firmware", "actuators", frames.pack(codec.encode("actuators", {
                    "motor_duty": 0.1, "drive_cmd": 0.0, "gripper_cmd": 1, "motor_enable": 1, "seq": k}))),
                ("from_firmware", "telemetry", frames.pack(codec.encode("telemetry", {
                    **{n_: 0.0 for n_ in tel_names}, "seq": k, "fsm_state": 5})))]
        out.append((plant, sens, act, tel, wire))
    groups = {"plant": plant_names, "sensors": sens_names, "actuators": act_names,
              "telemetry": tel_names}
    return groups, out


def recorder_run(path, groups, fset, seconds):
    rec = McapRecorder(path, {"bench": "throughput"})
    rec.start(groups, {}, {})
    k, t0 = 0, time.perf_counter()
    while True:
        plant, sens, act, tel, wire = fset[k % len(fset)]
        t = k * 0.001
        rec.row("plant", t, plant)
        rec.row("sensors", t, sens)
        rec.frame(t, *wire[0])
        rec.frame(t, *wire[1])
        rec.row("actuators", t, act)
        rec.frame(t, *wire[2])
        rec.row("telemetry", t, tel)
        k += 1
        if k % 200 == 0 and time.perf_counter() - t0 >= seconds:
            break
    rec.close()
    wall = time.perf_counter() - t0
    return rec.messages, wall, os.path.getsize(path)


def encoded_messages(groups, fset):
    """The recorder's own message bytes for the frame set, per topic, for the bare writer."""
    enc = {g: S.RowEncoder(n) for g, n in groups.items()}
    from bench.record.recorder import default_scales
    scales = default_scales()
    si_names = tuple(n for n in groups["sensors"] if n in scales)
    enc["sensors_si"] = S.RowEncoder(si_names)
    idx = [groups["sensors"].index(n) for n in si_names]
    out = []
    for k, (plant, sens, act, tel, wire) in enumerate(fset):
        t = k * 0.001
        si = [scales[n].to_si(sens[i]) for n, i in zip(si_names, idx)]
        out.append([("plant", enc["plant"].encode(t, plant.tolist())),
                    ("sensors", enc["sensors"].encode(t, [float(x) for x in sens])),
                    ("sensors_si", enc["sensors_si"].encode(t, si)),
                    ("wire", S.encode_frame(t, *wire[0])), ("wire", S.encode_frame(t, *wire[1])),
                    ("actuators", enc["actuators"].encode(t, act)),
                    ("wire", S.encode_frame(t, *wire[2])),
                    ("telemetry", enc["telemetry"].encode(t, tel))])
    return out


def bare_run(path, groups, msgs, seconds):
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        w.start()
        ids = {}
        for g in (*groups, "sensors_si", "wire"):
            sid = w.register_schema(g, "jsonschema", b"{}")
            ids[g] = w.register_channel("/" + g, "json", sid)
        n, k, nbytes, t0 = 0, 0, 0, time.perf_counter()
        while True:
            for g, data in msgs[k % len(msgs)]:
                now = time.time_ns()
                w.add_message(ids[g], now, data, now, 0)
                n += 1
                nbytes += len(data)
            k += 1
            if k % 200 == 0 and time.perf_counter() - t0 >= seconds:
                break
        w.finish()
    wall = time.perf_counter() - t0
    return n, wall, nbytes, os.path.getsize(path)


def loop_run(rate, duration, record_path=None):
    """As the runner records: the suite's scales, the archive closed after the run (summary +
    fsync, timed apart: a once-per-run cost, not a per-frame one)."""
    from benchmarks.loop_timing import timed_loop

    def recorder(suite):
        return McapRecorder(record_path, {}, scales=suite.scales, close_on_end=False)
    per_frame, close_s, _ = timed_loop(rate, duration, recorder if record_path else None)
    return per_frame, close_s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--part", choices=("all", "throughput", "loop"), default="all")
    args = ap.parse_args()
    groups, fset = _frame_set()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.part != "loop":
            throughput(tmp, groups, fset, args.seconds)
        if args.part != "throughput":
            live_cost(tmp, args.rounds)


def throughput(tmp, groups, fset, seconds):
    n_r, wall_r, size_r = recorder_run(tmp / "rec.mcap", groups, fset, seconds)
    msgs = encoded_messages(groups, fset)
    per_frame_bytes = sum(len(d) for _, d in msgs[0])
    n_b, wall_b, bytes_b, size_b = bare_run(tmp / "bare.mcap", groups, msgs, seconds)
    frames_r = n_r / 8
    bytes_r = frames_r * per_frame_bytes
    print(f"\n## Recorder throughput, {seconds:.0f} s each\n")
    print("| writer | messages/s | MB/s (payload) | loop frames/s | file MB/s | vs bare mcap |")
    print("|---|---:|---:|---:|---:|---:|")
    rows = [("McapRecorder (encode + SI + policy + sink)", n_r / wall_r, bytes_r / wall_r,
             frames_r / wall_r, size_r / wall_r),
            ("baseline: mcap Writer, same bytes, bare", n_b / wall_b, bytes_b / wall_b,
             n_b / 8 / wall_b, size_b / wall_b)]
    for name, mps, bps, fps, fbps in rows:
        print(f"| {name} | {mps:,.0f} | {bps / 1e6:.1f} | {fps:,.0f} | {fbps / 1e6:.2f} | "
              f"{mps / rows[1][1]:.2f}x |")
    print(f"\n(8 messages a loop frame, {per_frame_bytes} B of JSON; compressed "
          f"{size_r / bytes_r * 100:.0f} % of payload)")


def live_cost(tmp, rounds):
    print("\n## Live logging per frame (lockstep, Python firmware over inproc; best of "
          f"{rounds} interleaved rounds)\n")
    print("| frame rate | frames | wall/frame, off | wall/frame, recording | cost of recording | "
          "close (summary + fsync) |")
    print("|---|---:|---:|---:|---:|---:|")
    for rate, duration in ((100.0, 10.0), (1000.0, 5.0)):
        off, on, close = [], [], []
        for i in range(rounds):
            off.append(loop_run(rate, duration)[0])
            per, c = loop_run(rate, duration, tmp / f"loop{i}.mcap")
            on.append(per)
            close.append(c)
        a, b = min(off), min(on)
        print(f"| {rate:.0f} Hz | {int(rate * duration)} | {a * 1e6:.0f} µs | {b * 1e6:.0f} µs | "
              f"+{(b - a) * 1e6:.0f} µs ({b / a:.2f}x; {(b - a) * rate * 100:.1f} % of real "
              f"time) | {statistics.median(close) * 1e3:.0f} ms |")


if __name__ == "__main__":
    main()
