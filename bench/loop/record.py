"""What a run keeps: the plant's truth, the sensor counts, the firmware's answers and telemetry,
every frame on the wire, and events — in bench time, with wall-time figures kept apart.

`RecordListener` builds the `RunRecord` from the loop's listener calls (start / row / frame /
event), like the archive's recorder does; `finish()` applies the record's orderings (telemetry by
seq, the last of duplicates kept; frames by bench.loop.schema.frame_key; events by (t, kind),
the firmware's state changes derived from the sorted telemetry, run_failed last). The archive's
reader feeds the same listener from run.mcap, so a record read back is the loop's, digest and all.

The bench-time part is deterministic: the same scenario and seed give the same `digest()` on
every lockstep rung. Wall-time figures (answer latency, tick lateness) live in `timing`, outside
the digest. `RunRecord` is also the `ChannelSource` the verdict's measurements are computed from.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from bench.errors import UserInputError
from bench.loop.block import WIRE_KINDS, Wire, wire
from bench.loop.schema import DIRECTIONS, GROUPS, kind_ranks, layout, ranked_frame_order

_WIRE_RANK = np.array(kind_ranks(WIRE_KINDS), dtype=np.uint8)   # a block's kinds' ranks


class RecordError(UserInputError):
    """A run folder whose record is missing or unreadable."""


@dataclass
class _Group:
    """One group's rows as they come: one at a time into `t` and `rows`, or whole blocks (the
    native lane's) into `parts`, in arrival order either way."""
    names: tuple[str, ...]
    t: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    parts: list = field(default_factory=list)   # (t, rows) arrays, before what t and rows hold

    def _tail(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.t, dtype=np.float64)
        rows = np.asarray(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.names))
        return t, rows

    def add_block(self, t: np.ndarray, rows: np.ndarray) -> None:
        if self.t:   # the single rows so far go first (cleared in place: their appends are bound)
            self.parts.append(self._tail())
            self.t.clear()
            self.rows.clear()
        self.parts.append((np.asarray(t, dtype=np.float64), np.asarray(rows, dtype=np.float64)))

    def __len__(self) -> int:
        return len(self.t) + sum(len(t) for t, _ in self.parts)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.parts:
            return self._tail()
        parts = [*self.parts, self._tail()] if self.t else self.parts
        return (np.concatenate([t for t, _ in parts]),
                np.concatenate([r for _, r in parts]).reshape(-1, len(self.names)))


