"""Hand-over between the grippers: the robot hanging from B is the mirrored double pendulum
(links swapped, every output mapped, with friction and the motor driving), energy is continuous
across the re-rooting, and a full cycle caught -> hang from B -> A re-catches -> hang from A runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

FRICTIONLESS = {"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0, "Fs1": 0.0, "Fs2": 0.0}
FREE_SPACE = {"obstacle_length": 0.0, "F_hold_max": 1e6}


def pose_with_b_at(p, x: float, y: float, elbow_up: bool = False) -> tuple[float, float]:
    """Two-link inverse kinematics: (theta1, theta2) putting gripper B's jaw at (x, y)."""
    l1, l2 = p.parameters["l1"], p.parameters["l2"]
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    th2 = math.acos(c2) * (1 if elbow_up else -1)
    th1 = math.atan2(x, -y) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
    return th1, th2


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def duty(t: float) -> float:
    return 0.5 * math.sin(2 * math.pi * 1.1 * t) + 0.2


OUT = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "motor_current",
       "motor_torque", "I_limit", "E_elec", "E_kin", "E_pot", "F_x", "F_y", "F_orthogonal",
       "FB_x", "FB_y", "FB_orthogonal", "imu1_fx", "imu1_fy", "imu1_wz", "imu2_fx", "imu2_fy",
       "imu2_wz", "ee_x", "ee_y", "elbow_x", "elbow_y", "gripperA_x", "gripperA_y",
       "holding_a", "holding_b", "caught", "detached"]


