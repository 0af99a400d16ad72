"""Seeded sampling: sample i's point depends only on (seed, i) and the box.

Each sample has its own random stream, numpy's SeedSequence(seed, spawn_key=(i,)): no state is
shared between samples, so the worker count, the engine and the order samples run in cannot
change a sample's values. One uniform per box key, in the box's key order, through that key's
inverse CDF (bench.campaign.uncertainty.Dimension.value).

A draw the plant cannot start from (an impossible start pose, bench.campaign.feasible) is put
back: sample i's draw k > 0 has its own stream, SeedSequence(seed, spawn_key=(i, k)), so a
redraw too depends only on (seed, i) and the box.
"""

from __future__ import annotations

import numpy as np


def uniforms(seed: int, index: int, n: int, draw: int = 0) -> np.ndarray:
    """n uniforms in [0, 1) for draw `draw` of sample `index` of a campaign seeded `seed`."""
    key = (index,) if draw == 0 else (index, draw)
    rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=key))
    return rng.random(n)


def sample_point(box, seed: int, index: int, draw: int = 0) -> dict[str, float]:
    """Sample `index`'s value for every key of the box (its draw `draw`)."""
    return box.values(uniforms(seed, index, len(box.dimensions), draw))


def chunks(indices, workers: int, per_worker: int = 4) -> list[list[int]]:
    """Indices cut into about `per_worker` chunks per worker (fewer round trips than one task
    per sample, and still a balanced finish); which chunk a sample lands in changes nothing."""
    indices = list(indices)
    size = max(1, min(16, len(indices) // max(1, workers * per_worker)))
    return [indices[k:k + size] for k in range(0, len(indices), size)]
