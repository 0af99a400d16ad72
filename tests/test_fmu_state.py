"""FMU state get/set and (de)serialisation, determinism across instances, and the FMI error state.

A restored state must continue *bit-identically* (the same binary, the same inputs): the plant's
state is the whole snapshot, nothing lives outside it. The run used crosses events after the
snapshot point (stiction, the current limit, the gripper closing) so that any state kept outside
the snapshot would show.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.fmu_raw import FMICallException, RawPlant

PARAMS = {"theta1_0": 0.8, "theta2_0": -0.5, "omega2_0": 1.5, "Fs2": 0.5, "Fs1": 0.2,
          "t_peak": 0.2}
WATCH = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "motor_current",
         "motor_torque", "I_limit", "E_elec", "E_kin", "E_pot", "F_orthogonal", "gripper_pos",
         "imu2_fx", "stuck1", "stuck2", "caught", "collided"]


def duty(k: int) -> float:
    return 0.9 * math.sin(2 * math.pi * 1.3 * k * 1e-3)


def drive(p: RawPlant, k0: int, k1: int) -> np.ndarray:
    """Steps k0..k1-1 with the test's input schedule; the watched outputs after each step."""
    rows = []
    for k in range(k0, k1):
        p.set({"motor_duty": duty(k), "motor_enable": k % 700 < 500, "gripper_cmd": k > 900})
        p.step(1e-3, at=k * 1e-3)
        rows.append(p.get(WATCH))
    return np.array(rows, dtype=float)


@pytest.fixture
def plants(fmu_paths):
    made = []

    def make(fmi, name="raw"):
        made.append(RawPlant(fmu_paths[fmi], fmi, name))
        return made[-1]

    yield make
    for p in made:
        p.close()


@pytest.mark.parametrize("fmi", [2, 3])
def test_restored_state_continues_bit_identically(plants, fmi):
    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 400)
    state = p.get_state()
    first = drive(p, 400, 1600)
    # the segment after the snapshot is eventful: otherwise the check proves little
    assert np.max(np.abs(first[:, WATCH.index("motor_current")])) > 3.7
    assert np.any(first[:, WATCH.index("I_limit")] < 15.0)
    assert np.ptp(first[:, WATCH.index("gripper_pos")]) > 0.5
    p.set_state(state, 0.4)
    again = drive(p, 400, 1600)
    np.testing.assert_array_equal(again, first)
    # and a state can be restored more than once
    p.set_state(state, 0.4)
    np.testing.assert_array_equal(drive(p, 400, 1600), first)
    p.free_state(state)


@pytest.mark.parametrize("fmi", [2, 3])
def test_serialised_state_continues_bit_identically_in_a_fresh_instance(plants, fmi):
    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 700)
    state = p.get_state()
    blob = p.serialize(state)
    p.free_state(state)
    first = drive(p, 700, 1500)

    fresh = plants(fmi, "fresh")  # never initialised: the state carries everything
    restored = fresh.deserialize(blob)
    fresh.set_state(restored, 0.7)
    np.testing.assert_array_equal(drive(fresh, 700, 1500), first)
    # serialising the same state again gives the same bytes
    assert fresh.serialize(restored) == blob
    fresh.free_state(restored)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_foreign_or_damaged_serialised_state_is_refused(plants, fmi):
    p = plants(fmi)
    p.init(PARAMS)
    state = p.get_state()
    blob = p.serialize(state)
    with pytest.raises(FMICallException):
        p.deserialize(blob[:-8])
    assert any("deserialize" in m for m in p.log), p.log
    p.reset()
    damaged = bytearray(blob)
    damaged[12] ^= 0xFF  # inside the build token
    with pytest.raises(FMICallException):
        p.deserialize(bytes(damaged))


@pytest.mark.parametrize("fmi", [2, 3])
def test_two_interleaved_instances_match_separate_runs(plants, fmi):
    other = dict(PARAMS, theta1_0=-0.3, m2=2.5, Fc2=0.1)

    def alone(params):
        p = plants(fmi, "alone")
        p.init(params)
        return drive(p, 0, 1200)

    a_alone, b_alone = alone(PARAMS), alone(other)
    assert not np.array_equal(a_alone, b_alone)
    a, b = plants(fmi, "a"), plants(fmi, "b")
    a.init(PARAMS)
    b.init(other)
    a_rows, b_rows = [], []
    for k in range(0, 1200, 50):  # alternate in blocks, the inputs of each set just before
        a_rows.append(drive(a, k, k + 50))
        b_rows.append(drive(b, k, k + 50))
    np.testing.assert_array_equal(np.vstack(a_rows), a_alone)
    np.testing.assert_array_equal(np.vstack(b_rows), b_alone)


# --- the FMI error state ----------------------------------------------------------------------

@pytest.mark.parametrize("fmi", [2, 3])
def test_after_an_error_only_reset_or_a_saved_state_continue(plants, fmi):
    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 300)
    good = p.get_state()
    reference = drive(p, 300, 600)
    p.set_state(good, 0.3)
    with pytest.raises(FMICallException):
        p.step(1e-3, at=0.25)  # non-monotonic time
    # the error state: stepping and setting are refused, saying why
    with pytest.raises(FMICallException):
        p.step(1e-3, at=0.3)
    assert "error state" in p.log[-1] and "non-monotonic" in p.log[-1], p.log[-3:]
    with pytest.raises(FMICallException):
        p.set({"motor_duty": 0.1})
    with pytest.raises(FMICallException):
        p.get_state()  # a snapshot of a failed instance would restore as healthy
    # outputs can still be inspected, and are the last good ones (finite)
    assert all(math.isfinite(v) for v in p.get(WATCH))
    # restoring the saved state is a way out, and continues exactly as before
    p.set_state(good, 0.3)
    np.testing.assert_array_equal(drive(p, 300, 600), reference)
    p.free_state(good)


@pytest.mark.parametrize("fmi", [2, 3])
def test_refused_value_puts_the_instance_in_the_error_state_until_reset(plants, fmi):
    p = plants(fmi)
    with pytest.raises(FMICallException):
        p.set({"m1": -1.0})
    assert "m1" in p.log[-1]
    with pytest.raises(FMICallException):
        p.set({"m1": 3.0})  # even a good value: the simulation must not go on
    with pytest.raises(FMICallException):
        p.init({})
    p.reset()
    p.init({"m1": 3.0, "theta1_0": 0.2})
    p.step()
    assert p.get(["theta1"])[0] == pytest.approx(0.2, abs=1e-3)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_step_needing_too_many_sub_steps_is_refused_not_hung(plants, fmi):
    p = plants(fmi)
    p.init({"h_internal": 1e-6})
    with pytest.raises(FMICallException):
        p.step(100.0)  # 1e8 sub-steps
    assert "sub-steps" in p.log[-1], p.log[-1]
    p.reset()
    p.init({"h_internal": 1e-6})
    p.step(1e-3)  # 1000 sub-steps: fine
