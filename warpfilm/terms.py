"""Force terms and updaters: each declared effect is one small object with a launcher.

A term's ``ops(model, state, acc, dt)`` returns the operations (argument-free callables: recorded
Warp launches, grid builds) that add its forces [pN] and moments [pN·µm] on the cells of
``state`` into the accumulators ``acc`` (and its implicit blocks: friction drag, Δt × own stiffness). An updater's
``ops(model, state, acc, dt)`` changes the state after integration (growth, division).
The solver records these once per buffer parity and replays them every step, so an ordinary
step does no argument packing and no host synchronisation. Terms that are not declared are
never built: nothing is allocated, compiled or launched.
"""
from __future__ import annotations

import numpy as np
import warp as wp


def launch(model, kernel, dim, inputs, outputs=()):
    """A recorded launch: returns the argument-free callable that replays it."""
    cmd = wp.launch(kernel, dim=dim, inputs=list(inputs), outputs=list(outputs), device=model.device, record_cmd=True)
    return cmd.launch


def named(name: str, fn):
    """An argument-free operation that is not a kernel launch (grid build, scan), with a name."""
    fn.op_name = name
    return fn

from .kernels.contact import contact_kernels
from .kernels.substrate import substrate_kernels


class Accumulators:
    """Per-step scratch sized by capacity: ``f`` (capacity,) vec3 [pN], ``m`` (capacity,)
    vec3 [pN·µm], the implicit blocks ``jac_uu``/``jac_uw``/``jac_ww`` (capacity,) mat33
    (friction drag plus Δt × own contact stiffness, the 6×6 matrix of each cell),
    ``energy`` (capacity,) [pN·µm] or shape (0,) when energies are not requested,
    ``max_overlap`` (1,) [µm]; ``div_flag``/``div_offset`` for division."""

    def __init__(self, model, capacity: int, energy: bool = False):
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

    def clear(self):
        for a in (self.f, self.m, self.jac_uu, self.jac_uw, self.jac_ww):
            a.zero_()
        if self.energy.shape[0]:
            self.energy.zero_()


class CellContact:
    """Cell–cell Hertz contact, MODEL.md eqs. (1)–(2), over a cell list of the centres.

    The list is rebuilt from the current centres at every evaluation (a key per slot, a radix
    sort over the key bits, per-cell ranges: ``CellList``), with cell width and query radius
    L_max + 2R, the largest centre distance of any touching pair, so no contact can be missed.
    """

    name = "cell_contact"

    def __init__(self, model, capacity: int, gel=None):
        self.k = contact_kernels(model.real)
        self.cells = CellList(model, capacity, model.search_radius, model.grid_dims)

    def resize(self, model, capacity: int):
        self.cells = CellList(model, capacity, model.search_radius, model.grid_dims)

    def ops(self, model, state, acc, dt: float = 0.0):
        c, n = model.params.cell, model.params.numerics
        return self.cells.ops(model, state.x, "cells") + [
            launch(model, self.k.cell_contact, state.capacity,
                   self.cells.args() + [model.search_radius, c.radius, c.shell_modulus, c.core_modulus,
                                        c.radius - c.core_radius, n.parallel_tolerance, model.line_contact,
                                        model.stiff_factor * dt, model.k_floor_cell,
                                        state.count, state.x, state.n, state.length, state.cell_id],
                   [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.energy, acc.max_overlap]),
        ]


