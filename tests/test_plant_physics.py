"""The plant FMU's physics against ROBOT.md's formulas (each test can fail)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.reference_model import ROBOT_DEFAULTS, Model

FRICTIONLESS = {"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0, "Fs1": 0.0, "Fs2": 0.0}


def model_of(plant) -> Model:
    """The reference model with exactly the FMU's parameter values."""
    return Model({k: v for k, v in plant.parameters.items()})


def peaks(t, x):
    """Times and values of the local extrema of x, refined by a parabola through 3 samples."""
    d = np.diff(x)
    idx = np.where(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0] + 1
    out_t, out_x = [], []
    for i in idx:
        y0, y1, y2 = x[i - 1], x[i], x[i + 1]
        denom = y0 - 2 * y1 + y2
        off = 0.5 * (y0 - y2) / denom if denom != 0 else 0.0
        h = t[i + 1] - t[i]
        out_t.append(t[i] + off * h)
        out_x.append(y1 - 0.25 * (y0 - y2) * off)
    return np.array(out_t), np.array(out_x)


def upward_zero_crossings(t, x):
    i = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


# --- defaults --------------------------------------------------------------------------------

def test_defaults_are_robot_md(make_plant):
    p = make_plant()
    params = p.parameters
    for name, value in ROBOT_DEFAULTS.items():
        assert params[name] == pytest.approx(value, rel=1e-12), name


# --- energy ----------------------------------------------------------------------------------

# docs/plant_fmu.md ("Integrator"): the drift each of these swings shows, 10 s at 1 ms
DRIFT_CLAIMED = {(30.0, 0.0): 1e-13, (60.0, 30.0): 2e-10, (-120.0, 90.0): 2e-10}


@pytest.mark.parametrize("pose", list(DRIFT_CLAIMED))
def test_frictionless_free_swing_conserves_energy(make_plant, pose):
    th1, th2 = map(math.radians, pose)
    omega = 0.0 if pose == (30.0, 0.0) else 0.5
    # the ideal double pendulum: no elbow stop either (the chaotic swings wind theta2 past it)
    p = make_plant(parameters=dict(FRICTIONLESS, theta1_0=th1, theta2_0=th2, omega1_0=omega,
                                   theta2_max=1e3))
    run = p.simulate(10.0, outputs=["E_kin", "E_pot", "theta1", "theta2", "omega2"])
    e = run["E_kin"] + run["E_pot"]
    m = model_of(p)
    e_rest = m.energies(np.zeros(4))[1]  # the lowest energy: hanging at rest
    drift = np.max(np.abs(e - e[0])) / (e[0] - e_rest)
    assert drift < DRIFT_CLAIMED[pose]
    # and the FMU's energy outputs are the textbook expressions of its own state
    k, pot = m.energies(np.array([th1, th2, omega, 0.0]))
    assert run["E_kin"][0] == pytest.approx(k, rel=1e-12)
    assert run["E_pot"][0] == pytest.approx(pot, rel=1e-12)
    assert np.ptp(run["theta1"]) > 0.5  # it really swung, not stood still
    if pose == (30.0, 0.0):
        return
    assert np.ptp(run["theta2"]) > 0.5  # it really swung (chaotically)


# --- linearised periods ------------------------------------------------------------------------

@pytest.mark.parametrize("mode", [0, 1])
def test_small_oscillation_periods_match_the_linearised_model(make_plant, mode):
    p = make_plant(parameters=FRICTIONLESS)
    m = model_of(p)
    omegas, shapes = m.linear_modes()
    shape = shapes[:, mode] / np.max(np.abs(shapes[:, mode]))
    amp = math.radians(0.5)
    p.set_parameters({"theta1_0": amp * shape[0], "theta2_0": amp * shape[1]})
    p.reset()
    period = 2 * math.pi / omegas[mode]
    run = p.simulate(4.2 * period, outputs=["theta1", "theta2"])
    for name in ("theta1", "theta2"):
        crossings = upward_zero_crossings(run["t"], run[name])
        assert len(crossings) >= 3
        measured = np.mean(np.diff(crossings))
        assert measured == pytest.approx(period, rel=2e-4), name
    other = 1 - mode  # the other mode stays unexcited: a pure mode keeps its shape
    ratio = run["theta2"] / np.where(np.abs(run["theta1"]) > 1e-4, run["theta1"], np.nan)
    assert np.nanmax(np.abs(ratio - shape[1] / shape[0])) < 0.02 * abs(shape[1] / shape[0]) + 1e-3
    assert omegas[other] != pytest.approx(omegas[mode], rel=0.1)


