"""What every term uses: recorded launches (``launch``, ``named``), the host mirrors of the
contact laws (``hertz_stiffness``, ``flat_equilibrium_overlap``), the substrate's quadrature
rule (``gauss_legendre_unit``), the solver's per-step scratch (``Accumulators``) and warpfilm's
spatial hash over cells or gel particles (``CellList``, rebuilt by the ``population`` kernels'
``cell_list_keys``/``cell_list_ranges``).
"""
from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..kernels.contact import contact_kernels
from ..kernels.geometry import geometry
from ..kernels.population import population_kernels
from ..params import ParameterError, Parameters


def launch(model, kernel, dim, inputs, outputs=()):
    """A recorded launch: returns the argument-free callable that replays it."""
    cmd = wp.launch(kernel, dim=dim, inputs=list(inputs), outputs=list(outputs), device=model.device, record_cmd=True)
    return cmd.launch


def named(name: str, fn):
    """An argument-free operation that is not a kernel launch (grid build, scan), with a name."""
    fn.op_name = name
    return fn


def hertz_stiffness(p: Parameters, delta: float, r_eff: float | None = None) -> float:
    """dF/dδ of eq. (1) at overlap δ [pN/µm] (the host mirror of ``geometry.hertz``)."""
    c = p.cell
    r = c.radius if r_eff is None else r_eff
    if delta <= c.core_overlap:
        return 3.75 * c.shell_modulus * math.sqrt(r) * math.sqrt(max(delta, 0.0))
    return 3.75 * c.core_modulus * math.sqrt(r) * math.sqrt(delta - c.core_overlap)


