"""The coarse-grained hydrogel, docs/model.md §4–5 and §6 last paragraph.

Gel particles are points of radius R_gel (for contact only) joined by a fixed network:
pair springs (ELL layout: ``bond_j[i, b]`` the b-th neighbour of particle i, ``bond_l0`` its
rest length; every bond is stored in both particles' rows, so forces are a per-particle
gather with no atomics) and angle springs (``ang_ab[i, a]`` packs the two bond slots
(b₁, b₂) of the a-th angle at vertex i as b₁·64 + b₂, ``ang_c0`` its rest cosine; forces on
the three particles by atomics). Rest lengths and angles are the initial ones, so the gel
starts stress-free (docs/model.md §5 Decision). Units: µm, s, pN.

Worlds (a batch of independent systems, ``warpfilm.model.Model(worlds=...)``): the gel
particles are the worlds' networks one after the other, ``m/B`` slots each (B =
``GelNetwork.k_unit.shape[0]``; a world's network padded by parked particles, see
``warpfilm.gel.Gel.concatenate``); bonds and angles never leave a world, the excluded volume's
list and every cell list are keyed by world, and per-world constants are arrays indexed by the
particle's world (``net_world``), so no force crosses worlds.
"""
import functools
import math

import warp as wp

from .geometry import geometry
from .guards import ERR_GEL_PAIR_OVERFLOW, ERR_NONFINITE_GEL

ANG_PACK = 64


