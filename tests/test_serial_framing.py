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


def code_positions(enc: bytes) -> set[int]:
    """Offsets of the COBS code bytes of a valid encoding (walked independently of decode)."""
    pos, out = 0, set()
    while pos < len(enc):
        out.add(pos)
        pos += enc[pos]
    assert pos == len(enc)
    return out


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.binary(max_size=600))
def test_cobs_decode_refuses_every_cut_inside_a_block(data):
    # Cut an encoding anywhere: at a code byte (a block boundary) it still decodes; anywhere
    # inside a block the last code runs past the end, by exactly the bytes cut from its block.
    enc = cobs.encode(data)
    codes = code_positions(enc)
    for m in range(len(enc) + 1):
        if m in codes or m == len(enc):
            cobs.decode(enc[:m])
            continue
        start = max(c for c in codes if c < m)
        short = start + enc[start] - m
        with pytest.raises(cobs.CobsError, match=f"code {enc[start]} at offset {start} runs "
                                                 f"{short} bytes past the end"):
            cobs.decode(enc[:m])


def test_cobs_decode_bounds_at_one_byte():
    assert cobs.decode(b"\x02\x11") == b"\x11"  # a block that ends exactly at the end
    with pytest.raises(cobs.CobsError, match="runs 1 bytes past"):
        cobs.decode(b"\x03\x11")
    assert cobs.decode(b"\xff" + bytes(range(1, 255))) == bytes(range(1, 255))
    with pytest.raises(cobs.CobsError, match="code 255 at offset 0 runs 1 bytes past"):
        cobs.decode(b"\xff" + bytes(range(1, 254)))
    # no zero is appended after the last block, nor after a full (0xFF) block
    assert cobs.decode(b"\x01") == b"" and cobs.decode(b"\x01\x01") == b"\x00"
    assert cobs.decode(b"\xff" + bytes(range(1, 255)) + b"\x01") == bytes(range(1, 255))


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


def worst_case_payload(size: int) -> bytes:
    """A payload whose packet has no zero byte before COBS at all (payload and CRC non-zero),
    so its encoding is as long as COBS allows."""
    for k in range(1, 1000):
        p = bytes([frames.PROTOCOL_VERSION]) + bytes((k + i) % 255 + 1 for i in range(size - 1))
        crc = crc16.crc16(p)
        if crc >> 8 and crc & 0xFF:
            return p
    raise AssertionError("no payload found")


@pytest.mark.parametrize("max_payload", [8, 253, serial_framing.MAX_PAYLOAD])
def test_decoder_accepts_the_largest_packet_and_refuses_one_byte_more(max_payload):
    p = worst_case_payload(max_payload)
    packet = encode_packet(p)
    assert len(packet) - 1 == PacketDecoder(max_payload=max_payload).max_encoded
    for chunk in (len(packet), 1):  # whole, and byte by byte (the buffered path)
        dec = PacketDecoder(max_payload=max_payload)
        got = [q for i in range(0, len(packet), chunk) for q in dec.feed(packet[i:i + chunk])]
        assert got == [p] and dec.error_count == 0, chunk
    # One payload byte more, with zeros in it so that COBS adds only one byte: for the larger
    # limits its encoding still fits the encoded bound and the decoded length must refuse it.
    longer = bytes([frames.PROTOCOL_VERSION]) + bytes(1 + i % 100 if i % 90 else 0
                                                      for i in range(max_payload))
    encoded = cobs.encode(longer + crc_bytes(longer))
    dec = PacketDecoder(max_payload=max_payload)
    assert (len(encoded) <= dec.max_encoded) == (max_payload >= 252)
    assert dec.feed(encoded + b"\x00") == []
    assert dec.errors == {k: int(k == "oversized") for k in serial_framing.ERROR_KINDS}
    # One encoded byte more than any packet can have, whole or byte by byte.
    for chunk in (dec.max_encoded + 1, 1):
        dec = PacketDecoder(max_payload=max_payload)
        runaway = b"\x11" * (dec.max_encoded + 1) + b"\x00"
        for i in range(0, len(runaway), chunk):
            assert dec.feed(runaway[i:i + chunk]) == []
        assert dec.errors == {k: int(k == "oversized") for k in serial_framing.ERROR_KINDS}


def crc_bytes(p: bytes) -> bytes:
    c = crc16.crc16(p)
    return bytes((c >> 8, c & 0xFF))


def test_decoder_shortest_packets():
    # With the version check a payload needs the frame header (2 bytes); without, one byte.
    header_only = frames.pack([])
    assert len(header_only) == frames.HEADER_SIZE
    dec = PacketDecoder()
    assert dec.feed(encode_packet(header_only)) == [header_only]
    assert dec.feed(encode_packet(header_only[:1])) == [] and dec.errors["truncated"] == 1
    loose = PacketDecoder(check_version=False)
    assert loose.feed(encode_packet(b"\x07")) == [b"\x07"]
    assert loose.feed(encode_packet(b"")) == [] and loose.errors["truncated"] == 1
