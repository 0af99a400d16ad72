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


# --- a serialised state from outside is never trusted ---------------------------------------

import ctypes  # noqa: E402
import shutil  # noqa: E402
import struct  # noqa: E402
import subprocess  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def layout(tmp_path_factory) -> dict:
    """name -> (offset, size, kind) of every field of a serialised state, and its total size,
    from plant_fmu/tests/state_layout.c compiled against the same headers as the FMUs."""
    from plant_fmu import build as fmu_build
    from plant_fmu import variables as V

    if shutil.which("gcc") is None:
        pytest.skip("gcc is not on PATH")
    tmp = tmp_path_factory.mktemp("state_layout")
    (tmp / "plant_vars.h").write_text(fmu_build.gen_header(V.rows()))
    exe = tmp / "state_layout"
    res = subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{tmp}",
                          f"-I{REPO / 'plant_fmu' / 'c'}",
                          str(REPO / "plant_fmu" / "tests" / "state_layout.c"), "-o", str(exe)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
    fields = {}
    for line in out:
        parts = line.split()
        if len(parts) == 4:
            fields[parts[0]] = (int(parts[1]), int(parts[2]), parts[3])
        elif len(parts) == 2 and parts[0] == "size":
            total = int(parts[1])
    return {"fields": fields, "size": total}


def _bad_values(name: str, kind: str, size: int) -> list[bytes]:
    """Values the field can never hold in a state the plant wrote (all of them are refused)."""
    f64 = lambda x: struct.pack("<d", x)  # noqa: E731
    i32 = lambda x: struct.pack("<i", x)  # noqa: E731
    if kind == "f64":
        out = [f64(math.nan), f64(math.inf)]
        extra = {"s.grip": 1.5, "s.i2t": -1.0, "s.q": 1e12, "s.v": 1e9, "s.i_limit": 7.0,
                 "s.th_offset": 0.5, "s.geo": 1e3}
        for prefix, x in extra.items():
            if name.startswith(prefix):
                out.append(f64(x))
        return out
    if kind == "bool":
        return [bytes([2]), bytes([0xFF])]
    if kind == "int":
        return {"s.root": [i32(2), i32(-1), i32(1 << 20), i32(1)],  # 1: B's geometry is not A's
                "s.mode": [i32(4), i32(-1), i32(1), i32(2)],  # caught / flight: A alone holds
                "phase": [i32(0), i32(3), i32(16)]}[name]
    if kind == "u32":
        return [b"\xff\xff\xff\x7f"]
    assert kind == "token", kind
    return [b"{" + b"0" * 35 + b"}\0\0\0", b"x" * 40]


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_serialised_state_with_any_field_corrupted_is_refused_naming_it(plants, fmi, layout):
    from plant_fmu.variables import VARIABLES

    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 500)  # hanging from A, swinging, with stiction and the current limit active
    state = p.get_state()
    blob = p.serialize(state)
    p.free_state(state)
    assert len(blob) == layout["size"]
    reference = drive(p, 500, 700)
    bounded = {name: b for name, typ, caus, _, _, b, _ in VARIABLES
               if caus in ("parameter", "input") and b is not None}
    tried = 0
    for name, (offset, size, kind) in layout["fields"].items():
        values = _bad_values(name, kind, size)
        short = name.split(".")[-1]
        if short in bounded and bounded[short][0] > -math.inf:  # just below the accepted range
            lo = bounded[short][0]
            values.append(struct.pack("<d", lo if "l" in bounded[short][2] else lo - 1e-3))
        for bad in values:
            assert len(bad) == size, name
            corrupt = blob[:offset] + bad + blob[offset + size:]
            if corrupt == blob:
                continue
            p.log.clear()
            with pytest.raises(FMICallException):
                p.deserialize(corrupt)
            assert p.log and name in p.log[-1], (name, bad, p.log[-1:])
            assert "refused" in p.log[-1]
            tried += 1
    assert tried > 2 * len(layout["fields"])
    # the importer's process is alive and the instance usable: the good state still restores
    good = p.deserialize(blob)
    p.set_state(good, 0.5)
    np.testing.assert_array_equal(drive(p, 500, 700), reference)
    p.free_state(good)


@pytest.mark.parametrize("fmi", [2, 3])
def test_bytes_no_field_covers_are_padding(plants, fmi, layout):
    """The layout lists every field: flipping any other byte changes nothing."""
    covered = bytearray(layout["size"])
    for offset, size, _ in layout["fields"].values():
        covered[offset:offset + size] = b"\1" * size
    padding = [i for i, c in enumerate(covered) if not c]
    assert len(padding) < 0.05 * layout["size"]
    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 300)
    state = p.get_state()
    blob = p.serialize(state)
    p.free_state(state)
    reference = drive(p, 300, 400)
    flipped = bytearray(blob)
    for i in padding:
        flipped[i] ^= 0xFF
    restored = p.deserialize(bytes(flipped))
    p.set_state(restored, 0.3)
    np.testing.assert_array_equal(drive(p, 300, 400), reference)
    p.free_state(restored)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_corrupted_state_in_memory_is_refused_by_set_state(plants, fmi, layout):
    p = plants(fmi)
    p.init(PARAMS)
    drive(p, 0, 200)
    state = p.get_state()
    good = ctypes.string_at(state, layout["size"])
    reference = drive(p, 200, 300)
    for name, bad in (("s.root", struct.pack("<i", 5)), ("s.mode", struct.pack("<i", 9))):
        offset, size, _ = layout["fields"][name]
        ctypes.memmove(state, good[:offset] + bad + good[offset + size:], layout["size"])
        with pytest.raises(FMICallException):
            p.set_state(state, 0.2)
        assert name in p.log[-1], p.log[-1:]
    ctypes.memmove(state, good, layout["size"])
    p.set_state(state, 0.2)
    np.testing.assert_array_equal(drive(p, 200, 300), reference)
    p.free_state(state)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("situation", ["caught", "hanging from B", "free flight"])
def test_states_of_every_mode_round_trip(plants, fmi, situation):
    """The checks refuse only impossible states: one of each mode serialises and restores."""
    import tests.test_fmu_handover as ho

    p = plants(fmi)
    probe = {"l1": 0.798, "l2": 1.0}

    class _P:  # pose_with_b_at only needs parameters
        parameters = probe
    th1, th2 = ho.pose_with_b_at(_P, -1.2, 0.05)
    if situation == "free flight":
        p.init({"F_hold_max": 1.0, "theta1_0": 0.4, "omega1_0": 1.0})
    else:
        p.init({"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0, "F_hold_max": 1e6},
               {"gripper_cmd": True})
    k = 0
    for k in range(20):
        p.step(1e-3, at=k * 1e-3)
    if situation == "hanging from B":
        p.set({"gripperA_cmd": False})
        for k in range(20, 60):
            p.step(1e-3, at=k * 1e-3)
    flags = dict(zip(["caught", "holding_a", "holding_b", "detached"],
                     p.get(["caught", "holding_a", "holding_b", "detached"])))
    expect = {"caught": {"caught": True}, "hanging from B": {"holding_b": True, "holding_a": False},
              "free flight": {"detached": True}}[situation]
    assert all(flags[key] is v for key, v in expect.items()), flags
    state = p.get_state()
    blob = p.serialize(state)
    t = (k + 1) * 1e-3
    first = [p.get(WATCH)]
    p.step(1e-3, at=t)
    first.append(p.get(WATCH))
    restored = p.deserialize(blob)
    p.set_state(restored, t)
    again = [p.get(WATCH)]
    p.step(1e-3, at=t)
    again.append(p.get(WATCH))
    assert again == first
