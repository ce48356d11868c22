"""Analysis of frames, docs/model.md §10–11: stress invariants, nematic order in cylindrical bins,
the biofilm interface, bipolar order and its boundary layer (``warpfilm.bipolar``), and shape (``warpfilm.shape``: the
biofilm's size and the contact-angle estimators), both re-exported here.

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


from .bipolar import SB_RANDOM, BipolarLayer, BipolarOrder, Interface, bipolar_layer  # noqa: F401 (part of the analysis API)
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
