"""Noise levels against the datasheet-style figures: white noise of density D over a noise
bandwidth B has σ = D·√B. A static capture's spread must match that (a 2× or a √2 error fails),
and docs/sensors.md must quote the same σ."""

import re
from pathlib import Path

import numpy as np
import pytest

from bench.sensors import SensorSuite, SuiteParams
from bench.sensors.synthetic import static

G0 = 9.80665  # m/s² per g
ROOT = Path(__file__).resolve().parents[1]
N = 20_000
REL = 0.08  # tolerance on σ: the estimate from N samples is good to ~1 %


def quiet_suite(gyro_fs=2000, accel_fs=8, seed=7) -> SensorSuite:
    """A suite whose IMUs read only noise on top of constant values: fixed temperature (no
    warm-up drift of the bias), no servo vibration; the full scales are the test's choice."""
    p = SuiteParams()
    for imu in (p.imu1, p.imu2):
        imu.gyro.full_scale_dps = gyro_fs
        imu.accel.full_scale_g = accel_fs
    return SensorSuite(params=p, seed=seed)


def static_plant(t):
    return static(t, theta1=0.3, theta2=-0.4, imu1_temperature=25.0, imu2_temperature=25.0)


def capture(suite, names, per_frame=False, n=N):
    """SI readings of a static capture at 100 Hz (measure(), or sample() frame by frame)."""
    t = np.arange(n) * 0.01
    plant = static_plant(t)
    if per_frame:
        rows = [suite.sample({k: float(v[i]) for k, v in plant.items()}, t[i]) for i in range(n)]
        counts = {k: np.array([r[k] for r in rows]) for k in names}
    else:
        counts = suite.measure(plant, t)
    return {k: suite.scales[k].to_si(counts[k]) for k in names}


def expected_gyro_sigma(p) -> float:
    """rad/s from the density in dps/√Hz and the bandwidth in Hz."""
    return np.radians(p.noise_density_dps) * np.sqrt(p.bandwidth_hz)


def expected_accel_sigma(p) -> float:
    """m/s² from the density in µg/√Hz and the bandwidth in Hz."""
    return p.noise_density_ug * 1e-6 * G0 * np.sqrt(p.bandwidth_hz)


GYRO = [f"imu{k}_g{a}" for k in (1, 2) for a in "xyz"]
ACCEL = [f"imu{k}_a{a}" for k in (1, 2) for a in "xyz"]


@pytest.mark.parametrize("per_frame", [False, True], ids=["measure", "sample"])
def test_gyro_noise_matches_density_and_bandwidth(per_frame):
    # At ±125 dps a count is 4.375 mdps, σ ≈ 6 counts: quantisation adds < 0.2 % to σ. (At the
    # default ±2000 dps σ is 0.4 counts and the spread is mostly quantisation.)
    suite = quiet_suite(gyro_fs=125)
    want = expected_gyro_sigma(suite.params.imu1.gyro)
    got = capture(suite, GYRO, per_frame, n=N if not per_frame else 5000)
    for name, x in got.items():
        assert np.std(x) == pytest.approx(want, rel=REL), name


@pytest.mark.parametrize("per_frame", [False, True], ids=["measure", "sample"])
def test_accel_noise_matches_density_and_bandwidth(per_frame):
    # At ±2 g a count is 0.061 mg, σ ≈ 9 counts.
    suite = quiet_suite(accel_fs=2)
    want = expected_accel_sigma(suite.params.imu1.accel)
    got = capture(suite, ACCEL, per_frame, n=N if not per_frame else 5000)
    for name, x in got.items():
        assert np.std(x) == pytest.approx(want, rel=REL), name


def test_accel_noise_at_the_default_full_scale():
    # ±8 g: σ ≈ 2.3 counts; the quantised variance is σ² + lsb²/12 (Sheppard).
    suite = quiet_suite()
    want = expected_accel_sigma(suite.params.imu1.accel)
    lsb = suite.scales["imu1_ax"].lsb
    for name, x in capture(suite, ACCEL).items():
        assert np.sqrt(np.var(x) - lsb**2 / 12) == pytest.approx(want, rel=REL), name


def doc_figure(pattern: str) -> tuple[float, ...]:
    text = (ROOT / "docs" / "sensors.md").read_text(encoding="utf-8")
    m = re.search(pattern, text)
    assert m, f"docs/sensors.md has no line matching {pattern!r}"
    return tuple(float(g) for g in m.groups())


def test_docs_quote_the_models_noise_levels():
    p = SuiteParams().imu1
    density, bw, sigma_dps = doc_figure(r"gyro noise \| ([\d.]+) mdps/√Hz over ([\d.]+) Hz "
                                        r"\(σ ≈ ([\d.]+) dps")
    assert (density * 1e-3, bw) == (p.gyro.noise_density_dps, p.gyro.bandwidth_hz)
    assert np.radians(sigma_dps) == pytest.approx(expected_gyro_sigma(p.gyro), rel=0.03)
    density, bw, sigma_mg = doc_figure(r"accel noise \| ([\d.]+) µg/√Hz over ([\d.]+) Hz "
                                       r"\(σ ≈ ([\d.]+) mg")
    assert (density, bw) == (p.accel.noise_density_ug, p.accel.bandwidth_hz)
    assert sigma_mg * 1e-3 * G0 == pytest.approx(expected_accel_sigma(p.accel), rel=0.03)
