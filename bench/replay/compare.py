"""Frame-by-frame comparison of what a firmware answered in the recording and in the replay.

Payload bytes decide; when they differ, the decoded signals name what differs (the first signal
in the message's order), so a report reads `frame 42 (t = 0.420 s): actuators.motor_duty
recorded 0.1234, replayed 0.2345`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from protocols import codec, frames
from protocols.errors import ProtocolError

NO_FRAME = "no frame"


@dataclass(frozen=True)
class Difference:
    seq: int            # the frame index (the SENSORS frame's seq the answer echoes)
    t: float            # bench time, s
    kind: str           # actuators | telemetry
    signal: str         # a signal name, "(frame)" when one side has no frame, "(bytes)" otherwise
    recorded: object
    replayed: object

    def describe(self) -> str:
        return (f"frame {self.seq} (t = {self.t:.3f} s): {self.kind}.{self.signal} recorded "
                f"{_show(self.recorded)}, replayed {_show(self.replayed)}")

    def to_json(self) -> dict:
        return {"frame": self.seq, "t": self.t, "kind": self.kind, "signal": self.signal,
                "recorded": self.recorded, "replayed": self.replayed}


def _show(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _decode(payload: bytes) -> Optional[dict]:
    try:
        return codec.decode(frames.unpack(payload))[1]
    except ProtocolError:
        return None


def compare(kind: str, seq: int, t: float, recorded: Optional[bytes],
            replayed: Optional[bytes]) -> Optional[Difference]:
    """None when both frames are the same bytes (or both absent), else the first difference."""
    if recorded == replayed:
        return None
    if recorded is None or replayed is None:
        return Difference(seq, t, kind, "(frame)", NO_FRAME if recorded is None else "present",
                          NO_FRAME if replayed is None else "present")
    a, b = _decode(recorded), _decode(replayed)
    if a is not None and b is not None:
        for name in codec.signals(kind):
            if a.get(name) != b.get(name):
                return Difference(seq, t, kind, name, a.get(name), b.get(name))
    at = next((i for i, (x, y) in enumerate(zip(recorded, replayed)) if x != y),
              min(len(recorded), len(replayed)))
    return Difference(seq, t, kind, "(bytes)", f"{recorded.hex()} (byte {at})",
                      f"{replayed.hex()} (byte {at})")
