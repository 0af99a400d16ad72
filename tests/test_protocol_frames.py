"""protocols.frames: payload pack/unpack and regrouping a CAN stream (FrameAssembler)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import codec, frames
from protocols.errors import FrameError

msg_st = st.tuples(st.integers(0, 0x7FF), st.binary(max_size=8))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(msg_st, max_size=40))
def test_pack_unpack_round_trip(msgs):
    payload = frames.pack(msgs)
    assert payload[0] == frames.PROTOCOL_VERSION and payload[1] == len(msgs)
    assert len(payload) == 2 + sum(2 + len(d) for _, d in msgs)
    assert frames.unpack(payload) == msgs


def test_pack_rejects_what_classic_can_cannot_carry():
    with pytest.raises(FrameError, match="at most 8 bytes"):
        frames.pack([(0x200, bytes(9))])
    with pytest.raises(FrameError, match="id must be 0..0x7ff"):
        frames.pack([(0x800, b"")])
    with pytest.raises(FrameError, match="at most 255"):
        frames.pack([(1, b"")] * 256)


def test_unpack_errors_have_kinds():
    good = frames.pack([(0x201, b"\x01\x02"), (0x20F, b"\x03")])
    cases = [(b"", "truncated"), (bytes([9]) + good[1:], "version"), (good[:-1], "truncated"),
             (good + b"\x00", "length"), (good[:2] + b"\x29\x20", "length")]
    for payload, kind in cases:
        with pytest.raises(FrameError) as exc:
            frames.unpack(payload)
        assert exc.value.kind == kind, payload


@pytest.mark.parametrize("can_id", [0x800, 0x900, 0xFFF])
def test_unpack_refuses_ids_that_pack_refuses(can_id):
    """The 12-bit id field holds 0x800..0xfff; pack takes 11-bit ids only, and so must unpack:
    anything unpack returns packs again (an echo peer re-packs what it received)."""
    good = frames.pack([(0x201, b"\x01")])
    wide = bytes((good[0], 2)) + good[2:] + ((can_id << 4) | 1).to_bytes(2, "little") + b"\x02"
    with pytest.raises(FrameError) as exc:
        frames.unpack(wide)
    assert exc.value.kind == "range" and f"{can_id:#x}" in str(exc.value)


@settings(max_examples=500, deadline=None, derandomize=True)
@given(st.binary(min_size=2, max_size=60))
def test_whatever_unpacks_packs_back_to_the_same_bytes(data):
    payload = bytes((frames.PROTOCOL_VERSION,)) + data[1:]
    try:
        msgs = frames.unpack(payload)
    except FrameError:
        return
    assert frames.pack(msgs) == payload


def sensor_frame(seq: int):
    values = {n: 0 for n in codec.signals("sensors")}
    values["seq"] = seq
    return codec.encode("sensors", values)


def test_assembler_regroups_interleaved_kinds():
    asm = frames.FrameAssembler()
    sensors = sensor_frame(1)
    act = codec.encode("actuators", {"motor_duty": 0.1, "drive_cmd": 0, "gripper_cmd": 1,
                                     "motor_enable": 1, "seq": 1})
    hello = codec.encode("control", {"message": "HELLO", "protocol_version": 1, "role": 1})
    stream = [sensors[0], act[0], sensors[1], hello[0], *sensors[2:-1], act[1], sensors[-1]]
    out = [r for m in stream if (r := asm.push(m)) is not None]
    assert [k for k, _ in out] == ["control", "actuators", "sensors"]
    assert codec.decode(out[2][1]) == codec.decode(sensors)
    assert codec.decode(out[1][1])[1]["motor_duty"] == pytest.approx(0.1)
    assert asm.errors == {"incomplete": 0, "unknown_id": 0} and asm.frames == 3


def test_assembler_drops_and_counts_incomplete_groups():
    rng = random.Random(5)
    asm = frames.FrameAssembler()
    got, lost_mid, lost_close = [], 0, 0
    last_close_lost = False
    for seq in range(200):
        msgs = sensor_frame(seq)
        r = rng.random()
        last_close_lost = False
        if r < 0.1:
            del msgs[rng.randrange(len(msgs) - 1)]  # a middle message lost
            lost_mid += 1
        elif r < 0.2:
            del msgs[-1]  # the closing message lost: noticed when the next frame starts
            lost_close += 1
            last_close_lost = True
        for m in msgs:
            res = asm.push(m)
            if res is not None:
                got.append(codec.decode(res[1])[1]["seq"])
    assert lost_mid and lost_close
    assert len(got) == 200 - lost_mid - lost_close  # never a mixed-up frame
    assert asm.errors["incomplete"] == lost_mid + lost_close - last_close_lost
    assert got == sorted(got)
    asm.push((0x7F0, b""))
    assert asm.errors["unknown_id"] == 1


def test_kind_of_and_closing():
    assert frames.kind_of(0x200) == "sensors"
    assert frames.kind_of(0x100) == "actuators"
    assert frames.kind_of(0x300) == "telemetry"
    assert frames.kind_of(0x010) == "control"
    assert frames.is_closing(0x20F) and not frames.is_closing(0x200)


def _values_of(kind, rng):
    """Values of every signal of `kind` within the DBC's range (raw counts for scale 1)."""
    out = {}
    for name in codec.KIND_MESSAGES[kind]:
        for sig, _u, scale, offset, lo, hi, *_ in codec.MESSAGES[name][4]:
            out[sig] = rng.randint(int(lo), int(hi)) if scale == 1 and offset == 0 \
                else rng.uniform(lo, hi)
    return out


@pytest.mark.parametrize("kind", ["sensors", "actuators", "telemetry"])
def test_encode_is_pack_of_the_codecs_messages(kind):
    """frames.encode (the fixed headers precomputed) gives pack(codec.encode(..)) byte for byte,
    and a frame that does not encode fails with the codec's own error."""
    rng = random.Random(kind)
    for _ in range(200):
        values = _values_of(kind, rng)
        assert frames.encode(kind, values) == frames.pack(codec.encode(kind, values))
    values = _values_of(kind, rng)
    missing = next(iter(values))
    del values[missing]
    with pytest.raises(codec.EncodeError, match=missing):
        frames.encode(kind, values)


def test_encode_control_frames_as_pack_does():
    hello = {"message": "HELLO", "protocol_version": 1, "role": 0}
    assert frames.encode("control", hello) == frames.pack(codec.encode("control", hello))