def gauss_legendre_unit(npts: int):
    """Gauss–Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(npts)
    return 0.5 * (x + 1.0), 0.5 * w


class Substrate:
    """Rigid plane z = 0: elastic (7–9), adhesion (10–12), friction (15–16) by quadrature."""

    name = "substrate"

    def __init__(self, model, capacity: int, gel=None):
        s = model.params.substrate
        self.k = substrate_kernels(model.real)
        u, w = gauss_legendre_unit(s.quadrature_points)
        self.nodes = wp.array(u.astype(model.np_real), dtype=model.real, device=model.device)
        self.weights = wp.array(w.astype(model.np_real), dtype=model.real, device=model.device)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        c, s = model.params.cell, model.params.substrate
        return [launch(model, self.k.substrate_forces, state.capacity,
                       [c.radius, c.shell_modulus, c.core_modulus, c.radius - c.core_radius, s.adhesion,
                        s.friction, s.adhesion_regularization, model.stiff_factor * dt,
                        self.nodes, self.weights, state.count, state.x, state.n, state.length],
                       [acc.f, acc.m, acc.energy, acc.jac_uu, acc.jac_uw, acc.jac_ww])]


class Noise:
    """Symmetry-breaking random force 10⁻⁷E₀R² and moment 10⁻⁷E₀R³ per step (MODEL.md §8)."""

    name = "noise"

    def __init__(self, model, capacity: int, gel=None):
        pass

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        c, d = model.params.cell, model.params.dynamics
        amp_f = d.noise * c.shell_modulus * c.radius**2
        amp_m = d.noise * c.shell_modulus * c.radius**3
        if amp_f == 0.0:
            return []
        return [launch(model, model.kernels.noise_forces, state.capacity,
                       [d.seed, amp_f, amp_m, state.count, state.step, state.n, state.cell_id], [acc.f, acc.m])]


class Growth:
    """Growth ΔL = γ(4/3 R + L)Δt and division by prefix-scan compaction (MODEL.md §2)."""

    name = "growth"

    def __init__(self, model, capacity: int, gel=None):
        pass

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt):
        c, d = model.params.cell, model.params.dynamics
        k = model.kernels
        flag, offset = acc.div_flag, acc.div_offset
        return [
            launch(model, k.grow, state.capacity,
                   [c.radius, c.division_length, dt, state.count, state.gamma, state.error], [state.length, flag]),
            named("array_scan(division)", lambda: wp.utils.array_scan(flag, offset, inclusive=False)),
            launch(model, k.divide, state.capacity,
                   [c.radius, c.division_length, d.seed, c.growth_rate, c.growth_rate_cv,
                    state.count, state.next_id, flag, offset],
                   [state.x, state.n, state.length, state.u, state.omega, state.gamma, state.cell_id, state.parent_id]),
            launch(model, k.finish_division, 1,
                   [state.capacity, flag, offset, state.count, state.next_id, state.overflow]),
        ]


class GelNetwork:
    """Gel pair springs and angle springs (MODEL.md §5) on the gel's own accumulators."""

    name = "gel"

    def __init__(self, model, capacity: int, gel=None):
        self.gel = gel

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        gl = self.gel
        sdt = model.stiff_factor * dt
        ops = [launch(model, gl.k.bond_forces, gl.count,
                      [gl.k_unit, sdt, gl.bond_j, gl.bond_l0, gl.bond_n, gl.ymod, gl.x], [gl.f, gl.jac, gl.energy])]
        if gl.k_angle > 0:
            ops.append(launch(model, gl.k.angle_forces, gl.count,
                              [gl.k_angle, gl.bond_j, gl.ang_ab, gl.ang_c0, gl.ang_n, gl.ymod, gl.x],
                              [gl.f, gl.energy]))
        return ops


class GelSubstrate:
    """Gel particles on the glass: Hertz E₁ and adhesion Σ₁ (MODEL.md §6, last paragraph)."""

    name = "gel_substrate"

    def __init__(self, model, capacity: int, gel=None):
        self.gel = gel

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        gl, gp = self.gel, model.params.gel
        return [launch(model, gl.k.gel_substrate, gl.count,
                       [gp.particle_radius, gp.substrate_modulus, gp.substrate_adhesion,
                        model.stiff_factor * dt, gl.x], [gl.f, gl.jac, gl.energy])]


