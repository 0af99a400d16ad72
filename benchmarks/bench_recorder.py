"""The archive's cost (issue 15), against the bare `mcap` writer in the same run.

    python benchmarks/bench_recorder.py [--rounds 5] [--repeat 10] [--scenario damper] [--seconds S]

A real run's listener calls (the damper at sil by default, lockstep: every start / row / frame /
event the loop hands its listeners; a longer run, e.g. `--scenario position-step-10 --seconds 10`,
spreads the archive's open and close over more frames) are captured once, then replayed `--repeat` times into an McapRecorder
— call by call, and as the native lane hands them (its frames grouped into FrameBlocks of
BLOCK_S of bench time, tests/frame_blocks.py, given to McapRecorder.block) —
(batching by column, the Foxglove /robot and /log channels (the scene in C), flush policy, the
full-disk-safe sink, its own MCAP writer, close with summary and fsync) and, as the baseline, the
same messages — the recorder's own bytes, read back from its archive, chunked where it chunked —
written by the `mcap` package's Writer alone (in the recorder's compression, lz4: the same
codec and frames; same chunk size, plain file, fsync). Times are
CPU time of this process (time.process_time: on a shared machine the wall clock measures the
other jobs too), the replay loop's own cost subtracted. The writers take turns archive by archive;
"vs bare" is the median of each recorder archive's time over the bare archive's written next to
it (the host's speed can swing within seconds); the times are medians.
Goals: recorder / bare ≤ 1.5, ≤ 10 µs a frame. The per-frame cost is printed twice: the
whole archive's CPU over its frames, and beyond its fixed cost (the same recorder, and the bare
writer, writing an archive of the run without a frame: open, schemas, metadata, summary, close).

Also the recorder's import (it counts toward the time to verdict): `import bench.record.recorder`
in a fresh interpreter that has numpy, orjson and the bench's own modules a run loads anyway,
against importing there what the recorder used to load (the `mcap` package's writer and reader,
google.protobuf and Foxglove's generated classes); wall time, medians of --rounds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from bench.record import McapRecorder  # noqa: E402
from bench.record.recorder import CHUNK_BYTES  # noqa: E402
from tests.frame_blocks import Capture, blocks_of, feed  # noqa: E402

from bench.loop.lane import BLOCK_S  # noqa: E402  (the lane's blocks: 50 frames at 100 Hz)


def capture(tmp: Path, scenario: str = "damper", seconds: float | None = None):
    from bench.run import run_scenario
    from bench.scenario.builtin import load_scenario
    cap = Capture()
    scn = load_scenario(scenario)
    if seconds is not None:
        scn = scn.with_overrides([f"scenario.duration={seconds}"])
    run_scenario(scn, "sil", tmp / "cap", record=False, listeners=[cap])
    return cap


class Nothing:
    def start(self, *a): pass
    def row(self, *a): pass
    def frame(self, *a): pass
    def event(self, *a): pass
    def block(self, b): pass


def replay(items, lst) -> None:
    """The calls (or blocks: tests.frame_blocks.feed) into a listener."""
    feed(items, lst)


def harness_run(items) -> float:
    """The replay loop alone (into a listener that does nothing): subtracted from the recorder's."""
    t0 = time.process_time()
    replay(items, Nothing())
    return time.process_time() - t0


def recorder_run(cap, path: Path, scales=None, items=None) -> float:
    """One archive of the run: its calls one by one, or `items` (calls and FrameBlocks)."""
    t0 = time.process_time()
    rec = McapRecorder(path, {"scenario": "damper"}, scales=scales, close_on_end=False)
    replay(cap.calls if items is None else items, rec)
    rec.end(cap.result)
    rec.close()
    return time.process_time() - t0


def messages_of(path: Path):
    """The archive's (channel topic, schema, log_time, data, publish_time) in file order, with a
    chunk boundary after each batch of the pacing topic (/plant)."""
    with open(path, "rb") as fh:
        r = make_reader(fh)
        out = [(s.name, s.encoding, s.data, c.topic, c.message_encoding, m.log_time, m.data,
                m.publish_time) for s, c, m in r.iter_messages(log_time_order=False)]
        meta = [(m.name, dict(m.metadata)) for m in r.iter_metadata()]
    return out, meta


def _bare_compression():
    """The recorder's compression in the package's terms (zstd there is its default level, 3)."""
    from bench.record.recorder import COMPRESSION
    return {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD,
            "none": CompressionType.NONE}[COMPRESSION]


BARE_COMPRESSION = _bare_compression()


def bare_run(msgs, meta, path: Path) -> float:
    t0 = time.process_time()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=CHUNK_BYTES, compression=BARE_COMPRESSION)
        w.start(profile="bare", library="mcap")
        ids: dict = {}
        for sname, senc, sdata, topic, menc, log, data, pub in msgs:
            if topic not in ids:
                sid = w.register_schema(sname, senc, sdata)
                ids[topic] = w.register_channel(topic, menc, sid)
            w.add_message(ids[topic], log, data, pub)
            if topic == "/plant":     # the recorder closes a chunk after each plant batch
                w.flush()
        for name, md in meta:
            w.add_metadata(name, md)
        w.finish()
        fh.flush()
        import os
        os.fsync(fh.fileno())
    return time.process_time() - t0


IMPORT_PROBE = """
import sys, time
import numpy, orjson, bench, bench.files, bench.sensors
t0 = time.perf_counter()
%s
print(time.perf_counter() - t0)
"""
OLD_IMPORTS = ("import mcap.writer, mcap.stream_reader, google.protobuf.descriptor_pb2\n"
               "from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate\n"
               "from foxglove_schemas_protobuf.Log_pb2 import Log")


