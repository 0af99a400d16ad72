"""protocols.codec: round trips for every message and frame kind, agreement with cantools
(an independent implementation of the same DBC), and errors that name the message/signal."""

from __future__ import annotations

import math

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import codec, spec
from protocols.errors import DecodeError, EncodeError, FrameError

SPEC = spec.load()
DB = cantools.database.load_file(str(spec.DBC_PATH))


def raw_values(messages):
    """Strategy: raw integers within every signal's DBC range."""
    return st.fixed_dictionaries({s.name: st.integers(s.raw_min, s.raw_max)
                                  for m in messages for s in m.signals})


def physical(messages, raw):
    out = {}
    for m in messages:
        for s in m.signals:
            out[s.name] = raw[s.name] * s.scale + s.offset if s.scaled else raw[s.name]
    return out


@pytest.mark.parametrize("name", [m.name for m in SPEC.messages])
def test_every_message_round_trips_and_matches_cantools(name):
    m = SPEC.message(name)
    cm = DB.get_message_by_name(name)

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(raw_values([m]))
    def check(raw):
        values = physical([m], raw)
        cid, data = codec.encode_message(name, values)
        assert cid == m.frame_id and len(data) == m.dlc
        assert data == cm.encode(raw, scaling=False, strict=True)  # same bytes as cantools
        got_name, back = codec.decode_message((cid, data))
        assert got_name == name
        assert back == values  # exact: raw * scale on both sides
        assert cm.decode(data, scaling=False, decode_choices=False) == raw

    check()


@pytest.mark.parametrize("kind", ["sensors", "actuators", "telemetry"])
def test_every_frame_kind_round_trips(kind):
    msgs_spec = SPEC.by_kind(kind)

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(raw_values(msgs_spec), st.randoms(use_true_random=False))
    def check(raw, rnd):
        values = physical(msgs_spec, raw)
        msgs = codec.encode(kind, values)
        assert [cid for cid, _ in msgs] == [m.frame_id for m in msgs_spec]
        rnd.shuffle(msgs)  # decode does not depend on message order
        got_kind, back = codec.decode(msgs)
        assert got_kind == kind and back == values

    check()


@pytest.mark.parametrize("name", [m.name for m in SPEC.by_kind("control")])
def test_control_frames_round_trip(name):
    m = SPEC.message(name)

    @settings(max_examples=30, deadline=None, derandomize=True)
    @given(raw_values([m]))
    def check(raw):
        values = {"message": name, **physical([m], raw)}
        msgs = codec.encode("control", values)
        assert len(msgs) == 1
        assert codec.decode(msgs) == ("control", values)

    check()


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-1, 1, allow_nan=False), st.floats(0, 1, allow_nan=False))
def test_scaled_values_quantise_to_the_nearest_step(duty, grip):
    values = {"motor_duty": duty, "drive_cmd": -duty, "gripper_cmd": grip, "motor_enable": 1,
              "seq": 3}
    _, back = codec.decode(codec.encode("actuators", values))
    assert abs(back["motor_duty"] - duty) <= 0.5e-4 + 1e-12
    assert abs(back["drive_cmd"] + duty) <= 0.5e-4 + 1e-12
    assert abs(back["gripper_cmd"] - grip) <= 0.0025 + 1e-12


def full(kind, **over):
    values = {n: 0 for n in codec.signals(kind)}
    values.update(over)
    return values


@pytest.mark.parametrize("over, needle", [
    ({"pot_adc": 4096}, "JOINTS.pot_adc = 4096 is outside [0, 4095]"),
    ({"ir_adc": -1}, "LINE_IR.ir_adc = -1 is outside [0, 4095]"),
    ({"imu2_gz": 32768}, "IMU2_GYRO.imu2_gz = 32768 is outside [-32768, 32767]"),
    ({"enc_counts": 2**31}, "JOINTS.enc_counts"),
    ({"seq": -1}, "SENSOR_SYNC.seq = -1"),
    ({"imu1_ax": 1.5}, "IMU1_ACC.imu1_ax = 1.5: a raw count must be an integer"),
    ({"bench_time_us": "now"}, "SENSOR_SYNC.bench_time_us = 'now' is not a number"),
    ({"imu1_mx": None}, "IMU1_MAG.imu1_mx = None is not a number"),
])
def test_encode_errors_name_message_and_signal(over, needle):
    with pytest.raises(EncodeError) as exc:
        codec.encode("sensors", full("sensors", **over))
    assert needle in str(exc.value)


