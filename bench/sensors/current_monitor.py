"""Motor current monitor: the ESCON 50/5's analog output read by the MCU's ADC (ROBOT.md §5).

ESCON Module 50/5 Hardware Reference §2.1: analog outputs 12-bit, -4..+4 V; 5 A / 15 A.
Chain (assumed configuration, documented in docs/sensors.md): ESCON analog output 1 set to
"actual current averaged", ±4 V (the module's output range) for ±15 A (its peak current);
a level shifter maps ±4 V onto the 0..3.3 V ADC input (mid-scale 1.65 V, gain 1.65/4);
12-bit ADC. Net: 2048 counts at 0 A, ≈ 7.32 mA per count, saturating at ±15 A.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.sensors.base import Plant, SensorModel, plant_value, spawn_generators
from bench.sensors.ranges import check
from bench.sensors.scale import Scale
from bench.signals import CURRENT


@dataclass
class CurrentMonitorParams:
    """The motor controller's current monitor output and its ADC."""

    amps_full_scale: float = 15.0  # current at +full-scale output voltage
    volts_full_scale: float = 4.0  # ESCON 50/5 analog output range ±4 V
    adc_mid_v: float = 1.65  # level-shifter output at 0 V in
    adc_gain: float = 1.65 / 4.0  # level-shifter gain
    adc_vref: float = 3.3
    adc_bits: int = 12
    noise_lsb: float = 1.0  # σ, LSB (assumed)

    def scale(self) -> Scale:
        v_per_count = self.adc_vref / (1 << self.adc_bits)
        amps_per_volt_at_adc = self.amps_full_scale / (self.volts_full_scale * self.adc_gain)
        return Scale.unsigned(self.adc_bits, v_per_count * amps_per_volt_at_adc, "A",
                              zero=int(round(self.adc_mid_v / v_per_count)))


class CurrentMonitor(SensorModel):
    def __init__(self, params: CurrentMonitorParams | None = None, seed=0):
        self.p = params or CurrentMonitorParams()
        check(self.p, ("current",))
        self.scales = {CURRENT: self.p.scale()}
        (self._rng,) = spawn_generators(seed, 1)

    def clean(self, plant: Plant, t: np.ndarray) -> dict[str, np.ndarray]:
        amps = plant_value(plant, "motor_current", len(t))
        # The ESCON's own output saturates at ±volts_full_scale, i.e. ±amps_full_scale.
        return {CURRENT: np.clip(amps, -self.p.amps_full_scale, self.p.amps_full_scale)}

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        top = self.p.amps_full_scale
        amps = float(plant["motor_current"])
        amps = -top if -top > amps else amps  # max(amps, -top), min(amps, top): NaN stays NaN,
        return [top if top < amps else amps]  # as in np.clip

    def noise(self, t: np.ndarray) -> dict[str, np.ndarray]:
        return {CURRENT: self._rng.standard_normal(len(t)) * self.p.noise_lsb
                * abs(self.scales[CURRENT].lsb)}
