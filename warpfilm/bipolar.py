"""The biofilm interface as one least-squares ellipsoid through the outermost cells, and the bipolar
order S_b with its boundary layer (docs/model.md §11; docs/analysis.md "Bipolar order"), in the
style of ``warpfilm.analysis`` (re-exported there). The local interface is ``warpfilm.interface``."""
from __future__ import annotations

import math

import numpy as np

from .results import _computed_property, _Result, _ro


class Interface(_Result):
    """The biofilm–gel interface reconstructed from the outermost cells (docs/model.md §11).

    Method (each step inspectable): (1) directions from the biofilm centre are binned on an
    (n_polar × n_azimuth) grid of equal solid angle; in each bin the cell centre farthest from
    the centre is a *surface cell* (``surface``); (2) an ellipsoid x ᵀA x + b·x = 1 is fitted
    to them by least squares (on glass, mirrored through the plane so the fit is symmetric
    about it), giving ``centre``, ``axes`` (semi-axes, descending, µm) and ``rotation`` (columns
    = axis directions); (3) each cell gets its ellipsoidal level λ_i (1 on the fitted surface),
    its depth (1 − λ_i)·a_long [µm] and the local normal ∇(x ᵀA'x) at its own level (the
    self-similar ellipsoid through it); (4) ``outer`` marks the cells within ``layers`` cell
    diameters of the interface. A fit that is not an ellipsoid falls back to a sphere."""

    def __init__(self, n_polar: int = 8, n_azimuth: int = 16, layers: int = 3, on_substrate: bool = True):
        self.n_polar, self.n_azimuth, self.layers, self.on_substrate = n_polar, n_azimuth, layers, on_substrate

    def compute(self, frame):
        c = frame.cells
        pos = np.asarray(c["position"], dtype=np.float64)
        radius = float(np.mean(c["radius"])) if len(pos) else 0.8
        ctr = pos.mean(0)
        if self.on_substrate:
            ctr[2] = 0.0
        rel = pos - ctr
        dist = np.linalg.norm(rel, axis=1)
        u = rel / np.maximum(dist, 1e-12)[:, None]
        cos_p = u[:, 2]
        lo = 0.0 if self.on_substrate else -1.0
        ip = np.clip(((cos_p - lo) / (1.0 - lo) * self.n_polar).astype(int), 0, self.n_polar - 1)
        ia = np.clip(((np.arctan2(u[:, 1], u[:, 0]) + math.pi) / (2 * math.pi) * self.n_azimuth).astype(int), 0,
                     self.n_azimuth - 1)
        key = ip * self.n_azimuth + ia
        order = np.lexsort((-dist, key))
        first = np.r_[True, key[order][1:] != key[order][:-1]]
        surface = order[first]
        self._surface = surface
        pts = rel[surface]
        if self.on_substrate:
            pts = np.concatenate([pts, pts * [1.0, 1.0, -1.0]])
        A, centre = self._fit(pts)
        centre = centre + ctr
        w, v = np.linalg.eigh(A)
        axes = 1.0 / np.sqrt(w)
        o = np.argsort(-axes)
        self._A, self._centre, self._axes, self._rot = A, centre, axes[o], v[:, o]
        d = pos - centre
        lam = np.sqrt(np.maximum(np.einsum("ni,ij,nj->n", d, A, d), 0.0))
        grad = d @ A
        self._normal = grad / np.maximum(np.linalg.norm(grad, axis=1), 1e-12)[:, None]
        self._lambda = lam
        self._depth = (1.0 - lam) * self._axes[0]
        self._outer = self._depth < self.layers * 2.0 * radius
        self._done = True
        return self

    @staticmethod
    def _fit(pts):
        """Least-squares quadric through ``pts`` (centred); returns (A', centre) with
        (x − c)ᵀA'(x − c) = 1, or a sphere when the quadric is not an ellipsoid."""
        x, y, z = pts.T
        if len(pts) >= 12:
            M = np.c_[x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, x, y, z]
            coef, *_ = np.linalg.lstsq(M, np.ones(len(pts)), rcond=None)
            A = np.array([[coef[0], coef[3], coef[4]], [coef[3], coef[1], coef[5]], [coef[4], coef[5], coef[2]]])
            b = coef[6:]
            if np.all(np.linalg.eigvalsh(A) > 0):
                c = -0.5 * np.linalg.solve(A, b)
                k = 1.0 + c @ A @ c
                if k > 0:
                    return A / k, c
        rad = max(float(np.mean(np.linalg.norm(pts, axis=1))), 1e-6)
        return np.eye(3) / rad**2, np.zeros(3)

    @_computed_property
    def surface(self):
        """indices of the surface cells"""
        return _ro(self._surface)

    @_computed_property
    def centre(self):
        """(3,) µm"""
        return _ro(self._centre)

    @_computed_property
    def axes(self):
        """(3,) semi-axes, descending, µm"""
        return _ro(self._axes)

    @_computed_property
    def rotation(self):
        """(3,3) columns = axis directions"""
        return _ro(self._rot)

    @_computed_property
    def level(self):
        """(n,) λ_i"""
        return _ro(self._lambda)

    @_computed_property
    def depth(self):
        """(n,) µm below the interface"""
        return _ro(self._depth)

    @_computed_property
    def normal(self):
        """(n,3) local outward normal"""
        return _ro(self._normal)

    @_computed_property
    def outer(self):
        """(n,) bool, outermost layers"""
        return _ro(self._outer)


