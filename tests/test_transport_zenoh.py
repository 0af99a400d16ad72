"""Zenoh transport: loopback only, scouting off, 10 000 frames each way, peer restarts."""

import json
import math
import os
import random
import signal
import threading
import time

import pytest

from bench.transports import TransportError, open_transport
from bench.transports.base import CLOSE_WAIT_S
from bench.transports.linktest import (EchoPeer, LinkBroken, free_tcp_port, run_link_test,
                                       sensor_frame)
from bench.transports.zenohlink import key_for, make_config
from tests.link_helpers import echo_link_test

pytestmark = pytest.mark.timeout(120)


def test_config_is_loopback_with_scouting_and_gossip_off():
    conf = make_config([], ["tcp/127.0.0.1:7447"])
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == []  # the connecting end listens nowhere
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(make_config(["tcp/127.0.0.1:7447"], []).get_json("listen/endpoints")) \
        == ["tcp/127.0.0.1:7447"]


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7447", "tcp/[::]:7447"])
def test_refuses_all_interfaces(endpoint):
    with pytest.raises(TransportError, match="all interfaces"):
        open_transport("zenoh", role="bench", endpoint=endpoint)


def test_key_space():
    assert key_for("rig1", "sensors", "bench") == "brachiator/rig1/sensors/bench"
    with pytest.raises(TransportError, match="bench_id"):
        open_transport("zenoh", role="bench", bench_id="a/b")


def test_in_process_pair_does_not_hear_itself():
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    bench = open_transport("zenoh", role="bench", endpoint=endpoint)
    fw = open_transport("zenoh", role="firmware", endpoint=endpoint)
    try:
        msgs = [(0x14, bytes([0, 9, 0, 0, 0]))]
        got = None
        for _ in range(100):  # until the two sessions have met
            fw.send("control", msgs)
            got = bench.recv(0.05)
            if got:
                break
        assert got == ("control", msgs)
        while bench.recv(0.1):
            pass
        bench.send("control", msgs)
        assert fw.recv(1.0) == ("control", msgs)
        assert bench.recv(0.2) is None  # its own publication never comes back to it
    finally:
        bench.close()
        fw.close()


def test_ten_thousand_frames_each_way_between_processes():
    r = echo_link_test("zenoh", {}, 10_000)
    assert r["sent"] == r["received"] == 10_000
    assert r["lost"] == r["reordered"] == r["duplicated"] == r["corrupt"] == 0


@pytest.mark.parametrize("bench_mode", ["listen", "connect"])
def test_traffic_resumes_after_the_peer_is_killed_and_restarted(bench_mode):
    with EchoPeer("zenoh", {"mode": bench_mode}) as peer:
        t = open_transport("zenoh", role="bench", options=peer.bench)
        try:
            before = run_link_test(t, 500)
            assert before["received"] == 500
            peer.stop_peer(kill=True)  # SIGKILL: no goodbye on the wire
            with pytest.raises(LinkBroken, match="no answer"):
                run_link_test(t, 10, connect_timeout=0.5)  # sends go nowhere, but never fail
            peer.start()
            after = run_link_test(t, 500, connect_timeout=15)
            assert after["received"] == 500
            assert after["lost"] == after["reordered"] == after["corrupt"] == 0
        finally:
            t.close()


def test_dropped_messages_are_counted_as_lost():
    n, p = 2000, 0.05
    r = echo_link_test("zenoh", {}, n, send={"drop_messages": p}, seed=2, drain_timeout=2.0)
    assert r["sent"] == r["received"] + r["lost"] + r["in_flight"] == n  # the counts add up
    # the test's own drops (not the handshake probes') are all its losses
    assert r["lost"] == r["dropped"] <= r["transport_stats"]["faults"]["dropped_messages"]
    assert abs(r["lost"] - n * p) < 5 * math.sqrt(n * p * (1 - p))


def test_corrupted_payloads_are_counted_as_corrupt():
    n = 2000
    r = echo_link_test("zenoh", {}, n, recv={"corrupt_bytes": 0.01}, seed=4, drain_timeout=2.0)
    # no CRC on a zenoh payload: damage shows as a bad frame or as content that does not match
    assert r["corrupt"] > 0
    assert r["corrupt"] == r["lost"]
    assert r["transport_stats"]["faults"]["corrupted_bytes"] > 0


def _flood_until_blocked(t, msgs, still_s: float = 1.0) -> None:
    """Send ``msgs`` from a thread until a send has not returned for ``still_s`` s."""
    last = [time.monotonic()]

    def flood():
        try:
            while True:
                t.send("sensors", msgs)
                last[0] = time.monotonic()
        except TransportError:   # closed under it
            pass

    threading.Thread(target=flood, daemon=True).start()
    while time.monotonic() - last[0] < still_s:
        time.sleep(0.05)


@pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_link_to_a_frozen_peer_still_closes_at_once():
    """Once a frozen peer's buffers are full a put blocks (congestion "block"), and the session
    then takes many seconds to close (17 s here): close() waits CLOSE_WAIT_S at most."""
    with EchoPeer("zenoh", {}) as peer:
        t = open_transport("zenoh", role="bench", options=peer.bench)
        assert run_link_test(t, 10)["received"] == 10
        os.kill(peer.peer.proc.pid, signal.SIGSTOP)
        _flood_until_blocked(t, sensor_frame(0, random.Random(0)))
        t0 = time.monotonic()
        t.close()   # no "Already borrowed" from the publisher busy in its put, either
        assert time.monotonic() - t0 < CLOSE_WAIT_S + 3.0


def test_a_timed_recv_ends_at_its_deadline_and_its_wake_ups_stay_in_the_session():
    """zenoh's channel has no timed recv: the transport's waker ends a blocking one with an
    empty sample its own session hears, which no other session (a logger on brachiator/**)
    ever sees, and which recv never returns as a frame."""
    import zenoh
    from bench.transports.zenohlink import open_session

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    bench = open_transport("zenoh", role="bench", endpoint=endpoint)
    logger = open_session([], [endpoint])
    heard = []
    sub = logger.declare_subscriber("brachiator/**", lambda s: heard.append(str(s.key_expr)))
    try:
        out = []
        th = threading.Thread(target=lambda: out.extend(bench.recv(0.05) for _ in range(20)),
                              daemon=True)
        th.start()
        th.join(20)     # (a recv the waker does not end never returns: the join gives up)
        assert not th.is_alive() and out == [None] * 20
        for wait in (0.0, 0.01):    # non-blocking too
            assert bench.recv(wait) is None
        for _ in range(100):        # the logger has met the bench's session by now
            if bench.peers():
                break
            time.sleep(0.05)
        assert bench.peers() >= 1
        th = threading.Thread(target=lambda: bench.recv(0.2), daemon=True)
        th.start()
        th.join(20)
        time.sleep(0.2)
        assert heard == [], heard
        assert bench.stats["frames_rejected"] == 0
    finally:
        sub.undeclare()
        logger.close()
        bench.close()