# --- friction ----------------------------------------------------------------------------------

def _pendulum_decay(make_plant, **friction):
    params = dict(FRICTIONLESS, elbow_locked=True, theta1_0=math.radians(10.0))
    params.update(friction)
    p = make_plant(parameters=params)
    run = p.simulate(15.0, outputs=["theta1", "theta2"], every=1)
    assert np.ptp(run["theta2"]) == 0.0  # elbow_locked holds theta2
    t_pk, x_pk = peaks(run["t"], run["theta1"])
    m = model_of(p)
    inertia = m.mass_matrix(m.theta2_0)[0, 0]
    k = m.g * (m.m1 * m.lc1 + m.m2 * (m.l1 + m.lc2))
    return t_pk, np.abs(x_pk), inertia, k


def _fit_rms(t, y):
    coef = np.polyfit(t, y, 1)
    return coef, math.sqrt(np.mean((np.polyval(coef, t) - y) ** 2))


def test_coulomb_friction_gives_linear_decay(make_plant):
    fc = 0.255
    t_pk, a_pk, inertia, k = _pendulum_decay(make_plant, Fc1=fc)
    a_pk, t_pk = a_pk[a_pk > math.radians(0.5)], t_pk[a_pk > math.radians(0.5)]
    assert len(a_pk) >= 8
    (slope, _), lin_rms = _fit_rms(t_pk, a_pk)
    _, log_rms = _fit_rms(t_pk, np.log(a_pk))
    # linear in time: tiny residual; the exponential fit is visibly worse
    assert lin_rms < 0.005 * a_pk[0]
    assert log_rms > 5 * lin_rms / np.mean(a_pk)
    # loss per half cycle 2 Fc / k, so per full cycle 4 Fc / k
    loss_half = -np.mean(np.diff(a_pk))
    assert loss_half == pytest.approx(2 * fc / k, rel=0.03)
    half_period = math.pi * math.sqrt(inertia / k)
    assert -slope * half_period == pytest.approx(2 * fc / k, rel=0.03)


def test_viscous_friction_gives_exponential_decay(make_plant):
    fv = 0.5
    t_pk, a_pk, inertia, _ = _pendulum_decay(make_plant, fv1=fv)
    assert len(a_pk) >= 10
    (log_slope, _), log_rms = _fit_rms(t_pk, np.log(a_pk))
    _, lin_rms = _fit_rms(t_pk, a_pk)
    assert log_rms < 2e-3
    assert lin_rms / np.mean(a_pk) > 5 * log_rms
    assert -log_slope == pytest.approx(fv / (2 * inertia), rel=0.02)


def test_viscous_only_keeps_oscillating_where_coulomb_stops(make_plant):
    # ROBOT.md §6.1: the viscous-only model keeps swinging after the Coulomb one has stopped
    last = {}
    for name, friction in (("coulomb", {"Fc1": 0.255, "fv1": 0.05}), ("viscous", {"fv1": 0.1})):
        p = make_plant(parameters=dict(FRICTIONLESS, elbow_locked=True,
                                       theta1_0=math.radians(10.0), **friction))
        run = p.simulate(25.0, outputs=["theta1"], every=10)
        last[name] = np.ptp(run["theta1"][run["t"] > 22.0])
    assert last["coulomb"] < math.radians(0.1)
    assert last["viscous"] > math.radians(10.0)


def test_stiction_locks_the_elbow_only_below_its_breakaway_torque(make_plant):
    base = {"theta1_0": 0.0, "theta2_0": math.radians(30.0)}
    # gravity alone needs about m2 lc2 g sin 30 deg = 6.8 N m to hold the elbow
    held = make_plant(parameters=dict(base, Fs2=20.0, Fc2=0.3))
    run = held.simulate(1.0, outputs=["theta1", "theta2", "stuck2"])
    assert np.ptp(run["theta2"]) < 1e-9 and np.ptp(run["theta1"]) > 0.01
    assert np.all(run["stuck2"] == 1.0)  # stuck from t = 0: it starts at rest below Fs2
    slips = make_plant(parameters=dict(base, Fs2=2.0, Fc2=0.3))
    run = slips.simulate(1.0, outputs=["theta2"])
    assert np.ptp(run["theta2"]) > 0.05


