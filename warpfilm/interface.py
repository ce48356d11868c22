"""The biofilm–gel interface as a local surface (issue 37; docs/analysis.md, "Interface").

``LocalInterface`` reconstructs the biofilm's outer envelope from the cells' bodies and gives
every cell its **normal depth** d (the distance from its centre to the nearest point of that
surface), the outward normal of the surface at that point, and the cell layers counted by depth.
It replaces the one least-squares ellipsoid of ``warpfilm.analysis.Interface`` (kept, and still
giving the source's self-similar long-axis distance (1 − λ)·a) where the shape is not an
ellipsoid: a flat lens on glass, a dome with a bleb.

Method (numpy only; every step is a result property):
1. The cells' spherocylinders, dilated by ``closing`` [µm], are rasterised on a voxel grid of
   ``spacing`` h [µm] (axis sampled at ≤ h, exact distance from voxel centres). On glass (G-II)
   the cells are mirrored through z = 0 first, so the glass is inside the shape and never
   counts as interface.
2. *Outside* = empty voxels seen from the grid's faces along ±x, ±y or ±z, grown a few steps
   into empty face-neighbours (reaches around corners). Cavities not connected to the outside
   stay inside.
3. The shape B = the complement of the outside dilated by ``closing`` (a morphological
   closing of the cells' bodies: gaps narrower than 2·closing between surface cells are
   filled, the envelope lies on the cells' outer surfaces).
4. Surface points = midpoints of the faces between B and the outside (z ≥ 0 on glass), merged
   to one per (2h)³ block; normals = −∇ of B box-blurred over ≈ closing, at the points.
5. Per cell: the nearest surface point P (the foot), d = (P − x)·N_P (the tangent-plane
   distance: exact for a plane, second order in the curvature), normal = N_P.
The symmetry axis of the shape (``symmetry_axis``) comes from the gyration tensor of B: the
principal axis whose variance is set apart from the other two (the short one of an oblate
lens, the long one of a prolate body); ẑ when the three agree within 10 %.
"""
from __future__ import annotations

import math

import numpy as np

from warpfilm.results import _computed_property, _Result, _ro

__all__ = ["LocalInterface", "bipolar_per_cell"]


def _box_blur(a: np.ndarray, w: int) -> np.ndarray:
    """Moving average over 2w + 1 voxels along every axis (edges: shrinking window)."""
    out = a.astype(np.float32)
    for ax in range(3):
        c = np.cumsum(out, axis=ax, dtype=np.float64)
        n = out.shape[ax]
        pad = [(0, 0)] * 3
        pad[ax] = (1, 0)
        c = np.pad(c, pad)
        hi = np.minimum(np.arange(n) + w + 1, n)
        lo = np.maximum(np.arange(n) - w, 0)
        num = np.take(c, hi, axis=ax) - np.take(c, lo, axis=ax)
        shape = [1, 1, 1]
        shape[ax] = n
        out = (num / (hi - lo).reshape(shape)).astype(np.float32)
    return out


def _shift_or(dst: np.ndarray, src: np.ndarray, off) -> None:
    """dst |= src shifted by the integer offset ``off`` (no wrap-around)."""
    sl_d, sl_s = [], []
    for o, n in zip(off, src.shape):
        if o >= 0:
            sl_d.append(slice(o, n))
            sl_s.append(slice(0, n - o))
        else:
            sl_d.append(slice(0, n + o))
            sl_s.append(slice(-o, n))
    dst[tuple(sl_d)] |= src[tuple(sl_s)]


def bipolar_per_cell(pos, director, centre, normal, axis, degenerate: float = 0.05):
    """s_b = ½(3|n̂′·r̂′| − 1) per cell (the source's formula): n̂ and r = x − centre projected on
    the tangent plane of ``normal``; where |r′| < ``degenerate``·|r| (r along the normal, e.g.
    on a sphere) r̂′ is the meridian of ``axis`` instead. Returns (s_b, r̂′) with r̂′ (n, 3)."""
    nrm = np.asarray(normal, dtype=np.float64)
    r = np.asarray(pos, dtype=np.float64) - centre
    tp = lambda v: v - np.einsum("ni,ni->n", v, nrm)[:, None] * nrm
    rp = tp(r)
    ax = np.asarray(axis, dtype=np.float64)
    meridian = tp(np.broadcast_to(ax, r.shape) * np.sign(r @ ax + 1e-300)[:, None])
    small = np.linalg.norm(rp, axis=1) < degenerate * np.linalg.norm(r, axis=1)
    rp[small] = meridian[small]
    npr = tp(np.asarray(director, dtype=np.float64))
    un = npr / np.maximum(np.linalg.norm(npr, axis=1), 1e-12)[:, None]
    ur = rp / np.maximum(np.linalg.norm(rp, axis=1), 1e-12)[:, None]
    return 0.5 * (3.0 * np.abs(np.einsum("ni,ni->n", un, ur)) - 1.0), ur


