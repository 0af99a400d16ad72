"""IMU models reproduce the thesis's specs and calibrations (ROBOT.md §7, thesis §5.1.1, §8.2)."""

import dataclasses

import numpy as np
import pytest

from bench.sensors import (AccelParams, GyroParams, Imu, ImuParams, MagParams, SIX_POSES,
                           ServoVibrationParams, TempParams, calibrate_accelerometer,
                           fit_gyro_temperature, six_pose_calibration)
from bench.sensors.imu import G0
from bench.sensors.synthetic import static, swing

GYRO = ("imu1_gx", "imu1_gy", "imu1_gz")
ACC = ("imu1_ax", "imu1_ay", "imu1_az")
MAG = ("imu1_mx", "imu1_my", "imu1_mz")


def si(imu, counts, names):
    return np.stack([imu.scales[n].to_si(counts[n]) for n in names], axis=-1)


def ideal_accel(**kw):
    return AccelParams(matrix=np.eye(3).tolist(), bias=(0.0, 0.0, 0.0), **kw)


def test_gyro_bias_slope_recovered_from_static_heating_run():
    # Thesis §5.1.1: 10 min static while a heat gun and fan vary the temperature; a line per axis.
    imu = Imu("imu1", ImuParams(link=1), seed=11)
    t = np.arange(60_000) * 0.01
    temp = 30 + 18 * np.sin(2 * np.pi * t / 300)  # 12..48 °C
    counts = imu.measure(static(t, theta1=0.2, imu1_temperature=temp), t)
    rates = si(imu, counts, GYRO)
    cal = fit_gyro_temperature(counts["imu1_temp"] / 256 + 25, rates)
    p = imu.p.gyro
    np.testing.assert_allclose(np.degrees(cal.slope), p.bias_slope_dps_per_c, rtol=0.03)
    np.testing.assert_allclose(np.degrees(cal.bias_0c), p.bias_0c_dps, atol=0.01)
    # Corrected rates of the static sensor average to zero.
    assert np.max(np.abs(cal.correct(rates, temp).mean(axis=0))) < np.radians(0.005)


def test_gyro_fit_needs_varying_temperature():
    with pytest.raises(ValueError, match="temperature must vary"):
        fit_gyro_temperature(np.full(10, 25.0), np.zeros((10, 3)))


def vibration_record(mount_damping, gripper_pos=1.0, level_is_rms=True, seconds=20.0, **extra):
    p = ImuParams(link=2, mount_damping=mount_damping, accel=ideal_accel())
    vib = ServoVibrationParams(level_is_rms=level_is_rms)
    imu = Imu("imu2", p, vib, seed=5)
    t = np.arange(int(seconds * 1000)) * 1e-3
    counts = imu.measure(static(t, theta1=0.1, theta2=0.4, gripper_pos=gripper_pos, **extra), t)
    a = np.stack([imu.scales[f"imu2_a{c}"].to_si(counts[f"imu2_a{c}"]) for c in "xyz"], axis=1)
    return t, a - a.mean(axis=0)


def test_servo_vibration_frequency_is_56_5_rad_s():
    t, a = vibration_record(mount_damping=1.0)
    spec = np.abs(np.fft.rfft(a[:, 1]))
    omega = 2 * np.pi * np.fft.rfftfreq(len(t), 1e-3)
    assert omega[np.argmax(spec)] == pytest.approx(56.5, abs=2 * np.pi / 20)


