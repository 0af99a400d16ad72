"""Pivot potentiometer: absolute θ1 (ROBOT.md §7; thesis §5.1.1).

12-bit ADC, 0.065°/bit: 4096 × 0.065° = 266.24° electrical range. The offset is a parameter; by
default mid-scale (2048) is θ1 = 0 (hanging straight down), so θ1 spans [-133.12°, +133.06°] and
the reading saturates beyond. The thesis filters "high-frequency noise" with a 15th-order 8 Hz
low-pass on the firmware side; the bench makes the noise (gaussian, LSB level) and optionally a
mains-hum tone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bench.sensors.base import Plant, SensorModel, plant_value, spawn_generators
from bench.sensors.ranges import check
from bench.sensors.scale import Scale
from bench.signals import POT


@dataclass
class PotParams:
    """The shoulder's potentiometer and its ADC."""

    bits: int = 12
    deg_per_bit: float = 0.065
    zero_counts: int = 2048  # reading at θ1 = 0
    sign: int = 1
    noise_lsb: float = 1.5  # σ of the wideband noise, in LSB (assumed; "some HF noise", §5.1.1)
    hum_lsb: float = 0.0  # amplitude of an optional interference tone, LSB
    hum_hz: float = 50.0


class Potentiometer(SensorModel):
    def __init__(self, params: PotParams | None = None, seed=0):
        self.p = params or PotParams()
        check(self.p, ("pot",))
        self.lsb = np.radians(self.p.deg_per_bit)
        self.scales = {POT: Scale.unsigned(self.p.bits, self.p.sign * self.lsb, "rad",
                                           zero=self.p.zero_counts)}
        (self._rng,) = spawn_generators(seed, 1)

    def clean(self, plant: Plant, t: np.ndarray) -> dict[str, np.ndarray]:
        theta1 = plant_value(plant, "theta1", len(t))
        hum = self.p.hum_lsb * self.lsb * np.sin(2 * np.pi * self.p.hum_hz * t)
        return {POT: theta1 + self.p.sign * hum}

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        theta1 = float(plant["theta1"])
        if self.p.hum_lsb == 0.0:
            return [theta1]
        hum = self.p.hum_lsb * self.lsb * math.sin(2 * math.pi * self.p.hum_hz * t)
        return [theta1 + self.p.sign * hum]

    def noise(self, t: np.ndarray) -> dict[str, np.ndarray]:
        return {POT: self._rng.standard_normal(len(t)) * self.p.noise_lsb * self.lsb}