class LocalInterface(_Result):
    """The biofilm's outer envelope as a local surface; per cell its normal depth [µm], the
    outward surface normal at its foot point, and its layer (module docstring for the method).

    ``spacing`` h [µm]: voxel size (None: max(R̄/2, the size that keeps the grid under
    ``max_voxels``)); ``closing`` [µm]: gaps narrower than twice this are filled (1 µm: the
    spaces between packed rods of R = 0.8 µm, not a bleb's neck); ``layers``: the outer cell
    layers (``outer``: d < layers · 2R̄, i.e. three cell diameters for the source's "three
    outermost layers"; cells' centres lie ≈ R̄, 3R̄, 5R̄ deep in the first three).
    ``on_substrate``: G-II, the glass z = 0 is not interface."""

    def __init__(self, spacing: float | None = None, closing: float = 1.0, layers: int = 3, on_substrate: bool = True,
                 max_voxels: float = 1.2e7, propagate: int = 4):
        if spacing is not None and not spacing > 0:
            raise ValueError(f"LocalInterface: spacing must be > 0 µm (got {spacing})")
        if not closing >= 0:
            raise ValueError(f"LocalInterface: closing must be >= 0 µm (got {closing})")
        if int(layers) < 1:
            raise ValueError(f"LocalInterface: layers must be >= 1 (got {layers})")
        self.spacing, self.closing, self.layers, self.on_substrate = spacing, float(closing), int(layers), on_substrate
        self.max_voxels, self.propagate = float(max_voxels), int(propagate)

    def compute(self, frame):
        c = frame.cells
        pos = np.asarray(c["position"], dtype=np.float64)
        n = len(pos)
        if n == 0:
            raise ValueError("LocalInterface: the frame has no cells")
        d = np.asarray(c["director"], dtype=np.float64)
        L = np.asarray(c["length"], dtype=np.float64)
        R = np.asarray(c["radius"], dtype=np.float64)
        rbar = float(np.mean(R))
        rho = self.closing
        P, Dd, LL, RR = pos, d, L, R
        if self.on_substrate:
            flip = np.array([1.0, 1.0, -1.0])
            P, Dd = np.concatenate([pos, pos * flip]), np.concatenate([d, d * flip])
            LL, RR = np.concatenate([L, L]), np.concatenate([R, R])
        tips_lo = np.minimum(P - 0.5 * LL[:, None] * Dd, P + 0.5 * LL[:, None] * Dd) - RR[:, None]
        tips_hi = np.maximum(P - 0.5 * LL[:, None] * Dd, P + 0.5 * LL[:, None] * Dd) + RR[:, None]
        h = self.spacing
        pad0 = rho + 1e-9
        if h is None:
            ext = tips_hi.max(0) - tips_lo.min(0) + 2 * pad0 + 6 * 0.5 * rbar
            h = max(0.5 * rbar, float(np.prod(ext) / self.max_voxels) ** (1.0 / 3.0))
        pad = rho + 3.0 * h
        lo = tips_lo.min(0) - pad
        shape = tuple(int(v) for v in np.ceil((tips_hi.max(0) + pad - lo) / h).astype(int) + 1)
        if float(np.prod(shape)) > 4 * self.max_voxels:
            raise ValueError(f"LocalInterface: a grid of {shape} voxels at spacing {h:.3g} µm exceeds "
                             f"4·max_voxels = {4 * self.max_voxels:.3g}; raise spacing or max_voxels")
        occ = np.zeros(shape, dtype=bool)
        # (1) rasterise every body dilated by rho: balls of radius R + rho about axis samples at <= h
        ns = np.maximum(np.ceil(LL / h).astype(int) + 1, 1)
        cell_of = np.repeat(np.arange(len(P)), ns)
        start = np.cumsum(ns) - ns
        k = np.arange(len(cell_of)) - np.repeat(start, ns)
        frac = np.where(ns[cell_of] > 1, k / np.maximum(ns[cell_of] - 1, 1), 0.5) - 0.5
        samples = P[cell_of] + (frac * LL[cell_of])[:, None] * Dd[cell_of]
        rad = RR[cell_of] + rho
        kw = int(math.ceil(rad.max() / h)) + 1
        g = np.arange(-kw, kw + 2)
        offs = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        base = np.floor((samples - lo) / h).astype(np.int64)
        strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        chunk = max(1, int(4e6 // len(offs)))
        flat = occ.reshape(-1)
        for s0 in range(0, len(samples), chunk):
            b = base[s0:s0 + chunk]
            vox = b[:, None, :] + offs[None]
            ctr = lo + (vox + 0.5) * h
            inside = np.einsum("smk,smk->sm", ctr - samples[s0:s0 + chunk, None], ctr - samples[s0:s0 + chunk, None]) \
                <= (rad[s0:s0 + chunk, None]) ** 2
            v = vox[inside]
            ok = np.all((v >= 0) & (v < np.array(shape)), axis=1)
            flat[v[ok] @ strides] = True
        # (2) outside: empty voxels seen from a face along an axis, grown into empty neighbours
        seen = np.zeros(shape, dtype=bool)
        for ax in range(3):
            blocked = np.logical_or.accumulate(occ, axis=ax)
            seen |= ~blocked
            blocked = np.flip(np.logical_or.accumulate(np.flip(occ, axis=ax), axis=ax), axis=ax)
            seen |= ~blocked
        outside = seen & ~occ
        for _ in range(self.propagate):
            grown = outside.copy()
            for ax in range(3):
                for s in (-1, 1):
                    off = [0, 0, 0]
                    off[ax] = s
                    _shift_or(grown, outside, off)
            outside = grown & ~occ
        # (3) B = complement of outside dilated by rho (the closing of the bodies)
        if rho > 0:
            kr = int(math.ceil(rho / h))
            gr = np.arange(-kr, kr + 1)
            ball = np.stack(np.meshgrid(gr, gr, gr, indexing="ij"), -1).reshape(-1, 3)
            ball = ball[np.einsum("mk,mk->m", ball, ball) * h * h <= rho * rho + 1e-12]
            out_d = outside.copy()
            for o in ball:
                if o.any():
                    _shift_or(out_d, outside, tuple(int(x) for x in o))
        else:
            out_d = outside
        B = ~out_d
        # (4) surface points on the faces between B and the outside; normals from the blurred B
        pts = []
        for ax in range(3):
            sl0, sl1 = [slice(None)] * 3, [slice(None)] * 3
            sl0[ax], sl1[ax] = slice(0, -1), slice(1, None)
            q = np.argwhere(B[tuple(sl0)] != B[tuple(sl1)]).astype(np.float64) + 0.5
            q[:, ax] += 0.5  # the face between voxels i and i + 1 along ax
            pts.append(lo + q * h)
        S = np.concatenate(pts) if pts else np.zeros((0, 3))
        if self.on_substrate:
            S = S[S[:, 2] >= 0.0]
        if len(S) == 0:
            raise ValueError("LocalInterface: no surface found (grid too coarse for the colony?)")
        # merge to one point per (2h)^3 block
        key = np.floor((S - lo) / (2 * h)).astype(np.int64)
        _, inv_k, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv_k = inv_k.reshape(-1)
        Sm = np.zeros((len(cnt), 3))
        np.add.at(Sm, inv_k, S)
        Sm /= cnt[:, None]
        wb = max(1, int(round(max(rho, 2 * h) / h)))
        blur = _box_blur(B, wb)
        grad = np.stack(np.gradient(blur), axis=-1)
        # the gradient trilinearly interpolated at each point
        gsum = np.zeros_like(Sm)
        u = (Sm - lo) / h - 0.5
        i0 = np.floor(u).astype(int)
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    ii = np.clip(i0 + [dx, dy, dz], 0, np.array(shape) - 1)
                    wgt = np.prod(1.0 - np.abs(u - ii), axis=1).clip(0)
                    gsum += wgt[:, None] * grad[ii[:, 0], ii[:, 1], ii[:, 2]]
        Nm = -gsum / np.maximum(np.linalg.norm(gsum, axis=1), 1e-12)[:, None]
        # (5) per cell: nearest surface point, tangent-plane distance
        foot = np.empty(n, dtype=np.int64)
        s2 = np.einsum("ij,ij->i", Sm, Sm)
        cb = max(1, int(2e7 // max(len(Sm), 1)))
        for c0 in range(0, n, cb):
            x = pos[c0:c0 + cb]
            d2 = s2[None, :] - 2.0 * x @ Sm.T
            foot[c0:c0 + cb] = np.argmin(d2, axis=1)
        Pf, Nf = Sm[foot], Nm[foot]
        depth = np.einsum("ni,ni->n", Pf - pos, Nf)
        # symmetry axis from the gyration tensor of B
        vox = np.argwhere(B)
        if len(vox) > 400000:
            vox = vox[:: len(vox) // 400000 + 1]
        xyz = lo + (vox + 0.5) * h
        ctr = xyz.mean(0)
        if self.on_substrate:
            ctr[2] = 0.0
        gyr = np.cov((xyz - ctr).T, bias=True)
        w, v = np.linalg.eigh(gyr)  # ascending
        if (w[2] - w[0]) < 0.1 * w[2]:
            axis, kind = np.array([0.0, 0.0, 1.0]), "sphere"
        elif (w[1] - w[0]) > (w[2] - w[1]):
            axis, kind = v[:, 0], "oblate"
        else:
            axis, kind = v[:, 2], "prolate"
        if axis[np.argmax(np.abs(axis))] < 0:
            axis = -axis
        self._h, self._lo, self._shape = h, lo, shape
        self._surface_points, self._surface_normals = Sm, Nm
        self._depth, self._normal, self._foot = depth, Nf, Pf
        self._centre, self._axis, self._kind, self._gyration = ctr, axis, kind, np.sqrt(np.maximum(w[::-1], 0))
        self._rbar = rbar
        self._outer = depth < self.layers * 2.0 * rbar
        self._layer = np.clip(np.floor(np.maximum(depth, 0.0) / (2.0 * rbar)), 0, None).astype(int)
        self._volume = float(B.sum()) * h**3 / (2.0 if self.on_substrate else 1.0)
        self._done = True
        return self

    @_computed_property
    def spacing_used(self):
        """voxel size h [µm]"""
        return self._h

    @_computed_property
    def depth(self):
        """(n,) normal depth of each cell's centre below the envelope [µm] (> 0 inside)"""
        return _ro(self._depth)

    @_computed_property
    def normal(self):
        """(n,3) outward unit normal of the surface at each cell's foot point"""
        return _ro(self._normal)

    @_computed_property
    def foot(self):
        """(n,3) each cell's nearest surface point [µm]"""
        return _ro(self._foot)

    @_computed_property
    def surface_points(self):
        """(m,3) surface points [µm] (one per (2h)³ block)"""
        return _ro(self._surface_points)

    @_computed_property
    def surface_normals(self):
        """(m,3) outward unit normals at ``surface_points``"""
        return _ro(self._surface_normals)

    @_computed_property
    def centre(self):
        """(3,) centroid of the shape [µm] (z = 0, the glass, on a substrate)"""
        return _ro(self._centre)

    @_computed_property
    def symmetry_axis(self):
        """(3,) unit axis of the shape (oblate: the short axis; prolate: the long one; ẑ when round)"""
        return _ro(self._axis)

    @_computed_property
    def shape_kind(self):
        """'oblate', 'prolate' or 'sphere' (gyration radii within 10 %)"""
        return self._kind

    @_computed_property
    def gyration_radii(self):
        """(3,) √ of the gyration tensor's eigenvalues, descending [µm] (mirrored shape on glass)"""
        return _ro(self._gyration)

    @_computed_property
    def outer(self):
        """(n,) bool: d < layers · 2R̄ (the outermost ``layers`` cell layers)"""
        return _ro(self._outer)

    @_computed_property
    def layer(self):
        """(n,) cell layer by depth, ⌊max(d, 0) / 2R̄⌋ (0 = the outermost)"""
        return _ro(self._layer)

    @_computed_property
    def volume(self):
        """volume inside the envelope [µm³] (the upper half on glass)"""
        return self._volume
