"""Force terms, updaters and controls: each declared effect builds one small object, and that
object is the only place where its parameters reach its kernels.

A term's ``bind(params, real, device, effects)`` builds the ``@wp.struct`` of its kernel
parameters from ``Parameters`` (fields named as the parameter fields: ``shell_modulus``, not
``e0``); the same object then provides every launch of those kernels:

- ``ops(model, state, acc, dt)``: the operations (argument-free callables: recorded Warp
  launches, grid builds) that add its forces [pN] and moments [pN·µm] on the cells and gel
  particles of ``state`` into the solver's accumulators ``acc`` (and its implicit blocks:
  friction drag, Δt × own stiffness);
- ``virial(model, state, w_int, w_vis)`` (pair and substrate terms): its part of the per-cell
  virial (docs/model.md eqs. 18–19), and ``gel_virial(model, state, w_gel)`` (gel network,
  cell–gel): its part of the per-gel-particle virial, launched eagerly at frames
  (``warpfilm.stress``);
- ``evaluate(...)`` (cell contact, substrate, cell–gel): the batch kernel of the evaluation API.

An updater's ``ops(model, state, acc, dt)`` changes the state after integration (growth,
division); a control's ``ops(model, state, control, dt)`` sets the time-varying inputs of the
step (the compression ramp). The solver records these once per buffer parity and replays
them every step, so an ordinary step does no argument packing and no host synchronisation.
Effects that are not declared are never built: nothing is allocated, compiled or launched.
``EFFECTS`` (the registry at the end) names each effect, what it needs, its object and its
parameter section.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels.contact import contact_kernels
from .kernels.gel import gel_kernels
from .kernels.geometry import geometry
from .kernels.substrate import substrate_kernels
from .params import ParameterError, Parameters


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
    and ``cg_stats`` (8,) int64 (``kernels.dynamics.cg_finish``: steps, iterations, steps at the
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
        k, keys, order, m, bits = model.kernels, self.keys, self.order, self.npoints, self.bits
        return [
            launch(model, k.cell_list_keys, m, [self.inv, self.dims, self.worlds, x], [keys, order]),
            named(f"radix_sort({what})", lambda: wp.utils.radix_sort_pairs(keys, order, m, 0, bits)),
            launch(model, k.cell_list_ranges, self.ncell, [m, keys], [self.start, self.end]),
        ]

    def build(self, model, x, what: str = "points"):
        """Eager rebuild (outside the step program: virials at frames)."""
        for op in self.ops(model, x, what):
            op()


class CellContact:
    """Cell–cell Hertz contact, docs/model.md eqs. (1)–(2), over a cell list of the centres.

    The list is rebuilt from the current centres at every evaluation (a key per slot, a radix
    sort over the key bits, per-cell ranges: ``CellList``), with cell width and query radius
    ``cell.contact_range`` = L_max + 2R, the largest centre distance of any touching pair, so
    no contact can be missed.
    """

    name = "cell_contact"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.contact.CellContactParams`` of ``p``."""
        c, n = p.cell, p.numerics
        b = contact_kernels(real).CellContactParams()
        b.radius = c.radius
        b.shell_modulus = c.shell_modulus
        b.core_modulus = c.core_modulus
        b.core_overlap = c.core_overlap
        b.parallel_tolerance = n.parallel_tolerance
        b.line_contact = 1.0 if n.contact_law == "line" else 0.0
        b.search_radius = c.contact_range
        b.k_floor = hertz_stiffness(p, n.design_overlap)
        return b

    def __init__(self, model, capacity: int):
        self.k = contact_kernels(model.real)
        #: one ``CellContactParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real)
        self.resize(model, capacity)

    def resize(self, model, capacity: int):
        self.cells = CellList(model, capacity, model.search_radius, model.grid_dims)

    def _walk(self, model, kernel, state, stiff_dt, outputs):
        return launch(model, kernel, state.slots,
                      [self.p, self.cells.grid, stiff_dt, state.count, state.x, state.n, state.length, state.cell_id],
                      outputs)

    def ops(self, model, state, acc, dt: float = 0.0):
        """The list rebuild and the pair walk: forces, own blocks (× ``model.cell_stiff_factor``
        Δt) and, in the global scheme, the pair list ``acc.pairs``."""
        none = wp.empty(0, dtype=model.mat, device=model.device)
        return self.cells.ops(model, state.x, "cells") + [
            self._walk(model, self.k.cell_contact, state, model.cell_stiff_factor * dt,
                       [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.energy, acc.max_overlap, acc.pairs,
                        none])]

    def no_pairs(self, model):
        """An empty ``PairList`` (the virial walk)."""
        pl = self.k.PairList()
        dev, real, vec = model.device, model.real, model.vec
        pl.ij = wp.empty(0, dtype=wp.vec2i, device=dev)
        pl.k = pl.kr = wp.empty(0, dtype=real, device=dev)
        pl.e = pl.ai = pl.aj = wp.empty(0, dtype=vec, device=dev)
        pl.count = wp.zeros(1, dtype=wp.int32, device=dev)
        return pl

    def virial(self, model, state, w_int, w_vis):
        self.cells.build(model, state.x)
        vec, real, dev = model.vec, model.real, model.device
        e3, e33 = wp.empty(0, dtype=vec, device=dev), wp.empty(0, dtype=model.mat, device=dev)
        self._walk(model, self.k.cell_virial, state, 0.0,
                   [e3, e3, e33, e33, e33, wp.empty(0, dtype=real, device=dev), wp.empty(0, dtype=real, device=dev),
                    self.no_pairs(model), w_int])()

    @classmethod
    def evaluate(cls, p: Parameters, real, device, x, n, length, energy, f, m):
        """Every pair of each configuration (b, n) by brute force (evaluation API)."""
        wp.launch(contact_kernels(real).cell_contact_batch, dim=x.shape, inputs=[cls.bind(p, real), x, n, length],
                  outputs=[energy, f, m], device=device)


