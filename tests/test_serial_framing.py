"""COBS, CRC-16 and the packet decoder: known answers, round trips, error kinds."""

from __future__ import annotations

import binascii

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import cobs, crc16, frames, serial_framing
from protocols.serial_framing import PacketDecoder, encode_packet

# Published COBS examples (Cheshire & Baker; the Wikipedia table), with this encoder's one
# documented choice: a final block of exactly 254 non-zero bytes is followed by a 0x01 code.
COBS_EXAMPLES = [
    (b"", b"\x01"),
    (b"\x00", b"\x01\x01"),
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255)) + b"\x01"),
    (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255)) + b"\x01"),
    (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
]


@pytest.mark.parametrize("raw, enc", COBS_EXAMPLES, ids=range(len(COBS_EXAMPLES)))
def test_cobs_known_answers(raw, enc):
    assert cobs.encode(raw) == enc
    assert cobs.decode(enc) == raw


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=700))
def test_cobs_round_trip_has_no_zero_and_bounded_overhead(data):
    enc = cobs.encode(data)
    assert 0 not in enc
    assert len(enc) <= cobs.max_encoded_size(len(data))
    assert cobs.decode(enc) == data


def test_cobs_rejects_overrun_and_zero():
    with pytest.raises(cobs.CobsError, match="runs 2 bytes past the end"):
        cobs.decode(b"\x05\x11\x22")
    with pytest.raises(cobs.CobsError, match="zero byte"):
        cobs.decode(b"\x02\x11\x00")


def test_crc_check_value_and_residue():
    assert crc16.crc16_reference(b"123456789") == 0x29B1  # CRC-16/IBM-3740 check value
    assert crc16.crc16(b"123456789") == 0x29B1
    assert crc16.crc16_reference(b"") == 0xFFFF


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=300))
def test_fast_crc_equals_reference_and_residue_is_zero(data):
    c = crc16.crc16_reference(data)
    assert crc16.crc16(data) == c == binascii.crc_hqx(data, 0xFFFF)
    assert crc16.crc16_reference(data + bytes((c >> 8, c & 0xFF))) == 0


def payloads(max_size=serial_framing.MAX_PAYLOAD):
    return st.binary(min_size=1, max_size=max_size - 1).map(
        lambda b: bytes([frames.PROTOCOL_VERSION]) + b)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(payloads(), min_size=1, max_size=6), st.integers(1, 64))
def test_packets_round_trip_in_any_chunking(plist, chunk):
    stream = b"".join(encode_packet(p) for p in plist)
    assert stream.count(0) == len(plist)
    assert all(len(encode_packet(p)) <= serial_framing.max_packet_size(len(p)) for p in plist)
    dec = PacketDecoder()
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(stream[i:i + chunk])
    assert got == plist
    assert dec.error_count == 0 and dec.packets == len(plist) and dec.buffered == 0


def test_each_error_kind_is_counted_and_the_next_packet_decodes():
    good = encode_packet(frames.pack([(0x20F, b"\x01\x02\x03\x04\x05\x06\x07\x08")]))
    cases = {
        "crc": good[:3] + bytes([good[3] ^ 0x01]) + good[4:],
        "cobs": bytes([0x40, 1, 2, 3, 0]),
        "truncated": b"\x02\x01\x00",
        "oversized": b"\x11" * 1000 + b"\x00",
        "version": encode_packet(b"\x09\x00"),
    }
    for kind, bad in cases.items():
        dec = PacketDecoder()
        assert dec.feed(bad + good) == [good_payload(good)]
        assert dec.errors == {k: int(k == kind) for k in serial_framing.ERROR_KINDS}, kind


def good_payload(packet: bytes) -> bytes:
    return cobs.decode(packet[:-1])[:-2]


def test_oversized_is_bounded_without_a_delimiter():
    dec = PacketDecoder()
    for _ in range(100):  # 100 kB with no delimiter: buffer stays bounded, counted once
        assert dec.feed(b"\x33" * 1000) == []
        assert dec.buffered <= dec.max_encoded
    assert dec.errors["oversized"] == 1
    p = frames.pack([])
    assert dec.feed(b"\x00" + encode_packet(p)) == [p]


def test_version_check_can_be_turned_off_and_limits_are_configurable():
    assert PacketDecoder(check_version=False).feed(encode_packet(b"\x09")) == [b"\x09"]
    small = PacketDecoder(max_payload=8)
    assert small.feed(encode_packet(bytes([1] * 9))) == []
    assert small.errors["oversized"] == 1
    with pytest.raises(ValueError, match="exceeds 256"):
        encode_packet(bytes(257))
