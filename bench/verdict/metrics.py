"""What a measurement can be computed from: reducers over a run's channels, by name.

A metric is called with a `ChannelSource` (anything that gives a channel back as bench-time and
values arrays, plus the run's scalar counters) and its arguments from the `from` text. Each declares
the unit of its result relative to its channel's unit, so a measurement's unit can be checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np


class ChannelSource(Protocol):
    def channel(self, ref: str) -> tuple[np.ndarray, np.ndarray]:
        """(t in bench seconds, values) of `group.signal`; KeyError when there is no such channel."""

    def unit(self, ref: str) -> str:
        """The SI unit of `group.signal` ("" for counts, flags and states)."""

    def scalar(self, ref: str) -> float:
        """A run-level number such as `answers.missing`; KeyError when unknown."""


@dataclass(frozen=True)
class Metric:
    """One metric of the vocabulary (max, final, rms_diff, ...): its name and function."""

    name: str
    fn: Callable
    n_numbers: tuple[int, int]      # how many numeric arguments after the channel(s) (min, max)
    unit: Callable[[str], str]      # result unit from the (first) channel's unit
    doc: str
    channels: int = 1               # 2: fn(t, a, b_on_t, *numbers), b interpolated onto a's times
    numbers: str = ""               # what the numeric arguments are, for the error message


def _same(u: str) -> str:
    return u


def _seconds(_: str) -> str:
    return "s"


def _none(_: str) -> str:
    return ""


def _window(t: np.ndarray, v: np.ndarray, t0: float | None, t1: float | None):
    keep = np.ones(len(t), dtype=bool)
    if t0 is not None:
        keep &= t >= t0
    if t1 is not None:
        keep &= t <= t1
    return t[keep], v[keep]


def _nonempty(v: np.ndarray) -> bool:
    return len(v) > 0


def _reduce(op):
    def fn(t, v, t0=None, t1=None):
        t, v = _window(t, np.asarray(v, dtype=float), t0, t1)
        return float(op(v)) if _nonempty(v) else math.nan
    return fn


def _first_time(t, v, t0=None, t1=None):
    t, v = _window(t, np.asarray(v), t0, t1)
    hit = np.flatnonzero(np.asarray(v, dtype=float) > 0.5)
    return float(t[hit[0]]) if len(hit) else math.nan


def _last_rise(t, v, t0=None, t1=None):
    """Bench time of the last false -> true transition (nan: it never rose)."""
    t, v = _window(t, np.asarray(v, dtype=float) > 0.5, t0, t1)
    rises = np.flatnonzero(~v[:-1] & v[1:]) + 1
    return float(t[rises[-1]]) if len(rises) else math.nan


def _last_gap(t, v, t0=None, t1=None):
    """Length of the last stretch of false that ended in a rise (e.g. release to catch)."""
    t, v = _window(t, np.asarray(v, dtype=float) > 0.5, t0, t1)
    rises = np.flatnonzero(~v[:-1] & v[1:]) + 1
    if not len(rises):
        return math.nan
    r = rises[-1]
    falls = np.flatnonzero(v[:r - 1] & ~v[1:r]) + 1
    return float(t[r] - t[falls[-1]]) if len(falls) else math.nan


def _step_response(t, v, t_step, target):
    """(times from t_step on, the response as a fraction of the commanded step) or None.

    The step goes from the last value before t_step (or the first after it) to `target`, the
    value commanded: a response that stops short is a fraction below 1, not a complete step.
    A step too small to normalise gives None.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    before = v[t < t_step]
    after = t >= t_step
    ta, va = t[after], v[after]
    if len(va) < 10:
        return None
    start = float(before[-1]) if len(before) else float(va[0])
    if abs(target - start) < 1e-12:
        return None
    return ta, (va - start) / (target - start)


def _first_reaching(ta, frac, level):
    hit = np.flatnonzero(frac >= level)
    return float(ta[hit[0]]) if len(hit) else math.nan


def _rise_time(t, v, t_step, target):
    """10-90 % rise time of the step to `target` at t_step (s); nan if it never reaches 90 %."""
    r = _step_response(t, v, t_step, target)
    return math.nan if r is None else _first_reaching(*r, 0.9) - _first_reaching(*r, 0.1)


