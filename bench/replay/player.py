"""Driving a firmware open-loop with recorded frames: handshake as the loop does, then each
recorded SENSORS frame byte for byte, waiting (lockstep) for the ACTUATORS answer to it.

The firmware's only clock is the frames' bench_time_us, so a firmware that is unchanged gives the
recorded answers bit for bit; any change in its code or settings that touches its outputs shows
as a frame that differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocols import codec

from bench.loop.conversation import Conversation, Incoming, Patience
from bench.loop.links import FirmwareLink
from bench.replay.compare import Difference, compare
from bench.replay.source import Recording, ReplayInputError

KIND_ORDER = {"actuators": 0, "telemetry": 1}


@dataclass
class Replayed:
    answers: dict[int, bytes] = field(default_factory=dict)
    telemetry: dict[int, bytes] = field(default_factory=dict)
    frames_sent: int = 0
    lost: str = ""            # why the replay stopped early ("" = every frame was answered)
    other: int = 0            # frames that were neither an answer nor telemetry
    malformed: int = 0        # frames from the firmware that did not decode


class Player:
    """The recording's frames through the loop's own firmware conversation (handshake, waiting,
    abuse, drain): a firmware replayed is judged by the same rules as one in the loop."""

    def __init__(self, link: FirmwareLink, patience: Patience):
        self.link = link
        self.out = Replayed()
        self.conv = Conversation(link, patience, on_receive=self._keep)

    def _keep(self, inc: Incoming) -> None:
        if inc.what in ("answer", "late"):
            self.out.answers.setdefault(inc.seq, inc.payload)
        elif inc.what == "telemetry":
            self.out.telemetry.setdefault(inc.seq, inc.payload)
        elif inc.what not in ("hello", "heartbeat", "ignored"):
            self.out.other += 1

    def play(self, rec: Recording) -> Replayed:
        hello = rec.control_frame("HELLO")
        start = rec.control_frame("START")
        reason = self.conv.handshake(
            hello.msgs if hello else codec.encode(
                "control", {"message": "HELLO", "protocol_version": codec.PROTOCOL_VERSION, "role": 0}),
            start.msgs if start else codec.encode("control", {"message": "START", "start_mode": 0}))
        if reason:
            self.out.lost = reason
            return self.out
        for f in rec.sensors:
            sent = self.conv.send_sensors(f.msgs, f.seq)
            self.out.frames_sent += 1
            if bytes(sent) != f.payload:
                raise ReplayInputError(f"{rec.source}: frame {f.index} does not re-pack to its "
                                       "recorded bytes (a recording from another protocol version?)")
            _, why = self.conv.await_answer(f.seq, f.t)
            if why:
                self.out.lost = why
                break
        else:
            why = self.conv.drain(rec.sensors[-1].seq if rec.sensors else -1, self.link.drain_wait)
            if why:
                self.out.lost = why
        self.out.malformed = self.conv.counts.unexpected
        stop = rec.control_frame("STOP")
        self.conv.stop(stop.msgs if stop else codec.encode(
            "control", {"message": "STOP", "stop_reason": 0}))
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
