"""The biofilm's shape, docs/model.md §10–11 (part of the ``warpfilm.analysis`` API, re-exported
there): count, radius, height, aspect ratio, and the contact angle at the glass by three named
estimators — the cross-section's tangent at the contact line (the default, ``contact_angle_tangent``),
the spherical cap through the cells' centres and through their tips — and the symmetry-axis
coordinates every profile uses (``_axis_coords``)."""
from __future__ import annotations

import math

import numpy as np

from .results import _computed_property, _Result, _ro  # noqa: F401


def _axis_coords(pos, on_substrate: bool):
    """Cylindrical coordinates about the biofilm axis: origin at the x–y centre of mass,
    z from the glass (G-II) or from the centre of mass (no substrate)."""
    cx, cy = pos[:, 0].mean(), pos[:, 1].mean()
    dx, dy = pos[:, 0] - cx, pos[:, 1] - cy
    z = pos[:, 2] if on_substrate else pos[:, 2] - pos[:, 2].mean()
    return np.hypot(dx, dy), np.arctan2(dy, dx), z, np.array([cx, cy])


def _circle_tangent_angle(z, rho):
    """Contact angle [deg] at z = 0 of the circle fitted (algebraically) to the profile points
    (ρ, z): the angle inside the biofilm between the glass and the circle's tangent where its
    outer branch meets z = 0 (90° + for an overhang). NaN if the circle does not reach z = 0."""
    A = np.c_[2.0 * rho, 2.0 * z, np.ones(len(z))]
    sol, *_ = np.linalg.lstsq(A, rho * rho + z * z, rcond=None)
    rc, zc = sol[0], sol[1]
    r2 = sol[2] + rc * rc + zc * zc
    if not r2 > zc * zc:
        return float("nan")
    r0 = rc + math.sqrt(r2 - zc * zc)
    return math.degrees(math.atan2(1.0, -zc / (r0 - rc)))


def contact_angle_tangent(pos, director, length, radius, n_sectors: int = 12, dz: float = 0.25,
                          window: float = 1.0, max_window: float = math.inf):
    """The source's contact angle: the tangent of the biofilm's cross-section at the contact
    line [deg]. Per azimuthal sector (``n_sectors`` about the x–y centre of mass; each a
    cross-section) the outer envelope ρ(z) of the cells' bodies (each rod as balls of radius R
    along its axis, spaced ≤ 0.2 µm) in z steps of ``dz`` [µm] over z ∈ [2R̄, 2R̄ + w], w =
    ``window``·(H − 2R̄) within [1, ``max_window``] µm (above the bottom cells' rounding, H the
    top; the default 1: the whole profile); a circle fitted to it (the goniometer's circle fit
    of a drop profile), its tangent at z = 0 → θ. Returns (median over sectors, the per-sector
    angles); NaN with fewer than 3 sectors of ≥ 4 profile points. A local window (0.5, the
    lower half) is exact on a smooth cap but unstable on a ragged colony (docs/analysis.md)."""
    pos, d = np.asarray(pos, dtype=np.float64), np.asarray(director, dtype=np.float64)
    L, R = np.asarray(length, dtype=np.float64), np.asarray(radius, dtype=np.float64)
    if len(pos) == 0:
        return float("nan"), np.zeros(0)
    cx, cy = pos[:, 0].mean(), pos[:, 1].mean()
    ns = np.maximum(np.ceil(L / 0.2).astype(int) + 1, 1)
    cell = np.repeat(np.arange(len(pos)), ns)
    k = np.arange(len(cell)) - np.repeat(np.cumsum(ns) - ns, ns)
    frac = np.where(ns[cell] > 1, k / np.maximum(ns[cell] - 1, 1), 0.5) - 0.5
    p = pos[cell] + (frac * L[cell])[:, None] * d[cell]
    r = R[cell]
    rho = np.hypot(p[:, 0] - cx, p[:, 1] - cy)
    phi = np.arctan2(p[:, 1] - cy, p[:, 0] - cx)
    sec = np.clip(((phi + math.pi) / (2 * math.pi) * n_sectors).astype(int), 0, n_sectors - 1)
    H = float(np.max(p[:, 2] + r))
    zl = 2.0 * float(np.mean(R))
    w = min(max(window * (H - zl), 1.0), max_window)
    zs = np.arange(zl, zl + w + 1e-9, dz)
    angles = []
    for s in range(n_sectors):
        m = sec == s
        if not m.any():
            continue
        dzm = zs[:, None] - p[m, 2][None]
        rr = r[m][None]
        ext = np.where(np.abs(dzm) < rr, rho[m][None] + np.sqrt(np.maximum(rr * rr - dzm * dzm, 0.0)), -np.inf)
        env = ext.max(1)
        ok = np.isfinite(env)
        if ok.sum() >= 4:
            angles.append(_circle_tangent_angle(zs[ok], env[ok]))
    angles = np.array(angles)
    good = angles[np.isfinite(angles)]
    return (float(np.median(good)) if len(good) >= 3 else float("nan")), angles


