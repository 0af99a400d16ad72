"""Detachment (hold capacity exceeded), collisions with the obstacle, and catch semantics at the
jaw-distance limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.test_fmu_handover import pose_with_b_at

FINITE = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "motor_current",
          "F_parallel", "F_orthogonal", "ee_x", "ee_y", "E_kin", "E_pot", "imu1_fx", "imu2_fy"]


def test_violent_motor_driven_swing_exceeds_the_hold_capacity(make_plant):
    """Released high (126 deg) with the elbow motor at full duty: the pull passes 180 N."""
    p = make_plant(parameters={"theta1_0": 2.2, "obstacle_length": 0.0})
    limit = p.parameters["F_hold_max"]

    def pump(t, out):
        return {"motor_enable": True, "motor_duty": 1.0}

    run = p.simulate(3.0, outputs=FINITE + ["detached", "holding_a"], inputs=pump)
    assert np.any(run["detached"]), f"peak pull {np.max(run['F_orthogonal']):.1f} N"
    k = int(np.argmax(run["detached"] > 0.5))
    assert np.max(np.abs(run["F_orthogonal"][:k])) <= limit  # held while within capacity
    assert np.max(np.abs(run["F_orthogonal"][:k])) > 0.8 * limit  # and came close before
    assert np.all(run["detached"][k:]) and not np.any(run["holding_a"][k:])
    assert np.all(run["F_orthogonal"][k:] == 0.0)  # free flight: nothing holds it
    for name in FINITE:
        assert np.all(np.isfinite(run[name])), name
    assert any("overload" in line for line in p.log), p.log[-5:]


@pytest.mark.parametrize("margin, lets_go", [(-0.5, True), (+0.01, False)])
def test_a_hold_capacity_just_below_the_weight_lets_go(make_plant, margin, lets_go):
    """At rest the pull is the weight, (4.071 + 2.188) kg * 9.81 = 61.4 N: F_hold_max 0.5 N
    below it lets go at once; 0.01 N above it holds."""
    probe = make_plant()
    m = probe.parameters
    weight = (m["m1"] + m["m2"]) * m["g"]
    p = make_plant(parameters={"F_hold_max": weight + margin, "obstacle_length": 0.0})
    run = p.simulate(0.5, outputs=["detached", "F_orthogonal", "ee_y", "E_kin"])
    assert bool(run["detached"][-1]) is lets_go
    if lets_go:
        assert run["detached"][1] == 1.0  # in the first step
        assert run["ee_y"][-1] < run["ee_y"][0] - 0.5 * 9.81 * 0.45 ** 2  # falls freely
        assert np.all(np.isfinite(run["E_kin"]))
    else:
        assert not np.any(run["detached"])
        assert run["F_orthogonal"][-1] == pytest.approx(weight, rel=1e-9)


OBSTACLE_X = 1.75


def _swing_through(make_plant, obstacle_length):
    """Rigid, frictionless: released at -89 deg, gripper B swings up to +89 deg, 87 mm below
    the line axis at x = 1.8 m: inside the damper's box (0 .. 99 mm below the axis) if present."""
    return make_plant(parameters={"Fc1": 0.0, "fv1": 0.0, "Fc2": 0.0, "fv2": 0.0,
                                  "theta1_0": -1.55, "theta2_0": 0.0, "elbow_locked": True,
                                  "obstacle_x": OBSTACLE_X, "obstacle_length": obstacle_length,
                                  "obstacle_height": 0.099, "F_hold_max": 1e6})


OUTS = ["collided", "line_dist", "line_along", "elbow_x", "elbow_y", "ee_x", "ee_y"]


