"""One IMU per link, at the link's COM (ROBOT.md §7; thesis §5.1, §5.1.1, §8.2).

The thesis used ST iNemo boards. The bench models the registers of a current LSM6-class
accelerometer + gyroscope (ST LSM6DSO datasheet: 16-bit output, sensitivities per full-scale
setting, 256 LSB/°C temperature) and an LIS3MDL-class magnetometer (ST LIS3MDL datasheet:
16-bit, 6842 LSB/gauss at ±4 gauss); the full-scale settings are parameters. Error models:

- gyro: w_s = R^T w_link + b(T) + white noise,   b(T) = b_0C + slope * T   (per axis, thesis §5.1.1)
- accel: a_s = M (R^T f_link + vibration) + b + white noise   (12 parameters: 3x3 M, 3 b)
- mag: m_s = S (R^T B_link) + hard-iron + white noise   (B the earth field, S soft iron)
- temperature: T_imu(t) = ambient + warm-up (1 - exp(-t/tau)), unless the plant sample carries
  `<imu>_temperature` (°C), which then wins (used for heat-gun style calibration runs).

R is the mounting rotation (sensor axes expressed in the link frame). The plant is planar: the
link-frame specific force is (fx, fy, 0) and the rate (0, 0, wz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bench.sensors.base import Plant, SensorModel, plant_value, spawn_generators
from bench.sensors.ranges import check
from bench.sensors.registers import (ACCEL_MG_PER_LSB, GYRO_MDPS_PER_LSB, MAG_LSB_PER_GAUSS,
                                     TEMP_LSB_PER_C, TEMP_ZERO_C)
from bench.sensors.scale import Scale
from bench.signals import imu_signals
from bench.sensors.vibration import (ServoVibrationParams, servo_holding, servo_vibration,
                                     unit_axis)

G0 = 9.80665  # m/s² per g (standard gravity, as the datasheets use)
GAUSS = 1e-4  # T per gauss


def _pick(table: dict, key, what: str):
    try:
        return table[key]
    except KeyError:
        raise ValueError(f"{what} must be one of {sorted(table)}, got {key!r}") from None


def rotation_rpy(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) Ry(pitch) Rx(roll): columns are the sensor axes in the link frame."""
    r, p, y = np.radians([roll_deg, pitch_deg, yaw_deg])
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@dataclass
class GyroParams:
    """An IMU's gyroscope (LSM6DSO class)."""

    full_scale_dps: int = 2000  # LSM6DSO FS_G setting; the swing reaches a few hundred dps
    noise_density_dps: float = 3.8e-3  # dps/√Hz, LSM6DSO rate noise density (typ.)
    bandwidth_hz: float = 50.0  # noise bandwidth of the output (ODR/2 at 100 Hz logging)
    # Bias linear in temperature (thesis §5.1.1, Fig 5.4 gives no numbers): illustrative values
    # inside the LSM6DSO's ±1 dps zero-rate level and ±0.01 dps/°C drift class.
    bias_0c_dps: tuple[float, float, float] = (0.45, -0.30, 0.60)
    bias_slope_dps_per_c: tuple[float, float, float] = (0.010, -0.007, 0.012)

    def bias(self, temp_c) -> np.ndarray:
        """Bias (rad/s), shape (n, 3), at temperatures temp_c (°C)."""
        t = np.atleast_1d(np.asarray(temp_c, dtype=float))[:, None]
        b = np.asarray(self.bias_0c_dps) + np.asarray(self.bias_slope_dps_per_c) * t
        return np.radians(b)

    @property
    def sigma(self) -> float:
        return float(np.radians(self.noise_density_dps) * np.sqrt(self.bandwidth_hz))

    def scale(self) -> Scale:
        mdps = _pick(GYRO_MDPS_PER_LSB, self.full_scale_dps, "gyro full_scale_dps")
        return Scale.signed(16, np.radians(mdps * 1e-3), "rad/s")