def test_encode_missing_signal_and_bad_kind():
    values = full("sensors")
    del values["motor_current_adc"]
    with pytest.raises(EncodeError, match="JOINTS: missing signal 'motor_current_adc'"):
        codec.encode("sensors", values)
    with pytest.raises(EncodeError, match="unknown frame kind 'sensor'"):
        codec.encode("sensor", full("sensors"))
    with pytest.raises(EncodeError, match="'message' must be one of HELLO"):
        codec.encode("control", {"message": "JOINTS"})
    with pytest.raises(EncodeError, match=r"ACTUATOR_CMD.motor_duty = 1.5 is outside \[-1, 1\]"):
        codec.encode("actuators", full("actuators", motor_duty=1.5))
    with pytest.raises(EncodeError, match="ACTUATOR_CMD.motor_duty = nan is not finite"):
        codec.encode("actuators", full("actuators", motor_duty=math.nan))


def test_decode_errors_name_the_problem():
    good = codec.encode("sensors", full("sensors"))
    by_id = dict(good)
    joints = codec.message_id("JOINTS")
    with pytest.raises(DecodeError, match="JOINTS: 7 data bytes, expected 8") as exc:
        codec.decode([(cid, d[:-1] if cid == joints else d) for cid, d in good])
    assert exc.value.kind == "length"
    with pytest.raises(DecodeError, match="unknown message id 0x7ff") as exc:
        codec.decode(good + [(0x7FF, b"")])
    assert exc.value.kind == "unknown_id"
    with pytest.raises(DecodeError, match="sensors frame is missing IMU2_MAG, SENSOR_SYNC"):
        codec.decode([m for m in good if m[0] not in (0x205, 0x20F)])
    with pytest.raises(DecodeError, match="JOINTS appears twice"):
        codec.decode(good + [(joints, by_id[joints])])
    with pytest.raises(DecodeError, match=r"ACTUATOR_SYNC \(actuators\) in a sensors frame"):
        codec.decode(good + codec.encode("actuators", full("actuators"))[1:])
    bad_pot = by_id[joints][:4] + (5000).to_bytes(2, "little") + by_id[joints][6:]
    with pytest.raises(DecodeError, match=r"JOINTS.pot_adc: raw value 5000 is outside \[0, 4095\]"):
        codec.decode([(cid, bad_pot if cid == joints else d) for cid, d in good])
    with pytest.raises(DecodeError, match="empty frame"):
        codec.decode([])
    hello = codec.encode("control", {"message": "HELLO", "protocol_version": 1, "role": 0})
    start = codec.encode("control", {"message": "START", "start_mode": 0})
    with pytest.raises(DecodeError, match="exactly one message"):
        codec.decode(hello + start)
    with pytest.raises(DecodeError, match="HELLO appears twice"):
        codec.decode(hello * 2)
    assert issubclass(DecodeError, FrameError)


def test_signal_metadata_comes_from_the_dbc():
    for m in SPEC.messages:
        cm = DB.get_message_by_name(m.name)
        for s in cm.signals:
            assert codec.signal_range(m.name, s.name) == (s.minimum, s.maximum)
            assert codec.signal_scale(m.name, s.name) == (s.scale, s.offset)
    assert codec.signal_range("sensors", "pot_adc") == (0, 4095)
    assert codec.signal_range("sensors", "enc_counts") == (-2**31, 2**31 - 1)
    assert codec.signal_range("IMU1_GYRO", "imu1_gx") == (-32768, 32767)
    assert codec.choices("TELEM_STATE", "fsm_state")[5] == "TRACK"
    with pytest.raises(KeyError, match="no signal 'pot'"):
        codec.signal_range("JOINTS", "pot")
    assert set(codec.signals("sensors")) >= {"imu1_gx", "imu2_temp", "enc_counts", "pot_adc",
                                             "ir_adc", "motor_current_adc", "bench_time_us", "seq"}
    assert codec.PROTOCOL_VERSION == DB.dbc.attributes["ProtocolVersion"].value


def test_kind_of_and_closing_ids():
    for m in SPEC.messages:
        assert codec.kind_of(m.frame_id) == m.kind
    assert codec.CLOSING_ID == {"sensors": 0x20F, "actuators": 0x101, "telemetry": 0x30F}
    with pytest.raises(DecodeError):
        codec.kind_of(0x555)
