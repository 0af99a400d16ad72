"""CAN transport: virtual bus in-process, slcan across processes over a linked pty pair."""

import math
import random
import time

import can
import pytest
import serial

from bench.transports import TransportError, open_transport
from bench.transports.base import CLOSE_WAIT_S
from bench.faults.injector import FaultyTransport
from bench.transports.linktest import sensor_frame
from bench.transports.pty import LinkedPty
from protocols import codec
from tests.link_helpers import echo_link_test

pytestmark = pytest.mark.timeout(600)

SENSOR_CAN_FRAMES = len(codec.KIND_MESSAGES["sensors"])


def _lines(port, n):
    out = b""
    for _ in range(50):
        out += port.read(256)
        if out.count(b"\r") >= n:
            break
    return out


def test_slcan_relay_answers_commands_and_forwards_only_frames():
    with LinkedPty("slcan") as link:
        a = serial.Serial(link.a_path, timeout=0.05)
        b = serial.Serial(link.b_path, timeout=0.05)
        try:
            a.write(b"C\rS6\r\rO\r")  # what python-can's slcan sends when it opens a bus
            assert _lines(a, 4) == b"\r\r\r\r"  # an adapter's OK to each
            a.write(b"t1232AABB\rT0000012A1FF\r")
            assert _lines(b, 2) == b"t1232AABB\rT0000012A1FF\r"  # no command reaches b
            assert a.read(64) == b""  # a sender does not hear its own frames
            b.write(b"V\rt0010\r")
            assert _lines(b, 1).startswith(b"V")
            assert _lines(a, 1) == b"t0010\r"
        finally:
            a.close()
            b.close()


def test_python_can_slcan_ends_see_each_others_frames():
    with LinkedPty("slcan") as link:
        a = can.Bus(interface="slcan", channel=link.a_path, sleep_after_open=0, bitrate=500000)
        b = can.Bus(interface="slcan", channel=link.b_path, sleep_after_open=0, bitrate=500000)
        try:
            a.send(can.Message(arbitration_id=0x206, data=b"\x01\x02\x03", is_extended_id=False))
            got = b.recv(2.0)
            assert got.arbitration_id == 0x206 and bytes(got.data) == b"\x01\x02\x03"
            b.send(can.Message(arbitration_id=0x101, data=b"", is_extended_id=False))
            back = a.recv(2.0)
            assert back.arbitration_id == 0x101 and back.dlc == 0
        finally:
            a.shutdown()
            b.shutdown()


def test_virtual_bus_regroups_frames():
    rng = random.Random(1)
    bench = open_transport("can", role="bench", interface="virtual", channel="regroup-test")
    fw = open_transport("can", role="firmware", interface="virtual", channel="regroup-test")
    try:
        msgs = sensor_frame(12, rng)
        bench.send("sensors", msgs)
        kind, got = fw.recv(1.0)
        assert kind == "sensors" and sorted(got) == sorted(msgs)
        assert codec.decode(got)[1]["seq"] == 12
        assert fw.stats["can_frames_received"] == SENSOR_CAN_FRAMES
        assert bench.recv(0.05) is None  # no echo of our own frames
    finally:
        bench.close()
        fw.close()


# 10 000 whole sensor frames each way, as on the other transports: 90 000 CAN frames each way.
# (python-can's slcan reads a byte at a time: ~1 000-2 000 CAN frames/s over a pty, so this is the
# suite's slowest test, a minute or two.)
N_SENSOR_FRAMES = 10_000


def test_ten_thousand_sensor_frames_each_way_on_the_virtual_bus():
    n = N_SENSOR_FRAMES
    r = echo_link_test("can", {"interface": "virtual"}, n)
    assert r["sent"] == r["received"] == n
    assert r["lost"] == r["reordered"] == r["duplicated"] == r["corrupt"] == 0
    assert r["transport_stats"]["can_frames_received"] >= n * SENSOR_CAN_FRAMES  # + the peer handshake


def test_ten_thousand_sensor_frames_each_way_between_processes_over_slcan():
    n = N_SENSOR_FRAMES
    r = echo_link_test("can", {"interface": "slcan", "bitrate": 1_000_000}, n, drain_timeout=3.0)
    assert r["sent"] == r["received"] == n
    assert r["lost"] == r["reordered"] == r["duplicated"] == r["corrupt"] == 0
    assert r["transport_stats"]["can_frames_received"] >= n * SENSOR_CAN_FRAMES  # + the peer handshake
    assert r["transport_stats"]["interface"] == "slcan"


def test_dropped_messages_are_counted_as_lost():
    n, p = 2000, 0.05
    r = echo_link_test("can", {"interface": "virtual"}, n, recv={"drop_messages": p}, seed=9,
                       drain_timeout=2.0)
    assert r["sent"] == r["received"] + r["lost"] + r["in_flight"] == n  # the counts add up
    # the test's own drops (not those of answers to handshake probes) are all its losses
    assert r["lost"] == r["dropped"] <= r["transport_stats"]["faults"]["dropped_messages"]
    assert abs(r["lost"] - n * p) < 5 * math.sqrt(n * p * (1 - p))


def test_byte_faults_are_refused_on_can():
    t = open_transport("can", role="bench", interface="virtual", channel="no-bytes")
    try:
        with pytest.raises(TransportError, match="drop_messages"):
            FaultyTransport(t, send={"corrupt_bytes": 0.01})
    finally:
        t.close()


@pytest.mark.timeout(120)
def test_a_bus_that_takes_no_frame_fails_the_send_and_still_closes_at_once():
    """slcan on a pty whose far end reads nothing: once the buffers are full a send waits
    SEND_TIMEOUT_S and fails (not for ever), and close(), whose slcan shutdown writes to the
    same full port, waits CLOSE_WAIT_S at most."""
    with LinkedPty("slcan") as link:
        t = open_transport("can", role="bench", interface="slcan", channel=link.a_path,
                           bus_options={"sleep_after_open": 0})
        msgs = sensor_frame(0, random.Random(0))
        t0 = time.monotonic()
        with pytest.raises(TransportError, match="send on slcan"):
            while time.monotonic() - t0 < 60:
                t.send("sensors", msgs)
        t0 = time.monotonic()
        t.close()
        assert time.monotonic() - t0 < CLOSE_WAIT_S + 3.0
