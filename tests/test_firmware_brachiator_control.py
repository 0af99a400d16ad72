"""The firmware core's estimator and controller against an independent plant
(tests/test_firmware_brachiator_plant.py: ROBOT.md §2/§4/§5 in numpy) with counts from
bench.sensors.SensorSuite, through the shared library's wire API. Each test prints its figures
beside the thesis's (run with -s to see them); docs/firmware.md quotes them.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from bench.firmware import FirmwareCore
from bench.firmware.core import load_library
from bench.sensors import SensorSuite
from tests.test_firmware_brachiator_plant import P, Plant, accelerations, closed_loop, mass_h

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def lib():
    return load_library()


def true_gyro_bias(suite: SensorSuite, imu: str, t: float) -> float:
    """z-gyro bias the bench's IMU model applies at time t (rad/s)."""
    p = getattr(suite.params, imu)
    temp = p.temp.temperature(t)
    return math.radians(p.gyro.bias_0c_dps[2] + p.gyro.bias_slope_dps_per_c[2] * float(temp))


def finite_difference_rates(log, suite):
    """omega from pot and encoder counts by backward differences (the baseline)."""
    th1 = suite.scales["pot_adc"].to_si(log["pot"])
    th2 = suite.scales["enc_counts"].to_si(log["enc"])
    dt = np.diff(log["t"])
    return np.diff(th1) / dt, np.diff(th2) / dt


def test_ekf_converges_from_a_wrong_start_and_estimates_the_gyro_bias(lib):
    """Free swing (motor off) from 0.6 rad; the EKF starts 0.3 rad off in theta1 and -0.2 in
    theta2 while claiming 1 mrad certainty (so the first pot reading cannot simply overwrite
    it), and its gyro calibration is zeroed: the residual-bias states must find the bench IMU's
    bias(T)."""
    suite = SensorSuite(seed=21)
    core = FirmwareCore(library=lib, est_init_from_sensors=0, est_theta1_0=0.9,
                        est_theta2_0=-0.2, est_p0_theta=0.001, est_p0_omega=0.01,
                        imu1_gyro_b0=0.0, imu1_gyro_slope=0.0,
                        imu2_gyro_b0=0.0, imu2_gyro_slope=0.0)
    plant = Plant(np.array([0.6, 0.0, 0.0, 0.0]))
    alphas = []

    def record_alpha(k, core, plant):  # after the core's step, before the plant moves on
        x, _ = core.estimate()
        true = accelerations(plant.p, plant.x, 0.0)
        alphas.append((x["alpha1"] - true[0], x["alpha2"] - true[1], true[0], true[1]))

    log = closed_loop(core, plant, suite, 20.0, start_at=None, on_frame=record_alpha)
    e1 = np.abs(log["est_theta1"] - log["theta1"])
    assert e1[0] > 0.1, "it did start wrong"
    settle = np.argmax(e1 < 0.01) * 0.01
    x, p = core.estimate()
    b1, b2 = true_gyro_bias(suite, "imu1", 20.0), true_gyro_bias(suite, "imu2", 20.0)
    print(f"\nEKF: theta1 error {e1[0]:.3f} rad at start, < 0.01 rad after {settle:.2f} s; "
          f"gyro bias estimates {x['bias1']:.5f} / {x['bias2']:.5f} rad/s, bench truth "
          f"{b1:.5f} / {b2:.5f}; sd {math.sqrt(p['bias1']):.1e} / {math.sqrt(p['bias2']):.1e}")
    assert settle < 2.0
    # the accelerometers make the angular accelerations observable (while it swings: 1-10 s;
    # later the elbow's Coulomb stick-slip gives alpha2 steps a white-jerk model lags)
    ea1, ea2, ra1, ra2 = np.sqrt(np.mean(np.square(alphas[100:1000]), axis=0))
    print(f"alpha RMS error {ea1:.2f} / {ea2:.2f} rad/s^2 (RMS of the true alpha {ra1:.2f} / "
          f"{ra2:.2f})")
    assert ea1 < 0.5 * ra1  # (alpha2 is reported only: the elbow's friction steps dominate it)
    assert np.max(e1[200:]) < 0.01 and np.max(np.abs(log["est_theta2"] - log["theta2"])[200:]) < 0.01
    assert abs(x["bias1"] - b1) < 0.25 * abs(b1) and abs(x["bias2"] - b2) < 0.25 * abs(b2)
    assert math.sqrt(p["bias1"]) < abs(b1)


