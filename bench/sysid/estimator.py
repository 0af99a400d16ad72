"""Grey-box least squares: bounded, multi-start, with standard errors and correlations.

The experiments supply a residual function r(x) (already divided by each channel's noise level,
so the residuals are roughly unit-variance when the model is right) and the free parameters.
Uncertainty comes from the Jacobian at the optimum, cov = s² (JᵀJ)⁻¹ with the residual variance
s² = |r|² / (n − p): the usual asymptotic estimate, right when the residuals are white. For
coloured residuals (a filtered sensor, unmodelled stiction) the result also carries the residuals'
lag-1 autocorrelation ρ and standard errors widened by √((1+ρ)/(1−ρ)) (``stderr_ar1``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bench.sysid.errors import SysidError, SysidFailure


@dataclass(frozen=True)
class FreeParam:
    name: str
    guess: float
    lower: float
    upper: float
    unit: str = ""

    def clipped(self, v: float) -> float:
        span = self.upper - self.lower
        eps = 1e-6 * span if math.isfinite(span) else 1e-9
        return float(min(max(v, self.lower + eps), self.upper - eps))


@dataclass
class FitResult:
    names: list[str]
    x: np.ndarray
    stderr: np.ndarray
    corr: np.ndarray
    residuals: np.ndarray
    n_obs: int
    cost: float
    nfev: int
    success: bool
    message: str
    seconds: float
    starts: list[dict] = field(default_factory=list)
    at_bound: list[str] = field(default_factory=list)

    @property
    def values(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.x)}

    @property
    def sigmas(self) -> dict[str, float]:
        return {n: float(s) for n, s in zip(self.names, self.stderr)}

    @property
    def lag1_autocorrelation(self) -> float:
        r = self.residuals - np.mean(self.residuals)
        den = float(np.dot(r, r))
        return float(np.dot(r[:-1], r[1:]) / den) if den > 0 else 0.0

    @property
    def stderr_ar1(self) -> np.ndarray:
        """Standard errors widened for AR(1)-correlated residuals, √((1+ρ)/(1−ρ)): what a
        filtered sensor or unmodelled dynamics (coloured residuals) leave of the information."""
        rho = min(max(self.lag1_autocorrelation, 0.0), 0.999)
        return self.stderr * math.sqrt((1 + rho) / (1 - rho))

    @property
    def residual_std(self) -> float:
        dof = max(self.n_obs - len(self.names), 1)
        return math.sqrt(float(np.sum(self.residuals ** 2)) / dof)

    def to_json(self) -> dict:
        return {
            "values": self.values,
            "stderr": self.sigmas,
            "correlation": {"names": self.names,
                            "matrix": [[round(float(c), 6) for c in row] for row in self.corr]},
            "n_obs": self.n_obs,
            "residual_std": self.residual_std,
            "residual_lag1_autocorrelation": self.lag1_autocorrelation,
            "stderr_ar1": {n: float(v) for n, v in zip(self.names, self.stderr_ar1)},
            "nfev": self.nfev,
            "success": self.success,
            "message": self.message,
            "seconds": round(self.seconds, 3),
            "starts": self.starts,
            "at_bound": self.at_bound,
        }


def _start_points(params: list[FreeParam], n_starts: int, rng: np.random.Generator) -> list[np.ndarray]:
    starts = [np.array([p.clipped(p.guess) for p in params])]
    for _ in range(max(n_starts, 1) - 1):
        x = []
        for p in params:
            if p.lower >= 0 and p.guess > 0:
                v = p.guess * math.exp(rng.uniform(math.log(0.25), math.log(4.0)))
            else:
                half = (p.upper - p.lower) / 4 if math.isfinite(p.upper - p.lower) else 1.0
                v = p.guess + rng.uniform(-half, half)
            x.append(p.clipped(v))
        starts.append(np.array(x))
    return starts


PROGRESS_SECONDS = 10.0       # long fits say how far they are this often


def _watched(residuals, progress, label: str):
    """``residuals`` that report, every PROGRESS_SECONDS, how many evaluations a start has run."""
    if progress is None:
        return residuals
    state = {"n": 0, "t0": time.perf_counter(), "last": time.perf_counter()}

    def wrapped(x):
        r = residuals(x)
        state["n"] += 1
        now = time.perf_counter()
        if now - state["last"] >= PROGRESS_SECONDS:
            state["last"] = now
            progress(f"{label}: {state['n']} evaluations in {now - state['t0']:.0f} s, "
                     f"cost {0.5 * float(np.dot(r, r)):.6g}")
        return r
    return wrapped


def covariance(jac: np.ndarray, residuals: np.ndarray, n_params: int) -> np.ndarray:
    """s² (JᵀJ)⁻¹ through the SVD, so an unidentifiable direction shows as a huge variance."""
    n = len(residuals)
    s2 = float(np.sum(residuals ** 2)) / max(n - n_params, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tol = sv.max() * max(jac.shape) * np.finfo(float).eps if sv.size else 0.0
    inv = np.where(sv > tol, 1.0 / np.maximum(sv, 1e-300) ** 2, np.inf)
    with np.errstate(invalid="ignore"):
        cov = (vt.T * inv) @ vt
    return s2 * cov


def fit(residuals: Callable[[np.ndarray], np.ndarray], params: list[FreeParam], *,
        n_starts: int = 3, seed: int = 0, max_nfev: int = 200, diff_step: float = 1e-6,
        progress: Callable[[str], None] | None = None) -> FitResult:
    """Minimise |r(x)|² within the bounds from several starts; keep the best."""
    if not params:
        raise SysidError("nothing to fit: no free parameters")
    from scipy.optimize import least_squares      # imported here: `bench` starts fast
    lower = np.array([p.lower for p in params])
    upper = np.array([p.upper for p in params])
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    best = None
    starts_log = []
    nfev = 0
    for k, x0 in enumerate(_start_points(params, n_starts, rng)):
        watched = _watched(residuals, progress, f"  start {k + 1}/{n_starts}")
        try:
            sol = least_squares(watched, x0, bounds=(lower, upper), x_scale="jac", diff_step=diff_step,
                                max_nfev=max_nfev, method="trf")
        except (FloatingPointError, SysidFailure) as exc:   # a start that breaks the model is a bad start
            starts_log.append({"start": x0.tolist(), "error": str(exc)})
            if progress:
                progress(f"  start {k + 1}/{n_starts}: failed ({exc})")
            continue
        nfev += sol.nfev
        starts_log.append({"start": [float(v) for v in x0], "cost": float(sol.cost),
                           "nfev": int(sol.nfev)})
        if progress:
            progress(f"  start {k + 1}/{n_starts}: cost {sol.cost:.6g} after {sol.nfev} evaluations")
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        raise SysidFailure("every start of the fit failed: " + "; ".join(
            s.get("error", "?") for s in starts_log))
    cov = covariance(best.jac, best.fun, len(params))
    stderr = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(stderr, stderr)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    span = upper - lower
    at_bound = [p.name for p, v, s in zip(params, best.x, span)
                if min(v - p.lower, p.upper - v) < 1e-4 * (s if math.isfinite(s) else 1.0)]
    return FitResult(names=[p.name for p in params], x=best.x.copy(), stderr=stderr, corr=corr,
                     residuals=best.fun.copy(), n_obs=len(best.fun), cost=float(best.cost),
                     nfev=nfev, success=bool(best.success), message=str(best.message),
                     seconds=time.perf_counter() - t0, starts=starts_log, at_bound=at_bound)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def nrmse_fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Matlab `compare`-style fit: 100 (1 − |y − ŷ| / |y − mean(y)|); 100 % is a perfect fit."""
    den = float(np.linalg.norm(measured - np.mean(measured)))
    if den == 0:
        return float("nan")
    return 100.0 * (1.0 - float(np.linalg.norm(measured - simulated)) / den)
