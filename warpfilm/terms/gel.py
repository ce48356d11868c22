"""The gel's terms, docs/model.md §4–6 and §12, each with its binding, launches and virial:

- ``GelExclusion``: the excluded volume between unbonded gel particles, from a Verlet list
  (part of the ``gel`` effect; kernels: ``kernels.gel_exclusion``);
- ``GelNetwork``: pair and angle springs (and the excluded volume), gathered or scattered
  (``kernels.gel_forces``);
- ``GelSubstrate``: gel particles on the glass (``kernels.gel_motion``);
- ``CellGel``: cell–gel contact and adhesion, with its evaluation API (``kernels.cell_gel``);
- ``LateralCompression``: the control that strains the anchors (``kernels.gel_motion``);

and the helpers they and the gel's builder (``warpfilm.gel``, which imports them from here)
share: the cell lists over the gel particles (``gel_cell_dims``, ``gel_cell_list``) and pure
functions of the gel parameters (``pair_slots``: the Verlet list's row; ``gel_equilibrium_overlap``:
a particle resting on the glass). The network itself is the model's (``model.gel``, built by
``warpfilm.gel.Gel``); nothing here imports ``warpfilm.gel``.
"""
from __future__ import annotations

import math
import os

import numpy as np
import warp as wp

from ..kernels.cell_gel import cell_gel_kernels
from ..kernels.gel_exclusion import gel_exclusion_kernels
from ..kernels.gel_forces import gel_force_kernels
from ..kernels.gel_motion import gel_motion_kernels
from ..params import ParameterError, Parameters
from .base import CellList, hertz_stiffness, launch, named


def pair_slots(gp) -> int:
    """Verlet-list row of the excluded volume: twice the particles within r_ex + skin at the
    built density, in multiples of 8 (48 for the defaults, which hold ~6 unbonded neighbours
    in the built network, ≤ 26 after 20% biaxial compression and ≤ 35 in the first steps of a
    20% step compression next to the anchors; docs/analysis.md)."""
    r = gp.exclusion_range + gp.exclusion_skin  # in spacings: ρ r³ s³ = r³ particles per r-ball volume / (4π/3)
    return max(16, 8 * math.ceil(2.0 * 4.0 / 3.0 * math.pi * r**3 / 8.0))


#: how a particle's fixed-width rows (bond slots, angle slots, Verlet-list slots) lie in memory:
#: "auto" = slot-major on a CUDA device, particle-major on the CPU; "rows" or "columns" force one
#: (``WARPFILM_GEL_LAYOUT``, for benchmarks and the tests that check both give the same bits)
LAYOUT_ENV = "WARPFILM_GEL_LAYOUT"


def slot_columns(device) -> bool:
    """Whether the per-particle slot arrays on ``device`` are stored slot-major (see
    ``slot_rows``): on a CUDA device, unless ``WARPFILM_GEL_LAYOUT`` says otherwise."""
    mode = os.environ.get(LAYOUT_ENV, "auto")
    if mode not in ("auto", "rows", "columns"):
        raise ParameterError(f"{LAYOUT_ENV} = {mode!r} is not allowed: use 'auto', 'rows' or 'columns'")
    return mode == "columns" or (mode == "auto" and wp.get_device(device).is_cuda)


def slot_rows(m: int, slots: int, dtype, device, values=None) -> wp.array:
    """An (m, slots) array of per-particle rows (particle i's row ``a[i, :]``, as every kernel
    indexes it) zero-filled or set to ``values``. On a CUDA device its storage is slot-major,
    (slots, m) seen through its transpose: a warp's 32 threads reading slot b of 32 consecutive
    particles then read one 128-byte line instead of 32 (coalesced), while the CPU keeps each
    row contiguous for its cache. The layout changes addresses only, never a value or the order
    of a sum: the two give the same bits (tests/test_gel_layout.py)."""
    if slot_columns(device):
        a = wp.zeros((slots, m), dtype=dtype, device=device).transpose()
    else:
        a = wp.zeros((m, slots), dtype=dtype, device=device)
    if values is not None:
        a.assign(np.ascontiguousarray(values))
    return a


def exclusion_query(gel, width: float) -> np.ndarray:
    """Each particle's search radius for the excluded volume's Verlet list in a graded network
    [µm] (``FineRegion.search_radius`` of its world's region; ``width`` = r_ex + skin)."""
    q = np.full(gel.count, float(width))
    for w, g in enumerate(gel.world_gels):
        s0 = w * gel.world_size
        q[s0:s0 + g.count] = g.region.search_radius(g.x_ref.numpy(), g.hscale.numpy(), width)
    return q