def _overshoot(t, v, t_step, target):
    """Peak overshoot past `target`, as a fraction of the step (0.1 = 10 %)."""
    r = _step_response(t, v, t_step, target)
    return math.nan if r is None else float(max(0.0, np.max(r[1]) - 1.0))


def _time_constant(t, v, t_step, target):
    """Time from the step to 63.2 % of the step to `target` (s); nan if it never gets there."""
    r = _step_response(t, v, t_step, target)
    return math.nan if r is None else _first_reaching(*r, 1 - math.exp(-1)) - t_step


def _settled_error(t, v, target, t0=None):
    """|mean of the last 10 % of the window - target| (the steady-state error)."""
    t, v = _window(np.asarray(t), np.asarray(v, dtype=float), t0, None)
    if len(v) < 10:
        return math.nan
    tail = max(1, len(v) // 10)
    return float(abs(np.mean(v[-tail:]) - target))


def _oscillation(t, v, t0=0.0, t1=None):
    """Mean half peak-to-peak amplitude over the window, after removing the mean (dither)."""
    t, v = _window(np.asarray(t), np.asarray(v, dtype=float), t0, t1)
    if len(v) < 4:
        return math.nan
    x = v - np.mean(v)
    # peaks and troughs: sign changes of the first difference
    d = np.diff(x)
    turns = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
    if len(turns) < 2:
        return float((np.max(x) - np.min(x)) / 2)
    ext = x[turns]
    return float(np.mean(np.abs(np.diff(ext))) / 2)


def _diff(op):
    def fn(t, a, b, t0=None, t1=None):
        t, d = _window(t, np.asarray(a, dtype=float) - np.asarray(b, dtype=float), t0, t1)
        return float(op(d)) if _nonempty(d) else math.nan
    return fn


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("rms_diff", _diff(lambda d: np.sqrt(np.mean(np.square(d)))), (0, 2), _same,
           "rms of (first - second) [in t0..t1], e.g. an estimate against the truth", channels=2),
    Metric("max_abs_diff", _diff(lambda d: np.max(np.abs(d))), (0, 2), _same,
           "largest |first - second| [in t0..t1]", channels=2),
    Metric("max", _reduce(np.max), (0, 2), _same, "largest value [in the window t0..t1]"),
    Metric("min", _reduce(np.min), (0, 2), _same, "smallest value"),
    Metric("max_abs", _reduce(lambda v: np.max(np.abs(v))), (0, 2), _same, "largest magnitude"),
    Metric("mean", _reduce(np.mean), (0, 2), _same, "mean value"),
    Metric("rms", _reduce(lambda v: np.sqrt(np.mean(np.square(v)))), (0, 2), _same, "root mean square"),
    Metric("final", _reduce(lambda v: v[-1]), (0, 2), _same, "last value"),
    Metric("any", _reduce(lambda v: float(np.any(v > 0.5))), (0, 2), _none, "1 if ever true"),
    Metric("first_time", _first_time, (0, 2), _seconds, "bench time it first became true (nan: never)"),
    Metric("last_rise", _last_rise, (0, 2), _seconds, "bench time of the last false->true change"),
    Metric("last_gap", _last_gap, (0, 2), _seconds,
           "duration of the last false stretch that ended true (release to catch)"),
    Metric("rise_time", _rise_time, (2, 2), _seconds,
           "10-90 % rise time of the step to target at t_step", numbers="t_step, target"),
    Metric("time_constant", _time_constant, (2, 2), _seconds,
           "time to 63 % of the step to target at t_step", numbers="t_step, target"),
    Metric("overshoot", _overshoot, (2, 2), _none,
           "overshoot past target of the step at t_step, fraction of the step",
           numbers="t_step, target"),
    Metric("settled_error", _settled_error, (1, 2), _same, "|final mean - target| [after t0]",
           numbers="target[, t0]"),
    Metric("oscillation", _oscillation, (0, 2), _same, "mean half peak-to-peak amplitude [t0..t1]"),
)}
