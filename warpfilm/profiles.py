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
from warpfilm.interface import LocalInterface, bipolar_per_cell

__all__ = ["ShellProfile", "BoundaryLayer", "boundary_layer_thickness", "StressAnisotropy", "alignment_series",
           "bleb_height", "QUANTITIES", "DEFAULT_DL", "StressShells", "STRESS_KEYS", "over_seeds", "shell_report"]

#: quantities a ``ShellProfile`` can bin: pressure p and τ_eq [Pa] (need the frame's
#: ``stress``), the per-cell bipolar order s_b and the shell's nematic order S
QUANTITIES = ("pressure", "tau_eq", "S_b", "S")
#: shell thickness ΔL [µm] per quantity when ``dl`` is not given (the source: 0.2 µm for the
#: order, 1 µm for the stress)
DEFAULT_DL = {"pressure": 1.0, "tau_eq": 1.0, "S_b": 0.2, "S": 0.2}


def _tangent_frame(it, pos: np.ndarray, degenerate: float | None = None) -> np.ndarray:
    """(n,3,3) per-cell local frame, columns (normal, bipolar tangent, normal × tangent): the
    interface's normal at the cell and the tangent r̂′ that ``BipolarOrder`` compares the
    director with (the same meridian fallback where r′ vanishes)."""
    nrm = np.asarray(it.normal, dtype=np.float64)
    if isinstance(it, LocalInterface):
        ax = np.asarray(it.symmetry_axis)
    else:
        ax = it.rotation[:, 0] if it.axes[0] > 1.05 * it.axes[2] else np.array([0.0, 0.0, 1.0])
    if degenerate is None:  # as BipolarOrder
        degenerate = 0.25 if isinstance(it, LocalInterface) else 0.05
    _, t = bipolar_per_cell(pos, np.broadcast_to([1.0, 0.0, 0.0], pos.shape), np.asarray(it.centre), nrm, ax, degenerate)
    return np.stack([nrm, t, np.cross(nrm, t)], axis=2)


