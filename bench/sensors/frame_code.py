"""The per-frame map written out as plain Python: SensorSuite.sample()'s fast path.

A sensor frame is counts = floor(inputs @ A + noise), clipped to each register (wrapped for the
encoder), with A the models' frame_map() in counts and the noise row carrying the offsets
(bench.sensors.suite). numpy costs about a microsecond a call on arrays this small, so the suite
writes the product out once, compiled at its first use: each signal's few non-zero terms, its floor and its
clip, and the frame dict built in one display. This module only compiles A; the models own
the physics (frame_inputs, frame_map) and the scales own the registers.

The same counts as the matrix product, bit for bit. A signal with one term (or none) is one
rounding whatever the order. A signal with several is summed here left to right, and by BLAS in
its own order, perhaps with fused multiply-adds, so the two sums may differ in their last bits;
both lie within gamma_k * sum|terms| of the exact sum (k terms), so their floors can differ only
when the value is that close to a whole number. The compiled frame returns None then, and the
suite takes the matrix product for that frame. The tolerance assumes sum|inputs| <= INPUT_LIMIT;
the suite checks that bound before calling (and takes the product beyond it).
"""

from __future__ import annotations

import math

import numpy as np

INPUT_LIMIT = 2.0 ** 14  # sum of |inputs| (SI: rad, rad/s, m/s², °C) the tolerance is for
_U = 2.0 ** -53  # unit roundoff of a double


class CompiledFrame:
    """`frame(u, n, tol, top)`: the frame dict from the inputs u (list) and a noise row n (list,
    offsets folded in), or None when a multi-term signal lies within `tol` of a whole number
    (top = 1 - tol). `tolerance(block)` gives tol for a block of noise rows."""

    def __init__(self, names, a, lo, hi, wraps):
        self._args = (names, a, lo, hi, wraps)
        a = np.asarray(a, dtype=float)
        self._multi = np.flatnonzero(np.count_nonzero(a, axis=0) > 1).tolist()
        terms = np.count_nonzero(a[:, self._multi], axis=0)
        self._k = int(terms.max()) if len(self._multi) else 0
        # The largest sum|terms| of a multi-term signal while sum|inputs| <= INPUT_LIMIT.
        self._p_max = INPUT_LIMIT * float(np.abs(a[:, self._multi]).sum(axis=0).max()
                                          if len(self._multi) else 0.0)

    @property
    def source(self) -> str:
        names, a, lo, hi, wraps = self._args
        return _source(tuple(names), np.asarray(a, dtype=float), lo, hi, dict(wraps))[0]

    def frame(self, u, n, tol, top):
        """Compiled at its first call (the native lane's runs may never make one), then the
        compiled function itself is this instance's `frame`."""
        space = {"floor": math.floor}
        exec(compile(self.source, "<bench.sensors.frame_code>", "exec"), space)  # noqa: S102
        self.frame = space["frame"]
        return self.frame(u, n, tol, top)

    def __reduce__(self):  # a pickle (or deep copy) compiles the function anew
        return CompiledFrame, self._args

    def tolerance(self, noise: np.ndarray) -> float:
        """How far from a whole number a multi-term signal must be, for this block of noise rows
        (counts, offsets folded in), so that any summation order floors it alike."""
        if not self._multi:
            return 0.0
        n_max = float(np.abs(noise[:, self._multi]).max()) if len(noise) else 0.0
        # |own sum - BLAS sum| <= 2 gamma_k P, P <= p_max; adding the noise row rounds each once
        # more (2 u (P + |n|)); taking the fraction x - floor(x) once more (u). Twice that bound.
        k = self._k
        gamma = k * _U / (1 - k * _U)
        return 2.0 * (2 * gamma * self._p_max + 2 * _U * (self._p_max + n_max) + 2 * _U)


def _source(names, a, lo, hi, wraps) -> tuple[str, list[int]]:
    """The function's text, and the signals (columns of a) with more than one term."""
    inputs = [f"u{j}" for j in range(a.shape[0])]
    noise = [f"n{k}" for k in range(a.shape[1])]
    lines = ["def frame(u, n, tol, top, floor=floor):",
             f"    {', '.join(inputs)}, = u",
             f"    {', '.join(noise)}, = n"]
    multi, counts, values = [], [], []
    for k, name in enumerate(names):
        terms = [f"u{j} * {float(a[j, k])!r}" for j in np.flatnonzero(a[:, k])]
        total = f"({' + '.join(terms)}) + n{k}" if terms else f"n{k}"
        if len(terms) > 1:  # kept by name for the check below
            multi.append(k)
            lines.append(f"    x{k} = {total}")
            total = f"x{k}"
        values.append(total)
        if k in wraps:  # the counter wraps from the unclipped count
            low, span = int(lo[k]), wraps[k]
            counts.append(f"{name!r}: (f{k} - ({low})) % {span} + ({low})")
        else:
            low, high = int(lo[k]), int(hi[k])
            counts.append(f"{name!r}: {low} if f{k} < {low} else {high} if f{k} > {high} "
                          f"else f{k}")
    floors = ", ".join(f"f{k}" for k in range(len(names)))
    lines.append(f"    {floors}, = map(floor, ({', '.join(values)},))")
    if multi:
        near = " and ".join(f"tol < x{k} - f{k} < top" for k in multi)
        lines += [f"    if not ({near}):", "        return None"]
    lines.append("    return {" + ", ".join(counts) + "}")
    return "\n".join(lines) + "\n", multi
