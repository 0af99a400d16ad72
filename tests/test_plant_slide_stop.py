"""A holding gripper sliding along the line (mu_line) and the elbow's mechanical stop
(theta2_max): docs/plant_fmu.md, "Sliding on the line" and "The elbow's stop"."""

from __future__ import annotations

import math

import numpy as np
import pytest

FRICTIONLESS = {"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0}
# the damper's start pose, released from rest without its second gripper: a big swing whose
# line force leans up to 0.97 of the way along the line (the pivot's reaction, §8.1.1)
SWING = {"theta1_0": -1.0457502206550155, "theta2_0": -0.9918112379244101,
         "obstacle_length": 0.0}
SLIDE_OUT = ["gripperA_x", "gripperA_y", "F_parallel", "F_orthogonal", "sliding", "E_kin",
             "E_pot", "theta1", "theta2"]


def _swing(make_plant, mu, seconds=2.0, **extra):
    p = make_plant(parameters={**SWING, "mu_line": mu, **extra})
    return p, p.simulate(seconds, outputs=SLIDE_OUT)


# --- sliding ---------------------------------------------------------------------------------

def test_a_clamped_or_grippy_pivot_never_slides_and_changes_nothing(make_plant):
    """mu_line = 0 is the clamp (the default); friction above the largest ratio holds it too,
    and then the run is the clamp's, bit for bit."""
    _, clamp = _swing(make_plant, 0.0)
    ratio = np.abs(clamp["F_parallel"]) / np.abs(clamp["F_orthogonal"])
    assert 0.3 < np.max(ratio) < 2.0
    _, grippy = _swing(make_plant, 1.1 * np.max(ratio))
    assert not np.any(grippy["sliding"]) and not np.any(clamp["sliding"])
    for name in SLIDE_OUT:
        np.testing.assert_array_equal(grippy[name], clamp[name], err_msg=name)
    assert np.all(clamp["gripperA_x"] == 0.0)


def test_the_pivot_slides_where_the_line_force_leans_past_friction(make_plant):
    """mu_line = 0.3 (§8.1.1's estimate): while it slides the line's force lies on the friction
    cone's edge, |F_par| = mu |F_orth|, opposing the slide; held, it stays inside it."""
    mu = 0.3
    p, run = _swing(make_plant, mu)
    sliding = run["sliding"] > 0.5
    assert np.any(sliding) and not np.all(sliding)
    assert np.ptp(run["gripperA_x"]) > 0.05                # it moves along the line ...
    np.testing.assert_allclose(run["gripperA_y"], 0.0, atol=1e-12)  # ... and stays on it
    fp, fo = run["F_parallel"], run["F_orthogonal"]
    np.testing.assert_allclose(np.abs(fp[sliding]), mu * np.abs(fo[sliding]), rtol=1e-9)
    assert np.all(np.abs(fp[~sliding]) <= mu * np.abs(fo[~sliding]) * (1 + 1e-9))
    v = np.gradient(run["gripperA_x"], run["t"])
    moving = sliding & (np.abs(v) > 1e-3)
    assert np.all(np.sign(fp[moving]) == -np.sign(v[moving]))  # friction opposes the slide
    assert any("slides along the line" in line for line in p.log)
    assert any("stops on the line" in line for line in p.log)


def test_sliding_friction_takes_exactly_the_energy_it_dissipates(make_plant):
    """Frictionless joints, no motor: the mechanical energy falls only through the slide, by the
    friction's work -integral F_par v_A dt (never rises)."""
    p = make_plant(parameters={**SWING, **FRICTIONLESS, "mu_line": 0.3})
    run = p.simulate(1.5, outputs=SLIDE_OUT)
    e = run["E_kin"] + run["E_pot"]
    t, x, fp = run["t"], run["gripperA_x"], run["F_parallel"]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (fp[1:] + fp[:-1]) * np.diff(x))])
    assert work[-1] < -0.5                                  # joules taken by the slide
    np.testing.assert_allclose(e - e[0], work, atol=2e-3 * abs(work[-1]))
    assert np.all(np.diff(e) < 1e-9)
    held = make_plant(parameters={**SWING, **FRICTIONLESS})
    e_held = held.simulate(1.5, outputs=["E_kin", "E_pot"])
    assert np.ptp(e_held["E_kin"] + e_held["E_pot"]) < 1e-8  # the clamp: conserved