#: ⟨s_b⟩ of random directors by the source's formula: with n̂′ and r̂′ unit vectors in the
#: tangent plane the in-plane angle φ is uniform, ⟨½(3|cos φ| − 1)⟩ = ½(6/π − 1)
SB_RANDOM = 0.5 * (6.0 / math.pi - 1.0)


class BipolarLayer(tuple):
    """(thickness [µm], ends: bool) — see ``bipolar_layer``."""

    def __new__(cls, thickness, ends):
        return super().__new__(cls, (float(thickness), bool(ends)))

    thickness = property(lambda self: self[0])
    ends = property(lambda self: self[1])


def bipolar_layer(edges, mean, count, threshold: float, min_count: int = 5) -> BipolarLayer:
    """The bipolar layer from per-shell S_b (shells k between ``edges[k]`` and ``edges[k+1]`` of
    depth from the interface): from the interface inwards, shells with fewer than ``min_count``
    cells skipped, the layer is the run of shells with S_b ≥ ``threshold``; thickness = the inner
    edge of its last shell (0 when the first populated shell is below), ``ends`` = a populated
    shell below the threshold was found (False: the layer runs through the biofilm, thickness =
    the deepest populated shell's inner edge). NaN, False without a populated shell."""
    edges, mean, count = (np.asarray(v) for v in (edges, mean, count))
    full = np.flatnonzero(count >= min_count)
    if not len(full):
        return BipolarLayer(float("nan"), False)
    below = full[mean[full] < threshold]
    if len(below):
        prev = full[full < below[0]]
        return BipolarLayer(float(edges[prev[-1] + 1]) if len(prev) else 0.0, True)
    return BipolarLayer(float(edges[full[-1] + 1]), False)


