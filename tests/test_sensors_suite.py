"""The SensorSuite: a full sensor frame, seeded and batch-independent; IR, current, protocol fit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.sensors import (CurrentMonitor, CurrentMonitorParams, IrLineSensor, IrParams, SensorSuite, SuiteParams,
                           override)
from bench.sensors.ir_line import blocked_fraction
from bench.sensors.suite import PLANT_OUTPUTS, protocol_mismatches
from bench.sensors.synthetic import swing
from protocols import codec

T = np.arange(500) * 0.01


def plant(t=T, **extra):
    return swing(t, motor_current=2.0 * np.sin(t), line_dist=0.2 - 0.05 * t, **extra)


def test_frame_has_every_wire_signal_as_ints_in_their_registers():
    suite = SensorSuite(seed=1)
    p = {k: float(v[10]) for k, v in plant().items()}
    frame = suite.sample(p, T[10])
    assert set(frame) == set(suite.signals)
    for name, value in frame.items():
        sc = suite.scales[name]
        assert isinstance(value, int) and sc.lo <= value <= sc.hi, name


def test_sensor_signals_match_the_protocol():
    assert protocol_mismatches(SensorSuite().scales) == []


def test_seeded_determinism_and_batch_independence():
    faults = [{"kind": "spike", "target": "imu1.gyro", "counts": 100, "probability": 0.2,
               "start": 1.0, "duration": 1.0},
              {"kind": "dropout", "target": "pot", "probability": 0.5, "start": 2.0},
              {"kind": "stuck", "target": "imu2_ax", "start": 3.0, "duration": 0.5}]
    a = SensorSuite(seed=42, faults=faults).measure(plant(), T)
    b = SensorSuite(seed=42, faults=faults).measure(plant(), T)
    c = SensorSuite(seed=43, faults=faults).measure(plant(), T)
    assert all(np.array_equal(a[n], b[n]) for n in a)
    assert not np.array_equal(a["imu1_gx"], c["imu1_gx"])
    assert not np.array_equal(a["pot_adc"], c["pot_adc"])
    # One sample at a time, or in uneven chunks, gives the very same frames.
    stream = SensorSuite(seed=42, faults=faults)
    p = plant()
    rows = [stream.sample({k: v[i] for k, v in p.items()}, T[i]) for i in range(len(T))]
    assert all(np.array_equal(a[n], [r[n] for r in rows]) for n in a)
    chunked = SensorSuite(seed=42, faults=faults)
    parts = [chunked.measure({k: v[i:j] for k, v in p.items()}, T[i:j])
             for i, j in ((0, 7), (7, 250), (250, 500))]
    assert all(np.array_equal(a[n], np.concatenate([q[n] for q in parts])) for n in a)


def test_reset_replays_the_state_but_not_the_noise():
    suite = SensorSuite(seed=5, params=SuiteParams())
    suite.params.encoder.zero_at_first = True
    suite.encoder.reset()
    first = suite.measure(plant(), T)
    suite.reset()
    again = suite.measure(plant(), T)
    assert first["enc_counts"][0] == again["enc_counts"][0] == 0
    assert np.array_equal(first["enc_counts"], again["enc_counts"])


def test_to_si_inverts_the_scales_within_half_a_count():
    quiet = SuiteParams()
    quiet.pot.noise_lsb = 0.0
    quiet.current.noise_lsb = 0.0
    suite = SensorSuite(params=quiet, seed=0)
    p = plant()
    si = suite.to_si(suite.measure(p, T))
    assert np.max(np.abs(si["pot_adc"] - p["theta1"])) <= abs(suite.scales["pot_adc"].lsb) / 2
    assert np.max(np.abs(si["enc_counts"] - p["theta2"])) <= suite.scales["enc_counts"].lsb / 2
    lsb_i = suite.scales["motor_current_adc"].lsb
    assert np.max(np.abs(si["motor_current_adc"] - p["motor_current"])) <= lsb_i / 2 + 1e-12


def test_current_monitor_scale_mid_scale_and_saturation():
    quiet = CurrentMonitor(CurrentMonitorParams(noise_lsb=0.0), seed=0)
    sc = quiet.scales["motor_current_adc"]
    assert sc.zero == 2048
    assert sc.lsb == pytest.approx(15.0 / 2048, rel=1e-9)  # ±15 A over ±4 V over 0..3.3 V
    amps = np.array([0.0, 1.0, 14.0, 20.0, -20.0])
    c = quiet.measure({"motor_current": amps}, np.zeros(5))["motor_current_adc"]
    assert list(c) == [2048, 2048 + round(1.0 / sc.lsb), 2048 + round(14.0 / sc.lsb), 4095, 0]
    # With the ADC's noise the saturated ESCON output still reads at the ends.
    noisy = CurrentMonitor(seed=4).measure({"motor_current": np.repeat([20.0, -20.0], 500)},
                                           np.zeros(1000))["motor_current_adc"]
    assert np.all(noisy[:500] >= 4090) and np.all(noisy[500:] <= 5)


def ir_reading(line_dist, gripper_pos=0.0, **params):
    ir = IrLineSensor(IrParams(**params), seed=2)
    n = len(np.atleast_1d(line_dist))
    c = ir.measure({"line_dist": line_dist, "gripper_pos": gripper_pos}, np.zeros(n))["ir_adc"]
    return ir, c


def test_ir_level_falls_sharply_when_the_conductor_is_in_the_beam():
    p = IrParams()
    r = p.conductor_diameter / 2
    d = np.linspace(0.15, -0.05, 4001)  # the line approaches from above, then is held
    ir, c = ir_reading(d)
    clear = ir.scales["ir_adc"].to_counts(p.v_clear)
    inside = np.abs(d - p.beam_height) < r - p.beam_width / 2
    outside = np.abs(d - p.beam_height) > r + p.beam_width / 2
    assert np.all(np.abs(c[outside] - clear) < 60)
    assert np.all(np.abs(c[inside] - ir.blocked_counts) < 60)
    # Sharp: from 90 % to 10 % of the swing within one beam width (4 mm) of travel, and the
    # fall starts where the conductor's edge reaches the beam.
    hi_level = ir.blocked_counts + 0.9 * (clear - ir.blocked_counts)
    lo_level = ir.blocked_counts + 0.1 * (clear - ir.blocked_counts)
    d_start, d_end = d[np.argmax(c < hi_level)], d[np.argmax(c < lo_level)]
    assert 0 < d_start - d_end <= p.beam_width
    assert d_start == pytest.approx(p.beam_height + r, abs=p.beam_width / 2)
    assert blocked_fraction(p, p.beam_height + r) == pytest.approx(0.5)


def test_ir_beam_is_lost_when_the_jaws_close():
    _, open_ = ir_reading(np.full(10, 0.5), gripper_pos=0.0)
    ir, closed = ir_reading(np.full(10, 0.5), gripper_pos=1.0)
    assert np.all(open_ > 3000) and np.all(np.abs(closed - ir.blocked_counts) < 60)


def test_override_applies_a_scenario_table_and_rejects_typos():
    p = override(SuiteParams(), {"pot": {"noise_lsb": 3.0}, "imu1": {"mount_damping": 1.0,
                                 "gyro": {"bias_0c_dps": [0.1, 0.2, 0.3]}}})
    assert p.pot.noise_lsb == 3.0 and p.imu1.mount_damping == 1.0
    assert p.imu1.gyro.bias_0c_dps == (0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match=r"sensors\.pot\.nosie_lsb: unknown"):
        override(SuiteParams(), {"pot": {"nosie_lsb": 3.0}})
    with pytest.raises(ValueError, match=r"sensors\.imu1\.gyro\.bias_0c_dps: must be a list of 3"):
        override(SuiteParams(), {"imu1": {"gyro": {"bias_0c_dps": [1, 2]}}})
    with pytest.raises(ValueError, match="must be a number"):
        override(SuiteParams(), {"pot": {"noise_lsb": "high"}})


def test_missing_plant_output_is_a_clear_error():
    sample = {k: float(v[0]) for k, v in plant().items() if k not in ("line_dist", "theta2")}
    with pytest.raises(KeyError, match="lacks theta2, line_dist"):
        SensorSuite().sample(sample, 0.0)


def test_from_scenario_takes_sensors_faults_and_the_plant_ambient():
    import tomllib

    scenario = tomllib.loads('[sensors.pot]\nnoise_lsb = 0.0\n'
                             '[[faults]]\nkind = "stuck"\ntarget = "pot"\ncounts = 99\nstart = 2.0\n')
    suite = SensorSuite.from_scenario(scenario, seed=3, plant_parameters={
        "T_ambient": 303.15, "obstacle_x": 0.9, "obstacle_length": 0.673, "Fc1": 0.2})
    assert suite.params.pot.noise_lsb == 0.0 and suite.params.imu2.temp.ambient_c == pytest.approx(30)
    assert suite.params.ir.obstacle_length == 0.673
    out = suite.measure(plant(), T)
    assert np.all(out["pot_adc"][T >= 2.0] == 99) and np.all(out["pot_adc"][T < 2.0] != 99)
    from bench.faults import FaultSpecError

    with pytest.raises(FaultSpecError, match=r"faults\[0\]\.target"):
        SensorSuite.from_scenario({"faults": [{"kind": "stuck", "target": "knee"}]})


def test_ir_beam_is_blocked_by_an_obstacle_under_the_line():
    # A Stockbridge damper (ROBOT.md §1): up to 673 mm long, 99 mm below the line axis.
    p = dict(obstacle_x=0.9, obstacle_length=0.673, obstacle_height=0.099)
    ir = IrLineSensor(IrParams(noise_v=0.0, **p), seed=0)
    along = np.array([0.0, 0.9, 0.9, 0.9, 1.3])
    # the beam 70 mm, 170 mm and on the damper's lower edge (99 mm) below the line
    dist = ir.p.beam_height + np.array([0.07, 0.07, 0.17, 0.099, 0.07])
    c = ir.measure({"line_dist": dist, "line_along": along, "gripper_pos": 0.0},
                   np.zeros(5))["ir_adc"]
    assert c[0] > 3400 and c[4] > 3400  # beside the damper: clear
    assert c[1] == ir.blocked_counts  # in the damper's shadow
    assert c[2] > 3400  # below it
    assert ir.blocked_counts < c[3] < 3400  # the beam's aperture half across its lower edge
    with pytest.raises(KeyError, match="line_along"):
        ir.measure({"line_dist": dist, "gripper_pos": 0.0}, np.zeros(5))


_plant_value = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(values=st.fixed_dictionaries({k: _plant_value for k in PLANT_OUTPUTS}),
       t=st.floats(min_value=0, max_value=1e5, allow_nan=False), seed=st.integers(0, 2**32))
def test_any_plant_sample_gives_a_frame_the_codec_accepts(values, t, seed):
    frame = SensorSuite(seed=seed).sample(values, t)
    msgs = codec.encode("sensors", {**frame, "bench_time_us": 0, "seq": 0})
    kind, back = codec.decode(msgs)
    assert kind == "sensors" and all(back[n] == v for n, v in frame.items())


def int32(x: int) -> int:
    return (x + 2**31) % 2**32 - 2**31


@pytest.mark.parametrize("path", ["sample", "measure"])
@pytest.mark.parametrize("direction", [1, -1], ids=["up", "down"])
def test_suite_encoder_wraps_past_2_31_like_an_int32_counter(path, direction):
    # θ2 turns far enough that the count passes +2^31 (or -2^31); the wire value must be what
    # an int32 counter on the MCU holds: it starts at the first reading and adds each sample's
    # step of counts, wrapping. θ2 sits 0..0.3 count from whole counts (no rounding ties).
    rng = np.random.default_rng(8)
    n = 400
    start = direction * (2**31 - 150)
    k = start + direction * np.cumsum(rng.integers(0, 4, n))  # whole counts, unwrapped
    lsb = 2 * np.pi / 2000
    t = np.arange(n) * 0.01
    p = plant(t)
    p["theta2"] = (k + rng.uniform(-0.3, 0.3, n)) * lsb
    suite = SensorSuite(seed=2)
    if path == "sample":
        got = [suite.sample({q: float(v[i]) for q, v in p.items()}, t[i])["enc_counts"]
               for i in range(n)]
    else:
        got = suite.measure(p, t)["enc_counts"].tolist()
    counter = [int32(int(k[0]))]
    for step in np.diff(k):
        counter.append(int32(counter[-1] + int(step)))
    assert got == counter
    assert max(got) > 2**31 - 10 and min(got) < -(2**31) + 10  # it did cross the boundary
    # ... and the wire carries it: the codec's int32 signal round-trips every value.
    frame = {n_: 0 for n_ in codec.signals("sensors")}
    for c in (got[0], got[-1], max(got), min(got)):
        assert codec.decode(codec.encode("sensors", {**frame, "enc_counts": c}))[1]["enc_counts"] == c


def test_a_scenarios_suite_is_not_range_checked_twice_yet_a_bare_one_is(monkeypatch):
    """Resolving a scenario checks its [sensors] values (SensorsSection builds a suite from
    them); the run's suite from the same values skips that walk. A suite from parameters the
    caller did not say it checked still checks them."""
    from bench.scenario.builtin import load_scenario
    from bench.sensors import ranges
    from bench.sensors.suite import SensorSuite, SuiteParams

    scn = load_scenario("damper")
    calls = []
    real = ranges.check
    monkeypatch.setattr(ranges, "check", lambda *a, **k: (calls.append(a), real(*a, **k))[1])
    scn.sensor_suite()
    assert calls == []
    bad = SuiteParams()
    bad.pot.noise_lsb = -1.0
    with pytest.raises(ValueError, match="noise_lsb"):
        SensorSuite(params=bad)
    assert calls
