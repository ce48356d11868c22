"""The hydrogel's part of the model: the network, built on the device.

``Gel.build(model, void_centres)`` (the builder) fills the box with an amorphous packing at number
density 2/a³ (a = ``gel.lattice_constant``): uniform random points relaxed by soft-sphere
sweeps (no lattice, so no lattice anisotropy), minus a void around each seed cell
(a hemisphere on glass, a sphere without). Bonds join every pair closer than
R^c_gel,2 = ``gel.bond_cutoff`` × ρ^{-1/3}; angles join pairs of bonds shorter than
R^c_gel,3 at a vertex; rest lengths and angles are the built ones, so the gel starts
stress-free (docs/model.md §5 Decision). The spring constant is set from the requested Young's
modulus Y by the affine estimate of the built network times a measured correction
(``NONAFFINE``; docs/model.md §Gel). Building fills ``model.gel``; the particles' positions
and velocities are the state's (``State.gel_x``, ``State.gel_v``), the anchors' prescribed
motion is the control's (``Control``), the force accumulators are the solver's.

A batch of worlds (``Model(worlds=...)``): ``warpfilm.worlds.build_gels(model, void_centres)`` builds each
world's network exactly as its separate run would (its own seed, modulus and calibration) and
installs their concatenation (``Gel.concatenate``) as ``model.gel``; the worlds' own networks
stay available as ``model.gel.world_gels``.
"""
from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from .grading import FineRegion, colony_radius, seed_ball
from .kernels.gel_active import gel_active_kernels
from .kernels.gel_network import gel_network_kernels
from .params import ParameterError
from .terms.gel import gel_equilibrium_overlap, pair_slots, slot_rows

#: Y_measured / Y_affine of the default network: mean of uniaxial loading of 14³ and 18³ µm³
#: blocks along x, y and z (0.785, 0.735, 0.753, 0.793, 0.770; `python benchmarks/gel_modulus.py`)
NONAFFINE = 0.767
BOND_SLOTS = 32
ANGLE_SLOTS = 24
#: the network arrays fixed at build time (stored in run files so that a resumed run uses them)
NETWORK_ARRAYS = ("bond_j", "bond_l0", "bond_n", "ang_ab", "ang_c0", "ang_n")
#: the active region's shell width (``gel.active_region``), in fine spacings: the particles are
#: ordered by shells of this width about the centre (Morton order inside each), and the active
#: region grows by whole shells
ACTIVE_SHELL = 4.0