# --- reaction force ----------------------------------------------------------------------------

@pytest.mark.parametrize("slope_deg", [0.0, 30.0, -45.0])
def test_reaction_at_rest_is_the_weight(make_plant, slope_deg):
    phi = math.radians(slope_deg)
    p = make_plant(parameters={"line_slope": phi})
    weight = (p.parameters["m1"] + p.parameters["m2"]) * p.parameters["g"]
    for _ in range(2):
        out = p.get(["F_parallel", "F_orthogonal", "theta1", "theta2"])
        assert out["F_orthogonal"] == pytest.approx(weight * math.cos(phi), rel=1e-9)
        assert out["F_parallel"] == pytest.approx(weight * math.sin(phi), rel=1e-9, abs=1e-9)
        assert out["theta1"] == 0.0 and out["theta2"] == 0.0
        p.step(n=500)


def test_reaction_while_swinging_is_mass_times_com_acceleration(make_plant):
    p = make_plant(parameters={"theta1_0": 0.8, "theta2_0": -0.5, "line_slope": 0.2})
    names = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "F_parallel",
             "F_orthogonal"]
    m = model_of(p)
    for _ in range(5):
        p.step(n=97)
        o = p.get(names)
        x = np.array([o["theta1"], o["theta2"], o["omega1"], o["omega2"]])
        _, _, par, orth = m.reaction(x, (o["alpha1"], o["alpha2"]))
        assert o["F_parallel"] == pytest.approx(par, rel=1e-9, abs=1e-9)
        assert o["F_orthogonal"] == pytest.approx(orth, rel=1e-9)


def test_pivot_detaches_beyond_its_hold_capacity(make_plant):
    weak = make_plant(parameters={"F_hold_max": 50.0})  # less than the weight (61 N)
    weak.step(n=5)
    assert weak.get("detached")["detached"] is True
    strong = make_plant(parameters={"theta1_0": 0.5})
    run = strong.simulate(2.0, outputs=["detached", "F_orthogonal"])
    assert np.max(run["F_orthogonal"]) < 180.0 and not np.any(run["detached"])


# --- actuator -----------------------------------------------------------------------------------

def test_stall_torque_and_current(make_plant):
    u = 0.02  # small enough to stay below the continuous current limit
    p = make_plant(parameters={"elbow_locked": True})
    p.set_inputs({"motor_enable": True, "motor_duty": u})
    m = model_of(p)
    now = p.get(["motor_current", "motor_torque"])  # direct feedthrough, before any step
    assert now["motor_torque"] == pytest.approx(m.eta_gear * m.sigma() * u, rel=1e-12)
    p.step(n=20)
    out = p.get(["motor_current", "motor_torque", "omega2"])
    assert out["omega2"] == 0.0
    assert out["motor_current"] == pytest.approx(m.V_supply * u / m.R_m, rel=1e-12)
    assert out["motor_torque"] == pytest.approx(m.eta_gear * m.sigma() * u, rel=1e-12)
    p.set_inputs({"motor_duty": -u})
    p.step()
    assert p.get("motor_torque")["motor_torque"] == pytest.approx(-m.eta_gear * m.sigma() * u,
                                                                  rel=1e-12)


def test_disabled_motor_freewheels(make_plant):
    p = make_plant(parameters={"theta2_0": 0.5})
    p.set_inputs({"motor_enable": False, "motor_duty": 1.0})
    run = p.simulate(0.5, outputs=["motor_current", "motor_torque", "omega2", "E_elec"])
    assert np.max(np.abs(run["omega2"])) > 0.1  # the elbow moves, yet ...
    assert not np.any(run["motor_current"]) and not np.any(run["motor_torque"])
    assert run["E_elec"][-1] == 0.0


def test_torque_speed_line_and_no_load_speed(make_plant):
    u = 0.02
    p = make_plant(parameters=dict(FRICTIONLESS, g=0.0))
    p.set_inputs({"motor_enable": True, "motor_duty": u})
    run = p.simulate(3.0, outputs=["omega2", "motor_torque", "motor_current"])
    m = model_of(p)
    # tau = eta (sigma u - psi omega) at every sample, current within the limits here
    # (including t = 0: outputs follow inputs set at a communication point, direct feedthrough)
    np.testing.assert_allclose(run["motor_torque"],
                               m.eta_gear * (m.sigma() * u - m.psi() * run["omega2"]),
                               rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(run["motor_current"])) < m.I_cont
    no_load = m.sigma() * u / m.psi()
    assert no_load == pytest.approx(u * m.V_supply / (m.k_m * m.N_gear), rel=1e-12)
    assert run["omega2"][-1] == pytest.approx(no_load, rel=0.02)