def test_hanging_from_b_is_the_mirrored_robot_with_friction_and_motor(make_plant):
    """Every output of the robot hanging from B, mapped, equals the swapped robot's from A."""
    probe = make_plant()
    th1, th2 = pose_with_b_at(probe, 1.3, probe.parameters["line_y"])
    b = make_plant(parameters=dict(FREE_SPACE, theta1_0=th1, theta2_0=th2, t_peak=0.3),
                   inputs={"gripper_cmd": True})
    b.step(n=20)
    assert b.get("caught")["caught"]
    b.set_inputs({"gripperA_cmd": False})
    # one sub-step: A's jaw leaves the conductor; A lets go at the start of the next sub-step
    b.step(dt=b.parameters["h_internal"])
    start = b.get(OUT)
    assert start["caught"] and start["E_kin"] == 0.0
    m = b.parameters
    mirror = make_plant(parameters=dict(
        FREE_SPACE, m1=m["m2"], m2=m["m1"], l1=m["l2"], l2=m["l1"], lc1=m["l2"] - m["lc2"],
        lc2=m["l1"] - m["lc1"], I1=m["I2"], I2=m["I1"], t_peak=0.3,
        theta1_0=start["theta1"] + start["theta2"] + math.pi, theta2_0=-start["theta2"]))
    t0 = b.time
    rb = b.simulate(1.5, outputs=OUT, inputs=lambda t, _o: {"motor_enable": True,
                                                            "motor_duty": duty(t - t0)})
    ra = mirror.simulate(1.5, outputs=OUT, inputs=lambda t, _o: {"motor_enable": True,
                                                                 "motor_duty": -duty(t)})
    rb = {k: v[1:] for k, v in rb.items()}  # row 0: before the hand-over
    ra = {k: v[1:] for k, v in ra.items()}
    assert np.all(rb["holding_b"]) and not np.any(rb["holding_a"]) and not np.any(rb["detached"])
    assert np.ptp(rb["theta2"]) > 0.3 and np.max(np.abs(rb["motor_current"])) > 3.7
    assert np.min(rb["I_limit"]) < m["I_peak"]  # through the current limit too
    close = dict(rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(wrap(ra["theta1"] - rb["theta1"] - rb["theta2"] - math.pi), 0,
                               atol=1e-8)
    np.testing.assert_allclose(ra["theta2"], -rb["theta2"], atol=1e-8)
    np.testing.assert_allclose(ra["omega1"], rb["omega1"] + rb["omega2"], **close)
    np.testing.assert_allclose(ra["omega2"], -rb["omega2"], **close)
    np.testing.assert_allclose(ra["alpha1"], rb["alpha1"] + rb["alpha2"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ra["alpha2"], -rb["alpha2"], rtol=1e-6, atol=1e-6)
    for name in ("motor_current", "motor_torque"):
        np.testing.assert_allclose(ra[name], -rb[name], rtol=1e-6, atol=1e-6, err_msg=name)
    for name in ("I_limit", "E_elec", "E_kin"):
        np.testing.assert_allclose(ra[name], rb[name], rtol=1e-6, atol=1e-6, err_msg=name)
    weight = (m["m1"] + m["m2"]) * m["g"]
    np.testing.assert_allclose(ra["E_pot"], rb["E_pot"] - weight * rb["ee_y"], rtol=1e-7,
                               atol=1e-6)
    # the line's force: on B here, on the mirror's root (A) there; none on the open gripper
    for a_name, b_name in (("F_x", "FB_x"), ("F_y", "FB_y"), ("F_orthogonal", "FB_orthogonal")):
        np.testing.assert_allclose(ra[a_name], rb[b_name], rtol=1e-6, atol=1e-5, err_msg=b_name)
    assert not np.any(rb["F_x"]) and not np.any(rb["F_y"])
    # IMUs: the same links, with each link frame reversed (x runs from the other joint)
    for a_name, b_name in (("imu1_fx", "imu2_fx"), ("imu1_fy", "imu2_fy"),
                           ("imu2_fx", "imu1_fx"), ("imu2_fy", "imu1_fy")):
        np.testing.assert_allclose(ra[a_name], -rb[b_name], rtol=1e-6, atol=1e-6, err_msg=b_name)
    np.testing.assert_allclose(ra["imu1_wz"], rb["imu2_wz"], **close)
    np.testing.assert_allclose(ra["imu2_wz"], rb["imu1_wz"], **close)
    # positions relative to the holding gripper
    np.testing.assert_allclose(ra["ee_x"], rb["gripperA_x"] - rb["ee_x"], atol=1e-8)
    np.testing.assert_allclose(ra["ee_y"], rb["gripperA_y"] - rb["ee_y"], atol=1e-8)
    np.testing.assert_allclose(ra["elbow_x"], rb["elbow_x"] - rb["ee_x"], atol=1e-8)


@pytest.mark.parametrize("opened", ["gripperA_cmd", "gripper_cmd"])
def test_energy_is_continuous_across_the_hand_over_and_conserved_after(make_plant, opened):
    probe = make_plant()
    th1, th2 = pose_with_b_at(probe, -1.25, probe.parameters["line_y"])
    p = make_plant(parameters=dict(FRICTIONLESS, **FREE_SPACE, theta1_0=th1, theta2_0=th2),
                   inputs={"gripper_cmd": True})
    p.step(n=30)
    caught = p.get(OUT)
    assert caught["caught"] and caught["E_kin"] == 0.0
    p.set_inputs({opened: False})
    run = p.simulate(2.0, outputs=OUT)
    holder = "holding_b" if opened == "gripperA_cmd" else "holding_a"
    assert np.all(run[holder][2:]) and not np.any(run["caught"][2:])
    assert np.ptp(run["theta1"]) > 0.3  # it swings
    # the same physical points just before and just after the re-rooting
    for name in ("gripperA_x", "gripperA_y", "elbow_x", "elbow_y", "ee_x", "ee_y"):
        assert abs(run[name][2] - caught[name]) < 1e-4, name
    e = run["E_kin"] + run["E_pot"]
    scale = np.max(run["E_kin"])
    assert scale > 5.0
    assert np.max(np.abs(e - caught["E_pot"])) < 1e-6 * scale


def test_full_cycle_caught_then_hang_from_b_then_a_re_catches_then_hang_from_a(make_plant):
    """Rigid (elbow locked), frictionless: hanging from B the robot swings back to where A let
    go; A closes on the way back and catches; then B opens and the robot hangs from A."""
    probe = make_plant()
    ly = probe.parameters["line_y"]
    th1, th2 = pose_with_b_at(probe, -1.2, ly)
    p = make_plant(parameters=dict(FRICTIONLESS, **FREE_SPACE, theta1_0=th1, theta2_0=th2,
                                   elbow_locked=True), inputs={"gripper_cmd": True})
    p.step(n=20)
    assert p.get("caught")["caught"]
    pc = 1 - p.parameters["d_line"] / p.parameters["jaw_opening"]
    capture = 0.5 * (p.parameters["jaw_opening"] - p.parameters["d_line"])
    phase = {"went_away": False, "closing_at": None}

    def pilot(t, out):
        if out["gripperA_line_dist"] > 0.2:
            phase["went_away"] = True
        if phase["went_away"] and phase["closing_at"] is None and out["gripperA_line_dist"] < 0.03:
            phase["closing_at"] = t
        return {"gripperA_cmd": phase["closing_at"] is not None}

    names = ["gripperA_line_dist", "gripperA_pos", "gripperA_x", "gripperA_y", "holding_a",
             "holding_b", "caught", "collided", "detached", "theta1"]
    run = p.simulate(4.0, outputs=names, inputs=pilot)
    assert phase["went_away"] and phase["closing_at"] is not None
    hanging_b = (run["holding_b"] == 1) & (run["holding_a"] == 0)
    assert np.any(hanging_b)
    caught_again = np.flatnonzero((run["caught"] == 1) & (run["t"] > phase["closing_at"]))
    assert caught_again.size, "A did not re-catch"
    k = caught_again[0]
    assert abs(run["gripperA_line_dist"][k]) <= capture
    assert run["gripperA_pos"][k] == pytest.approx(pc, abs=1e-12)
    assert run["t"][k] - phase["closing_at"] == pytest.approx(pc * p.parameters["t_close"],
                                                              abs=2e-3)
    assert math.hypot(run["gripperA_x"][k], run["gripperA_y"][k]) < capture
    assert np.all(run["caught"][k:]) and not np.any(run["collided"]) and not np.any(run["detached"])
    # B lets go: hanging from A again, swinging
    p.set_inputs({"gripper_cmd": False})
    after = p.simulate(1.0, outputs=names)
    assert after["holding_a"][-1] and not after["holding_b"][-1] and not after["detached"][-1]
    assert np.ptp(after["theta1"]) > 0.05


def test_a_closing_away_from_the_line_misses(make_plant):
    """The same swing from B, but A closes at the bottom: no catch, the jaw closes fully."""
    probe = make_plant()
    th1, th2 = pose_with_b_at(probe, -1.2, probe.parameters["line_y"])
    p = make_plant(parameters=dict(FRICTIONLESS, **FREE_SPACE, theta1_0=th1, theta2_0=th2,
                                   elbow_locked=True), inputs={"gripper_cmd": True})
    p.step(n=20)
    p.set_inputs({"gripperA_cmd": False})
    run = p.simulate(0.6, outputs=["gripperA_line_dist"])
    assert run["gripperA_line_dist"][-1] > 0.2
    p.set_inputs({"gripperA_cmd": True})
    later = p.simulate(0.4, outputs=["gripperA_pos", "caught", "holding_a"])
    assert later["gripperA_pos"][-1] == 1.0 and not np.any(later["caught"])
    assert not np.any(later["holding_a"])