def run_swing(lib, seconds=3.0, seed=4, **cfg):
    """The brachiation run on the plant: clamped at the table's start pose until the gripper
    opens, then tracking the table (mode 0, defaults)."""
    core = FirmwareCore(library=lib, init_frames=10, op_delay_s=0.2, **cfg)
    tb = core.trajectory()
    plant = Plant(np.array([tb["theta1"][0], tb["theta2"][0], 0.0, 0.0]), clamped=True,
                  gripper=1.0)
    log = closed_loop(core, plant, SensorSuite(seed=seed), seconds, start_at=0.15)
    return core, log, tb


def test_ekf_rates_beat_finite_differences_during_a_swing(lib):
    suite = SensorSuite(seed=4)
    core, log, _ = run_swing(lib)
    moving = np.flatnonzero(np.abs(log["omega1"][1:]) + np.abs(log["omega2"][1:]) > 0.2)
    assert len(moving) > 50, "the robot swung"
    fd1, fd2 = finite_difference_rates(log, suite)
    # the backward difference estimates the rate half a step back: compare it at the midpoint
    mid1 = 0.5 * (log["omega1"][1:] + log["omega1"][:-1])
    mid2 = 0.5 * (log["omega2"][1:] + log["omega2"][:-1])
    rms = lambda e: float(np.sqrt(np.mean(e[moving] ** 2)))  # noqa: E731
    ekf1, ekf2 = rms(log["est_omega1"][1:] - log["omega1"][1:]), rms(log["est_omega2"][1:] - log["omega2"][1:])
    f1, f2 = rms(fd1 - mid1), rms(fd2 - mid2)
    print(f"\nomega RMS error while swinging ({len(moving)} frames): EKF {ekf1:.4f} / {ekf2:.4f} "
          f"rad/s; pot + encoder finite differences {f1:.4f} / {f2:.4f} rad/s")
    assert ekf1 < 0.5 * f1 and ekf2 < 0.5 * f2


@pytest.mark.parametrize("ctrl_mode", [0, 1])
def test_swing_tracks_the_table(lib, ctrl_mode):
    """Release, fall, start of the reference and tracking of theta2 on the plant (no line: no
    catch), with the thesis's law (0) and the LQR on the whole state (1). After the table's
    end, with no line to catch, the thesis's law holds theta2 and the LQR the whole final
    pose, which it cannot: only the thesis's is judged there."""
    core, log, tb = run_swing(lib, seconds=2.5, ctrl_mode=ctrl_mode)
    states = list(log["state"])
    for s in (2, 3, 4, 5):
        assert s in states, f"state {s} never reached: {sorted(set(states))}"
    track = np.flatnonzero(log["state"] == 5)
    err = np.degrees(np.abs(log["ref_theta2"][track] - log["theta2"][track]))
    during = err[:int(round(tb["t"][-1] / 0.01))]
    print(f"\nswing (ctrl_mode {ctrl_mode}): TRACK for {len(track) * 0.01:.2f} s, |theta2 - ref| "
          f"mean {err.mean():.2f} deg, max {err.max():.2f} deg (along the table: mean "
          f"{during.mean():.2f}, max {during.max():.2f}); peak |duty| {np.abs(log['duty']).max():.2f}")
    assert during.mean() < 2.0 and during.max() < 5.0
    if ctrl_mode == 0:
        assert err.mean() < 5.0


