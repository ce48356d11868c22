"""Configurations shared by the tests and the benchmarks (so that neither imports the other)."""
from __future__ import annotations

import numpy as np


def packed_colony(n: int, rng, radius: float = 0.8):
    """n cells in a few layers over the glass, 3.0 µm apart along x, 1.6 µm across and up, with
    jittered in-plane positions and directors. Returns (centres (n, 3) [µm], directors (n, 3),
    lengths (n,) [µm])."""
    layers = max(1, int(round(n ** (1 / 3) / 4)))
    per_layer = int(np.ceil(n / layers))
    side = int(np.ceil(np.sqrt(per_layer / 1.9)))
    rows = int(np.ceil(per_layer / side))
    k = np.arange(n)
    lay, rem = k // per_layer, k % per_layer
    i, j = rem % side, rem // side
    x = np.stack([3.0 * (i - side / 2), 1.6 * (j - rows / 2), radius - 0.04 + 1.6 * lay], axis=1)
    x = x + rng.normal(scale=0.05, size=(n, 3)) * [1, 1, 0]
    th = rng.normal(scale=0.3, size=n)
    d = np.stack([np.cos(th), np.sin(th), 0 * th], axis=1)
    return x, d, rng.uniform(1.0, 2.5, size=n)
