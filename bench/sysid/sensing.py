"""The sensor facts sysid needs, taken from the bench's sensor suite (bench/sensors/).

Simulated measurements go through `SensorSuite.measure`, the same route the HIL loop uses from
plant outputs to raw counts; counts <-> SI go through the suite's Scale objects (the single source
of truth for every signal's scale). This module only adds the noise levels the fits weight
residuals by and the register ranges the log reader checks counts against.
"""

from __future__ import annotations

import math

import numpy as np

from bench.sensors import SensorSuite
from bench.signals import CURRENT, ENCODER, POT
from bench.sensors.suite import PLANT_OUTPUTS

_SUITE = SensorSuite()
SCALES = _SUITE.scales

POT_COLUMN, ENC_COLUMN, CURRENT_COLUMN = POT, ENCODER, CURRENT
POT_RAD_PER_COUNT = abs(SCALES[POT].lsb)
ENC_RAD_PER_COUNT = abs(SCALES[ENCODER].lsb)
CURRENT_A_PER_COUNT = abs(SCALES[CURRENT].lsb)
POT_NOISE_COUNTS = _SUITE.pot.p.noise_lsb
POT_RANGE_RAD = max(abs(v) for v in SCALES[POT].si_range)   # electrical range, ±133°

# What the plant must output for the suite to make a frame: the sysid runs ask for these.
SUITE_INPUTS = PLANT_OUTPUTS


def register_range(signal: str) -> tuple[int, int]:
    """The counts a signal's register can hold (pot 0..4095, encoder int32, ...)."""
    sc = SCALES[signal]
    return sc.lo, sc.hi


def pot_counts_to_rad(counts: np.ndarray) -> np.ndarray:
    return np.asarray(SCALES[POT].to_si(np.asarray(counts, dtype=float)), dtype=float)


def enc_counts_to_rad(counts: np.ndarray) -> np.ndarray:
    """Encoder counts are relative; a log is taken as zeroed at theta2 = 0 (links aligned)."""
    return np.asarray(SCALES[ENCODER].to_si(np.asarray(counts, dtype=float)), dtype=float)


def current_counts_to_amps(counts: np.ndarray) -> np.ndarray:
    return np.asarray(SCALES[CURRENT].to_si(np.asarray(counts, dtype=float)), dtype=float)


def measure(outputs: dict[str, np.ndarray], t: np.ndarray, seed: int,
            signals: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Raw counts of ``signals`` for plant outputs sampled at times ``t``, through a seeded
    SensorSuite (quantisation, noise, saturation exactly as the loop's sensor frames).

    ``outputs`` maps plant output names to arrays on ``t``; outputs the suite reads but the
    experiment did not simulate (e.g. the IMUs of a single-link release) are taken as zero.
    """
    t = np.asarray(t, dtype=float)
    plant = {n: np.asarray(outputs.get(n, np.zeros(len(t))), dtype=float) for n in SUITE_INPUTS}
    counts = SensorSuite(seed=seed).measure(plant, t)
    return {s: counts[s] for s in signals}


def pot_sigma_rad() -> float:
    """Standard deviation of one pot reading about the true angle (noise plus quantisation)."""
    return math.sqrt(_SUITE.pot.p.noise_lsb ** 2 + 1 / 12) * POT_RAD_PER_COUNT


def enc_sigma_rad() -> float:
    return math.sqrt(1 / 12) * ENC_RAD_PER_COUNT


def current_sigma_a() -> float:
    return math.sqrt(_SUITE.current.p.noise_lsb ** 2 + 1 / 12) * CURRENT_A_PER_COUNT
