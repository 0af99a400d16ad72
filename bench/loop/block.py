"""A block of lockstep frames handed to the loop's listeners at once (the native lane's output,
bench/loop/lane.py), and its expansion into the per-item calls the Python path makes.

A listener with a `block(b)` method gets each block whole; any other listener gets, through
`expand()`, exactly the row / frame / event calls the Python path would have made for the same
frames, in the same order. Per frame i of a block (bench time t[i], seq k0 + i):

    row("plant", t[i], plant[i])              the truth the sensors read
    event(t[i], kind, {}) ...                 the plant's flag changes at this frame
    row("sensors", t[i], sensors[i])          the counts (Python ints)
    frame(t[i], "to_firmware", "sensors", sent[i])
    frame(t[i-1], "from_firmware", "telemetry", telemetry_in[i])   when not None: the telemetry of
    row("telemetry", t[i-1], telemetry[j])                         the frame before, as it arrives
    frame(t[i], "from_firmware", "actuators", answers[i])
    row("actuators", t[i], actuators[i])      the answer applied, and 1.0 (answered)

(t[-1] is the bench time of the frame before the block: the block's `t_before`.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

WIRE_KINDS = ("sensors", "telemetry", "actuators")   # a frame's wire items, in expand()'s order


class Wire(NamedTuple):
    """A block's wire frames by column, in expand()'s order (k items; frames a .. c - 1 are
    items first[a] .. first[c] - 1, their payloads blob[offset[first[a]]:offset[first[c]]])."""

    first: np.ndarray       # (n + 1,) each frame's first item, then k
    t: np.ndarray           # (k,) bench time
    direction: np.ndarray   # (k,) uint8: 0 to the firmware, 1 from it (bench.loop.schema.DIRECTIONS)
    kind: np.ndarray        # (k,) uint8: an index into WIRE_KINDS
    offset: np.ndarray      # (k + 1,) each payload's start in blob, then len(blob)
    blob: bytes             # the payloads end to end

    def payloads(self, i: int, j: int) -> list[bytes]:
        """Items i .. j - 1's payloads."""
        at, blob = self.offset[i:j + 1].tolist(), self.blob
        return [blob[a:b] for a, b in zip(at, at[1:])]


def frame_items(has: np.ndarray) -> np.ndarray:
    """Each frame's first wire item, then the count (n + 1,): a frame's items are its sensor
    frame, the telemetry arriving in it where has[i], and its answer."""
    first = np.zeros(len(has) + 1, dtype=np.intp)
    np.cumsum(2 + has, out=first[1:])
    return first


def wire_frames(first: np.ndarray, has: np.ndarray, t: np.ndarray, t_before: float,
                blob: bytes, lengths: np.ndarray | None = None, sizes=None) -> Wire:
    """A block's Wire from its frames' bench times t (n,), which of them carry telemetry
    (has, n), their items (frame_items) and the payloads end to end: each item's length, or
    (sizes) one length per WIRE_KINDS."""
    k, at, last = int(first[-1]), first[:-1], first[1:] - 1
    tel_at = at[has] + 1
    ti = np.empty(k)
    ti[at] = ti[last] = t
    ti[tel_at] = np.concatenate([[t_before], t[:-1]])[has]
    direction = np.ones(k, dtype=np.uint8)
    direction[at] = 0
    kind = np.full(k, 2, dtype=np.uint8)
    kind[at], kind[tel_at] = 0, 1
    offset = np.zeros(k + 1, dtype=np.intp)
    np.cumsum(np.asarray(sizes, dtype=np.intp)[kind] if lengths is None else lengths,
              out=offset[1:])
    return Wire(first, ti, direction, kind, offset, blob)


