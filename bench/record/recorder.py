"""McapRecorder: the loop listener that streams a run into an MCAP archive as it happens.

    rec = McapRecorder("runs/x/run.mcap", {"scenario": "damper", "seed": "1"}, scales=suite.scales)
    Loop(side, link, cfg, listeners=[rec]).run()      # start .. frame/row/event .. end
    rec.verdict(verdict.to_json())                    # optional, with close_on_end=False
    rec.close()

Topics: /plant /sensors (counts; the reader derives sensors_si, the same samples in SI, from them
and the layout's scales) /actuators /telemetry, /wire (every frame both ways, raw bytes) and /events. Rows and frames are
kept in memory until the chunk closes, then written as one batch message per topic (by column,
protobuf: bench.record.schemas): a frame costs list appends, a chunk a few array conversions.
A block of lockstep frames (bench.loop.block.FrameBlock, the native lane's) comes whole to
block(): its arrays are held as slices, and it is split where the flush policy closes a chunk;
the archive is the one its per-item calls would give. Events are one message each (JSON),
written as they come. For Foxglove (bench.record.foxglove): /robot, the robot as a
foxglove.SceneUpdate per frame drawn, made by column at each chunk, and /log, each event as a
foxglove.Log. The file is written by bench.record.mcap_writer (the `mcap` package's bytes, for a
fraction of its cost) through bench.record.sink; a run imports neither the `mcap` package nor
google.protobuf.

Time: every message's log_time (and publish_time) is bench time in ns since the run's start (in
lockstep and in real time alike; real time's bench time follows the wall clock), never earlier
than the last on its channel; a batch's first row's bench time, an event's own. The wall clock
when it was written is the message's `wall_ns` field (JSON channels).

Flush policy (docs/recording.md): a chunk is closed and written when bench time has moved on
FLUSH_BENCH_S since the last one, or FLUSH_WALL_S of wall time has passed, or it holds
CHUNK_ROWS plant rows; so a SIGKILL loses at most the chunk in progress.
"""

from __future__ import annotations

import json
import math
import time
from itertools import accumulate, chain
from pathlib import Path

import numpy as np
import orjson

from bench import __version__
import bench.record.foxglove as FG
import bench.record.schemas as S
from bench.loop.block import WIRE_KINDS, wire
from bench.loop.schema import DIRECTIONS
from bench.record.mcap_writer import Writer
from bench.record.sink import ArchiveWriteError, Sink

FLUSH_WALL_S = 1.0
FLUSH_BENCH_S = FLUSH_WALL_S   # a chunk spans at most a second, of wall or of bench time (a chunk
                               # costs its indexes and batches: docs/recording.md, flush policy)
CHUNK_BYTES = 1 << 20       # the mcap writer's own bound on a chunk
CHUNK_ROWS = 2000           # rows of the pacing group held before a chunk closes (1 kHz: 2 s)
COMPRESSION = "lz4"         # a chunk's compression: a quarter of zstd level 1's time on a run's
                            # chunks (the main thread's largest single call), a third more bytes
                            # (docs/recording.md); compression="zstd" where size counts more
ZSTD_LEVEL = 1              # zstd's fastest positive level: a quarter less work than its default
                            # 3, a file ≈ 4 % larger (docs/recording.md)
PROFILE = "brachiator-bench"
LAYOUT = "bench.layout"     # metadata record: groups, units, choices, scales, flush policy
RUN = "bench.run"           # metadata record: the caller's metadata (text values)
RESULT = "bench.result"     # metadata record: how the run ended
VERDICT = "bench.verdict"   # metadata record: the verdict, when given
TIMING = "bench.timing"     # metadata record: the run's wall-time series (RunRecord.timing)
RECOVERED = "bench.recovered"   # metadata record: in a recovered copy, what the source had lost


def _json(v) -> str:
    """JSON text of metadata values (orjson: numpy arrays as lists; NaN as null)."""
    return orjson.dumps(v, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS).decode()


def _text(v) -> str:
    return v if isinstance(v, str) else json.dumps(v, default=str)