def _link2_in_box(run, k, line_y=0.05, h=0.099, half=0.3365) -> bool:
    """Does link 2 (elbow -> gripper B) at sample k pass through the damper's box? (level line)"""
    s = np.linspace(0.0, 1.0, 4001)
    x = run["elbow_x"][k] + s * (run["ee_x"][k] - run["elbow_x"][k])
    d = line_y - (run["elbow_y"][k] + s * (run["ee_y"][k] - run["elbow_y"][k]))
    return bool(np.any((np.abs(x - OBSTACLE_X) <= half) & (d >= 0.0) & (d <= h)))


def test_an_obstacle_in_the_free_grippers_path_is_a_collision(make_plant):
    p = _swing_through(make_plant, 0.673)
    run = p.simulate(2.5, outputs=OUTS)
    hit = np.flatnonzero(run["collided"] > 0.5)
    assert hit.size, "no collision"
    k = hit[0]
    assert np.all(run["collided"][k:])  # latched
    # flagged at the first sample at which link 2 / gripper B is inside the damper, not before
    assert _link2_in_box(run, k) and not _link2_in_box(run, k - 1)
    assert any("gripper B hit the obstacle" in line for line in p.log), p.log[-5:]


def test_the_same_swing_without_the_obstacle_is_clean(make_plant):
    p = _swing_through(make_plant, 0.0)
    run = p.simulate(2.5, outputs=OUTS)
    inside = ((run["line_along"] > OBSTACLE_X - 0.3365) & (run["line_along"] < OBSTACLE_X + 0.3365)
              & (run["line_dist"] < 0.099))
    assert np.any(inside)  # it does pass where the damper would be
    assert not np.any(run["collided"])


@pytest.mark.parametrize("offset, catches", [
    (0.0347 - 1e-4, True), (0.0347 + 1e-4, False),        # below the line axis
    (-(0.0347 - 1e-4), True), (-(0.0347 + 1e-4), False),  # above it
])
def test_catch_only_within_the_jaw_distance_limit(make_plant, offset, catches):
    """Capture radius (jaw_opening - d_line) / 2 = 34.7 mm, on either side of the axis."""
    probe = make_plant()
    capture = 0.5 * (probe.parameters["jaw_opening"] - probe.parameters["d_line"])
    assert capture == pytest.approx(0.0347, abs=1e-12)
    th1, th2 = pose_with_b_at(probe, -1.2, probe.parameters["line_y"] - offset)
    p = make_plant(parameters={"g": 0.0, "theta1_0": th1, "theta2_0": th2,
                               "obstacle_length": 0.0})
    assert p.get("line_dist")["line_dist"] == pytest.approx(offset, abs=1e-9)
    p.set_inputs({"gripper_cmd": True})
    run = p.simulate(p.parameters["t_close"] + 0.05, outputs=["caught", "gripper_pos", "holding_b",
                                                              "collided"])
    assert bool(run["caught"][-1]) is catches and bool(run["holding_b"][-1]) is catches
    pc = 1 - p.parameters["d_line"] / p.parameters["jaw_opening"]
    assert run["gripper_pos"][-1] == pytest.approx(pc if catches else 1.0, abs=1e-12)
    if offset > 0:  # from below, the link stays clear of the conductor: no collision
        assert not np.any(run["collided"])
    assert any(("catch" if catches else "miss") in line for line in p.log)


def test_an_open_jaw_does_not_catch_and_closing_far_below_misses(make_plant):
    probe = make_plant()
    th1, th2 = pose_with_b_at(probe, -1.2, probe.parameters["line_y"])
    p = make_plant(parameters={"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0})
    # with gravity the robot falls away from the line while the jaw stays open: no catch
    run = p.simulate(0.3, outputs=["caught", "line_dist"])
    assert not np.any(run["caught"]) and run["line_dist"][-1] > 0.05
    # closing now, far below the line: a miss
    p.set_inputs({"gripper_cmd": True})
    run = p.simulate(p.parameters["t_close"] + 0.05, outputs=["caught", "gripper_pos"])
    assert not np.any(run["caught"]) and run["gripper_pos"][-1] == 1.0
    assert math.isfinite(p.get("E_kin")["E_kin"])
