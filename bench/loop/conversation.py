"""The bench's side of the firmware protocol, for the loop and for `bench replay` alike: the
handshake, waiting for the answer to a frame, draining what follows the last one, stopping; how
long to wait and what a failure is called; which frames are protocol abuse.

Waiting is told *dead* from *slow*. Where the link knows whether its firmware is alive (a process
the bench owns, the in-process core), no wall-clock limit decides a lockstep run while the
firmware lives: a death is "firmware lost" at once, a slow firmware is waited for, up to a
generous `stall_limit` ("firmware stalled"). Where liveness cannot be known (a board on
`serial:PORT` or `can:`), or while a transport fault may have destroyed the frame, the short
`answer_timeout` and `handshake_timeout` apply and the reason says so.

Frames from the firmware are classified once, here (`Incoming.what`):

    hello       its HELLO in the handshake (the first kept; answers to repeated HELLOs ignored)
    answer      the ACTUATORS answer to the frame awaited
    late        an answer to an earlier, unanswered frame (real time)
    watchdog    real time only: a repeated answer that turns the motor off — the firmware's
                wall-clock watchdog speaking (docs/firmware.md), applied as its newest command
    telemetry   TELEMETRY for a frame that was sent, once
    heartbeat   a HEARTBEAT (kept, never fatal)
    ignored     the answer to a HELLO the bench repeated, or to its end-of-run HEARTBEAT (drain)
    malformed   a frame that does not decode (counted; transport faults make these on purpose)
    abuse       anything else: a second answer or telemetry for one frame, a seq never sent,
                control frames mid-run (RESET, START, STOP, HELLOs nobody asked for), SENSORS

Abuse ends the run with a reason naming the first one, unless the scenario tolerates its kind
(`[loop] allow_*`): then it is only counted. Abusive frames are handed on as "abuse" (their bytes
belong in the record of the wire), never as data.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from protocols import codec, frames
from protocols.errors import ProtocolError

from bench.loop.answers import AnswerCounts

HELLO_REPEAT = 0.25   # s between HELLOs: a link may drop what it carries before the far end listens
POLL = 0.05           # s per receive call while waiting: death and stop requests are seen this fast

# The kinds of abuse a scenario may tolerate, with the [loop] key that does it.
ABUSE_KEYS = {"duplicate": "allow_duplicates", "unsent_seq": "allow_unsent_seq",
              "unexpected_control": "allow_unexpected_control"}


@dataclass
class Patience:
    """How long the bench waits, and for what (the scenario's [loop] keys)."""
    answer_timeout: float = 0.5     # s per answer where liveness is unknown
    handshake_timeout: float = 3.0  # s for the HELLO where liveness is unknown
    stall_limit: float = 60.0       # s an alive firmware may take over one answer (lockstep)
    startup_timeout: float = 60.0   # s a starting program the bench owns may take to say HELLO
    babble_limit: int = 50          # frames without the awaited answer before "babbling"
    tolerate: frozenset = frozenset()   # ABUSE_KEYS kinds that are counted, not fatal


@dataclass(slots=True)
class Incoming:
    """One frame from the firmware, as the conversation judged it."""

    what: str                      # see the module's table
    kind: str                      # the protocol kind ("" when it did not decode)
    seq: Optional[int]
    values: Optional[dict]
    payload: bytes
    t_recv: float


class ConversationFailed(Exception):
    """Internal: the conversation cannot go on (the reason is in `args[0]`)."""


@dataclass
class _Seen:
    """The seqs answered and telemetered so far (bounded: frames far behind are settled)."""
    answers: set = field(default_factory=set)
    telemetry: set = field(default_factory=set)

    def trim(self, current: int) -> None:
        if len(self.answers) <= 4096 and len(self.telemetry) <= 4096:
            return   # (every frame: the usual case costs two len()s)
        for s in (self.answers, self.telemetry):
            if len(s) > 4096:
                keep = {x for x in s if x >= current - 1024}
                s.clear()
                s.update(keep)


class Conversation:
    """One firmware conversation over a FirmwareLink.

    on_receive(Incoming) sees every classified frame (the loop records them, replay keeps the
    answers); `counts` are the answer counters; `abuse` counts tolerated abuse by kind.
    """

    def __init__(self, link, patience: Patience | None = None, *,
                 on_receive: Callable[[Incoming], None] | None = None,
                 lossy: Callable[[], bool] | None = None, realtime: bool = False):
        self.link = link
        # frames arrive as the firmware sent them: the drain ends at the answer to a HEARTBEAT
        self.ordered = getattr(link, "ordered", False)
        self.realtime = realtime
        self.p = patience or Patience()
        self.on_receive = on_receive
        self.lossy = lossy or (lambda: False)   # True while a transport fault may eat frames
        self.counts = AnswerCounts()
        self.abuse = {k: 0 for k in ABUSE_KEYS}
        self.sent = -1            # the highest sensor seq sent
        self.awaited = -1         # the seq whose answer is awaited (lockstep) or current (real time)
        self.telemetry_seen = False
        self._seen = _Seen()
        self._hellos_sent = 0
        self._hellos_heard = 0
        self._beats_sent = 0      # the bench's HEARTBEATs at the drain, and their answers heard
        self._beats_heard = 0
        self._started = False

    # -- sending -----------------------------------------------------------------------------
    def send(self, kind: str, frame) -> bytes:
        """Send one frame (its messages, or its payload in frames.pack form); its payload."""
        if type(frame) is bytes:
            self.link.send_payload(kind, frame)
            return frame
        return self.link.send(kind, frame)

    def send_sensors(self, frame, seq: int) -> bytes:
        """Send the sensor frame of `seq` (messages or payload); its payload."""
        self.sent = max(self.sent, seq)
        self.awaited = seq
        return self.send("sensors", frame)

    def note_sent(self, seq: int) -> None:
        """The sensor frame of `seq` went out by another way (the native lane sent it)."""
        self.sent = max(self.sent, seq)
        self.awaited = seq

    def has_telemetry(self, seq: int) -> bool:
        """The telemetry of frame `seq` was handed on already."""
        return seq in self._seen.telemetry

    def accept_block(self, first: int, last: int, telemetry: list[int]) -> None:
        """Frames first .. last went out and were answered in order, and the telemetry of the
        seqs `telemetry` came in once each, checked by the native lane (bench/loop/lane.py):
        the counts and the seqs seen as receive() would leave them."""
        self.note_sent(last)
        self.counts.answered += last - first + 1
        self._seen.answers.update(range(first, last + 1))
        if telemetry:
            self._seen.telemetry.update(telemetry)
            self.telemetry_seen = True
        self._seen.trim(last)

    # -- the handshake -------------------------------------------------------------------------
    def handshake(self, hello_msgs, start_msgs, on_send: Callable[[str, bytes], None] | None = None
                  ) -> Optional[str]:
        """HELLO (repeated every HELLO_REPEAT s) until the firmware's HELLO, then START.
        Returns a failure reason, or None. on_send(kind, payload) sees the HELLO and START that
        belong to the record (not the repeats)."""
        self._send_hello(hello_msgs, on_send)
        known = self.link.knows_liveness
        limit = self.p.startup_timeout if known else self.p.handshake_timeout
        start = time.monotonic()
        deadline, next_hello = start + limit, start + HELLO_REPEAT
        garbage = 0
        while (left := deadline - time.monotonic()) > 0:
            if time.monotonic() >= next_hello:
                self._send_hello(hello_msgs, None)
                next_hello = time.monotonic() + HELLO_REPEAT
            f = self.link.recv(min(left, POLL))
            if f is None:
                if dead := self.link.dead():
                    return f"firmware lost before the handshake: {dead}"
                continue
            try:
                kind, values = codec.decode(f.msgs)
            except ProtocolError:
                garbage += 1
                continue
            if kind == "control" and values.get("message") == "HELLO" and int(values["role"]) == 1:
                self._hellos_heard += 1
                self._hand_on(Incoming("hello", kind, None, values, _payload(f), f.t_recv))
                v = int(values["protocol_version"])
                if v != codec.PROTOCOL_VERSION:
                    return (f"firmware speaks protocol version {v}; the bench speaks "
                            f"{codec.PROTOCOL_VERSION}")
                payload = self.link.send("control", start_msgs)
                if on_send:
                    on_send("control", payload)
                self._started = True
                return None
            garbage += 1
        waited = (f"{limit:g} s" + (" while its process was alive (loop.startup_timeout)" if known
                                    else " (loop.handshake_timeout; the bench cannot tell whether "
                                         "a firmware it did not start is alive)"))
        errs = self.link.errors()
        if errs or garbage:
            detail = ", ".join(f"{n} {k}" for k, n in errs.items())
            return (f"firmware sends garbage: no valid HELLO within {waited} "
                    f"({detail or f'{garbage} frames that are not HELLO'})")
        dead = self.link.dead()
        return f"firmware silent: no HELLO within {waited}" + (f" ({dead})" if dead else "")

    def _send_hello(self, msgs, on_send) -> None:
        payload = self.link.send("control", msgs)
        self._hellos_sent += 1
        if on_send:
            on_send("control", payload)

    # -- receiving -----------------------------------------------------------------------------
    def receive(self, timeout: float) -> Optional[Incoming]:
        """One frame from the firmware, classified and handed on; None when none came in
        `timeout` s. Raises ConversationFailed on abuse that is not tolerated."""
        f = self.link.recv(timeout)
        if f is None:
            return None
        inc = self._classify(f)
        self._hand_on(inc)
        return inc

    def _hand_on(self, inc: Incoming) -> None:
        if self.on_receive is not None:
            self.on_receive(inc)

    def _classify(self, f) -> Incoming:
        payload = _payload(f)
        try:
            kind, values = codec.decode(f.msgs)
        except ProtocolError:
            self.counts.unexpected += 1
            return Incoming("malformed", "", None, None, payload, f.t_recv)
        seq = int(values["seq"]) if kind in ("actuators", "telemetry") else None
        inc = Incoming("", kind, seq, values, payload, f.t_recv)
        self._seen.trim(self.awaited)
        if kind == "actuators":
            if seq > self.sent:
                self.counts.out_of_order += 1   # never tolerated: the firmware is confused
                raise ConversationFailed(
                    f"firmware answers with the wrong seq at frame {self.awaited} (an answer to "
                    f"frame {seq}, which the bench has not sent)")
            if seq in self._seen.answers:
                self.counts.duplicated += 1
                if self.realtime and not values["motor_enable"]:
                    inc.what = "watchdog"   # its wall-clock watchdog's motor-off command
                    return inc
                return self._abuse(inc, "duplicate", f"a second answer to frame {seq}")
            self._seen.answers.add(seq)
            inc.what = "answer" if seq == self.awaited else "late"
            if inc.what == "answer":
                self.counts.answered += 1
            else:
                self.counts.late += 1
            return inc
        if kind == "telemetry":
            if seq > self.sent:
                return self._abuse(inc, "unsent_seq",
                                   f"telemetry for frame {seq}, which the bench never sent")
            if seq in self._seen.telemetry:
                return self._abuse(inc, "duplicate", f"a second telemetry frame for frame {seq}")
            self._seen.telemetry.add(seq)
            self.telemetry_seen = True
            inc.what = "telemetry"
            return inc
        if kind == "control":
            msg = values.get("message")
            if msg == "HEARTBEAT":
                if self._beats_heard < self._beats_sent:
                    self._beats_heard += 1   # the answer to the drain's HEARTBEAT: not the run's
                    inc.what = "ignored"
                else:
                    inc.what = "heartbeat"
                return inc
            if msg == "HELLO" and self._hellos_heard < self._hellos_sent:
                self._hellos_heard += 1   # the answer to a HELLO the bench repeated: expected
                inc.what = "ignored"
                return inc
            return self._abuse(inc, "unexpected_control",
                               f"an unexpected {msg} from the firmware mid-run")
        return self._abuse(inc, "unexpected_control", f"a {kind.upper()} frame from the firmware")

    def _abuse(self, inc: Incoming, kind: str, what: str) -> Incoming:
        self.abuse[kind] += 1
        inc.what = "abuse"
        if kind not in self.p.tolerate:
            self._hand_on(inc)   # its bytes belong to the record of what happened on the wire
            raise ConversationFailed(f"firmware abuses the protocol at frame {self.awaited}: {what} "
                                     f"(a scenario may allow it: [loop] {ABUSE_KEYS[kind]} = true)")
        return inc

    # -- lockstep: await one answer -----------------------------------------------------------
    def await_answer(self, seq: int, t: float, on_wait: Callable[[], None] | None = None
                     ) -> tuple[Optional[Incoming], Optional[str]]:
        """Receive until the answer to frame `seq` (sent at bench time `t`) is in:
        (the answer, None), or (None, why it did not come). on_wait() is called between polls
        (a stop request raises from it)."""
        sent_at = time.monotonic()
        count = 0
        where = f"at t = {t:.3f} s"
        while True:
            lossy = self.lossy()
            known = self.link.knows_liveness and not lossy
            limit = self.p.stall_limit if known else self.p.answer_timeout
            left = sent_at + limit - time.monotonic()
            try:
                inc = self.receive(max(0.0, min(left, POLL)))
            except ConversationFailed as exc:
                return None, str(exc)
            if inc is None:
                if dead := self.link.dead():
                    return None, f"firmware lost {where}: {dead}"
                if self.link.synchronous:   # the in-process core answered nothing: it never will
                    return None, f"firmware lost {where}: the core gave no answer to frame {seq}"
                if left <= 0:
                    if known:
                        return None, (f"firmware stalled {where}: alive, but no answer to frame "
                                      f"{seq} within {limit:g} s (loop.stall_limit)")
                    why = ("a transport fault was active" if lossy else
                           "the bench cannot tell whether a firmware it did not start is alive")
                    return None, (f"firmware lost {where}: no answer to frame {seq} within "
                                  f"{limit * 1e3:.0f} ms (loop.answer_timeout; {why})")
                if on_wait:
                    on_wait()
                continue
            count += 1
            if inc.what == "answer":
                return inc, None
            if count > self.p.babble_limit:
                return None, f"firmware babbling: {count} frames without an answer to frame {seq}"

    # -- the end ----------------------------------------------------------------------------
    def drain(self, last_seq: int, grace: float, wait_telemetry: bool = True) -> Optional[str]:
        """Take what follows the last answer: the last frame's telemetry when the firmware sends
        telemetry (lockstep waits for it like an answer, so a loaded machine does not cut it
        off), then whatever else arrives within `grace` s. A reason when the firmware abused the
        protocol.

        On an ordered link (lockstep) the bench sends a HEARTBEAT first and stops at its
        answer: everything the firmware sent before answering has arrived by then, so a stray
        frame is caught however loaded the machine, and the run does not wait out `grace`. A
        firmware that does not answer HEARTBEATs is waited for `grace` s, as on other links."""
        try:
            if wait_telemetry and self.telemetry_seen and last_seq >= 0:
                start = time.monotonic()
                while last_seq not in self._seen.telemetry:
                    known = self.link.knows_liveness and not self.lossy()
                    limit = self.p.stall_limit if known else self.p.answer_timeout
                    left = start + limit - time.monotonic()
                    if self.receive(max(0.0, min(left, POLL))) is None:
                        if self.link.dead() or self.link.synchronous or left <= 0:
                            break
            barrier = wait_telemetry and self.ordered and grace > 0 and self._send_beat()
            end = time.monotonic() + grace
            while self.receive(max(0.0, end - time.monotonic())) is not None:
                if barrier and self._beats_heard == self._beats_sent:
                    # the HEARTBEAT's answer: what the firmware sent before it is in; take
                    # what is here already, and wait no more
                    while self.receive(0.0) is not None:
                        pass
                    break
        except ConversationFailed as exc:
            return str(exc)
        return None

    def _send_beat(self) -> bool:
        """The drain's HEARTBEAT {role bench}; False when the link would not take it."""
        msgs = codec.encode("control", {"message": "HEARTBEAT", "hb_counter": self._beats_sent,
                                        "role": 0})
        try:
            self.link.send("control", msgs)
        except Exception:  # noqa: BLE001 - a firmware gone at the end: the grace decides, as before
            return False
        self._beats_sent += 1
        return True

    def stop(self, msgs) -> Optional[bytes]:
        """Send STOP; the firmware may be gone already (then None)."""
        try:
            return self.link.send("control", msgs)
        except Exception:  # noqa: BLE001 - a dead firmware's link; the record is what matters
            return None


def _payload(frame) -> bytes:
    return getattr(frame, "payload", None) or frames.pack(frame.msgs)