def test_current_limit_peak_for_a_limited_time_then_continuous(make_plant):
    p = make_plant(parameters={"elbow_locked": True})
    m = model_of(p)
    p.set_inputs({"motor_enable": True, "motor_duty": 1.0})  # asks for V/R = 123 A
    run = p.simulate(3.0, outputs=["motor_current", "motor_torque"])
    t, i = run["t"], run["motor_current"]
    assert m.V_supply / m.R_m > 5 * m.I_peak
    early, late = (t > 0.01) & (t < m.t_peak - 0.01), t > m.t_peak + 0.01
    np.testing.assert_allclose(i[early], m.I_peak, rtol=1e-12)
    np.testing.assert_allclose(i[late], m.I_cont, rtol=1e-12)
    # the peak lasts t_peak from cold: the I2t budget (I_peak^2 - I_cont^2) t_peak
    t_drop = t[np.argmax((t > 0.001) & (i < m.I_peak - 1e-9))]
    assert t_drop == pytest.approx(m.t_peak, abs=2e-3)
    np.testing.assert_allclose(run["motor_torque"][late],
                               m.eta_gear * m.N_gear * m.k_m * m.I_cont, rtol=1e-12)


# --- gripper ------------------------------------------------------------------------------------

def _pose_for_jaw_at(m: Model, x: float, y: float) -> tuple[float, float]:
    """(theta1, theta2) placing the free gripper at (x, y), the elbow the lower of the two."""
    c2 = (x * x + y * y - m.l1**2 - m.l2**2) / (2 * m.l1 * m.l2)
    assert abs(c2) <= 1, "out of reach"
    poses = []
    for th2 in (math.acos(c2), -math.acos(c2)):
        th1 = math.atan2(x, -y) - math.atan2(m.l2 * math.sin(th2), m.l1 + m.l2 * math.cos(th2))
        poses.append((-m.l1 * math.cos(th1), th1, th2))  # (elbow height, pose)
    _, th1, th2 = min(poses)
    assert np.allclose(m.end_effector(np.array([th1, th2, 0, 0])), (x, y), atol=1e-12)
    return th1, th2


# the line is "in the jaw" when |line_dist| <= (jaw_opening - d_line) / 2 = 34.7 mm
@pytest.mark.parametrize("below_line, should_catch", [
    (0.0, True), (0.03, True), (0.04, False), (0.2, False)])
def test_gripper_closes_in_its_closing_time_and_catches_only_the_line_in_the_jaw(
        make_plant, below_line, should_catch):
    probe = make_plant()
    m = model_of(probe)
    th1, th2 = _pose_for_jaw_at(m, -1.2, m.line_y - below_line)
    # no gravity: the robot stays where it is put while the gripper closes
    p = make_plant(parameters={"g": 0.0, "theta1_0": th1, "theta2_0": th2,
                               "obstacle_length": 0.0})
    start = p.get(["line_dist", "gripper_pos", "caught", "collided", "catch_room"])
    assert start["line_dist"] == pytest.approx(below_line, abs=1e-9)
    assert start["gripper_pos"] == 0.0 and not start["caught"] and not start["collided"]
    p.step(n=10)
    t0 = p.time
    p.set_inputs({"gripper_cmd": True})
    run = p.simulate(0.3, outputs=["gripper_pos", "caught", "catch_room"])
    t, pos = run["t"] - t0, run["gripper_pos"]
    assert np.all(np.diff(pos) >= 0)
    # the line's room in the jaw at the close: catch radius - distance, a miss negative
    radius = 0.5 * (m.jaw_opening - p.parameters["d_line"])
    np.testing.assert_allclose(run["catch_room"], radius - below_line, atol=1e-9)
    assert (run["catch_room"][-1] >= 0) == should_catch
    # a steady stroke of 1 / t_close per second while it moves
    moving = np.diff(pos) > 0
    np.testing.assert_allclose(np.diff(pos)[moving][1:-1], 1e-3 / m.t_close, rtol=1e-9)
    if should_catch:
        # the jaw closes onto the conductor and holds it there
        on_conductor = 1.0 - p.parameters["d_line"] / m.jaw_opening
        assert pos[-1] == pytest.approx(on_conductor, abs=1e-12)
        t_caught = t[np.argmax(run["caught"] > 0.5)]
        assert np.any(run["caught"])
        assert t_caught == pytest.approx(on_conductor * m.t_close, abs=1.5e-3)
        assert not np.any(run["caught"][t < t_caught - 1e-9])
    else:
        assert pos[-1] == 1.0 and not np.any(run["caught"])
        t_closed = t[np.argmax(pos >= 1.0)]
        assert t_closed == pytest.approx(m.t_close, abs=1.5e-3)


