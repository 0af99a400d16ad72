"""The end of a lockstep conversation (bench.loop.conversation.Conversation.drain): on an ordered
link the bench sends one HEARTBEAT after the last frame's telemetry and stops at its answer,
having taken every frame the firmware sent before it; elsewhere it waits out the grace."""

from collections import deque

from protocols import codec, frames

from bench.loop.conversation import Conversation
from bench.transports import Frame


def _frame(kind, values):
    return Frame(kind, codec.encode(kind, values), 0.0)


def _answer(seq):
    return _frame("actuators", {"motor_duty": 0.0, "drive_cmd": 0.0, "gripper_cmd": 1.0,
                                "motor_enable": 1, "seq": seq})


def _telemetry(seq):
    tel = {n: 0.0 for n in codec.signals("telemetry")}
    tel.update(seq=seq, fsm_state=5)
    return _frame("telemetry", tel)


BEAT = _frame("control", {"message": "HEARTBEAT", "hb_counter": 7, "role": 1})


class ScriptedLink:
    """A firmware link whose replies are scripted: `on_beat` are the frames that arrive once
    the bench sent a HEARTBEAT. Counts the receives that would have waited (none was waiting)."""
    knows_liveness = True
    synchronous = False
    drain_wait = 30.0

    def __init__(self, ordered, on_beat=()):
        self.ordered = ordered
        self.on_beat = list(on_beat)
        self.inbox = deque()
        self.sent = []
        self.waited = 0

    def send(self, kind, msgs):
        _, values = codec.decode(msgs)
        self.sent.append(values.get("message", kind))
        if values.get("message") == "HEARTBEAT":
            self.inbox.extend(self.on_beat)
        return frames.pack(msgs)

    def recv(self, timeout):
        if self.inbox:
            return self.inbox.popleft()
        self.waited += timeout > 0
        return None

    def dead(self):
        return None


def _ended(link, frames_=10):
    """A conversation past frames 0 .. frames_ - 1, each answered, the last's telemetry to come."""
    seen = []
    conv = Conversation(link, on_receive=lambda inc: seen.append(inc.what))
    for k in range(frames_):
        conv.note_sent(k)
        link.inbox.append(_answer(k))
        assert conv.await_answer(k, k * 0.01)[1] is None
        link.inbox.append(_telemetry(k))
    return conv, seen


def test_the_drain_stops_at_its_heartbeats_answer_and_does_not_record_it():
    link = ScriptedLink(ordered=True, on_beat=[BEAT])
    conv, seen = _ended(link)
    assert conv.drain(9, link.drain_wait) is None
    assert link.sent.count("HEARTBEAT") == 1
    assert link.waited == 0          # it never waited once the answer was in (grace: 30 s)
    assert seen[-1] == "ignored" and "heartbeat" not in seen


def test_a_frame_sent_before_the_heartbeats_answer_is_judged():
    link = ScriptedLink(ordered=True, on_beat=[_answer(9), BEAT])   # a second answer to frame 9
    conv, _ = _ended(link)
    why = conv.drain(9, link.drain_wait)
    assert why is not None and "a second answer to frame 9" in why, why


def test_an_unordered_link_gets_no_heartbeat_and_waits_out_the_grace():
    link = ScriptedLink(ordered=False, on_beat=[BEAT])
    conv, _ = _ended(link)
    assert conv.drain(9, 0.01) is None
    assert "HEARTBEAT" not in link.sent and link.waited >= 1


def test_a_firmware_that_ignores_heartbeats_is_waited_for_the_grace():
    link = ScriptedLink(ordered=True, on_beat=[])
    conv, seen = _ended(link)
    assert conv.drain(9, 0.01) is None
    assert link.sent.count("HEARTBEAT") == 1 and link.waited >= 1
    assert seen.count("telemetry") == 10


def test_a_firmwares_own_heartbeat_before_the_drain_stays_in_the_record():
    link = ScriptedLink(ordered=True, on_beat=[BEAT])
    conv, seen = _ended(link)
    link.inbox.appendleft(BEAT)      # its own, before the bench sent any
    assert conv.receive(0.0).what == "heartbeat"
    assert conv.drain(9, link.drain_wait) is None and seen[-1] == "ignored"


def test_which_links_keep_order():
    """Byte streams and a Zenoh session do; CAN (a controller sends by id priority) and a
    transport with faults (latency and jitter reorder frames) do not."""
    from bench.faults import FaultyTransport
    from bench.loop.links import CoreLink, TransportLink
    from bench.transports.canbus import CanTransport
    from bench.transports.inproc import inproc_pair
    from bench.transports.serialport import SerialTransport
    from bench.transports.zenohlink import ZenohTransport

    bench_end, fw_end = inproc_pair()
    with bench_end, fw_end:
        assert TransportLink("process", bench_end).ordered
        faulty = FaultyTransport(bench_end, send={"latency": 0.001})
        assert not TransportLink("process", faulty).ordered
    assert SerialTransport.ordered and ZenohTransport.ordered and not CanTransport.ordered
    assert not CoreLink.ordered   # (its drain waits for nothing: drain_wait 0)
