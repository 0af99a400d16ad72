"""Sensor models: plant outputs (SI) -> raw counts, seeded and vectorised (docs/sensors.md).

The names below are loaded on first use (PEP 562): importing one model does not import the
suite. The signals' names are bench.signals (a table of its own: bench.faults reads it, and the
suite uses bench.faults).
"""

from __future__ import annotations

from bench.lazy import lazy_names

_WHERE = {
    "AccelCalibration": "calibration", "GyroTempCalibration": "calibration",
    "calibrate_accelerometer": "calibration", "fit_gyro_temperature": "calibration",
    "simulate_calibration": "calibration", "six_pose_calibration": "calibration",
    "SIX_POSES": "calibration",
    "CurrentMonitor": "current_monitor", "CurrentMonitorParams": "current_monitor",
    "Encoder": "encoder", "EncoderParams": "encoder",
    "AccelParams": "imu", "GyroParams": "imu", "Imu": "imu", "ImuParams": "imu",
    "MagParams": "imu", "TempParams": "imu",
    "IrLineSensor": "ir_line", "IrParams": "ir_line",
    "Potentiometer": "potentiometer", "PotParams": "potentiometer",
    "Scale": "scale",
    "SensorSuite": "suite", "SuiteParams": "suite", "override": "suite", "signal_units": "suite",
    "ServoVibrationParams": "vibration",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
