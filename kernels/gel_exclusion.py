"""The excluded volume of the gel network, docs/model.md §5: a harmonic repulsion between
unbonded particles closer than r_ex (``GelExclusionParams``, the binding of
``warpfilm.terms.gel.GelExclusion``). It runs from a Verlet list (``GelPairList``: ``pairs_*``
build it, gated on the device; ``exclusion_list_*`` sum it, and ``exclusion_list_sum`` is the
per-particle sum that ``gel_forces``' fused network kernel calls) and, as the reference, from a
walk over a cell list (``exclusion_forces``, ``exclusion_virial``, ``sorted_positions``). The
network's structs are ``gel_network``'s.
"""
import functools

import warp as wp

from .gel_network import gel_network_kernels
from .geometry import geometry
from .guards import ERR_GEL_PAIR_OVERFLOW


@functools.cache
def gel_exclusion_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    nk = gel_network_kernels(real)
    GelNetwork = nk.GelNetwork
    particle_world, net_world, harmonic_mean = nk.particle_world, nk.net_world, nk.harmonic_mean

    @wp.struct
    class GelExclusionParams:
        """The binding of the gel's excluded volume (``warpfilm.terms.gel.GelExclusion.bind``):
        ``exclusion_stiffness`` k_ex / k_r [1], ``exclusion_distance`` r_ex [µm] (the range,
        ``gel.exclusion_range`` × mean spacing), ``bond_distance`` R^c_gel,2 [µm] (the bond
        cut-off, ``gel.bond_cutoff`` × mean spacing), ``x_ref`` (m,) the reference positions."""

        exclusion_stiffness: real
        exclusion_distance: real
        bond_distance: real
        x_ref: wp.array(dtype=vec)

    @wp.struct
    class GelPairList:
        """The Verlet list of the excluded volume (``warpfilm.terms.gel.GelExclusion``): for each
        particle i its unbonded neighbours closer than r_ex + ``skin`` [µm] at the last build,
        ``pair_j`` (m, S) in increasing index order, ``pair_n`` (m,) how many; ``x_build`` (m,)
        the positions of that build; ``rebuild`` (2,) [flag: rebuild in this step, builds so
        far]. The build's own cell list (a counting sort, every step gated by the flag):
        ``inv_width`` [1/µm] and ``dims`` (cell width r_ex + skin), per particle ``key`` its
        cell, per cell ``count``, ``start`` (exclusive scan of count) and ``fill``, and
        ``order`` the particles by cell; ``worlds`` B: the cells are B grids of ``dims``, a
        particle's key offset by its world's first (``geometry.cl_world_offset``); ``active`` the
        active region's device counts (``GelNetwork.active``): only active particles move (are
        checked), the list is built over the region's halo (i < ``active[5]``). A graded network
        (``GelNetwork.hscale`` not empty) under ``lateral_compression`` has the excluded volume at
        every scale: a pair's reach and skin scale with the mean (sᵢ + sⱼ)/2 of its two scales, a
        particle's own check with sᵢ, and ``query`` (m,) [µm] is each particle's search radius
        (``warpfilm.grading.FineRegion.search_radius``); otherwise ``query`` is empty and a graded
        network's pairs are between fine particles (s = 1) only, as is a uniform network's."""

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
        active: wp.array(dtype=wp.int32)
        query: wp.array(dtype=real)

    @wp.func
    def pair_scale(net: GelNetwork, i: int, j: int):
        """(sᵢ + sⱼ)/2 of a graded network (``hscale``), 1 when uniform: the factor of a pair's
        reach and of its stiffness (k ℓ²/V then does not depend on the scale, as for the bonds)."""
        if net.hscale.shape[0] == 0:
            return real(1.0)
        return real(0.5) * (net.hscale[i] + net.hscale[j])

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
    def pairs_check(net: GelNetwork, pl: GelPairList, x: wp.array(dtype=vec)):
        """Raise ``rebuild[0]`` when |x − x_build| > sᵢ·skin/2 for this particle (sᵢ = 1 when
        uniform): no pair's distance then changed by more than its skin ½(sᵢ + sⱼ)·skin."""
        i = wp.tid()
        if i >= pl.active[0]:  # held particles do not move
            return
        d = x[i] - pl.x_build[i]
        h = real(0.5) * pl.skin
        if pl.query.shape[0] > 0:  # every scale has pairs
            h = h * net.hscale[i]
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
        if pl.rebuild[0] == 0 or i >= pl.active[5]:
            return
        wld = particle_world(i, x.shape[0], pl.worlds)
        c = g.cl_world_offset(wld, pl.dims) + g.cl_point(x[i], pl.inv_width, pl.dims)
        pl.key[i] = c
        wp.atomic_add(pl.count, c, 1)

    @wp.kernel
    def pairs_fill(pl: GelPairList):
        """Gated: the particles by cell (``order``; within a cell in any order)."""
        i = wp.tid()
        if pl.rebuild[0] == 0 or i >= pl.active[5]:
            return
        c = pl.key[i]
        pl.order[pl.start[c] + wp.atomic_add(pl.fill, c, 1)] = i

    @wp.func
    def pair_insert(net: GelNetwork, pl: GelPairList, i: int, j: int, nb: int, n: int, cap: int):
        """Add j to row i, kept sorted by index, unless bonded to i; returns the row's new
        count (it may exceed ``cap``: then the pair is counted, not stored)."""
        bonded = int(0)
        for b in range(nb):
            if net.bond_j[i, b] == j:
                bonded = 1
        if bonded != 0:
            return n
        if n < cap:
            s = n
            while s > 0:
                if pl.pair_j[i, s - 1] < j:
                    break
                pl.pair_j[i, s] = pl.pair_j[i, s - 1]
                s -= 1
            pl.pair_j[i, s] = j
        return n + 1

    @wp.func
    def pairs_in_cell(net: GelNetwork, pl: GelPairList, i: int, xi: vec, x: wp.array(dtype=vec), c: int,
                      width: real, every_scale: int, nb: int, n: int, cap: int):
        """Add to row i the unbonded particles of cell ``c`` within reach: ``width`` (= r_ex + skin),
        × (sᵢ + sⱼ)/2 when ``every_scale``; otherwise a graded network's coarse particles
        (s > 1) are skipped. Returns the row's count."""
        graded = net.hscale.shape[0] > 0
        q = pl.start[c]
        q_end = q + pl.count[c]
        while q < q_end:
            j = pl.order[q]
            q += 1
            if j == i:
                continue
            reach = width
            if every_scale != 0:
                reach = width * pair_scale(net, i, j)
            elif graded:
                if net.hscale[j] > real(1.0):
                    continue
            r = x[j] - xi
            if wp.dot(r, r) >= reach * reach:
                continue
            n = pair_insert(net, pl, i, j, nb, n, cap)
        return n

    @wp.kernel
    def pairs_build(
        # Model:
        net: GelNetwork,
        p: GelExclusionParams,
        # State in:
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        pl: GelPairList,
        error: wp.array(dtype=wp.int32),
    ):
        """Gated: particle i's unbonded neighbours (not in its bond row) closer than
        r_ex + skin (with ``query``: ½(sᵢ + sⱼ)(r_ex + skin), searched within ``query[i]``; a graded
        network without it: fine particles only),
        sorted by index, and x_build[i] = x[i]. More than the row holds: the run halts on the
        guard ``ERR_GEL_PAIR_OVERFLOW`` (error[2] the particle). A retired world keeps its list.
        With an active region the list holds the region's halo (i < ``net.active[5]``: a near zone's
        step between gel steps rebuilds the rows of the whole region), the pairs among them."""
        i = wp.tid()
        if pl.rebuild[0] == 0 or live[net_world(net, i)] == 0 or i >= net.active[5]:
            return
        xi = x[i]
        cap = pl.pair_j.shape[1]
        nb = net.bond_n[i]
        n = int(0)
        key0 = g.cl_world_offset(net_world(net, i), pl.dims)
        width = p.exclusion_distance + pl.skin
        if pl.query.shape[0] == 0:
            if net.hscale.shape[0] > 0:  # graded, the far field without it (docs/model.md §5)
                if net.hscale[i] > real(1.0):
                    pl.pair_n[i] = 0
                    pl.x_build[i] = xi
                    return
            cells, ncells = g.cl_cells(xi, width, pl.inv_width, pl.dims)
            for t in range(ncells):
                n = pairs_in_cell(net, pl, i, xi, x, key0 + cells[t], width, 0, nb, n, cap)
        else:
            # every scale: the cells within query[i] (a cube of up to dims cells per axis)
            rq = pl.query[i]
            x0, nx = g.cl_span(xi[0] - rq, xi[0] + rq, pl.inv_width, pl.dims[0])
            y0, ny = g.cl_span(xi[1] - rq, xi[1] + rq, pl.inv_width, pl.dims[1])
            z0, nz = g.cl_span(xi[2] - rq, xi[2] + rq, pl.inv_width, pl.dims[2])
            for a in range(nz):
                for b in range(ny):
                    for e in range(nx):
                        c = key0 + g.cl_index(x0 + e, y0 + b, z0 + a, pl.dims)
                        n = pairs_in_cell(net, pl, i, xi, x, c, width, 1, nb, n, cap)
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
        stiffness, half the pair energies [pN·µm], virial half r ⊗ F [pN·µm]). Graded: a pair's
        reach and stiffness × (sᵢ + sⱼ)/2 (``pair_scale``; exactly r_ex and k between fine
        particles)."""
        reach0 = p.exclusion_distance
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
            sc = pair_scale(net, i, j)
            reach = reach0 * sc
            if d2 < reach * reach:
                k = k0 * harmonic_mean(yi, ymod[j]) * sc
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
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """The excluded volume (``exclusion_walk``'s law) from the Verlet list: adds into
        ``f``, ``jac`` (Δt·k_ex êêᵀ), ``energy`` (may be empty); a retired world is skipped, a
        held particle of the active region adds only its energy halves (when asked for)."""
        i = wp.tid()
        if live[net_world(net, i)] == 0:
            return
        held = i >= net.active[0]
        if held:
            if energy.shape[0] == 0 or i >= net.active[1]:
                return
        fi, ji, ei, wi = exclusion_list_sum(net, p, pl, i, x[i], x, stiff_dt)
        if not held:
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

    class K:
        pass

    k = K()
    for name in (
        "GelExclusionParams", "GelPairList", "exclusion_forces", "exclusion_virial", "sorted_positions",
        "pairs_check", "pairs_zero", "pairs_count", "pairs_fill", "pairs_build", "pairs_finish",
        "exclusion_list_sum", "pair_scale", "exclusion_list_forces", "exclusion_list_virial",
    ):
        setattr(k, name, locals()[name])
    return k