@dataclass(slots=True)
class FrameBlock:
    """Frames k0 .. k0 + n - 1 of a lockstep run, as arrays (see the module's docstring)."""

    k0: int
    t: np.ndarray                 # (n,) bench time of each frame, s
    plant: np.ndarray             # (n, outputs) the plant's truth at t
    sensors: np.ndarray           # (n, signals) the counts sent, as int64
    actuators: np.ndarray         # (n, len(ACTUATOR_FIELDS) + 1) what was applied, and answered
    # the payloads as lists, or None when the block carries them only in `wire` (the lane's
    # blocks: few listeners want a list per frame; payload_lists() makes them when asked)
    sent: list[bytes] | None      # (n) each sensor frame's payload
    answers: list[bytes] | None   # (n) each answer's payload
    telemetry_in: list | None     # (n) the telemetry arriving in frame i (frame i-1's), or None
    telemetry: np.ndarray         # (m, names) the rows of those telemetry frames, in order
    t_before: float = 0.0         # bench time of the frame before k0
    events: list = field(default_factory=list)   # (i, t, kind, info) in order
    wire: Wire | None = None      # sent, telemetry_in and answers by column (wire(): made when None)
    # the bench time of the frame after the block when the run goes on to it, else None: a
    # listener may finish its work on this block's frames now (the recorder closes its chunk)
    t_next: float | None = None

    @property
    def n(self) -> int:
        return len(self.t)

    def payload_lists(self) -> tuple[list, list, list]:
        """(sent, answers, telemetry_in) as lists: the block's own, or made from its wire."""
        if self.sent is None:
            w = self.wire
            has = self.telemetry_arrived().tolist()
            items = w.payloads(0, int(w.first[-1]))
            at = w.first[:-1].tolist()
            self.telemetry_in = [items[i + 1] if h else None for i, h in zip(at, has)]
            self.answers = [items[i - 1] for i in w.first[1:].tolist()]
            self.sent = [items[i] for i in at]
        return self.sent, self.answers, self.telemetry_in

    def telemetry_arrived(self) -> np.ndarray:
        """(n,) bool: a telemetry payload arrived in frame i (the frame before's)."""
        if self.sent is None:         # (a frame's wire items: 2, and the telemetry)
            return np.diff(self.wire.first) == 3
        return np.fromiter((p is not None for p in self.telemetry_in), dtype=bool, count=self.n)

    def telemetry_times(self) -> np.ndarray:
        """The bench time of each telemetry row (its frame's: the one before it arrived)."""
        if self.wire is not None:     # (the wire's telemetry items, at those times)
            return self.wire.t[self.wire.kind == 1]
        at = [i for i, p in enumerate(self.telemetry_in) if p is not None]
        prev = np.concatenate([[self.t_before], self.t[:-1]])
        return prev[at] if at else np.empty(0)


def wire(b: FrameBlock) -> Wire:
    """Block b's wire frames by column (b.wire, made from its lists when the block has none)."""
    if b.wire is not None:
        return b.wire
    has = b.telemetry_arrived()
    first = frame_items(has)
    at, last = first[:-1], first[1:] - 1
    payloads = np.empty(int(first[-1]), dtype=object)
    payloads[at], payloads[last] = b.sent, b.answers
    payloads[at[has] + 1] = [p for p in b.telemetry_in if p is not None]
    items = payloads.tolist()
    lengths = np.fromiter(map(len, items), dtype=np.intp, count=len(items))
    b.wire = wire_frames(first, has, b.t, b.t_before, b"".join(items), lengths=lengths)
    return b.wire


def expand(b: FrameBlock, row, frame, event) -> None:
    """The Python path's calls for block b, in its order (row/frame/event: a listener's methods)."""
    t = b.t.tolist()
    before = [b.t_before, *t[:-1]]
    sensors = b.sensors.tolist()
    actuators = b.actuators.tolist()
    telemetry = iter(b.telemetry.tolist())
    events = iter(b.events)
    ev = next(events, None)
    sent, answers, telemetry_in = b.payload_lists()
    for i in range(b.n):
        ti = t[i]
        row("plant", ti, b.plant[i].copy())
        while ev is not None and ev[0] == i:
            event(ev[1], ev[2], dict(ev[3]))
            ev = next(events, None)
        row("sensors", ti, tuple(sensors[i]))
        frame(ti, "to_firmware", "sensors", sent[i])
        tel = telemetry_in[i]
        if tel is not None:
            frame(before[i], "from_firmware", "telemetry", tel)
            row("telemetry", before[i], tuple(next(telemetry)))
        frame(ti, "from_firmware", "actuators", answers[i])
        row("actuators", ti, tuple(actuators[i]))