class RunRecord:
    def __init__(self, units: dict[str, str] | None = None, choices: dict[str, dict] | None = None):
        self._groups: dict[str, _Group] = {}
        self._frozen: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
        # the wire's frames in the digest's order, by column: bench times, directions
        # (DIRECTIONS' codes), payload lengths, the payloads end to end (RecordListener.finish)
        self._wire: tuple = (np.empty(0), np.empty(0, np.uint8), np.empty(0, np.uint32), b"")
        self.events: list[dict] = []
        self.timing: dict[str, list] = {}
        self.scalars: dict[str, float] = {}
        self.units = dict(units or {})
        self._choices = dict(choices or {})

    # -- writing ----------------------------------------------------------------------------------
    def declare(self, group: str, names) -> None:
        self._groups[group] = _Group(tuple(names))

    def put_group(self, group: str, t: np.ndarray, rows: np.ndarray, names) -> None:
        """A whole group at once (a reader's arrays, rows (n, len(names))). The columns are
        kept contiguous (one transposed copy): the digest and the measurements read them whole."""
        self._groups.pop(group, None)
        cols = np.ascontiguousarray(np.asarray(rows).T)
        self._frozen[group] = (np.asarray(t, dtype=np.float64),
                               {n: cols[i] for i, n in enumerate(names)})

    def freeze(self) -> None:
        """Every group's rows as arrays, converted once (a verdict's measurements and the digest
        read them many times); no rows are added after this."""
        for group, g in list(self._groups.items()):
            t, rows = g.arrays()
            self.put_group(group, t, rows, g.names)

    def add(self, group: str, t: float, row) -> None:
        g = self._groups[group]
        g.t.append(t)
        g.rows.append(row)

    def put_frames(self, t: np.ndarray, direction: np.ndarray, lengths: np.ndarray,
                   blob: bytes) -> None:
        """The wire's frames, in order, by column (see _wire)."""
        if int(np.sum(lengths)) != len(blob) or not len(t) == len(direction) == len(lengths):
            raise ValueError(f"{len(t)} frames, {len(direction)} directions, {len(lengths)} "
                             f"lengths summing to {int(np.sum(lengths))} for {len(blob)} bytes")
        self._wire = (np.asarray(t, dtype=np.float64), np.asarray(direction, dtype=np.uint8),
                      np.asarray(lengths, dtype=np.uint32), bytes(blob))

    def event(self, t: float, kind: str, **info) -> None:
        self.events.append({"t": t, "kind": kind, **info})

    def time(self, name: str, value: float) -> None:
        self.timing.setdefault(name, []).append(value)

    # -- reading ----------------------------------------------------------------------------------
    def group(self, group: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if group in self._frozen:
            return self._frozen[group]
        g = self._groups[group]
        t, rows = g.arrays()
        return t, {n: rows[:, i] for i, n in enumerate(g.names)}

    def group_names(self, group: str) -> tuple[str, ...]:
        if group in self._frozen:
            return tuple(self._frozen[group][1])
        return self._groups[group].names

    def groups(self) -> list[str]:
        return [g for g in GROUPS if g in self._groups or g in self._frozen]

    def channel(self, ref: str) -> tuple[np.ndarray, np.ndarray]:
        group, _, name = ref.partition(".")
        if group not in self._groups and group not in self._frozen:
            raise KeyError(ref)
        t, cols = self.group(group)
        if name not in cols:
            raise KeyError(ref)
        return t, cols[name]

    def unit(self, ref: str) -> str:
        self.channel(ref)
        return self.units.get(ref, "")

    def scalar(self, ref: str) -> float:
        return self.scalars[ref]

    def choices(self, ref: str) -> dict:
        return self._choices.get(ref, {})

    def frames(self) -> list[tuple[float, str, bytes]]:
        names = {v: k for k, v in DIRECTIONS.items()}
        t, direction, lengths, blob = self._wire
        ends = np.cumsum(lengths, dtype=np.int64).tolist()
        return [(ti, names[d], blob[a:b]) for ti, d, a, b
                in zip(t.tolist(), direction.tolist(), [0, *ends[:-1]], ends)]

    # -- the deterministic part ---------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for g in self.groups():
            t, cols = self.group(g)
            out[f"{g}/t"] = t
            for n, v in cols.items():
                out[f"{g}/{n}"] = v
        t, direction, lengths, blob = self._wire
        out["frames/t"], out["frames/dir"], out["frames/len"] = t, direction, lengths
        out["frames/bytes"] = np.frombuffer(blob, dtype=np.uint8)
        return out

    def digest(self) -> str:
        """SHA-256 over every bench-time array (names, dtypes, bytes) and the events."""
        h = hashlib.sha256()
        for k, v in sorted(self._arrays().items()):
            h.update(k.encode())
            h.update(_dtype_name(v.dtype))
            h.update(np.ascontiguousarray(v).data)   # the array's bytes, not a copy of them
        h.update(json.dumps(self.events, sort_keys=True, default=str).encode())
        return h.hexdigest()



@functools.lru_cache(maxsize=16)
def _dtype_name(dtype) -> bytes:
    return str(dtype).encode()     # ("float64": numpy's str() of a dtype is slow Python code)


class RecordListener:
    """A loop listener that keeps the run's RunRecord (the loop's own; the archive's reader uses
    it too). Rows other than telemetry are kept in arrival order (one per frame, in order);
    telemetry, frames and events are ordered by finish()."""

    name = "record"

    def __init__(self, frames: bool = True):
        self.record = RunRecord()
        self.keeps_frames = frames     # False: no wire frames, no digest (a campaign's sample)
        # telemetry, in arrival order: rows one by one since the last piece, and (t, rows)
        # pieces (blocks', and rows settled before a block); finish() keeps the last of a time
        self._tel_t: list[float] = []
        self._tel_rows: list = []
        self._tel_pieces: list = []
        # the wire's frames in arrival order, by column (no object per frame for the GC to visit):
        # those that came one by one since the last block's, and the blocks' (bench.loop.block.Wire)
        self._frames: tuple[list, list, list, list] = ([], [], [], [])   # t, direction, kind, payload
        self._pieces: list = []        # [(t, direction code, kind rank, payloads)] in arrival order
        self._events: list[dict] = []
        self._failed: list[dict] = []
        self._append: dict[str, tuple] = {}   # group -> its (t, rows) lists' appends

    @property
    def plant_rows(self) -> int:
        rec = self.record
        if "plant" in rec._groups:
            return len(rec._groups["plant"])
        return len(rec._frozen["plant"][0]) if "plant" in rec._frozen else 0

    def start(self, groups: dict, units: dict, choices: dict) -> None:
        self.record = RunRecord(units, choices)
        for g in GROUPS:
            if g in groups:
                self.record.declare(g, groups[g])
        # telemetry is held by seq until finish (duplicates, late frames); the rest go in as they come
        self._append = {g: (grp.t.append, grp.rows.append)
                        for g, grp in self.record._groups.items() if g != "telemetry"}

    def row(self, group: str, t_bench: float, row) -> None:
        append = self._append.get(group)
        if append is not None:
            append[0](t_bench)
            append[1](row)
        elif group == "telemetry":   # t = seq / frame rate: the last of duplicates wins (finish)
            self._tel_t.append(t_bench)
            self._tel_rows.append(row)

    def frame(self, t_bench: float, direction: str, kind: str, payload: bytes) -> None:
        if self.keeps_frames:
            ts, dirs, kinds, payloads = self._frames
            ts.append(t_bench)
            dirs.append(direction)
            kinds.append(kind)
            payloads.append(payload)

    def block(self, b) -> None:
        """A FrameBlock (bench.loop.block): the same rows, frames and events as its items."""
        groups = self.record._groups
        for name, rows in (("plant", b.plant), ("sensors", b.sensors), ("actuators", b.actuators)):
            if name in groups:
                groups[name].add_block(b.t, rows)
        if len(b.telemetry):
            self._settle_telemetry()
            self._tel_pieces.append((b.telemetry_times(), b.telemetry))
        if self.keeps_frames:   # in expand()'s order: sensors, telemetry (if any), answer
            self._settle_frames()
            w = wire(b)
            self._pieces.append((w.t, w.direction, _WIRE_RANK[w.kind], w))
        for _i, t_ev, kind, info in b.events:
            self.event(t_ev, kind, info)

    def event(self, t_bench: float, kind: str, info: dict) -> None:
        (self._failed if kind == "run_failed" else self._events).append(
            {"t": t_bench, "kind": kind, **info})

    def finish(self, scalars: dict | None = None, timing: dict | None = None) -> RunRecord:
        """The record, ordered; `scalars` and `timing` are the run's counters and wall times."""
        rec = self.record
        names = rec._choices.get("telemetry.fsm_state", {})
        tel = rec._groups.get("telemetry")
        events = list(self._events)
        ts, rows = self._telemetry_rows()
        if tel is not None and len(ts):
            tel.add_block(np.asarray(ts), rows.reshape(len(ts), len(tel.names)))
            if "fsm_state" in tel.names:   # a state event where int(fsm_state) changes
                state = np.trunc(rows[:, tel.names.index("fsm_state")])
                for j in np.flatnonzero(np.r_[True, state[1:] != state[:-1]]).tolist():
                    st = int(state[j])
                    events.append({"t": ts[j], "kind": "state", "state": names.get(st, st)})
        self._put_frames(rec)
        rec.freeze()
        events.sort(key=lambda e: (e["t"], e["kind"]))
        rec.events = events + self._failed
        rec.scalars.update(scalars or {})
        for k, v in (timing or {}).items():
            rec.timing[k] = list(v)
        return rec

    def _settle_telemetry(self) -> None:
        """The rows that came one by one become a piece (before a block's: in arrival order)."""
        if self._tel_t:
            self._tel_pieces.append((np.array(self._tel_t, dtype=np.float64),
                                     np.array(self._tel_rows, dtype=np.float64)))
            self._tel_t, self._tel_rows = [], []

    def _telemetry_rows(self) -> tuple[list, np.ndarray]:
        """(bench times, rows) of the telemetry kept, by time: of rows at the same time, the
        last to arrive (a stable sort keeps arrival order among equal times)."""
        self._settle_telemetry()
        if not self._tel_pieces:
            return [], np.empty((0, 0))
        t = np.concatenate([p[0] for p in self._tel_pieces])
        rows = np.concatenate([p[1] for p in self._tel_pieces]).astype(np.float64, copy=False)
        if not np.all(t[1:] > t[:-1]):
            order = np.argsort(t, kind="stable")
            t, rows = t[order], rows[order]
            last = np.ones(len(t), dtype=bool)      # the last of each run of equal times
            last[:-1] = t[1:] != t[:-1]
            t, rows = t[last], rows[last]
        return t.tolist(), rows

    def _settle_frames(self) -> None:
        """The frames that came one by one become a piece (before a block's: in arrival order)."""
        ts, dirs, kinds, payloads = self._frames
        if ts:
            self._pieces.append((np.array(ts, dtype=np.float64),
                                 np.array([DIRECTIONS[d] for d in dirs], dtype=np.uint8),
                                 np.array(kind_ranks(kinds), dtype=np.uint8),
                                 [bytes(p) for p in payloads]))
            self._frames = ([], [], [], [])

    def _put_frames(self, rec: RunRecord) -> None:
        """The wire's frames into the record in the digest's order (bench.loop.schema.frame_key,
        the arrival index breaking ties)."""
        self._settle_frames()
        if not self._pieces:
            return
        t, dirs, rank = (np.concatenate([p[i] for p in self._pieces]) for i in range(3))
        lengths = np.concatenate([np.diff(p[3].offset) if isinstance(p[3], Wire)
                                  else np.fromiter(map(len, p[3]), np.intp, len(p[3]))
                                  for p in self._pieces])
        blob = b"".join(p[3].blob if isinstance(p[3], Wire) else b"".join(p[3])
                        for p in self._pieces)
        order = ranked_frame_order(t, dirs, rank)
        rec.put_frames(t[order], dirs[order], lengths[order], _reordered(blob, lengths, order))
        self._pieces = []


def _reordered(blob: bytes, lengths: np.ndarray, order: np.ndarray) -> bytes:
    """The payloads end to end in `blob` (each of lengths[i] bytes), taken in `order`."""
    if not len(order) or np.array_equal(order, np.arange(len(order))):
        return blob
    end = np.cumsum(lengths)
    start = end - lengths
    return b"".join([blob[a:b] for a, b in zip(start[order].tolist(), end[order].tolist())])


def empty_record(output_names, variables) -> RunRecord:
    """A record with every channel declared (and its unit and named values), no rows yet: what
    the loop fills, and what a scenario's measurements are checked against before a run."""
    lst = RecordListener()
    lst.start(*layout(output_names, variables))
    return lst.record
