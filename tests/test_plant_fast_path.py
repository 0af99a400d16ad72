"""The plant's fast path (the hanging robot's reduced solve, docs/plant_fmu.md) against the
reference solver (`reference_solver` = true: the general constrained solve at every evaluation):
the built-in scenarios closed-loop, and the phases they do not reach (stiction, hand-over, the
elbow's stop, sliding, free flight) open-loop. The contract is the same trajectory to 1e-9 rad
(the fast path's closed-form solve and angle addition round differently, so not the same bits),
the same events at the same steps, and every other output within RTOL of its range."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from bench.run import run_scenario
from bench.record.reader import load_run
from bench.scenario.builtin import builtin_scenarios, load_scenario

TOL = 1e-9  # rad
RTOL = 1e-7  # of 1 + the largest |value| of an output over the run
STEP = 0.01  # the loop's communication step: one doStep of 40 RK4 sub-steps
EVENTS = ["stuck1", "stuck2", "elbow_stop", "sliding", "holding_a", "holding_b", "caught",
          "detached", "collided"]
FLOATS = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "motor_current",
          "F_x", "F_y", "FB_x", "FB_y", "E_elec", "E_kin", "imu1_fx", "imu2_fy", "ee_x", "ee_y"]


def _scenario_run(name: str, reference: bool):
    folder = Path(tempfile.mkdtemp(prefix=f"fast-path-{name}-")) / "run"
    try:
        scn = load_scenario(name).with_overrides([f"plant.reference_solver={str(reference).lower()}"])
        verdict = run_scenario(scn, "sil", folder)        # recorded: the archive is the record
        rec = load_run(folder)
        chans = ("theta1", "theta2") + tuple(f"plant.{n}" for n in ("holding_a", "caught",
                                                                   "detached", "collided"))
        return verdict, {n: rec.channel(n if "." in n else f"plant.{n}")[1] for n in chans}
    finally:
        shutil.rmtree(folder.parent, ignore_errors=True)


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtin_scenario_follows_the_same_trajectory_with_either_solver(name):
    fast_v, fast = _scenario_run(name, reference=False)
    ref_v, ref = _scenario_run(name, reference=True)
    for n in ("theta1", "theta2"):
        assert fast[n].shape == ref[n].shape and fast[n].size > 100, name
        assert np.max(np.abs(fast[n] - ref[n])) <= TOL, (name, n)
    for n in fast:  # the same events at the same frames, and the same verdict
        if "." in n:
            assert np.array_equal(fast[n], ref[n]), (name, n)
    assert fast_v.passed == ref_v.passed, name


def _both(make_plant, duration, parameters, inputs, start_inputs=None):
    """The same open- or closed-loop run through the fast path and the reference solver."""
    runs = []
    for reference in (False, True):
        p = make_plant(step=STEP, parameters=dict(parameters, reference_solver=reference),
                       inputs=start_inputs or {})
        runs.append(p.simulate(duration, outputs=FLOATS + EVENTS, inputs=inputs))
    fast, ref = runs
    for n in ("theta1", "theta2"):
        assert np.max(np.abs(fast[n] - ref[n])) <= TOL, n
    for n in EVENTS:
        assert np.array_equal(fast[n], ref[n]), n
    for n in FLOATS:
        ref_n = np.asarray(ref[n], dtype=float)
        assert np.max(np.abs(fast[n] - ref_n)) <= RTOL * (1.0 + np.max(np.abs(ref_n))), n
    return fast


def _changes(x) -> int:
    return int(np.count_nonzero(np.diff(np.asarray(x)) != 0))


def test_position_step_swing_with_motor_and_friction(make_plant):
    def pd(t, o):  # a θ2 step held by a PD law: the motor, back-EMF and friction all act
        u = 2.0 * (0.35 - o["theta2"]) - 0.3 * o["omega2"]
        return {"motor_enable": True, "motor_duty": max(-0.6, min(0.6, u))}

    run = _both(make_plant, 3.0, {"theta1_0": 0.6, "theta2_0": -0.3}, pd)
    assert np.ptp(run["theta2"]) > 0.5 and np.ptp(run["motor_current"]) > 1.0


def test_chaotic_frictionless_swing(make_plant):
    free = {"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0, "obstacle_length": 0.0,
            "theta1_0": math.radians(60), "theta2_0": math.radians(30), "omega1_0": 0.5,
            "theta2_max": 10.0, "line_y": 5.0}
    run = _both(make_plant, 5.0, free, None)
    assert np.ptp(run["theta2"]) > 2.0


def test_stiction_of_both_joints_sticks_and_slips(make_plant):
    def drive(t, o):
        return {"motor_enable": True, "motor_duty": 0.05 * math.sin(2 * math.pi * 0.5 * t)}

    run = _both(make_plant, 6.0, {"Fs1": 3.0, "Fs2": 0.4, "theta1_0": 0.3}, drive)
    assert _changes(run["stuck1"]) >= 2 and _changes(run["stuck2"]) >= 2


def test_hand_over_to_b_and_the_catch_back_by_a(make_plant):
    """Caught with B on the line, A opens (the chain re-roots at B, elbow free), swings, A closes
    again: hanging from B and caught phases, with the motor driving."""
    probe = make_plant()
    l1, l2, ly = (probe.parameters[k] for k in ("l1", "l2", "line_y"))
    x, y = -1.2, ly  # B's jaw on the line behind A
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    th2 = -math.acos(c2)
    th1 = math.atan2(x, -y) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))

    def pilot(t, o):
        return {"gripperA_cmd": t < 0.2 or t > 1.2, "motor_enable": True,
                "motor_duty": 0.15 * math.sin(2 * math.pi * 1.3 * t)}

    run = _both(make_plant, 3.0, {"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0,
                                  "F_hold_max": 1e6}, pilot, start_inputs={"gripper_cmd": True})
    assert run["caught"][0] and np.any((run["holding_b"] == 1) & (run["holding_a"] == 0))


def test_elbow_stop_then_free_flight(make_plant):
    def pilot(t, o):
        return {"motor_enable": True, "motor_duty": 0.5, "gripperA_cmd": t < 1.5}

    run = _both(make_plant, 2.5, {"theta2_max": 1.0, "elbow_locked": False}, pilot)
    assert np.any(run["elbow_stop"]) and run["detached"][-1]


def test_sliding_gripper_on_a_sloped_line(make_plant):
    def drive(t, o):
        return {"motor_enable": True, "motor_duty": 0.2 * math.sin(2 * math.pi * t)}

    run = _both(make_plant, 3.0, {"mu_line": 0.15, "line_slope": 0.25, "theta1_0": 0.5}, drive)
    assert _changes(run["sliding"]) >= 1


def test_locked_elbow_swings_as_one_body(make_plant):
    run = _both(make_plant, 3.0, {"elbow_locked": True, "theta1_0": 1.0, "theta2_0": 0.4}, None)
    assert np.ptp(run["theta1"]) > 1.0


def test_caught_robot_stalls_the_motor_through_the_current_limit(make_plant):
    """The caught robot does not move, so the fast path keeps its last evaluation while q, v, the
    locks and the current limit stay: the I2t budget running out inside a doStep must change it
    (15 A of I_peak to 3.7 A of I_cont at 0.75 s of stall)."""
    caught = {"start_held": True, "theta1_0": -1.0457502206550155,  # the damper's start pose
              "theta2_0": -0.9918112379244101, "F_hold_max": 1e6}
    run = _both(make_plant, 1.5, caught, lambda t, o: {"motor_enable": True, "motor_duty": 1.0},
                start_inputs={"gripper_cmd": True})
    assert np.all(run["caught"])
    assert run["motor_current"][10] == pytest.approx(15.0) and run["motor_current"][-1] == pytest.approx(3.7)


# Collisions the robot meets while it moves: the obstacle in the free gripper's path, and link 2
# driven up into the line by the motor (no elbow stop), either way.
COLLISIONS = {
    "obstacle": ({"Fc1": 0.0, "fv1": 0.0, "Fc2": 0.0, "fv2": 0.0, "theta1_0": -1.55,
                  "elbow_locked": True, "obstacle_x": 1.8, "obstacle_length": 0.673,
                  "F_hold_max": 1e6}, 0.0),
    "link 2 up, duty +1": ({"theta2_max": 10.0, "obstacle_length": 0.0, "F_hold_max": 1e6}, 1.0),
    "link 2 up, duty -1": ({"theta2_max": 10.0, "F_hold_max": 1e6}, -1.0),
}


@pytest.mark.parametrize("case", sorted(COLLISIONS))
def test_each_collision_is_found_at_the_same_sub_step_as_by_the_reference(make_plant, case):
    """The fast path skips the collision tests while no point of the robot can have moved out of
    the room the last clear test left; the reference tests after every sub-step. The same
    collision must be logged at the same sub-step (its time to 1 µs), inside 10 ms doSteps."""
    params, duty = COLLISIONS[case]
    logged = []
    for reference in (False, True):
        p = make_plant(step=STEP, parameters=dict(params, reference_solver=reference))
        run = p.simulate(3.0, outputs=["collided"],
                         inputs=lambda t, o: {"motor_enable": duty != 0.0, "motor_duty": duty})
        logged.append(([line for line in p.log if "collision" in line], run["collided"]))
    (fast_log, fast), (ref_log, ref) = logged
    assert len(ref_log) == 1 and fast_log == ref_log, (fast_log, ref_log)
    assert np.array_equal(fast, ref) and fast[-1]