class Substrate:
    """Rigid plane z = 0: elastic (7–9), adhesion (10–12), friction (15–16) by quadrature."""

    name = "substrate"
    #: the parts of the evaluation API
    PARTS = {"elastic": 0, "adhesion": 1, "friction": 2}

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.substrate.SubstrateParams`` of ``p`` (its quadrature rule on ``device``)."""
        c, s = p.cell, p.substrate
        npr = np.float64 if real == wp.float64 else np.float32
        u, w = gauss_legendre_unit(s.quadrature_points)
        b = substrate_kernels(real).SubstrateParams()
        b.radius = c.radius
        b.shell_modulus = c.shell_modulus
        b.core_modulus = c.core_modulus
        b.core_overlap = c.core_overlap
        b.adhesion = s.adhesion
        b.friction = s.friction
        b.adhesion_regularization = s.adhesion_regularization
        b.nodes = wp.array(u.astype(npr), dtype=real, device=device)
        b.weights = wp.array(w.astype(npr), dtype=real, device=device)
        return b

    def __init__(self, model, capacity: int):
        self.k = substrate_kernels(model.real)
        #: one ``SubstrateParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real, model.device)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        return [launch(model, self.k.substrate_forces, state.slots,
                       [self.p, model.cell_stiff_factor * dt, state.count, state.x, state.n, state.length],
                       [acc.f, acc.m, acc.energy, acc.jac_uu, acc.jac_uw, acc.jac_ww])]

    def virial(self, model, state, w_int, w_vis):
        wp.launch(self.k.substrate_virial, dim=state.slots,
                  inputs=[self.p, state.count, state.x, state.n, state.length, state.u, state.omega],
                  outputs=[w_int, w_vis], device=model.device)

    @classmethod
    def evaluate(cls, p: Parameters, real, device, part: str, x, n, length, u, omega, energy, f, m):
        """One part (``PARTS``) of the substrate term for each cell independently (evaluation API)."""
        wp.launch(substrate_kernels(real).substrate_batch, dim=x.shape[0],
                  inputs=[cls.PARTS[part], cls.bind(p, real, device), x, n, length, u, omega],
                  outputs=[energy, f, m], device=device)


class Noise:
    """Symmetry-breaking random force 10⁻⁷E₀R² and moment 10⁻⁷E₀R³ per step (docs/model.md §8)."""

    name = "noise"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.dynamics.NoiseParams`` of ``p``: seed, force amplitude [pN], moment
        amplitude [pN·µm]."""
        from .kernels.dynamics import dynamics_kernels

        c, d = p.cell, p.dynamics
        b = dynamics_kernels(real).NoiseParams()
        b.seed = d.seed
        b.force = d.noise * c.shell_modulus * c.radius**2
        b.moment = d.noise * c.shell_modulus * c.radius**3
        return b

    def __init__(self, model, capacity: int):
        #: one ``NoiseParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real)
        self.off = all(s.force == 0.0 for s in self.p.structs)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        if self.off:
            return []
        return [launch(model, model.kernels.noise_forces, state.slots,
                       [self.p, state.count, state.step, state.n, state.cell_id],
                       [acc.f, acc.m])]


