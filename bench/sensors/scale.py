"""Linear SI <-> raw-count conversion: the one place a signal's scale lives.

Every sensor signal on the wire is an integer register or ADC reading. A `Scale` holds how that
integer maps to the SI quantity (`si = (counts - zero) * lsb + si_zero`), the register limits, and
whether the register saturates (ADCs, sensor output registers) or wraps (an encoder counter).
Models, the bench, sysid and the docs all convert through it, so a scale is never duplicated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def counts_to_si(counts, lsb, zero, si_zero):
    """si = (counts - zero) * lsb + si_zero, as floats: one scale's, or one per column (the
    parameters as arrays broadcast against the counts' last axis)."""
    return (np.asarray(counts, dtype=float) - zero) * lsb + si_zero


@dataclass(frozen=True)
class Scale:
    """A register's counts against SI: lsb, range, zeros, unit."""

    lsb: float  # SI units per count; a negative lsb reverses the direction
    lo: int  # lowest register value
    hi: int  # highest register value
    unit: str  # SI unit of the converted quantity, for docs and error messages
    zero: int = 0  # register value at si == si_zero
    si_zero: float = 0.0
    wrap: bool = False  # True: two's-complement wrap over [lo, hi] instead of saturation

    @classmethod
    def signed(cls, bits: int, lsb: float, unit: str, **kw) -> "Scale":
        """A signed `bits`-bit register (sensor output registers, counters)."""
        return cls(lsb=lsb, lo=-(1 << (bits - 1)), hi=(1 << (bits - 1)) - 1, unit=unit, **kw)

    @classmethod
    def unsigned(cls, bits: int, lsb: float, unit: str, **kw) -> "Scale":
        """An unsigned `bits`-bit reading (ADC)."""
        return cls(lsb=lsb, lo=0, hi=(1 << bits) - 1, unit=unit, **kw)

    @property
    def si_range(self) -> tuple[float, float]:
        """The SI values at the register limits (ordered low, high)."""
        a, b = self.to_si(self.lo), self.to_si(self.hi)
        return (min(a, b), max(a, b))

    def to_counts(self, si, name: str = "signal") -> np.ndarray:
        """Quantise SI values to the nearest count (ties up), then saturate or wrap."""
        x = np.asarray(si, dtype=float)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: non-finite value cannot be converted to counts")
        c = np.floor((x - self.si_zero) / self.lsb + 0.5) + self.zero
        if self.wrap:  # wrap in float first: no int64 overflow for absurd inputs
            span = self.hi - self.lo + 1
            return (np.mod(c - self.lo, span) + self.lo).astype(np.int64)
        return np.clip(c, self.lo, self.hi).astype(np.int64)

    def limit(self, counts) -> np.ndarray:
        """Bring integer counts (e.g. after a fault added an offset) back into the register."""
        c = np.asarray(counts, dtype=np.int64)
        if self.wrap:
            span = self.hi - self.lo + 1
            return (c - self.lo) % span + self.lo
        return np.clip(c, self.lo, self.hi)

    def to_si(self, counts):
        """Counts -> SI (float, or ndarray for array input)."""
        out = counts_to_si(counts, self.lsb, self.zero, self.si_zero)
        return float(out) if out.ndim == 0 else out


class ScaleSet:
    """Many scales applied at once (one numpy pass for a whole sensor frame, for speed)."""

    def __init__(self, scales: dict[str, Scale]):
        self.names = tuple(scales)
        sc = list(scales.values())
        self.lsb = np.array([s.lsb for s in sc])
        self.zero = np.array([s.zero for s in sc], dtype=float)
        self.si_zero = np.array([s.si_zero for s in sc])
        self.lo = np.array([s.lo for s in sc], dtype=np.int64)
        self.hi = np.array([s.hi for s in sc], dtype=np.int64)
        self.wrap = np.array([s.wrap for s in sc])
        self.span = self.hi - self.lo + 1
        self.any_wrap = bool(self.wrap.any())

    def to_counts(self, si: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = self.to_matrix(si)
        return {n: out[:, i] for i, n in enumerate(self.names)}

    def to_matrix(self, si: dict[str, np.ndarray]) -> np.ndarray:
        """Counts as an int64 array (samples, signals), columns in `names` order."""
        return self.quantise(np.stack([si[n] for n in self.names], axis=-1))

    def quantise(self, x: np.ndarray) -> np.ndarray:
        """SI array (samples, signals), columns in `names` order -> int64 counts, same shape."""
        if not np.isfinite(x).all():
            bad = [n for n, col in zip(self.names, x.T) if not np.isfinite(col).all()]
            raise ValueError(f"{', '.join(bad)}: non-finite value cannot be converted to counts")
        c = np.floor((x - self.si_zero) / self.lsb + 0.5) + self.zero
        if self.any_wrap:
            # Saturating columns clip in float first (no int overflow); wrapping ones wrap.
            wrapped = np.mod(c - self.lo, self.span) + self.lo
            out = np.where(self.wrap, wrapped, np.clip(c, self.lo, self.hi)).astype(np.int64)
        else:
            out = np.clip(c, self.lo, self.hi).astype(np.int64)
        return out