@dataclass
class AccelParams:
    """An IMU's accelerometer (LSM6DSO class)."""

    full_scale_g: int = 8  # LSM6DSO FS_XL; ±8 g leaves room for the catch impact
    noise_density_ug: float = 80.0  # µg/√Hz (LSM6DSO class, typ. 70-80)
    bandwidth_hz: float = 50.0
    # 12-parameter model (thesis §5.1.1): scale/misalignment matrix M and bias b (m/s²).
    # Illustrative: ~1 % scale error, ~0.5 % cross-axis coupling, ~10 mg zero-g offsets.
    matrix: tuple = ((1.012, 0.004, -0.006), (-0.003, 0.991, 0.005), (0.007, -0.002, 1.008))
    bias: tuple[float, float, float] = (0.08, -0.05, 0.12)

    @property
    def sigma(self) -> float:
        return float(self.noise_density_ug * 1e-6 * G0 * np.sqrt(self.bandwidth_hz))

    def scale(self) -> Scale:
        mg = _pick(ACCEL_MG_PER_LSB, self.full_scale_g, "accel full_scale_g")
        return Scale.signed(16, mg * 1e-3 * G0, "m/s^2")


@dataclass
class MagParams:
    """An IMU's magnetometer (LIS3MDL class)."""

    full_scale_gauss: int = 4  # LIS3MDL FS setting
    # Earth field at Cape Town (the thesis's site, inferred; IGRF ~2016): ~25.8 µT, incl. ~ -65°.
    field_ut: float = 25.8
    inclination_deg: float = -65.0  # positive = field points down (northern hemisphere)
    line_azimuth_deg: float = 0.0  # azimuth of the plant's +x (along the line) from magnetic north
    hard_iron_ut: tuple[float, float, float] = (4.0, -2.5, 6.0)
    soft_iron: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    noise_ut: float = 0.3  # σ per axis, LIS3MDL rms noise class at ±4 gauss

    def field_world(self) -> np.ndarray:
        """Earth field (T) in the plant frame: x along the line, y up, z out of the plane."""
        b = self.field_ut * 1e-6
        inc, az = np.radians(self.inclination_deg), np.radians(self.line_azimuth_deg)
        h = b * np.cos(inc)
        return np.array([h * np.cos(az), -b * np.sin(inc), -h * np.sin(az)])

    def scale(self) -> Scale:
        lsb_per_gauss = _pick(MAG_LSB_PER_GAUSS, self.full_scale_gauss, "mag full_scale_gauss")
        return Scale.signed(16, GAUSS / lsb_per_gauss, "T")


