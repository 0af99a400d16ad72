"""The estimator's uncertainty is the textbook one: on a problem with a closed-form answer its
standard errors and correlations equal the linear-regression formulas, and over many noise draws
the 3-sigma intervals cover the truth."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sysid.errors import SysidError, SysidFailure
from bench.sysid.estimator import FreeParam, fit, nrmse_fit_percent


def line_problem(seed: int, sigma: float = 0.1):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 5, 200)
    y = 1.5 + 0.7 * x + rng.normal(0, sigma, x.size)
    return x, y


def test_standard_errors_match_linear_regression():
    x, y = line_problem(1)
    params = [FreeParam("a", 0.0, -10, 10), FreeParam("b", 0.0, -10, 10)]
    res = fit(lambda p: p[0] + p[1] * x - y, params, n_starts=2, seed=3)
    X = np.c_[np.ones_like(x), x]
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    s2 = np.sum((X @ beta - y) ** 2) / (len(x) - 2)
    cov = s2 * np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(res.x, beta, rtol=1e-6)
    np.testing.assert_allclose(res.stderr, np.sqrt(np.diag(cov)), rtol=1e-4)
    assert res.corr[0, 1] == pytest.approx(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]), rel=1e-4)


def test_three_sigma_coverage_of_a_nonlinear_fit():
    """The start (1.0, 0.3) is far from the truth (2.0, 0.8); residuals are in units of the noise,
    so a fit that did not move would show as residual_std >> 1 (and inflated σ), not as cover."""
    t = np.linspace(0, 4, 150)
    sigma = 0.05
    misses = 0
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        y = 2.0 * np.exp(-0.8 * t) + rng.normal(0, sigma, t.size)
        res = fit(lambda p: (p[0] * np.exp(-p[1] * t) - y) / sigma,
                  [FreeParam("A", 1.0, 0, 10), FreeParam("k", 0.3, 0, 5)], n_starts=1)
        assert res.residual_std == pytest.approx(1.0, abs=0.2)
        # σ bounded by what the data give (for this design about 0.014 and 0.008)
        assert res.stderr[0] < 0.02 and res.stderr[1] < 0.015
        assert np.all(np.abs(np.array(res.starts[0]["start"]) - [2.0, 0.8]) > 30 * res.stderr)
        misses += int(np.any(np.abs(res.x - [2.0, 0.8]) > 3 * res.stderr))
    assert misses <= 2          # 3 sigma: ~0.5 % per parameter expected


def test_multistart_escapes_a_local_minimum():
    t = np.linspace(0, 10, 400)
    y = np.sin(2.3 * t)
    params = [FreeParam("w", 0.8, 0.1, 4.0)]
    one = fit(lambda p: np.sin(p[0] * t) - y, params, n_starts=1)
    many = fit(lambda p: np.sin(p[0] * t) - y, params, n_starts=12, seed=5)
    assert abs(one.x[0] - 2.3) > 0.1            # the plain start is trapped
    assert many.x[0] == pytest.approx(2.3, abs=1e-6)
    assert len(many.starts) == 12


def test_fit_metric_and_empty_problem():
    y = np.sin(np.linspace(0, 6, 100))
    assert nrmse_fit_percent(y, y) == pytest.approx(100.0)
    assert nrmse_fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    with pytest.raises(SysidError):
        fit(lambda p: p, [])


def test_coloured_residuals_widen_the_ar1_standard_errors():
    rng = np.random.default_rng(7)
    x = np.linspace(0, 5, 400)
    white = rng.normal(0, 0.1, x.size)
    coloured = np.convolve(white, np.ones(8) / np.sqrt(8), mode="same")   # low-passed noise
    params = [FreeParam("a", 0.0, -10, 10), FreeParam("b", 0.0, -10, 10)]
    res_w = fit(lambda p: p[0] + p[1] * x - (1 + x + white), params, n_starts=1)
    res_c = fit(lambda p: p[0] + p[1] * x - (1 + x + coloured), params, n_starts=1)
    assert abs(res_w.lag1_autocorrelation) < 0.15
    assert res_c.lag1_autocorrelation > 0.7
    np.testing.assert_allclose(res_w.stderr_ar1, res_w.stderr, rtol=0.2)
    assert np.all(res_c.stderr_ar1 > 2 * res_c.stderr)


def test_a_fit_whose_every_start_breaks_is_a_failure_not_a_user_error():
    from bench.sysid.errors import SysidFailure

    def broken(p):
        raise SysidFailure("the plant could not complete the simulation: numerical failure")

    with pytest.raises(SysidFailure, match="every start of the fit failed.*numerical failure"):
        fit(broken, [FreeParam("a", 1.0, 0, 2)], n_starts=2)


def test_hermite_reading_between_samples_is_fourth_order():
    from bench.sysid.common import on_log_times
    ts = np.arange(0, 10.0001, 0.04)
    w = 4.67
    sim = {"t": ts, "theta1": 0.5 * np.sin(w * ts), "omega1": 0.5 * w * np.cos(w * ts)}
    t = np.arange(0, 10, 0.01)
    exact = 0.5 * np.sin(w * t)
    herm = on_log_times(sim, t, ["theta1"])["theta1"]
    lin = np.interp(t, ts, sim["theta1"])
    bound = 0.04 ** 4 / 384 * 0.5 * w ** 4        # h^4/384 max|y''''|
    assert np.max(np.abs(herm - exact)) <= bound * 1.01
    assert np.max(np.abs(lin - exact)) > 100 * np.max(np.abs(herm - exact))
