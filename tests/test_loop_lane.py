"""The native lane (bench/loop/lane.py, firmware/lane/bench_lane.c) against the Python path it
mirrors: the same record, digest for digest, answers and verdict, whether the lane takes every
frame or hands some back (a sum near a whole count, replies it does not expect, a stop request).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from bench.loop.block import FrameBlock, expand
from bench.loop.plant_events import FlagEvents
from bench.loop.record import RecordListener
from bench.run import run_scenario
from bench.scenario.builtin import builtin_scenarios, load_scenario
from protocols import codec, frames


class _Result:
    """A listener keeping the LoopResult (how many frames the lane ran)."""

    def end(self, result):
        self.result = result


def _both(tmp_path, scn, monkeypatch, rung="sil", **options):
    """(verdict, result) with the lane, then with the Python path alone."""
    out = []
    for mode in ("lane", "python"):
        if mode == "python":
            monkeypatch.setenv("BENCH_LANE", "python")
        got = _Result()
        v = run_scenario(scn, rung, tmp_path / mode, listeners=[got], **options)
        out.append((v, got.result))
    monkeypatch.delenv("BENCH_LANE", raising=False)
    return out


def _same(lane, python):
    (vl, rl), (vp, rp) = lane, python
    assert vl.extra["record_sha256"] == vp.extra["record_sha256"]
    assert vl.answers == vp.answers
    assert (vl.passed, vl.reason, rl.frames) == (vp.passed, vp.reason, rp.frames)
    assert [repr(m.value) for m in vl.measurements] == [repr(m.value) for m in vp.measurements]
    assert rp.lane_frames == 0


@pytest.mark.parametrize("name", builtin_scenarios())
def test_lane_records_what_the_python_path_records(tmp_path, monkeypatch, name):
    scn = load_scenario(name)
    lane, python = _both(tmp_path, scn, monkeypatch)
    _same(lane, python)
    faulty = any(f.layer != "firmware" for f in scn.faults) or scn.faults
    if not faulty:   # it did run
        assert lane[1].lane_frames >= 0.9 * lane[1].frames


def test_lane_mirrors_every_sensor_term(tmp_path, monkeypatch):
    """Mains hum on the pot, flicker on the IR beam, no IMU warm-up, the obstacle off, the
    encoder zeroed at its first sample: the branches the built-in scenarios leave alone."""
    scn = load_scenario("damper", ["sensors.pot.hum_lsb=3.0", "sensors.ir.flicker_v=0.05",
                                   "sensors.imu2.temp.warmup_c=0.0", "plant.obstacle_length=0.0",
                                   "sensors.vibration.hold_threshold=0.0",
                                   "sensors.encoder.zero_at_first=true"])
    lane, python = _both(tmp_path, scn, monkeypatch)
    _same(lane, python)
    assert lane[1].lane_frames >= 0.9 * lane[1].frames


def test_lane_hands_back_sums_near_a_whole_count(tmp_path, monkeypatch):
    """With a tolerance this wide most frames are 'near a whole count': the lane hands each to
    the Python path (which takes the matrix product) and takes the next one again."""
    from bench.sensors import suite
    monkeypatch.setattr(suite.CompiledFrame, "tolerance", lambda self, noise: 0.04)
    lane, python = _both(tmp_path, load_scenario("position-step-10"), monkeypatch)
    _same(lane, python)
    frames, native = lane[1].frames, lane[1].lane_frames
    assert 0 < native < 0.8 * frames


def _mangling_core(monkeypatch, mangle):
    """Every FirmwareCore's step goes through `mangle(k, out_bytes) -> out_bytes` (a C callback
    into Python, so the lane calls it as it calls the real core)."""
    from bench.firmware import core as fw

    proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                             ctypes.c_void_p, ctypes.c_size_t, ctypes.POINTER(ctypes.c_size_t))
    real_init = fw.FirmwareCore.__init__

    def init(self, *a, **kw):
        real_init(self, *a, **kw)
        real = proto(ctypes.cast(self.lib.bra_fw_step_wire, ctypes.c_void_p).value)
        count = [0]

        def step(state, payload, n, out, cap, out_len):
            rc = real(state, payload, n, out, cap, out_len)
            if rc >= 0:
                got = mangle(count[0], ctypes.string_at(out, out_len[0]))
                ctypes.memmove(out, got, len(got))
                out_len[0] = len(got)
            count[0] += 1
            return rc

        self._keep = proto(step)

        class Lib:
            def __getattr__(_, name):
                return self._keep if name == "bra_fw_step_wire" else getattr(self._real_lib, name)
        self._real_lib, self.lib = self.lib, Lib()

    monkeypatch.setattr(fw.FirmwareCore, "__init__", init)


def _replies(raw: bytes) -> list[bytes]:
    out, at = [], 0
    while at < len(raw):
        n = raw[at] | raw[at + 1] << 8
        out.append(raw[at:at + 2 + n])
        at += 2 + n
    return out


def _heartbeat(k: int) -> bytes:
    from protocols import codec, frames
    p = frames.pack(codec.encode("control", {"message": "HEARTBEAT", "hb_counter": k, "role": 1}))
    return bytes([len(p) & 0xFF, len(p) >> 8]) + p


def test_lane_hands_back_replies_it_does_not_expect(tmp_path, monkeypatch):
    """A core that, now and then, sends no telemetry, its telemetry first (both the lane's to
    take), or a HEARTBEAT too (the conversation's): the record is the same either way."""
    def mangle(k, raw):
        parts = _replies(raw)
        if k % 7 == 3:
            return parts[0]
        if k % 11 == 5:
            return b"".join(reversed(parts))
        if k % 13 == 6:
            return raw + _heartbeat(k)
        return raw
    _mangling_core(monkeypatch, mangle)
    lane, python = _both(tmp_path, load_scenario("position-step-10"), monkeypatch)
    _same(lane, python)
    frames = lane[1].frames
    beats = sum(1 for k in range(frames) if k % 13 == 6 and k % 11 != 5 and k % 7 != 3)
    # a heartbeat's frame, and the next (it waits behind that frame's telemetry)
    assert lane[1].lane_frames == frames - 2 * beats


def _earlier_seq(raw: bytes) -> bytes:
    """The answer to frame k claiming to answer frame k - 1 (ACTUATOR_SYNC's seq, its last bytes)."""
    parts = _replies(raw)
    answer = bytearray(parts[0])
    seq = int.from_bytes(answer[-4:], "little")
    answer[-4:] = (seq - 1).to_bytes(4, "little")
    return bytes(answer) + b"".join(parts[1:])


@pytest.mark.parametrize("abuse", ["second answer", "earlier seq"])
def test_lane_leaves_abuse_to_the_conversation(tmp_path, monkeypatch, abuse):
    """A second answer to frame 120, or an answer to 120 that names 119: the same failure, named
    the same way, at the same frame."""
    def mangle(k, raw):
        if k != 120:
            return raw
        return raw + _replies(raw)[0] if abuse == "second answer" else _earlier_seq(raw)
    _mangling_core(monkeypatch, mangle)
    lane, python = _both(tmp_path, load_scenario("position-step-10"), monkeypatch)
    _same(lane, python)
    assert lane[0].run_failed and "a second answer to frame" in lane[0].reason
    assert lane[1].lane_frames > 100


def test_lane_on_a_pty_records_what_the_python_path_records(tmp_path, monkeypatch):
    """At `process` the lane writes and reads the serial packets itself: the same record as the
    Python path's and as at sil (lockstep: every rung records alike)."""
    from bench.loop import lane as lane_module
    monkeypatch.setattr(lane_module, "WAIT_S", 30.0)   # a loaded machine's slow answers stay the lane's
    scn = load_scenario("position-step-10")
    lane, python = _both(tmp_path, scn, monkeypatch, rung="process")
    _same(lane, python)
    assert lane[1].lane_frames >= 0.9 * lane[1].frames
    sil = run_scenario(scn, "sil", tmp_path / "sil")
    assert sil.extra["record_sha256"] == lane[0].extra["record_sha256"]


def test_lane_calling_back_over_zenoh_records_what_the_python_path_records(tmp_path, monkeypatch):
    """At `zenoh` the lane calls back into Python for each frame's exchange: the same record."""
    from bench.loop import lane as lane_module
    monkeypatch.setattr(lane_module, "WAIT_S", 30.0)   # a loaded machine's slow answers stay the lane's
    scn = load_scenario("position-step-10", ["scenario.duration=1.5"])
    lane, python = _both(tmp_path, scn, monkeypatch, rung="zenoh")
    _same(lane, python)
    assert lane[1].lane_frames >= 0.9 * lane[1].frames


@pytest.mark.parametrize("abuse", ["duplicate", "reset", "unsent_telemetry", "garbage"])
def test_lane_on_a_pty_leaves_abuse_to_the_conversation(tmp_path, monkeypatch, abuse):
    """A program that abuses the protocol (tests/hostile_firmware.py) fails the same way, named
    the same way, with the lane reading its packets or without."""
    import shlex
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    monkeypatch.setenv("PYTHONPATH", str(root))
    cmd = (f"exec:{shlex.quote(sys.executable)} -m tests.hostile_firmware --port {{port}} "
           f"--abuse {abuse} {{set}}")
    scn = load_scenario("position-step-10", ["scenario.duration=1.0"])
    lane, python = _both(tmp_path, scn, monkeypatch, rung=cmd)
    _same(lane, python)
    if abuse == "garbage":   # a frame that does not decode is counted, never data
        assert lane[0].answers["unexpected"] > 0
    else:
        assert lane[0].run_failed


def test_lane_stops_at_a_stop_request(tmp_path):
    """A stop asked for from a listener ends the run within one block of frames."""
    import threading

    from bench.loop.lane import BLOCK_S
    stop = threading.Event()

    class Stopper:
        def row(self, group, t, row):
            if group == "actuators" and t >= 1.0:
                stop.set()

        def end(self, result):
            self.result = result
    st = Stopper()
    scn = load_scenario("position-step-10")
    v = run_scenario(scn, "sil", tmp_path / "r", listeners=[st], stop=stop)
    assert v.run_failed and "stopped by request" in v.reason
    assert 100 < st.result.frames <= 101 + 2 * BLOCK_S * scn.frame_rate
    assert st.result.lane_frames > 0


def test_block_flag_changes_are_the_row_by_row_ones():
    rng = np.random.default_rng(3)
    index = {"caught": 0, "detached": 2, "collided": 3, "holding_b": 5}
    truth = (rng.random((200, 6)) > 0.8).astype(float)
    truth[0, 0] = truth[57, 2] = np.nan   # a flag not yet known: no change from it, then one
    one, block = FlagEvents(index), FlagEvents(index)
    rows = [(i, kind) for i in range(100) for kind in one.changes(truth[i])]
    got = block.block_changes(truth[:40]) + [(i + 40, k) for i, k in block.block_changes(truth[40:100])]
    assert got == rows and rows
    assert one._last == block._last


def test_record_of_a_block_is_the_record_of_its_items():
    """RecordListener.block == the same block's items through expand()."""
    from bench.loop.schema import ACTUATOR_FIELDS
    from protocols import codec
    rng = np.random.default_rng(5)
    n = 30
    sensors = codec.signals("sensors")
    telemetry = codec.signals("telemetry")
    groups = {"plant": ("theta1", "theta2"), "sensors": tuple(sensors),
              "actuators": (*ACTUATOR_FIELDS, "answered"), "telemetry": tuple(telemetry)}
    has = [i % 4 != 2 for i in range(n)]
    tel_in = [None] + [bytes([i, 7]) if has[i - 1] else None for i in range(1, n)]
    b = FrameBlock(10, np.arange(10, 10 + n) * 0.01, rng.random((n, 2)),
                   rng.integers(0, 4000, (n, len(sensors))), rng.random((n, 5)),
                   [bytes([i, 1]) for i in range(n)], [bytes([i, 2]) for i in range(n)], tel_in,
                   rng.random((sum(p is not None for p in tel_in), len(telemetry))),
                   t_before=0.09, events=[(3, 0.13, "caught_on", {}), (9, 0.19, "caught_off", {})])
    whole, items = RecordListener(), RecordListener()
    for lst in (whole, items):
        lst.start(groups, {}, {})
        lst.row("plant", 0.0, np.array([1.0, 2.0]))   # a row before the block, one after
    whole.block(b)
    expand(b, items.row, items.frame, items.event)
    for lst in (whole, items):
        lst.row("plant", 0.5, np.array([3.0, 4.0]))
    a, c = whole.finish({}), items.finish({})
    assert a.digest() == c.digest()
    assert len(a.frames()) == 2 * n + sum(p is not None for p in tel_in)
    assert whole.plant_rows == n + 2


@pytest.mark.parametrize("one_by_one", ["none", "before", "between"])
def test_record_keeps_the_last_of_repeated_telemetry_from_blocks(one_by_one):
    """Blocks whose telemetry repeats bench times (the second starts inside the first) and rows
    that came one by one before or between them: the record keeps the last row of each time,
    as the same frames' items give it."""
    from protocols import codec
    telemetry = tuple(codec.signals("telemetry"))
    groups = {"telemetry": telemetry}
    rng = np.random.default_rng(9)

    def block(k0, t_before, n=6):
        tel_in = [bytes([k0, i]) for i in range(n)]
        return FrameBlock(k0, (k0 + np.arange(n)) * 0.01, np.zeros((n, 0)), np.zeros((n, 0)),
                          np.zeros((n, 5)), [b"s"] * n, [b"a"] * n, tel_in,
                          rng.random((n, len(telemetry))), t_before=t_before)

    blocks = [block(10, 0.09), block(14, 0.13)]     # telemetry at 0.09-0.14, then 0.13-0.18
    whole, items = RecordListener(), RecordListener()
    for lst in (whole, items):
        lst.start(groups, {}, {})
    row = tuple(rng.random(len(telemetry)))
    for i, b in enumerate(blocks):
        if (one_by_one, i) in (("before", 0), ("between", 1)):
            for lst in (whole, items):
                lst.row("telemetry", 0.14, row)
        whole.block(b)
        expand(b, items.row, items.frame, items.event)
    a, c = whole.finish({}), items.finish({})
    t, cols = a.group("telemetry")
    assert np.array_equal(t, np.unique(np.concatenate([b.telemetry_times() for b in blocks])))
    assert a.digest() == c.digest()
    assert np.array_equal(cols[telemetry[0]][4:], blocks[1].telemetry[:, 0])   # the later wins


class _Blocks:
    """A listener keeping the FrameBlocks it is given."""

    def __init__(self):
        self.blocks = []

    def block(self, b):
        self.blocks.append(b)


class _Frames:
    """A listener keeping the wire frames it is given one by one (the Python path's)."""

    def __init__(self):
        self.frames = []

    def frame(self, t, direction, kind, payload):
        self.frames.append((t, direction, kind, bytes(payload)))


@pytest.mark.parametrize("rung", ["sil", "process"])
def test_lanes_wire_columns_are_its_frames(tmp_path, rung, monkeypatch):
    """The wire columns the lane makes from its buffers (FrameBlock.wire), and the payload
    lists made from them, are the frames the Python path sends and receives for the same run,
    in its order (bench.loop.block.expand's)."""
    from bench.loop.block import WIRE_KINDS, expand
    from bench.loop.schema import DIRECTIONS
    got = _Blocks()
    run_scenario(load_scenario("damper"), rung, tmp_path / rung, listeners=[got], record=False)
    assert len(got.blocks) >= 4
    names = {v: k for k, v in DIRECTIONS.items()}
    columns, expanded = [], _Frames()
    for b in got.blocks:
        w = b.wire
        columns += [(t, names[d], WIRE_KINDS[k], p) for t, d, k, p in
                    zip(w.t.tolist(), w.direction.tolist(), w.kind.tolist(),
                        w.payloads(0, len(w.t)))]
        expand(b, lambda *_: None, expanded.frame, lambda *_: None)
    monkeypatch.setenv("BENCH_LANE", "python")
    python = _Frames()
    run_scenario(load_scenario("damper"), rung, tmp_path / f"{rung}-python", listeners=[python],
                 record=False)
    lockstep = [f for f in python.frames if f[2] in WIRE_KINDS]   # (not the handshake's)
    # (the last frame's telemetry comes after the last block, at the drain)
    assert len(columns) > 1000 and [f[2] for f in lockstep[len(columns):]] == ["telemetry"]
    assert columns == lockstep[:len(columns)]
    assert expanded.frames == columns


def test_lane_on_its_thread_records_what_it_records_one_block_after_another(tmp_path,
                                                                          monkeypatch):
    """A block run on the lane's thread while the listeners hear the one before, or each run
    after the one before is heard (BENCH_LANE=serial): the same record, answers and verdict, on
    the in-process core and on a firmware process."""
    for name, rung in (("damper", "sil"), ("position-step-10", "sil"),
                       ("position-step-10", "process")):
        scn = load_scenario(name)
        got = []
        for mode in ("thread", "serial"):
            if mode == "serial":
                monkeypatch.setenv("BENCH_LANE", "serial")
            res = _Result()
            v = run_scenario(scn, rung, tmp_path / f"{name}-{rung}-{mode}", listeners=[res])
            monkeypatch.delenv("BENCH_LANE", raising=False)
            got.append((v, res.result))
            assert res.result.lane_frames == res.result.frames
        (vt, rt), (vs, rs) = got
        assert vt.extra["record_sha256"] == vs.extra["record_sha256"]
        assert (vt.answers, vt.passed, vt.reason, rt.frames) == \
            (vs.answers, vs.passed, vs.reason, rs.frames)
        assert vt.extra["plant_events"] == vs.extra["plant_events"]


def test_each_block_is_heard_while_the_lane_runs_the_next(tmp_path, monkeypatch):
    """The order of a threaded run: block i + 1 started on the lane's thread, block i heard,
    then waited for; the listeners start while the first runs (and hear the handshake's frames
    then, before any block), the last is heard after the lane's last block."""
    from bench.loop.lane import Lane
    order = []
    start, wait = Lane.start, Lane.wait

    def started(self, k0, *args):
        start(self, k0, *args)
        order.append(("start", k0, self._started))

    def waited(self):
        stop, done = wait(self)
        order.append(("wait", done))
        return stop, done
    monkeypatch.setattr(Lane, "start", started)
    monkeypatch.setattr(Lane, "wait", waited)

    class Hears:
        def start(self, *_):
            order.append(("listeners start",))

        def frame(self, t, direction, kind, payload):
            if kind == "control":
                order.append((direction, codec.decode(frames.unpack(payload))[1]["message"]))

        def block(self, b):
            order.append(("hear", b.k0, b.t_next))
    run_scenario(load_scenario("damper"), "sil", tmp_path / "r", listeners=[Hears()])
    # each block but the last says the frame the run goes on to (t_next: the recorder closes
    # a chunk with the block's last frame when that one would)
    assert order == [("start", 0, True), ("listeners start",), ("to_firmware", "HELLO"),
                     ("from_firmware", "HELLO"), ("to_firmware", "START"), ("wait", 100),
                     ("start", 100, True), ("hear", 0, 1.0), ("wait", 200),
                     ("start", 200, True), ("hear", 100, 2.0), ("wait", 300),
                     ("start", 300, True), ("hear", 200, 3.0), ("wait", 400),
                     ("hear", 300, None), ("to_firmware", "STOP")]


def test_each_blocks_noise_is_drawn_while_the_block_before_runs(tmp_path, monkeypatch):
    """The noise rows a block needs are drawn while the lane runs the block before it (in
    wait(), before joining its thread), not when the block starts with the lane idle: only the
    first block's are drawn at its start. (The rows are the same: the record's digest, test
    above and bench/sensors' tests.)"""
    from bench.loop.lane import Lane
    from bench.sensors.suite import _NoiseBlocks
    where, draws = [None], []
    draw, begin, wait = _NoiseBlocks._draw, Lane._begin, Lane.wait

    def drawn(self, n):
        draws.append(where[0])
        return draw(self, n)

    def within(name, fn):
        def call(self, *args):
            where[0] = (name, self.io.k0)
            try:
                return fn(self, *args)
            finally:
                where[0] = None
        return call
    monkeypatch.setattr(_NoiseBlocks, "_draw", drawn)
    monkeypatch.setattr(Lane, "_begin", within("start", begin))
    monkeypatch.setattr(Lane, "wait", within("wait", wait))
    v = run_scenario(load_scenario("position-step-10", ["scenario.duration=10"]), "sil",
                     tmp_path / "r", record=False)
    assert v.passed and v.extra["frames"] == 1000
    # 1000 rows: 4 blocks of _NoiseBlocks.ROWS; the lane's blocks of 100 frames need the second
    # from frame 200 on, drawn while frames 100-199 run, the third for 500 while 400-499 run ...
    assert draws == [("start", 0), ("wait", 100), ("wait", 400), ("wait", 600)]


def test_a_listener_that_fails_to_start_ends_the_run_before_any_frame(tmp_path, monkeypatch):
    """A listener whose start fails (it starts while the lane's first block runs): the run ends
    at frame 0, that block is no part of the record, and the archive is whole and says so;
    the same serially and on the Python path."""
    from bench.record import open_archive

    class Fails:
        name = "fails"

        def start(self, *_):
            raise RuntimeError("no room for the drawing")

        def block(self, b):
            raise AssertionError("a listener that did not start hears no block")
    for mode in ("thread", "serial", "python"):
        monkeypatch.setenv("BENCH_LANE", mode) if mode != "thread" else None
        res = _Result()
        v = run_scenario(load_scenario("damper"), "sil", tmp_path / mode,
                         listeners=[Fails(), res])
        monkeypatch.delenv("BENCH_LANE", raising=False)
        assert v.run_failed and "fails failed: no room for the drawing" in v.reason
        assert res.result.frames == 0 and v.bench_s == 0.0
        assert len(res.result.record.group("plant")[0]) == 0
        said = [codec.decode(frames.unpack(p))[1]["message"]
                for _, _, p in res.result.record.frames()]
        assert sorted(said) == ["HELLO", "HELLO", "START", "STOP"]   # no sensor frame, no answer
        a = open_archive(tmp_path / mode / "run.mcap")
        assert a.complete and a.partial is None and len(a.channel("plant.theta1")[0]) == 0


def test_a_listener_failing_ends_the_run_where_the_block_it_failed_on_ends(tmp_path,
                                                                           monkeypatch):
    """A listener that fails on block [100, 200): the record ends at frame 200, whatever the
    lane ran meanwhile; the plant's events after it (the damper's catch at 2.34 s) are not the
    run's. Serially the same."""
    class Fails:
        name = "fails"

        def block(self, b):
            if b.k0 >= 100:
                raise RuntimeError("the disk is full")
    scn = load_scenario("damper")
    got = []
    for mode in ("thread", "serial"):
        if mode == "serial":
            monkeypatch.setenv("BENCH_LANE", "serial")
        res = _Result()
        v = run_scenario(scn, "sil", tmp_path / mode, listeners=[Fails(), res])
        monkeypatch.delenv("BENCH_LANE", raising=False)
        assert v.run_failed and "fails failed: the disk is full" in v.reason
        assert res.result.frames == 200 and v.bench_s == 2.0
        events = v.extra["plant_events"]
        assert any("lets go" in e for e in events) and not any("catch" in e for e in events)
        got.append(v)
    assert got[0].extra["record_sha256"] == got[1].extra["record_sha256"]
    assert got[0].answers == got[1].answers
