"""Pieces the experiments share: aligning simulations to logs, release detection, result blocks."""

from __future__ import annotations

import math

import numpy as np

from bench.sysid.errors import SysidError
from bench.sysid.estimator import FitResult, nrmse_fit_percent, rms


# Outputs whose time derivative the plant also outputs: these are interpolated as cubic Hermite
# splines (4th-order accurate), which lets the fits use a communication step coarser than the log.
DERIVATIVE = {"theta1": "omega1", "theta2": "omega2"}


def hermite(t: np.ndarray, ts: np.ndarray, y: np.ndarray, dy: np.ndarray) -> np.ndarray:
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
    h = ts[k + 1] - ts[k]
    s = (t - ts[k]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y[k] + (s3 - 2 * s2 + s) * h * dy[k]
            + (3 * s2 - 2 * s3) * y[k + 1] + (s3 - s2) * h * dy[k + 1])


def on_log_times(sim: dict, t_log: np.ndarray, names: list[str]) -> dict[str, np.ndarray]:
    """Simulated outputs on the log's time stamps (both start at 0): Hermite where the
    derivative was simulated too, linear otherwise."""
    ts = sim["t"]
    if ts[-1] < t_log[-1] - 1e-9:
        raise SysidError(f"simulation ended at {ts[-1]:.3f} s, before the log ({t_log[-1]:.3f} s)")
    out = {}
    for n in names:
        d = DERIVATIVE.get(n)
        if d in sim and len(ts) > 1:
            out[n] = hermite(t_log, ts, sim[n], sim[d])
        else:
            out[n] = np.interp(t_log, ts, sim[n])
    return out


def with_derivatives(names: list[str]) -> list[str]:
    """The outputs to simulate for ``names``, with the derivatives Hermite interpolation uses."""
    return list(dict.fromkeys([*names, *(DERIVATIVE[n] for n in names if n in DERIVATIVE)]))


def detect_release(t: np.ndarray, theta: np.ndarray, sigma: float, *, min_move: float = math.radians(0.25),
                   lead_samples: int = 2) -> int:
    """Index of the release: a couple of samples before the angle first leaves its initial value.

    A log that starts with the link held still (``theta`` flat to within the noise) is trimmed
    there, so the fit starts from (almost) rest; a log already swinging at its first sample
    starts at 0.
    """
    head = theta[: max(3, min(10, len(theta) // 20))]
    rest = float(np.median(head))
    threshold = max(6.0 * sigma, min_move)
    moving = np.flatnonzero(np.abs(theta - rest) > threshold)
    if moving.size == 0:
        raise SysidError(f"the link never moves more than {math.degrees(threshold):.2f}° from "
                         f"its initial angle: no release in this log")
    return max(0, int(moving[0]) - lead_samples)


def initial_rate(t: np.ndarray, theta: np.ndarray, n: int = 6) -> float:
    """d(theta)/dt at the first sample, from a quadratic through the first few samples."""
    c = np.polyfit(t[:n] - t[0], theta[:n], 2)
    return float(c[1])


def fit_block(result: FitResult, measured: dict[str, np.ndarray], simulated: dict[str, np.ndarray],
              names: dict[str, str], angle_channels: tuple[str, ...] = ("theta1", "theta2")) -> dict:
    """Estimates + standard errors (under the short names in ``names``) and per-channel metrics."""
    out: dict = {}
    for full, short in names.items():
        out[short] = result.values[full]
        out[f"{short}_stderr"] = result.sigmas[full]
    metrics = {}
    for ch in measured:
        err = simulated[ch] - measured[ch]
        m = {"fit_percent": nrmse_fit_percent(measured[ch], simulated[ch])}
        if ch in angle_channels:
            m["rms_deg"] = math.degrees(rms(err))
        else:
            m["rms"] = rms(err)
        metrics[ch] = m
    out["metrics"] = metrics
    angle_errs = [simulated[c] - measured[c] for c in measured if c in angle_channels]
    if angle_errs:
        out["rms_deg"] = math.degrees(rms(np.concatenate(angle_errs)))
    first = next(iter(measured))
    out["fit_percent"] = metrics[first]["fit_percent"]
    out["fit"] = result.to_json()
    return out


# Time from an input step to the log's first sample (a nuisance parameter, not an FMU parameter).
LEAD = "step_lead"


class TrajectoryProblem:
    """Residuals of a plant simulation against logged channels, each over its noise level.

    ``free`` names the FMU parameters x holds; everything else comes from ``base``. The
    simulation starts at the log's t = 0 with ``inputs`` (a dict applied once, or a callable);
    ``<channel>_offset`` and ``step_lead`` entries are sensor/timing nuisances handled here.
    """

    def __init__(self, sim, base: dict, t: np.ndarray, measured: dict[str, np.ndarray],
                 sigma: dict[str, float], free: list[str], inputs=None,
                 times: dict[str, np.ndarray] | None = None):
        self.sim, self.base, self.t = sim, dict(base), t
        self.measured, self.sigma, self.free, self.inputs = measured, sigma, free, inputs
        self.channels = list(measured)
        # a channel logged on its own clock (e.g. a separate current log) has its own times
        self.times = {c: (times or {}).get(c, t) for c in self.channels}

    def params(self, x: np.ndarray) -> dict:
        p = dict(self.base)
        p.update(zip(self.free, map(float, x)))
        return p

    def simulate(self, x: np.ndarray, t: np.ndarray | None = None,
                 extra: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
        """The channels as the sensors would read them, each on its own times (or all on ``t``);
        ``<channel>_offset`` entries (sensor zero offsets, not FMU parameters) are added to
        their channel; ``extra`` outputs come on ``t`` (default the main times)."""
        names = list(dict.fromkeys([*self.channels, *extra]))
        p = self.params(x)
        offsets = {c: p.pop(f"{c}_offset") for c in self.channels if f"{c}_offset" in p}
        lead = p.pop(LEAD, 0.0)
        kw = {"lead": lead} if lead > 0 else {}
        if t is not None:
            where = {n: t for n in names}
        else:
            where = {n: self.times.get(n, self.t) for n in names}
        end = max(float(v[-1]) for v in where.values())
        run = self.sim.run(p, end + 1e-9, with_derivatives(names), inputs=self.inputs, **kw)
        out = {n: on_log_times(run, where[n], [n])[n] for n in names}
        for c, off in offsets.items():
            out[c] = out[c] + off
        return out

    def residuals(self, x: np.ndarray) -> np.ndarray:
        s = self.simulate(x)
        return np.concatenate([(s[c] - self.measured[c]) / self.sigma[c] for c in self.channels])
