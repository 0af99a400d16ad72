"""A run's listener calls as the native lane will hand them: the inverse of bench.loop.block.expand.

    cap = Capture(); run_scenario(..., listeners=[cap])
    items = blocks_of(cap.calls, 64)     # [("block", FrameBlock) | (method, args)], in order
    feed(items, listener)                 # block(b) to a listener that has it, else expand(b)

A frame is the run of calls expand() makes for it (plant row, its events, sensors row, the sensor
frame, the telemetry frame and row of the frame before when one arrived, the answer, the
actuators row); up to `size` consecutive frames make a block. Every other call (the handshake's
control frames, a telemetry frame after the last frame) stays a call of its own. blocks_of checks
that expand() gives back exactly the calls it grouped.
"""

from __future__ import annotations

import numpy as np

from bench.loop.block import FrameBlock, expand


class Capture:
    """A loop listener keeping every call (start, row, frame, event; end's result)."""

    def __init__(self):
        self.calls: list[tuple[str, tuple]] = []
        self.result = None

    def start(self, *a):
        self.calls.append(("start", a))

    def row(self, *a):
        self.calls.append(("row", a))

    def frame(self, *a):
        self.calls.append(("frame", a))

    def event(self, *a):
        self.calls.append(("event", a))

    def end(self, result):
        self.result = result


def _frame_at(calls, i: int, t_prev: float):
    """(the frame's parts, the index after it), or None where calls[i] does not start a frame."""
    def call(j, name, *head):
        if j < len(calls) and calls[j][0] == name and calls[j][1][:len(head)] == head:
            return calls[j][1]
        return None
    plant = call(i, "row", "plant")
    if plant is None:
        return None
    t, j, events = plant[1], i + 1, []
    while j < len(calls) and calls[j][0] == "event":
        events.append(calls[j][1])
        j += 1
    sensors = call(j, "row", "sensors", t)
    sent = call(j + 1, "frame", t, "to_firmware", "sensors")
    if sensors is None or sent is None:
        return None
    j += 2
    tel_frame = call(j, "frame", t_prev, "from_firmware", "telemetry")
    tel_row = tel_frame and call(j + 1, "row", "telemetry", t_prev)
    if tel_row:
        j += 2
    answer = call(j, "frame", t, "from_firmware", "actuators")
    actuators = call(j + 1, "row", "actuators", t)
    if answer is None or actuators is None:
        return None
    return dict(t=t, plant=plant[2], events=events, sensors=sensors[2], sent=sent[3],
                tel=tel_frame[3] if tel_row else None, tel_row=tel_row[2] if tel_row else None,
                answer=answer[3], actuators=actuators[2]), j + 2


def _block(k0: int, frames: list[dict], t_before: float) -> FrameBlock:
    tel = [f["tel_row"] for f in frames if f["tel"] is not None]
    names = len(frames[0]["plant"])
    return FrameBlock(
        k0=k0, t=np.array([f["t"] for f in frames], dtype=np.float64),
        plant=np.array([f["plant"] for f in frames], dtype=np.float64).reshape(-1, names),
        sensors=np.array([f["sensors"] for f in frames], dtype=np.int64),
        actuators=np.array([f["actuators"] for f in frames], dtype=np.float64),
        sent=[f["sent"] for f in frames], answers=[f["answer"] for f in frames],
        telemetry_in=[f["tel"] for f in frames],
        telemetry=np.array(tel, dtype=np.float64).reshape(len(tel), -1) if tel else np.empty((0, 0)),
        t_before=t_before,
        events=[(i, e[0], e[1], e[2]) for i, f in enumerate(frames) for e in f["events"]])


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b)) and np.asarray(a).dtype == np.asarray(b).dtype
    return type(a) is type(b) and a == b


def _expanded(b: FrameBlock) -> list:
    out = []
    expand(b, lambda *a: out.append(("row", a)), lambda *a: out.append(("frame", a)),
           lambda *a: out.append(("event", a)))
    return out


def blocks_of(calls: list, size: int) -> list:
    """The calls with runs of up to `size` frames grouped into FrameBlocks."""
    out, frames, first, k, t_prev, i = [], [], 0, 0, 0.0, 0
    t_before = 0.0

    def close():
        nonlocal frames
        if frames:
            b = _block(k - len(frames), frames, t_before)
            got = _expanded(b)
            want = calls[first:i]
            assert len(got) == len(want) and all(
                g[0] == w[0] and len(g[1]) == len(w[1]) and all(map(_same, g[1], w[1]))
                for g, w in zip(got, want)), "expand() does not give back the calls grouped"
            out.append(("block", b))
            frames = []

    while i < len(calls):
        found = _frame_at(calls, i, t_prev)
        if found is None:
            close()
            out.append(calls[i])
            i += 1
            continue
        if not frames or len(frames) == size:
            close()
            first, t_before = i, t_prev
        frame, i = found
        frames.append(frame)
        t_prev, k = frame["t"], k + 1
    close()
    blocks = [b for what, b in out if what == "block"]
    for b, after in zip(blocks, blocks[1:]):   # the loop's promise: the run goes on to `after`
        b.t_next = float(after.t[0])
    return out


def feed(items: list, listener) -> int:
    """Each item to the listener: a block whole when it has block(), else its expansion.
    Returns how many blocks went whole."""
    whole = 0
    for what, a in items:
        if what != "block":
            getattr(listener, what)(*a)
        elif hasattr(listener, "block"):
            listener.block(a)
            whole += 1
        else:
            expand(a, listener.row, listener.frame, listener.event)
    return whole
