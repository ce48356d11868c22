"""Profiles and stress-orientation observables for the source paper's figures (issue 30),
built on ``warpfilm.analysis`` (docs/model.md §10–11; docs/analysis.md, "Profiles").

This module owns what ``warpfilm.analysis`` leaves to the reader of a frame: profiles against
the distance from the biofilm–gel interface along self-similar ellipsoid shells
(``ShellProfile``) and the bipolar boundary layer read from them
(``boundary_layer_thickness``); per-cell stress anisotropy, the principal stress direction
and its alignment with the director, with a bottom-layer summary (``StressAnisotropy``); the
alignment and mean τ_eq over the frames of a run after t₀ (``alignment_series``); and the
height of the bleb grown into a patterned gel's soft cylinder (``bleb_height``). It imports
only numpy and ``warpfilm.analysis`` and reuses its ``Interface``, ``BipolarOrder``,
``StressInvariants`` and ``q_tensor``; results follow its style (construct with parameters,
``.compute(frame)`` returns self, read-only results). Lengths in µm, stresses in Pa, time in s.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from warpfilm.analysis import (
    BipolarOrder,
    Interface,
    StressInvariants,
    _computed_property,
    _order,
    _Result,
    _ro,
    q_tensor,
)

__all__ = ["ShellProfile", "BoundaryLayer", "boundary_layer_thickness", "StressAnisotropy", "alignment_series",
           "bleb_height", "QUANTITIES", "DEFAULT_DL"]

#: quantities a ``ShellProfile`` can bin: pressure p and τ_eq [Pa] (need the frame's
#: ``stress``), the per-cell bipolar order s_b and the shell's nematic order S
QUANTITIES = ("pressure", "tau_eq", "S_b", "S")
#: shell thickness ΔL [µm] per quantity when ``dl`` is not given (the source: 0.2 µm for the
#: order, 1 µm for the stress)
DEFAULT_DL = {"pressure": 1.0, "tau_eq": 1.0, "S_b": 0.2, "S": 0.2}


def _tangent_frame(it: Interface, pos: np.ndarray, degenerate: float = 0.05) -> np.ndarray:
    """(n,3,3) per-cell local frame, columns (normal, bipolar tangent, normal × tangent): the
    normal of the self-similar ellipsoid through the cell and the tangent r̂′ that
    ``BipolarOrder`` compares the director with (the same meridian fallback where r′ vanishes)."""
    nrm = np.asarray(it.normal, dtype=np.float64)
    r = pos - it.centre
    tp = lambda v: v - np.einsum("ni,ni->n", v, nrm)[:, None] * nrm
    rp = tp(r)
    ax = it.rotation[:, 0] if it.axes[0] > 1.05 * it.axes[2] else np.array([0.0, 0.0, 1.0])
    meridian = tp(np.broadcast_to(ax, r.shape) * np.sign(r @ ax + 1e-300)[:, None])
    small = np.linalg.norm(rp, axis=1) < degenerate * np.linalg.norm(r, axis=1)
    rp[small] = meridian[small]
    t = rp / np.maximum(np.linalg.norm(rp, axis=1), 1e-12)[:, None]
    return np.stack([nrm, t, np.cross(nrm, t)], axis=2)


class ShellProfile(_Result):
    """Per-shell mean and count of p, τ_eq, s_b and S against the distance from the interface.

    Distance (the source's self-similar ellipsoids): ``Interface`` fits the ellipsoid E through
    the surface cells (on glass, G-II, mirrored through z = 0 with the centre on the glass, so
    only the upper half is data); the cell at ellipsoidal level λ_i lies on the self-similar
    ellipsoid λ_i·E, and its distance from the interface is **d_i = (1 − λ_i)·a** with a the
    long semi-axis of E — the difference of the long axes of E and of the ellipsoid through the
    cell (docs/model.md §11). d is exact depth along every radius of a sphere, and along the
    long axis of an ellipsoid (shallower elsewhere by the axis ratio). Surface cells just
    outside the least-squares fit have d < 0 and are counted in the first shell.

    Shells: shell k holds the cells with k·ΔL ≤ max(d, 0) < (k + 1)·ΔL; ``dl`` is one ΔL for
    all quantities, a dict per quantity, or None for ``DEFAULT_DL`` (0.2 µm for S_b and S, 1 µm
    for p and τ_eq). Per shell: p and τ_eq are the means of ``StressInvariants``; S_b the mean
    of ``BipolarOrder.per_cell`` s_b = ½(3|n̂′·r̂′| − 1); S the largest eigenvalue of ⟨Q⟩ with
    each cell's Q = (3n̂n̂ − I)/2 expressed in its local frame (normal, r̂′, normal × r̂′), the
    shell analogue of ``Nematic.order_projected`` (1 for any order that is the same relative to
    the surface everywhere — meridional, azimuthal or radial — and ~1/√N for random directors).
    Empty shells are NaN with count 0. Note: for random directors s_b averages to
    ½(6/π − 1) ≈ 0.455, not 0 (the in-plane angle of a projected random director is uniform).
    """

    def __init__(self, interface: Interface | None = None, dl: float | dict | None = None,
                 quantities: tuple | None = None, degenerate: float = 0.05):
        self.interface = interface or Interface()
        self.dl, self.quantities, self.degenerate = dl, quantities, degenerate

    def _dl(self, q):
        if self.dl is None:
            return DEFAULT_DL[q]
        if isinstance(self.dl, dict):
            return float(self.dl.get(q, DEFAULT_DL[q]))
        return float(self.dl)

    def compute(self, frame):
        c = frame.cells
        qs = self.quantities
        if qs is None:
            qs = QUANTITIES if "stress" in c else ("S_b", "S")
        qs = tuple(qs)
        bad = [q for q in qs if q not in QUANTITIES]
        if bad:
            raise ValueError(f"unknown quantities {bad}; choose from {QUANTITIES}")
        pos = np.asarray(c["position"], dtype=np.float64)
        per_cell = {}
        if "S_b" in qs:
            per_cell["S_b"] = np.asarray(BipolarOrder(self.interface, degenerate=self.degenerate).compute(frame).per_cell)
        else:
            self.interface.compute(frame)
        it = self.interface
        if "pressure" in qs or "tau_eq" in qs:
            si = StressInvariants().compute(frame)
            per_cell["pressure"], per_cell["tau_eq"] = np.asarray(si.pressure), np.asarray(si.tau_eq)
        if "S" in qs:
            fr = _tangent_frame(it, pos, self.degenerate)
            per_cell["S"] = np.einsum("nji,njk,nkl->nil", fr, q_tensor(c["director"]), fr)
        self._radius = float(it.axes[0])
        self._distance = (1.0 - np.asarray(it.level)) * self._radius
        dpos = np.maximum(self._distance, 0.0)
        self._edges, self._mean, self._count = {}, {}, {}
        for q in qs:
            dl = self._dl(q)
            k = np.floor(dpos / dl).astype(int)
            nb = int(k.max()) + 1 if len(k) else 0
            cnt = np.bincount(k, minlength=nb).astype(np.float64)
            v = per_cell[q]
            if q == "S":
                acc = np.zeros((nb, 3, 3))
                np.add.at(acc, k, v)
                mean = np.full(nb, np.nan)
                ok = cnt > 0
                if ok.any():
                    mean[ok], _ = _order(acc[ok] / cnt[ok, None, None])
            else:
                with np.errstate(invalid="ignore", divide="ignore"):
                    mean = np.bincount(k, weights=v, minlength=nb) / cnt
            self._edges[q], self._mean[q], self._count[q] = dl * np.arange(nb + 1), mean, cnt.astype(int)
        self._qs = qs
        self._done = True
        return self

    @_computed_property
    def quantities_computed(self):
        """tuple of the binned quantities"""
        return self._qs

    @_computed_property
    def distance(self):
        """(n,) d_i = (1 − λ_i)·a [µm] from the interface (negative just outside the fit)"""
        return _ro(self._distance)

    @_computed_property
    def radius(self):
        """R_biofilm = a, the long semi-axis of the fitted interface [µm]"""
        return self._radius

    @_computed_property
    def edges(self):
        """{quantity: (nshell + 1,) shell edges in d [µm], from 0 (the interface) inwards}"""
        return {q: _ro(v) for q, v in self._edges.items()}

    @_computed_property
    def centres(self):
        """{quantity: (nshell,) shell mid-depths [µm]}"""
        return {q: _ro(0.5 * (v[1:] + v[:-1])) for q, v in self._edges.items()}

    @_computed_property
    def mean(self):
        """{quantity: (nshell,) per-shell mean (S: order of the mean Q), NaN if empty}"""
        return {q: _ro(v) for q, v in self._mean.items()}

    @_computed_property
    def count(self):
        """{quantity: (nshell,) cells per shell}"""
        return {q: _ro(v) for q, v in self._count.items()}


class BoundaryLayer(NamedTuple):
    """Thickness d of the bipolar boundary layer [µm], d / R_biofilm and R_biofilm [µm]."""

    thickness: float
    relative: float
    radius: float


def boundary_layer_thickness(profile: ShellProfile, threshold: float = 0.4, min_count: int = 5) -> BoundaryLayer:
    """The bipolar boundary layer from a computed ``ShellProfile`` with S_b: scanning the S_b
    shells from the interface inwards (skipping shells of fewer than ``min_count`` cells), d is
    the depth of the outer edge of the first shell whose mean S_b < ``threshold`` (0 if the
    outermost one is; the depth of the deepest shell's inner edge if none is). Returned with
    d / R_biofilm, R_biofilm = ``profile.radius`` (the long semi-axis, so d / R = 1 − λ of the
    inner ellipsoid). Per shell, unlike ``BipolarOrder.boundary_layer`` (the running S_b from
    the interface); use ΔL = 0.2 µm (the default for S_b) as the source does."""
    if "S_b" not in profile.quantities_computed:
        raise KeyError("the profile has no S_b: compute it with 'S_b' among the quantities")
    edges, mean, cnt = profile.edges["S_b"], profile.mean["S_b"], profile.count["S_b"]
    R = profile.radius
    full = cnt >= min_count
    if not full.any():
        return BoundaryLayer(float("nan"), float("nan"), R)
    below = np.flatnonzero(full & (mean < threshold))
    d = float(edges[below[0]]) if len(below) else float(edges[np.flatnonzero(full)[-1] + 1])
    return BoundaryLayer(d, d / R if R > 0 else float("nan"), R)


class StressAnisotropy(_Result):
    """Per-cell stress anisotropy, principal stress direction and its alignment with the
    director, and the bottom layer's share of vertical principal directions (G-II).

    α_σ = (σ₁ − σ₃)/(|σ₁| + |σ₃|) of the principal stresses σ₁ ≥ σ₂ ≥ σ₃ (``StressInvariants``;
    docs/model.md §10 names α_σ without a formula): 0 for isotropic, 1 for uniaxial or
    mixed-sign stress. n̂_σ (``direction``): with ``which="magnitude"`` (default) the
    eigenvector of the principal stress of largest magnitude — in a compressed biofilm (all
    σ < 0) the most compressive one, n̂₃; a tie |σ₁| = |σ₃| takes n̂₃ — and with
    ``which="first"`` the most tensile n̂₁ of ``StressInvariants`` (the one its
    ``alignment`` and ``TimeSeries.mean_alignment`` use). ``alignment`` = |n̂_c · n̂_σ|.
    Bottom layer (``on_substrate``): cells whose centre has z < R_i + ``bottom_tol`` (R_i the
    cell radius, glass at z = 0); ``bottom_vertical_fraction`` is the fraction of them with
    |n̂_σ,z| > ``vertical`` (1/√2: n̂_σ within 45° of ẑ), NaN without bottom cells."""

    def __init__(self, which: str = "magnitude", on_substrate: bool = True, bottom_tol: float = 0.2,
                 vertical: float = 1.0 / math.sqrt(2.0)):
        if which not in ("magnitude", "first"):
            raise ValueError("which is 'magnitude' or 'first'")
        self.which, self.on_substrate, self.bottom_tol, self.vertical = which, on_substrate, bottom_tol, vertical

    def compute(self, frame):
        c = frame.cells
        si = StressInvariants().compute(frame)
        w = np.asarray(si.principal)
        n1, n3 = np.asarray(si.n1), np.asarray(si.n3)
        if self.which == "first":
            nd = n1.copy()
        else:
            nd = np.where((np.abs(w[:, 0]) > np.abs(w[:, 2]))[:, None], n1, n3)
        self._principal, self._aniso, self._dir = w, np.asarray(si.anisotropy), nd
        self._align = np.abs(np.einsum("ni,ni->n", nd, np.asarray(c["director"], dtype=np.float64)))
        z, R = np.asarray(c["position"], dtype=np.float64)[:, 2], np.asarray(c["radius"], dtype=np.float64)
        self._bottom = (z < R + self.bottom_tol) if self.on_substrate else np.zeros(len(z), bool)
        nb = int(self._bottom.sum())
        self._bfrac = float(np.mean(np.abs(nd[self._bottom, 2]) > self.vertical)) if nb else float("nan")
        self._done = True
        return self

    @_computed_property
    def principal(self):
        """(n,3) σ₁ ≥ σ₂ ≥ σ₃ [Pa]"""
        return _ro(self._principal)

    @_computed_property
    def anisotropy(self):
        """(n,) α_σ ∈ [0, 1]"""
        return _ro(self._aniso)

    @_computed_property
    def direction(self):
        """(n,3) n̂_σ (sign arbitrary)"""
        return _ro(self._dir)

    @_computed_property
    def alignment(self):
        """(n,) |n̂_c · n̂_σ|"""
        return _ro(self._align)

    @_computed_property
    def mean_alignment(self):
        """⟨|n̂_c · n̂_σ|⟩ over all cells (NaN without cells)"""
        return float(self._align.mean()) if len(self._align) else float("nan")

    @_computed_property
    def bottom(self):
        """(n,) bool, the bottom layer"""
        return _ro(self._bottom)

    @_computed_property
    def bottom_count(self):
        return int(self._bottom.sum())

    @_computed_property
    def bottom_vertical_fraction(self):
        """fraction of bottom-layer cells with |n̂_σ,z| > ``vertical``"""
        return self._bfrac


def alignment_series(run, t0: float, which: str = "magnitude"):
    """α(t) = ⟨|n̂_c · n̂_σ|⟩ (``StressAnisotropy``, n̂_σ by ``which``) and the mean τ_eq
    [Pa] over the cells of every frame with time ≥ ``t0`` [s] (the scene's
    ``compression.start``); ``run`` is anything with ``.frames`` (``warpfilm.open_run``) or a
    sequence of frames. Returns arrays (t [s], alpha, tau_eq_mean); frames without cells give
    NaN; frames without ``stress`` raise KeyError."""
    frames = run.frames if hasattr(run, "frames") else run
    t, alpha, tau = [], [], []
    for fr in frames:
        if fr.time < t0:
            continue
        t.append(float(fr.time))
        if len(fr.cells["position"]) == 0:
            alpha.append(float("nan"))
            tau.append(float("nan"))
            continue
        alpha.append(StressAnisotropy(which=which, on_substrate=False).compute(fr).mean_alignment)
        tau.append(float(np.mean(StressInvariants().compute(fr).tau_eq)))
    return np.array(t), np.array(alpha), np.array(tau)


def bleb_height(frame, axis_xy=(0.0, 0.0), radius: float = 20.0, quantile: float = 0.95) -> float:
    """Height of the bleb grown into a patterned gel's soft cylinder [µm]: the ``quantile``
    (0.95; 1 for the maximum) of the cell tops z_top = z + ½L|n_z| + R over the cells whose
    centre lies within ``radius`` of the vertical axis through ``axis_xy`` (the cylinder's
    footprint; 20 µm in the paper-size scene, 6 µm in ``patterned-gel-small``), minus the same
    statistic over the annulus radius ≤ ρ < 2·radius. NaN when either region has no cells."""
    c = frame.cells
    pos, d = np.asarray(c["position"], dtype=np.float64), np.asarray(c["director"], dtype=np.float64)
    L, R = np.asarray(c["length"], dtype=np.float64), np.asarray(c["radius"], dtype=np.float64)
    top = pos[:, 2] + 0.5 * L * np.abs(d[:, 2]) + R
    rho = np.hypot(pos[:, 0] - axis_xy[0], pos[:, 1] - axis_xy[1])
    inside, ring = rho < radius, (rho >= radius) & (rho < 2.0 * radius)
    if not inside.any() or not ring.any():
        return float("nan")
    return float(np.quantile(top[inside], quantile) - np.quantile(top[ring], quantile))
