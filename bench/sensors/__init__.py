"""Sensor models: plant outputs (SI) -> raw counts, seeded and vectorised (docs/sensors.md)."""

from bench.sensors.calibration import (AccelCalibration, GyroTempCalibration,
                                       calibrate_accelerometer, fit_gyro_temperature,
                                       simulate_calibration, six_pose_calibration, SIX_POSES)
from bench.sensors.current_monitor import CurrentMonitor, CurrentMonitorParams
from bench.sensors.encoder import Encoder, EncoderParams
from bench.sensors.imu import AccelParams, GyroParams, Imu, ImuParams, MagParams, TempParams
from bench.sensors.ir_line import IrLineSensor, IrParams
from bench.sensors.potentiometer import Potentiometer, PotParams
from bench.sensors.scale import Scale
from bench.sensors.signals import ALL_SIGNALS, TARGET_GROUPS
from bench.sensors.suite import SensorSuite, SuiteParams, override, signal_units
from bench.sensors.vibration import ServoVibrationParams

__all__ = [
    "AccelCalibration", "AccelParams", "ALL_SIGNALS", "calibrate_accelerometer", "CurrentMonitor",
    "CurrentMonitorParams", "Encoder", "EncoderParams", "fit_gyro_temperature", "GyroParams",
    "GyroTempCalibration", "Imu", "ImuParams", "IrLineSensor", "IrParams", "MagParams",
    "override", "Potentiometer", "PotParams", "Scale", "SensorSuite", "ServoVibrationParams",
    "signal_units", "simulate_calibration", "SIX_POSES", "six_pose_calibration", "SuiteParams", "TARGET_GROUPS",
    "TempParams",
]
