"""Serial transport over a linked pty pair: framing, resync, 10 000 frames each way, faults."""

import math
import random

import pytest
import serial

from bench.transports import open_transport
from bench.transports.linktest import sensor_frame
from bench.transports.pty import LinkedPty
from protocols.frames import pack
from protocols.serial_framing import encode_packet
from tests.link_helpers import echo_link_test

pytestmark = pytest.mark.timeout(120)


def _read(port, n, tries=50):
    out = b""
    for _ in range(tries):
        out += port.read(n - len(out))
        if len(out) >= n:
            break
    return out


def test_linked_pty_carries_bytes_both_ways_and_survives_a_reopen():
    with LinkedPty() as link:
        a = serial.Serial(link.a_path, timeout=0.1)
        b = serial.Serial(link.b_path, timeout=0.1)
        payload = bytes(range(256)) * 64  # every byte value, more than a pty buffer holds
        a.write(payload)
        assert _read(b, len(payload), tries=200) == payload
        b.write(b"\x00\r\n\x11\x13back")  # no tty translation or flow control in between
        assert _read(a, 9) == b"\x00\r\n\x11\x13back"
        b.close()
        b = serial.Serial(link.b_path, timeout=0.1)
        a.write(b"again")
        assert _read(b, 5) == b"again"
        a.close()
        b.close()


def test_linked_pty_relay_in_a_child_process():
    link = LinkedPty(relay="process")
    try:
        a = serial.Serial(link.a_path, timeout=0.1)
        b = serial.Serial(link.b_path, timeout=0.1)
        a.write(b"to b")
        b.write(b"to a")
        assert _read(b, 4) == b"to b" and _read(a, 4) == b"to a"
        a.close()
        b.close()
    finally:
        link.close()
    assert link._proc.returncode == 0  # the relay process ended with the link


def test_serial_frames_and_decoder_resynchronises():
    rng = random.Random(3)
    with LinkedPty() as link:
        t = open_transport("serial", role="bench", port=link.a_path, baud=115200)
        raw = serial.Serial(link.b_path, timeout=0.1)
        try:
            good = sensor_frame(7, rng)
            packet = encode_packet(pack(good))
            bad_crc = bytearray(packet)
            bad_crc[5] ^= 0x40
            # noise, a packet cut short, a corrupted packet, then a good one
            raw.write(bytes(rng.randrange(1, 256) for _ in range(40)) + b"\x00"
                      + packet[:30] + b"\x00" + bytes(bad_crc) + packet)
            assert t.recv(2.0) == ("sensors", good)
            assert t.recv(0.05) is None
            errors = t.stats["decoder_errors"]
            assert sum(errors.values()) == 3
            assert errors["crc"] >= 1
            assert t.stats["baud"] == 115200
            # and the other way: what the transport sends is one COBS/CRC packet
            t.send("sensors", good)
            assert _read(raw, len(packet)) == packet
        finally:
            t.close()
            raw.close()


def test_ten_thousand_frames_each_way_between_processes():
    r = echo_link_test("serial", {}, 10_000)
    assert r["sent"] == r["received"] == 10_000
    assert r["lost"] == r["reordered"] == r["duplicated"] == r["corrupt"] == 0
    assert sum(r["transport_stats"]["decoder_errors"].values()) == 0
    assert r["transport_stats"]["frames_received"] >= 10_000


def _faulty_link_test(n, send=None, recv=None, seed=5):
    return echo_link_test("serial", {}, n, send=send, recv=recv, seed=seed, drain_timeout=2.0)


def test_dropped_messages_are_counted_as_lost():
    n, p = 2000, 0.05
    r = _faulty_link_test(n, send={"drop_messages": p})
    assert r["sent"] == r["received"] + r["lost"] + r["in_flight"] == n  # the counts add up
    # every drop during the test shows, and nothing else is lost; drops of handshake probes
    # (how many probes went out depends on how fast the peer came up) are not the test's
    assert r["lost"] == r["dropped"] <= r["transport_stats"]["faults"]["dropped_messages"]
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(r["lost"] - n * p) < 5 * sigma
    assert r["corrupt"] == 0 and r["reordered"] == 0


def test_corrupted_bytes_are_counted_as_corrupt():
    n, p = 2000, 1e-3
    r = _faulty_link_test(n, recv={"corrupt_bytes": p})
    errors = sum(r["transport_stats"]["decoder_errors"].values())
    assert r["sent"] == r["received"] + r["lost"] + r["in_flight"] == n  # the counts add up
    assert r["transport_stats"]["faults"]["corrupted_bytes"] > 0
    # the test's corrupt frames are decoder errors (the handshake's damaged probes add more) ...
    assert 0 < r["corrupt"] <= errors
    assert r["corrupt_undetected"] == 0  # ... the CRC caught each: none had wrong content
    # Each damaged packet is one decoder error, plus one per 0x00 the corruption made inside it
    # (a split), minus one per delimiter it destroyed (a merge). Damaged packets are the lost test
    # frames plus any damaged replies to the link test's handshake probes.
    faults = r["transport_stats"]["faults"]
    probes = r["transport_stats"]["frames_sent"] - n
    assert r["lost"] - faults["zero_bytes_hit"] <= r["corrupt"]
    assert r["corrupt"] <= r["lost"] + probes + faults["zero_bytes_made"]
    packet = len(encode_packet(pack(sensor_frame(0, random.Random(0)))))
    hit = 1 - (1 - p) ** packet  # chance that a packet has at least one corrupted byte
    assert abs(r["lost"] - n * hit) < 5 * math.sqrt(n * hit * (1 - hit))


def test_dropped_bytes_make_the_decoder_resynchronise():
    n = 2000
    r = _faulty_link_test(n, recv={"drop_bytes": 1e-3})
    assert r["transport_stats"]["faults"]["dropped_bytes"] > 0
    assert r["corrupt"] > 0 and r["corrupt_undetected"] == 0
    assert r["received"] > 0.8 * n  # resynchronised after each loss, did not stall
    assert r["received"] + r["lost"] == n