class Growth:
    """Growth ΔL = γ(4/3 R + L)Δt and division by prefix-scan compaction (docs/model.md §2)."""

    name = "growth"

    def __init__(self, model, capacity: int):
        c = model.params.cell
        self.radius, self.division_length = c.radius, c.division_length
        self.growth_rate, self.growth_rate_cv = c.growth_rate, c.growth_rate_cv
        #: (nworlds,) the worlds' seeds (the daughters' growth rates)
        self.seed = model.world_seeds()

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt):
        k = model.kernels
        flag, offset = acc.div_flag, acc.div_offset
        return [
            launch(model, k.grow, state.slots,
                   [self.radius, self.division_length, dt, state.count, state.gamma, state.error], [state.length, flag]),
            named("array_scan(division)", lambda: wp.utils.array_scan(flag, offset, inclusive=False)),
            launch(model, k.divide, state.slots,
                   [self.radius, self.division_length, self.seed, self.growth_rate, self.growth_rate_cv,
                    state.count, state.next_id, flag, offset],
                   [state.x, state.n, state.length, state.u, state.omega, state.gamma, state.cell_id, state.parent_id]),
            launch(model, k.finish_division, state.nworlds,
                   [state.capacity, flag, offset, state.count, state.next_id, state.overflow]),
        ]


