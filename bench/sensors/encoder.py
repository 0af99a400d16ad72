"""Elbow encoder: relative θ2 (ROBOT.md §7; thesis §5.1.1).

500 lines/rev, two channels, both edges of both channels counted (4× quadrature decoding):
2000 counts/rev = 0.18°/count at the joint; noise-free. The count lives in a signed 32-bit
register (an STM32 timer in encoder mode, extended in software) and wraps like one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.sensors.base import Plant, SensorModel, plant_value
from bench.sensors.ranges import check
from bench.sensors.scale import Scale
from bench.signals import ENCODER


@dataclass
class EncoderParams:
    """The elbow's incremental encoder."""

    lines_per_rev: int = 500
    decoding: int = 4  # edges counted per line (4 = both edges of both channels)
    gear_ratio: float = 1.0  # encoder revolutions per joint revolution (0.18° is at the joint)
    sign: int = 1
    zero_angle: float = 0.0  # θ2 (rad) at which the count is 0
    # The incremental count starts at power-up: True latches the first sample's θ2 as the zero
    # (count 0 at the first measure() after construction or reset()), ignoring zero_angle.
    zero_at_first: bool = False
    bits: int = 32

    @property
    def counts_per_rev(self) -> float:
        return self.lines_per_rev * self.decoding * self.gear_ratio

    @property
    def resolution_rad(self) -> float:
        return 2 * np.pi / self.counts_per_rev


class Encoder(SensorModel):
    def __init__(self, params: EncoderParams | None = None, seed=0):
        self.p = params or EncoderParams()
        check(self.p, ("encoder",))  # before a zero count per revolution divides
        self.scales = {ENCODER: Scale.signed(self.p.bits, self.p.sign * self.p.resolution_rad,
                                             "rad", wrap=True)}
        self.reset()

    def reset(self) -> None:
        self._zero = None if self.p.zero_at_first else self.p.zero_angle

    def clean(self, plant: Plant, t: np.ndarray) -> dict[str, np.ndarray]:
        theta2 = plant_value(plant, "theta2", len(t))
        if self._zero is None:
            self._zero = float(theta2[0])
        return {ENCODER: theta2 - self._zero}

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        theta2 = float(plant["theta2"])
        if self._zero is None:
            self._zero = theta2
        return [theta2 - self._zero]

    def to_angle(self, counts) -> np.ndarray:
        """θ2 (rad) from counts, adding back the zero angle (if latched or given)."""
        return self.scales[ENCODER].to_si(counts) + (self._zero or 0.0)