@dataclass
class TempParams:
    """An IMU's temperature sensor."""

    ambient_c: float = 20.0  # the plant's T_ambient default (293.15 K); set from it per run
    warmup_c: float = 5.0  # self-heating after power-up
    warmup_tau_s: float = 600.0
    offset_c: float = 0.0  # sensor error
    noise_c: float = 0.02

    def temperature(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.ambient_c + self.warmup_c * (1.0 - np.exp(-t / self.warmup_tau_s))

    def temperature_at(self, t: float) -> float:
        """temperature() of one time, in plain floats (the per-frame path)."""
        if self.warmup_c == 0.0:
            return self.ambient_c + 0.0
        return self.ambient_c + self.warmup_c * (1.0 - math.exp(-t / self.warmup_tau_s))

    def scale(self) -> Scale:
        return Scale.signed(16, 1.0 / TEMP_LSB_PER_C, "degC", si_zero=TEMP_ZERO_C)


@dataclass
class ImuParams:
    """One IMU: where it sits and its gyro, accelerometer, magnetometer and thermometer."""

    link: int = 1  # which link carries it (1 or 2); the IMU sits at that link's COM
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # sensor axes vs link frame
    # Fraction of the gripper servo's vibration reaching the IMU: 1.0 rigid; the default is for
    # the soft polyurethane mount (thesis §8.2: noise "largely removed", no figure given; 0.15
    # is the transmissibility of a ~3 Hz, ζ≈0.15 isolator at 9 Hz). Documented in docs/sensors.md.
    mount_damping: float = 0.15
    gyro: GyroParams = field(default_factory=GyroParams)
    accel: AccelParams = field(default_factory=AccelParams)
    mag: MagParams = field(default_factory=MagParams)
    temp: TempParams = field(default_factory=TempParams)


# An IMU's constants by its name and parameters (their repr: the dataclasses are mutable). A
# scenario's suite is built twice, when it is resolved (its ranges checked) and for its run, and
# a campaign's samples share their sensors: the second is built from the first's constants.
_CONSTANTS: dict[str, tuple] = {}
_CONSTANTS_KEPT = 256


class Imu(SensorModel):
    def __init__(self, name: str, params: ImuParams | None = None,
                 vibration: ServoVibrationParams | None = None, seed=0):
        self.name = name
        self.p = params or ImuParams()
        self.vib = vibration or ServoVibrationParams()
        key = f"{name}|{self.p!r}|{self.vib!r}"
        known = _CONSTANTS.get(key)
        if known is None:
            check(self.p, (name,))
            check(self.vib, ("vibration",))
        g, a, m, tp = (imu_signals(name, part) for part in ("gyro", "accel", "mag", "temp"))
        self.names = {"gyro": g, "accel": a, "mag": m, "temp": tp}
        self.scales = {
            **{s: self.p.gyro.scale() for s in g},
            **{s: self.p.accel.scale() for s in a},
            **{s: self.p.mag.scale() for s in m},
            tp[0]: self.p.temp.scale(),
        }
        (self._rng,) = spawn_generators(seed, 1)
        if known is None:
            if len(_CONSTANTS) >= _CONSTANTS_KEPT:
                _CONSTANTS.clear()
            known = _CONSTANTS[key] = self._constants()
        (self.R, self.M, self.S, self._sigma, self._field_world, self._vib_axis, self._C,
         self._W) = known
        self._temp_key = f"{name}_temperature"
        self._rate_keys = tuple(f"imu{self.p.link}_{q}" for q in ("wz", "fx", "fy"))
        # frame_inputs()' constants as plain floats (the vibration's amplitude with the mount's
        # share folded in, the same product servo_vibration() forms first)
        self._shake = float(self.p.mount_damping * self.vib.amplitude)
        self._temperature_at = self.p.temp.temperature_at

    def _constants(self) -> tuple:
        """(R, M, S, sigma, field_world, vib_axis, C, W) of the parameters, read-only."""
        self.R = rotation_rpy(*self.p.mount_rpy_deg)
        self.M = np.asarray(self.p.accel.matrix, dtype=float).reshape(3, 3)
        self.S = np.asarray(self.p.mag.soft_iron, dtype=float).reshape(3, 3)
        # One draw of 10 normals per sample (a row), scaled per channel: batch-independent.
        self._sigma = np.array([self.p.gyro.sigma] * 3 + [self.p.accel.sigma] * 3
                               + [self.p.mag.noise_ut * 1e-6] * 3 + [self.p.temp.noise_c])
        self._field_world = self.p.mag.field_world()
        self._vib_axis = unit_axis(self.vib)
        # The planar map is affine in Z = [wz, T, fx, fy, vib, sin phi, cos phi]: take its matrix
        # from the reference 3-D path itself (so the two cannot disagree), X = Z @ W + C.
        c = self._reference(np.zeros((1, 7)))[0]
        w = self._reference(np.eye(7)) - c
        out = (self.R, self.M, self.S, self._sigma, np.asarray(self._field_world), self._vib_axis,
               c, w)
        for a in out:
            a.setflags(write=False)
        return out

    def _reference(self, z: np.ndarray) -> np.ndarray:
        wz, temp, fx, fy, vib, s, c = z.T
        ex, ey, ez = np.eye(3)
        f_link = np.outer(fx, ex) + np.outer(fy, ey) + np.outer(vib, self._vib_axis)
        w_link = np.outer(wz, ez)
        # The field in the link frame: link x (proximal -> distal) = (sin phi, -cos phi, 0) and
        # y = z × x = (cos phi, sin phi, 0) in the plant frame, phi from the downward vertical.
        bw = self._field_world
        b_link = np.stack([s * bw[0] - c * bw[1], c * bw[0] + s * bw[1],
                           np.full_like(s, bw[2])], axis=1)
        d = self.clean_sensor_frame(f_link @ self.R, w_link @ self.R, b_link @ self.R, temp)
        return np.stack([d[n] for n in self.scales], axis=1)

    # -- the 3-D sensor model (also used directly for static calibration data) ---------------
    def clean_sensor_frame(self, f_sensor, w_sensor, b_sensor, temp_c) -> dict[str, np.ndarray]:
        """SI readings (no noise) from sensor-frame specific force, rate, field and temperature."""
        f_sensor, w_sensor, b_sensor = (np.atleast_2d(np.asarray(v, float))
                                        for v in (f_sensor, w_sensor, b_sensor))
        temp_c = np.atleast_1d(np.asarray(temp_c, float))
        gyro = w_sensor + self.p.gyro.bias(temp_c)
        accel = f_sensor @ self.M.T + np.asarray(self.p.accel.bias)
        mag = b_sensor @ self.S.T + np.asarray(self.p.mag.hard_iron_ut) * 1e-6
        out = {}
        for part, v in (("gyro", gyro), ("accel", accel), ("mag", mag)):
            for i, s in enumerate(self.names[part]):
                out[s] = v[:, i]
        out[self.names["temp"][0]] = temp_c + self.p.temp.offset_c
        return out

    def measure_sensor_frame(self, f_sensor, w_sensor, b_sensor, temp_c, t) -> dict:
        """Raw counts from sensor-frame quantities (calibration poses, 3-D motion)."""
        t = np.atleast_1d(np.asarray(t, float))
        si = self.clean_sensor_frame(f_sensor, w_sensor, b_sensor, temp_c)
        for name, v in self.noise(t).items():
            si[name] = si[name] + v
        return {n: self.scales[n].to_counts(si[n], n) for n in self.scales}

    # -- the planar plant mapping ----------------------------------------------------------
    def temperature(self, plant: Plant, t: np.ndarray) -> np.ndarray:
        key = f"{self.name}_temperature"
        if key in plant:
            return plant_value(plant, key, len(t))
        return self.p.temp.temperature(t)

    def clean_matrix(self, plant: Plant, t: np.ndarray) -> np.ndarray:
        n, k = len(t), self.p.link
        holding = servo_holding(self.vib, plant_value(plant, "gripper_pos", n, default=0.0),
                                plant_value(plant, "holding_b", n) if "holding_b" in plant else None)
        vib = servo_vibration(self.vib, t, holding, self.p.mount_damping)
        phi = plant_value(plant, "theta1", n)
        if k == 2:
            phi = phi + plant_value(plant, "theta2", n)
        z = np.column_stack([plant_value(plant, f"imu{k}_wz", n), self.temperature(plant, t),
                             plant_value(plant, f"imu{k}_fx", n),
                             plant_value(plant, f"imu{k}_fy", n), vib, np.sin(phi), np.cos(phi)])
        return z @ self._W + self._C

    def noise_matrix(self, t: np.ndarray) -> np.ndarray:
        return self._rng.standard_normal((len(t), len(self._sigma))) * self._sigma

    def frame_map(self) -> tuple[np.ndarray, np.ndarray]:
        return self._W, self._C

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        """Z = [wz, T, fx, fy, vib, sin phi, cos phi] of one sample (clean_matrix's, in floats)."""
        vib = self.vib
        holding = float(plant.get("gripper_pos", 0.0)) >= vib.hold_threshold
        if not holding and "holding_b" in plant:
            holding = float(plant["holding_b"]) > 0.5
        shake = self._shake * math.sin(vib.omega_rad_s * t + vib.phase_rad) if holding else 0.0
        phi = float(plant["theta1"])
        if self.p.link == 2:
            phi = phi + float(plant["theta2"])
        key = self._temp_key
        temp = float(plant[key]) if key in plant else self._temperature_at(t)
        wz, fx, fy = self._rate_keys
        return [float(plant[wz]), temp, float(plant[fx]), float(plant[fy]), shake,
                math.sin(phi), math.cos(phi)]