def test_pfl_makes_theta2_follow_v_exactly(lib):
    """Collocated PFL with a perfect estimate and the nominal model (viscous friction, as the
    firmware's model): theta2'' = v, so theta2 is the double integral of v."""
    cfg = FirmwareCore(library=lib).config
    amp, w = 20.0, 4.0
    v = lambda t: amp * math.sin(w * t)  # noqa: E731
    x = np.array([0.3, 0.2, 0.0, 0.0])

    def deriv(x, t):
        tau = lib.bra_shared_pfl_torque(cfg.buf, *map(float, x[[0, 1, 2, 3]]), v(t))
        a = accelerations(P, x, tau, coulomb=False)
        return np.array([x[2], x[3], a[0], a[1]])

    h, worst = 1e-3, 0.0
    for k in range(2000):
        t = k * h
        k1 = deriv(x, t)
        k2 = deriv(x + 0.5 * h * k1, t + 0.5 * h)
        k3 = deriv(x + 0.5 * h * k2, t + 0.5 * h)
        k4 = deriv(x + h * k3, t + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        tt = t + h
        exact = 0.2 + amp / w * tt - amp / w**2 * math.sin(w * tt)  # theta2(0)=0.2, omega2(0)=0
        worst = max(worst, abs(x[1] - exact))
    print(f"\nPFL: max |theta2 - double integral of v| over 2 s = {worst:.2e} rad "
          f"(theta1 swung to {x[0]:.2f} rad meanwhile)")
    assert worst < 1e-4


def pid_step_on_double_integrator(lib, gain, kv=0.0, dt=0.01, seconds=1.5, sub=50):
    """The firmware's PID (eq 7.19) at 10 ms on an exact 1/s^2 plant (zero-order hold)."""
    cfg = FirmwareCore(library=lib, pid_gain=gain).config
    pid = ctypes.create_string_buffer(lib.bra_pid_size())
    lib.bra_pid_reset(pid)
    th = w = 0.0
    ys = []
    for _ in range(int(round(seconds / dt))):
        v = lib.bra_pid_step(pid, cfg.buf, 1.0 - th, dt) - kv * w
        th += w * dt + 0.5 * v * dt * dt
        w += v * dt
        ys.append(th)
    return np.arange(1, len(ys) + 1) * dt, np.array(ys)


def continuous_step(gain, seconds=1.5, h=1e-5):
    """eq 7.19 on 1/s^2 in continuous time (its own fine-step integration, partial fractions
    written again here)."""
    kd, kp, ki, tf = 1.4 * gain, 24.0 * gain, 1.0 * gain, 0.05
    th = w = integ = lp = 0.0
    out = []
    n = int(seconds / h)
    for _ in range(n):
        e = 1.0 - th
        # C(s) = (kd s^2 + kp s + ki) / (s (tf s + 1)) = ki/s + kd/tf + (kp - ki tf - kd/tf)/(tf s + 1)
        v = integ + kd / tf * e + (kp - ki * tf - kd / tf) * lp
        integ += ki * e * h
        lp += h / tf * (e - lp)
        w += v * h
        th += w * h
        out.append(th)
    return np.arange(1, n + 1) * h, np.array(out)


def step_figures(t, y, final=1.0):
    r10, r90 = t[np.argmax(y >= 0.1 * final)], t[np.argmax(y >= 0.9 * final)]
    return {"rise": r90 - r10, "overshoot": y.max() / final - 1.0,
            "tau63": t[np.argmax(y >= 0.632 * final)]}


def test_pid_step_response_both_readings(lib):
    """ROBOT.md §8: eq 7.19 as extracted gives ~200 ms rise and ~95 % overshoot on 1/s^2; a gain
    of ~10 gives the text's ~60 ms. The firmware's discrete PID (10 ms) against the continuous
    law; then with the rate feedback the firmware adds by default (pid_kv)."""
    rows = []
    for gain in (1.0, 10.0):
        d = step_figures(*pid_step_on_double_integrator(lib, gain))
        c = step_figures(*continuous_step(gain))
        rows.append((gain, d, c))
        print(f"\ngain {gain:4.1f}: discrete rise {d['rise']*1e3:.0f} ms overshoot "
              f"{d['overshoot']*100:.0f} %  |  continuous rise {c['rise']*1e3:.0f} ms overshoot "
              f"{c['overshoot']*100:.0f} %")
        assert d["rise"] == pytest.approx(c["rise"], rel=0.25)
        assert c["overshoot"] > 0.85 and d["overshoot"] > 0.85
    assert rows[0][2]["rise"] == pytest.approx(0.2, rel=0.15)
    assert rows[1][2]["rise"] == pytest.approx(0.06, rel=0.2)
    kv = step_figures(*pid_step_on_double_integrator(lib, 10.0, kv=20.0))
    print(f"gain 10 + pid_kv 20: rise {kv['rise']*1e3:.0f} ms overshoot "
          f"{kv['overshoot']*100:.0f} % tau63 {kv['tau63']*1e3:.0f} ms")
    assert kv["overshoot"] < 0.15


def test_motor_inversion_and_current_limits(lib):
    """The duty the firmware computes gives the requested torque through the plant's motor
    model (tau = eta (sigma u - psi w)), within the current limit; the I2t budget drops the limit
    from I_peak to I_cont after t_peak of peak current."""
    from tests.test_firmware_brachiator_plant import motor

    cfg = FirmwareCore(library=lib).config
    mot = ctypes.create_string_buffer(lib.bra_motor_size())
    lib.bra_motor_reset(mot, cfg.buf)
    tau_out, i_out = ctypes.c_float(), ctypes.c_float()
    rng = np.random.default_rng(3)
    for _ in range(200):
        tau, w = rng.uniform(-8, 8), rng.uniform(-4, 4)
        u = lib.bra_motor_duty(mot, cfg.buf, tau, w, 0.0, ctypes.byref(tau_out), ctypes.byref(i_out))
        i, tau_plant = motor(P, u, True, w)
        assert abs(u) <= 1.0
        assert abs(i) <= 0.9 * 15.0 + 1e-3, "i_margin x I_peak"
        assert tau_plant == pytest.approx(tau_out.value, abs=1e-3)
        if abs(i) < 0.9 * 15.0 - 1e-3 and abs(u) < 1.0:
            assert tau_plant == pytest.approx(tau, abs=2e-3), "unsaturated: exactly the torque asked"
    # hold a torque that needs ~13 A: after ~t_peak the limit falls to I_cont
    currents = []
    for k in range(150):
        lib.bra_motor_duty(mot, cfg.buf, 20.0, 0.0, 0.01, ctypes.byref(tau_out), ctypes.byref(i_out))
        currents.append(i_out.value)
    drop = next(k for k, c in enumerate(currents) if c < 5.0) * 0.01
    print(f"\nI2t: {currents[0]:.1f} A for {drop:.2f} s, then {currents[-1]:.2f} A")
    assert currents[0] == pytest.approx(13.5, abs=0.01)
    assert 0.6 < drop < 1.0 and currents[-1] <= 3.7 * 0.9 + 1e-3


TABLE_8_3 = {10: (0.6, 0.070), 20: (0.4, 0.110), 40: (4.6, 0.180)}  # deg: ss error, time const


def test_position_steps_beside_table_8_3(lib):
    """Position mode on the plant (Coulomb + viscous friction, motor model, no stiction): steps
    of 10, 20, 40 deg from hanging straight down."""
    print("\nstep   ss error (thesis)   time constant (thesis)   rise   overshoot")
    for deg, (ss_thesis, tau_thesis) in TABLE_8_3.items():
        core = FirmwareCore(library=lib, mode=1, pos_theta2_ref=math.radians(deg), init_frames=5,
                            dither_amp=0.0)
        log = closed_loop(core, Plant(np.zeros(4)), SensorSuite(seed=deg), 2.5, start_at=0.1)
        t = log["t"] - 0.1
        m = t >= 0
        th = np.degrees(log["theta2"][m])
        f = step_figures(t[m], th, final=deg)
        ss = abs(np.mean(th[-50:]) - deg)
        print(f"{deg:3d} deg  {ss:5.2f} deg ({ss_thesis})      {f['tau63']*1e3:4.0f} ms ({tau_thesis*1e3:.0f})"
              f"            {f['rise']*1e3:4.0f} ms  {f['overshoot']*100:4.1f} %")
        assert ss < 1.0 and 0.03 < f["tau63"] < 0.3 and f["overshoot"] < 0.25


TABLE_7_2 = {2.0: 0.08, 2.5: 0.3, 3.0: 0.5}  # N m -> average theta2 oscillation, deg


def test_dither_amplitude_beside_table_7_2(lib):
    """10 Hz dither added to the torque while holding theta2: the oscillation it causes grows with
    its amplitude (Table 7.2: 2 / 2.5 / 3 N m -> 0.08 / 0.3 / 0.5 deg)."""
    amps = {}
    for amp in (0.0, *TABLE_7_2):
        core = FirmwareCore(library=lib, mode=1, pos_theta2_ref=0.3, init_frames=5,
                            dither_amp=amp)
        log = closed_loop(core, Plant(np.array([-0.1, 0.3, 0.0, 0.0])), SensorSuite(seed=9),
                          3.0, start_at=0.1)
        th = np.degrees(log["theta2"][-100:])
        # average oscillation amplitude: half the mean peak-to-peak over 0.1 s windows
        amps[amp] = float(np.mean([np.ptp(w) for w in th.reshape(10, 10)]) / 2)
        torque = log["torque"][-100:]
        if amp:
            spec = np.abs(np.fft.rfft(torque - torque.mean())) * 2 / len(torque)
            assert spec[10] == pytest.approx(amp, rel=0.25), "a 10 Hz torque of that amplitude"
    print("\ndither  theta2 oscillation (thesis Table 7.2)")
    for amp, osc in amps.items():
        print(f"{amp:4.1f} N m  {osc:.3f} deg ({TABLE_7_2.get(amp, '-')})")
    assert amps[0.0] < 0.2 * amps[2.0]
    assert amps[2.0] < amps[2.5] < amps[3.0]


def test_noncollocated_pfl_makes_the_gripper_height_follow_vy(lib):
    """eq 7.13-7.17 (the optional end phase): with the nominal model, y'' = vy wherever the
    height is controllable by the elbow (|J M^-1 B| not small)."""
    cfg = FirmwareCore(library=lib).config
    l1, l2 = P["l1"], P["l2"]
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(300):
        th1, th2 = rng.uniform(-1.5, 1.5), rng.uniform(-2.5, 2.5)
        w1, w2, vy = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-20, 20)
        m, _ = mass_h(P, (th1, th2, w1, w2), coulomb=False)
        jac = np.array([l1 * math.sin(th1) + l2 * math.sin(th1 + th2), l2 * math.sin(th1 + th2)])
        if abs(jac @ np.linalg.solve(m, [0.0, 1.0])) < 0.05:
            continue
        tau = lib.bra_shared_ncpfl_torque(cfg.buf, th1, th2, w1, w2, vy)
        a = accelerations(P, np.array([th1, th2, w1, w2]), tau, coulomb=False)
        ydd = jac @ a + l1 * math.cos(th1) * w1**2 + l2 * math.cos(th1 + th2) * (w1 + w2) ** 2
        assert ydd == pytest.approx(vy, abs=2e-3 * (1 + abs(vy)))
        checked += 1
    assert checked > 150