class BipolarOrder(_Result):
    """Bipolar order S_b (docs/model.md §11; docs/analysis.md, "Bipolar order").

    Per cell s_b = ½(3|n̂′·r̂′| − 1) (the source's formula): n̂ and r (from the interface's
    centre) projected on the tangent plane of the interface's local normal; where r′ vanishes
    (|r′| < ``degenerate``·|r|; None: 0.25 with a ``LocalInterface``, 0.05 with an ellipsoid)
    r̂′ is the meridian of the shape's symmetry axis (on a body of revolution r′ lies along
    that meridian wherever it does not vanish, so the two agree there).

    With a ``warpfilm.interface.LocalInterface`` (the default): the normal of the reconstructed
    surface at each cell's foot point, the axis ``symmetry_axis``; ``order`` = mean s_b over
    the three outer cell layers (depth < 3 cell diameters); per 0.2 µm (``step``) shell of
    depth the profile ``shell_edges``, ``shell_mean``, ``shell_count``; the boundary layer
    (``boundary_layer``) = the outer run of shells with S_b ≥ SB_RANDOM + ``margin`` (0.455 +
    0.1: random directors are not "bipolar"), ``boundary_layer_ends`` whether a shell below was
    found; beside it the source's threshold 0.4 on the same shells
    (``boundary_layer_source``) and as a running mean from the interface
    (``boundary_layer_running``, the rule of docs/model.md §11).

    With an ellipsoid ``warpfilm.analysis.Interface`` (the definition before issue 37, kept for
    comparison): its self-similar normals, the meridian of its long axis (ẑ when round), outer
    = (1 − λ)·a < 6R, and the boundary layer = the running S_b over self-similar ellipsoids at
    0.2 µm steps of the long axis ≥ ``threshold`` (all four boundary results are that one)."""

    def __init__(self, interface=None, threshold: float = 0.4, step: float = 0.2,
                 degenerate: float | None = None, min_cells: int = 10, margin: float = 0.1, min_count: int = 10):
        if interface is None:
            from .interface import LocalInterface

            interface = LocalInterface()
        self.interface = interface
        self.threshold, self.step, self.degenerate, self.min_cells = threshold, step, degenerate, min_cells
        self.margin, self.min_count = margin, min_count

    def compute(self, frame):
        from .interface import LocalInterface, bipolar_per_cell

        it = self.interface.compute(frame)
        c = frame.cells
        pos, d = np.asarray(c["position"], dtype=np.float64), np.asarray(c["director"], dtype=np.float64)
        local = isinstance(it, LocalInterface)
        if local:
            axis = np.asarray(it.symmetry_axis)
        else:
            axis = it.rotation[:, 0] if it.axes[0] > 1.05 * it.axes[2] else np.array([0.0, 0.0, 1.0])
        # the meridian of the axis where r′ is short: 0.25 |r| with a reconstructed surface (its normals
        # are a few degrees off on a sphere, where r′ is noise), 0.05 with the ellipsoid's exact normals
        dg = self.degenerate if self.degenerate is not None else (0.25 if local else 0.05)
        sb, _ = bipolar_per_cell(pos, d, np.asarray(it.centre), it.normal, axis, dg)
        self._sb = sb
        outer = np.asarray(it.outer)
        self._Sb = float(sb[outer].mean()) if outer.any() else float("nan")
        if local:
            depth = np.maximum(np.asarray(it.depth), 0.0)
            k = np.floor(depth / self.step).astype(int)
            nb = int(k.max()) + 1
            cnt = np.bincount(k, minlength=nb)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.bincount(k, weights=sb, minlength=nb) / cnt
            edges = self.step * np.arange(nb + 1)
            self._edges, self._mean, self._count = edges, mean, cnt
            lay = bipolar_layer(edges, mean, cnt, SB_RANDOM + self.margin, self.min_count)
            self._thick, self._ends = lay.thickness, lay.ends
            self._thick_src = bipolar_layer(edges, mean, cnt, self.threshold, self.min_count).thickness
            cum_n, cum_s = np.cumsum(cnt), np.cumsum(np.nan_to_num(mean) * cnt)
            with np.errstate(invalid="ignore", divide="ignore"):
                run = cum_s / cum_n
            ok = cum_n >= self.min_cells
            run_edges_mean = np.where(ok, run, np.nan)
            bad = np.flatnonzero(ok & (run < self.threshold))
            goods = np.flatnonzero(ok)
            if not len(goods):
                self._thick_run = float("nan")
            elif len(bad):
                prev = goods[goods < bad[0]]
                self._thick_run = float(edges[prev[-1] + 1]) if len(prev) else 0.0
            else:
                self._thick_run = float(edges[goods[-1] + 1])
            self._running = run_edges_mean
        else:
            a = it.axes[0]
            depth_axis = (1.0 - it.level) * a
            thick = 0.0
            k = 1
            while k * self.step < a:
                inside = depth_axis <= k * self.step
                if inside.sum() >= self.min_cells:
                    if sb[inside].mean() < self.threshold:
                        break
                    thick = k * self.step
                k += 1
            self._thick = self._thick_src = self._thick_run = thick
            self._ends = bool(thick < a - self.step)
            self._edges = self._mean = self._count = self._running = None
        self._done = True
        return self

    @_computed_property
    def per_cell(self):
        """(n,) s_b per cell"""
        return _ro(self._sb)

    @_computed_property
    def order(self):
        """S_b over the outer layers"""
        return self._Sb

    @_computed_property
    def boundary_layer(self):
        """thickness [µm]: S_b ≥ 0.455 + margin per shell (local interface; the ellipsoid's
        running rule with an ``Interface``)"""
        return self._thick

    @_computed_property
    def boundary_layer_ends(self):
        """True when a shell below the criterion was found (False: the layer fills the biofilm)"""
        return self._ends

    @_computed_property
    def boundary_layer_source(self):
        """thickness [µm] by the source's 0.4 per shell"""
        return self._thick_src

    @_computed_property
    def boundary_layer_running(self):
        """thickness [µm] by the running S_b ≥ 0.4 from the interface (docs/model.md §11)"""
        return self._thick_run

    @_computed_property
    def shell_edges(self):
        """(k+1,) depth edges [µm] of the S_b shells (None with an ellipsoid ``Interface``)"""
        return None if self._edges is None else _ro(self._edges)

    @_computed_property
    def shell_mean(self):
        """(k,) S_b per shell, NaN if empty"""
        return None if self._mean is None else _ro(self._mean)

    @_computed_property
    def shell_count(self):
        """(k,) cells per shell"""
        return None if self._count is None else _ro(self._count)

    @_computed_property
    def running_mean(self):
        """(k,) running S_b of the cells from the interface to each shell's inner edge"""
        return None if self._running is None else _ro(self._running)
