"""The gripper servo's vibration while it holds the gripper closed (thesis §8.2, ROBOT.md §7).

FFT of the undamped IMU data: ~56.5 rad/s (9.0 Hz), RMS acceleration 1.6 m/s² with the IMU
rigidly mounted. The thesis then writes a = d ω² sin ωt with a = 1.6 and gets d = 0.5 mm, i.e. it
uses 1.6 as the *amplitude*; its text calls it RMS. Both readings are a parameter (`level_is_rms`);
the default follows the text (RMS, amplitude 1.6·√2 m/s², 0.71 mm motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ServoVibrationParams:
    """The servo's vibration the IMUs pick up."""

    omega_rad_s: float = 56.5
    level: float = 1.6  # m/s², rigid mount
    level_is_rms: bool = True  # False: `level` is the sinusoid's amplitude (thesis eq 8.1-8.2)
    axis_link: tuple[float, float, float] = (0.0, 1.0, 0.0)  # direction in the link frame (assumed)
    phase_rad: float = 0.0
    # The servo holds (and vibrates) when gripper B holds the line (the plant's `holding_b`; its
    # gripper_pos then stops at 1 - d_line/jaw_opening ≈ 0.64) or is closed on nothing.
    hold_threshold: float = 0.95  # gripper_pos at or above which the servo is holding closed

    @property
    def amplitude(self) -> float:
        return self.level * np.sqrt(2.0) if self.level_is_rms else self.level


def servo_holding(p: ServoVibrationParams, gripper_pos, holding_b=None) -> np.ndarray:
    """Whether the gripper servo is holding the gripper closed (so vibrating), per sample."""
    holding = np.asarray(gripper_pos, float) >= p.hold_threshold
    if holding_b is not None:
        holding = holding | (np.asarray(holding_b, float) > 0.5)
    return holding


def unit_axis(p: ServoVibrationParams) -> np.ndarray:
    axis = np.asarray(p.axis_link, float)
    return axis / np.linalg.norm(axis)  # not zero: bench.sensors.ranges' rule


def servo_vibration(p: ServoVibrationParams, t, holding, mount_damping: float) -> np.ndarray:
    """Vibration acceleration (m/s²) along unit_axis(p), shape (n,); zero while not holding."""
    t = np.asarray(t, float)
    return mount_damping * p.amplitude * np.sin(p.omega_rad_s * t + p.phase_rad) * holding