def flat_equilibrium_overlap(p: Parameters) -> float:
    """δ of a flat cell where elastic (8) balances adhesion (11) [µm]: δ^{3/2} = Σ₀/(4E₀R^½) in
    the soft shell; past δ_c = R − R_c the hard core's 2E_cR(δ − δ_c) joins the elastic load
    (solved by bisection); below δ_reg the regularised adhesion of docs/model.md."""
    c, s = p.cell, p.substrate
    r, e0, ec, dc, dreg = c.radius, c.shell_modulus, c.core_modulus, c.core_overlap, s.adhesion_regularization
    if s.adhesion <= 0:
        return 0.0

    def excess(d):  # elastic push minus adhesive pull per unit length [pN/µm]
        el = 2.0 * r * (e0 * min(d, dc) + ec * max(d - dc, 0.0))
        g1 = 0.5 / math.sqrt(d) if d >= dreg else 1.5 / math.sqrt(dreg) - d / dreg**1.5
        return el - s.adhesion * math.sqrt(r) * g1

    d = (s.adhesion / (4.0 * e0 * math.sqrt(r))) ** (2.0 / 3.0)
    if dreg <= d <= dc:
        return d
    lo, hi = 0.0, r
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def gauss_legendre_unit(npts: int):
    """Gauss–Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(npts)
    return 0.5 * (x + 1.0), 0.5 * w


class Accumulators:
    """The solver's per-step scratch. Cells, sized by capacity: ``f`` (capacity,) vec3 [pN],
    ``m`` (capacity,) vec3 [pN·µm], the implicit blocks ``jac_uu``/``jac_uw``/``jac_ww``
    (capacity,) mat33 (friction drag plus Δt × own contact stiffness, the 6×6 matrix of each
    cell), ``energy`` (capacity,) [pN·µm] or shape (0,) when energies are not requested,
    ``max_overlap`` (1,) [µm]; ``div_flag``/``div_offset`` for division. Gel particles (m =
    ``model.gel.count``, 0 without a gel): ``gel_f`` (m,) vec3 [pN], ``gel_jac`` (m,) mat33
    [pN/µm × s], ``gel_energy`` (m,) or (0,).

    The globally implicit step (``model.global_solve``) adds the contact walk's pair list
    ``pairs`` (``kernels.contact.PairList``, capacity × ``numerics.pair_capacity`` pairs) and the
    conjugate-gradient scratch: the iterate ``xu``/``xw`` (the solved u⁺ [µm/s], ω⁺ [1/s]),
    residual ``ru``/``rw``, preconditioned residual ``zu``/``zw``, direction ``pu``/``pw`` and its
    image ``apu``/``apw`` (capacity,) vec3 each, the preconditioner factors ``inv_uu``/``inv_s``
    (capacity,) mat33, the scalars ``cg_rz`` (cap + 1,), ``cg_pap`` (cap,), ``cg_bz`` (1,) float64,
    and ``cg_stats`` (8,) int64 (``kernels.implicit.cg_finish``: steps, iterations, steps at the
    cap, pairs beyond the list, most iterations and most pairs of a step, steps short of the
    launched iterations, spare). Without it these are shape (0,)."""

    def __init__(self, model, capacity: int, energy: bool = False, pair_capacity: int | None = None):
        dev, vec, mat, real = model.device, model.vec, model.mat, model.real
        self.f = wp.zeros(capacity, dtype=vec, device=dev)
        self.m = wp.zeros(capacity, dtype=vec, device=dev)
        self.jac_uu = wp.zeros(capacity, dtype=mat, device=dev)
        self.jac_uw = wp.zeros(capacity, dtype=mat, device=dev)
        self.jac_ww = wp.zeros(capacity, dtype=mat, device=dev)
        self.energy = wp.zeros(capacity if energy else 0, dtype=real, device=dev)
        self.max_overlap = wp.zeros(1, dtype=real, device=dev)
        self.div_flag = wp.zeros(capacity, dtype=wp.int32, device=dev)
        self.div_offset = wp.zeros(capacity, dtype=wp.int32, device=dev)
        m = model.gel.count if model.gel is not None else 0
        self.gel_f = wp.zeros(m, dtype=vec, device=dev)
        self.gel_jac = wp.zeros(m, dtype=mat, device=dev)
        self.gel_energy = wp.zeros(m if energy else 0, dtype=real, device=dev)
        glob = getattr(model, "global_solve", False)
        nc = capacity if glob else 0
        for name in ("xu", "xw", "ru", "rw", "zu", "zw", "pu", "pw", "apu", "apw"):
            setattr(self, name, wp.zeros(nc, dtype=vec, device=dev))
        self.inv_uu = wp.zeros(nc, dtype=mat, device=dev)
        self.inv_s = wp.zeros(nc, dtype=mat, device=dev)
        cap = model.params.numerics.cg_iterations if glob else 0
        self.cg_rz = wp.zeros(cap + 1 if glob else 0, dtype=wp.float64, device=dev)
        self.cg_pap = wp.zeros(cap, dtype=wp.float64, device=dev)
        self.cg_bz = wp.zeros(1 if glob else 0, dtype=wp.float64, device=dev)
        self.cg_stats = wp.zeros(8 if glob else 0, dtype=wp.int64, device=dev)
        if pair_capacity is None:
            pair_capacity = capacity * model.params.numerics.pair_capacity
        np_ = pair_capacity if glob else 0
        pl = contact_kernels(real).PairList()
        pl.ij = wp.zeros(np_, dtype=wp.vec2i, device=dev)
        pl.k = wp.zeros(np_, dtype=real, device=dev)
        pl.e = wp.zeros(np_, dtype=vec, device=dev)
        pl.ai = wp.zeros(np_, dtype=vec, device=dev)
        pl.aj = wp.zeros(np_, dtype=vec, device=dev)
        pl.kr = wp.zeros(np_, dtype=real, device=dev)
        self.pair_count = wp.zeros(1, dtype=wp.int32, device=dev)
        pl.count = self.pair_count
        #: the pair list of the globally implicit step (shape 0 without it)
        self.pairs = pl
        self.pair_capacity = np_

    def clear(self):
        for a in (self.f, self.m, self.jac_uu, self.jac_uw, self.jac_ww, self.gel_f, self.gel_jac):
            a.zero_()
        for a in (self.energy, self.gel_energy):
            if a.shape[0]:
                a.zero_()
        self.pair_count.zero_()


class CellList:
    """warpfilm's spatial hash over ``npoints`` points: cells of width ``width`` [µm],
    coordinates floor(p/w) wrapped into ``dims`` (as ``wp.HashGrid`` does), one such grid per
    world (``model.nworlds``; the points are the worlds' in turn, npoints/nworlds each, and a
    point's key is offset by its world's first key, so no query meets another world). Rebuilt by three
    recorded operations — a key per point, ``radix_sort_pairs`` of (key, index) over the key
    bits only, each cell's range by binary search — all capturable in a CUDA graph. Not
    ``wp.HashGrid``: Warp 1.19 uploads each CUDA HashGrid descriptor from one static host
    buffer per dtype and a captured graph replays that upload from its address, so two grids
    rebuilt in one graph (cells and gel) get the same descriptor at replay — the illegal
    memory access seen on an H200 (docs/numerics.md). A query radius must not exceed the
    width (``cl_cells`` visits at most 3 cells per axis)."""

    def __init__(self, model, npoints: int, width: float, dims):
        self.width = float(width)
        self.inv = 1.0 / self.width
        self.dims = wp.vec3i(*[int(d) for d in dims])
        self.worlds = int(model.nworlds)
        if npoints % self.worlds:
            raise ValueError(f"a cell list over {npoints} points cannot be split into {self.worlds} worlds")
        #: keys of all worlds: nworlds × the cells of one grid
        self.ncell = int(self.dims[0] * self.dims[1] * self.dims[2]) * self.worlds
        if self.ncell >= 2**31:
            raise ParameterError(f"a cell list of {self.ncell} cells ({self.worlds} worlds) does not fit int32 keys")
        self.bits = max(1, int(self.ncell - 1).bit_length())
        self.npoints = int(npoints)
        dev = model.device
        self.keys = wp.zeros(2 * self.npoints, dtype=wp.int32, device=dev)
        self.order = wp.zeros(2 * self.npoints, dtype=wp.int32, device=dev)
        self.start = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        self.end = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        grid = geometry(model.real).CellGrid()
        grid.inv_width, grid.dims, grid.start, grid.end, grid.order = self.inv, self.dims, self.start, self.end, self.order
        #: the query the kernels read (``geometry.CellGrid``)
        self.grid = grid

    def ops(self, model, x, what: str) -> list:
        """Recorded operations rebuilding the list from the points ``x`` (npoints,)."""
        k, keys, order, m, bits = population_kernels(model.real), self.keys, self.order, self.npoints, self.bits
        return [
            launch(model, k.cell_list_keys, m, [self.inv, self.dims, self.worlds, x], [keys, order]),
            named(f"radix_sort({what})", lambda: wp.utils.radix_sort_pairs(keys, order, m, 0, bits)),
            launch(model, k.cell_list_ranges, self.ncell, [m, keys], [self.start, self.end]),
        ]

    def build(self, model, x, what: str = "points"):
        """Eager rebuild (outside the step program: virials at frames)."""
        for op in self.ops(model, x, what):
            op()

