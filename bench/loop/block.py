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

import numpy as np


@dataclass(slots=True)
class FrameBlock:
    """Frames k0 .. k0 + n - 1 of a lockstep run, as arrays (see the module's docstring)."""

    k0: int
    t: np.ndarray                 # (n,) bench time of each frame, s
    plant: np.ndarray             # (n, outputs) the plant's truth at t
    sensors: np.ndarray           # (n, signals) the counts sent, as int64
    actuators: np.ndarray         # (n, len(ACTUATOR_FIELDS) + 1) what was applied, and answered
    sent: list[bytes]             # (n) each sensor frame's payload
    answers: list[bytes]          # (n) each answer's payload
    telemetry_in: list            # (n) the telemetry payload arriving in frame i (of frame i-1), or None
    telemetry: np.ndarray         # (m, names) the rows of those telemetry frames, in order
    t_before: float = 0.0         # bench time of the frame before k0
    events: list = field(default_factory=list)   # (i, t, kind, info) in order

    @property
    def n(self) -> int:
        return len(self.t)

    def telemetry_times(self) -> np.ndarray:
        """The bench time of each telemetry row (its frame's: the one before it arrived)."""
        at = [i for i, p in enumerate(self.telemetry_in) if p is not None]
        prev = np.concatenate([[self.t_before], self.t[:-1]])
        return prev[at] if at else np.empty(0)


def expand(b: FrameBlock, row, frame, event) -> None:
    """The Python path's calls for block b, in its order (row/frame/event: a listener's methods)."""
    t = b.t.tolist()
    before = [b.t_before, *t[:-1]]
    sensors = b.sensors.tolist()
    actuators = b.actuators.tolist()
    telemetry = iter(b.telemetry.tolist())
    events = iter(b.events)
    ev = next(events, None)
    for i in range(b.n):
        ti = t[i]
        row("plant", ti, b.plant[i].copy())
        while ev is not None and ev[0] == i:
            event(ev[1], ev[2], dict(ev[3]))
            ev = next(events, None)
        row("sensors", ti, tuple(sensors[i]))
        frame(ti, "to_firmware", "sensors", b.sent[i])
        tel = b.telemetry_in[i]
        if tel is not None:
            frame(before[i], "from_firmware", "telemetry", tel)
            row("telemetry", before[i], tuple(next(telemetry)))
        frame(ti, "from_firmware", "actuators", b.answers[i])
        row("actuators", ti, tuple(actuators[i]))