class GelExclusion:
    """The gel's excluded volume (docs/model.md §5): a harmonic repulsion between gel particles
    closer than r_ex = ``gel.exclusion_range`` × spacing that are not bonded. Part of the
    ``gel`` effect (built by ``GelNetwork`` when ``gel.exclusion_stiffness`` > 0).

    The pairs come from a Verlet list (``kernels.gel.GelPairList``): each particle's unbonded
    neighbours within r_ex + skin (skin = ``gel.exclusion_skin`` × spacing), ``gel.pair_slots``
    per particle, rebuilt in the step where some particle has moved more than skin/2 since the
    last build — decided on the device (a flag that gates the build kernels), so the step stays
    one recorded sequence with no host synchronisation. The list only selects candidates: the
    forces are exactly those of every unbonded pair within r_ex, summed in index order, so
    the result does not depend on when the list was built. ``reference_ops`` gives the same
    forces from a walk over a cell list of all particles (the former implementation; tests).
    Worlds: the build's cell list is one grid per world (``pl.worlds``), so a particle's list
    holds only its own world's particles; the rebuild flag is the batch's (a build in any
    world rebuilds all, which does not change a bit of the forces)."""

    name = "gel_exclusion"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=(), x_ref=None):
        """``kernels.gel.GelExclusionParams`` of ``p`` (``x_ref``: the network's reference
        positions, ``model.gel.x_ref``)."""
        gp = p.gel
        b = gel_kernels(real).GelExclusionParams()
        b.exclusion_stiffness = gp.exclusion_stiffness
        b.exclusion_distance = gp.exclusion_range * gp.spacing
        b.bond_distance = gp.bond_cutoff * gp.spacing
        if x_ref is not None:
            b.x_ref = x_ref
        return b

    def __init__(self, model, capacity: int = 0):
        from . import gel as _gel

        self.k = gel_kernels(model.real)
        gp = model.params.gel
        self.p = self.bind(model.params, model.real, x_ref=model.gel.x_ref)
        m, dev = model.gel.count, model.device
        self.skin = gp.exclusion_skin * gp.spacing
        # cells a hair wider than the query radius r_ex + skin: a query then never spans more
        # than 3 cells per axis even after rounding r_ex + skin in float32 on the device
        width = (self.p.exclusion_distance + self.skin) * (1.0 + 1e-5)
        pl = self.k.GelPairList()
        pl.skin = self.skin
        self.slots = _gel.pair_slots(gp)
        pl.pair_j = wp.zeros((m, self.slots), dtype=wp.int32, device=dev)
        pl.pair_n = wp.zeros(m, dtype=wp.int32, device=dev)
        pl.x_build = wp.zeros(m, dtype=model.vec, device=dev)
        pl.rebuild = wp.array([1, 0], dtype=wp.int32, device=dev)  # the first step builds
        dims = gel_cell_dims(model, width)
        pl.inv_width, pl.dims = 1.0 / width, wp.vec3i(*dims)
        pl.worlds = model.nworlds
        self.ncell = int(np.prod(dims)) * model.nworlds  # one grid per world
        pl.key = wp.zeros(m, dtype=wp.int32, device=dev)
        pl.count = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.start = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.fill = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.order = wp.zeros(m, dtype=wp.int32, device=dev)
        #: the Verlet list (device arrays; ``pl.rebuild.numpy()[1]`` counts the builds)
        self.pl = pl
        self._ref = None

    @property
    def builds(self) -> int:
        """How many times the list has been built (a host read)."""
        return int(self.pl.rebuild.numpy()[1])

    def list_ops(self, model, state) -> list:
        """Recorded operations bringing the list up to date for ``state.gel_x`` (gated)."""
        k, pl, m, x = self.k, self.pl, model.gel.count, state.gel_x
        return [
            launch(model, k.pairs_check, m, [pl, x]),
            launch(model, k.pairs_zero, self.ncell, [pl]),
            launch(model, k.pairs_count, m, [pl, x]),
            named("array_scan(gel pairs)", lambda: wp.utils.array_scan(pl.count, pl.start, inclusive=False)),
            launch(model, k.pairs_fill, m, [pl]),
            launch(model, k.pairs_build, m, [model.gel.net, self.p, x], [pl, state.error]),
            launch(model, k.pairs_finish, 1, [pl]),
        ]

    def ops(self, model, state, acc, dt: float = 0.0):
        return self.list_ops(model, state) + [
            launch(model, self.k.exclusion_list_forces, model.gel.count,
                   [model.gel.net, self.p, self.pl, model.stiff_factor * dt, state.gel_x],
                   [acc.gel_f, acc.gel_jac, acc.gel_energy])]

    def gel_virial(self, model, state, w_gel):
        for op in self.list_ops(model, state):
            op()
        wp.launch(self.k.exclusion_list_virial, dim=model.gel.count,
                  inputs=[model.gel.net, self.p, self.pl, state.gel_x], outputs=[w_gel], device=model.device)

    # -- the reference: a walk over a cell list of all gel particles (every step rebuilt)
    def reference_ops(self, model, state, acc, dt: float = 0.0, virial=None):
        """The same forces (or, with ``virial`` a (m,) mat33 array, the virial) from the
        cell-list walk ``kernels.gel.exclusion_walk`` — no Verlet list."""
        if self._ref is None:
            self._ref = (gel_cell_list(model, self.p.exclusion_distance),
                         wp.zeros(model.gel.count, dtype=model.vec, device=model.device))
        cells, xs = self._ref
        dev = model.device
        none = wp.empty(0, dtype=model.mat, device=dev)
        grid = cells.ops(model, state.gel_x, "gel exclusion") + [
            launch(model, self.k.sorted_positions, model.gel.count, [cells.order, state.gel_x], [xs])]
        inputs = [model.gel.net, self.p, cells.grid, model.stiff_factor * dt, state.gel_x, xs]
        if virial is None:
            return grid + [launch(model, self.k.exclusion_forces, model.gel.count, inputs,
                                  [acc.gel_f, acc.gel_jac, acc.gel_energy, none])]
        return grid + [launch(model, self.k.exclusion_virial, model.gel.count, inputs,
                              [wp.empty(0, dtype=model.vec, device=dev), none,
                               wp.empty(0, dtype=model.real, device=dev), virial])]


