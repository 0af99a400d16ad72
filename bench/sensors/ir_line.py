"""IR line sensor on the free gripper (ROBOT.md §7; thesis §5.2, §4.1).

An IR LED on one jaw arm and a phototransistor on the other: the beam crosses the jaw opening,
perpendicular to the line, `beam_height` above the jaw centre (the seat on the half-pulleys),
i.e. nearer the opening, where the thesis finally mounted it. The conductor (a disc of diameter
38.6 mm in the beam's cross-section) blocks the part of the beam's aperture it overlaps, and the
ADC level falls from `v_clear` towards `v_blocked`. When the jaws close past `align_full_below`
the arms' faces turn away from each other and the light is lost by `align_lost_at` (assumed).
The beam is taken along the same axis as line_dist (gripper tilt ignored). An obstacle hanging
under the line (a vibration damper) blocks the beam as well, if its geometry is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bench.sensors.base import Plant, SensorModel, plant_value, spawn_generators
from bench.sensors.ranges import check
from bench.sensors.scale import Scale
from bench.signals import IR


@dataclass
class IrParams:
    """The IR line sensor in gripper A's jaw."""

    # m above the jaw centre (towards the line when approaching). §5.2: mounted in the jaw slot the
    # sensor triggered the gripper too late, so it was moved up, above the half-pulleys: between
    # the seat (0) and the jaw mouth (jaw_opening/2 = 54 mm); assumed 45 mm.
    beam_height: float = 0.045
    beam_width: float = 0.004  # m, effective aperture of LED + phototransistor
    conductor_diameter: float = 0.0386  # Bull conductor (ROBOT.md §1)
    v_clear: float = 2.8  # V at the ADC with the beam clear
    v_blocked: float = 0.3  # V with the beam fully blocked (dark current + ambient)
    # The jaws closed on the conductor stop at gripper_pos = 1 - d_line/jaw_opening ≈ 0.64 (plant).
    align_full_below: float = 0.3  # gripper_pos up to which the pair is aligned
    align_lost_at: float = 0.6  # gripper_pos at which no LED light reaches the phototransistor
    noise_v: float = 0.012  # σ of the ambient/electrical noise, V (assumed)
    flicker_v: float = 0.0  # amplitude of ambient-light flicker (e.g. lamps at 100 Hz), V
    flicker_hz: float = 100.0
    adc_vref: float = 3.3
    adc_bits: int = 12
    # An obstacle hanging under the line (e.g. a Stockbridge damper) blocks the beam too: from the
    # line axis down to obstacle_height, over obstacle_length centred at obstacle_x along the line
    # (the plant's obstacle_* parameters; obstacle_length 0 = none). Needs the plant's line_along.
    obstacle_x: float = 0.0
    obstacle_length: float = 0.0
    obstacle_height: float = 0.0


def blocked_fraction(p: IrParams, line_dist) -> np.ndarray:
    """Fraction of the beam's aperture covered by the conductor (0 clear .. 1 blocked)."""
    d = np.asarray(line_dist, float) - p.beam_height  # conductor centre relative to the beam axis
    r, w = p.conductor_diameter / 2, p.beam_width / 2
    overlap = np.minimum(d + r, w) - np.maximum(d - r, -w)
    return np.clip(overlap / (2 * w), 0.0, 1.0)


def obstacle_fraction(p: IrParams, line_dist, line_along) -> np.ndarray:
    """Fraction of the beam's aperture covered by the obstacle (0 where there is none)."""
    depth = np.asarray(line_dist, float) - p.beam_height  # beam axis below the line axis
    w = p.beam_width / 2
    overlap = np.minimum(depth + w, p.obstacle_height) - np.maximum(depth - w, 0.0)
    beside = np.abs(np.asarray(line_along, float) - p.obstacle_x) <= p.obstacle_length / 2
    return np.clip(overlap / (2 * w), 0.0, 1.0) * beside


def _clip01(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x  # NaN stays NaN, as np.clip


def alignment(p: IrParams, gripper_pos) -> np.ndarray:
    g = np.asarray(gripper_pos, float)
    return np.clip((p.align_lost_at - g) / (p.align_lost_at - p.align_full_below), 0.0, 1.0)


class IrLineSensor(SensorModel):
    def __init__(self, params: IrParams | None = None, seed=0):
        self.p = params or IrParams()
        check(self.p, ("ir",))
        self.scales = {IR: Scale.unsigned(self.p.adc_bits, self.p.adc_vref / (1 << self.p.adc_bits),
                                          "V")}
        (self._rng,) = spawn_generators(seed, 1)
        p = self.p
        # frame_inputs()' constants, each formed as the functions above form it
        self._beam = (p.beam_height, p.beam_width / 2, p.conductor_diameter / 2,
                      2 * (p.beam_width / 2))
        self._obstacle = (p.obstacle_height, p.obstacle_x, p.obstacle_length / 2)
        self._align = (p.align_lost_at, p.align_lost_at - p.align_full_below)
        self._volts = (p.v_blocked, p.v_clear - p.v_blocked)
        self._flicker = (p.flicker_v, 2 * math.pi * p.flicker_hz)

    def transmission(self, plant: Plant, t: np.ndarray) -> np.ndarray:
        n = len(t)
        dist = plant_value(plant, "line_dist", n)
        grip = plant_value(plant, "gripper_pos", n)
        clear = 1.0 - blocked_fraction(self.p, dist)
        if self.p.obstacle_length > 0:
            along = plant_value(plant, "line_along", n)
            clear = clear * (1.0 - obstacle_fraction(self.p, dist, along))
        return clear * alignment(self.p, grip)

    def clean(self, plant: Plant, t: np.ndarray) -> dict[str, np.ndarray]:
        p = self.p
        v = p.v_blocked + (p.v_clear - p.v_blocked) * self.transmission(plant, t)
        return {IR: v + p.flicker_v * np.sin(2 * np.pi * p.flicker_hz * t)}

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        """clean() for one sample in plain floats (the same formulas as the functions above)."""
        p = self.p
        height, w, r, width = self._beam
        d = float(plant["line_dist"]) - height
        # min(a, b) and max(a, b) written as `b if b < a else a`, `b if b > a else a`: the
        # same values (a NaN included) without the builtins' argument parsing
        a, b = d + r, d - r
        clear = 1.0 - _clip01(((w if w < a else a) - (-w if -w > b else b)) / width)
        if p.obstacle_length > 0:
            top, x0, half = self._obstacle
            a, b = d + w, d - w
            overlap = (top if top < a else a) - (0.0 if 0.0 > b else b)
            if abs(float(plant["line_along"]) - x0) <= half:
                clear = clear * (1.0 - _clip01(overlap / width))
        lost_at, ramp = self._align
        align = _clip01((lost_at - float(plant["gripper_pos"])) / ramp)
        v_blocked, v_range = self._volts
        v = v_blocked + v_range * (clear * align)
        flicker, omega = self._flicker
        if flicker != 0.0:
            v = v + flicker * math.sin(omega * t)
        return [v]

    def noise(self, t: np.ndarray) -> dict[str, np.ndarray]:
        return {IR: self._rng.standard_normal(len(t)) * self.p.noise_v}

    @property
    def blocked_counts(self) -> int:
        """The reading with the beam fully blocked (the level IR false positives drop to)."""
        return int(self.scales[IR].to_counts(self.p.v_blocked)[()])
