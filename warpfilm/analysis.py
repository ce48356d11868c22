"""Analysis of frames, docs/model.md §10–11: stress invariants, nematic order in cylindrical bins,
the biofilm interface, bipolar order and its boundary layer, and shape.

Objects in the style of freud: construct with parameters, ``.compute(frame)`` returns self,
results are read-only properties (numpy arrays are returned as read-only views). A frame is
anything with ``.cells`` (a mapping with ``position`` (n,3) µm, ``director`` (n,3), ``length``
(n,) µm, ``radius`` (n,) µm and optionally ``angular_velocity``, ``stress`` (n,3,3) Pa) — a
``warpfilm.io.Frame`` or a plain ``dict`` wrapped by ``as_frame``. Lengths in µm, stresses in Pa.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["as_frame", "StressInvariants", "Nematic", "Interface", "BipolarOrder", "Shape", "Fields", "TimeSeries",
           "q_tensor"]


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


def _ro(a):
    a = np.asarray(a)
    a = a.view()
    a.flags.writeable = False
    return a


class _Result:
    def _need(self):
        if not getattr(self, "_done", False):
            raise RuntimeError(f"{type(self).__name__}: call .compute(frame) first")


def _computed_property(fn):
    """A result of ``.compute`` as a read-only property that raises until ``.compute`` has
    run (freud's ``_computed_property``)."""

    @functools.wraps(fn)
    def get(self):
        self._need()
        return fn(self)

    return property(get)


def q_tensor(director: np.ndarray) -> np.ndarray:
    """Q_i = (3 n̂ ⊗ n̂ − I)/2 per cell, (n, 3, 3)."""
    d = np.asarray(director, dtype=np.float64)
    return 1.5 * np.einsum("ni,nj->nij", d, d) - 0.5 * np.eye(3)[None]


def _order(qm: np.ndarray):
    """Largest eigenvalue and its eigenvector of each averaged Q (..., 3, 3)."""
    w, v = np.linalg.eigh(qm)
    return w[..., -1], v[..., :, -1]


def _axis_coords(pos, on_substrate: bool):
    """Cylindrical coordinates about the biofilm axis: origin at the x–y centre of mass,
    z from the glass (G-II) or from the centre of mass (no substrate)."""
    cx, cy = pos[:, 0].mean(), pos[:, 1].mean()
    dx, dy = pos[:, 0] - cx, pos[:, 1] - cy
    z = pos[:, 2] if on_substrate else pos[:, 2] - pos[:, 2].mean()
    return np.hypot(dx, dy), np.arctan2(dy, dx), z, np.array([cx, cy])


class StressInvariants(_Result):
    """Per-cell invariants of the virial stress σ (n,3,3) [Pa] (docs/model.md §10): pressure
    p = −tr σ/3, τ_eq = √(3/2 s:s) (von Mises, s the deviator), principal stresses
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
        """(n,) Pa"""
        return _ro(self._tau)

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


class BipolarOrder(_Result):
    """Bipolar order S_b (docs/model.md §11): for each cell, n̂ and its position r (from the
    interface centre) are projected onto the local tangent plane (normal from ``Interface``),
    s_b = ½(3|n̂′·r̂′| − 1) with unit projections; S_b is the mean over the outer layers. Where
    r′ vanishes (a near-spherical interface, |r′| < ``degenerate`` |r|), r̂′ is the meridian
    direction of the biofilm axis (the fitted long axis, or ẑ when the axes differ by < 5%).
    Boundary layer: inside self-similar ellipsoids at 0.2 µm steps of the long axis, the
    running S_b of the cells between the interface and the inner ellipsoid; the layer is where
    it stays ≥ ``threshold`` (0.4); its thickness is the difference of the two long axes [µm]."""

    def __init__(self, interface: Interface | None = None, threshold: float = 0.4, step: float = 0.2,
                 degenerate: float = 0.05, min_cells: int = 10):
        self.interface = interface or Interface()
        self.threshold, self.step, self.degenerate, self.min_cells = threshold, step, degenerate, min_cells

    def compute(self, frame):
        it = self.interface.compute(frame)
        c = frame.cells
        pos, d = np.asarray(c["position"], dtype=np.float64), np.asarray(c["director"], dtype=np.float64)
        nrm = it.normal
        r = pos - it.centre
        tp = lambda v: v - np.einsum("ni,ni->n", v, nrm)[:, None] * nrm  # noqa: E731
        rp = tp(r)
        ax = it.rotation[:, 0] if it.axes[0] > 1.05 * it.axes[2] else np.array([0.0, 0.0, 1.0])
        meridian = tp(np.broadcast_to(ax, r.shape) * np.sign(r @ ax + 1e-300)[:, None])
        small = np.linalg.norm(rp, axis=1) < self.degenerate * np.linalg.norm(r, axis=1)
        rp[small] = meridian[small]
        npr = tp(d)
        un = npr / np.maximum(np.linalg.norm(npr, axis=1), 1e-12)[:, None]
        ur = rp / np.maximum(np.linalg.norm(rp, axis=1), 1e-12)[:, None]
        sb = 0.5 * (3.0 * np.abs(np.einsum("ni,ni->n", un, ur)) - 1.0)
        self._sb = sb
        outer = it.outer
        self._Sb = float(sb[outer].mean()) if outer.any() else float("nan")
        # boundary layer over self-similar ellipsoids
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
        self._thick = thick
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
        """thickness [µm]"""
        return self._thick


class Shape(_Result):
    """Cell count; radius (largest horizontal distance of a cell tip from the biofilm axis)
    and height (highest tip above the glass, or the vertical extent without substrate) [µm];
    aspect ratio height/radius; contact angle at the substrate θ = 2 atan(h/r_b) of the
    spherical cap through the cell centres (h = max z − min z of centres, r_b = largest
    horizontal distance of a centre in the lowest cell layer) [deg]; fraction of vertical
    cells (|n_z| > ``vertical``)."""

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
        self._angle = math.degrees(2.0 * math.atan2(h, rb)) if self.on_substrate and rb > 0 else float("nan")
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
        """deg"""
        return self._angle

    @_computed_property
    def vertical_fraction(self):
        return self._vfrac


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
             "vertical_fraction": 20}


class TimeSeries:
    """Scalars of every frame of a run: time [h], count, S, S_b, boundary layer [µm], radius,
    height, aspect ratio, contact angle [deg], vertical fraction, and for stress runs the mean
    pressure and τ_eq [Pa] and the mean alignment |n̂₁·n̂_c| over all cells. ``small_n`` (n,)
    bool marks frames with fewer cells than ``MIN_CELLS`` for the shape and order quantities."""

    COLUMNS = ("time_h", "count", "S", "S_b", "boundary_layer_um", "radius_um", "height_um", "aspect_ratio",
               "contact_angle_deg", "vertical_fraction", "mean_pressure_Pa", "mean_tau_eq_Pa", "mean_alignment")

    def __init__(self, on_substrate: bool = True):
        self.on_substrate = on_substrate

    def compute(self, run):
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
                           vertical_fraction=sh.vertical_fraction)
            if n >= 20:
                b = BipolarOrder(Interface(on_substrate=self.on_substrate)).compute(fr)
                row.update(S_b=b.order, boundary_layer_um=b.boundary_layer)
            if "stress" in c and n:
                si = StressInvariants().compute(fr)
                row.update(mean_pressure_Pa=float(si.pressure.mean()), mean_tau_eq_Pa=float(si.tau_eq.mean()),
                           mean_alignment=float(si.alignment.mean()))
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