class GelNetwork:
    """Gel pair springs and angle springs (docs/model.md §5), on the gel particles of the state; the
    network is the model's (``model.gel.net``); with ``gel.exclusion_stiffness`` > 0 also the
    excluded volume (``GelExclusion``).

    Two layouts of the same forces (equal to round-off, tests/test_gel_layout.py):
    ``"gather"`` (on CUDA devices) — one kernel per step, ``kernels.gel.network_forces``,
    in which every particle sums its bonds, its angles as vertex and as end (the network's
    ``Gel.angle_incidence`` rows) and its excluded-volume pairs: no atomics, one
    read-modify-write of the accumulators, one summation order; ``"scatter"`` (on the CPU,
    where an atomic is a plain add and gathering would evaluate each angle three times) —
    ``bond_forces``, ``angle_forces`` (vertex thread adds into its ends) and the excluded
    volume's kernel. ``layout`` overrides the choice."""

    name = "gel"

    def __init__(self, model, capacity: int, layout: str | None = None):
        self.k = gel_kernels(model.real)
        self.exclusion = GelExclusion(model) if model.params.gel.exclusion_stiffness > 0 else None
        if layout is None:
            layout = "gather" if wp.get_device(model.device).is_cuda else "scatter"
        if layout not in ("gather", "scatter"):
            raise ParameterError(f"layout = {layout!r} is not allowed: expected 'gather' or 'scatter'")
        self.layout = layout
        if layout == "gather":
            self.incidence = model.gel.angle_incidence()
            if self.exclusion is None:  # the kernel's unused excluded-volume arguments
                self._p, self._pl = self.k.GelExclusionParams(), self.k.GelPairList()
            else:
                self._p, self._pl = self.exclusion.p, self.exclusion.pl

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        gl = model.gel
        if self.layout == "gather":
            ops = self.exclusion.list_ops(model, state) if self.exclusion is not None else []
            kern = self.k.network_forces_excl if self.exclusion is not None else self.k.network_forces
            return ops + [launch(model, kern, gl.count,
                                 [gl.net, self.incidence, self._p, self._pl, model.stiff_factor * dt, state.gel_x],
                                 [acc.gel_f, acc.gel_jac, acc.gel_energy])]
        ops = [launch(model, self.k.bond_forces, gl.count, [gl.net, model.stiff_factor * dt, state.gel_x],
                      [acc.gel_f, acc.gel_jac, acc.gel_energy])]
        if gl.k_angle > 0:
            ops.append(launch(model, self.k.angle_forces, gl.count, [gl.net, state.gel_x],
                              [acc.gel_f, acc.gel_energy]))
        if self.exclusion is not None:
            ops += self.exclusion.ops(model, state, acc, dt)
        return ops

    def gel_virial(self, model, state, w_gel):
        """The network's virial per gel particle [pN·µm] added into ``w_gel`` (m,) mat33
        (``kernels.gel.gel_virial``, and the excluded volume's)."""
        gl = model.gel
        wp.launch(self.k.gel_virial, dim=gl.count, inputs=[gl.net, state.gel_x], outputs=[w_gel],
                  device=model.device)
        if self.exclusion is not None:
            self.exclusion.gel_virial(model, state, w_gel)


