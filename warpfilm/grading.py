"""The graded gel's spacing field (docs/model.md §5 Decision "A graded network"): fine where
the biofilm is, coarse far away.

The paper-size scenes are ~95% far-field gel, where a cavity's displacement falls as 1/r² and
the network barely deforms. A graded network keeps the source's boxes and boundary conditions
at a fraction of the particles: its spacing is the model's, a₀ = ``gel.spacing``, inside the
*fine region* (a ball of radius R_f about the seed; on glass the half ball above it) and grows
outward linearly with the distance from it,

    h(r) = a₀ · min(h_max/a₀, 1 + (q − 1)(r − R_f)/a₀),   r = |x − c| ≥ R_f,

so each particle layer (thickness h) is ``q`` = ``gel.grading_ratio`` times as wide as the one
inside it, up to ``gel.max_spacing`` × a₀. The local scale s = h/a₀ (1 in the fine region)
sets every per-particle constant of the network (``warpfilm.gel.Gel``): bond, angle and
excluded-volume cut-offs ∝ s, spring stiffness ∝ s and angle stiffness ∝ s³ (so Young's
modulus and Poisson's ratio do not depend on the spacing), mass and drag ∝ s³ (uniform density
and damping, hence relaxation times), gel–glass contact ∝ s² (the particle's area), stress per
particle volume s³/ρ₀.

R_f is ``gel.fine_radius`` or, for 0, sized from the scene (``fine_radius``): the biofilm the
growth law gives at the end of the run (its duration, doubling time and stop count), spread as a
lens on glass, plus a margin for the displaced gel. Cells only ever meet fine gel: the run stops
(a guard, exit 3) if a cell comes within reach of the region's edge (``FineRegion.check``).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FineRegion", "expected_cells", "fine_height", "fine_radius", "seed_ball"]

#: packing fraction of a grown biofilm (cells per volume), for sizing the fine region
PACKING_FRACTION = 0.65
#: a biofilm on glass rises at most this many times the radius of the hemisphere of its volume
#: (the lens-shaped fine region's height, ``gel.fine_shape = "lens"``): the 18 paper-size G-II 12 h
#: colonies of claim 2, 10 Pa – 10 kPa (3 seeds each, every frame of
#: benchmarks/results/study_repro-claim2-paper.csv; docs/model.md §5) reach 0.62 × (the domes of
#: soft gel), so 0.8 leaves 29 % above the tallest measured
HEIGHT_ON_GLASS = 0.8
#: a biofilm on glass spreads as a lens: its base radius over a hemisphere's of the same volume
#: (a spherical cap of contact angle ~50°), and embedded it grows as an ellipsoid
SPREAD_ON_GLASS = 1.6
SPREAD_EMBEDDED = 1.3


#: extra fine region [µm] beyond the biofilm under ``lateral_compression``: 20 % compression of a
#: graded block strains its centre as the uniform block's when the measured region lies 12 µm
#: inside the fine region's edge (−0.1996 ± 0.0091 against −0.2001 ± 0.0089), 0.013 less at 2 µm
#: (benchmarks/graded_compression.py; docs/model.md §5)
COMPRESSION_MARGIN = 12.0


def expected_cells(params, effects, n_seed: int, settings: dict) -> float:
    """Cells at the end of a run: n₀·2^(T/t_double) (``growth``), capped by ``stop_count``."""
    if "growth" not in effects:
        return float(n_seed)
    n = n_seed * 2.0 ** (float(settings["duration"]) / params.cell.doubling_time)
    stop = settings.get("stop_count") or 0
    return float(min(n, stop)) if stop else float(n)


def seed_ball(positions) -> tuple:
    """The ball about the seed cells' centres ``positions`` (k, 3) [µm]: (centre, radius), the
    centre the middle of their bounding box and the radius the farthest centre's distance from it
    (one seed: itself, 0). The graded network's fine region and the active region grow about it."""
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if x.shape[0] == 0:
        raise ValueError("seed_ball: no seed positions")
    c = 0.5 * (x.min(axis=0) + x.max(axis=0))
    return c, float(np.linalg.norm(x - c, axis=1).max())


