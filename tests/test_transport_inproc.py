"""In-process transport: a pair of queues that still carries encoded frames."""

import pytest

from bench.transports import TransportError, open_transport
from bench.transports.inproc import inproc_pair
from protocols import codec, frames
from tests.link_helpers import echo_link_test


def test_inproc_passes_encoded_frames():
    bench, fw = inproc_pair()
    with bench, fw:
        values = {name: 1 for name in codec.signals("actuators")}
        values.update(motor_duty=0.25, seq=41)
        msgs = codec.encode("actuators", values)
        fw.send("actuators", msgs)
        kind, got = bench.recv(1.0)
        assert kind == "actuators" and got == msgs
        assert codec.decode(got)[1]["seq"] == 41
        assert bench.stats["bytes_received"] == len(frames.pack(msgs))
        assert bench.recv(0.01) is None
        # a damaged payload is counted and dropped, never delivered
        bench.rx_filter = lambda data: b"\x99" + data[1:]
        fw.send("actuators", msgs)
        assert bench.recv(0.05) is None
        assert bench.stats["frames_rejected"] == 1


def test_inproc_channel_end_taken_twice():
    a = open_transport("inproc", role="bench", channel="twice")
    try:
        with pytest.raises(TransportError, match="already has a bench end"):
            open_transport("inproc", role="bench", channel="twice")
    finally:
        a.close()


def test_ten_thousand_frames_each_way():
    r = echo_link_test("inproc", {}, 10_000)  # the echo is a thread: inproc never leaves the process
    assert r["sent"] == r["received"] == 10_000
    assert r["lost"] == r["reordered"] == r["duplicated"] == r["corrupt"] == 0
    assert r["transport_stats"]["bytes_received"] >= 10_000 * r["frame_bytes"]


def test_a_link_test_cut_short_counts_the_frames_still_on_their_way():
    """The peer echoes 50 frames, swallows 20 more and dies: the test ends, naming why, and every
    frame sent is back, lost (an injected drop) or in flight: the counts add up however it ends."""
    import threading

    from bench.faults.injector import FaultyTransport
    from bench.transports.linktest import LinkBrokenWith, run_link_test

    bench, fw = inproc_pair()
    died = threading.Event()

    def peer() -> None:
        seen = 0
        while seen < 70:
            frame = fw.recv(1.0)
            if frame is not None:
                seen += 1
                if seen <= 50:   # (the handshake's probes among them)
                    fw.send(frame.kind, frame.msgs)
        died.set()

    threading.Thread(target=peer, daemon=True).start()
    t = FaultyTransport(bench, send={"drop_messages": 0.2}, seed=1)
    with t, fw, pytest.raises(LinkBrokenWith, match="the peer died") as broken:
        run_link_test(t, 5000, rate_hz=2000,
                      peer_gone=lambda: "the peer died" if died.is_set() else None)
    r = broken.value.result
    assert r["sent"] < 5000 and 0 < r["received"] < 50
    assert r["sent"] == r["received"] + r["lost"] + r["in_flight"]
    assert r["lost"] == r["dropped"] > 0
    assert r["in_flight"] >= 20   # swallowed by the peer: sent, not dropped, never back
