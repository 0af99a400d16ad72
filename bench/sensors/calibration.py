"""Calibration routines the thesis describes (§5.1.1), for the firmware side and for sysid.

- Accelerometer, 12 parameters: readings y = M f + b from static poses with known specific force
  f (six poses: each axis up and down, |f| = g); least squares for the 3x3 M and the bias b.
  The firmware applies f = M⁻¹ (y - b).
- Gyroscope: static rates logged while the temperature is varied; a straight line per axis,
  bias(T) = bias_0C + slope T (the intercept is the 0 °C bias).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

G0 = 9.80665

# Specific force seen by the accelerometer when the named sensor axis points up.
SIX_POSES = {
    "+x": (G0, 0.0, 0.0), "-x": (-G0, 0.0, 0.0),
    "+y": (0.0, G0, 0.0), "-y": (0.0, -G0, 0.0),
    "+z": (0.0, 0.0, G0), "-z": (0.0, 0.0, -G0),
}


@dataclass(frozen=True)
class AccelCalibration:
    matrix: np.ndarray  # M (3x3): scale on the diagonal, misalignment / cross-axis off it
    bias: np.ndarray  # b (3,), m/s²

    @property
    def correction(self) -> np.ndarray:
        """M⁻¹: the matrix the firmware applies to (y - b)."""
        return np.linalg.inv(self.matrix)

    def correct(self, readings) -> np.ndarray:
        y = np.atleast_2d(np.asarray(readings, float))
        return (y - self.bias) @ self.correction.T


def calibrate_accelerometer(readings, specific_force) -> AccelCalibration:
    """Least-squares M, b from rows of readings (m/s²) and the known specific force of each row."""
    y = np.atleast_2d(np.asarray(readings, float))
    f = np.atleast_2d(np.asarray(specific_force, float))
    if y.shape != f.shape or y.shape[1:] != (3,):
        raise ValueError(f"readings {y.shape} and specific forces {f.shape} must both be (n, 3)")
    a = np.hstack([f, np.ones((len(f), 1))])
    if np.linalg.matrix_rank(a) < 4:
        raise ValueError("the poses do not determine the 12 parameters (need 4 non-coplanar "
                         "specific-force directions; the six-pose set gives them)")
    sol, *_ = np.linalg.lstsq(a, y, rcond=None)
    return AccelCalibration(matrix=sol[:3].T.copy(), bias=sol[3].copy())


def six_pose_calibration(readings: Mapping[str, object]) -> AccelCalibration:
    """The thesis's six-pose method: readings per pose ('+x', '-x', ..., '-z'), (n, 3) or (3,)."""
    missing = sorted(set(SIX_POSES) - set(readings))
    if missing:
        raise ValueError(f"six-pose calibration needs readings for poses {', '.join(missing)}")
    ys, fs = [], []
    for pose, f in SIX_POSES.items():
        y = np.atleast_2d(np.asarray(readings[pose], float))
        ys.append(y)
        fs.append(np.tile(f, (len(y), 1)))
    return calibrate_accelerometer(np.vstack(ys), np.vstack(fs))


@dataclass(frozen=True)
class GyroTempCalibration:
    bias_0c: np.ndarray  # (3,), rad/s
    slope: np.ndarray  # (3,), rad/s per °C

    def bias(self, temp_c) -> np.ndarray:
        t = np.atleast_1d(np.asarray(temp_c, float))[:, None]
        return self.bias_0c + self.slope * t

    def correct(self, rates, temp_c) -> np.ndarray:
        return np.atleast_2d(np.asarray(rates, float)) - self.bias(temp_c)


def fit_gyro_temperature(temp_c, rates) -> GyroTempCalibration:
    """Straight-line fit of static gyro rates (n, 3) against temperature (n,) per axis."""
    temp_c = np.asarray(temp_c, float)
    rates = np.atleast_2d(np.asarray(rates, float))
    if rates.shape != (len(temp_c), 3):
        raise ValueError(f"rates must be (n, 3) for n = {len(temp_c)} temperatures, got {rates.shape}")
    if np.ptp(temp_c) == 0:
        raise ValueError("the temperature must vary to fit a slope (heat the sensor, thesis §5.1.1)")
    coef = np.polyfit(temp_c, rates, 1)  # rows: slope, intercept
    return GyroTempCalibration(bias_0c=coef[1].copy(), slope=coef[0].copy())


def simulate_calibration(imu, accel_seconds: float = 60.0, gyro_seconds: float = 600.0,
                         rate_hz: float = 100.0, heat_c: float = 25.0, t0: float = 0.0) -> dict:
    """Run the thesis's two procedures on a simulated IMU (bench.sensors.Imu), through its counts.

    Six static poses of `accel_seconds` each, then `gyro_seconds` at rest while a heat gun warms
    the sensor by up to `heat_c` above ambient and it cools again. Returns what the firmware needs
    (SI): accel matrix M, bias b and correction M⁻¹; gyro bias_0c and slope per axis.
    """
    acc = imu.names["accel"]
    gyro = imu.names["gyro"]
    temp_name = imu.names["temp"][0]
    n = int(round(accel_seconds * rate_hz))
    ambient = imu.p.temp.ambient_c
    readings = {}
    t = t0
    for pose, f in SIX_POSES.items():
        times = t + np.arange(n) / rate_hz
        counts = imu.measure_sensor_frame(np.tile(f, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)),
                                          ambient, times)
        readings[pose] = np.stack([imu.scales[s].to_si(counts[s]) for s in acc], axis=1)
        t = times[-1] + 1 / rate_hz
    accel = six_pose_calibration(readings)
    m = int(round(gyro_seconds * rate_hz))
    times = t + np.arange(m) / rate_hz
    temp = ambient + heat_c * 0.5 * (1 - np.cos(2 * np.pi * (times - t) / gyro_seconds))
    counts = imu.measure_sensor_frame(np.tile(SIX_POSES["+z"], (m, 1)), np.zeros((m, 3)),
                                      np.zeros((m, 3)), temp, times)
    rates = np.stack([imu.scales[s].to_si(counts[s]) for s in gyro], axis=1)
    gyro_cal = fit_gyro_temperature(imu.scales[temp_name].to_si(counts[temp_name]), rates)
    return {
        "accel": {"matrix": accel.matrix.tolist(), "bias": accel.bias.tolist(),
                  "correction": accel.correction.tolist()},
        "gyro": {"bias_0c": gyro_cal.bias_0c.tolist(), "slope": gyro_cal.slope.tolist()},
    }
