"""Encoder and potentiometer reproduce the thesis's specs (ROBOT.md §7, thesis §5.1.1)."""

import numpy as np
import pytest

from bench.sensors import Encoder, EncoderParams, Potentiometer, PotParams
from bench.signals import ENCODER, POT

DEG = np.pi / 180


def enc_counts(theta2, **params):
    enc = Encoder(EncoderParams(**params))
    theta2 = np.atleast_1d(theta2)
    return enc, enc.measure({"theta2": theta2}, np.zeros(len(theta2)))[ENCODER]


def test_encoder_resolution_is_0_18_degrees_per_count():
    enc, _ = enc_counts(0.0)
    assert enc.scales[ENCODER].to_si(1) - enc.scales[ENCODER].to_si(0) == pytest.approx(0.18 * DEG)
    # A fine sweep over one revolution: 2000 distinct counts, steps of exactly one count.
    theta = np.linspace(0, 2 * np.pi, 200_001)
    _, c = enc_counts(theta)
    assert c[-1] - c[0] == 2000
    assert set(np.diff(c)) == {0, 1}
    # Each count covers 0.18°: the reading is within half a count of the truth, noise-free.
    err = enc.scales[ENCODER].to_si(c) - theta
    assert np.max(np.abs(err)) <= 0.09 * DEG + 1e-12


def test_encoder_is_relative_to_its_zero_and_noise_free():
    _, c = enc_counts(np.full(1000, 10 * DEG), zero_angle=4 * DEG)
    assert np.all(c == round(6 / 0.18))  # 6° from the zero, no noise at all
    enc = Encoder(EncoderParams(zero_at_first=True))
    first = enc.measure({"theta2": 1.0}, 0.0)[ENCODER]
    later = enc.measure({"theta2": 1.0 + 0.9 * DEG}, 0.01)[ENCODER]
    assert first[0] == 0 and later[0] == 5
    assert enc.to_angle(later)[0] == pytest.approx(1.0 + 0.9 * DEG)
    _, neg = enc_counts(-0.9 * DEG, sign=-1)
    assert neg[0] == 5


def test_encoder_count_wraps_as_signed_32_bit():
    lsb = 0.18 * DEG
    top = 2**31 - 1
    _, c = enc_counts(np.array([top, top + 1, top + 2]) * lsb)
    assert list(c) == [top, -(2**31), -(2**31) + 1]
    _, c = enc_counts(np.array([-(2**31), -(2**31) - 1]) * lsb)
    assert list(c) == [-(2**31), top]


def quiet_pot(**params):
    return Potentiometer(PotParams(noise_lsb=0.0, **params), seed=0)


def test_pot_resolution_is_0_065_degrees_per_bit_mid_scale_at_zero():
    pot = quiet_pot()
    sc = pot.scales[POT]
    assert sc.to_si(2049) - sc.to_si(2048) == pytest.approx(0.065 * DEG)
    assert pot.measure({"theta1": 0.0}, 0.0)[POT][0] == 2048
    theta = np.linspace(-100, 100, 40_001) * DEG
    c = pot.measure({"theta1": theta}, np.zeros(len(theta)))[POT]
    assert set(np.diff(c)) == {0, 1}
    assert c[-1] - c[0] == pytest.approx(200 / 0.065, abs=1)
    assert np.max(np.abs(sc.to_si(c) - theta)) <= 0.0325 * DEG + 1e-12


def test_pot_range_266_degrees_and_saturation_at_the_ends():
    pot = quiet_pot()
    lo, hi = pot.scales[POT].si_range
    assert (hi - lo) / DEG == pytest.approx(4095 * 0.065)
    assert lo / DEG == pytest.approx(-2048 * 0.065) and hi / DEG == pytest.approx(2047 * 0.065)
    theta = np.array([-180, -133.2, -133.0, 0, 133.0, 133.1, 180]) * DEG
    c = pot.measure({"theta1": theta}, np.zeros(len(theta)))[POT]
    assert c[0] == 0 and c[1] == 0 and c[2] > 0
    assert c[-1] == 4095 and c[-2] == 4095 and c[-3] < 4095


def test_pot_noise_is_lsb_level_gaussian():
    pot = Potentiometer(PotParams(noise_lsb=1.5), seed=3)
    theta = np.full(20_000, 0.3)
    c = pot.measure({"theta1": theta}, np.arange(20_000) * 0.01)[POT]
    assert np.std(c) == pytest.approx(np.hypot(1.5, np.sqrt(1 / 12)), rel=0.05)
    assert np.mean(pot.scales[POT].to_si(c)) == pytest.approx(0.3, abs=0.02 * 0.065 * DEG)


def test_pot_hum_adds_a_tone_at_its_frequency():
    pot = quiet_pot(hum_lsb=20.0, hum_hz=50.0)
    t = np.arange(2000) / 1000.0
    c = pot.measure({"theta1": 0.0}, t)[POT].astype(float)
    spec = np.abs(np.fft.rfft(c - c.mean()))
    assert np.fft.rfftfreq(len(t), 1e-3)[np.argmax(spec)] == pytest.approx(50.0)