def colony_radius(params, effects, n_cells: float) -> float:
    """The radius [µm] of a biofilm of ``n_cells`` cells of mean length (L₀ + L_max)/2 at
    ``PACKING_FRACTION``: on glass a lens ``SPREAD_ON_GLASS`` × the hemisphere of that volume,
    embedded ``SPREAD_EMBEDDED`` × the ball (the fine region's and the estimates' colony)."""
    c = params.cell
    length = 0.5 * (c.newborn_length + c.division_length)
    v_cell = math.pi * c.radius**2 * length + 4.0 / 3.0 * math.pi * c.radius**3
    vol = float(n_cells) * v_cell / PACKING_FRACTION
    if "substrate" in effects:
        return SPREAD_ON_GLASS * (3.0 * vol / (2.0 * math.pi)) ** (1.0 / 3.0)
    return SPREAD_EMBEDDED * (3.0 * vol / (4.0 * math.pi)) ** (1.0 / 3.0)


def fine_radius(params, effects, n_seed: int, settings: dict, seed_radius: float = 0.0) -> float:
    """R_f [µm]: ``gel.fine_radius``, or for 0 the expected biofilm's radius (``colony_radius`` of
    ``expected_cells``) plus a margin: the void, one dividing cell, the cell–gel reach and three
    fine spacings, plus ``seed_radius``, the seeds' ball about the region's centre (``seed_ball``;
    several seeds)."""
    gp, c = params.gel, params.cell
    if gp.fine_radius > 0:
        return float(gp.fine_radius)
    r = colony_radius(params, effects, expected_cells(params, effects, n_seed, settings))
    margin = c.division_length + 2.0 * (c.radius + gp.particle_radius) + 3.0 * gp.spacing
    if "lateral_compression" in effects:  # the transition's non-affine strain reaches ~10 µm inward
        margin += COMPRESSION_MARGIN
    return float(max(r, gp.void_radius) + margin + float(seed_radius))


def fine_height(params, effects, n_seed: int, settings: dict, seed_radius: float = 0.0) -> float:
    """H_f [µm], the lens-shaped fine region's height above its centre (``gel.fine_shape = "lens"``;
    0 for the ball): ``gel.fine_height``, or for 0 ``HEIGHT_ON_GLASS`` × the radius of the
    hemisphere of the expected biofilm's volume plus ``fine_radius``'s margin and ``seed_radius``,
    at most the region's radius (a ball then)."""
    gp, c = params.gel, params.cell
    if gp.fine_shape != "lens":
        return 0.0
    radius = fine_radius(params, effects, n_seed, settings, seed_radius)
    if gp.fine_height > 0:
        return float(min(gp.fine_height, radius))
    r = colony_radius(params, effects, expected_cells(params, effects, n_seed, settings)) / SPREAD_ON_GLASS
    margin = c.division_length + 2.0 * (c.radius + gp.particle_radius) + 3.0 * gp.spacing
    if "lateral_compression" in effects:
        margin += COMPRESSION_MARGIN
    return float(min(max(HEIGHT_ON_GLASS * r, gp.void_radius) + margin + float(seed_radius), radius))


