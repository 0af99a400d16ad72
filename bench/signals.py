"""Names of the sensor signals on the wire, and the fault targets that group them.

The names are the sensor-frame signal names agreed with protocols/ (docs/CONTRACTS.md, "Sensors").
Rename here only, together with the protocol's DBC.
"""

from __future__ import annotations

IMUS = ("imu1", "imu2")
IMU_PARTS = {
    "gyro": ("gx", "gy", "gz"),
    "accel": ("ax", "ay", "az"),
    "mag": ("mx", "my", "mz"),
    "temp": ("temp",),
}

ENCODER = "enc_counts"
POT = "pot_adc"
IR = "ir_adc"
CURRENT = "motor_current_adc"


def imu_signals(imu: str, part: str | None = None) -> tuple[str, ...]:
    parts = [part] if part else list(IMU_PARTS)
    return tuple(f"{imu}_{ch}" for p in parts for ch in IMU_PARTS[p])


ALL_SIGNALS: tuple[str, ...] = (
    *imu_signals("imu1"),
    *imu_signals("imu2"),
    ENCODER,
    POT,
    IR,
    CURRENT,
)

# Fault targets: a sensor, a part of an IMU, or a single signal.
TARGET_GROUPS: dict[str, tuple[str, ...]] = {
    **{imu: imu_signals(imu) for imu in IMUS},
    **{f"{imu}.{part}": imu_signals(imu, part) for imu in IMUS for part in IMU_PARTS},
    "encoder": (ENCODER,),
    "pot": (POT,),
    "ir": (IR,),
    "current": (CURRENT,),
    **{s: (s,) for s in ALL_SIGNALS},
}

# SI unit of each signal once converted (Scale.to_si): what a fault's `value` / `magnitude` is in.
PART_UNITS = {"gyro": "rad/s", "accel": "m/s^2", "mag": "T", "temp": "degC"}
SIGNAL_UNITS: dict[str, str] = {
    **{s: PART_UNITS[part] for imu in IMUS for part in IMU_PARTS for s in imu_signals(imu, part)},
    ENCODER: "rad",  # θ2 relative to the encoder's zero
    POT: "rad",  # θ1
    IR: "V",  # at the ADC
    CURRENT: "A",
}