def morton_codes(x: np.ndarray, cell: float) -> np.ndarray:
    """Z-order (Morton) codes of points in cells of size ``cell``."""
    q = np.floor((x - x.min(axis=0)) / cell).astype(np.uint64)
    code = np.zeros(x.shape[0], dtype=np.uint64)
    for bit in range(21):
        for a in range(3):
            code |= ((q[:, a] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + a)
    return code


def shell_index(x: np.ndarray, centre, width: float) -> np.ndarray:
    """The active region's shell of each point: floor(|x − centre| / width)."""
    r = np.linalg.norm(np.asarray(x, dtype=np.float64) - np.asarray(centre, dtype=np.float64), axis=1)
    return np.floor(r / width).astype(np.int64)


def shell_order(x: np.ndarray, centre, width: float, cell: float) -> np.ndarray:
    """Permutation sorting points by shell about ``centre`` (``shell_index``), each shell along
    a Morton curve of cells of size ``cell``: the active region is a prefix of the arrays, and
    memory order follows space inside a shell."""
    return np.lexsort((morton_codes(x, cell), shell_index(x, centre, width)))


def morton_order(x: np.ndarray, cell: float) -> np.ndarray:
    """Permutation sorting points along a Z-order (Morton) curve of cells of size ``cell``."""
    return np.argsort(morton_codes(x, cell), kind="stable")


def estimate_particles(model, region: FineRegion | None = None) -> float:
    """Gel particles the box will hold at number density 2/a³ (before the seed void); for a
    graded network (``region``, ``gel.grading = "on"``) at 2/a³ · s⁻³."""
    gp, b = model.params.gel, model.box
    z0 = max(b.lo[2], gp.particle_radius - gel_equilibrium_overlap(gp)) if model.has("substrate") else b.lo[2]
    if region is not None:
        lo = (b.lo[0], b.lo[1], z0)
        return gp.number_density * gp.spacing**3 * region.expected_count(lo, b.hi)
    return gp.number_density * (b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) * (b.hi[2] - z0)


def estimate_particles_within(model, region: FineRegion, radii) -> np.ndarray:
    """Gel particles of a graded box (``estimate_particles``' count) within each of ``radii`` [µm]
    of the fine region's centre: the active region's particles at those R_act."""
    gp, b = model.params.gel, model.box
    z0 = max(b.lo[2], gp.particle_radius - gel_equilibrium_overlap(gp)) if model.has("substrate") else b.lo[2]
    return gp.number_density * gp.spacing**3 * region.expected_count_within((b.lo[0], b.lo[1], z0), b.hi, radii)


def active_particles_along(model, region: FineRegion, seed_radius: float, n, m: float) -> np.ndarray:
    """The gel particles a step works on with the active region (docs/model.md §5) while the colony
    has ``n`` cells (an array along the run): R_act = factor × max(void, the colony's radius
    (``grading.colony_radius``) + ``seed_radius`` (the seeds' ball) + the cell–gel reach and two
    spacings), rounded out to a whole shell and never shrinking; the particles within it
    (``estimate_particles_within``, at most ``m``), over ``gel.step_every`` (one sweep every n-th step);
    with a near zone (``gel.near_factor``) its particles every step and the rest over n."""
    p, gp = model.params, model.params.gel
    effects = [e for e in ("substrate",) if model.has(e)]
    reach = p.cell.radius + gp.particle_radius + 2.0 * gp.spacing
    ext = np.array([max(gp.void_radius, colony_radius(p, effects, v) + seed_radius + reach) for v in n])
    width = ACTIVE_SHELL * gp.spacing
    r_act = (np.floor(np.maximum.accumulate(gp.active_factor * ext) / width) + 1.0) * width
    region_n = np.minimum(estimate_particles_within(model, region, r_act), m)
    every = max(1, int(gp.step_every))
    if gp.near_factor <= 0:
        return region_n / every
    # a near zone steps every step, the rest of the region every n-th
    r_near = (np.floor(np.maximum.accumulate(gp.near_factor * ext) / width) + 1.0) * width
    near = np.minimum(estimate_particles_within(model, region, r_near), region_n)
    return near + (region_n - near) / every


class Gel:
    """The gel network of a model (constant during a run) and its derived constants.

    Arrays (m = ``count`` particles): ``x_ref`` reference (built, stress-free) positions [µm]
    (m,) vec3, ``anchor`` (m,) int32 bit mask of anchored components, ``ymod`` (m,) local
    modulus / Y, ``bond_j`` (m, 32) int32 and ``bond_l0`` (m, 32) rest lengths [µm],
    ``bond_n`` (m,), ``ang_ab`` (m, 24) packed bond-slot pairs, ``ang_c0`` rest cosines,
    ``ang_n`` (m,); ``net`` the same arrays with ``k_unit`` and ``k_angle`` as the kernels read
    them (``kernels.gel_network.GelNetwork``). Constants: ``k_unit`` [pN/µm], ``k_angle``
    [pN·µm/rad²], numerical ``mass`` [pN·s²/µm] and ``drag`` [pN·s/µm] per particle,
    ``centre`` the box centre (vec3) about which the anchors are strained.

    Worlds: ``nworlds`` B networks one after the other, ``world_size`` slots each (the largest
    world's particle count; a smaller world's network is padded by parked particles: anchored,
    unbonded, above the box on its centre axis, ``PARK_GAP`` apart, so they meet nothing and
    never move); world w's particles are ``world_slice(w)`` of every per-particle array, its own
    network ``world_gels[w]`` (for one world: ``(self,)``; in a batch a record for reading
    whose arrays are views of the batch's and whose bond rows are a host copy). The kernels read the per-world
    constants from (B,) device arrays: ``net.k_unit``, ``net.k_angle``, ``world_mass``,
    ``world_drag``; the host scalars ``k_unit``, ``k_angle``, ``mass``, ``drag`` are world 0's
    (``k_angle`` the largest: it decides whether the angle kernel runs).
    """

    def __init__(self, model, x: np.ndarray, anchor: np.ndarray, ymod: np.ndarray, network: dict | None = None,
                 region: FineRegion | None = None):
        """``x`` the built (reference, stress-free) positions; ``network`` the stored bond and
        angle arrays of a previous build (a resumed run) instead of building them from ``x``;
        ``region``: the spacing field of a graded network (``warpfilm.grading``; None: uniform).
        Fills ``model.gel``."""
        gp = model.params.gel
        dev, vec, real = model.device, model.vec, model.real
        self.model = model
        self.k = gel_network_kernels(real)
        self.count = int(x.shape[0])
        m = self.count
        npr = model.np_real
        self.x_ref = wp.array(x.astype(npr), dtype=vec, device=dev)
        self.anchor = wp.array(anchor.astype(np.int32), dtype=wp.int32, device=dev)
        b = model.box
        self.centre = vec(*[npr(0.5 * (b.lo[a] + b.hi[a])) for a in range(3)])
        self.ymod = wp.array(ymod.astype(npr), dtype=real, device=dev)
        self.spacing = gp.spacing
        self.cutoff = gp.bond_cutoff * self.spacing
        self.cutoff3 = gp.angle_cutoff * self.spacing
        self.bond_j = slot_rows(m, BOND_SLOTS, wp.int32, dev)
        self.bond_l0 = slot_rows(m, BOND_SLOTS, real, dev)
        self.bond_n = wp.zeros(m, dtype=wp.int32, device=dev)
        self.ang_ab = slot_rows(m, ANGLE_SLOTS, wp.int32, dev)
        self.ang_c0 = slot_rows(m, ANGLE_SLOTS, real, dev)
        self.ang_n = wp.zeros(m, dtype=wp.int32, device=dev)
        #: the graded network's spacing field and per-particle scale s = h/a₀ (empty when uniform)
        self.region = region
        self.graded = region is not None
        hs = region.scale(x) if region is not None else np.zeros(0)
        self.hscale = wp.array(hs.astype(npr), dtype=real, device=dev)
        if network is None:
            self._build_network(x)
        else:
            for name in NETWORK_ARRAYS:
                getattr(self, name).assign(np.asarray(network[name]))
        self._calibrate()
        self.nworlds, self.world_size, self.world_counts, self.world_gels = 1, m, (m,), (self,)
        self._setup_active(model)
        self._install([self])
        model.gel = self
        model.world_gels = self.world_gels

    def _install(self, gels):
        """The kernels' view (``net``, ``world_mass``, ``world_drag``): the per-world constants of
        ``gels`` as (B,) device arrays, the network arrays this object's."""
        dev, real = self.model.device, self.model.real
        net = self.k.GelNetwork()
        net.k_unit = wp.array([g.k_unit for g in gels], dtype=real, device=dev)
        net.k_angle = wp.array([g.k_angle for g in gels], dtype=real, device=dev)
        for name in NETWORK_ARRAYS + ("ymod", "hscale", "active"):
            setattr(net, name, getattr(self, name))
        self.net = net
        self.world_mass = wp.array([g.mass for g in gels], dtype=real, device=dev)
        self.world_drag = wp.array([g.drag for g in gels], dtype=real, device=dev)

    def world_slice(self, world: int = 0) -> slice:
        """World ``world``'s particles in the per-particle arrays (``State.gel_x``, ``gel_v``, the
        accumulators, ``stress.gel_virials``): its ``world_counts[world]`` particles from
        ``world·world_size``, in the order of its own network (``world_gels[world]``)."""
        if not 0 <= world < self.nworlds:
            raise IndexError(f"world {world} is not in 0..{self.nworlds - 1}")
        b = world * self.world_size
        return slice(b, b + self.world_counts[world])

    #: vertical distance between parked (padding) particles, in units of the widest interaction
    #: range (bond cut-off, excluded volume + skin, cell–gel search radius): far beyond all
    PARK_GAP = 4.0

    @classmethod
    def concatenate(cls, gels, model) -> "Gel":
        """The gel of a batch ``model`` (``model.nworlds`` worlds): the worlds' networks
        ``gels`` (one ``Gel`` each, built for that world's parameters) one after the other, each
        padded to the largest one's count by parked particles (anchored in x, y, z; no bonds, no
        angles; on the box's vertical centre axis, where the anchors' strain moves nothing,
        above the box and ``PARK_GAP`` × the widest cut-off apart), bond indices offset by the
        world's first slot. Fills ``model.gel``; the worlds' own networks are kept as
        ``world_gels``."""
        gels = list(gels)
        if len(gels) != model.nworlds:
            raise ValueError(f"Gel.concatenate: {len(gels)} networks for a model of {model.nworlds} worlds")
        if any(g.active_region is not None for g in gels):
            raise ParameterError("gel.active_region = 'on' is not allowed in a batch of worlds: expected 'off' "
                                 "(run the scene alone)")
        self = cls.__new__(cls)
        g0 = gels[0]
        gp = model.params.gel
        dev, vec, real, npr = model.device, model.vec, model.real, model.np_real
        self.model = model
        self.k = gel_network_kernels(real)
        self.nworlds = len(gels)
        self.world_gels = tuple(gels)
        self.world_counts = tuple(g.count for g in gels)
        ng = self.world_size = max(self.world_counts)
        self.count = m = ng * self.nworlds
        b = model.box
        self.centre = vec(*[npr(0.5 * (b.lo[a] + b.hi[a])) for a in range(3)])
        for name in ("spacing", "cutoff", "cutoff3", "k_unit", "mass", "drag", "mean_bonds", "mean_angles",
                     "mean_length", "region", "graded"):
            setattr(self, name, getattr(g0, name))
        self.k_angle = max(g.k_angle for g in gels)
        reach = max(self.cutoff, (gp.exclusion_range + gp.exclusion_skin) * gp.spacing,
                    model.params.cell.division_length / 2 + model.params.cell.radius + gp.particle_radius)
        gap = cls.PARK_GAP * reach
        park = np.zeros((ng, 3))
        park[:, 0] = 0.5 * (b.lo[0] + b.hi[0])
        park[:, 1] = 0.5 * (b.lo[1] + b.hi[1])
        park[:, 2] = b.hi[2] + gap * (2 + np.arange(ng))
        x = np.zeros((m, 3))
        anchor = np.full(m, 7, dtype=np.int32)
        ymod = np.ones(m)
        hs = np.ones(m) if g0.graded else np.zeros(0)
        rows = {name: np.zeros((m,) + tuple(getattr(g0, name).shape[1:]), dtype=getattr(g0, name).numpy().dtype)
                for name in NETWORK_ARRAYS}
        for w, g in enumerate(gels):
            s0, n = w * ng, g.count
            x[s0:s0 + ng] = park
            x[s0:s0 + n] = g.x_ref.numpy()
            anchor[s0:s0 + n] = g.anchor.numpy()
            ymod[s0:s0 + n] = g.ymod.numpy()
            if g0.graded:
                hs[s0:s0 + n] = g.hscale.numpy()
            for name in NETWORK_ARRAYS:
                rows[name][s0:s0 + n] = getattr(g, name).numpy()
            bj = rows["bond_j"][s0:s0 + n]
            valid = np.arange(bj.shape[1])[None, :] < rows["bond_n"][s0:s0 + n, None]
            bj[valid] += s0
        self.x_ref = wp.array(x.astype(npr), dtype=vec, device=dev)
        self.anchor = wp.array(anchor, dtype=wp.int32, device=dev)
        self.ymod = wp.array(ymod.astype(npr), dtype=real, device=dev)
        self.hscale = wp.array(hs.astype(npr), dtype=real, device=dev)
        for name in NETWORK_ARRAYS:
            dtype = getattr(g0, name).dtype
            setattr(self, name, slot_rows(m, rows[name].shape[1], dtype, dev, rows[name]) if rows[name].ndim == 2
                    else wp.array(rows[name], dtype=dtype, device=dev))
        self._setup_active(model)
        self._install(gels)
        for w, g in enumerate(gels):  # the worlds' networks: views of the batch's arrays (stored once)
            g._as_world_view(self, slice(w * ng, w * ng + g.count))
        model.gel = self
        model.world_gels = self.world_gels
        return self

    def _as_world_view(self, batch: "Gel", sl: slice):
        """Turn this world's network into a record of it inside the batch's gel ``batch``: its
        per-particle arrays become views of the batch's (slots ``sl``), its bond rows a host
        copy (the batch's rows hold indices offset by the world's first slot), and the
        kernels' view is dropped: the device holds each network once. The record is for
        reading (run files, analysis), not for stepping."""
        bond_j = wp.array(self.bond_j.numpy(), dtype=wp.int32, device="cpu")
        for name in ("x_ref", "anchor", "ymod") + NETWORK_ARRAYS + (("hscale",) if self.graded else ()):
            if name != "bond_j":
                setattr(self, name, getattr(batch, name)[sl])
        self.active = batch.active
        self.bond_j = bond_j
        self.net = self.world_mass = self.world_drag = self._incidence = None

    # -- construction
    @classmethod
    def build(cls, model, void_centres=(), progress=None, fine_radius: float | None = None,
              fine_height: float = 0.0):
        """Amorphous packing filling the model's box, minus the seed void (on the device).
        ``progress``: a text stream for a progress line (large gels take minutes on a CPU).
        With ``gel.grading = "on"`` a graded network (docs/model.md §5 Decision): the spacing
        field of ``warpfilm.grading`` about the seeds' ball (``warpfilm.grading.seed_ball``) with
        fine region radius ``fine_radius`` [µm] (``grading.fine_radius`` of the scene; required
        then) and, for a lens-shaped region, its height ``fine_height`` [µm] (``grading.fine_height``;
        0: the ball). With ``gel.active_region = "on"`` the particles are ordered by shells about that
        centre (``shell_order``), else along a Morton curve."""
        gp = model.params.gel
        box = model.box
        dev, vec, real = model.device, model.vec, model.real
        k = gel_network_kernels(real)
        spacing = gp.spacing
        substrate = model.has("substrate")
        z_eq = gp.particle_radius - gel_equilibrium_overlap(gp) if substrate else box.lo[2]
        lo = np.array(box.lo, dtype=np.float64)
        hi = np.array(box.hi, dtype=np.float64)
        if substrate:
            lo[2] = max(lo[2], z_eq)
        vol = float(np.prod(hi - lo))
        m = int(round(gp.number_density * vol))
        if m < 8:
            raise ParameterError(f"box: holds only {m} gel particles at gel.lattice_constant = {gp.lattice_constant} um")
        rng = np.random.default_rng(model.params.dynamics.seed + 7919)
        region = None
        if gp.grading == "on":
            if fine_radius is None:
                raise ParameterError("gel.grading = 'on': the builder needs the fine region's radius "
                                     "(warpfilm.grading.fine_radius of the scene)")
            c = np.atleast_2d(np.asarray(void_centres, dtype=np.float64)).reshape(-1, 3)
            region = FineRegion.of(model.params, seed_ball(c)[0] if c.shape[0] else 0.5 * (lo + hi), fine_radius,
                                   fine_height)
            # the number density ρ₀ = 2/a³ is that of spacing ρ₀^(-1/3) = gp.spacing: sample at it
            pts = region.sample(lo, hi, rng)
            m = pts.shape[0]
        else:
            pts = lo + (hi - lo) * rng.random((m, 3))
        npr = model.np_real
        xa = wp.array(pts.astype(npr), dtype=vec, device=dev)
        xb = wp.empty_like(xa)
        d0 = 0.95 * spacing

        def grid_of(cell):
            return wp.HashGrid(*[max(1, min(512, int(math.ceil((h - l) / cell)) + 1)) for l, h in zip(lo, hi)],
                               device=dev, dtype=real)

        grid = grid_of(d0)
        if region is not None:  # one grid per scale level: cells of d0·2^l (kernels pack_relax_graded)
            sizes = [d0 * 2.0 ** lv for lv in range(int(math.floor(math.log2(region.max_factor) + 1e-9)) + 1)]
            grids = [grid] + [grid_of(c) for c in sizes[1:]]
            grid_ids = wp.array([g.id for g in grids], dtype=wp.uint64, device=dev)
        lo_v, hi_v = vec(*lo.astype(npr)), vec(*hi.astype(npr))
        t0 = time.perf_counter()
        for it in range(gp.packing_iterations):
            if progress is not None and (it % 5 == 0 or it == gp.packing_iterations - 1):
                progress.write(f"\r  building gel: {m} particles, packing sweep {it + 1}/{gp.packing_iterations} "
                               f"({time.perf_counter() - t0:.0f} s)")
                progress.flush()
            if region is None:
                grid.build(xa, d0)
                wp.launch(k.pack_relax, dim=m, inputs=[grid.id, d0, lo_v, hi_v, xa], outputs=[xb], device=dev)
            else:
                for g, c in zip(grids, sizes):
                    g.build(xa, c)
                wp.launch(k.pack_relax_graded, dim=m,
                          inputs=[grid_ids, d0, vec(*np.asarray(region.centre, dtype=npr)), region.radius, region.height,
                                  (region.ratio - 1.0) / region.a0, region.max_factor, lo_v, hi_v, xa],
                          outputs=[xb], device=dev)
            xa, xb = xb, xa
        x = xa.numpy().astype(np.float64)
        if substrate:
            # particles touching the glass rest exactly at their equilibrium overlap: stress-free
            touching = x[:, 2] < gp.particle_radius
            x[touching, 2] = z_eq
        keep = np.ones(m, dtype=bool)
        for c in np.atleast_2d(np.asarray(void_centres, dtype=np.float64)).reshape(-1, 3):
            keep &= np.linalg.norm(x - c, axis=1) >= gp.void_radius
        x = x[keep]
        if gp.active_region == "on":  # by shells about the centre: the active region is a prefix
            x = x[shell_order(x, region.centre, ACTIVE_SHELL * spacing, spacing)]
        else:
            x = x[morton_order(x, spacing)]  # memory order follows space: coalesced gathers
        anchor = np.zeros(x.shape[0], dtype=np.int32)
        w = gp.anchor_width if region is None else gp.anchor_width * region.scale(x)  # ∝ the local spacing
        near = ((x[:, 0] < box.lo[0] + w) | (x[:, 0] > box.hi[0] - w) | (x[:, 1] < box.lo[1] + w)
                | (x[:, 1] > box.hi[1] - w))
        anchor[near] = 7
        ymod = np.ones(x.shape[0])
        if model.has("patterned_stiffness"):
            c = np.atleast_2d(np.asarray(void_centres, dtype=np.float64)).reshape(-1, 3)
            axis = c[0] if c.shape[0] else np.zeros(3)
            r = np.hypot(x[:, 0] - axis[0], x[:, 1] - axis[1])
            ymod[r < gp.soft_cylinder_radius] = gp.soft_factor
        if progress is not None:
            progress.write(f"\r  building gel: packed in {time.perf_counter() - t0:.0f} s; bonds and angles ...\n")
            progress.flush()
        return cls(model, x, anchor, ymod, region=region)

    def _build_network(self, x: np.ndarray):
        m, dev, k = self.count, self.model.device, self.k
        gp = self.model.params.gel
        lo = np.min(x, axis=0) - self.cutoff
        ext = np.max(x, axis=0) - lo + 2 * self.cutoff
        dims = [max(1, min(512, int(math.ceil(e / self.cutoff)))) for e in ext]
        grid = wp.HashGrid(*dims, device=dev, dtype=self.model.real)
        grid.reserve(m)
        grid.build(self.x_ref, self.cutoff)
        overflow = wp.zeros(1, dtype=wp.int32, device=dev)
        wp.launch(k.build_bonds, dim=m, inputs=[grid.id, self.cutoff, self.hscale, self.x_ref],
                  outputs=[self.bond_j, self.bond_l0, self.bond_n, overflow], device=dev)
        if int(overflow.numpy()[0]):
            raise ParameterError(f"gel.bond_cutoff = {gp.bond_cutoff}: a particle has {int(overflow.numpy()[0])} "
                                 f"neighbours, more than the {BOND_SLOTS} bond slots; lower gel.bond_cutoff")
        if self.cutoff3 > 0 and gp.angle_stiffness > 0:
            wp.launch(k.build_angles, dim=m, inputs=[self.cutoff3, math.radians(gp.max_rest_angle), self.hscale, self.x_ref,
                                                    self.bond_j, self.bond_l0, self.bond_n],
                      outputs=[self.ang_ab, self.ang_c0, self.ang_n], device=dev)

    def _calibrate(self):
        """k_unit from the affine modulus of the built network: Y_aff = (1/6V) Σ_bonds k ℓ²."""
        gp = self.model.params.gel
        n = self.bond_n.numpy()
        l0 = self.bond_l0.numpy().astype(np.float64)
        mask = np.arange(BOND_SLOTS)[None, :] < n[:, None]
        if self.graded:  # calibrated on the fine region alone, as a uniform network of its spacing
            fine = self.hscale.numpy() == 1.0
            if not fine.any():
                raise ParameterError(f"gel.fine_radius: the fine region holds only {int(fine.sum())} particles; "
                                     "widen it (or set gel.grading = 'off')")
            # its deep interior: whole neighbourhoods of fine particles, clear of the box's faces
            x = self.x_ref.numpy().astype(np.float64)
            b = self.model.box
            clear = np.all((x > np.asarray(b.lo) + 2 * self.cutoff) & (x < np.asarray(b.hi) - 2 * self.cutoff), axis=1)
            if self.region.height > 0:
                inner = self.region.excess(x) < -2 * self.cutoff
            else:  # the ball's test as it always was
                inner = np.linalg.norm(x - np.asarray(self.region.centre), axis=1) < self.region.radius - 2 * self.cutoff
            deep = fine & clear & inner
            if deep.sum() >= 50:
                fine = deep
            n, l0, mask = n[fine], l0[fine], mask[fine]
        # interior: full neighbourhoods (no box face, void or cut within a cut-off)
        typical = np.median(n)
        interior = n >= typical
        per_particle = 0.5 * np.sum(np.where(mask, l0 * l0, 0.0), axis=1)  # Σ over its bonds of ℓ²/2
        rho = gp.number_density
        if interior.sum() >= 50 and n.max() > 0:
            s_unit = rho * float(np.mean(per_particle[interior]))  # Σ kℓ²/V for k = 1
        else:  # a handful of particles (tests): a uniform ball of neighbours within the cut-off
            z_nom = 4.0 / 3.0 * math.pi * self.cutoff**3 * rho
            s_unit = rho * 0.5 * z_nom * 0.6 * self.cutoff**2
        self.k_unit = 6.0 * gp.modulus / s_unit / NONAFFINE
        lbar2 = float(np.mean(l0[mask] ** 2)) if mask.any() else self.spacing**2
        self.k_angle = gp.angle_stiffness * self.k_unit * lbar2
        self.mean_bonds = float(np.mean(n[interior])) if n.max() > 0 else 0.0
        ang_n = self.ang_n.numpy()
        self.mean_angles = float(np.mean(ang_n[fine] if self.graded else ang_n))
        self.mean_length = float(np.sqrt(lbar2))
        # numerical mass and drag (docs/numerics.md §Gel): heavy-ball relaxation
        dt = self.model.dt
        d_ref = self.k_unit * max(self.mean_bonds, 1.0) / 3.0  # per-axis own stiffness of a particle
        self.mass = gp.mass_factor * dt * dt * d_ref
        box = self.model.box
        n_box = max(box.hi[a] - box.lo[a] for a in range(3)) / self.spacing
        crit = 2.0 * math.pi * (1.0 + gp.mass_factor) * dt * d_ref / max(n_box, 1.0)
        self.drag = max(gp.drag, gp.damping * crit)

    def _setup_active(self, model):
        """The active region (``gel.active_region``, docs/model.md §5 Decision): its device counts
        ``active`` (8,) int32 (``GelNetwork.active``, ``kernels.gel_active``), its radius ``active_radius`` (1,) vec
        (R_act [µm] in component 0: the run's adaptive state, checkpointed) and, when on, the
        binding ``active_region`` (``kernels.gel_active.ActiveRegion``) with its shell tables
        made from the reference positions and the network (the same on a resume). Off: the
        counts are m (every particle steps) and nothing is launched."""
        dev, m = model.device, self.count
        gp = model.params.gel
        self.active_region = None
        self.active_radius = wp.zeros(1, dtype=model.vec, device=dev)
        if gp.active_region != "on" or self.nworlds > 1:
            self.active = wp.array([m, m, 0, 1, m, m, 0, 0], dtype=wp.int32, device=dev)
            return
        if not self.graded:
            raise ParameterError("gel.active_region = 'on' needs gel.grading = 'on'")
        width = ACTIVE_SHELL * gp.spacing
        x = self.x_ref.numpy().astype(np.float64)
        shell = shell_index(x, self.region.centre, width)
        if np.any(np.diff(shell) < 0):
            raise ParameterError("gel.active_region = 'on': the network's particles are not ordered by shells about "
                                 "the fine region's centre (a network built with gel.active_region = 'off')")
        nshell = int(shell.max()) + 1 if m else 1
        start = np.searchsorted(shell, np.arange(nshell + 1), side="left").astype(np.int64)
        # the halo: every particle sharing a bond (an angle's vertex and ends are bonded) or an
        # excluded-volume pair (within r_ex + skin < one shell) with the active shells 0..s
        bn, bj = self.bond_n.numpy(), self.bond_j.numpy()
        mask = np.arange(bj.shape[1])[None, :] < bn[:, None]
        partner = np.where(mask, bj, -1).max(axis=1) if m else np.zeros(0, np.int64)
        partner = np.maximum.accumulate(np.maximum(partner, np.arange(m))) if m else partner
        last = start[1:] - 1
        bond_halo = np.where(last >= 0, partner[np.maximum(last, 0)] + 1, 0)
        halo = np.maximum(bond_halo, start[np.minimum(np.arange(nshell) + 2, nshell)])
        halo = np.maximum.accumulate(np.minimum(halo, m))
        cp = model.params.cell
        k = gel_active_kernels(model.real)
        a = k.ActiveRegion()
        a.centre = model.vec(*self.region.centre)
        a.factor = gp.active_factor
        a.near_factor = gp.near_factor
        a.reach = cp.radius + gp.particle_radius + 2.0 * gp.spacing
        a.floor = gp.void_radius
        a.shell_width = width
        a.shell_start = wp.array(start.astype(np.int32), dtype=wp.int32, device=dev)
        a.halo_end = wp.array(halo.astype(np.int32), dtype=wp.int32, device=dev)
        self.active = a.counts = wp.array([0, 0, 0, gp.step_every, 0, 0, 0, 0], dtype=wp.int32, device=dev)
        a.extent = wp.zeros(1, dtype=model.real, device=dev)
        self.active_region = a
        self.shell_start, self.halo_end, self.shell_width = start, halo, width

    def active_ops(self, model, state, rebuild=None) -> list:
        """Recorded operations bringing the active region's counts up to date for the cells of
        ``state`` (``kernels.gel_active``; none when off). ``rebuild``: the excluded volume's
        rebuild flag, raised when the halo grows."""
        if self.active_region is None:
            return []
        from .terms.base import launch

        k = gel_active_kernels(model.real)
        rb = rebuild if rebuild is not None else wp.empty(0, dtype=wp.int32, device=model.device)
        return [launch(model, k.active_extent, state.slots, [self.active_region, state.count, state.x, state.n,
                                                             state.length]),
                launch(model, k.active_update, 1, [self.active_region, state.step, self.active_radius, rb])]

    def active_counts(self) -> tuple:
        """(active particles, halo end, R_act [µm]) of the region — a host read."""
        c = self.active.numpy()
        return int(c[4]), int(c[5]), float(self.active_radius.numpy()[0][0])

    def check_active(self, x: np.ndarray, n: np.ndarray, length: np.ndarray) -> str | None:
        """Cells only ever meet active gel: None, or a message naming the farthest cell tip when
        it is within the cell–gel reach (R + R_gel) of the active region's edge R_act (the device
        keeps R_act ≥ factor × (tip + reach + 2 spacings), so this holds by construction; the
        check guards it)."""
        if self.active_region is None or x.shape[0] == 0:
            return None
        p = self.model.params
        r_act = float(self.active_radius.numpy()[0][0])
        if r_act <= 0.0:  # no step yet
            return None
        c = np.asarray(self.region.centre)
        half = 0.5 * np.asarray(length, dtype=np.float64)[:, None] * np.asarray(n, dtype=np.float64)
        d = np.maximum(np.linalg.norm(x + half - c, axis=1), np.linalg.norm(x - half - c, axis=1))
        d += p.cell.radius + p.gel.particle_radius
        i = int(np.argmax(d))
        if d[i] <= r_act:
            return None
        return (f"cell slot {i} reaches {d[i]:.2f} um from the active region's centre, beyond its radius "
                f"R_act = {r_act:.2f} um (gel.active_factor = {p.gel.active_factor:g}): it would meet held gel")

    def angle_incidence(self):
        """The angles as their end particles see them (``kernels.gel_network.AngleIncidence``, ELL
        rows as wide as the longest, sorted): built on the device at the first call, then kept (the gathered layout of
        ``warpfilm.terms.GelNetwork``)."""
        if getattr(self, "_incidence", None) is None:
            if self.net is None:
                raise RuntimeError("a world's network record inside a batch has no kernels' view: use the batch's "
                                   "gel (model.gel)")
            m, dev, k, real = self.count, self.model.device, self.k, self.model.real
            count = wp.zeros(m, dtype=wp.int32, device=dev)
            wp.launch(k.incidence_count, dim=m, inputs=[self.net], outputs=[count], device=dev)
            slots = max(1, int(count.numpy().max()))  # the longest row: every row fits
            inc = k.AngleIncidence()
            inc.inc_n = count
            inc.inc_i = slot_rows(m, slots, wp.int32, dev)
            inc.inc_o = slot_rows(m, slots, wp.int32, dev)
            inc.inc_c0 = slot_rows(m, slots, real, dev)
            fill = wp.zeros(m, dtype=wp.int32, device=dev)
            wp.launch(k.incidence_fill, dim=m, inputs=[self.net, inc, fill], device=dev)
            wp.launch(k.incidence_sort, dim=m, inputs=[inc], device=dev)
            self._incidence = inc
        return self._incidence

    def memory_bytes_per_particle(self) -> float:
        """Device bytes per particle: the network, two state buffers (x, v), the solver's
        force and stiffness accumulators, with the excluded volume its Verlet list, and with
        the gathered layout its angle incidence rows."""
        tot = sum(a.capacity for a in (self.x_ref, self.anchor, self.ymod, self.bond_j, self.bond_l0, self.bond_n,
                                       self.ang_ab, self.ang_c0, self.ang_n, self.hscale))
        vec, mat = self.x_ref.capacity / self.count, 3 * self.x_ref.capacity / self.count
        pairs = 0.0
        if self.model.params.gel.exclusion_stiffness > 0:  # the excluded volume's Verlet list
            pairs = 4 * (pair_slots(self.model.params.gel) + 3) + vec  # pair_j row, pair_n, key, order; x_build
        incidence = 0.0
        inc = getattr(self, "_incidence", None)
        if inc is not None:  # the gathered layout's angle rows (ELL: as wide as the longest)
            incidence = 4 + inc.inc_i.shape[1] * (8 + vec / 3)
        return tot / self.count + 5 * vec + mat + pairs + incidence

    def describe(self) -> str:
        if self.nworlds > 1:
            return (f"gel: {self.nworlds} worlds of {self.world_size} slots ({min(self.world_counts)}-"
                    f"{max(self.world_counts)} particles); world 0: " + self.world_gels[0].describe()[5:])
        text = (f"gel: {self.count} particles, spacing {self.spacing:.3f} um, {self.mean_bonds:.1f} bonds and "
                f"{self.mean_angles:.1f} angles per particle, k_r = {self.k_unit:.4g} pN/um for Y = "
                f"{self.model.params.gel.modulus:g} Pa, {self.memory_bytes_per_particle():.0f} B/particle")
        if self.active_region is not None:
            text += (f"; active region: factor {self.model.params.gel.active_factor:g} x the biofilm's extent, "
                     f"{len(self.shell_start) - 1} shells of {self.shell_width:.2f} um")
        if self.graded:
            r = self.region
            hs = self.hscale.numpy()
            shape = f"{r.radius:.1f} um" if r.height <= 0 else f"a lens {r.radius:.1f} um wide and {r.height:.1f} um high"
            text += (f"; graded: fine within {shape} of ({', '.join(f'{c:g}' for c in r.centre)}) "
                     f"({int(np.sum(hs == 1.0))} particles), spacing up to {float(hs.max()) * r.a0:.2f} um "
                     f"(ratio {r.ratio:g} per layer)")
        return text