def import_s(code: str) -> float:
    import subprocess
    done = subprocess.run([sys.executable, "-c", IMPORT_PROBE % code], capture_output=True,
                          text=True, check=True, cwd=ROOT)
    return float(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=10, help="archives per round and writer")
    ap.add_argument("--scenario", default="damper", help="the run captured (default %(default)s)")
    ap.add_argument("--seconds", type=float, default=None,
                    help="its duration in bench seconds (default: the scenario's)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-rec-") as tmp:
        tmp = Path(tmp)
        cap = capture(tmp, args.scenario, args.seconds)
        frames = cap.result.frames
        from bench.sensors import SensorSuite
        scales = SensorSuite().scales      # the run's suite's, as the runner passes them
        blocks = blocks_of(cap.calls, max(1, round(BLOCK_S * frames / cap.result.bench_s)))
        recorder_run(cap, tmp / "probe.mcap", scales)
        msgs, meta = messages_of(tmp / "probe.mcap")
        rec_t, blk_t, bare_t, fix_t, bare_fix_t = [], [], [], [], []
        opening = [c for c in cap.calls if c[0] == "start"]   # an archive without a frame
        recorder_run(cap, tmp / "probe0.mcap", scales, opening)
        msgs0, meta0 = messages_of(tmp / "probe0.mcap")      # (its messages, for the bare writer)
        pairs_rec, pairs_blk = [], []     # each archive's ratio to the bare one beside it
        for r in range(args.rounds):     # each archive a new file, as a run's is
            # archive by archive, the writers in turn: the host's speed swings within seconds
            # here, so each recorder archive is compared with the bare one written next to it
            h_items, h_blocks, rec, blk, bare, fix, bare_fix = ([] for _ in range(7))
            for i in range(args.repeat):
                h_items.append(harness_run(cap.calls))
                rec.append(recorder_run(cap, tmp / f"r{r}-{i}.mcap", scales))
                h_blocks.append(harness_run(blocks))
                blk.append(recorder_run(cap, tmp / f"k{r}-{i}.mcap", scales, blocks))
                bare.append(bare_run(msgs, meta, tmp / f"b{r}-{i}.mcap"))
                fix.append(recorder_run(cap, tmp / f"f{r}-{i}.mcap", scales, opening))
                bare_fix.append(bare_run(msgs0, meta0, tmp / f"g{r}-{i}.mcap"))
            hi, hb = statistics.median(h_items), statistics.median(h_blocks)
            rec = [x - hi for x in rec]
            blk = [x - hb for x in blk]
            pairs_rec += [x / y for x, y in zip(rec, bare)]
            pairs_blk += [x / y for x, y in zip(blk, bare)]
            for got, xs in ((rec_t, rec), (blk_t, blk), (bare_t, bare), (fix_t, fix),
                            (bare_fix_t, bare_fix)):
                got.append(statistics.median(xs))
    imp_new, imp_old = [], []
    for _ in range(args.rounds):
        imp_new.append(import_s("import bench.record.recorder"))
        imp_old.append(import_s(OLD_IMPORTS))
    rec_s, blk_s, bare_s, fix_s, bare_fix_s = (statistics.median(x) for x in
                                               (rec_t, blk_t, bare_t, fix_t, bare_fix_t))
    n_blocks = sum(what == "block" for what, _ in blocks)
    import os
    print(f"archive of a {args.scenario} run at sil ({frames} frames, {len(cap.calls)} listener calls, "
          f"{len(msgs)} messages), CPU time, median of {args.rounds} rounds x {args.repeat}, "
          f"load average {os.getloadavg()[0]:.1f}:")
    print("| writer | per run | per frame | vs bare | goal |")
    print("|---|---:|---:|---:|---|")
    print(f"| McapRecorder, per-item calls (batches by column, flush policy, safe sink) "
          f"| {rec_s * 1e3:.1f} ms | {rec_s / frames * 1e6:.1f} µs | {statistics.median(pairs_rec):.2f}x "
          f"| ≤ 1.5x, ≤ 10 µs/frame |")
    print(f"| McapRecorder, the same frames as {n_blocks} FrameBlocks (block()) | {blk_s * 1e3:.1f} ms "
          f"| {blk_s / frames * 1e6:.1f} µs | {statistics.median(pairs_blk):.2f}x | ≤ 1.5x, ≤ 10 µs/frame |")
    print(f"| baseline: bare `mcap` Writer, the same messages | {bare_s * 1e3:.1f} ms "
          f"| {bare_s / frames * 1e6:.1f} µs | 1.00x | |")
    print(f"\nper frame beyond an archive's fixed cost (the same archive with no frame: open, "
          f"schemas, metadata, run_end and verdict, summary, close and fsync; recorder "
          f"{fix_s * 1e3:.2f} ms, bare writer {bare_fix_s * 1e3:.2f} ms): recorder, blocks "
          f"{(blk_s - fix_s) / frames * 1e6:.1f} µs, per-item calls "
          f"{(rec_s - fix_s) / frames * 1e6:.1f} µs; bare writer "
          f"{(bare_s - bare_fix_s) / frames * 1e6:.1f} µs (goal ≤ 10 µs)")
    print(f"\nimport bench.record.recorder: {statistics.median(imp_new) * 1e3:.1f} ms; what it "
          f"used to import (mcap writer and reader, google.protobuf, Foxglove's classes): "
          f"{statistics.median(imp_old) * 1e3:.1f} ms (wall, median of {args.rounds})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