def test_servo_vibration_rms_rigid_and_damped():
    _, rigid = vibration_record(mount_damping=1.0)
    rms_rigid = np.sqrt(np.mean(np.sum(rigid**2, axis=1)))
    assert rms_rigid == pytest.approx(1.6, rel=0.01)
    _, soft = vibration_record(mount_damping=ImuParams().mount_damping)
    rms_soft = np.sqrt(np.mean(np.sum(soft**2, axis=1)))
    assert rms_soft == pytest.approx(1.6 * ImuParams().mount_damping, rel=0.03)
    # Thesis's other reading: 1.6 m/s² as the amplitude (d = a/ω² = 0.5 mm).
    t, amp = vibration_record(mount_damping=1.0, level_is_rms=False)
    basis = np.stack([np.sin(56.5 * t), np.cos(56.5 * t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, amp[:, 1], rcond=None)
    assert np.hypot(*coef) == pytest.approx(1.6, rel=0.01)
    assert 1.6 / 56.5**2 == pytest.approx(0.5e-3, rel=0.01)


def test_no_servo_vibration_while_the_gripper_is_open():
    _, a = vibration_record(mount_damping=1.0, gripper_pos=0.0, seconds=2.0)
    assert np.sqrt(np.mean(np.sum(a**2, axis=1))) < 0.02  # noise and quantisation only


def test_servo_vibrates_while_gripper_b_holds_the_line():
    # Closed on the conductor the plant's gripper_pos stops at 1 - d_line/jaw_opening ≈ 0.64.
    _, a = vibration_record(mount_damping=1.0, gripper_pos=0.64, seconds=2.0, holding_b=1.0)
    assert np.sqrt(np.mean(np.sum(a**2, axis=1))) == pytest.approx(1.6, rel=0.02)
    _, a = vibration_record(mount_damping=1.0, gripper_pos=0.64, seconds=2.0, holding_b=0.0)
    assert np.sqrt(np.mean(np.sum(a**2, axis=1))) < 0.02


def test_six_pose_calibration_recovers_the_12_parameters():
    imu = Imu("imu1", ImuParams(), seed=21)
    n = 6000  # one minute per pose at 100 Hz (thesis §5.1.1)
    readings = {}
    for i, (pose, f) in enumerate(SIX_POSES.items()):
        t = 60.0 * i + np.arange(n) * 0.01
        f_s = np.tile(f, (n, 1))
        counts = imu.measure_sensor_frame(f_s, np.zeros((n, 3)), np.zeros((n, 3)), 25.0, t)
        readings[pose] = si(imu, counts, ACC)
    cal = six_pose_calibration(readings)
    np.testing.assert_allclose(cal.matrix, np.asarray(imu.p.accel.matrix), atol=3e-4)
    np.testing.assert_allclose(cal.bias, imu.p.accel.bias, atol=2e-3)
    # The firmware's correction maps each pose's mean reading back onto ±g along one axis.
    for pose, f in SIX_POSES.items():
        np.testing.assert_allclose(cal.correct(readings[pose].mean(axis=0))[0], f, atol=3e-3)


def test_calibration_rejects_poses_that_do_not_determine_the_model():
    f = np.tile([0.0, 0.0, G0], (10, 1))
    with pytest.raises(ValueError, match="non-coplanar"):
        calibrate_accelerometer(f, f)
    with pytest.raises(ValueError, match="-z"):
        six_pose_calibration({p: np.zeros(3) for p in list(SIX_POSES)[:5]})


def quiet_imu(**kw):
    gyro = GyroParams(noise_density_dps=0.0, bias_0c_dps=(0, 0, 0), bias_slope_dps_per_c=(0, 0, 0),
                      **kw.pop("gyro", {}))
    accel = ideal_accel(noise_density_ug=0.0, **kw.pop("accel", {}))
    mag = MagParams(noise_ut=0.0, hard_iron_ut=(0, 0, 0))
    temp = TempParams(noise_c=0.0, warmup_c=0.0)
    return Imu("imu1", ImuParams(gyro=gyro, accel=accel, mag=mag, temp=temp, **kw), seed=0)


def test_gyro_quantisation_and_saturation_at_full_scale():
    imu = quiet_imu()
    lsb = np.radians(0.070)
    w = np.linspace(-30, 30, 100_001)  # rad/s, beyond ±2000 dps (34.9 rad/s) ... and inside
    w = np.concatenate([w, [50.0, -50.0]])
    c = imu.measure(static(np.zeros(len(w)), imu1_wz=w), np.zeros(len(w)))["imu1_gz"]
    assert np.max(np.abs(c[:-2] * lsb - w[:-2])) <= lsb / 2 + 1e-12
    assert c[-2] == 32767 and c[-1] == -32768
    assert imu.scales["imu1_gz"].si_range[1] == pytest.approx(np.radians(32767 * 0.070))
    fs500 = quiet_imu(gyro={"full_scale_dps": 500})
    assert fs500.scales["imu1_gz"].lsb == pytest.approx(np.radians(0.0175))
    with pytest.raises(ValueError, match="full_scale_dps"):
        quiet_imu(gyro={"full_scale_dps": 300})


def test_accel_quantisation_and_saturation_at_8g():
    imu = quiet_imu()
    lsb = 0.244e-3 * G0
    f = np.array([0.0, lsb * 0.49, lsb * 0.51, 7.9 * G0, 8.1 * G0, -9 * G0])
    c = imu.measure(static(np.zeros(6), imu1_fx=f, imu1_fy=0.0), np.zeros(6))["imu1_ax"]
    assert list(c[:3]) == [0, 0, 1]
    assert c[3] == round(7.9 / 0.244e-3)
    assert c[4] == 32767 and c[5] == -32768


def test_static_hanging_link_reads_gravity_and_mounting_rotation_maps_axes():
    imu = quiet_imu()
    c = imu.measure(static(np.zeros(1), theta1=0.0), 0.0)
    # Hanging straight down: the specific force points up, i.e. along -x of the link.
    assert si(imu, c, ACC)[0] == pytest.approx([-9.81, 0, 0], abs=0.003)
    rot = quiet_imu(mount_rpy_deg=(0.0, 0.0, 90.0))  # sensor x along link y, sensor y along -x
    c = rot.measure(static(np.zeros(1), theta1=0.0, imu1_wz=1.0), 0.0)
    assert si(rot, c, ACC)[0] == pytest.approx([0, 9.81, 0], abs=0.003)
    assert si(rot, c, GYRO)[0] == pytest.approx([0, 0, 1.0], abs=0.002)
    rot = quiet_imu(mount_rpy_deg=(90.0, 0.0, 0.0))  # sensor y along link z, sensor z along -y
    c = rot.measure(static(np.zeros(1), theta1=np.pi / 2, imu1_wz=1.0), 0.0)
    assert si(rot, c, GYRO)[0] == pytest.approx([0, 1.0, 0], abs=0.002)
    assert si(rot, c, ACC)[0] == pytest.approx([0, 0, -9.81], abs=0.003)  # horizontal link


def test_magnetometer_sees_the_earth_field_rotate_with_the_link():
    imu = quiet_imu()
    t = np.linspace(0, 3, 301)
    plant = swing(t, theta1_amp=1.0, omega=2.0)
    m = si(imu, imu.measure(plant, t), MAG)
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), 25.8e-6, rtol=0.005)
    assert np.allclose(m[:, 2], m[0, 2], atol=0.02e-6)  # out-of-plane component fixed
    # In-plane components follow the link angle: the field's world direction is constant.
    phi = plant["theta1"]
    world_x = np.sin(phi) * m[:, 0] + np.cos(phi) * m[:, 1]
    np.testing.assert_allclose(world_x, imu.p.mag.field_world()[0], atol=0.05e-6)