def test_catch_room_is_held_from_the_close_while_the_robot_swings_on(make_plant):
    """A miss while swinging: from the step the jaw reaches the conductor's width, catch_room
    keeps the room it had then (negative: the miss distance), though line_dist moves on."""
    probe = make_plant()
    m = model_of(probe)
    th1, th2 = _pose_for_jaw_at(m, -1.2, m.line_y - 0.1)
    p = make_plant(parameters={"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0})
    p.set_inputs({"gripper_cmd": True})
    run = p.simulate(0.4, outputs=["gripper_pos", "line_dist", "catch_room", "caught"])
    radius = 0.5 * (m.jaw_opening - p.parameters["d_line"])
    on_conductor = 1.0 - p.parameters["d_line"] / m.jaw_opening
    k = int(np.argmax(run["gripper_pos"] >= on_conductor))      # the close
    assert 0 < k < len(run["t"]) - 50 and not np.any(run["caught"])
    np.testing.assert_allclose(run["catch_room"][:k], radius - np.abs(run["line_dist"][:k]),
                               atol=1e-12)
    live = radius - np.abs(run["line_dist"][k - 1:k + 1])          # the close is inside step k
    assert min(live) <= run["catch_room"][k] <= max(live)
    assert np.all(run["catch_room"][k:] == run["catch_room"][k]) and run["catch_room"][k] < 0
    assert np.ptp(run["line_dist"][k:]) > 0.01                   # the jaw moved on


def test_default_gripper_reaches_the_conductor_in_the_thesis_133_ms(make_plant):
    """§4.1.2: 133 ms "from a fully open to a semi-closed position to catch onto a conductor" --
    the default servo closes on the Bull conductor 133 ms after the command (not its full
    stroke, which is longer)."""
    probe = make_plant()
    m = model_of(probe)
    th1, th2 = _pose_for_jaw_at(m, -1.2, m.line_y)
    p = make_plant(parameters={"g": 0.0, "theta1_0": th1, "theta2_0": th2,
                               "obstacle_length": 0.0})
    p.step(n=10)
    t0 = p.time
    p.set_inputs({"gripper_cmd": True})
    run = p.simulate(0.3, outputs=["gripper_pos", "caught"])
    t_caught = run["t"][np.argmax(run["caught"] > 0.5)] - t0
    assert np.any(run["caught"]) and t_caught == pytest.approx(0.133, abs=1.5e-3)
    assert p.parameters["t_close"] > 0.2  # the full stroke: 0.133 s / (1 - 38.6/108)


def _held_start(make_plant, held: bool, d_theta1: float):
    """The damper's start pose turned by d_theta1: gripper B's jaw is off the line."""
    start = {"theta1_0": -1.0457502206550155 + d_theta1, "theta2_0": -0.9918112379244101}
    return make_plant(parameters={**start, "start_held": held}, inputs={"gripper_cmd": True})


@pytest.mark.parametrize("d_theta1", [math.radians(4.0), math.radians(-0.5)])
def test_start_held_keeps_the_start_pose_until_the_release(make_plant, d_theta1):
    """start_held: B holds at its start pose even with the line 11 cm from its jaw (the clamp
    of Ch. 9); opening it releases the robot from rest at exactly that pose."""
    p = _held_start(make_plant, True, d_theta1)
    first = p.get(["theta1", "theta2", "caught", "holding_b", "line_dist"])
    assert first["caught"] and first["holding_b"]
    held = p.simulate(0.5, outputs=["theta1", "theta2", "omega1", "collided"])
    assert np.all(held["theta1"] == first["theta1"]) and np.all(held["omega1"] == 0.0)
    assert not np.any(held["collided"])
    p.set_inputs({"gripper_cmd": False})
    after = p.simulate(0.3, outputs=["theta1", "holding_b", "omega1"])
    assert not after["holding_b"][-1] and abs(after["theta1"][-1] - first["theta1"]) > 1e-3
    assert abs(after["omega1"][0]) < 0.05   # from rest: the release, not a swing under way
    if d_theta1 > 0:
        assert first["line_dist"] > 0.1
        loose = _held_start(make_plant, False, d_theta1)  # without the clamp: not held at all
        assert not loose.get(["holding_b"])["holding_b"]
        swing = loose.simulate(0.5, outputs=["theta1"])
        assert abs(swing["theta1"][-1] - first["theta1"]) > 0.01


@pytest.mark.parametrize("d_theta1, refused", [(math.radians(-3.0), True),
                                               (math.radians(-1.0), False),
                                               (math.radians(4.0), False)])
def test_a_start_clamp_cannot_hold_link_2_through_the_line(make_plant, d_theta1, refused):
    """Turned up by 3 deg the damper's release pose puts B's jaw ~0.05 m above the line: open at
    the release, link 2 would be through the conductor. The plant refuses that start (bad input,
    its reason first); 1 deg up (the jaw still round the line) or 4 deg down (below) it starts."""
    from bench.plant import InitializationRefused
    if not refused:
        p = _held_start(make_plant, True, d_theta1)
        assert p.get(["holding_b"])["holding_b"]
        p.set_inputs({"gripper_cmd": False})
        assert not np.any(p.simulate(0.3, outputs=["collided"])["collided"])
        return
    with pytest.raises(InitializationRefused) as err:
        _held_start(make_plant, True, d_theta1)
    assert err.value.start_pose and err.value.exit_code == 2
    assert "above the line" in str(err.value) and "link 2 hit the line" in str(err.value)
    loose = _held_start(make_plant, False, d_theta1)   # no clamp: it starts, and hits the line
    loose.set_inputs({"gripper_cmd": False})
    assert np.any(loose.simulate(0.1, outputs=["collided"])["collided"])


def test_caught_robot_hangs_from_both_grippers(make_plant):
    probe = make_plant()
    m = model_of(probe)
    th1, th2 = _pose_for_jaw_at(m, -1.2, m.line_y)
    p = make_plant(parameters={"g": 0.0, "theta1_0": th1, "theta2_0": th2,
                               "obstacle_length": 0.0})
    p.set_inputs({"gripper_cmd": True})
    p.step(n=200)
    assert p.get("caught")["caught"]
    q = p.get(["theta1", "theta2"])
    p.set_inputs({"motor_enable": True, "motor_duty": 0.02})
    p.step(n=500)
    after = p.get(["theta1", "theta2", "caught"])
    assert after["caught"]
    assert after["theta1"] == pytest.approx(q["theta1"], abs=1e-6)
    assert after["theta2"] == pytest.approx(q["theta2"], abs=1e-6)


# --- obstacle, line, free flight -------------------------------------------------------------------

@pytest.mark.parametrize("jaw_at, obstacle_length, hits", [
    ((0.9, 0.0), 0.673, True),     # jaw inside the damper (0.05 m below the line, mid-length)
    ((0.9, 0.0), 0.0, False),      # same place, no damper
    ((1.35, 0.0), 0.673, False),   # beyond the damper's end (0.9 + 0.3365)
    ((0.3, -0.6), 0.673, False),   # well below
])
def test_collision_with_the_obstacle(make_plant, jaw_at, obstacle_length, hits):
    probe = make_plant()
    th1, th2 = _pose_for_jaw_at(model_of(probe), *jaw_at)
    p = make_plant(parameters={"g": 0.0, "theta1_0": th1, "theta2_0": th2,
                               "obstacle_length": obstacle_length})
    p.step(n=5)
    out = p.get(["collided", "ee_x", "ee_y"])
    assert (out["ee_x"], out["ee_y"]) == pytest.approx(jaw_at, abs=1e-9)
    assert out["collided"] is hits


def test_link_through_the_line_is_a_collision_and_latches(make_plant):
    # link 1 swung up over the pivot: the elbow passes above the line
    p = make_plant(parameters={"theta1_0": math.radians(150.0), "obstacle_length": 0.0,
                               "F_hold_max": 1e6})
    run = p.simulate(1.5, outputs=["collided", "elbow_y"])
    assert run["elbow_y"][0] > p.parameters["line_y"] and run["collided"][1] == 1.0
    assert np.all(run["collided"][1:] == 1.0)  # latched, even after it falls back
    assert np.min(run["elbow_y"]) < p.parameters["line_y"] - 0.2  # it did fall back below
    p.set_parameters({"theta1_0": 0.3})
    p.reset()  # a reset clears the latch
    p.step(n=10)
    assert p.get("collided")["collided"] is False


def test_free_flight_after_detaching_conserves_energy(make_plant):
    p = make_plant(parameters=dict(FRICTIONLESS, F_hold_max=1.0, theta1_0=0.4, theta2_0=0.5,
                                   omega1_0=1.0))
    run = p.simulate(1.0, outputs=["detached", "E_kin", "E_pot", "F_parallel", "F_orthogonal",
                                   "theta2"])
    assert np.all(run["detached"][1:] == 1.0)
    assert not np.any(run["F_parallel"][1:]) and not np.any(run["F_orthogonal"][1:])
    e = (run["E_kin"] + run["E_pot"])[1:]
    assert np.max(np.abs(e - e[0])) < 1e-6 * np.max(run["E_kin"])
    assert np.max(run["E_kin"]) > 40.0  # it fell (about g^2 t^2 / 2 per kg after 1 s)


def test_pivot_friction_does_not_act_in_free_flight(make_plant):
    """Once no gripper holds, nothing acts on the robot but gravity: the COM falls at g and the
    angular momentum about the COM is conserved, however large the pivot friction (it belongs
    to the gripper on the line)."""
    p = make_plant(parameters=dict(FRICTIONLESS, Fc1=2.0, fv1=2.0, F_hold_max=1.0,
                                   theta1_0=0.4, theta2_0=0.5, omega1_0=3.0))
    names = ["detached", "gripperA_x", "gripperA_y", "theta1", "theta2", "omega1", "omega2",
             "E_kin", "E_pot"]
    run = p.simulate(0.6, outputs=names)
    assert np.all(run["detached"][1:] == 1.0)
    m = p.parameters
    th1, th12 = run["theta1"], run["theta1"] + run["theta2"]
    ax, ay = run["gripperA_x"], run["gripperA_y"]
    c1 = np.stack([ax + m["lc1"] * np.sin(th1), ay - m["lc1"] * np.cos(th1)])
    c2 = np.stack([ax + m["l1"] * np.sin(th1) + m["lc2"] * np.sin(th12),
                   ay - m["l1"] * np.cos(th1) - m["lc2"] * np.cos(th12)])
    mass = m["m1"] + m["m2"]
    com = (m["m1"] * c1 + m["m2"] * c2) / mass
    h = run["t"][1] - run["t"][0]
    k = slice(2, -1)  # in flight, central differences
    acc = (com[:, 2:] - 2 * com[:, 1:-1] + com[:, :-2]) / h**2
    np.testing.assert_allclose(acc[:, 1:], np.array([[0.0], [-m["g"]]]) * np.ones((2, acc.shape[1] - 1)),
                               atol=1e-5 * m["g"])
    v1 = (c1[:, 2:] - c1[:, :-2]) / (2 * h)
    v2 = (c2[:, 2:] - c2[:, :-2]) / (2 * h)
    vc = (m["m1"] * v1 + m["m2"] * v2) / mass
    r1, r2 = c1[:, 1:-1] - com[:, 1:-1], c2[:, 1:-1] - com[:, 1:-1]
    cross = lambda r, v: r[0] * v[1] - r[1] * v[0]  # noqa: E731
    w1, w12 = run["omega1"][1:-1], (run["omega1"] + run["omega2"])[1:-1]
    L = (m["m1"] * cross(r1, v1 - vc) + m["m2"] * cross(r2, v2 - vc) + m["I1"] * w1
         + m["I2"] * w12)[1:]
    assert abs(L[0]) > 1.0  # it spins
    assert np.max(np.abs(L - L[0])) < 1e-5 * abs(L[0])
    e = (run["E_kin"] + run["E_pot"])[k]
    assert np.max(np.abs(e - e[0])) < 1e-8 * np.max(run["E_kin"])


def _stall_torque(m: dict, u: float) -> float:
    """The motor's torque at stall from ROBOT.md §5 (within the current limit)."""
    current = u * m["V_supply"] / m["R_m"]
    assert abs(current) < m["I_cont"]
    return m["eta_gear"] * m["N_gear"] * m["k_m"] * current


def _arch_reactions(m: dict, a, e, b, tau: float):
    """Forces of the line on grippers A and B of the caught robot at rest, from the statics of
    the three-hinged arch: each link's moments about the elbow, and the whole robot's forces."""
    g = np.array([0.0, -m["g"]])
    c1 = a + m["lc1"] / m["l1"] * (e - a)
    c2 = e + m["lc2"] / m["l2"] * (b - e)
    cross = lambda r, f: r[0] * f[1] - r[1] * f[0]  # noqa: E731
    # unknowns (FAx, FAy, FBx, FBy)
    A = np.array([[1.0, 0.0, 1.0, 0.0],
                  [0.0, 1.0, 0.0, 1.0],
                  [-(a - e)[1], (a - e)[0], 0.0, 0.0],   # link 1 about the elbow
                  [0.0, 0.0, -(b - e)[1], (b - e)[0]]])  # link 2 about the elbow
    rhs = np.array([-(m["m1"] + m["m2"]) * g[0], -(m["m1"] + m["m2"]) * g[1],
                    -cross(c1 - e, m["m1"] * g) + tau,   # the motor turns link 1 back
                    -cross(c2 - e, m["m2"] * g) - tau])
    f = np.linalg.solve(A, rhs)
    return f[:2], f[2:]


@pytest.mark.parametrize("jaw_x", [-1.2, 1.3])
@pytest.mark.parametrize("duty", [0.0, 0.02, -0.015])
def test_caught_reactions_split_between_the_grippers_as_the_arch_statics(make_plant, jaw_x, duty):
    probe = make_plant()
    th1, th2 = _pose_for_jaw_at(model_of(probe), jaw_x, probe.parameters["line_y"])
    p = make_plant(parameters={"theta1_0": th1, "theta2_0": th2, "obstacle_length": 0.0,
                               "F_hold_max": 1e6}, inputs={"gripper_cmd": True})
    p.set_inputs({"motor_enable": True, "motor_duty": duty})
    p.step(n=20)
    o = p.get(["caught", "F_x", "F_y", "FB_x", "FB_y", "F_orthogonal", "FB_orthogonal",
               "gripperA_x", "gripperA_y", "elbow_x", "elbow_y", "ee_x", "ee_y"])
    assert o["caught"]
    m = p.parameters
    fa, fb = _arch_reactions(m, np.array([o["gripperA_x"], o["gripperA_y"]]),
                             np.array([o["elbow_x"], o["elbow_y"]]),
                             np.array([o["ee_x"], o["ee_y"]]), _stall_torque(m, duty))
    weight = (m["m1"] + m["m2"]) * m["g"]
    np.testing.assert_allclose([o["F_x"], o["F_y"]], fa, rtol=0, atol=1e-6 * weight)
    np.testing.assert_allclose([o["FB_x"], o["FB_y"]], fb, rtol=0, atol=1e-6 * weight)
    # level line: the orthogonal components are the vertical ones, and share the weight
    assert o["F_orthogonal"] + o["FB_orthogonal"] == pytest.approx(weight, rel=1e-9)


def test_overload_release_acts_on_a_push_as_well_as_a_pull(make_plant):
    """Over the top at 8 rad/s the line must pull the robot down: F_orthogonal < 0 (a push on
    the gripper, m (g - w^2 r) with r the COM's distance). Beyond F_hold_max it lets go too."""
    base = dict(FRICTIONLESS, elbow_locked=True, theta1_0=math.pi, omega1_0=8.0,
                obstacle_length=0.0)
    probe = make_plant(parameters=dict(base, F_hold_max=1e6))
    m = probe.parameters
    mass = m["m1"] + m["m2"]
    r_com = (m["m1"] * m["lc1"] + m["m2"] * (m["l1"] + m["lc2"])) / mass
    push = mass * (m["g"] - 8.0**2 * r_com)  # the top of the circle, no tangential torque
    assert push < -200.0
    assert probe.get("F_orthogonal")["F_orthogonal"] == pytest.approx(push, rel=1e-9)
    weak = make_plant(parameters=dict(base, F_hold_max=0.6 * abs(push)))
    weak.step()
    assert weak.get("detached")["detached"] is True
    assert any("overload" in line for line in weak.log), weak.log[-3:]
    strong = make_plant(parameters=dict(base, F_hold_max=1.2 * abs(push)))
    run = strong.simulate(0.02, outputs=["detached", "F_orthogonal"])
    assert not np.any(run["detached"]) and np.all(run["F_orthogonal"] < 0)
