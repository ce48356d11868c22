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


def gel_energy_forces(model, state, terms):
    """The gel's total energy [pN·µm] and per-particle forces (m, 3) [pN], float64 on the host,
    of the force terms ``terms`` (``warpfilm.terms``) evaluated once on ``state``."""
    from .terms.base import Accumulators

    acc = Accumulators(model, 2, energy=True)
    for t in terms:
        for op in t.ops(model, state, acc, 0.0):
            op()
    return acc.gel_energy.numpy().astype(np.float64).sum(), acc.gel_f.numpy().astype(np.float64).copy()


def assert_gel_forces_are_minus_gradient(model, state, terms, x, f, picks, h: float = 1e-6, atol: float = 2e-6):
    """Each component of the forces ``f`` on the particles ``picks`` equals −∂E/∂x by central
    differences of step ``h`` [µm] about the gel positions ``x`` (within ``atol`` × the largest
    force, at least 1 pN); ``state.gel_x`` is left at ``x``."""
    tol = atol * max(1.0, float(np.abs(f).max()))
    try:
        for i in picks:
            for a in range(3):
                es = []
                for sgn in (1, -1):
                    xx = np.array(x, copy=True)
                    xx[i, a] += sgn * h
                    state.gel_x.assign(xx)
                    es.append(gel_energy_forces(model, state, terms)[0])
                np.testing.assert_allclose(f[i, a], -(es[0] - es[1]) / (2 * h), atol=tol,
                                           err_msg=f"particle {i}, component {a}")
    finally:
        state.gel_x.assign(x)