class CellList:
    """warpfilm's spatial hash over ``npoints`` points: cells of width ``width`` [µm],
    coordinates floor(p/w) wrapped into ``dims`` (as ``wp.HashGrid`` does). Rebuilt by three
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
        self.ncell = int(self.dims[0] * self.dims[1] * self.dims[2])
        self.bits = max(1, int(self.ncell - 1).bit_length())
        self.npoints = int(npoints)
        dev = model.device
        self.keys = wp.zeros(2 * self.npoints, dtype=wp.int32, device=dev)
        self.order = wp.zeros(2 * self.npoints, dtype=wp.int32, device=dev)
        self.start = wp.zeros(self.ncell, dtype=wp.int32, device=dev)
        self.end = wp.zeros(self.ncell, dtype=wp.int32, device=dev)

    def args(self) -> list:
        """The kernel arguments of a query: inv_width, dims, start, end, order."""
        return [self.inv, self.dims, self.start, self.end, self.order]

    def ops(self, model, x, what: str) -> list:
        """Recorded operations rebuilding the list from the points ``x`` (npoints,)."""
        k, keys, order, m, bits = model.kernels, self.keys, self.order, self.npoints, self.bits
        return [
            launch(model, k.cell_list_keys, m, [self.inv, self.dims, x], [keys, order]),
            named(f"radix_sort({what})", lambda: wp.utils.radix_sort_pairs(keys, order, m, 0, bits)),
            launch(model, k.cell_list_ranges, self.ncell, [m, keys], [self.start, self.end]),
        ]

    def build(self, model, x, what: str = "points"):
        """Eager rebuild (outside the step program: virials at frames)."""
        for op in self.ops(model, x, what):
            op()


def gel_cell_list(model, gel, width: float) -> CellList:
    """A cell list over the gel particles covering the box (+2 cells per axis, ≤ 256)."""
    box = model.box
    dims = [max(1, min(256, int(np.ceil((box.hi[a] - box.lo[a]) / width)) + 2)) for a in range(3)]
    return CellList(model, gel.count, width, dims)


class CellGel:
    """Cell–gel Hertz repulsion with R_eq and the hard core (3, 5) plus, when the scene
    declares ``cell_gel_adhesion``, the JKR-type adhesion π a² γ_cg (4, 6). Each cell queries
    a cell list over the gel particles (``CellList``, rebuilt every step) within
    L_div/2 + R + R_gel of its centre."""

    name = "cell_gel"

    def __init__(self, model, capacity: int, gel=None):
        self.gel = gel
        w = model.params.cell.division_length / 2 + model.params.cell.radius + model.params.gel.particle_radius
        self.search = w
        self.cells = gel_cell_list(model, gel, w)  # queries visit ≤ 3 cells per axis: radius ≤ width

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        gl, c, gp = self.gel, model.params.cell, model.params.gel
        gamma = gp.cell_adhesion if model.has("cell_gel_adhesion") else 0.0
        return self.cells.ops(model, gl.x, "gel") + [
            launch(model, gl.k.cell_gel, state.capacity,
                   self.cells.args() + [self.search, c.radius, gp.particle_radius, c.shell_modulus, c.core_modulus,
                                        c.radius - c.core_radius, gamma, model.stiff_factor * dt, model.k_floor_gel,
                                        state.count, state.x, state.n, state.length, gl.x],
                   [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, gl.f, gl.jac, acc.energy]),
        ]


class LateralCompression:
    """Moves the lateral anchors by the biaxial strain ramp of MODEL.md §12 (one launch of
    one thread per step, reading the device clock: no host work, graph-capturable). It runs
    with the force terms, before integration, and sets the anchors' target for the end of the step."""

    name = "lateral_compression"

    def __init__(self, model, capacity: int, gel=None):
        self.gel = gel

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        cp, gl = model.params.compression, self.gel
        return [launch(model, gl.k.compression_ramp, 1, [cp.start, cp.ramp, cp.strain, dt, state.clock],
                       [gl.anchor_strain])]


#: effect name → class; order is the order of evaluation
FORCE_TERMS = {"cell_contact": CellContact, "substrate": Substrate, "noise": Noise,
               "gel": GelNetwork, "gel_substrate": GelSubstrate, "cell_gel": CellGel,
               "lateral_compression": LateralCompression}
UPDATERS = {"growth": Growth}