def gel_equilibrium_overlap(gp) -> float:
    """δ of a gel particle resting on the glass: 5/2 E₁R^½δ^{3/2} = Σ₁πR [µm]."""
    if gp.substrate_adhesion <= 0 or gp.substrate_modulus <= 0:
        return 0.0
    return (gp.substrate_adhesion * math.pi * gp.particle_radius
            / (2.5 * gp.substrate_modulus * math.sqrt(gp.particle_radius))) ** (2.0 / 3.0)


class GelExclusion:
    """The gel's excluded volume (docs/model.md §5): a harmonic repulsion between gel particles
    closer than r_ex = ``gel.exclusion_range`` × spacing that are not bonded. Part of the
    ``gel`` effect (built by ``GelNetwork`` when ``gel.exclusion_stiffness`` > 0).

    The pairs come from a Verlet list (``kernels.gel_exclusion.GelPairList``): each particle's unbonded
    neighbours within r_ex + skin (skin = ``gel.exclusion_skin`` × spacing), ``pair_slots``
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
        """``kernels.gel_exclusion.GelExclusionParams`` of ``p`` (``x_ref``: the network's reference
        positions, ``model.gel.x_ref``)."""
        gp = p.gel
        b = gel_exclusion_kernels(real).GelExclusionParams()
        b.exclusion_stiffness = gp.exclusion_stiffness
        b.exclusion_distance = gp.exclusion_range * gp.spacing
        b.bond_distance = gp.bond_cutoff * gp.spacing
        if x_ref is not None:
            b.x_ref = x_ref
        return b

    def __init__(self, model, capacity: int = 0):
        self.k = gel_exclusion_kernels(model.real)
        gp = model.params.gel
        self.p = self.bind(model.params, model.real, x_ref=model.gel.x_ref)
        m, dev = model.gel.count, model.device
        self.skin = gp.exclusion_skin * gp.spacing
        # cells a hair wider than the query radius r_ex + skin: a query then never spans more
        # than 3 cells per axis even after rounding r_ex + skin in float32 on the device
        width = (self.p.exclusion_distance + self.skin) * (1.0 + 1e-5)
        pl = self.k.GelPairList()
        pl.skin = self.skin
        self.slots = pair_slots(gp)
        pl.pair_j = slot_rows(m, self.slots, wp.int32, dev)
        pl.pair_n = wp.zeros(m, dtype=wp.int32, device=dev)
        pl.x_build = wp.zeros(m, dtype=model.vec, device=dev)
        pl.rebuild = wp.array([1, 0], dtype=wp.int32, device=dev)  # the first step builds
        dims = gel_cell_dims(model, width)
        pl.inv_width, pl.dims = 1.0 / width, wp.vec3i(*dims)
        pl.worlds = model.nworlds
        pl.active = model.gel.active
        self.ncell = int(np.prod(dims)) * model.nworlds  # one grid per world
        pl.key = wp.zeros(m, dtype=wp.int32, device=dev)
        pl.count = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.start = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.fill = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        pl.order = wp.zeros(m, dtype=wp.int32, device=dev)
        if model.gel.graded and model.has("lateral_compression"):
            # every scale has the excluded volume, reach and stiffness × (sᵢ + sⱼ)/2 (docs/model.md §5):
            # without compression the far field's small strains bring no unbonded pair within reach
            q = exclusion_query(model.gel, width)
            pl.query = wp.array(q.astype(model.np_real), dtype=model.real, device=dev)
        else:
            pl.query = wp.empty(0, dtype=model.real, device=dev)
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
            launch(model, k.pairs_check, m, [model.gel.net, pl, x]),
            launch(model, k.pairs_zero, self.ncell, [pl]),
            launch(model, k.pairs_count, m, [pl, x]),
            named("array_scan(gel pairs)", lambda: wp.utils.array_scan(pl.count, pl.start, inclusive=False)),
            launch(model, k.pairs_fill, m, [pl]),
            launch(model, k.pairs_build, m, [model.gel.net, self.p, state.live, x], [pl, state.error]),
            launch(model, k.pairs_finish, 1, [pl]),
        ]

    def ops(self, model, state, acc, dt: float = 0.0):
        return self.list_ops(model, state) + [
            launch(model, self.k.exclusion_list_forces, model.gel.count,
                   [model.gel.net, self.p, self.pl, model.stiff_factor * dt, state.live, state.gel_x],
                   [acc.gel_f, acc.gel_jac, acc.gel_energy])]

    def gel_virial(self, model, state, w_gel):
        for op in self.list_ops(model, state):
            op()
        wp.launch(self.k.exclusion_list_virial, dim=model.gel.count,
                  inputs=[model.gel.net, self.p, self.pl, state.gel_x], outputs=[w_gel], device=model.device)

    # -- the reference: a walk over a cell list of all gel particles (every step rebuilt)
    def reference_ops(self, model, state, acc, dt: float = 0.0, virial=None):
        """The same forces (or, with ``virial`` a (m,) mat33 array, the virial) from the
        cell-list walk ``kernels.gel_exclusion.exclusion_walk`` — no Verlet list."""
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
    ``"gather"`` (on CUDA devices) — one kernel per step, ``kernels.gel_forces.network_forces``,
    in which every particle sums its bonds, its angles as vertex and as end (the network's
    ``Gel.angle_incidence`` rows) and its excluded-volume pairs: no atomics, one
    read-modify-write of the accumulators, one summation order; ``"scatter"`` (on the CPU,
    where an atomic is a plain add and gathering would evaluate each angle three times) —
    ``bond_forces``, ``angle_forces`` (vertex thread adds into its ends) and the excluded
    volume's kernel. ``layout`` overrides the choice."""

    name = "gel"

    def __init__(self, model, capacity: int, layout: str | None = None):
        self.k = gel_force_kernels(model.real)
        self.exclusion = GelExclusion(model) if model.params.gel.exclusion_stiffness > 0 else None
        if layout is None:
            layout = "gather" if wp.get_device(model.device).is_cuda else "scatter"
        if layout not in ("gather", "scatter"):
            raise ParameterError(f"layout = {layout!r} is not allowed: expected 'gather' or 'scatter'")
        self.layout = layout
        if layout == "gather":
            self.incidence = model.gel.angle_incidence()
            if self.exclusion is None:  # the kernel's unused excluded-volume arguments
                ex = gel_exclusion_kernels(model.real)
                self._p, self._pl = ex.GelExclusionParams(), ex.GelPairList()
            else:
                self._p, self._pl = self.exclusion.p, self.exclusion.pl

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        """The step's operations: the active region's counts first (``Gel.active_ops``; none
        when ``gel.active_region`` is off), then the springs and the excluded volume."""
        gl = model.gel
        active = gl.active_ops(model, state, None if self.exclusion is None else self.exclusion.pl.rebuild)
        return active + self._force_ops(model, state, acc, dt)

    def sweep_ops(self, model, state, acc, dt: float = 0.0):
        """An extra relaxation sweep's operations (``gel.sweeps`` > 1): the springs and the
        excluded volume again, the active region's counts as the step set them."""
        return self._force_ops(model, state, acc, dt)

    def _force_ops(self, model, state, acc, dt: float = 0.0):
        gl = model.gel
        if self.layout == "gather":
            ops = self.exclusion.list_ops(model, state) if self.exclusion is not None else []
            kern = self.k.network_forces_excl if self.exclusion is not None else self.k.network_forces
            return ops + [launch(model, kern, gl.count,
                                 [gl.net, self.incidence, self._p, self._pl, model.stiff_factor * dt, state.live,
                                  state.gel_x],
                                 [acc.gel_f, acc.gel_jac, acc.gel_energy])]
        ops = [launch(model, self.k.bond_forces, gl.count, [gl.net, model.stiff_factor * dt, state.live, state.gel_x],
                      [acc.gel_f, acc.gel_jac, acc.gel_energy])]
        if gl.k_angle > 0:
            ops.append(launch(model, self.k.angle_forces, gl.count, [gl.net, state.live, state.gel_x],
                              [acc.gel_f, acc.gel_energy]))
        if self.exclusion is not None:
            ops += self.exclusion.ops(model, state, acc, dt)
        return ops

    def gel_virial(self, model, state, w_gel):
        """The network's virial per gel particle [pN·µm] added into ``w_gel`` (m,) mat33
        (``kernels.gel_forces.gel_virial``, and the excluded volume's)."""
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
        """``kernels.gel_motion.GelSubstrateParams`` of ``p``."""
        gp = p.gel
        b = gel_motion_kernels(real).GelSubstrateParams()
        b.particle_radius = gp.particle_radius
        b.substrate_modulus = gp.substrate_modulus
        b.substrate_adhesion = gp.substrate_adhesion
        return b

    def __init__(self, model, capacity: int):
        self.k = gel_motion_kernels(model.real)
        self.p = self.bind(model.params, model.real)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        return [launch(model, self.k.gel_substrate, model.gel.count,
                       [self.p, model.stiff_factor * dt, model.gel.hscale, model.gel.active, state.live, state.gel_x],
                       [acc.gel_f, acc.gel_jac, acc.gel_energy])]

    #: an extra relaxation sweep (``gel.sweeps`` > 1) is the same gel-only launch
    sweep_ops = ops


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
        """``kernels.cell_gel.CellGelParams`` of ``p``; the adhesion only with ``cell_gel_adhesion``."""
        c, gp = p.cell, p.gel
        b = cell_gel_kernels(real).CellGelParams()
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
        self.k = cell_gel_kernels(model.real)
        #: one ``CellGelParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real, effects=model.effects)
        # queries visit ≤ 3 cells per axis: radius ≤ width
        self.cells = gel_cell_list(model, self.search_radius(model.params))
        self.resize(model, capacity)

    def resize(self, model, capacity: int):
        """The per-(cell, covering gel cell) partial sums (``kernels.cell_gel.CellGelPartials``) and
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
        cell) pairs (``kernels.cell_gel.cell_gel``) and their per-cell sum in a fixed order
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
            self._particles_side(model, state, acc, sdt),
        ]

    def sweep_ops(self, model, state, acc, dt: float = 0.0):
        """An extra relaxation sweep of the gel (``gel.sweeps`` > 1): the particles' side only,
        against the cells of ``state`` with the cells' cell list and flags of the step's
        ``ops`` (the cells do not move between sweeps)."""
        return [self._particles_side(model, state, acc, model.stiff_factor * dt)]

    def _particles_side(self, model, state, acc, stiff_dt):
        """Each gel particle near a flagged cell gathering its cell–gel pairs (``cell_gel_particles``)."""
        return launch(model, self.k.cell_gel_particles, model.gel.count,
                      [self.p, self.cell_cells.grid, self.flag, stiff_dt, state.count, state.x, state.n, state.length,
                       state.gel_x, model.gel.active],
                      [acc.gel_f, acc.gel_jac])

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
        wp.launch(cell_gel_kernels(real).cell_gel_batch, dim=x.shape, inputs=[cls.bind(p, real, effects=effects), x,
                                                                              n, length, xg],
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
        """``kernels.gel_motion.CompressionParams`` of ``p``."""
        cp = p.compression
        b = gel_motion_kernels(real).CompressionParams()
        b.start = cp.start
        b.ramp = cp.ramp
        b.strain = cp.strain
        b.interior = 1 if cp.interior == "affine" else 0
        return b

    #: fewest steps a carried ramp may take when cells touch the gel (``cell_gel``)
    MIN_RAMP_STEPS = 10

    def __init__(self, model, capacity: int):
        cp = model.params.compression
        if (cp.interior == "affine" and cp.strain > 0 and model.has("cell_gel")
                and cp.ramp < self.MIN_RAMP_STEPS * model.dt):
            raise ParameterError(
                f"compression.ramp = {cp.ramp:g} s is not allowed with compression.interior = 'affine' and cells in "
                f"the gel: expected >= {self.MIN_RAMP_STEPS} time steps ({self.MIN_RAMP_STEPS * model.dt:g} s at "
                f"dt = {model.dt:g} s) — the carried gel would move into the cells by strain x distance in too few "
                f"steps; or set compression.interior = 'anchors'")
        if model.params.gel.active_region == "on":
            raise ParameterError("gel.active_region = 'on' is not allowed with lateral_compression: expected 'off' "
                                 "(the held particles would stay where the anchors' strain should carry them)")
        if model.params.gel.step_every > 1:
            raise ParameterError(f"gel.step_every = {model.params.gel.step_every} is not allowed with "
                                 f"lateral_compression: expected 1 (the carried strain moves the gel every step)")
        self.k = gel_motion_kernels(model.real)
        self.p = self.bind(model.params, model.real)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, control, dt: float = 0.0):
        return [launch(model, self.k.compression_ramp, 1, [self.p, dt, state.clock],
                       [control.anchor_strain, control.strain_step])]