class GelSubstrate:
    """Gel particles on the glass: Hertz E₁ and adhesion Σ₁ (docs/model.md §6, last paragraph)."""

    name = "gel_substrate"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.gel.GelSubstrateParams`` of ``p``."""
        gp = p.gel
        b = gel_kernels(real).GelSubstrateParams()
        b.particle_radius = gp.particle_radius
        b.substrate_modulus = gp.substrate_modulus
        b.substrate_adhesion = gp.substrate_adhesion
        return b

    def __init__(self, model, capacity: int):
        self.k = gel_kernels(model.real)
        self.p = self.bind(model.params, model.real)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        return [launch(model, self.k.gel_substrate, model.gel.count, [self.p, model.stiff_factor * dt, state.gel_x],
                       [acc.gel_f, acc.gel_jac, acc.gel_energy])]


def gel_cell_dims(model, width: float) -> list:
    """Cells per axis of a gel cell list of width ``width`` [µm]: the box + 2 per axis, ≤ 256."""
    box = model.box
    return [max(1, min(256, int(np.ceil((box.hi[a] - box.lo[a]) / width)) + 2)) for a in range(3)]


def gel_cell_list(model, width: float) -> CellList:
    """A cell list over the gel particles covering the box (+2 cells per axis, ≤ 256)."""
    return CellList(model, model.gel.count, width, gel_cell_dims(model, width))


class CellGel:
    """Cell–gel Hertz repulsion with R_eq and the hard core (3, 5) plus, when the scene
    declares ``cell_gel_adhesion``, the JKR-type adhesion π a² γ_cg (4, 6). Each cell queries
    a cell list over the gel particles (``CellList``, rebuilt every step) within
    L_div/2 + R + R_gel of its centre, one thread per (cell, covering gel cell). Worlds: both
    cell lists (the gel particles', the cells') are one grid per world and the parameters one
    ``CellGelParams`` per world (E₀, E_c, γ_cg may differ), so a cell meets only its world's gel
    particles and a gel particle only its world's cells."""

    name = "cell_gel"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.gel.CellGelParams`` of ``p``; the adhesion only with ``cell_gel_adhesion``."""
        c, gp = p.cell, p.gel
        b = gel_kernels(real).CellGelParams()
        b.radius = c.radius
        b.particle_radius = gp.particle_radius
        b.shell_modulus = c.shell_modulus
        b.core_modulus = c.core_modulus
        b.core_overlap = c.core_overlap
        b.cell_adhesion = gp.cell_adhesion if "cell_gel_adhesion" in effects else 0.0
        b.search_radius = CellGel.search_radius(p)
        r_eq = 2 * gp.particle_radius * c.radius / (c.radius + gp.particle_radius)
        b.k_floor = hertz_stiffness(p, p.numerics.design_overlap, r_eq)
        return b

    @staticmethod
    def search_radius(p: Parameters) -> float:
        """L_div/2 + R + R_gel [µm]: the query radius, and the width of the gel cell list."""
        return p.cell.division_length / 2 + p.cell.radius + p.gel.particle_radius

    def __init__(self, model, capacity: int):
        self.k = gel_kernels(model.real)
        #: one ``CellGelParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real, effects=model.effects)
        # queries visit ≤ 3 cells per axis: radius ≤ width
        self.cells = gel_cell_list(model, self.search_radius(model.params))
        self.resize(model, capacity)

    def resize(self, model, capacity: int):
        """The per-(cell, covering gel cell) partial sums (``kernels.gel.CellGelPartials``) and
        the cell list of the cell centres that the gel particles query (width = the search
        radius, over the capacity slots) with its near-a-cell flags."""
        dev, shape = model.device, (int(capacity), 27)
        width = self.search_radius(model.params) * (1.0 + 1e-5)  # ≥ the query radius after rounding
        self.cell_cells = CellList(model, int(capacity), width, gel_cell_dims(model, width))
        self.flag = wp.zeros(self.cell_cells.ncell, dtype=wp.int32, device=dev)
        part = self.k.CellGelPartials()
        part.f, part.m = wp.zeros(shape, dtype=model.vec, device=dev), wp.zeros(shape, dtype=model.vec, device=dev)
        part.ju, part.juw, part.jw = (wp.zeros(shape, dtype=model.mat, device=dev) for _ in range(3))
        part.e = wp.zeros(shape, dtype=model.real, device=dev)
        self.part = part

    def _walk(self, model, kernel, state, stiff_dt, outputs):
        return launch(model, kernel, state.slots,
                      [self.p, self.cells.grid, stiff_dt, state.count, state.x, state.n, state.length, state.gel_x],
                      outputs)

    def ops(self, model, state, acc, dt: float = 0.0):
        """The cells' side: the gel cell list, the forces parallel over (cell, covering gel
        cell) pairs (``kernels.gel.cell_gel``) and their per-cell sum in a fixed order
        (``cell_gel_reduce``). The particles' side: a cell list of the cell centres, flags of
        where cells are, and each gel particle near one gathering its pairs
        (``cell_gel_particles``). No atomics: bit-identical on every launch and device."""
        cc, sdt = self.cell_cells, model.stiff_factor * dt
        return self.cells.ops(model, state.gel_x, "gel") + [
            launch(model, self.k.cell_gel, (state.slots, 27),
                   [self.p, self.cells.grid, sdt, state.count, state.x, state.n, state.length, state.gel_x],
                   [self.part]),
            launch(model, self.k.cell_gel_reduce, state.slots, [state.count, self.part],
                   [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.energy]),
        ] + cc.ops(model, state.x, "cells for the gel") + [
            launch(model, self.k.cell_gel_clear, cc.ncell, [self.flag]),
            launch(model, self.k.cell_gel_mark, state.slots, [self.p, cc.grid, state.count, state.x, self.flag]),
            launch(model, self.k.cell_gel_particles, model.gel.count,
                   [self.p, cc.grid, self.flag, sdt, state.count, state.x, state.n, state.length, state.gel_x],
                   [acc.gel_f, acc.gel_jac]),
        ]

    def serial_ops(self, model, state, acc, dt: float = 0.0):
        """The same forces, one thread per cell walking its gel cells in turn (the former
        implementation; tests)."""
        none = wp.empty(0, dtype=model.mat, device=model.device)
        return self.cells.ops(model, state.gel_x, "gel") + [
            self._walk(model, self.k.cell_gel_serial, state, model.stiff_factor * dt,
                       [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.gel_f, acc.gel_jac, acc.energy, none,
                        none])]

    def _virial(self, model, state, w_cell, w_gel):
        self.cells.build(model, state.gel_x)
        vec, mat, dev = model.vec, model.mat, model.device
        e3, e33 = wp.empty(0, dtype=vec, device=dev), wp.empty(0, dtype=mat, device=dev)
        self._walk(model, self.k.cell_gel_virial, state, 0.0,
                   [e3, e3, e33, e33, e33, e3, e33, wp.empty(0, dtype=model.real, device=dev), w_cell, w_gel])()

    @classmethod
    def evaluate(cls, p: Parameters, real, device, effects, x, n, length, xg, energy, f, m, fg):
        """Every cell against every gel particle of each configuration (b, ·) by brute force
        (evaluation API); the adhesion with ``cell_gel_adhesion`` in ``effects``."""
        wp.launch(gel_kernels(real).cell_gel_batch, dim=x.shape, inputs=[cls.bind(p, real, effects=effects), x, n,
                                                                         length, xg],
                  outputs=[energy, f, m, fg], device=device)

    def virial(self, model, state, w_int, w_vis):
        """The cell–gel part of each cell's virial, added into ``w_int``."""
        self._virial(model, state, w_int, wp.empty(0, dtype=model.mat, device=model.device))

    def gel_virial(self, model, state, w_gel):
        """The cell–gel part of each gel particle's virial, added into ``w_gel`` (the other end
        of the same pairs: the cells' and the particles' parts sum to Σ (x_g − x_c) ⊗ F_c)."""
        self._virial(model, state, wp.empty(0, dtype=model.mat, device=model.device), w_gel)


