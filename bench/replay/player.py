"""Driving a firmware open-loop with recorded frames: handshake as the loop does, then each
recorded SENSORS frame byte for byte, waiting (lockstep) for the ACTUATORS answer to it.

The firmware's only clock is the frames' bench_time_us, so a firmware that is unchanged gives the
recorded answers bit for bit; any change in its code or settings that touches its outputs shows
as a frame that differs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

from protocols import codec, frames
from protocols.errors import ProtocolError

from bench.loop.links import FirmwareLink
from bench.replay.compare import Difference, compare
from bench.replay.source import Recording, ReplayInputError

HELLO_REPEAT = 0.25       # as the loop's handshake (bench.loop.engine.HELLO_REPEAT)
KIND_ORDER = {"actuators": 0, "telemetry": 1}


@dataclass
class Timeouts:
    answer: float = 0.5       # wall s for each answer ([loop] answer_timeout)
    handshake: float = 3.0    # wall s for the firmware's HELLO ([loop] handshake_timeout)
    babble: int = 50          # frames without the awaited answer before giving up


@dataclass
class Replayed:
    answers: dict[int, bytes] = field(default_factory=dict)
    telemetry: dict[int, bytes] = field(default_factory=dict)
    frames_sent: int = 0
    lost: str = ""            # why the replay stopped early ("" = every frame was answered)
    other: int = 0            # frames that were neither an answer nor telemetry


def _payload(frame) -> bytes:
    return getattr(frame, "payload", None) or frames.pack(frame.msgs)


class Player:
    def __init__(self, link: FirmwareLink, timeouts: Timeouts):
        self.link, self.to = link, timeouts
        self.out = Replayed()

    def _take(self, frame) -> Optional[tuple[str, int]]:
        try:
            kind, values = codec.decode(frame.msgs)
        except ProtocolError:
            self.out.other += 1
            return None
        if kind in ("actuators", "telemetry"):
            seq = int(values["seq"])
            store = self.out.answers if kind == "actuators" else self.out.telemetry
            store.setdefault(seq, _payload(frame))   # the first answer, as the loop applies it
            return kind, seq
        if not (kind == "control" and values.get("message") in ("HELLO", "HEARTBEAT")):
            self.out.other += 1
        return None

    def handshake(self, rec: Recording) -> Optional[str]:
        """HELLO (repeated) until the firmware's HELLO, then the recorded START; a reason or None."""
        hello = rec.control_frame("HELLO")
        start = rec.control_frame("START")
        hello_msgs = hello.msgs if hello else codec.encode(
            "control", {"message": "HELLO", "protocol_version": codec.PROTOCOL_VERSION, "role": 0})
        start_msgs = start.msgs if start else codec.encode(
            "control", {"message": "START", "start_mode": 0})
        self.link.send("control", hello_msgs)
        now = time.monotonic()
        deadline, next_hello = now + self.to.handshake, now + HELLO_REPEAT
        while (left := deadline - time.monotonic()) > 0:
            if time.monotonic() >= next_hello:
                self.link.send("control", hello_msgs)
                next_hello = time.monotonic() + HELLO_REPEAT
            f = self.link.recv(min(left, 0.05))
            if f is None:
                if dead := self.link.dead():
                    return f"firmware lost before the handshake: {dead}"
                continue
            try:
                kind, values = codec.decode(f.msgs)
            except ProtocolError:
                continue
            if kind == "control" and values.get("message") == "HELLO" and int(values["role"]) == 1:
                v = int(values["protocol_version"])
                if v != codec.PROTOCOL_VERSION:
                    return f"firmware speaks protocol version {v}; the bench speaks {codec.PROTOCOL_VERSION}"
                self.link.send("control", start_msgs)
                return None
        return f"firmware silent: no HELLO within {self.to.handshake:g} s" + (
            f" ({self.link.dead()})" if self.link.dead() else "")

    def _await(self, seq: int, t: float) -> Optional[str]:
        """Receive until the answer to `seq` is in; a reason when it does not come."""
        deadline = time.monotonic() + self.to.answer
        count = 0
        while seq not in self.out.answers:
            left = deadline - time.monotonic()
            f = self.link.recv(max(0.0, min(left, 0.05)))
            if f is None:
                if dead := self.link.dead():
                    return f"firmware lost at frame {seq} (t = {t:.3f} s): {dead}"
                if left <= 0:
                    return (f"firmware lost at frame {seq} (t = {t:.3f} s): no answer within "
                            f"{self.to.answer * 1e3:.0f} ms")
                continue
            count += 1
            if count > self.to.babble:
                return f"firmware babbling: {count} frames without an answer to frame {seq}"
            self._take(f)
        return None

    def _drain(self, last_seq: int, wait: float) -> None:
        """Take the telemetry that follows the last answer."""
        end = time.monotonic() + wait
        while last_seq not in self.out.telemetry:
            f = self.link.recv(max(0.0, end - time.monotonic()))
            if f is None:
                return
            self._take(f)

    def play(self, rec: Recording) -> Replayed:
        reason = self.handshake(rec)
        if reason:
            self.out.lost = reason
            return self.out
        for f in rec.sensors:
            sent = self.link.send("sensors", f.msgs)
            self.out.frames_sent += 1
            if bytes(sent) != f.payload:
                raise ReplayInputError(f"{rec.source}: frame {f.index} does not re-pack to its "
                                       "recorded bytes (a recording from another protocol version?)")
            if reason := self._await(f.seq, f.t):
                self.out.lost = reason
                break
        else:
            self._drain(rec.sensors[-1].seq, 0.0 if hasattr(self.link, "core") else 0.2)
        stop = rec.control_frame("STOP")
        try:
            self.link.send("control", stop.msgs if stop else codec.encode(
                "control", {"message": "STOP", "stop_reason": 0}))
        except Exception:  # noqa: BLE001 - the firmware may be gone; the comparison is what matters
            pass
        return self.out


def differences(rec: Recording, out: Replayed, kinds=("actuators",)) -> list[Difference]:
    """Every (frame, kind) that differs, in frame order; frames after a lost firmware are not
    compared (the reason says where the replay stopped)."""
    diffs = []
    seqs = [f.seq for f in rec.sensors][:out.frames_sent]
    recorded = {"actuators": rec.answers, "telemetry": rec.telemetry}
    replayed = {"actuators": out.answers, "telemetry": out.telemetry}
    times = {f.seq: f.t for f in rec.sensors}
    for seq in seqs:
        for kind in sorted(kinds, key=KIND_ORDER.get):
            r = recorded[kind].get(seq)
            d = compare(kind, seq, times[seq], r.payload if r else None, replayed[kind].get(seq))
            if d is not None:
                diffs.append(d)
    return diffs