class ShellProfile(_Result):
    """Per-shell mean and count of p, τ_eq (= √(3J₂), the mean of per-cell values; the shell's
    tensor invariants are ``StressShells``'), s_b and S against the distance from the interface.

    Distance: with a ``LocalInterface`` (the default since issue 37) each cell's normal depth
    below the reconstructed envelope, ``radius`` = the largest distance of a surface point from
    the shape's centre. With an ellipsoid ``Interface`` (the definition before, named the
    *self-similar long-axis distance*; the source's self-similar ellipsoids): ``Interface`` fits the ellipsoid E through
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

    def __init__(self, interface=None, dl: float | dict | None = None,
                 quantities: tuple | None = None, degenerate: float | None = None):
        self.interface = interface or LocalInterface()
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
        if isinstance(it, LocalInterface):
            self._radius = float(np.max(np.linalg.norm(np.asarray(it.surface_points) - it.centre, axis=1)))
            self._distance = np.asarray(it.depth, dtype=np.float64)
        else:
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
    mixed-sign stress. n̂_σ (``direction``): with ``which="first"`` (the default since issue 37:
    the source's α = |n̂₁·n̂_c|) the most tensile n̂₁ of ``StressInvariants`` (the one its
    ``alignment`` and ``TimeSeries.mean_alignment`` use); with ``which="magnitude"`` the
    eigenvector of the principal stress of largest magnitude — in a compressed biofilm (all
    σ < 0) the most compressive one, n̂₃; a tie |σ₁| = |σ₃| takes n̂₃. ``alignment`` = |n̂_c · n̂_σ|.
    Bottom layer (``on_substrate``): cells whose centre has z < R_i + ``bottom_tol`` (R_i the
    cell radius, glass at z = 0); ``bottom_vertical_fraction`` is the fraction of them with
    |n̂_σ,z| > ``vertical`` (1/√2: n̂_σ within 45° of ẑ), NaN without bottom cells."""

    def __init__(self, which: str = "first", on_substrate: bool = True, bottom_tol: float = 0.2,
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


def alignment_series(run, t0: float, which: str = "first"):
    """α(t) = ⟨|n̂_c · n̂_σ|⟩ (``StressAnisotropy``, n̂_σ by ``which``, the first principal
    direction by default) and the mean τ_eq = √(3J₂) [Pa] over the cells of every frame with time ≥ ``t0`` [s] (the scene's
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


#: the stress invariants of a shell, by name (both τ conventions, named; docs/analysis.md)
STRESS_KEYS = ("pressure_Pa", "tau_vm_Pa", "tau_J2_Pa")


def _invariants(sig: np.ndarray):
    """(p, √(3J₂), √J₂) of symmetric tensors (..., 3, 3) [Pa]."""
    tr = np.trace(sig, axis1=-2, axis2=-1)
    dev = sig - (tr / 3.0)[..., None, None] * np.eye(3)
    j2 = 0.5 * np.einsum("...ij,...ij->...", dev, dev)
    return -tr / 3.0, np.sqrt(3.0 * j2), np.sqrt(j2)


class StressShells(_Result):
    """Stress per shell of depth from the interface, two ways, for the whole biofilm and, on
    glass, without and only the glass-touching cells (issue 37; docs/analysis.md, "Shells").

    Shells: k·``dl`` ≤ d < (k + 1)·``dl`` of the cells' normal depth d below the envelope
    (``LocalInterface``; d < 0 in shell 0). Per shell and series:
    - **tensor** — the invariants of the shell's stress: σ̄ = Σ V_i σ_i / Σ V_i (the virial
      stress of the region the cells fill, V_i = 4/3 πR³ + πR²L), then p = −tr σ̄/3,
      ``tau_vm`` = √(3J₂(σ̄)) (von Mises) and ``tau_J2`` = √J₂(σ̄);
    - **cell** — the mean of the per-cell invariants (``StressInvariants``; what ``ShellProfile``
      and the project's profiles before issue 37 report).
    Each with a ``ci`` (95 %) percentile interval from ``n_boot`` bootstrap resamples of the
    shell's cells (NaN below 2 cells; ``seed`` fixes them). Series: ``all``; on glass also
    ``above_glass`` (cells not touching the glass) and ``glass`` (those touching it:
    ``warpfilm.observables.OnGlass``, lowest point within ``glass_tol`` µm of z = 0). Across
    runs (seeds) use ``over_seeds`` (a t interval per shell). ``cells`` is the per-cell table
    (shell index, local depth, the self-similar long-axis distance, glass flag, volume,
    invariants, s_b, σ components) from which every shell value can be recomputed."""

    def __init__(self, interface=None, dl: float = 1.0, glass_tol: float = 0.1, n_boot: int = 1000,
                 ci: float = 0.95, seed: int = 0):
        if not dl > 0:
            raise ValueError(f"StressShells: dl must be > 0 µm (got {dl})")
        if not 0 < ci < 1:
            raise ValueError(f"StressShells: ci must be in (0, 1) (got {ci})")
        self.interface = interface or LocalInterface()
        self.dl, self.glass_tol, self.n_boot, self.ci, self.seed = float(dl), glass_tol, int(n_boot), ci, seed

    def compute(self, frame):
        from warpfilm.observables import OnGlass

        c = frame.cells
        if "stress" not in c:
            raise KeyError("the frame has no stress: the scene must declare the 'stress' effect")
        it = self.interface.compute(frame)
        sub = bool(getattr(it, "on_substrate", True))
        pos = np.asarray(c["position"], dtype=np.float64)
        L, R = np.asarray(c["length"], dtype=np.float64), np.asarray(c["radius"], dtype=np.float64)
        sig = np.asarray(c["stress"], dtype=np.float64)
        sig = 0.5 * (sig + np.swapaxes(sig, 1, 2))
        vol = 4.0 / 3.0 * np.pi * R**3 + np.pi * R * R * L
        p, tvm, tj2 = _invariants(sig)
        depth = np.asarray(it.depth, dtype=np.float64)
        k = np.floor(np.maximum(depth, 0.0) / self.dl).astype(int)
        glass = OnGlass(self.glass_tol).compute(frame).on_glass if sub else np.zeros(len(pos), bool)
        ell = Interface(on_substrate=sub).compute(frame) if len(pos) >= 12 else None
        dist_ell = (1.0 - np.asarray(ell.level)) * float(ell.axes[0]) if ell is not None else np.full(len(pos), np.nan)
        if isinstance(it, LocalInterface):
            sb = np.asarray(BipolarOrder(it).compute(frame).per_cell)
        else:
            sb = np.full(len(pos), np.nan)
        rng = np.random.default_rng(self.seed)
        nb = int(k.max()) + 1 if len(k) else 0
        edges = self.dl * np.arange(nb + 1)
        masks = {"all": np.ones(len(pos), bool)}
        if sub:
            masks["above_glass"], masks["glass"] = ~glass, glass
        q = (1.0 - self.ci) / 2.0
        series = {}
        for name, m in masks.items():
            out = {"edges_um": edges, "centres_um": 0.5 * (edges[1:] + edges[:-1]), "count": np.zeros(nb, int)}
            for kind in ("tensor", "cell"):
                for key in STRESS_KEYS:
                    for suf in ("", "_lo", "_hi"):
                        out[f"{kind}_{key}{suf}"] = np.full(nb, np.nan)
            for s in range(nb):
                ii = np.flatnonzero(m & (k == s))
                out["count"][s] = len(ii)
                if not len(ii):
                    continue
                vals = self._stats(sig[ii], vol[ii], p[ii], tvm[ii], tj2[ii])
                boot = None
                if len(ii) >= 2 and self.n_boot > 0:
                    idx = rng.integers(0, len(ii), (self.n_boot, len(ii)))
                    boot = self._stats(sig[ii][idx], vol[ii][idx], p[ii][idx], tvm[ii][idx], tj2[ii][idx])
                for name2, v in vals.items():
                    out[name2][s] = v
                    if boot is not None:
                        out[name2 + "_lo"][s], out[name2 + "_hi"][s] = np.quantile(boot[name2], [q, 1.0 - q])
            series[name] = out
        self._series = series
        self._cells = {
            "index": np.arange(len(pos)), "x_um": pos[:, 0], "y_um": pos[:, 1], "z_um": pos[:, 2],
            "shell": k, "depth_um": depth, "distance_ellipsoid_um": dist_ell, "glass": glass.astype(int),
            "volume_um3": vol, "pressure_Pa": p, "tau_vm_Pa": tvm, "tau_J2_Pa": tj2, "s_b": sb,
            "sxx_Pa": sig[:, 0, 0], "syy_Pa": sig[:, 1, 1], "szz_Pa": sig[:, 2, 2], "sxy_Pa": sig[:, 0, 1],
            "sxz_Pa": sig[:, 0, 2], "syz_Pa": sig[:, 1, 2]}
        if "id" in c:
            self._cells["id"] = np.asarray(c["id"])
        self._done = True
        return self

    @staticmethod
    def _stats(sig, vol, p, tvm, tj2):
        """Both kinds of shell value over the last cell axis (works on (m,…) and (B, m,…))."""
        sbar = np.einsum("...m,...mij->...ij", vol, sig) / vol.sum(-1)[..., None, None]
        tp, ttv, ttj = _invariants(sbar)
        return {"tensor_pressure_Pa": tp, "tensor_tau_vm_Pa": ttv, "tensor_tau_J2_Pa": ttj,
                "cell_pressure_Pa": p.mean(-1), "cell_tau_vm_Pa": tvm.mean(-1), "cell_tau_J2_Pa": tj2.mean(-1)}

    @_computed_property
    def series(self):
        """{series: {column: (nshell,) array}}: ``edges_um`` (nshell + 1), ``centres_um``,
        ``count``, ``tensor_<key>``, ``cell_<key>`` and their ``_lo``/``_hi`` for key in
        ``STRESS_KEYS``"""
        return {s: {k: _ro(v) for k, v in d.items()} for s, d in self._series.items()}

    @_computed_property
    def cells(self):
        """{column: (n,) array}, the per-cell table"""
        return {k: _ro(v) for k, v in self._cells.items()}


def over_seeds(profiles, series: str = "all", column: str = "tensor_tau_vm_Pa", ci: float = 0.95):
    """Per shell across runs (seeds): the mean of ``column`` over the computed ``StressShells``
    in ``profiles`` (equal ``dl``) with a Student-t ``ci`` interval. Returns (centres [µm],
    mean, lo, hi, n runs with that shell populated); NaN interval below 2 runs."""
    from math import sqrt

    tq = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228}
    if abs(ci - 0.95) > 1e-9:
        raise ValueError("over_seeds: only ci = 0.95 is tabulated")
    cols = [np.asarray(pr.series[series][column]) for pr in profiles]
    nb = max((len(v) for v in cols), default=0)
    dl = profiles[0].dl if profiles else 1.0
    vals = np.full((len(cols), nb), np.nan)
    for i, v in enumerate(cols):
        vals[i, :len(v)] = v
    n = np.sum(np.isfinite(vals), axis=0)
    with np.errstate(invalid="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(vals, axis=0)
            sd = np.nanstd(vals, axis=0, ddof=1)
    half = np.array([tq.get(int(m) - 1, 1.96) * s / sqrt(m) if m >= 2 else np.nan for m, s in zip(n, sd)])
    centres = dl * (np.arange(nb) + 0.5)
    return centres, mean, mean - half, mean + half, n


def _js(v):
    """JSON-safe: arrays to lists, NaN/inf to None."""
    if isinstance(v, dict):
        return {k: _js(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_js(x) for x in np.asarray(v).tolist()] if isinstance(v, np.ndarray) else [_js(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    return v


def shell_report(frame, on_substrate: bool = True, dl: float = 1.0, n_boot: int = 1000, seed: int = 0):
    """Every shell value of one frame, JSON-ready, and the per-cell table (``warpfilm analyze
    RUN.h5 --profile shells --json``). Returns (report dict, cells dict of arrays)."""
    from warpfilm.analysis import SB_RANDOM, Shape

    it = LocalInterface(on_substrate=on_substrate)
    rep = {"time_s": float(frame.time), "cells": int(len(frame.cells["position"])),
           "conventions": {
               "depth": "normal depth of the cell centre below the reconstructed envelope (LocalInterface) [um]",
               "distance_ellipsoid_um": "the self-similar long-axis distance (1 - lambda) a of one fitted ellipsoid",
               "tensor": "invariants of the shell's volume-weighted mean stress tensor",
               "cell": "mean of the per-cell invariants",
               "tau_vm_Pa": "sqrt(3 J2), von Mises (the project's tau_eq)", "tau_J2_Pa": "sqrt(J2)",
               "stress_sign": "tension positive; p = -tr(sigma)/3",
               "interval": "95% percentile bootstrap over the shell's cells",
               "alignment": "|n1 . n_c|, n1 the first (most tensile) principal direction"}}
    it.compute(frame)
    rep["interface"] = {"spacing_um": it.spacing_used, "closing_um": it.closing, "symmetry_axis": it.symmetry_axis,
                        "shape": it.shape_kind, "gyration_radii_um": it.gyration_radii, "volume_um3": it.volume}
    b = BipolarOrder(it).compute(frame)
    rep["bipolar"] = {"S_b_three_layers": b.order, "random_baseline": SB_RANDOM, "margin": b.margin,
                      "boundary_layer_um": b.boundary_layer, "boundary_layer_ends": b.boundary_layer_ends,
                      "boundary_layer_source_0p4_um": b.boundary_layer_source,
                      "boundary_layer_running_0p4_um": b.boundary_layer_running,
                      "shell_edges_um": b.shell_edges, "shell_S_b": b.shell_mean, "shell_count": b.shell_count}
    if len(frame.cells["position"]) >= 12:
        e = BipolarOrder(Interface(on_substrate=on_substrate)).compute(frame)
        rep["bipolar"]["S_b_ellipsoid"] = e.order
        rep["bipolar"]["boundary_layer_ellipsoid_um"] = e.boundary_layer
    sh = Shape(on_substrate=on_substrate).compute(frame)
    rep["contact_angle_deg"] = {"tangent": sh.contact_angle_tangent, "cap_centres": sh.contact_angle_cap,
                                "cap_tips": sh.contact_angle_tips}
    cells = {}
    if "stress" in frame.cells:
        ss = StressShells(it, dl=dl, n_boot=n_boot, seed=seed).compute(frame)
        rep["shells"] = ss.series
        cells = ss.cells
        first = StressAnisotropy(which="first", on_substrate=on_substrate).compute(frame)
        mag = StressAnisotropy(which="magnitude", on_substrate=on_substrate).compute(frame)
        rep["alignment"] = {"first": first.mean_alignment, "magnitude": mag.mean_alignment,
                            "bottom_first_vertical_fraction": first.bottom_vertical_fraction}
    return _js(rep), cells
