"""Reading an archive back: every channel as numpy arrays, the wire frames, events, metadata.

    a = open_archive("runs/damper/run.mcap")
    t, theta1 = a.channel("plant.theta1")        # float64 arrays, exactly as recorded
    a.frames()                                   # [(t_bench, direction, payload)], the loop's order
    a.to_run_record()                            # a bench.loop.record.RunRecord (same digest())

The file is read record by record (mcap's StreamReader, chunk CRCs checked), so an archive cut
short (a SIGKILLed recorder, a full disk) reads up to its last whole chunk: `complete` is then
False and `damage` says where the reading stopped. Group layouts come from the channels' own JSON
Schemas, so any archive in this format reads, whoever wrote it (the loop, the robot-log import).
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from bench.errors import UserInputError
from bench.record import schemas as S
from bench.record.recorder import LAYOUT, RESULT, RUN, VERDICT

ROW_GROUP_ORDER = ("plant", "sensors", "sensors_si", "actuators", "telemetry")


class ArchiveError(UserInputError):
    """An archive that cannot be opened at all (not MCAP, not this bench's layout)."""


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
        reader = StreamReader(fh, validate_crcs=True, emit_chunks=True)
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
    from mcap.stream_reader import breakup_chunk
    return breakup_chunk(chunk, validate_crc=True)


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
            if topic in (S.WIRE_TOPIC, S.EVENTS_TOPIC) or tp.schema is None:
                continue
            try:   # a channel this bench did not write, or damaged metadata: say so, once
                schema = json.loads(tp.schema.data)
                g = S.topic_group(topic)
                names = S.schema_signals(schema)
                units = {n: schema["properties"][n].get("description", "") for n in names}
            except (ValueError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as exc:
                raise ArchiveError(f"{self.path}: {topic}: not a bench archive channel "
                                   f"({type(exc).__name__}: {exc})") from None
            self._names[g] = names
            for n, unit in units.items():
                self.units[f"{g}.{n}"] = unit
        self._cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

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
        if group not in self._cache:
            names = self.group_names(group)
            data = self._topics[S.group_topic(group)].data
            t = np.empty(len(data))
            m = np.empty((len(data), len(names)))
            try:
                for i, d in enumerate(data):
                    t[i], m[i] = S.decode_row(d, names)
            except (ValueError, UnicodeDecodeError, KeyError, TypeError) as exc:
                raise ArchiveError(f"{self.path}: {group} row {i} is damaged "
                                   f"({type(exc).__name__}: {exc})") from None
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
        """Wall-clock ns at which each row of the group reached the recorder."""
        return np.asarray(self._topics[S.group_topic(group)].log_time, dtype=np.int64)

    def unit(self, ref: str) -> str:
        return self.units.get(ref, "")

    # -- wire and events ----------------------------------------------------------------------------
    def wire(self) -> list[tuple[float, int, str, str, bytes]]:
        """Every frame in the order it passed the bench: (t_bench, wall_ns, direction, kind, payload)."""
        tp = self._topics.get(S.WIRE_TOPIC)
        if tp is None:
            return []
        out = []
        for wall, d in zip(tp.log_time, tp.data):
            t, direction, kind, payload = S.decode_frame(d)
            out.append((t, wall, direction, kind, payload))
        return out

    def frames(self) -> list[tuple[float, str, bytes]]:
        """(t_bench, direction, payload) in the loop record's order (RunRecord.frames())."""
        from bench.loop.engine import KIND_RANK
        from bench.loop.record import DIRECTIONS
        w = self.wire()
        order = sorted(range(len(w)), key=lambda i: (w[i][0], DIRECTIONS[w[i][2]],
                                                    KIND_RANK.get(w[i][3], 9), i))
        return [(w[i][0], w[i][2], w[i][4]) for i in order]

    def events(self) -> list[dict]:
        """[{"t", "kind", "source" ("loop" | "recorder"), "wall_ns", "info"}] in arrival order."""
        tp = self._topics.get(S.EVENTS_TOPIC)
        if tp is None:
            return []
        out = []
        for wall, d in zip(tp.log_time, tp.data):
            e = json.loads(d)
            out.append({"t": e["t_bench"], "kind": e["kind"], "source": e["source"],
                        "wall_ns": wall, "info": e["info"]})
        return out

    # -- the loop's record ----------------------------------------------------------------------------
    def choices(self) -> dict[str, dict[int, str]]:
        return {k: {int(c): n for c, n in v.items()} for k, v in self.layout.get("choices", {}).items()}

    def to_run_record(self):
        """The RunRecord the loop kept, rebuilt from the archive (same digest() for a whole run).

        The loop's record orders some items after the run (engine.Loop._finish): telemetry by seq
        with the last of duplicates kept, frames by (frame, direction, kind), events by (t, kind)
        with the state changes derived from the sorted telemetry, and run_failed last. The
        archive keeps arrival order, so the same ordering is applied here."""
        from bench.loop.record import GROUPS, RunRecord
        choices = self.choices()
        units = {k: v for k, v in self.layout.get("units", {}).items()
                 if k.partition(".")[0] in GROUPS}
        rec = RunRecord(units, choices)
        for g in GROUPS:
            if g not in self._names:
                continue
            rec.declare(g, self._names[g])
            t, m = self._rows(g)
            if g == "telemetry":
                last = {float(ti): i for i, ti in enumerate(t)}     # last of duplicates wins
                for ti in sorted(last):
                    rec.add(g, ti, m[last[ti]].tolist())
            else:
                for ti, row in zip(t.tolist(), m.tolist()):
                    rec.add(g, ti, row)
        for t, d, payload in self.frames():
            rec.frame(t, d, payload)
        evs = [e for e in self.events() if e["source"] == "loop"]
        for e in evs:
            if e["kind"] != "run_failed":
                rec.event(e["t"], e["kind"], **e["info"])
        if "telemetry" in self._names and "fsm_state" in self._names["telemetry"]:
            names = choices.get("telemetry.fsm_state", {})
            tt, cols = rec.group("telemetry")
            prev = None
            for ti, st in zip(tt.tolist(), cols["fsm_state"].astype(int).tolist()):
                if st != prev:
                    rec.event(ti, "state", state=names.get(st, st))
                    prev = st
        rec.events.sort(key=lambda e: (e["t"], e["kind"]))
        for e in evs:
            if e["kind"] == "run_failed":
                rec.event(e["t"], e["kind"], **e["info"])
        sc = self.result.get("scalars")
        if isinstance(sc, dict):
            rec.scalars.update({k: float(v) for k, v in sc.items()})
        return rec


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


def load_run(run_dir):
    """A run folder's record (bench.loop.record.RunRecord): its record.npz, or, in a folder that
    holds only an archive (an imported robot log, a run whose record.npz is gone), its run.mcap."""
    from bench.loop.record import ARCHIVE_FILE, RECORD_FILE, RunRecord
    run_dir = Path(run_dir)
    archive = run_dir / ARCHIVE_FILE
    if not (run_dir / RECORD_FILE).is_file() and archive.is_file():
        return open_archive(archive).to_run_record()
    return RunRecord.load(run_dir)