def _scale_table(scales) -> dict:
    return {n: {"lsb": s.lsb, "zero": s.zero, "si_zero": s.si_zero, "unit": s.unit}
            for n, s in scales.items()}


def _matrix(rows: list, width: int) -> np.ndarray:
    """(len(rows), width) float64 of a chunk's rows: numpy rows (the plant's) joined, rows of
    Python numbers read in one pass (np.array on a list of tuples costs twice as much). A row
    of another width is a ValueError, as np.array's."""
    if set(map(len, rows)) != {width}:
        raise ValueError(f"rows of {sorted(set(map(len, rows)))} values for {width} signals")
    n = len(rows)
    if type(rows[0]) is np.ndarray:
        m = np.concatenate(rows)
    else:
        m = np.fromiter(chain.from_iterable(rows), np.float64, n * width)
    return m.astype(np.float64, copy=False).reshape(n, width)


def default_scales():
    from bench.sensors import SensorSuite
    return SensorSuite().scales


class McapRecorder:
    """Loop listener writing an MCAP archive. Failures to write raise ArchiveWriteError (an
    OSError) naming the file; the loop then ends the run, and the archive stays readable."""

    name = "recorder"

    def __init__(self, path, metadata: dict | None = None, *, scales=None,
                 close_on_end: bool = True, compression: str | None = None,
                 flush_bench_s: float = FLUSH_BENCH_S, flush_wall_s: float = FLUSH_WALL_S,
                 chunk_bytes: int = CHUNK_BYTES, log_time=None, parameters=None):
        self.path = Path(path)
        # log_time(t_bench) -> ns; default: bench time, ns since the run's start
        self._log_time = FG.bench_ns if log_time is None else log_time
        self._last_log: dict[int, int] = {}      # channel -> its last log_time (never backwards)
        self._parameters = parameters            # the /robot drawing's (the line): _begin's
        self._scene = None                       # made by _begin, with the fixed channels
        self.metadata = {str(k): _text(v) for k, v in (metadata or {}).items()}
        self._scales = scales
        self.close_on_end = close_on_end
        self.flush_bench_s, self.flush_wall_s = flush_bench_s, flush_wall_s
        compression = COMPRESSION if compression is None else compression
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression {compression!r}: zstd, lz4 or none")
        self.sink = Sink(self.path)
        self.writer = Writer(self.sink, chunk_size=chunk_bytes, compression=compression,
                             level=ZSTD_LEVEL)
        self._closed = False
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[tuple, int] = {}
        self._names: dict[str, tuple[str, ...]] = {}
        self._seq: dict[int, int] = {}
        # held since the last chunk: per group, rows as they came (row()) and (t, matrix)
        # pieces (blocks, and rows settled before a block), in order; the wire's frames
        self._rows: dict[str, tuple[list, list]] = {}    # group -> (t, rows)
        self._pieces: dict[str, list] = {}               # group -> [(t (n,), m (n, signals))]
        self._held_pieces = 0                            # the pacing group's rows in pieces
        self._wire_buf: list[tuple] = []     # frames as they came: (t_bench, direction, kind, payload)
        self._wire_pieces: list[tuple] = []  # then by column: (t, direction, kind code, length, blob)
        self._kind_code = {k: i for i, k in enumerate(WIRE_KINDS)}   # a block's kinds keep theirs
        self._scene_plan = None              # where the scene's columns are in the plant rows
        self._groups: tuple[str, ...] = ()   # the loop's groups (start), in order
        self._last_flush_t = -math.inf
        self._last_flush_wall = time.monotonic()
        self._fsm_index = None
        self._fsm_last = None
        self._choices: dict = {}
        self._clock_group = "plant"   # the group whose rows pace the flushes (one row a frame)
        self.messages = 0
        self.t_last = 0.0
        self._t_end = 0.0      # run_end's bench time: the verdict comes after it
        # the header and the run's metadata on disk at once (a run killed in its handshake
        # leaves an archive that says whose it was)
        self.writer.start(profile=PROFILE, library=f"brachiator-bench {__version__} / bench.record.mcap_writer")
        self._guard(self.writer.add_metadata, RUN, self.metadata)

    def _begin(self) -> None:
        """The fixed channels and the robot's drawing: at start() (which the loop makes while
        its first lane block runs), or at close()."""
        if self._scene is not None:
            return
        self._scene = FG.Scene(self._parameters)
        self._wire = self._channel(S.WIRE_TOPIC, S.WIRE_FRAMES, S.BATCHES_FDS, S.BATCH_ENCODING,
                                   S.BATCH_ENCODING)
        self._events = self._channel(S.EVENTS_TOPIC, "bench.event", S.EVENT_SCHEMA)
        self._robot = self._channel(FG.ROBOT_TOPIC, *FG.schema(FG.SCENE_UPDATE), FG.MESSAGE_ENCODING,
                                    FG.SCHEMA_ENCODING)
        self._log = self._channel(FG.LOG_TOPIC, *FG.schema(FG.LOG), FG.MESSAGE_ENCODING,
                                  FG.SCHEMA_ENCODING)

    # -- plumbing ---------------------------------------------------------------------------------
    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except ArchiveWriteError:
            raise
        except OSError as exc:   # an error that did not come through the sink (should not happen)
            raise ArchiveWriteError(f"cannot write {self.path}: {exc}") from None

    def _channel(self, topic: str, schema_name: str, schema: bytes, encoding: str = S.MESSAGE_ENCODING,
                 schema_encoding: str = S.SCHEMA_ENCODING, meta: dict | None = None) -> int:
        key = (schema_name, schema_encoding)        # (each group's batches: one bench.Rows schema)
        sid = self._schema_ids.get(key)
        if sid is None:
            sid = self._schema_ids[key] = self.writer.register_schema(schema_name, schema_encoding,
                                                                      schema)
        cid = self.writer.register_channel(topic, encoding, sid, meta or {})
        self._seq[cid] = 0
        self._last_log[cid] = 0
        return cid

    def _put(self, cid: int, t_bench: float, data: bytes) -> None:
        """One message at bench time t_bench (log_time = publish_time, never before the
        channel's last: a state change derived at a chunk's end may be older than an event)."""
        seq = self._seq[cid] = self._seq[cid] + 1
        t = self._last_log[cid] = max(self._last_log[cid], self._log_time(t_bench))
        try:
            self.writer.add_message(cid, t, data, t, seq)
        except ArchiveWriteError:
            raise
        except OSError as exc:   # as _guard
            raise ArchiveWriteError(f"cannot write {self.path}: {exc}") from None
        self.messages += 1

    def _put_all(self, cid: int, t_bench: list, ns: list | None, data: list) -> None:
        """_put of each data at its t_bench, in order (a chunk's /robot); ns: those times as
        bench_ns when known."""
        if not data:
            return
        if ns is None or self._log_time is not FG.bench_ns:
            ns = list(map(self._log_time, t_bench))
        times = list(accumulate(ns, max, initial=self._last_log[cid]))[1:]   # never backwards
        try:
            self.writer.add_many(cid, times, data, self._seq[cid] + 1)
        except ArchiveWriteError:
            raise
        except OSError as exc:   # as _guard
            raise ArchiveWriteError(f"cannot write {self.path}: {exc}") from None
        self._seq[cid] += len(data)
        self._last_log[cid] = times[-1]
        self.messages += len(data)

    def _put_scene(self, t: np.ndarray, m: np.ndarray) -> None:
        """The chunk's /robot messages: made in C with their records when the native library
        is there and log_time is bench time, else by numpy (the same bytes)."""
        cid = self._robot
        made = None if self._log_time is not FG.bench_ns else self._scene.records(
            t, m, self._scene_plan, cid, self._seq[cid] + 1, self._last_log[cid])
        if made is None:
            self._put_all(cid, *self._scene.draw(t, m, self._scene_plan))
            return
        records, offsets, times = made
        if not offsets:
            return
        self._guard(self.writer.add_records, cid, records, offsets, times)
        self._seq[cid] += len(offsets)
        self._last_log[cid] = times[-1]
        self.messages += len(offsets)

    def _due(self, t_bench: float, held: int) -> bool:
        """The flush policy, checked at each row of the pacing group (`held` rows of it held)."""
        return (t_bench - self._last_flush_t >= self.flush_bench_s
                or time.monotonic() - self._last_flush_wall >= self.flush_wall_s
                or held >= CHUNK_ROWS)

    def _new_chunk(self, t_bench: float) -> None:
        """Close the chunk before a pacing row at t_bench (a chunk starts with its first frame)."""
        self.flush()
        self._last_flush_t, self._last_flush_wall = t_bench, time.monotonic()

    def flush(self) -> None:
        """Write the rows and frames held as batches, close the chunk and write it (it survives
        a SIGKILL from then on)."""
        self._write_batches()
        self._guard(self.writer.flush)

    def _settle(self) -> None:
        """Rows held as they came become pieces (before a block's, to keep their order)."""
        for group, (ts, rows) in self._rows.items():
            if ts:
                m = _matrix(rows, len(self._names[group]))
                self._pieces[group].append((np.array(ts, dtype=np.float64), m))
                if group == self._clock_group:
                    self._held_pieces += len(ts)
                ts.clear()
                rows.clear()

    def _held(self, group: str):
        """(t, m) of the group's rows held, in order, and none held after; None if none."""
        ts, rows = self._rows[group]
        pieces = self._pieces[group]
        if ts:
            pieces.append((np.array(ts, dtype=np.float64), _matrix(rows, len(self._names[group]))))
            ts.clear()
            rows.clear()
        if not pieces:
            return None
        t, m = pieces[0] if len(pieces) == 1 else \
            (np.concatenate([p[0] for p in pieces]), np.concatenate([p[1] for p in pieces]))
        pieces.clear()
        return t, m

    def _write_batches(self) -> None:
        self._held_pieces = 0
        for group in self._groups:
            held = self._held(group)
            if held is None:
                continue
            t, m = held
            self.t_last = max(self.t_last, float(t.max()))
            wall = time.time_ns()
            t0 = float(t[0])
            self._put(self._channels[group], t0, S.encode_rows(self._names[group], t, m, wall))
            if group == "plant":
                self._put_scene(t, m)
            elif group == "telemetry" and self._fsm_index is not None:
                self._state_events(t, m[:, self._fsm_index])
        self._settle_wire()
        if self._wire_pieces:
            pieces, self._wire_pieces = self._wire_pieces, []
            t, direction, kind, lengths = (np.concatenate([p[i] for p in pieces]) for i in range(4))
            self._put(self._wire, float(t[0]), S.encode_wire_columns(
                t, direction, kind, tuple(self._kind_code), lengths,
                b"".join(p[4] for p in pieces), time.time_ns()))

    def _settle_wire(self) -> None:
        """The wire's frames held as they came become a piece (before a block's: in order)."""
        if self._wire_buf:
            wt, wd, wk, wp = zip(*self._wire_buf)
            self._wire_buf = []
            code = self._kind_code
            for k in set(wk) - code.keys():
                code[k] = len(code)
            self._wire_pieces.append((np.array(wt, dtype=np.float64),
                                      np.array([DIRECTIONS[d] for d in wd], dtype=np.uint8),
                                      np.array([code[k] for k in wk], dtype=np.uint8),
                                      np.fromiter(map(len, wp), dtype=np.intp, count=len(wp)),
                                      b"".join(wp)))

    def _state_events(self, t: np.ndarray, codes: np.ndarray) -> None:
        """Live state changes, in arrival order (for viewers; the loop's record derives its own)."""
        names = self._choices.get("telemetry.fsm_state", {})
        codes = codes.astype(int)
        changed = np.empty(len(codes), dtype=bool)     # a row whose state is not the one before
        changed[1:] = codes[1:] != codes[:-1]
        changed[0] = self._fsm_last is None or codes[0] != self._fsm_last
        for i in np.flatnonzero(changed).tolist():
            st = int(codes[i])
            self._write_event(float(t[i]), "state", "recorder", {"state": names.get(st, st)})
        self._fsm_last = int(codes[-1])

    def _add_group(self, group: str, names, units: dict) -> None:
        unit_map = {n: units.get(f"{group}.{n}", "") for n in names}
        self._channels[group] = self._channel(
            S.group_topic(group), S.ROWS, S.BATCHES_FDS, S.BATCH_ENCODING, S.BATCH_ENCODING,
            meta={"signals": _json(list(names)), "units": _json(unit_map)})
        self._names[group] = tuple(names)
        self._rows[group] = ([], [])
        self._pieces[group] = []

    # -- listener interface -----------------------------------------------------------------------
    def start(self, groups: dict, units: dict, choices: dict) -> None:
        self._begin()
        scales = self._scales if self._scales is not None else default_scales()
        units = dict(units)
        groups = {g: tuple(n) for g, n in groups.items()}
        self._clock_group = "plant" if "plant" in groups else next(iter(groups), "plant")
        for g, names in groups.items():
            if g == "sensors":
                for n in names:
                    units.setdefault(f"sensors.{n}", "counts")
            self._add_group(g, names, units)
        self._groups = tuple(groups)
        self._scene_plan = self._scene.columns(list(groups.get("plant", ())))
        tel = groups.get("telemetry", ())
        self._fsm_index = tel.index("fsm_state") if "fsm_state" in tel else None
        self._choices = {k: {int(c): n for c, n in v.items()} for k, v in choices.items()}
        layout = {"groups": _json({g: list(n) for g, n in groups.items()}),
                  "units": _json(units),
                  "choices": _json({k: {str(c): n for c, n in v.items()} for k, v in choices.items()}),
                  "scales": _json(_scale_table(scales)),
                  "flush": _json({"bench_s": self.flush_bench_s, "wall_s": self.flush_wall_s}),
                  # log_time is bench time; the wall clock at the start, to place it in the day
                  "time": _json({"log_time": "bench_ns", "wall_start_ns": time.time_ns()})}
        self._guard(self.writer.add_metadata, LAYOUT, layout)

    def frame(self, t_bench: float, direction: str, kind: str, payload: bytes) -> None:
        self._wire_buf.append((t_bench, direction, kind,
                               payload if type(payload) is bytes else bytes(payload)))

    def row(self, group: str, t_bench: float, row) -> None:
        ts, rows = self._rows[group]
        if group == self._clock_group and self._due(t_bench, len(ts) + self._held_pieces):
            self._new_chunk(t_bench)
        ts.append(t_bench)
        rows.append(row)

    def block(self, b) -> None:
        """A block of lockstep frames (bench.loop.block.FrameBlock), held as the per-item calls
        of expand(b) would hold them: the same rows, frames and events, and a chunk closed
        before each frame where the flush policy says so (a block split there), and after the
        block's last frame when the policy would close it before the next (b.t_next, the frame
        the loop runs after the block). The wall-time rule is checked at the block's start and
        end (its frames arrive at once)."""
        if b.n == 0:
            return
        self._settle()
        self._settle_wire()
        t = np.asarray(b.t, dtype=np.float64)
        w = wire(b)
        # the telemetry rows of frames [0, i): tel_upto[i] (a frame's items are 2, and its
        # telemetry); their bench time (the frame before's)
        tel_upto = w.first - 2 * np.arange(b.n + 1)
        tel_t = b.telemetry_times()      # (from w, which wire(b) keeps on the block)
        events = iter(b.events)
        ev = next(events, None)
        a = 0
        if self._due(float(t[0]), self._held_pieces):
            self._new_chunk(float(t[0]))
        while a < b.n:
            # the next frame that closes the chunk: bench time, or the pacing rows held
            later = np.flatnonzero(t[a + 1:] - self._last_flush_t >= self.flush_bench_s)
            c = min(a + 1 + int(later[0]) if len(later) else b.n, a + CHUNK_ROWS - self._held_pieces)
            ev = self._hold(b, w, t, a, c, tel_upto, tel_t, ev, events)
            a = c
            if a < b.n:
                self._new_chunk(float(t[a]))
        if b.t_next is not None and self._due(b.t_next, self._held_pieces):
            # the next frame would close the chunk: closed now, the same chunk, written while
            # the lane runs the next block rather than after it
            self._new_chunk(b.t_next)

    def _hold(self, b, w, t, a: int, c: int, tel_upto, tel_t, ev, events):
        """Hold frames a .. c - 1 of block b (one chunk's); write their events. Returns the
        block's next event not written."""
        while ev is not None and ev[0] < c:
            self._write_event(ev[1], ev[2], "loop", ev[3])
            ev = next(events, None)
        put = self._pieces
        put["plant"].append((t[a:c], b.plant[a:c]))
        put["sensors"].append((t[a:c], b.sensors[a:c].astype(np.float64)))
        j, k = int(tel_upto[a]), int(tel_upto[c])
        if k > j:
            put["telemetry"].append((tel_t[j:k], b.telemetry[j:k]))
        put["actuators"].append((t[a:c], b.actuators[a:c]))
        if self._clock_group == "plant":
            self._held_pieces += c - a
        i, j = int(w.first[a]), int(w.first[c])      # the frames' wire items (w: wire(b))
        self._wire_pieces.append((w.t[i:j], w.direction[i:j], w.kind[i:j],
                                  np.diff(w.offset[i:j + 1]), w.blob[w.offset[i]:w.offset[j]]))
        return ev

    def event(self, t_bench: float, kind: str, info: dict) -> None:
        self._write_event(t_bench, kind, "loop", info)

    def _write_event(self, t_bench, kind, source, info) -> None:
        from bench.files import to_json_value
        info = to_json_value(dict(info))
        self._put(self._events, t_bench, S.encode_event(t_bench, kind, source, info, time.time_ns()))
        self._put(self._log, t_bench, FG.log_message(t_bench, kind, source, info))

    def end(self, result) -> None:
        self._write_batches()   # the last rows before run_end, as they came
        info = {"reason": result.reason, "lost": bool(result.lost), "bench_s": result.bench_s,
                "frames": result.frames, "answers": result.answers.to_json()}
        self._t_end = max(self._t_end, result.bench_s)
        self._write_event(result.bench_s, "run_end", "recorder", info)
        self.write_result({**info, "scalars": getattr(result.record, "scalars", {})})
        timing = getattr(result.record, "timing", None)
        if timing:   # wall-time figures (answer latency, tick lateness): outside the digest
            self._guard(self.writer.add_metadata, TIMING,
                        {k: _json(np.asarray(v, dtype=np.float64)) for k, v in timing.items()})
        if self.close_on_end:
            self.close()

    def write_result(self, info: dict) -> None:
        """How the recording ended (bench.result): a reader takes an archive without it for
        part of a run (bench.record.reader.Archive.partial)."""
        self._guard(self.writer.add_metadata, RESULT, {k: _text(v) for k, v in info.items()})

    def verdict(self, verdict: dict) -> None:
        """Keep the verdict (call before close(); give the recorder close_on_end=False). It is
        the run's last event: at run_end's bench time (after the last row's)."""
        held = [max(ts) for ts, _ in self._rows.values() if ts]    # rows not written yet
        held += [float(t.max()) for pieces in self._pieces.values() for t, _ in pieces]
        self._write_event(max(self.t_last, self._t_end, *held), "verdict", "recorder", verdict)
        self._guard(self.writer.add_metadata, VERDICT, {k: _text(v) for k, v in verdict.items()})

    def close(self) -> None:
        """Finish the archive (summary and index); safe to call twice, and after a failure."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.sink.failed is None:
                self._begin()   # (closed before the run started: an empty archive, whole)
                self._write_batches()   # what a failed or interrupted run still holds
                self._guard(self.writer.finish)
        finally:
            self.sink.close()
