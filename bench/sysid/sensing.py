"""The sensor facts sysid needs, taken from the bench's sensor models (bench/sensors/).

Counts <-> SI conversions and simulated measurements both go through bench.sensors (their
Scale objects are the single source of truth for every signal's scale); this module only picks
the default models and adds the noise levels the fits weight residuals by.
"""

from __future__ import annotations

import math

import numpy as np

from bench.sensors import CurrentMonitor, Encoder, Potentiometer
from bench.sensors.signals import CURRENT, ENCODER, POT

_POT = Potentiometer()
_ENC = Encoder()
_CUR = CurrentMonitor()

POT_COLUMN, ENC_COLUMN, CURRENT_COLUMN = POT, ENCODER, CURRENT
POT_RAD_PER_COUNT = abs(_POT.scales[POT].lsb)
ENC_RAD_PER_COUNT = abs(_ENC.scales[ENCODER].lsb)
CURRENT_A_PER_COUNT = abs(_CUR.scales[CURRENT].lsb)
POT_NOISE_COUNTS = _POT.p.noise_lsb
POT_RANGE_RAD = max(abs(v) for v in _POT.scales[POT].si_range)   # electrical range, ±133°


def pot_counts_to_rad(counts: np.ndarray) -> np.ndarray:
    return np.asarray(_POT.scales[POT].to_si(np.asarray(counts, dtype=float)), dtype=float)


def enc_counts_to_rad(counts: np.ndarray) -> np.ndarray:
    """Encoder counts are relative; a log is taken as zeroed at theta2 = 0 (links aligned)."""
    return np.asarray(_ENC.scales[ENCODER].to_si(np.asarray(counts, dtype=float)), dtype=float)


def current_counts_to_amps(counts: np.ndarray) -> np.ndarray:
    return np.asarray(_CUR.scales[CURRENT].to_si(np.asarray(counts, dtype=float)), dtype=float)


def _times(n: int, rate: float) -> np.ndarray:
    return np.arange(n) / rate


def measure_pot(theta1: np.ndarray, seed: int, rate: float = 100.0) -> np.ndarray:
    theta1 = np.asarray(theta1, dtype=float)
    return Potentiometer(seed=seed).measure({"theta1": theta1}, _times(len(theta1), rate))[POT]


def measure_encoder(theta2: np.ndarray, rate: float = 100.0) -> np.ndarray:
    theta2 = np.asarray(theta2, dtype=float)
    return Encoder().measure({"theta2": theta2}, _times(len(theta2), rate))[ENCODER]


def measure_current(current: np.ndarray, seed: int, rate: float = 100.0) -> np.ndarray:
    current = np.asarray(current, dtype=float)
    return CurrentMonitor(seed=seed).measure({"motor_current": current},
                                             _times(len(current), rate))[CURRENT]


def pot_sigma_rad() -> float:
    """Standard deviation of one pot reading about the true angle (noise plus quantisation)."""
    return math.sqrt(_POT.p.noise_lsb ** 2 + 1 / 12) * POT_RAD_PER_COUNT


def enc_sigma_rad() -> float:
    return math.sqrt(1 / 12) * ENC_RAD_PER_COUNT


def current_sigma_a() -> float:
    return math.sqrt(_CUR.p.noise_lsb ** 2 + 1 / 12) * CURRENT_A_PER_COUNT