class Shape(_Result):
    """Cell count; radius (largest horizontal distance of a cell tip from the biofilm axis)
    and height (highest tip above the glass, or the vertical extent without substrate) [µm];
    aspect ratio height/radius; fraction of vertical cells (|n_z| > ``vertical``); the contact
    angle at the substrate [deg] by three named estimators:
    ``contact_angle`` = ``contact_angle_tangent`` (the default, the source's: the tangent of the
    cross-section at the contact line, ``contact_angle_tangent()``); ``contact_angle_cap`` =
    2 atan(h/r_b) of the spherical cap through the cell centres (h = max z − min z of centres,
    r_b = largest horizontal distance of a centre in the lowest layer; the default before
    issue 37); ``contact_angle_tips`` = 2 atan(height/radius) of the cap through the tips."""

    def __init__(self, vertical: float = 0.8, on_substrate: bool = True):
        self.vertical, self.on_substrate = vertical, on_substrate

    def compute(self, frame):
        c = frame.cells
        pos, d = np.asarray(c["position"], dtype=np.float64), np.asarray(c["director"], dtype=np.float64)
        L, R = np.asarray(c["length"], dtype=np.float64), np.asarray(c["radius"], dtype=np.float64)
        self._n = len(pos)
        r, _, _, axis = _axis_coords(pos, self.on_substrate)
        tips = np.concatenate([pos + 0.5 * L[:, None] * d, pos - 0.5 * L[:, None] * d])
        rr = np.concatenate([R, R])
        self._radius = float(np.max(np.hypot(tips[:, 0] - axis[0], tips[:, 1] - axis[1]) + rr))
        top = float(np.max(tips[:, 2] + rr))
        self._height = top if self.on_substrate else top - float(np.min(tips[:, 2] - rr))
        self._aspect = self._height / self._radius
        zc = pos[:, 2]
        h = zc.max() - zc.min()
        low = zc < zc.min() + float(np.mean(R))
        rb = float(r[low].max()) if low.any() else 0.0
        nan = float("nan")
        self._angle_cap = math.degrees(2.0 * math.atan2(h, rb)) if self.on_substrate and rb > 0 else nan
        self._angle_tips = math.degrees(2.0 * math.atan2(self._height, self._radius)) if self.on_substrate else nan
        if self.on_substrate:
            self._angle_tan, self._angle_sectors = contact_angle_tangent(pos, d, L, R)
        else:
            self._angle_tan, self._angle_sectors = nan, np.zeros(0)
        self._vfrac = float(np.mean(np.abs(d[:, 2]) > self.vertical))
        self._done = True
        return self

    @_computed_property
    def count(self):
        return self._n

    @_computed_property
    def radius(self):
        """µm"""
        return self._radius

    @_computed_property
    def height(self):
        """µm"""
        return self._height

    @_computed_property
    def aspect_ratio(self):
        return self._aspect

    @_computed_property
    def contact_angle(self):
        """deg, the cross-section's tangent at the contact line (= ``contact_angle_tangent``)"""
        return self._angle_tan

    @_computed_property
    def contact_angle_tangent(self):
        """deg, median over the azimuthal cross-sections"""
        return self._angle_tan

    @_computed_property
    def contact_angle_sectors(self):
        """per-sector tangent angles [deg]"""
        return _ro(self._angle_sectors)

    @_computed_property
    def contact_angle_cap(self):
        """deg, 2 atan(h/r_b) of the cap through the cell centres"""
        return self._angle_cap

    @_computed_property
    def contact_angle_tips(self):
        """deg, 2 atan(height/radius) of the cap through the tips"""
        return self._angle_tips

    @_computed_property
    def vertical_fraction(self):
        return self._vfrac
