"""What every sensor model shares: plant-sample handling, seeded noise streams, the measure cycle.

A model turns plant outputs into raw counts in three steps, kept apart so that the SensorSuite
can inject faults in the right domain: `clean()` (the SI reading with the sensor's deterministic
errors), `noise()` (white noise, SI; one numpy Generator per sensor drawing one row per sample, so
that results do not depend on how samples are batched; white noise does not depend on t), and
`scales[name].to_counts()` (quantise and saturate).

The per-frame path (one plant sample, SensorSuite.sample) writes the clean reading as an affine
map of a few scalars: `frame_inputs(plant, t)` (plain Python floats, no numpy) and `frame_map()`
(A, c) with SI = inputs @ A + c. It must equal clean(); tests hold the two paths equal.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

Plant = Mapping[str, object]


def as_time(t) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(t, dtype=float))
    if arr.ndim != 1:
        raise ValueError("t must be a scalar or a 1-D array of times (s)")
    return arr


def plant_value(plant: Plant, key: str, n: int, default: float | None = None) -> np.ndarray:
    """One plant output as a float array of length n (scalars broadcast)."""
    if key not in plant:
        if default is None:
            raise KeyError(f"plant sample has no {key!r} (sensor models need it)")
        return np.full(n, float(default))
    v = plant[key]
    if isinstance(v, (float, int)):  # the per-frame path: one plant sample
        return np.full(n, float(v)) if n != 1 else np.array([float(v)])
    arr = np.atleast_1d(np.asarray(v, dtype=float))
    if arr.shape == (1,):
        return np.full(n, arr[0])
    if arr.shape != (n,):
        raise ValueError(f"plant output {key!r} has shape {arr.shape}, the times have ({n},)")
    return arr


def spawn_generators(seed, count: int) -> list[np.random.Generator]:
    """`count` independent Generators from an int seed, a SeedSequence or None."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return [np.random.default_rng(s) for s in ss.spawn(count)]


class SensorModel:
    """Base class: subclasses set `scales` and implement `clean` and `noise`."""

    scales: dict  # signal name -> Scale

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(self.scales)

    # Subclasses implement either the dict pair (clean, noise) or the matrix pair (clean_matrix,
    # noise_matrix: columns in `scales` order); each pair is derived from the other.
    def clean(self, plant: Plant, t: np.ndarray) -> dict[str, np.ndarray]:
        x = self.clean_matrix(plant, t)
        return {n: x[:, i] for i, n in enumerate(self.scales)}

    def noise(self, t: np.ndarray) -> dict[str, np.ndarray]:
        x = self.noise_matrix(t)
        return {n: x[:, i] for i, n in enumerate(self.scales)}

    def clean_matrix(self, plant: Plant, t: np.ndarray) -> np.ndarray:
        d = self.clean(plant, t)
        if len(d) == 1:  # the common single-signal sensor: no stacking
            return next(iter(d.values()))[:, None]
        return np.stack([d[n] for n in self.scales], axis=1)

    def noise_matrix(self, t: np.ndarray) -> np.ndarray:
        if type(self).noise is SensorModel.noise:  # neither pair overridden: noise-free
            return np.zeros((len(t), len(self.scales)))
        d = self.noise(t)
        if len(self.scales) == 1 and len(d) == 1:
            return next(iter(d.values()))[:, None]
        zero = np.zeros(len(t))
        return np.stack([d.get(n, zero) for n in self.scales], axis=1)

    def reset(self) -> None:
        """Forget state carried between calls (latched zeros, phases)."""

    # -- the per-frame path: clean SI of one sample = frame_inputs(plant, t) @ A + c --------------
    def frame_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, c): the clean SI readings (columns in `scales` order) from frame_inputs()."""
        k = len(self.scales)
        return np.eye(k), np.zeros(k)

    def frame_inputs(self, plant: Plant, t: float) -> list[float]:
        """The inputs of frame_map() for one plant sample (scalars). Models override this with
        plain-float arithmetic for speed; this default goes through clean_matrix()."""
        one = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in plant.items()}
        return self.clean_matrix(one, np.array([float(t)]))[0].tolist()

    def measure(self, plant: Plant, t) -> dict[str, np.ndarray]:
        """Raw counts (int64 arrays, one per signal) for plant samples at times t."""
        t = as_time(t)
        x = self.clean_matrix(plant, t) + self.noise_matrix(t)
        return {n: self.scales[n].to_counts(x[:, i], n) for i, n in enumerate(self.scales)}

    def to_si(self, counts: Mapping[str, object]) -> dict[str, object]:
        """Counts -> SI for the signals of this model present in `counts`."""
        return {n: self.scales[n].to_si(c) for n, c in counts.items() if n in self.scales}