class LateralCompression:
    """A control, not a force: sets the anchors' strain (``control.anchor_strain``) by the
    biaxial ramp of docs/model.md §12 for the end of the step being taken (one launch of one
    thread per step, reading the device clock: no host work, graph-capturable)."""

    name = "lateral_compression"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.gel.CompressionParams`` of ``p``."""
        cp = p.compression
        b = gel_kernels(real).CompressionParams()
        b.start = cp.start
        b.ramp = cp.ramp
        b.strain = cp.strain
        return b

    def __init__(self, model, capacity: int):
        self.k = gel_kernels(model.real)
        self.p = self.bind(model.params, model.real)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, control, dt: float = 0.0):
        return [launch(model, self.k.compression_ramp, 1, [self.p, dt, state.clock], [control.anchor_strain])]


@dataclass(frozen=True)
class Effect:
    """One entry of the effect registry: ``name`` as scenes declare it, ``doc`` what it builds,
    ``requires`` the effects it needs, ``term`` the object it builds (a force term, an updater
    or a control; None: a switch read by another term or by the writer), ``kind`` of that
    object, ``section`` its parameter section, ``owns`` the scene entries (a section or
    ``section.field``) that may only be set when it is declared."""

    name: str
    doc: str
    requires: tuple = ()
    term: type | None = None
    kind: str | None = None
    section: str | None = None
    owns: tuple = ()


#: the effect registry; force terms are evaluated in this order
EFFECTS = {e.name: e for e in (
    Effect("cell_contact", "Hertz hard-core/soft-shell contacts between cells", term=CellContact, kind="force",
           section="cell"),
    Effect("growth", "cells grow at rate γ and divide at cell.division_length", term=Growth, kind="update",
           section="cell"),
    Effect("substrate", "the glass at z = 0: contact, adhesion and friction along each cell's axis", term=Substrate,
           kind="force", section="substrate"),
    Effect("noise", "random forces and moments (dynamics section)", term=Noise, kind="force", section="dynamics"),
    Effect("gel", "the elastic particle network filling the box (gel section)", term=GelNetwork, kind="force",
           section="gel", owns=("gel",)),
    Effect("gel_substrate", "gel particles rest and adhere on the glass", requires=("gel", "substrate"),
           term=GelSubstrate, kind="force", section="gel"),
    Effect("cell_gel", "contact forces between cells and gel particles", requires=("gel",), term=CellGel,
           kind="force", section="gel"),
    Effect("cell_gel_adhesion", "JKR-type cell-gel adhesion", requires=("cell_gel",), section="gel"),
    Effect("lateral_compression", "the gel's lateral boundaries move in (compression section)", requires=("gel",),
           term=LateralCompression, kind="control", section="compression", owns=("compression",)),
    Effect("patterned_stiffness", "a softer vertical cylinder in the gel (gel.soft_cylinder_radius, gel.soft_factor)",
           requires=("gel",), section="gel", owns=("gel.soft_cylinder_radius", "gel.soft_factor")),
    Effect("stress", "per-cell and per-gel-particle virial stress in every frame (what analyze reports)"),
)}
#: effects of a model built without a list: the colony on glass
DEFAULT_EFFECTS = ("cell_contact", "growth", "substrate", "noise")


def check_effects(effects) -> tuple:
    """Validate a list of effect names: known, and what each needs declared."""
    effects = tuple(effects)
    for e in effects:
        if e not in EFFECTS:
            raise ParameterError(f"effects: {e!r} is not an effect: expected any of {', '.join(EFFECTS)}")
        for need in EFFECTS[e].requires:
            if need not in effects:
                raise ParameterError(f"effects: {e!r} needs {need!r}, which is not declared")
    return effects


def check_owned(effects, data: dict):
    """Every section or field of a scene's ``data`` that an effect owns is set only with that
    effect declared."""
    for eff in EFFECTS.values():
        if eff.name in effects:
            continue
        for own in eff.owns:
            sec, _, fld = own.partition(".")
            if sec in data and (not fld or (isinstance(data[sec], dict) and fld in data[sec])):
                what, where = (f"{sec} parameters", f"[{sec}]") if not fld else (own, own)
                raise ParameterError(f"{own}: the scene sets {what} but does not declare the {eff.name!r} effect; "
                                     f"add it to effects or remove {where}")


def build_terms(model, capacity: int, kind: str) -> list:
    """The objects of the declared effects of ``kind`` ("force", "update" or "control"), in
    registry order."""
    return [e.term(model, capacity) for e in EFFECTS.values() if e.kind == kind and model.has(e.name)]