@dataclass(frozen=True)
class FineRegion:
    """The spacing field of a graded network: fine (spacing ``a0``) within ``radius`` of
    ``centre`` — or, with ``height`` > 0 (``gel.fine_shape = "lens"``), inside the oblate
    spheroid of semi-axes (radius, radius, height) about it — growing by ``ratio`` per layer
    outside, capped at ``max_factor`` × a0. The growth follows ``excess``, the ball's distance from
    its surface or the spheroid's H(‖x‖ − 1) in its own norm: 1-Lipschitz (H ≤ R), so no layer is
    more than ``ratio`` times as wide as the one inside it, and at most the true distance (the
    guard and the search radii stay on the safe side)."""

    centre: tuple
    radius: float
    a0: float
    ratio: float
    max_factor: float
    height: float = 0.0

    @classmethod
    def of(cls, params, centre, radius: float, height: float = 0.0) -> "FineRegion":
        gp = params.gel
        if height > radius:
            raise ValueError(f"FineRegion: height {height} um above radius {radius} um (the lens is oblate)")
        return cls(tuple(float(v) for v in np.asarray(centre, dtype=np.float64).reshape(3)), float(radius),
                   float(gp.spacing), float(gp.grading_ratio), float(gp.max_spacing), float(height))

    def excess(self, x: np.ndarray) -> np.ndarray:
        """How far [µm] the points ``x`` (n, 3) lie outside the fine region (negative inside): the
        ball's r − R, the lens's H(√(ρ²/R² + z²/H²) − 1) (ρ, z about the centre)."""
        d = np.asarray(x, dtype=np.float64) - np.asarray(self.centre)
        if self.height <= 0.0:
            return np.linalg.norm(d, axis=-1) - self.radius
        h = self.height
        return h * (np.sqrt((d[..., 0] ** 2 + d[..., 1] ** 2) / self.radius**2 + d[..., 2] ** 2 / h**2) - 1.0)

    def scale(self, x: np.ndarray) -> np.ndarray:
        """s = h/a₀ at the points ``x`` (n, 3) [µm] (1 inside the fine region)."""
        s = 1.0 + (self.ratio - 1.0) * np.maximum(self.excess(x), 0.0) / self.a0
        return np.minimum(s, self.max_factor)

    def search_radius(self, x: np.ndarray, s: np.ndarray, width: float, shrink: float = 0.5) -> np.ndarray:
        """The radius Q [µm] within which the particles at ``x`` (scales ``s``) find every partner
        of a pair law whose reach is ½(sᵢ + sⱼ)·``width`` (the excluded volume's Verlet list). A
        partner found within Q lies, in the reference state, within Q/``shrink`` as long as no part
        of the network is compressed below ``shrink`` of its length (0.5: beyond that it has
        folded), so its scale is at most S(rᵢ + Q/shrink), S this field's scale at that distance
        from the centre (it grows outward): Q is the smallest radius with
        Q ≥ ½(sᵢ + S(rᵢ + Q/shrink))·width (a fixed point, at most ½(sᵢ + s_max)·width) — width
        deep in the fine region, up to s_max × width far out."""
        s = np.asarray(s, dtype=np.float64)
        # excess is 1-Lipschitz: a partner within Q/shrink lies at most Q/shrink further out (the
        # ball: its distance from the centre r, in the order of operations it always had)
        ball = self.height <= 0.0
        r = np.linalg.norm(np.asarray(x, dtype=np.float64) - np.asarray(self.centre), axis=-1) if ball else None
        e = None if ball else self.excess(x)
        cap = 0.5 * (s + self.max_factor) * width
        q = s * width
        for _ in range(200):
            out = r + q / shrink - self.radius if ball else e + q / shrink
            far = np.minimum(1.0 + (self.ratio - 1.0) * np.maximum(out, 0.0) / self.a0, self.max_factor)
            new = np.minimum(np.maximum(q, 0.5 * (s + far) * width), cap)
            if np.all(new <= q * (1.0 + 1e-12)):
                break
            q = new
        return q * (1.0 + 1e-6)

    def spacing(self, x: np.ndarray) -> np.ndarray:
        """h [µm] at the points ``x``."""
        return self.a0 * self.scale(x)

    def sample(self, lo, hi, rng, chunk: int = 1 << 21) -> np.ndarray:
        """Random points in the box [lo, hi] with density ρ₀ s⁻³ (ρ₀ = a₀⁻³): uniform draws at
        ρ₀, each kept with probability s⁻³ (in chunks: a paper-size box is ~10⁷ draws)."""
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        total = int(round(float(np.prod(hi - lo)) / self.a0**3))
        out = []
        left = total
        while left > 0:
            k = min(chunk, left)
            p = lo + (hi - lo) * rng.random((k, 3))
            keep = rng.random(k) < self.scale(p) ** -3.0
            out.append(p[keep])
            left -= k
        return np.concatenate(out) if out else np.zeros((0, 3))

    def _grid(self, lo, hi, cell: float):
        """Midpoints of cubes of about ``cell`` µm filling the box, one z layer at a time: yields
        (points (k, 3), cube volume)."""
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        n = np.maximum(1, np.ceil((hi - lo) / cell).astype(int))
        d = (hi - lo) / n
        xs = [lo[a] + d[a] * (np.arange(n[a]) + 0.5) for a in range(3)]
        gx, gy = np.meshgrid(xs[0], xs[1], indexing="ij")
        for z in xs[2]:
            yield np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1), float(np.prod(d))

    def expected_count(self, lo, hi, cell: float = 1.0) -> float:
        """∫ ρ₀ s⁻³ dV over the box (midpoint rule on cubes of about ``cell`` µm)."""
        return float(sum(np.sum(self.scale(pts) ** -3.0) * dv for pts, dv in self._grid(lo, hi, cell))) / self.a0**3

    def expected_count_within(self, lo, hi, radii, cell: float = 1.0) -> np.ndarray:
        """∫ ρ₀ s⁻³ dV over the box ∩ the ball of each radius in ``radii`` [µm] about the centre
        (the same rule as ``expected_count``, which a radius beyond the box's corners equals):
        the cubes' weights binned by their centre's distance in steps of ``cell``/4, cached per
        region and box, then interpolated (exact at the bins' edges)."""
        lo = tuple(float(v) for v in np.asarray(lo, dtype=np.float64).reshape(3))
        hi = tuple(float(v) for v in np.asarray(hi, dtype=np.float64).reshape(3))
        edges, cum = _count_curve(self, lo, hi, float(cell))
        return np.interp(np.asarray(radii, dtype=np.float64), edges, cum) / self.a0**3

    def check(self, x: np.ndarray, n: np.ndarray, length: np.ndarray, reach: float):
        """``radius`` plus the largest ``excess`` of a cell tip plus ``reach`` (the cell–gel contact
        reach and a margin for the gel's displacement) [µm] — for the ball the farthest tip's
        distance from the centre plus the reach — and its cell's index; a value above ``radius``
        means a cell can meet coarse gel (``excess`` is at most the distance from the region)."""
        if x.shape[0] == 0:
            return -math.inf, -1
        half = 0.5 * np.asarray(length, dtype=np.float64)[:, None] * np.asarray(n, dtype=np.float64)
        if self.height <= 0.0:  # the ball's distances, as before
            c = np.asarray(self.centre)
            d = np.maximum(np.linalg.norm(x + half - c, axis=1), np.linalg.norm(x - half - c, axis=1)) + reach
        else:
            d = self.radius + np.maximum(self.excess(x + half), self.excess(x - half)) + reach
        i = int(np.argmax(d))
        return float(d[i]), i


@functools.lru_cache(maxsize=16)
def _count_curve(region: FineRegion, lo: tuple, hi: tuple, cell: float):
    """(edges [µm], ∫ ρ₀a₀³ s⁻³ dV within each edge) of ``FineRegion.expected_count_within``."""
    c = np.asarray(region.centre)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    rmax = float(np.linalg.norm(corners - c, axis=1).max())
    step = 0.25 * cell
    edges = np.arange(0.0, rmax + 2.0 * step, step)
    hist = np.zeros(edges.shape[0])
    for pts, dv in region._grid(lo, hi, cell):
        r = np.linalg.norm(pts - c, axis=1)
        k = np.minimum(np.ceil(r / step).astype(np.int64), edges.shape[0] - 1)
        hist += np.bincount(k, weights=region.scale(pts) ** -3.0 * dv, minlength=edges.shape[0])
    return edges, np.cumsum(hist)