def test_temperature_sensor_scale_and_warm_up():
    imu = Imu("imu1", ImuParams(temp=TempParams(ambient_c=25.0, noise_c=0.0)), seed=0)
    c = imu.measure(static(np.array([0.0, 1e5])), np.array([0.0, 1e5]))["imu1_temp"]
    assert c[0] == 0  # 25 °C reads 0 (LSM6DSO)
    assert imu.scales["imu1_temp"].to_si(c[1]) == pytest.approx(30.0, abs=1 / 256)


def test_imu2_uses_the_absolute_angle_of_link_2():
    imu = Imu("imu2", dataclasses.replace(quiet_imu().p, link=2), seed=0)
    t = np.zeros(1)
    a = imu.measure(static(t, theta1=0.3, theta2=0.5), t)
    b = imu.measure(static(t, theta1=0.8, theta2=0.0), t)
    assert all(a[f"imu2_m{c}"][0] == b[f"imu2_m{c}"][0] for c in "xyz")


def test_planar_mapping_matches_the_3d_model_for_any_mounting():
    from bench.sensors.imu import rotation_rpy

    rng = np.random.default_rng(0)
    rpy = (17.0, -33.0, 121.0)
    p = ImuParams(link=2, mount_rpy_deg=rpy, gyro=GyroParams(noise_density_dps=0.0),
                  accel=AccelParams(noise_density_ug=0.0), mag=MagParams(noise_ut=0.0),
                  temp=TempParams(noise_c=0.0))
    imu = Imu("imu2", p, seed=0)
    n = 50
    t = np.sort(rng.uniform(0, 100, n))
    plant = {"theta1": rng.uniform(-2, 2, n), "theta2": rng.uniform(-2, 2, n),
             "imu2_fx": rng.normal(0, 10, n), "imu2_fy": rng.normal(0, 10, n),
             "imu2_wz": rng.normal(0, 3, n), "gripper_pos": np.zeros(n)}
    got = imu.clean(plant, t)
    R = rotation_rpy(*rpy)
    phi = plant["theta1"] + plant["theta2"]
    bw = p.mag.field_world()
    for i in range(n):
        x = np.array([np.sin(phi[i]), -np.cos(phi[i]), 0.0])
        y = np.array([np.cos(phi[i]), np.sin(phi[i]), 0.0])
        b_link = np.array([bw @ x, bw @ y, bw[2]])
        temp = p.temp.temperature(t[i])
        gyro = R.T @ [0, 0, plant["imu2_wz"][i]] + p.gyro.bias(temp)[0]
        acc = np.asarray(p.accel.matrix) @ (R.T @ [plant["imu2_fx"][i], plant["imu2_fy"][i], 0])
        acc = acc + p.accel.bias
        mag = R.T @ b_link + np.asarray(p.mag.hard_iron_ut) * 1e-6
        for names, want in ((("gx", "gy", "gz"), gyro), (("ax", "ay", "az"), acc),
                            (("mx", "my", "mz"), mag)):
            np.testing.assert_allclose([got[f"imu2_{c}"][i] for c in names], want,
                                       rtol=1e-9, atol=1e-12)
        assert got["imu2_temp"][i] == pytest.approx(temp)


def test_an_imu_built_again_from_kept_constants_is_the_one_built_afresh(monkeypatch):
    """The constants an IMU keeps by its parameters (a suite is built twice per run) give the
    same planar map as computing them; parameters changed in place after a build are new ones."""
    import bench.sensors.imu as imu_mod
    monkeypatch.setattr(imu_mod, "_CONSTANTS", {})
    p = ImuParams(link=2)
    fresh = Imu("imu2", p, seed=1)
    kept = Imu("imu2", p, seed=1)
    assert len(imu_mod._CONSTANTS) == 1
    for a, b in zip(fresh.frame_map(), kept.frame_map()):
        assert np.array_equal(a, b)
    p.mount_rpy_deg = (0.0, 0.0, 30.0)
    turned = Imu("imu2", p, seed=1)
    monkeypatch.setattr(imu_mod, "_CONSTANTS", {})
    again = Imu("imu2", p, seed=1)
    assert not np.array_equal(turned.frame_map()[0], fresh.frame_map()[0])
    for a, b in zip(turned.frame_map(), again.frame_map()):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError):   # a value out of range is refused, kept or not
        Imu("imu2", ImuParams(link=3))
