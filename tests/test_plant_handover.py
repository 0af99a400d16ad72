"""Hand-over of the pivot: the robot hanging from gripper B is the same double pendulum as hanging
from gripper A with the links swapped (ROBOT.md §2 applied to the mirrored chain)."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import fsolve

from tests.reference_model import Model

FRICTIONLESS = {"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0, "Fs1": 0.0, "Fs2": 0.0}
NAMES = ["theta1", "theta2", "omega1", "omega2", "E_kin", "E_pot", "holding_a", "holding_b",
         "caught", "detached"]


def _pose_for_b_at(model: Model, x: float, y: float) -> tuple[float, float]:
    def err(q):
        ex, ey = model.end_effector(np.array([q[0], q[1], 0.0, 0.0]))
        return [ex - x, ey - y]

    q = fsolve(err, [math.copysign(1.2, x), math.copysign(1.7, x)], xtol=1e-13)
    assert np.allclose(err(q), 0.0, atol=1e-10)
    return float(q[0]), float(q[1])


def test_start_caught_then_hand_over_to_b_is_the_mirrored_pendulum(make_plant):
    probe = make_plant()
    base = Model(dict(probe.parameters))
    th1, th2 = _pose_for_b_at(base, -1.2, base.line_y)
    params = dict(FRICTIONLESS, theta1_0=th1, theta2_0=th2, obstacle_length=0.0,
                  F_hold_max=1e6)
    p = make_plant(parameters=params, inputs={"gripper_cmd": True})  # closed at t = 0
    p.step(n=100)
    held = p.get(NAMES)
    assert held["caught"] and held["holding_a"] and held["holding_b"]
    assert held["theta1"] == th1 and held["theta2"] == th2  # closed chain: nothing moves
    p.set_inputs({"gripperA_cmd": False})
    p.step()
    after = p.get(NAMES)
    assert not after["holding_a"] and after["holding_b"] and not after["detached"]
    # angles continuous across the hand-over (it starts from rest)
    assert abs(after["theta1"] - th1) < 1e-4 and abs(after["theta2"] - th2) < 1e-4

    # the same robot hanging from A, links swapped, from the mapped state
    m = dict(p.parameters)
    mirrored = dict(FRICTIONLESS, m1=m["m2"], m2=m["m1"], l1=m["l2"], l2=m["l1"],
                    lc1=m["l2"] - m["lc2"], lc2=m["l1"] - m["lc1"], I1=m["I2"], I2=m["I1"],
                    theta1_0=after["theta1"] + after["theta2"] + math.pi,
                    theta2_0=-after["theta2"], omega1_0=after["omega1"] + after["omega2"],
                    omega2_0=-after["omega2"], obstacle_length=0.0, F_hold_max=1e6)
    q = make_plant(parameters=mirrored)
    run_b = p.simulate(2.0, outputs=NAMES)
    run_a = q.simulate(2.0, outputs=NAMES)
    assert np.all(run_b["holding_b"]) and not np.any(run_b["holding_a"])
    assert np.ptp(run_b["theta2"]) > 0.3  # it swings
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
    np.testing.assert_allclose(wrap(run_a["theta1"] - (run_b["theta1"] + run_b["theta2"] + math.pi)),
                               0.0, atol=1e-9)
    np.testing.assert_allclose(run_a["theta2"], -run_b["theta2"], atol=1e-9)
    np.testing.assert_allclose(run_a["omega1"], run_b["omega1"] + run_b["omega2"], atol=1e-8)
    np.testing.assert_allclose(run_a["E_kin"], run_b["E_kin"], rtol=1e-8, atol=1e-9)
    # frictionless, hanging from B: energy conserved
    e = run_b["E_kin"] + run_b["E_pot"]
    assert np.max(np.abs(e - e[0])) < 1e-6 * (1 + np.max(run_b["E_kin"]))


def test_caught_robot_opening_b_hangs_from_a_again(make_plant):
    probe = make_plant()
    base = Model(dict(probe.parameters))
    th1, th2 = _pose_for_b_at(base, -1.2, base.line_y)
    p = make_plant(parameters={"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0},
                   inputs={"gripper_cmd": True})
    p.step(n=50)
    assert p.get("caught")["caught"]
    p.set_inputs({"gripper_cmd": False})
    run = p.simulate(0.5, outputs=NAMES)
    assert not run["caught"][-1] and run["holding_a"][-1] and not run["holding_b"][-1]
    assert np.ptp(run["theta1"]) > 0.01  # swinging from A again