def test_a_sloped_line_slides_the_pivot_down_it_at_rest(make_plant):
    """At rest on a 30 degree line, gravity leans the line force tan 30 = 0.58 along it: more
    than mu 0.3 slides the robot downhill along the line, 0.7 holds it."""
    phi = math.radians(30.0)
    down = make_plant(parameters={"line_slope": phi, "mu_line": 0.3, "obstacle_length": 0.0})
    run = down.simulate(0.3, outputs=["gripperA_x", "gripperA_y", "sliding"])
    along = run["gripperA_x"] * math.cos(phi) + run["gripperA_y"] * math.sin(phi)
    across = -run["gripperA_x"] * math.sin(phi) + run["gripperA_y"] * math.cos(phi)
    assert run["sliding"][-1] and along[-1] < -0.05 and np.all(np.diff(along) <= 1e-12)
    np.testing.assert_allclose(across, 0.0, atol=1e-12)
    held = make_plant(parameters={"line_slope": phi, "mu_line": 0.7, "obstacle_length": 0.0})
    run = held.simulate(0.3, outputs=["gripperA_x", "sliding"])
    assert not np.any(run["sliding"]) and np.all(run["gripperA_x"] == 0.0)


# --- the elbow's stop ----------------------------------------------------------------------------

def test_the_elbow_stops_at_its_mechanical_stop_and_it_is_a_collision(make_plant):
    """A motor driving the elbow round (a negated gain): theta2 ends at the stop, not past it;
    the link stops there (omega2 = 0), collided latches, and the elbow leaves the stop when the
    torque pulls it back."""
    p = make_plant(parameters={"obstacle_length": 0.0, "line_y": 5.0})  # the line out of reach
    stop = p.parameters["theta2_max"]
    assert stop == pytest.approx(math.pi - math.asin(0.054 / 0.798), rel=1e-12)
    p.set_inputs({"motor_enable": True, "motor_duty": 0.3})
    names = ["theta2", "omega2", "elbow_stop", "collided", "stuck2"]
    run = p.simulate(2.0, outputs=names)
    assert np.max(run["theta2"]) <= stop + 1e-12
    at = run["elbow_stop"] > 0.5
    assert np.any(at) and np.all(run["theta2"][at] == stop) and np.all(run["omega2"][at] == 0.0)
    first = np.argmax(at)
    assert np.all(run["collided"][first:]) and not np.any(run["collided"][:first])
    assert not np.any(run["stuck2"])      # not stiction: the stop
    assert any("elbow hits its stop" in line for line in p.log)
    p.set_inputs({"motor_duty": -0.3})
    back = p.simulate(0.5, outputs=names)
    assert not back["elbow_stop"][-1] and back["theta2"][-1] < stop - 0.1
    assert any("leaves its stop" in line for line in p.log)


def test_the_stop_takes_only_the_elbow_s_momentum(make_plant):
    """Free flight, no gravity, frictionless: hitting the stop is an impulse on theta2 alone, so
    the robot's linear and angular momentum are unchanged (the COM's velocity and the total
    angular momentum about it are invariants of the free body, with or without the stop)."""
    p = make_plant(parameters={**FRICTIONLESS, "g": 0.0, "F_hold_max": 1e-6, "theta2_0": 2.9,
                               "omega2_0": 3.0, "omega1_0": 0.5, "obstacle_length": 0.0,
                               "line_y": 5.0})
    run = p.simulate(0.5, outputs=["theta2", "collided", "detached", "E_kin", "gripperA_x",
                                   "elbow_x", "ee_x"])
    assert run["detached"][-1] and any("elbow hits its stop" in line for line in p.log)
    assert np.max(run["theta2"]) <= p.parameters["theta2_max"] + 1e-12
    k = np.argmax(run["collided"] > 0.5)                      # the step of the impact
    assert k > 10 and run["E_kin"][k] < run["E_kin"][k - 1] - 1e-3  # inelastic: energy lost ...
    m1, m2 = p.parameters["m1"], p.parameters["m2"]
    lc1, l1, lc2 = p.parameters["lc1"], p.parameters["l1"], p.parameters["lc2"]
    # ... but not momentum: the COM's x moves at one speed before and after
    com = (m1 * (run["gripperA_x"] + lc1 / l1 * (run["elbow_x"] - run["gripperA_x"]))
           + m2 * (run["elbow_x"] + lc2 * (run["ee_x"] - run["elbow_x"])
                   / p.parameters["l2"])) / (m1 + m2)
    vcom = np.diff(com) / np.diff(run["t"])   # vcom[k - 1] straddles the impact
    np.testing.assert_allclose(vcom[:k - 1], vcom[0], rtol=1e-9)
    np.testing.assert_allclose(vcom[k:], vcom[k], rtol=1e-9)
    # the only change: the elbow put back exactly at its stop (the step's overshoot)
    assert vcom[k] == pytest.approx(vcom[0], rel=1e-4)


def test_a_start_beyond_the_stop_is_refused_naming_both(make_plant):
    with pytest.raises(Exception) as info:
        make_plant(parameters={"theta2_0": 3.1})
    text = str(info.value)
    assert "theta2_0 = 3.1 is beyond the elbow's stop theta2_max" in text
