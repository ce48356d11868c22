"""Analysis of frames, docs/model.md §10–11: stress invariants, nematic order in cylindrical bins,
the biofilm interface, bipolar order and its boundary layer, and shape (``warpfilm.shape``: the biofilm's size and the
contact-angle estimators, re-exported here).

Objects in the style of freud: construct with parameters, ``.compute(frame)`` returns self,
results are read-only properties (numpy arrays are returned as read-only views). A frame is
anything with ``.cells`` (a mapping with ``position`` (n,3) µm, ``director`` (n,3), ``length``
(n,) µm, ``radius`` (n,) µm and optionally ``angular_velocity``, ``stress`` (n,3,3) Pa) — a
``warpfilm.io.Frame`` or a plain ``dict`` wrapped by ``as_frame``. Lengths in µm, stresses in Pa.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["as_frame", "StressInvariants", "Nematic", "Interface", "BipolarOrder", "Shape", "Fields", "TimeSeries",
           "q_tensor", "SB_RANDOM", "bipolar_layer", "contact_angle_tangent"]


from .results import _computed_property, _Result, _ro  # noqa: F401 (the analysis API's base, shared)
from .shape import Shape, _axis_coords, contact_angle_tangent  # noqa: F401 (part of the analysis API)


@dataclass
class _DictFrame:
    cells: dict
    time: float = 0.0


def as_frame(cells: dict, time: float = 0.0):
    """Wrap a dict of per-cell arrays as a frame (``radius`` defaults to 0.8 µm)."""
    c = {k: np.asarray(v) for k, v in cells.items()}
    n = c["position"].shape[0]
    c.setdefault("length", np.zeros(n))
    c.setdefault("radius", np.full(n, 0.8))
    return _DictFrame(c, time)


def q_tensor(director: np.ndarray) -> np.ndarray:
    """Q_i = (3 n̂ ⊗ n̂ − I)/2 per cell, (n, 3, 3)."""
    d = np.asarray(director, dtype=np.float64)
    return 1.5 * np.einsum("ni,nj->nij", d, d) - 0.5 * np.eye(3)[None]


def _order(qm: np.ndarray):
    """Largest eigenvalue and its eigenvector of each averaged Q (..., 3, 3)."""
    w, v = np.linalg.eigh(qm)
    return w[..., -1], v[..., :, -1]


class StressInvariants(_Result):
    """Per-cell invariants of the virial stress σ (n,3,3) [Pa] (docs/model.md §10): pressure
    p = −tr σ/3; with J₂ = ½ s:s (s the deviator) **tau_vm = √(3J₂)** (von Mises equivalent
    stress; ``tau_eq`` is this one, the project's τ_eq) and **tau_J2 = √J₂** (the equivalent
    shear stress of the J₂ convention, tau_vm/√3); principal stresses
    σ₁ ≥ σ₂ ≥ σ₃ of the symmetric part with directions n̂₁ (first, most tensile) and n̂₃,
    anisotropy α_σ = (σ₁ − σ₃)/(|σ₁| + |σ₃|) ∈ [0, 1], alignment |n̂₁ · n̂_c|."""

    def compute(self, frame):
        c = frame.cells
        if "stress" not in c:
            raise KeyError("the frame has no stress: the scene must declare the 'stress' effect")
        s = 0.5 * (c["stress"] + np.swapaxes(c["stress"], 1, 2))
        tr = np.trace(s, axis1=1, axis2=2)
        dev = s - (tr / 3.0)[:, None, None] * np.eye(3)[None]
        w, v = np.linalg.eigh(s)
        self._p = -tr / 3.0
        self._tau = np.sqrt(1.5 * np.einsum("nij,nij->n", dev, dev))
        self._tau_j2 = np.sqrt(0.5 * np.einsum("nij,nij->n", dev, dev))
        self._principal = w[:, ::-1]
        self._n1 = v[:, :, 2]
        self._n3 = v[:, :, 0]
        den = np.abs(w[:, 2]) + np.abs(w[:, 0])
        self._aniso = np.where(den > 0, (w[:, 2] - w[:, 0]) / np.where(den > 0, den, 1.0), 0.0)
        self._align = np.abs(np.einsum("ni,ni->n", self._n1, c["director"]))
        self._done = True
        return self

    @_computed_property
    def pressure(self):
        """(n,) Pa"""
        return _ro(self._p)

    @_computed_property
    def tau_eq(self):
        """(n,) τ_eq = tau_vm = √(3J₂) [Pa]"""
        return _ro(self._tau)

    @_computed_property
    def tau_vm(self):
        """(n,) √(3J₂) [Pa], the von Mises equivalent stress (= ``tau_eq``)"""
        return _ro(self._tau)

    @_computed_property
    def tau_J2(self):
        """(n,) √J₂ [Pa] (= tau_vm / √3)"""
        return _ro(self._tau_j2)

    @_computed_property
    def principal(self):
        """(n,3) σ₁ ≥ σ₂ ≥ σ₃ Pa"""
        return _ro(self._principal)

    @_computed_property
    def n1(self):
        """(n,3) first principal direction"""
        return _ro(self._n1)

    @_computed_property
    def n3(self):
        """(n,3) third principal direction"""
        return _ro(self._n3)

    @_computed_property
    def anisotropy(self):
        """(n,) α_σ"""
        return _ro(self._aniso)

    @_computed_property
    def alignment(self):
        """(n,) |n̂₁·n̂_c|"""
        return _ro(self._align)


def bin_rz(r, z, values, dr=1.0, dz=1.0, reduce="mean"):
    """Average ``values`` (n, ...) in (r, z) bins of size dr × dz [µm]: returns (r_edges,
    z_edges, mean (nr, nz, ...), count (nr, nz)); empty bins are NaN."""
    r_edges = np.arange(0.0, r.max() + dr + 1e-9, dr)
    z_edges = np.arange(math.floor(z.min() / dz) * dz, z.max() + dz + 1e-9, dz)
    ir = np.clip(np.digitize(r, r_edges) - 1, 0, len(r_edges) - 2)
    iz = np.clip(np.digitize(z, z_edges) - 1, 0, len(z_edges) - 2)
    shape = (len(r_edges) - 1, len(z_edges) - 1)
    vals = np.asarray(values, dtype=np.float64)
    tail = vals.shape[1:]
    acc = np.zeros(shape + tail)
    cnt = np.zeros(shape)
    np.add.at(acc, (ir, iz), vals)
    np.add.at(cnt, (ir, iz), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = acc / cnt.reshape(shape + (1,) * len(tail))
    if reduce == "sum":
        return r_edges, z_edges, acc, cnt
    return r_edges, z_edges, mean, cnt


class Nematic(_Result):
    """Q-tensor order (docs/model.md §11). Per cell Q_i; in cylindrical bins Δr, Δz [µm] and Δθ
    [rad] about the biofilm axis the azimuthally projected Q_p = Rᵀ(θ) Q R(θ) (cell frame
    rotated into (r̂, θ̂, ẑ)) is averaged over the Δθ sectors; S per bin is the largest
    eigenvalue of ⟨Q_p⟩ and its eigenvector the mean director (in (r, θ, z) components).
    ``order`` / ``director`` are the same for the whole biofilm (⟨Q⟩ of all cells,
    unprojected); ``order_projected`` for ⟨Q_p⟩ of all cells."""

    def __init__(self, dr: float = 1.0, dz: float = 1.0, dtheta: float = math.pi / 4, on_substrate: bool = True):
        self.dr, self.dz, self.dtheta, self.on_substrate = dr, dz, dtheta, on_substrate

    def compute(self, frame):
        c = frame.cells
        pos, d = c["position"], c["director"]
        q = q_tensor(d)
        r, th, z, _ = _axis_coords(pos, self.on_substrate)
        ct, st = np.cos(th), np.sin(th)
        rot = np.zeros((len(th), 3, 3))  # columns r̂, θ̂, ẑ
        rot[:, 0, 0], rot[:, 1, 0] = ct, st
        rot[:, 0, 1], rot[:, 1, 1] = -st, ct
        rot[:, 2, 2] = 1.0
        qp = np.einsum("nji,njk,nkl->nil", rot, q, rot)
        self._q = q
        self._S, self._dir = _order(q.mean(0))
        self._Sp, _ = _order(qp.mean(0))
        # sectors of Δθ: average within (r, z, sector) first, then over the sectors (azimuthal average)
        nsec = max(1, int(round(2 * math.pi / self.dtheta)))
        sec = np.clip(((th + math.pi) / (2 * math.pi) * nsec).astype(int), 0, nsec - 1)
        re, ze, _, cnt = bin_rz(r, z, np.zeros(len(r)), self.dr, self.dz)
        ir = np.clip(np.digitize(r, re) - 1, 0, len(re) - 2)
        iz = np.clip(np.digitize(z, ze) - 1, 0, len(ze) - 2)
        acc = np.zeros((nsec, len(re) - 1, len(ze) - 1, 3, 3))
        cs = np.zeros((nsec, len(re) - 1, len(ze) - 1))
        np.add.at(acc, (sec, ir, iz), qp)
        np.add.at(cs, (sec, ir, iz), 1.0)
        import warnings

        with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            qbin = np.nanmean(np.where(cs[..., None, None] > 0, acc / cs[..., None, None], np.nan), axis=0)
        ok = cnt > 0
        S = np.full(cnt.shape, np.nan)
        dirs = np.full(cnt.shape + (3,), np.nan)
        if ok.any():
            S[ok], dirs[ok] = _order(np.nan_to_num(qbin[ok]))
        self._r_edges, self._z_edges, self._Sbin, self._dirbin, self._count = re, ze, S, dirs, cnt
        self._done = True
        return self

    @_computed_property
    def q(self):
        """(n,3,3) Q per cell"""
        return _ro(self._q)

    @_computed_property
    def order(self):
        """S of the whole biofilm"""
        return float(self._S)

    @_computed_property
    def director(self):
        """mean director (3,)"""
        return _ro(self._dir)

    @_computed_property
    def order_projected(self):
        """S of ⟨Q_p⟩"""
        return float(self._Sp)

    @_computed_property
    def r_edges(self):
        return _ro(self._r_edges)

    @_computed_property
    def z_edges(self):
        return _ro(self._z_edges)

    @_computed_property
    def order_rz(self):
        """(nr, nz) S per bin, NaN if empty"""
        return _ro(self._Sbin)

    @_computed_property
    def director_rz(self):
        """(nr, nz, 3) (r, θ, z) components"""
        return _ro(self._dirbin)

    @_computed_property
    def count_rz(self):
        return _ro(self._count)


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


class Fields(_Result):
    """Number density [cells/µm³] and rotation speed |ω| [rad/h] in (r, z) bins about the axis."""

    def __init__(self, dr: float = 1.0, dz: float = 1.0, on_substrate: bool = True):
        self.dr, self.dz, self.on_substrate = dr, dz, on_substrate

    def compute(self, frame):
        c = frame.cells
        r, _, z, _ = _axis_coords(np.asarray(c["position"], dtype=np.float64), self.on_substrate)
        om = np.linalg.norm(c.get("angular_velocity", np.zeros((len(r), 3))), axis=1) * 3600.0
        re, ze, mean, cnt = bin_rz(r, z, om, self.dr, self.dz)
        vol = np.pi * (re[1:] ** 2 - re[:-1] ** 2)[:, None] * self.dz
        self._r_edges, self._z_edges = re, ze
        self._density = cnt / vol
        self._rotation = mean
        self._done = True
        return self

    @_computed_property
    def r_edges(self):
        return _ro(self._r_edges)

    @_computed_property
    def z_edges(self):
        return _ro(self._z_edges)

    @_computed_property
    def density(self):
        """(nr, nz) cells/µm³"""
        return _ro(self._density)

    @_computed_property
    def rotation_speed(self):
        """(nr, nz) rad/h"""
        return _ro(self._rotation)


#: fewest cells for which a shape or order quantity describes a biofilm rather than a few
#: cells: S of 2 cells is 1 whatever their order, and the spherical cap through a monolayer of
#: a few cells gives an arbitrary contact angle. ``TimeSeries.small_n`` flags frames below it
#: (S_b and its boundary layer are not computed below 20 cells at all).
MIN_CELLS = {"S": 20, "S_b": 20, "boundary_layer_um": 20, "aspect_ratio": 20, "contact_angle_deg": 20,
             "vertical_fraction": 20, "contact_angle_cap_deg": 20, "contact_angle_tips_deg": 20}


class TimeSeries:
    """Scalars of every frame of a run: time [h], count, S, S_b, boundary layer [µm], radius,
    height, aspect ratio, contact angle [deg], vertical fraction, and for stress runs the mean
    pressure and τ_eq [Pa] and the mean alignment |n̂₁·n̂_c| over all cells. ``small_n`` (n,)
    bool marks frames with fewer cells than ``MIN_CELLS`` for the shape and order quantities.

    Definitions (issue 37, docs/analysis.md): S_b and ``boundary_layer_um`` by the local
    interface (``BipolarOrder`` with ``LocalInterface``: three cell layers by depth, per-shell
    S_b ≥ 0.455 + 0.1), ``boundary_layer_source_um`` the same shells at the source's 0.4,
    ``boundary_layer_ends`` (1: the layer ends inside the biofilm); ``S_b_ellipsoid`` and
    ``boundary_layer_ellipsoid_um`` the definitions before (one fitted ellipsoid, running S_b).
    ``contact_angle_deg`` the cross-section's tangent; ``contact_angle_cap_deg`` and
    ``contact_angle_tips_deg`` the other estimators. ``mean_tau_eq_Pa`` = mean √(3J₂) (von
    Mises), ``mean_tau_J2_Pa`` = mean √J₂; ``mean_alignment`` = ⟨|n̂₁·n̂_c|⟩ (first principal)."""

    COLUMNS = ("time_h", "count", "S", "S_b", "boundary_layer_um", "radius_um", "height_um", "aspect_ratio",
               "contact_angle_deg", "vertical_fraction", "mean_pressure_Pa", "mean_tau_eq_Pa", "mean_alignment",
               "boundary_layer_source_um", "boundary_layer_ends", "S_b_ellipsoid", "boundary_layer_ellipsoid_um",
               "contact_angle_cap_deg", "contact_angle_tips_deg", "mean_tau_J2_Pa")

    def __init__(self, on_substrate: bool = True):
        self.on_substrate = on_substrate

    def compute(self, run):
        from .interface import LocalInterface

        rows = []
        for fr in run.frames:
            c = fr.cells
            n = len(c["length"])
            row = {"time_h": fr.time / 3600.0, "count": n}
            row.update({k: float("nan") for k in self.COLUMNS[2:]})
            if n >= 1:
                sh = Shape(on_substrate=self.on_substrate).compute(fr)
                row.update(S=Nematic(on_substrate=self.on_substrate).compute(fr).order, radius_um=sh.radius,
                           height_um=sh.height, aspect_ratio=sh.aspect_ratio, contact_angle_deg=sh.contact_angle,
                           vertical_fraction=sh.vertical_fraction, contact_angle_cap_deg=sh.contact_angle_cap,
                           contact_angle_tips_deg=sh.contact_angle_tips)
            if n >= 20:
                b = BipolarOrder(LocalInterface(on_substrate=self.on_substrate)).compute(fr)
                row.update(S_b=b.order, boundary_layer_um=b.boundary_layer,
                           boundary_layer_source_um=b.boundary_layer_source, boundary_layer_ends=float(b.boundary_layer_ends))
                e = BipolarOrder(Interface(on_substrate=self.on_substrate)).compute(fr)
                row.update(S_b_ellipsoid=e.order, boundary_layer_ellipsoid_um=e.boundary_layer)
            if "stress" in c and n:
                si = StressInvariants().compute(fr)
                row.update(mean_pressure_Pa=float(si.pressure.mean()), mean_tau_eq_Pa=float(si.tau_eq.mean()),
                           mean_alignment=float(si.alignment.mean()), mean_tau_J2_Pa=float(si.tau_J2.mean()))
            rows.append(row)
        self._data = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in self.COLUMNS}
        self._small = self._data["count"] < min(MIN_CELLS.values())
        return self

    @property
    def small_n(self) -> np.ndarray:
        """(frames,) True where the shape and order quantities come from fewer than ``MIN_CELLS`` cells."""
        return _ro(self._small)

    @property
    def data(self) -> dict:
        return {k: _ro(v) for k, v in self._data.items()}