@functools.cache
def gel_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat

    @wp.struct
    class GelNetwork:
        """The network of the model (``warpfilm.gel.Gel``), as the bond and angle kernels read
        it: ``k_unit`` (B,) [pN/µm] spring constant per unit modulus factor and ``k_angle`` (B,)
        [pN·µm/rad²], one per world (B = 1 for a single system; particle i is in world
        ``net_world(net, i)``), ``bond_j``/``bond_l0`` (m, 32) neighbours and rest lengths [µm],
        ``bond_n`` (m,), ``ang_ab``/``ang_c0`` (m, 24) packed bond-slot pairs and rest cosines,
        ``ang_n`` (m,), ``ymod`` (m,) local modulus / Y."""

        k_unit: wp.array(dtype=real)
        k_angle: wp.array(dtype=real)
        bond_j: wp.array2d(dtype=wp.int32)
        bond_l0: wp.array2d(dtype=real)
        bond_n: wp.array(dtype=wp.int32)
        ang_ab: wp.array2d(dtype=wp.int32)
        ang_c0: wp.array2d(dtype=real)
        ang_n: wp.array(dtype=wp.int32)
        ymod: wp.array(dtype=real)

    @wp.struct
    class AngleIncidence:
        """The angle springs as their end particles see them (CSR, built once with the network:
        ``build_incidence``): particle p is an end of the angles ``inc_start[p]`` ≤ s <
        ``inc_start[p]`` + ``inc_n[p]``, each at vertex ``inc_i[s]`` with other end ``inc_o[s]``
        and rest cosine ``inc_c0[s]``, sorted by (vertex, other end)."""

        inc_start: wp.array(dtype=wp.int32)
        inc_n: wp.array(dtype=wp.int32)
        inc_i: wp.array(dtype=wp.int32)
        inc_o: wp.array(dtype=wp.int32)
        inc_c0: wp.array(dtype=real)

    @wp.struct
    class GelSubstrateParams:
        """The binding of the gel–glass term (``warpfilm.terms.GelSubstrate.bind``):
        ``particle_radius`` R_gel [µm], ``substrate_modulus`` E₁ [Pa], ``substrate_adhesion``
        Σ₁ [pN/µm]."""

        particle_radius: real
        substrate_modulus: real
        substrate_adhesion: real

    @wp.struct
    class CellGelParams:
        """The binding of the cell–gel term (``warpfilm.terms.CellGel.bind``): ``radius`` R and
        ``particle_radius`` R_gel [µm], ``shell_modulus`` E₀, ``core_modulus`` E_c [Pa],
        ``core_overlap`` δ_c = R − R_c [µm], ``cell_adhesion`` γ_cg [pN/µm] (0 without the
        ``cell_gel_adhesion`` effect), ``search_radius`` [µm] of the gel cell-list query,
        ``k_floor`` [pN/µm] stiffness floor of the implicit blocks."""

        radius: real
        particle_radius: real
        shell_modulus: real
        core_modulus: real
        core_overlap: real
        cell_adhesion: real
        search_radius: real
        k_floor: real

    @wp.struct
    class GelExclusionParams:
        """The binding of the gel's excluded volume (``warpfilm.terms.GelExclusion.bind``):
        ``exclusion_stiffness`` k_ex / k_r [1], ``exclusion_distance`` r_ex [µm] (the range,
        ``gel.exclusion_range`` × mean spacing), ``bond_distance`` R^c_gel,2 [µm] (the bond
        cut-off, ``gel.bond_cutoff`` × mean spacing), ``x_ref`` (m,) the reference positions."""

        exclusion_stiffness: real
        exclusion_distance: real
        bond_distance: real
        x_ref: wp.array(dtype=vec)

    @wp.struct
    class GelPairList:
        """The Verlet list of the excluded volume (``warpfilm.terms.GelExclusion``): for each
        particle i its unbonded neighbours closer than r_ex + ``skin`` [µm] at the last build,
        ``pair_j`` (m, S) in increasing index order, ``pair_n`` (m,) how many; ``x_build`` (m,)
        the positions of that build; ``rebuild`` (2,) [flag: rebuild in this step, builds so
        far]. The build's own cell list (a counting sort, every step gated by the flag):
        ``inv_width`` [1/µm] and ``dims`` (cell width r_ex + skin), per particle ``key`` its
        cell, per cell ``count``, ``start`` (exclusive scan of count) and ``fill``, and
        ``order`` the particles by cell; ``worlds`` B: the cells are B grids of ``dims``, a
        particle's key offset by its world's first (``geometry.cl_world_offset``)."""

        skin: real
        pair_j: wp.array2d(dtype=wp.int32)
        pair_n: wp.array(dtype=wp.int32)
        x_build: wp.array(dtype=vec)
        rebuild: wp.array(dtype=wp.int32)
        inv_width: real
        dims: wp.vec3i
        key: wp.array(dtype=wp.int32)
        count: wp.array(dtype=wp.int32)
        start: wp.array(dtype=wp.int32)
        fill: wp.array(dtype=wp.int32)
        order: wp.array(dtype=wp.int32)
        worlds: int

    @wp.struct
    class CompressionParams:
        """The binding of the compression control (``warpfilm.terms.LateralCompression.bind``):
        ``start`` t₀ [s], ``ramp`` [s], ``strain`` [1]."""

        start: wp.float64
        ramp: wp.float64
        strain: real

    @wp.func
    def particle_world(i: int, m: int, worlds: int) -> int:
        """The world of particle ``i`` of ``m``, the ``worlds`` worlds' in turn (m/worlds each);
        no division for one world (a uniform branch)."""
        if worlds == 1:
            return 0
        return i // (m // worlds)

    @wp.func
    def net_world(net: GelNetwork, i: int) -> int:
        """The world of gel particle ``i`` of the network ``net`` (``particle_world``)."""
        return particle_world(i, net.ymod.shape[0], net.k_unit.shape[0])

    @wp.kernel
    def pack_relax(
        grid: wp.uint64,
        d0: real,
        lo: vec,
        hi: vec,
        x: wp.array(dtype=vec),
        x_out: wp.array(dtype=vec),
    ):
        """One iteration of soft-sphere relaxation (diameter d0 [µm]) inside the box: each
        particle moves by half its summed overlap, capped at d0/4."""
        i = wp.tid()
        xi = x[i]
        dx = vec(real(0.0), real(0.0), real(0.0))
        query = wp.hash_grid_query(grid, xi, d0)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            if j != i:
                r = xi - x[j]
                dist = wp.length(r)
                if dist < d0 and dist > real(1.0e-9):
                    dx += r * (real(0.5) * (d0 - dist) / dist)
        ld = wp.length(dx)
        if ld > real(0.25) * d0:
            dx = dx * (real(0.25) * d0 / ld)
        y = xi + dx
        x_out[i] = vec(wp.clamp(y[0], lo[0], hi[0]), wp.clamp(y[1], lo[1], hi[1]), wp.clamp(y[2], lo[2], hi[2]))

    @wp.kernel
    def build_bonds(
        grid: wp.uint64,
        cutoff: real,
        x: wp.array(dtype=vec),
        bond_j: wp.array2d(dtype=wp.int32),
        bond_l0: wp.array2d(dtype=real),
        bond_n: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """Every neighbour within ``cutoff`` becomes a bond with its current length as rest length."""
        i = wp.tid()
        xi = x[i]
        kmax = bond_j.shape[1]
        nb = int(0)
        query = wp.hash_grid_query(grid, xi, cutoff)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            if j != i:
                dist = wp.length(x[j] - xi)
                if dist < cutoff:
                    if nb < kmax:
                        bond_j[i, nb] = j
                        bond_l0[i, nb] = dist
                    nb += 1
        if nb > kmax:
            wp.atomic_max(overflow, 0, nb)
            nb = kmax
        bond_n[i] = nb

    @wp.func
    def bond_angle(a: vec, b: vec) -> real:
        """Angle between a and b in [0, π], by atan2 (accurate at 0 and π)."""
        return wp.atan2(wp.length(wp.cross(a, b)), wp.dot(a, b))

    @wp.kernel
    def build_angles(
        cutoff3: real,
        max_angle: real,
        x: wp.array(dtype=vec),
        bond_j: wp.array2d(dtype=wp.int32),
        bond_l0: wp.array2d(dtype=real),
        bond_n: wp.array(dtype=wp.int32),
        ang_ab: wp.array2d(dtype=wp.int32),
        ang_c0: wp.array2d(dtype=real),
        ang_n: wp.array(dtype=wp.int32),
    ):
        """Angles at vertex i between pairs of its bonds shorter than ``cutoff3`` whose rest
        angle is at most ``max_angle`` (keeps clear of ζ = π, docs/model.md §5); the first
        ``ang_ab.shape[1]`` such pairs in bond order are kept."""
        i = wp.tid()
        amax = ang_ab.shape[1]
        na = int(0)
        xi = x[i]
        nb = bond_n[i]
        for b1 in range(nb):
            if bond_l0[i, b1] < cutoff3:
                for b2 in range(b1 + 1, nb):
                    if bond_l0[i, b2] < cutoff3 and na < amax:
                        z0 = bond_angle(x[bond_j[i, b1]] - xi, x[bond_j[i, b2]] - xi)
                        if z0 <= max_angle:
                            ang_ab[i, na] = b1 * ANG_PACK + b2
                            ang_c0[i, na] = wp.cos(z0)
                            na += 1
        ang_n[i] = na

    @wp.func
    def harmonic_mean(a: real, b: real) -> real:
        return real(2.0) * a * b / (a + b)

    @wp.func
    def pair_spring(xi: vec, xj: vec, l0: real, k: real):
        """Spring of stiffness k [pN/µm] and rest length l0: returns (r = xj − xi, force on i,
        unit vector e along r, stretch |r| − l0)."""
        r = xj - xi
        dist = wp.length(r)
        e = r / dist
        stretch = dist - l0
        return r, e * (k * stretch), e, stretch

    @wp.func
    def bond_row(net: GelNetwork, stiff_dt: real, x: wp.array(dtype=vec), i: int):
        """The pair springs of particle i's bond row (docs/model.md §5): force on i [pN], its own
        stiffness Δt·k êêᵀ [pN·s/µm] and half of each bond's energy [pN·µm], k = k_unit·harmonic
        mean of the two particles' modulus factors. One loop for ``bond_forces`` and the fused
        ``network`` kernel (same summation order)."""
        xi = x[i]
        ymod = net.ymod
        bond_j = net.bond_j
        yi = ymod[i]
        k_unit = net.k_unit[net_world(net, i)]
        fi = vec(real(0.0), real(0.0), real(0.0))
        ji = mat()
        ei = real(0.0)
        for b in range(net.bond_n[i]):
            j = bond_j[i, b]
            k = k_unit * harmonic_mean(yi, ymod[j])
            r, fb, e, stretch = pair_spring(xi, x[j], net.bond_l0[i, b], k)
            fi += fb
            ji += wp.outer(e, e) * (k * stiff_dt)
            ei += real(0.25) * k * stretch * stretch
        return fi, ji, ei

    @wp.kernel
    def bond_forces(
        # Model:
        net: GelNetwork,
        stiff_dt: real,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """Pair springs E₂ = Σ k/2 (ξ − ξ₀)² (docs/model.md §5), k = k_unit·harmonic mean of the two
        particles' modulus factors [pN/µm]. Gather: each particle sums its own bonds (adds to
        ``f``; own stiffness Δt·k êêᵀ added to ``jac``); energy (may be empty) gets half."""
        i = wp.tid()
        fi, ji, ei = bond_row(net, stiff_dt, x, i)
        f[i] = f[i] + fi
        jac[i] = jac[i] + ji
        if energy.shape[0] > 0:
            energy[i] = energy[i] + ei

    @wp.func
    def exclusion_pair(r: vec, d2: real, reach: real, k: real):
        """One pair of the excluded volume, r = x_j − x_i with |r|² = d2 < reach²: returns
        (force on i [pN], unit vector e along r, overlap reach − |r| [µm]); the energy is
        k/2 overlap². The walk and the list kernels call this one function."""
        d = wp.sqrt(d2)
        e = vec(real(1.0), real(0.0), real(0.0))
        if d > real(1.0e-9) * reach:
            e = r / d
        ov = reach - d
        return e * (-k * ov), e, ov

    def exclusion_walk(virial: bool):
        """The excluded volume of the gel (docs/model.md §5): a harmonic repulsion
        E = k_ex/2 (r_ex − r)² between particles closer than r_ex that are not bonded,
        k_ex = exclusion_stiffness × k_unit × harmonic mean of the two modulus factors. This
        is the reference walk over a cell list of the gel particles (each particle sums its
        own pairs, no atomics; tests compare the Verlet-list kernels ``exclusion_list_*``
        that the simulation runs against it), compiled in two modes from this body: forces
        (``f``; own stiffness Δt·k_ex êêᵀ into ``jac``; half of each pair energy into
        ``energy``, which may be empty) or the per-particle virial (half of each pair, r ⊗ F,
        into ``w``). Every pair closer than the bond cut-off in the reference state is bonded
        (``build_bonds``) and every other pair is not, so the walk tells them apart by their
        reference distance; with r_ex below the cut-off the built network feels nothing
        (stress-free, same small-strain moduli)."""

        def walk(
            # Model:
            net: GelNetwork,
            p: GelExclusionParams,
            grid: g.CellGrid,
            stiff_dt: real,
            # State in (and the positions in cell-list order, ``sorted_positions``):
            x: wp.array(dtype=vec),
            xs: wp.array(dtype=vec),
            # Out (forces):
            f: wp.array(dtype=vec),
            jac: wp.array(dtype=mat),
            energy: wp.array(dtype=real),
            # Out (virial):
            w: wp.array(dtype=mat),
        ):
            i = wp.tid()
            xi = x[i]
            reach = p.exclusion_distance
            reach2 = reach * reach
            ymod = net.ymod
            yi = ymod[i]
            xr = p.x_ref[i]
            wld = net_world(net, i)
            k0 = p.exclusion_stiffness * net.k_unit[wld]
            fi = vec(real(0.0), real(0.0), real(0.0))
            ji = mat()
            ei = real(0.0)
            acc = mat()
            key0 = g.cl_world_offset(wld, grid.dims)
            cells, ncells = g.cl_cells(xi, reach, grid.inv_width, grid.dims)
            for t in range(ncells):
                c = key0 + cells[t]
                q = grid.start[c]
                q_end = grid.end[c]
                while q < q_end:
                    r = xs[q] - xi  # contiguous per cell; the index only for pairs in reach
                    q += 1
                    d2 = wp.dot(r, r)
                    if d2 >= reach2:
                        continue
                    j = grid.order[q - 1]
                    if j == i:
                        continue
                    # bonded ⟺ closer than the cut-off in the reference state (build_bonds
                    # bonds every such pair, by this same expression): one gather, no list scan
                    if wp.length(p.x_ref[j] - xr) < p.bond_distance:
                        continue
                    k = k0 * harmonic_mean(yi, ymod[j])
                    fb, e, ov = exclusion_pair(r, d2, reach, k)
                    if wp.static(virial):
                        acc += wp.outer(r, fb) * real(0.5)
                    else:
                        fi += fb
                        ji += wp.outer(e, e) * (k * stiff_dt)
                        ei += real(0.25) * k * ov * ov
            if wp.static(virial):
                w[i] = w[i] + acc
            else:
                f[i] = f[i] + fi
                jac[i] = jac[i] + ji
                if energy.shape[0] > 0:
                    energy[i] = energy[i] + ei

        walk.__name__ = walk.__qualname__ = "exclusion_virial" if virial else "exclusion_forces"
        return wp.kernel(walk)

    @wp.kernel
    def sorted_positions(order: wp.array(dtype=wp.int32), x: wp.array(dtype=vec), xs: wp.array(dtype=vec)):
        """xs[q] = x[order[q]]: the positions in cell-list order, so that a query reads each
        cell's points contiguously."""
        q = wp.tid()
        xs[q] = x[order[q]]

    exclusion_forces = exclusion_walk(False)
    exclusion_virial = exclusion_walk(True)

    # -- the Verlet list of the excluded volume (GelPairList). Every step: ``pairs_check``
    # raises the flag when some particle moved more than skin/2 since the last build (then no
    # pair can have come from beyond r_ex + skin to within r_ex); the build operations run
    # every step but return at once unless the flag is up (no host decision: one recorded
    # sequence, capturable in a CUDA graph); ``pairs_finish`` lowers it. Each row is sorted by
    # index, so the force sums are in one order whatever the build (and the timing of builds
    # does not change a bit of the result).
    @wp.kernel
    def pairs_check(pl: GelPairList, x: wp.array(dtype=vec)):
        """Raise ``rebuild[0]`` when |x − x_build| > skin/2 for this particle."""
        i = wp.tid()
        d = x[i] - pl.x_build[i]
        h = real(0.5) * pl.skin
        if wp.dot(d, d) > h * h:
            pl.rebuild[0] = 1

    @wp.kernel
    def pairs_zero(pl: GelPairList):
        """Gated: clear each cell's count and fill."""
        c = wp.tid()
        if pl.rebuild[0] == 0:
            return
        pl.count[c] = 0
        pl.fill[c] = 0

    @wp.kernel
    def pairs_count(pl: GelPairList, x: wp.array(dtype=vec)):
        """Gated: each particle's cell (``key``, in its world's grid) and the per-cell counts."""
        i = wp.tid()
        if pl.rebuild[0] == 0:
            return
        wld = particle_world(i, x.shape[0], pl.worlds)
        c = g.cl_world_offset(wld, pl.dims) + g.cl_point(x[i], pl.inv_width, pl.dims)
        pl.key[i] = c
        wp.atomic_add(pl.count, c, 1)

    @wp.kernel
    def pairs_fill(pl: GelPairList):
        """Gated: the particles by cell (``order``; within a cell in any order)."""
        i = wp.tid()
        if pl.rebuild[0] == 0:
            return
        c = pl.key[i]
        pl.order[pl.start[c] + wp.atomic_add(pl.fill, c, 1)] = i

    @wp.kernel
    def pairs_build(
        # Model:
        net: GelNetwork,
        p: GelExclusionParams,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        pl: GelPairList,
        error: wp.array(dtype=wp.int32),
    ):
        """Gated: particle i's unbonded neighbours (not in its bond row) closer than
        r_ex + skin, sorted by index, and x_build[i] = x[i]. More than the row holds: the run
        halts on the guard ``ERR_GEL_PAIR_OVERFLOW`` (error[2] the particle)."""
        i = wp.tid()
        if pl.rebuild[0] == 0:
            return
        xi = x[i]
        reach = p.exclusion_distance + pl.skin
        reach2 = reach * reach
        cap = pl.pair_j.shape[1]
        nb = net.bond_n[i]
        n = int(0)
        key0 = g.cl_world_offset(net_world(net, i), pl.dims)
        cells, ncells = g.cl_cells(xi, reach, pl.inv_width, pl.dims)
        for t in range(ncells):
            c = key0 + cells[t]
            q = pl.start[c]
            q_end = q + pl.count[c]
            while q < q_end:
                j = pl.order[q]
                q += 1
                if j == i:
                    continue
                r = x[j] - xi
                if wp.dot(r, r) >= reach2:
                    continue
                bonded = int(0)
                for b in range(nb):
                    if net.bond_j[i, b] == j:
                        bonded = 1
                if bonded == 0:
                    if n < cap:
                        # insertion into the sorted row
                        s = n
                        while s > 0:
                            if pl.pair_j[i, s - 1] < j:
                                break
                            pl.pair_j[i, s] = pl.pair_j[i, s - 1]
                            s -= 1
                        pl.pair_j[i, s] = j
                    n += 1
        if n > cap:
            if wp.atomic_add(error, 0, 1) == 0:
                error[1] = ERR_GEL_PAIR_OVERFLOW
                error[2] = i
            n = cap
        pl.pair_n[i] = n
        pl.x_build[i] = xi

    @wp.kernel
    def pairs_finish(pl: GelPairList):
        """Lower the flag (one thread) and count the build."""
        if pl.rebuild[0] != 0:
            pl.rebuild[0] = 0
            pl.rebuild[1] = pl.rebuild[1] + 1

    @wp.func
    def exclusion_list_sum(net: GelNetwork, p: GelExclusionParams, pl: GelPairList, i: int, xi: vec,
                           x: wp.array(dtype=vec), stiff_dt: real):
        """Particle i's excluded-volume pairs from the Verlet list: (force [pN], Δt-scaled own
        stiffness, half the pair energies [pN·µm], virial half r ⊗ F [pN·µm])."""
        reach = p.exclusion_distance
        reach2 = reach * reach
        ymod = net.ymod
        yi = ymod[i]
        k0 = p.exclusion_stiffness * net.k_unit[net_world(net, i)]
        fi = vec(real(0.0), real(0.0), real(0.0))
        ji = mat()
        ei = real(0.0)
        wi = mat()
        for s in range(pl.pair_n[i]):
            j = pl.pair_j[i, s]
            r = x[j] - xi
            d2 = wp.dot(r, r)
            if d2 < reach2:
                k = k0 * harmonic_mean(yi, ymod[j])
                fb, e, ov = exclusion_pair(r, d2, reach, k)
                fi += fb
                ji += wp.outer(e, e) * (k * stiff_dt)
                ei += real(0.25) * k * ov * ov
                wi += wp.outer(r, fb) * real(0.5)
        return fi, ji, ei, wi

    @wp.kernel
    def exclusion_list_forces(
        # Model:
        net: GelNetwork,
        p: GelExclusionParams,
        pl: GelPairList,
        stiff_dt: real,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """The excluded volume (``exclusion_walk``'s law) from the Verlet list: adds into
        ``f``, ``jac`` (Δt·k_ex êêᵀ), ``energy`` (may be empty)."""
        i = wp.tid()
        fi, ji, ei, wi = exclusion_list_sum(net, p, pl, i, x[i], x, stiff_dt)
        f[i] = f[i] + fi
        jac[i] = jac[i] + ji
        if energy.shape[0] > 0:
            energy[i] = energy[i] + ei

    @wp.kernel
    def exclusion_list_virial(
        # Model:
        net: GelNetwork,
        p: GelExclusionParams,
        pl: GelPairList,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        w: wp.array(dtype=mat),
    ):
        """The excluded volume's per-particle virial (half of each pair, r ⊗ F) from the
        Verlet list, added into ``w`` [pN·µm]."""
        i = wp.tid()
        fi, ji, ei, wi = exclusion_list_sum(net, p, pl, i, x[i], x, real(0.0))
        w[i] = w[i] + wi

    @wp.func
    def angle_term(rj: vec, rk: vec, c0: real, ka: real):
        """Angle spring in the cosine measure: E = k_ζ/(2 sin²ζ₀)(cos ζ − cos ζ₀)², which equals
        k_ζ/2 (ζ − ζ₀)² to second order about ζ₀ and, unlike it, is smooth for every ζ
        including 0 and π (no 1/sin ζ, docs/model.md §5). Returns (E, F_j, F_k); F_i = −(F_j + F_k)."""
        lj = wp.length(rj)
        lk = wp.length(rk)
        uj = rj / lj
        uk = rk / lk
        c = wp.dot(uj, uk)
        kc = ka / wp.max(real(1.0) - c0 * c0, real(1.0e-3))
        dc = c - c0
        # ∂cos/∂r_j = (û_k − cos û_j)/|r_j|, ∂cos/∂r_k = (û_j − cos û_k)/|r_k|
        fj = (uk - uj * c) * (-kc * dc / lj)
        fk = (uj - uk * c) * (-kc * dc / lk)
        return real(0.5) * kc * dc * dc, fj, fk

    @wp.kernel
    def angle_forces(
        # Model:
        net: GelNetwork,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        energy: wp.array(dtype=real),
    ):
        """Angle springs at each vertex i (docs/model.md §5, ``angle_term``), k_ζ = k_angle·y_i
        [pN·µm/rad²], rest cosines ``ang_c0``. Atomics on the end particles. Their own
        stiffness is not put in the implicit blocks: k_ζ/ℓ² is ~1% of the pair springs',
        covered by the particles' numerical mass (docs/numerics.md §Gel)."""
        i = wp.tid()
        xi = x[i]
        bond_j = net.bond_j
        ka = net.k_angle[net_world(net, i)] * net.ymod[i]
        ei = real(0.0)
        fi_sum = vec(real(0.0), real(0.0), real(0.0))
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            j = bond_j[i, code // ANG_PACK]
            k = bond_j[i, code % ANG_PACK]
            e, fj, fk = angle_term(x[j] - xi, x[k] - xi, net.ang_c0[i, a], ka)
            ei += e
            wp.atomic_add(f, j, fj)
            wp.atomic_add(f, k, fk)
            fi_sum -= fj + fk
        wp.atomic_add(f, i, fi_sum)
        if energy.shape[0] > 0:
            wp.atomic_add(energy, i, ei)

    # -- the gathered layout: every particle sums the angles it is an end of (no atomics)
    @wp.kernel
    def incidence_count(net: GelNetwork, count: wp.array(dtype=wp.int32)):
        """Per vertex i: count each angle at both its ends."""
        i = wp.tid()
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            wp.atomic_add(count, net.bond_j[i, code // ANG_PACK], 1)
            wp.atomic_add(count, net.bond_j[i, code % ANG_PACK], 1)

    @wp.kernel
    def incidence_fill(net: GelNetwork, inc: AngleIncidence, fill: wp.array(dtype=wp.int32)):
        """Per vertex i: enter each angle in both its ends' rows (any order; sorted after)."""
        i = wp.tid()
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            j = net.bond_j[i, code // ANG_PACK]
            k = net.bond_j[i, code % ANG_PACK]
            c0 = net.ang_c0[i, a]
            s = inc.inc_start[j] + wp.atomic_add(fill, j, 1)
            inc.inc_i[s] = i
            inc.inc_o[s] = k
            inc.inc_c0[s] = c0
            s = inc.inc_start[k] + wp.atomic_add(fill, k, 1)
            inc.inc_i[s] = i
            inc.inc_o[s] = j
            inc.inc_c0[s] = c0

    @wp.kernel
    def incidence_sort(inc: AngleIncidence):
        """Per particle: sort its row by (vertex, other end), so the sums have one order."""
        p = wp.tid()
        a0 = inc.inc_start[p]
        n = inc.inc_n[p]
        for t in range(1, n):
            vi = inc.inc_i[a0 + t]
            vo = inc.inc_o[a0 + t]
            vc = inc.inc_c0[a0 + t]
            s = t
            while s > 0:
                pi = inc.inc_i[a0 + s - 1]
                po = inc.inc_o[a0 + s - 1]
                if pi < vi or (pi == vi and po < vo):
                    break
                inc.inc_i[a0 + s] = pi
                inc.inc_o[a0 + s] = po
                inc.inc_c0[a0 + s] = inc.inc_c0[a0 + s - 1]
                s -= 1
            inc.inc_i[a0 + s] = vi
            inc.inc_o[a0 + s] = vo
            inc.inc_c0[a0 + s] = vc

    def network_kernel(exclusion: bool):
        """Pair springs, angle springs and (``exclusion``) the excluded volume of particle i in
        one pass, all gathered: the bonds of its row (``bond_forces``' law), the angles at
        vertex i (−(F_j + F_k) of ``angle_term``), the angles it is an end of (its
        ``AngleIncidence`` row: F_j of the same ``angle_term``, the angle recomputed there) and
        its Verlet-list pairs (``exclusion_list_sum``). One read-modify-write of ``f``, ``jac``
        and ``energy`` per particle and no atomics: the same forces as the scattered
        ``angle_forces`` to round-off, in one summation order on every device and launch.
        Energy: the bonds' and pairs' halves and the angles at vertex i."""

        def network(
            # Model:
            net: GelNetwork,
            inc: AngleIncidence,
            p: GelExclusionParams,
            pl: GelPairList,
            stiff_dt: real,
            # State in:
            x: wp.array(dtype=vec),
            # Out:
            f: wp.array(dtype=vec),
            jac: wp.array(dtype=mat),
            energy: wp.array(dtype=real),
        ):
            i = wp.tid()
            xi = x[i]
            ymod = net.ymod
            bond_j = net.bond_j
            yi = ymod[i]
            fi, ji, ei = bond_row(net, stiff_dt, x, i)
            k_angle = net.k_angle[net_world(net, i)]  # an angle's three particles share a world
            ka = k_angle * yi
            for a in range(net.ang_n[i]):
                code = net.ang_ab[i, a]
                ea, fj, fk = angle_term(x[bond_j[i, code // ANG_PACK]] - xi, x[bond_j[i, code % ANG_PACK]] - xi,
                                        net.ang_c0[i, a], ka)
                ei += ea
                fi -= fj + fk
            a0 = inc.inc_start[i]
            for s in range(a0, a0 + inc.inc_n[i]):
                v = inc.inc_i[s]
                xv = x[v]
                ea, fj, fk = angle_term(xi - xv, x[inc.inc_o[s]] - xv, inc.inc_c0[s], k_angle * ymod[v])
                fi += fj
            if wp.static(exclusion):
                fx, jx, ex, wx = exclusion_list_sum(net, p, pl, i, xi, x, stiff_dt)
                fi += fx
                ji += jx
                ei += ex
            f[i] = f[i] + fi
            jac[i] = jac[i] + ji
            if energy.shape[0] > 0:
                energy[i] = energy[i] + ei

        network.__name__ = network.__qualname__ = "network_forces_excl" if exclusion else "network_forces"
        return wp.kernel(network)

    network_forces = network_kernel(False)
    network_forces_excl = network_kernel(True)

    @wp.kernel
    def gel_substrate(
        # Model:
        p: GelSubstrateParams,
        stiff_dt: real,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """Gel particle on the plane z = 0: E = E₁R_gel^½δ^{5/2} − Σ₁πR_gel δ for δ = R_gel − z > 0
        (docs/model.md §6, last paragraph)."""
        i = wp.tid()
        r_gel = p.particle_radius
        e1 = p.substrate_modulus
        sigma1 = p.substrate_adhesion
        d = r_gel - x[i][2]
        if d > real(0.0):
            sq = wp.sqrt(r_gel)
            sd = wp.sqrt(d)
            fz = real(2.5) * e1 * sq * d * sd - sigma1 * real(math.pi) * r_gel
            f[i] = f[i] + vec(real(0.0), real(0.0), fz)
            kz = real(3.75) * e1 * sq * sd
            ez = vec(real(0.0), real(0.0), real(1.0))
            jac[i] = jac[i] + wp.outer(ez, ez) * (kz * stiff_dt)
            if energy.shape[0] > 0:
                energy[i] = energy[i] + e1 * sq * d * d * sd - sigma1 * real(math.pi) * r_gel * d

    @wp.func
    def cell_gel_pair(
        xc: vec, nc: vec, h: real, xg: vec, radius: real, r_gel: real, r_eq: real,
        e0: real, ec: real, delta_c: real, gamma_cg: real,
    ):
        """Cell centre line vs gel particle, eqs. (3)–(6): returns (U, F on gel, arm s, δ, k, e).
        Hertz with R_eq = 2R_gel R/(R + R_gel) and the hard-core branch; JKR-type adhesion
        F = π a² γ_cg toward the cell with a² = δR_eq, energy −πγ_cg R_eq δ²/2."""
        s = wp.clamp(wp.dot(xg - xc, nc), -h, h)
        d = xg - (xc + nc * s)
        dist = wp.length(d)
        delta = radius + r_gel - dist
        u = real(0.0)
        fm = real(0.0)
        k = real(0.0)
        e = vec(real(0.0), real(0.0), real(1.0))
        if delta > real(0.0):
            if dist > real(1.0e-12):
                e = d / dist
            else:
                e = g.canonical_perp(nc)
            u, fm, k = g.hertz(delta, wp.sqrt(r_eq), e0, ec, delta_c)
            u = u - real(0.5 * math.pi) * gamma_cg * r_eq * delta * delta
            fm = fm - real(math.pi) * gamma_cg * r_eq * delta
            k = wp.max(k - real(math.pi) * gamma_cg * r_eq, real(0.0))
        return u, e * fm, s, delta, k, e

    def pair_walk(virial: bool):
        """The cell–gel loop, compiled in two modes from this one body (``wp.static``): forces
        on both (``w`` unused) or the cell–gel part of the per-cell virial (only ``w``)."""

        def walk(
            # Model (one per world):
            params: wp.array(dtype=CellGelParams),
            grid: g.CellGrid,
            stiff_dt: real,
            # State in:
            count: wp.array(dtype=wp.int32),
            x: wp.array(dtype=vec),
            n: wp.array(dtype=vec),
            length: wp.array(dtype=real),
            xg: wp.array(dtype=vec),
            # Out (forces):
            f: wp.array(dtype=vec),
            m: wp.array(dtype=vec),
            jac_uu: wp.array(dtype=mat),
            jac_uw: wp.array(dtype=mat),
            jac_ww: wp.array(dtype=mat),
            fg: wp.array(dtype=vec),
            jacg: wp.array(dtype=mat),
            energy: wp.array(dtype=real),
            # Out (virial):
            w: wp.array(dtype=mat),
            wg: wp.array(dtype=mat),
        ):
            i = wp.tid()
            wld, base, live = g.world_slot(i, x.shape[0], count)
            if not live:
                return
            p = params[wld]
            xi = x[i]
            ni = n[i]
            h = real(0.5) * length[i]
            radius = p.radius
            r_gel = p.particle_radius
            r_eq = real(2.0) * r_gel * radius / (radius + r_gel)
            fi = vec(real(0.0), real(0.0), real(0.0))
            mi = vec(real(0.0), real(0.0), real(0.0))
            ju = mat()
            juw = mat()
            jw = mat()
            ei = real(0.0)
            acc = mat()
            key0 = g.cl_world_offset(wld, grid.dims)  # the gel particles of the cell's world
            cells, ncells = g.cl_cells(xi, p.search_radius, grid.inv_width, grid.dims)
            for t in range(ncells):
                c = key0 + cells[t]
                q = grid.start[c]
                q_end = grid.end[c]
                while q < q_end:
                    j = grid.order[q]
                    q += 1
                    u, fgel, s, delta, k, e = cell_gel_pair(xi, ni, h, xg[j], radius, r_gel, r_eq, p.shell_modulus,
                                                            p.core_modulus, p.core_overlap, p.cell_adhesion)
                    if delta > real(0.0):
                        if wp.static(virial):
                            # both ends of the pair at the contact point (R − δ/2 from the
                            # centre line, R_gel − δ/2 from the particle): W_c + W_g = (x_g − x_c) ⊗ F_c
                            acc += wp.outer(ni * s + e * (radius - real(0.5) * delta), -fgel)
                            if wg.shape[0] > 0:
                                wp.atomic_add(wg, j, wp.outer(e * (real(0.5) * delta - r_gel), fgel))
                        else:
                            fi -= fgel
                            mi += wp.cross(ni * s, -fgel)
                            ei += u
                            wp.atomic_add(fg, j, fgel)
                            if stiff_dt > real(0.0):
                                kdt = wp.max(k, p.k_floor) * stiff_dt
                                ju, juw, jw = g.add_rank1(ju, juw, jw, kdt, e, ni * s)
                                wp.atomic_add(jacg, j, wp.outer(e, e) * kdt)
            if wp.static(virial):
                if w.shape[0] > 0:
                    w[i] = w[i] + acc
            else:
                f[i] = f[i] + fi
                m[i] = m[i] + mi
                jac_uu[i] = jac_uu[i] + ju
                jac_uw[i] = jac_uw[i] + juw
                jac_ww[i] = jac_ww[i] + jw
                if energy.shape[0] > 0:
                    energy[i] = energy[i] + ei

        walk.__name__ = walk.__qualname__ = "cell_gel_virial" if virial else "cell_gel"
        return wp.kernel(walk)

    #: forces, one thread per cell (the reference of ``cell_gel``): each cell queries the gel
    #: cell list (radius L_max/2 + R + R_gel) and interacts with every gel particle within
    #: R + R_gel of its centre line; equal and opposite forces on the particle, moment s n̂ × F
    #: on the cell; own stiffness blocks Δt·max(k, k_floor) for both.
    cell_gel_serial = pair_walk(False)

    @wp.struct
    class CellGelPartials:
        """Per (cell slot, covering gel cell t < 27) the partial sums of ``cell_gel``: force
        ``f`` [pN], moment ``m`` [pN·µm], the three Δt-scaled stiffness blocks, energy [pN·µm];
        arrays (capacity, 27). ``cell_gel_reduce`` adds them up per cell in the order of t."""

        f: wp.array2d(dtype=vec)
        m: wp.array2d(dtype=vec)
        ju: wp.array2d(dtype=mat)
        juw: wp.array2d(dtype=mat)
        jw: wp.array2d(dtype=mat)
        e: wp.array2d(dtype=real)

    @wp.kernel
    def cell_gel(
        # Model (one per world):
        params: wp.array(dtype=CellGelParams),
        grid: g.CellGrid,
        stiff_dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        xg: wp.array(dtype=vec),
        # Out:
        part: CellGelPartials,
    ):
        """The cells' side of ``cell_gel_serial``, parallel over (cell, covering gel cell t):
        thread (i, t) walks the t-th of the ≤ 27 gel cells covering cell i's query and writes
        its partial sums into ``part`` (all 27 written: zeros past the cell's count). The same
        pairs as the serial walk, so the cell's sum equals its sum to round-off
        (``cell_gel_reduce`` sums in one order). The particles' side is ``cell_gel_particles``."""
        i, t = wp.tid()
        fi = vec(real(0.0), real(0.0), real(0.0))
        mi = vec(real(0.0), real(0.0), real(0.0))
        ju = mat()
        juw = mat()
        jw = mat()
        ei = real(0.0)
        wld, base, live = g.world_slot(i, x.shape[0], count)
        if live:
            p = params[wld]
            xi = x[i]
            ni = n[i]
            h = real(0.5) * length[i]
            radius = p.radius
            r_gel = p.particle_radius
            r_eq = real(2.0) * r_gel * radius / (radius + r_gel)
            cells, ncells = g.cl_cells(xi, p.search_radius, grid.inv_width, grid.dims)
            if t < ncells:
                c = g.cl_world_offset(wld, grid.dims) + cells[t]
                q = grid.start[c]
                q_end = grid.end[c]
                while q < q_end:
                    j = grid.order[q]
                    q += 1
                    u, fgel, s, delta, k, e = cell_gel_pair(xi, ni, h, xg[j], radius, r_gel, r_eq, p.shell_modulus,
                                                            p.core_modulus, p.core_overlap, p.cell_adhesion)
                    if delta > real(0.0):
                        fi -= fgel
                        mi += wp.cross(ni * s, -fgel)
                        ei += u
                        if stiff_dt > real(0.0):
                            kdt = wp.max(k, p.k_floor) * stiff_dt
                            ju, juw, jw = g.add_rank1(ju, juw, jw, kdt, e, ni * s)
        part.f[i, t] = fi
        part.m[i, t] = mi
        part.ju[i, t] = ju
        part.juw[i, t] = juw
        part.jw[i, t] = jw
        part.e[i, t] = ei

    @wp.kernel
    def cell_gel_clear(flag: wp.array(dtype=wp.int32)):
        """Clear the near-a-cell flags of the cells' list."""
        flag[wp.tid()] = 0

    @wp.kernel
    def cell_gel_mark(
        # Model (one per world):
        params: wp.array(dtype=CellGelParams),
        cgrid: g.CellGrid,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        flag: wp.array(dtype=wp.int32),
    ):
        """Flag every cell of the cells' list (width ≥ the search radius; in the cell's world's
        grid) that the cube x_i ± search radius of a live cell overlaps: a gel particle
        elsewhere touches no cell."""
        i = wp.tid()
        wld, base, live = g.world_slot(i, x.shape[0], count)
        if not live:
            return
        key0 = g.cl_world_offset(wld, cgrid.dims)
        cells, ncells = g.cl_cells(x[i], params[wld].search_radius, cgrid.inv_width, cgrid.dims)
        for t in range(ncells):
            flag[key0 + cells[t]] = 1

    @wp.kernel
    def cell_gel_particles(
        # Model (one per world):
        params: wp.array(dtype=CellGelParams),
        cgrid: g.CellGrid,
        flag: wp.array(dtype=wp.int32),
        stiff_dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        xg: wp.array(dtype=vec),
        # Out:
        fg: wp.array(dtype=vec),
        jacg: wp.array(dtype=mat),
    ):
        """The particles' side of the cell–gel term, gathered: gel particle j walks a cell
        list of the cell centres (width ≥ the search radius, so every cell it can touch is in
        the ≤ 27 cells around it; returns at once where ``flag`` says no cell is near) and sums
        the forces ``cell_gel_pair`` gives the cells' side for the same pairs, bit for bit,
        and Δt·max(k, k_floor) êêᵀ — no atomics, one order: the same every launch and device.
        Particle j of world w (the particles are the worlds' in turn) meets only world w's
        cells: its world's grid of the cells' list, its world's live slots."""
        j = wp.tid()
        xj = xg[j]
        wld = particle_world(j, xg.shape[0], count.shape[0])
        key0 = g.cl_world_offset(wld, cgrid.dims)
        if flag[key0 + g.cl_point(xj, cgrid.inv_width, cgrid.dims)] == 0:
            return
        p = params[wld]
        radius = p.radius
        r_gel = p.particle_radius
        r_eq = real(2.0) * r_gel * radius / (radius + r_gel)
        live = count[wld]
        base = wld * (x.shape[0] // count.shape[0])
        fj = vec(real(0.0), real(0.0), real(0.0))
        jj = mat()
        cells, ncells = g.cl_cells(xj, p.search_radius, cgrid.inv_width, cgrid.dims)
        for t in range(ncells):
            c = key0 + cells[t]
            q = cgrid.start[c]
            q_end = cgrid.end[c]
            while q < q_end:
                i = cgrid.order[q]
                q += 1
                if i - base >= live:
                    continue
                u, fgel, s, delta, k, e = cell_gel_pair(x[i], n[i], real(0.5) * length[i], xj, radius, r_gel, r_eq,
                                                        p.shell_modulus, p.core_modulus, p.core_overlap,
                                                        p.cell_adhesion)
                if delta > real(0.0):
                    fj += fgel
                    if stiff_dt > real(0.0):
                        jj += wp.outer(e, e) * (wp.max(k, p.k_floor) * stiff_dt)
        fg[j] = fg[j] + fj
        jacg[j] = jacg[j] + jj

    @wp.kernel
    def cell_gel_reduce(
        count: wp.array(dtype=wp.int32),
        part: CellGelPartials,
        # Out:
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """Each cell's 27 partial sums of ``cell_gel``, in the order of t, added into its
        accumulators (``energy`` may be empty)."""
        i = wp.tid()
        wld, base, live = g.world_slot(i, f.shape[0], count)
        if not live:
            return
        fi = vec(real(0.0), real(0.0), real(0.0))
        mi = vec(real(0.0), real(0.0), real(0.0))
        ju = mat()
        juw = mat()
        jw = mat()
        ei = real(0.0)
        for t in range(27):
            fi += part.f[i, t]
            mi += part.m[i, t]
            ju += part.ju[i, t]
            juw += part.juw[i, t]
            jw += part.jw[i, t]
            ei += part.e[i, t]
        f[i] = f[i] + fi
        m[i] = m[i] + mi
        jac_uu[i] = jac_uu[i] + ju
        jac_uw[i] = jac_uw[i] + juw
        jac_ww[i] = jac_ww[i] + jw
        if energy.shape[0] > 0:
            energy[i] = energy[i] + ei
    #: cell–gel part of (18) [pN·µm]: per cell into ``w`` (r from the cell centre to the contact
    #: point, on the centre line at arm s, then R − δ/2 towards the particle; F the force on the
    #: cell) and per gel particle into ``wg`` (r from the particle to the same point, R_gel − δ/2
    #: towards the cell; F the force on the particle); either may be empty (shape 0).
    cell_gel_virial = pair_walk(True)

    @wp.kernel
    def cell_gel_batch(
        # Model:
        p: CellGelParams,
        # State in: (batch, cells) and (batch, particles) configurations
        x: wp.array2d(dtype=vec),
        n: wp.array2d(dtype=vec),
        length: wp.array2d(dtype=real),
        xg: wp.array2d(dtype=vec),
        # Out:
        energy: wp.array2d(dtype=real),
        f: wp.array2d(dtype=vec),
        m: wp.array2d(dtype=vec),
        fg: wp.array2d(dtype=vec),
    ):
        """Evaluation API: every cell against every gel particle of its configuration by brute
        force, same pair law as ``cell_gel`` (``cell_gel_pair``): energy, force and moment on
        each cell (the pair energy goes to the cell, as in the simulation) and force on each
        particle (atomics). Outputs must be zeroed by the caller."""
        b, i = wp.tid()
        radius = p.radius
        r_gel = p.particle_radius
        r_eq = real(2.0) * r_gel * radius / (radius + r_gel)
        xi = x[b, i]
        ni = n[b, i]
        h = real(0.5) * length[b, i]
        fi = vec(real(0.0), real(0.0), real(0.0))
        mi = vec(real(0.0), real(0.0), real(0.0))
        ei = real(0.0)
        for j in range(xg.shape[1]):
            u, fgel, s, delta, k, e = cell_gel_pair(xi, ni, h, xg[b, j], radius, r_gel, r_eq, p.shell_modulus,
                                                    p.core_modulus, p.core_overlap, p.cell_adhesion)
            if delta > real(0.0):
                fi -= fgel
                mi += wp.cross(ni * s, -fgel)
                ei += u
                wp.atomic_add(fg, b, j, fgel)
        f[b, i] = f[b, i] + fi
        m[b, i] = m[b, i] + mi
        energy[b, i] = energy[b, i] + ei

    @wp.kernel
    def gel_integrate(
        # Model (one per world):
        mass: wp.array(dtype=real),
        drag: wp.array(dtype=real),
        # Model:
        dt: real,
        anchor: wp.array(dtype=wp.int32),
        x_ref: wp.array(dtype=vec),
        centre: vec,
        # Control:
        anchor_disp: wp.array(dtype=vec),
        anchor_strain: wp.array(dtype=vec),
        # State in:
        x: wp.array(dtype=vec),
        v: wp.array(dtype=vec),
        # In, and cleared for the next step:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        # State out:
        x_out: wp.array(dtype=vec),
        v_out: wp.array(dtype=vec),
        error: wp.array(dtype=wp.int32),
    ):
        """(m/Δt + η + Δt D) v⁺ = m/Δt v + F, x⁺ = x + Δt v⁺ per particle; anchored components
        (bit 0/1/2 of ``anchor`` for x/y/z) are set instead to x_ref + anchor_disp[0] +
        anchor_strain[0] ⊙ (x_ref − centre) (a uniform displacement [µm] plus a diagonal
        affine strain about ``centre``, e.g. lateral compression). ``mass`` [pN·s²/µm] and
        ``drag`` [pN·s/µm]: one per world (particle i in world i // (m/B)). Clears f, jac."""
        i = wp.tid()
        if error[0] > 0:  # halted by a guard: the state is carried over unchanged
            x_out[i] = x[i]
            v_out[i] = v[i]
            f[i] = vec(real(0.0), real(0.0), real(0.0))
            jac[i] = mat()
            return
        wld = particle_world(i, x.shape[0], mass.shape[0])
        mass_w = mass[wld]
        a = wp.identity(n=3, dtype=real) * (mass_w / dt + drag[wld]) + jac[i]
        fi = f[i]
        vn = wp.inverse(a) * (v[i] * (mass_w / dt) + fi)
        xn = x[i] + vn * dt
        fl = anchor[i]
        if fl != 0:
            xr = x_ref[i]
            target = xr + anchor_disp[0] + wp.cw_mul(anchor_strain[0], xr - centre)
            for c in range(3):
                if ((fl >> c) & 1) != 0:
                    xn[c] = target[c]
                    vn[c] = real(0.0)
        if not wp.isfinite(fi):
            if wp.atomic_add(error, 0, 1) == 0:
                error[1] = ERR_NONFINITE_GEL
                error[2] = i
            xn = x[i]
            vn = v[i]
        x_out[i] = xn
        v_out[i] = vn
        f[i] = vec(real(0.0), real(0.0), real(0.0))
        jac[i] = mat()

    @wp.kernel
    def compression_ramp(
        # Model:
        p: CompressionParams,
        dt: wp.float64,
        # State in:
        clock: wp.array(dtype=wp.float64),
        # Control out:
        anchor_strain: wp.array(dtype=vec),
    ):
        """Biaxial lateral compression (docs/model.md §12): anchor strain −strain·s(t) in x and y,
        s = clamp((t − start)/ramp, 0, 1) (a step when ramp = 0), at the end t = clock + Δt of
        the step being taken; t, start, ramp, Δt in s."""
        start = p.start
        ramp = p.ramp
        strain = p.strain
        t = clock[0] + dt
        s = wp.float64(0.0)
        if t >= start:
            s = wp.float64(1.0)
            if ramp > wp.float64(0.0):
                s = wp.min((t - start) / ramp, wp.float64(1.0))
        e = -strain * real(s)
        anchor_strain[0] = vec(e, e, real(0.0))

    @wp.kernel
    def gel_virial(
        # Model:
        net: GelNetwork,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        w: wp.array(dtype=mat),
    ):
        """Per-particle virial W_i = −Σ x_a ⊗ f_a of its share of the network forces [pN·µm],
        added into ``w``: half of each pair spring, and every angle spring at vertex i.
        σ = (1/V) Σ_i W_i is the stress of the springs in a region of volume V (tension
        positive), docs/model.md eq. (18)."""
        i = wp.tid()
        xi = x[i]
        ymod = net.ymod
        bond_j = net.bond_j
        wld = net_world(net, i)
        k_unit = net.k_unit[wld]
        acc = mat()
        for b in range(net.bond_n[i]):
            j = bond_j[i, b]
            r, fij, eb, stretch = pair_spring(xi, x[j], net.bond_l0[i, b], k_unit * harmonic_mean(ymod[i], ymod[j]))
            acc += wp.outer(r, fij) * real(0.5)
        ka = net.k_angle[wld] * ymod[i]
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            rj = x[bond_j[i, code // ANG_PACK]] - xi
            rk = x[bond_j[i, code % ANG_PACK]] - xi
            e, fj, fk = angle_term(rj, rk, net.ang_c0[i, a], ka)
            acc -= wp.outer(rj, fj) + wp.outer(rk, fk)
        w[i] = w[i] + acc

    class K:
        pass

    k = K()
    for name in ("GelNetwork", "particle_world", "net_world", "AngleIncidence", "incidence_count", "incidence_fill", "incidence_sort", "network_forces",
                 "network_forces_excl", "GelExclusionParams", "GelPairList", "pairs_check", "pairs_zero", "pairs_count",
                 "pairs_fill", "pairs_build", "pairs_finish", "exclusion_list_forces", "exclusion_list_virial", "exclusion_forces", "exclusion_virial", "sorted_positions", "GelSubstrateParams", "CellGelParams", "CompressionParams", "pack_relax", "build_bonds", "build_angles", "bond_forces", "angle_forces", "gel_substrate",
                 "cell_gel_pair", "cell_gel", "cell_gel_serial", "CellGelPartials", "cell_gel_reduce",
                 "cell_gel_clear", "cell_gel_mark", "cell_gel_particles", "cell_gel_virial", "cell_gel_batch", "gel_integrate", "compression_ramp", "gel_virial", "bond_angle", "angle_term"):
        setattr(k, name, locals()[name])
    return k
