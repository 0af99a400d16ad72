"""The per-frame path (SensorSuite.sample) gives the counts of the batch path (measure) for the
same seed: every model option, faults switching on and off, noise blocks refilled mid-run."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.sensors import SensorSuite, SuiteParams
from bench.sensors.synthetic import swing


def rows_of(plant: dict, n: int) -> list[dict]:
    return [{k: float(v[i]) for k, v in plant.items()} for i in range(n)]


def per_frame(suite: SensorSuite, plant: dict, t: np.ndarray) -> dict[str, np.ndarray]:
    frames = [suite.sample(row, t[i]) for i, row in enumerate(rows_of(plant, len(t)))]
    return {k: np.array([f[k] for f in frames]) for k in suite.signals}


def assert_same(a: dict, b: dict):
    bad = {k: int(np.sum(a[k] != b[k])) for k in a if not np.array_equal(a[k], b[k])}
    assert bad == {}, f"signals differing (samples): {bad}"


def params_from(draw) -> SuiteParams:
    p = SuiteParams()
    for imu in (p.imu1, p.imu2):
        imu.mount_rpy_deg = tuple(draw(st.floats(-180, 180)) for _ in range(3))
        imu.mount_damping = draw(st.sampled_from([0.15, 1.0]))
        imu.temp.warmup_c = draw(st.sampled_from([0.0, 5.0]))
    p.imu2.link = draw(st.sampled_from([1, 2]))
    p.vibration.level_is_rms = draw(st.booleans())
    p.vibration.phase_rad = draw(st.floats(-3, 3))
    p.encoder.zero_at_first = draw(st.booleans())
    p.encoder.zero_angle = draw(st.floats(-3, 3))
    p.encoder.sign = draw(st.sampled_from([1, -1]))
    p.pot.sign = draw(st.sampled_from([1, -1]))
    p.pot.hum_lsb = draw(st.sampled_from([0.0, 3.0]))
    p.ir.flicker_v = draw(st.sampled_from([0.0, 0.05]))
    if draw(st.booleans()):  # an obstacle under the line: line_along is read
        p.ir.obstacle_x, p.ir.obstacle_length, p.ir.obstacle_height = 0.5, 0.673, 0.099
    return p


@st.composite
def runs(draw):
    n = draw(st.integers(1, 40))
    t = np.cumsum([draw(st.floats(0.0, 5.0)) for _ in range(n)])
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    plant = swing(t, theta1_amp=draw(st.floats(0, 3)), theta2_amp=draw(st.floats(0, 3)),
                  omega=draw(st.floats(0.1, 20)),
                  motor_current=rng.uniform(-20, 20, n), gripper_pos=rng.uniform(0, 1, n),
                  line_dist=rng.uniform(-0.05, 0.2, n), line_along=rng.uniform(0, 1, n))
    if draw(st.booleans()):
        plant["holding_b"] = (rng.random(n) < 0.5).astype(float)
    if draw(st.booleans()):
        plant["imu1_temperature"] = rng.uniform(-20, 60, n)
    return params_from(draw), plant, t, draw(st.integers(0, 2**32 - 1))


@settings(max_examples=120, deadline=None, derandomize=True)
@given(run=runs())
def test_sample_equals_measure_for_any_configuration(run):
    params, plant, t, seed = run
    batch = SensorSuite(params=params, seed=seed).measure(plant, t)
    assert_same(per_frame(SensorSuite(params=params, seed=seed), plant, t), batch)


FAULTS = [
    {"kind": "noise_scale", "target": "imu1.gyro", "factor": 4.0, "start": 0.5, "duration": 1.0},
    {"kind": "noise_scale", "target": "imu1_gx", "factor": 3.0, "start": 1.0, "duration": 1.0},
    {"kind": "bias", "target": "imu2.accel", "value": 0.3, "start": 1.0, "duration": 2.0},
    {"kind": "bias", "target": "pot", "counts": -40, "start": 2.5},
    {"kind": "spike", "target": "current", "magnitude": 1.0, "probability": 0.3, "start": 1.5,
     "duration": 1.0},
    {"kind": "ir_false_positive", "target": "ir", "probability": 0.4, "start": 3.0,
     "duration": 0.5},
    {"kind": "dropout", "target": "imu1.mag", "probability": 0.5, "start": 3.5, "duration": 1.0},
    {"kind": "dropout", "target": "enc_counts", "probability": 0.5, "mode": "zero", "start": 4.0},
    {"kind": "stuck", "target": "imu2_gz", "start": 4.2, "duration": 0.3},
]


def test_sample_equals_measure_while_faults_switch_on_and_off():
    t = np.arange(600) * 0.01  # 6 s: every window opens, most close again
    plant = swing(t, motor_current=3 * np.sin(t), line_dist=0.2 - 0.05 * t, gripper_pos=t / 6)
    batch = SensorSuite(seed=9, faults=FAULTS).measure(plant, t)
    assert_same(per_frame(SensorSuite(seed=9, faults=FAULTS), plant, t), batch)
    clean = SensorSuite(seed=9).measure(plant, t)
    assert not np.array_equal(batch["pot_adc"], clean["pot_adc"])  # the faults did act


def test_mixing_sample_and_measure_keeps_the_stream_across_noise_blocks():
    # More frames than one noise block, drawn in a mix of single frames and uneven batches.
    t = np.arange(1500) * 0.01
    plant = swing(t, motor_current=1.0, line_dist=0.1)
    whole = SensorSuite(seed=4).measure(plant, t)
    mixed = SensorSuite(seed=4)
    parts, i = [], 0
    for size in [1, 1, 300, 1, 255, 1, 1, 600, 1]:
        part = {k: v[i:i + size] for k, v in plant.items()}
        parts.append(per_frame(mixed, part, t[i:i + size]) if size == 1
                     else mixed.measure(part, t[i:i + size]))
        i += size
    parts.append(per_frame(mixed, {k: v[i:] for k, v in plant.items()}, t[i:]))
    assert_same({k: np.concatenate([p[k] for p in parts]) for k in whole}, whole)


def test_sample_refuses_a_non_finite_output_by_signal():
    row = rows_of(swing(np.zeros(1), motor_current=0.0, line_dist=0.1), 1)[0]
    with pytest.raises(ValueError, match="motor_current_adc: non-finite"):
        SensorSuite().sample({**row, "motor_current": float("nan")}, 0.0)
    with pytest.raises(ValueError, match="ir_adc: non-finite"):
        SensorSuite().sample({**row, "line_dist": float("nan")}, 0.0)


def test_same_seed_same_frames_run_to_run():
    t = np.arange(300) * 0.01
    plant = swing(t, motor_current=1.0, line_dist=0.1)
    a, b = (per_frame(SensorSuite(seed=11), plant, t) for _ in range(2))
    assert_same(a, b)
    c = per_frame(SensorSuite(seed=12), plant, t)
    assert not np.array_equal(a["imu1_gx"], c["imu1_gx"])


def _one_row_block(suite: SensorSuite, row: np.ndarray) -> None:
    """Make `row` (counts, offsets folded in) the suite's next noise row, in every form the
    per-frame path reads it (white-box: the compiled frame's guard is what is tested)."""
    blocks = suite._noise
    blocks.si, blocks.scaled = row[None, :] * blocks.lsb, row[None, :].copy()
    blocks._rows = None   # made from scaled on use
    blocks.tol = blocks.tolerance(blocks.scaled)
    blocks.top = 1.0 - blocks.tol
    blocks.next = 0


def _product_counts(suite: SensorSuite, u: list, row: np.ndarray) -> dict:
    """The frame by the matrix product (BLAS), which the compiled frame must equal."""
    return dict(zip(suite.signals, suite._quantised(np.array(u) @ suite._a_counts + row)))


def test_compiled_frame_equals_the_matrix_product_at_a_whole_count():
    # Signals with several terms are summed left to right by the compiled frame and in BLAS's
    # own order (with fused multiply-adds where the CPU has them) by the product: the sums can
    # differ in the last bit. Put such a value an ulp from a whole count, where the two floors
    # differ: the frame must still be the product's (the compiled frame defers to it there).
    rng = np.random.default_rng(3)
    suite = SensorSuite(seed=1)
    multi = suite._compiled._multi
    base = rows_of(swing(np.zeros(1), motor_current=1.0, line_dist=0.1), 1)[0]
    found = 0
    for _ in range(400):
        plant = {**base, **{k: float(rng.uniform(-30, 30)) for k in
                            ("imu1_wz", "imu1_fx", "imu1_fy", "imu2_wz", "imu2_fx", "imu2_fy")}}
        u = [x for inputs in suite._inputs for x in inputs(plant, 0.0)]
        blas = (np.array(u) @ suite._a_counts).tolist()
        for k in multi:
            mine = 0.0
            for j in np.flatnonzero(suite._a_counts[:, k]):
                mine += u[j] * float(suite._a_counts[j, k])
            if mine == blas[k]:
                continue
            hi = max(mine, blas[k])
            row = suite._noise.offset.copy()
            row[k] = float(np.ceil(hi)) - hi  # hi + row[k] lands on the whole count
            if np.floor(mine + row[k]) == np.floor(blas[k] + row[k]):
                continue
            found += 1
            _one_row_block(suite, row)
            assert suite.sample(plant, 0.0) == _product_counts(suite, u, row)
    if not found:
        pytest.skip("this BLAS sums these signals as the compiled frame does: nothing to defer")


def test_compiled_frame_equals_the_matrix_product_on_random_rows():
    rng = np.random.default_rng(5)
    suite = SensorSuite(seed=2)
    base = rows_of(swing(np.zeros(1), motor_current=1.0, line_dist=0.1), 1)[0]
    for _ in range(300):
        plant = {**base, **{k: float(rng.uniform(-50, 50)) for k in
                            ("theta1", "theta2", "imu1_wz", "imu1_fx", "imu2_fy", "motor_current")}}
        u = [x for inputs in suite._inputs for x in inputs(plant, 0.0)]
        row = suite._noise.offset + rng.normal(0, 40, len(suite.signals))
        _one_row_block(suite, row)
        assert suite.sample(plant, 0.0) == _product_counts(suite, u, row)


def test_a_suite_pickles_and_copies_with_its_state():
    # A worker process may be handed a suite: the copy compiles its frame anew and goes on with
    # the same noise stream, so the same frames as the original.
    import copy
    import pickle

    t = np.arange(300) * 0.01
    rows = rows_of(swing(t, motor_current=1.0, line_dist=0.1), len(t))
    suite = SensorSuite(seed=6)
    for i in range(100):
        suite.sample(rows[i], t[i])
    twins = [pickle.loads(pickle.dumps(suite)), copy.deepcopy(suite)]
    expected = [suite.sample(rows[i], t[i]) for i in range(100, 300)]
    for twin in twins:
        assert twin._compiled is not suite._compiled
        assert [twin.sample(rows[i], t[i]) for i in range(100, 300)] == expected


def test_noise_drawn_ahead_is_handed_out_as_the_rows_drawn_on_use():
    """Blocks drawn ahead while the lane reads the rows held (draw_ahead) come out of ensure,
    refill (row) and take in their order: the same rows as a suite that draws each on use; the
    rows held, and where the next one is, are left as they were while the lane reads them."""
    def rows(suite, ahead):
        noise, out = suite._noise, []
        for want, then in [(100, 600), (100, 100), (300, 0), (50, 300)]:
            noise.ensure(want)
            held, scaled, at = noise.si, noise.scaled, noise.next
            if ahead and then:
                noise.draw_ahead(then, want)
                assert noise.si is held and noise.scaled is scaled and noise.next == at
            out.append(noise.si[noise.next:noise.next + want].copy())
            noise.next += want        # what the lane read
        out += [noise.si[noise.row()].copy() for _ in range(300)]   # the per-frame path
        out.append(noise.take(700))                                  # the batch path
        return np.concatenate([np.atleast_2d(r) for r in out])
    drawn_on_use, drawn_ahead = rows(SensorSuite(seed=5), False), rows(SensorSuite(seed=5), True)
    assert drawn_on_use.shape == drawn_ahead.shape == (1550, len(SensorSuite().signals))
    assert np.array_equal(drawn_on_use, drawn_ahead)
