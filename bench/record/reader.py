"""Reading an archive back: every channel as numpy arrays, the wire frames, events, metadata.

    a = open_archive("runs/damper/run.mcap")
    t, theta1 = a.channel("plant.theta1")        # float64 arrays, exactly as recorded
    a.frames()                                   # [(t_bench, direction, payload)], the loop's order
    a.to_run_record()                            # a bench.loop.record.RunRecord (same digest())

The file is read record by record (mcap's StreamReader, chunk CRCs checked), so an archive cut
short (a SIGKILLed recorder, a full disk) reads up to its last whole chunk: `complete` is then
False and `damage` says where the reading stopped. No length field decides an allocation: a
record or chunk that declares more bytes than the file has left (or a chunk more than
MAX_CHUNK_BYTES uncompressed) is damage too. Group layouts come from the channels' own JSON
Schemas, so any archive in this format reads, whoever wrote it (the loop, the robot-log import).

`Archive.partial` says why an archive holds only part of a run; `open_run(DIR)` is every reader's
way into a run folder (replay, export, view, sysid, campaign): its run.mcap when whole, a partial
one only when asked.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from bench.errors import RunFailure, UserInputError
import bench.record.schemas as S
from bench.record.foxglove import TOPICS as VIEW_TOPICS
from bench.record.recorder import LAYOUT, RECOVERED, RESULT, RUN, TIMING, VERDICT
from bench.sensors.scale import counts_to_si

ROW_GROUP_ORDER = ("plant", "sensors", "sensors_si", "actuators", "telemetry")
# A chunk decompresses into at most this many bytes: far above any writer's chunk (the
# recorder's are 1 MiB), far below what a damaged size field can claim (2^40).
MAX_CHUNK_BYTES = 256 << 20


class ArchiveError(UserInputError):
    """An archive that cannot be opened at all (not MCAP, not this bench's layout)."""


class PartialDataError(RunFailure):
    """A run folder whose only readable record is part of the run (exit 1): the reader says
    what is missing instead of handing on part of a run as if it were all of it."""


class DeclaredLengthError(McapError):
    """A length field claiming more bytes than the file (or a chunk) can hold."""


class _Bounded:
    """The file as mcap's StreamReader reads it, each read checked against what is left, so a
    length field of 2^40 is damage named in one line, not a 1 TiB allocation (MemoryError)."""

    def __init__(self, fh, size: int):
        self._fh, self._size = fh, size

    def read(self, n: int) -> bytes:
        at = self._fh.tell()
        if n > self._size - at:
            raise DeclaredLengthError(f"{n} bytes declared at byte {at}, past the end of the "
                                      f"file ({self._size - at} bytes left)")
        return self._fh.read(n)


@dataclass
class _Topic:
    channel: Channel
    schema: Schema | None
    log_time: list = field(default_factory=list)
    data: list = field(default_factory=list)


def _decode_errors():
    errs: list[type] = [McapError, struct.error, ValueError, EOFError, zlib.error]
    try:
        import zstandard
        errs.append(zstandard.ZstdError)
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401
        errs.append(RuntimeError)    # lz4.frame raises RuntimeError on truncated input
    except ImportError:
        pass
    return tuple(errs)


_DECODE_ERRORS = _decode_errors()


def scan(path) -> dict:
    """Every whole record of an MCAP file, tolerating a cut-short tail. Returns a dict with
    schemas, channels, topics (messages by topic in file order), metadata, chunks, complete, damage."""
    path = Path(path)
    if not path.is_file():
        raise ArchiveError(f"{path}: no such archive")
    out = {"schemas": {}, "channels": {}, "topics": {}, "metadata": {}, "chunks": 0,
           "complete": False, "damage": None, "footer": False, "messages": 0, "order": [], "indexed": False,
           "metadata_order": []}
    with open(path, "rb") as fh:
        head = fh.read(8)
        if head[:5] != b"\x89MCAP":
            raise ArchiveError(f"{path}: not an MCAP file")
        fh.seek(0)
        size = path.stat().st_size
        reader = StreamReader(_Bounded(fh, size), validate_crcs=True, emit_chunks=True,
                              record_size_limit=size)
        it = reader.records
        topics: dict[int, _Topic] = {}
        while True:
            pos = fh.tell()
            try:
                rec = next(it)
            except StopIteration:
                out["complete"] = out["footer"]
                break
            except _DECODE_ERRORS as exc:
                out["damage"] = f"stopped reading at byte {pos}: {type(exc).__name__}: {exc}"
                break
            if isinstance(rec, Chunk):
                try:
                    inner = list(_chunk_records(rec))
                except _DECODE_ERRORS as exc:
                    out["damage"] = f"chunk at byte {pos} unreadable: {type(exc).__name__}: {exc}"
                    break
                out["chunks"] += 1
                for r in inner:
                    _take(r, out, topics)
            else:
                _take(rec, out, topics)
                if isinstance(rec, Footer):
                    out["footer"] = True
                    out["indexed"] = rec.summary_start != 0
    out["topics"] = {t.channel.topic: t for t in topics.values()}
    return out


def _chunk_records(chunk: Chunk):
    """The records of a chunk, decompressed into no more than the size it declares (itself at
    most MAX_CHUNK_BYTES): mcap's own breakup would allocate whatever a size field says."""
    from dataclasses import replace

    from mcap.stream_reader import breakup_chunk
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise DeclaredLengthError(f"the chunk declares {size} bytes uncompressed (more than "
                                  f"{MAX_CHUNK_BYTES}, the most this reader accepts)")
    data = _decompress(chunk.compression, chunk.data, size)
    if len(data) > size:
        raise DeclaredLengthError(f"the chunk holds more than the {size} bytes it declares")
    return breakup_chunk(replace(chunk, compression="", data=data), validate_crc=True)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """At most size + 1 bytes of the chunk's records, 1 MiB at a time (one more than declared
    is enough to know the declaration is false)."""
    if compression == "":
        return data
    step = 1 << 20
    pieces, total = [], 0
    if compression == "zstd":
        import zstandard
        with zstandard.ZstdDecompressor().stream_reader(data) as r:
            while total <= size and (piece := r.read(min(step, size + 1 - total))):
                pieces.append(piece)
                total += len(piece)
    elif compression == "lz4":
        import lz4.frame
        d = lz4.frame.LZ4FrameDecompressor()
        src = data
        while total <= size and not d.eof:
            piece = d.decompress(src, max_length=min(step, size + 1 - total))
            src = b""
            if not piece:
                break
            pieces.append(piece)
            total += len(piece)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    return b"".join(pieces)


def _take(rec, out, topics) -> None:
    if isinstance(rec, Schema):
        out["schemas"][rec.id] = rec
    elif isinstance(rec, Channel):
        out["channels"][rec.id] = rec
        if rec.id not in topics:
            topics[rec.id] = _Topic(rec, out["schemas"].get(rec.schema_id))
    elif isinstance(rec, Message):
        t = topics.get(rec.channel_id)
        if t is not None:
            t.log_time.append(rec.log_time)
            t.data.append(rec.data)
            out["messages"] += 1
            out["order"].append(rec)
    elif isinstance(rec, Metadata):
        out["metadata"][rec.name] = dict(rec.metadata)
        out["metadata_order"].append(rec)
    elif isinstance(rec, DataEnd):
        pass


class Archive:
    def __init__(self, path):
        self.path = Path(path)
        s = scan(self.path)
        self._scan = s
        self.complete: bool = s["complete"]
        self.damage: str | None = s["damage"]
        self.indexed: bool = s["indexed"]      # has a summary (chunk index); recover adds one
        self.chunks: int = s["chunks"]
        self.message_count: int = s["messages"]
        md = s["metadata"]
        self.metadata: dict[str, str] = md.get(RUN, {})
        lay = md.get(LAYOUT, {})
        try:
            self.layout = {k: json.loads(v) for k, v in lay.items()}
        except ValueError as exc:
            raise ArchiveError(f"{self.path}: its layout metadata is damaged ({exc})") from None
        self.result = {k: _maybe_json(v) for k, v in md.get(RESULT, {}).items()}
        self.verdict = {k: _maybe_json(v) for k, v in md.get(VERDICT, {}).items()} or None
        self._topics = s["topics"]
        self._names: dict[str, tuple[str, ...]] = {}
        self.units: dict[str, str] = {}
        for topic, tp in self._topics.items():
            if topic in (S.WIRE_TOPIC, S.EVENTS_TOPIC, *VIEW_TOPICS) or tp.schema is None:
                continue
            try:   # a channel this bench did not write, or damaged metadata: say so, once
                g = S.topic_group(topic)
                if tp.schema.encoding == S.BATCH_ENCODING:     # bench.Rows: names in its metadata
                    names = tuple(json.loads(tp.channel.metadata["signals"]))
                    unit_of = json.loads(tp.channel.metadata.get("units", "{}"))
                    units = {n: unit_of.get(n, "") for n in names}
                else:                                          # before: a JSON Schema per group
                    schema = json.loads(tp.schema.data)
                    names = S.schema_signals(schema)
                    units = {n: S.schema_unit(schema, n) for n in names}
            except (ValueError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as exc:
                raise ArchiveError(f"{self.path}: {topic}: not a bench archive channel "
                                   f"({type(exc).__name__}: {exc})") from None
            self._names[g] = names
            for n, unit in units.items():
                self.units[f"{g}.{n}"] = unit
        self._cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._derived = self._si_group()

    def _si_group(self) -> dict:
        """sensors_si, when the archive has no /sensors_si topic (this bench's archives since it
        stopped writing one): the counts through the layout's scales (bench.sensors.scale's
        counts_to_si, as Scale.to_si and the recorder before). {group: its scales} or {}."""
        si = "sensors" + S.SI_SUFFIX
        scales = self.layout.get("scales")
        if si in self._names or "sensors" not in self._names or not isinstance(scales, dict):
            return {}
        counts = self._names["sensors"]
        try:
            names = tuple(n for n in counts if n in scales)
            idx = np.array([counts.index(n) for n in names], dtype=np.intp)
            lsb, zero, si_zero = (np.array([float(scales[n][k]) for n in names])
                                  for k in ("lsb", "zero", "si_zero"))
            units = {n: str(scales[n].get("unit", "")) for n in names}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ArchiveError(f"{self.path}: its layout's sensor scales are damaged "
                               f"({type(exc).__name__}: {exc})") from None
        self._names[si] = names
        for n, unit in units.items():
            self.units[f"{si}.{n}"] = unit
        return {si: (idx, lsb, zero, si_zero)}

    # -- channels ---------------------------------------------------------------------------------
    def groups(self) -> list[str]:
        known = [g for g in ROW_GROUP_ORDER if g in self._names]
        return known + sorted(g for g in self._names if g not in known)

    def group_names(self, group: str) -> tuple[str, ...]:
        if group not in self._names:
            raise KeyError(group)
        return self._names[group]

    def channels(self) -> list[str]:
        return [f"{g}.{n}" for g in self.groups() for n in self._names[g]]

    def _rows(self, group: str) -> tuple[np.ndarray, np.ndarray]:
        if group in self._derived and group not in self._cache:
            idx, lsb, zero, si_zero = self._derived[group]
            t, m = self._rows("sensors")
            self._cache[group] = (t, counts_to_si(m[:, idx], lsb, zero, si_zero))
        if group not in self._cache:
            names = self.group_names(group)
            data = self._topics[S.group_topic(group)].data
            ts, ms = [np.empty(0)], [np.empty((0, len(names)))]
            try:
                for i, d in enumerate(data):
                    t, m = S.decode_rows(d, names)
                    ts.append(t)
                    ms.append(m)
            except (ValueError, UnicodeDecodeError, KeyError, TypeError) as exc:
                raise ArchiveError(f"{self.path}: {group} message {i} is damaged "
                                   f"({type(exc).__name__}: {exc})") from None
            t, m = np.concatenate(ts), np.concatenate(ms)
            self._cache[group] = (t, m)
        return self._cache[group]

    def group(self, group: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        t, m = self._rows(group)
        return t, {n: m[:, i] for i, n in enumerate(self._names[group])}

    def channel(self, ref: str) -> tuple[np.ndarray, np.ndarray]:
        group, _, name = ref.partition(".")
        if group not in self._names or name not in self._names[group]:
            raise KeyError(f"{ref}: not in {self.path} (channels: {', '.join(self.channels()[:8])}, ...)")
        t, m = self._rows(group)
        return t, m[:, self._names[group].index(name)]

    def log_times(self, group: str) -> np.ndarray:
        """Wall-clock ns, per row of the group, at which its batch was written."""
        if group in self._derived:
            group = "sensors"
        tp = self._topics[S.group_topic(group)]
        counts = [len(S.decode_rows(d, self.group_names(group))[0]) for d in tp.data]
        walls = [S.message_wall_ns(d, lt) for lt, d in zip(tp.log_time, tp.data)]
        return np.repeat(np.asarray(walls, dtype=np.int64), counts)

    def unit(self, ref: str) -> str:
        return self.units.get(ref, "")

    # -- whole or part of a run -------------------------------------------------------------------
    @property
    def partial(self) -> str | None:
        """Why the archive holds only part of its run, or None when it holds all of it. Part of
        a run: cut short (no footer), recovered from a cut-short file, or never told how the
        run ended (no bench.result record: the run was interrupted, or its recorder failed)."""
        md = self._scan["metadata"]
        if not self.complete:
            return f"cut short ({self.damage or 'no footer'})"
        recovered = md.get(RECOVERED, {})
        if recovered.get("was_complete") == "false":
            return f"recovered from a cut-short archive ({recovered.get('damage') or 'no footer'})"
        if RESULT not in md:
            return "the run did not reach its end (no bench.result record: interrupted, or " \
                   "its recorder failed)"
        return None

    def require_whole(self, allow_partial: bool = False, *, also: str = "") -> str | None:
        """PartialDataError (exit 1) for an archive that holds part of a run, unless allowed;
        returns what is missing (None when nothing is). `also`: more to say in the message."""
        if self.partial is None:
            return None
        what = f"{self.path} is partial: {self.partial}; it holds {self.extent()}{also}"
        if not allow_partial:
            raise PartialDataError(f"{what}; --allow-partial reads what there is")
        return what

    def extent(self) -> str:
        """What the archive holds, for a message: its rows and their bench-time span."""
        group = next((g for g in ROW_GROUP_ORDER if g in self._names), None)
        if group is None:
            return f"{self.message_count} messages"
        t = self._rows(group)[0]
        span = f", t {t[0]:.3f} .. {t[-1]:.3f} s" if len(t) else ""
        return f"{len(t)} {group} rows{span}"

    # -- wire and events ----------------------------------------------------------------------------
    def wire(self) -> list[tuple[float, int, str, str, bytes]]:
        """Every frame in the order it passed the bench: (t_bench, wall_ns, direction, kind, payload)."""
        tp = self._topics.get(S.WIRE_TOPIC)
        if tp is None:
            return []
        out = []
        try:
            for log_time, d in zip(tp.log_time, tp.data):
                wall = S.message_wall_ns(d, log_time)
                for t, direction, kind, payload in S.decode_wire(d):
                    out.append((t, wall, direction, kind, payload))
        except (ValueError, UnicodeDecodeError, KeyError, TypeError, IndexError) as exc:
            raise ArchiveError(f"{self.path}: a /wire message is damaged "
                               f"({type(exc).__name__}: {exc})") from None
        return out

    def frames(self) -> list[tuple[float, str, bytes]]:
        """(t_bench, direction, payload) in the loop record's order (RunRecord.frames())."""
        from bench.loop.schema import DIRECTIONS, kind_ranks, ranked_frame_order
        w = self.wire()
        order = ranked_frame_order(np.array([x[0] for x in w], dtype=np.float64),
                                   np.array([DIRECTIONS[x[2]] for x in w], dtype=np.uint8),
                                   np.array(kind_ranks([x[3] for x in w]), dtype=np.uint8))
        return [(w[i][0], w[i][2], w[i][4]) for i in order.tolist()]

    def events(self) -> list[dict]:
        """[{"t", "kind", "source" ("loop" | "recorder"), "wall_ns", "info"}] in arrival order."""
        tp = self._topics.get(S.EVENTS_TOPIC)
        if tp is None:
            return []
        out = []
        for log_time, d in zip(tp.log_time, tp.data):
            e = S.decode_event(d)
            out.append({"t": e["t_bench"], "kind": e["kind"], "source": e["source"],
                        "wall_ns": S.wall_ns(e, log_time), "info": e["info"]})
        return out

    # -- the loop's record ----------------------------------------------------------------------------
    def choices(self) -> dict[str, dict[int, str]]:
        return {k: {int(c): n for c, n in v.items()} for k, v in self.layout.get("choices", {}).items()}

    def timing(self) -> dict[str, list[float]]:
        """The run's wall-time series (bench.timing: answer latency, tick lateness), if any."""
        raw = self._scan["metadata"].get(TIMING, {})
        try:
            return {k: [float(x) for x in json.loads(v)] for k, v in raw.items()}
        except (ValueError, TypeError) as exc:
            raise ArchiveError(f"{self.path}: its timing metadata is damaged ({exc})") from None

    def to_run_record(self):
        """The RunRecord the loop kept, rebuilt from the archive (same digest() for a whole run):
        the archive's rows, frames and loop events, in arrival order, through the loop's own
        bench.loop.record.RecordListener, which orders them as the loop's record is ordered."""
        from bench.loop.record import RecordListener
        from bench.loop.schema import GROUPS
        lst = RecordListener()
        units = {k: v for k, v in self.layout.get("units", {}).items()
                 if k.partition(".")[0] in GROUPS}
        lst.start({g: self._names[g] for g in GROUPS if g in self._names}, units, self.choices())
        for g in GROUPS:
            if g not in self._names:
                continue
            t, m = self._rows(g)
            if g == "telemetry":
                for ti, row in zip(t.tolist(), m.tolist()):
                    lst.row(g, ti, row)
            else:
                lst.record.put_group(g, t, m, self._names[g])
        for t, _, direction, kind, payload in self.wire():
            lst.frame(t, direction, kind, payload)
        for e in self.events():
            if e["source"] == "loop":
                lst.event(e["t"], e["kind"], e["info"])
        sc = self.result.get("scalars")
        scalars = {k: float(v) for k, v in sc.items()} if isinstance(sc, dict) else {}
        return lst.finish(scalars, self.timing())


def _maybe_json(v: str):
    try:
        return json.loads(v)
    except (ValueError, TypeError):
        return v


def open_archive(path) -> Archive:
    return Archive(path)


def sysid_table(path, group: str = "sensors"):
    """An archive as the (header, rows, lines) table bench.sysid.logs reads (register_reader
    ".mcap"): t, then the group's signals (raw counts for sensors, which sysid converts itself)."""
    a = open_archive(path)
    if group not in a.groups():
        raise ArchiveError(f"{path}: no {group} channels (it has {', '.join(a.groups())})")
    t, m = a._rows(group)
    rows = np.column_stack([t, m]).tolist()
    return ["t", *a.group_names(group)], rows, list(range(1, len(rows) + 1))


@dataclass
class RunData:
    """A run folder's record as open_run found it: `record` is the Archive (groups(), group(),
    channel(), frames(), ...); `partial` says what is missing, if anything."""
    path: Path
    record: "Archive"
    partial: str | None = None

    def run_record(self):
        """The record as a bench.loop.record.RunRecord."""
        return self.record.to_run_record()


def open_run(run_dir, *, allow_partial: bool = False) -> RunData:
    """A run folder's record, its run.mcap: whole, or partial (cut short, or of a run that did
    not end) only with `allow_partial`; without it, PartialDataError (exit 1) names what is
    missing. A folder without an archive is a RecordError (exit 2)."""
    from bench.loop.record import RecordError
    from bench.loop.schema import ARCHIVE_FILE
    run_dir = Path(run_dir)
    archive_path = run_dir / ARCHIVE_FILE
    if not archive_path.is_file():
        raise RecordError(f"{run_dir}: no {ARCHIVE_FILE} (not a run folder, or a run that was "
                          f"not recorded or did not get as far as recording)")
    archive = open_archive(archive_path)
    return RunData(archive_path, archive, archive.require_whole(allow_partial))


def load_run(run_dir, *, allow_partial: bool = False):
    """A run folder's record as a bench.loop.record.RunRecord (open_run's archive)."""
    return open_run(run_dir, allow_partial=allow_partial).run_record()
