"""The hydrogel's network, docs/model.md §4–5: its structs and how it is built.

Gel particles are points of radius R_gel (for contact only) joined by a fixed network:
pair springs (ELL layout: ``bond_j[i, b]`` the b-th neighbour of particle i, ``bond_l0`` its
rest length; every bond is stored in both particles' rows, so forces are a per-particle
gather with no atomics) and angle springs (``ang_ab[i, a]`` packs the two bond slots
(b₁, b₂) of the a-th angle at vertex i as b₁·``ANG_PACK`` + b₂, ``ang_c0`` its rest cosine;
forces on the three particles by atomics). Rest lengths and angles are the initial ones, so
the gel starts stress-free (docs/model.md §5 Decision). Units: µm, s, pN.

Worlds (a batch of independent systems, ``warpfilm.model.Model(worlds=...)``): the gel
particles are the worlds' networks one after the other, ``m/B`` slots each (B =
``GelNetwork.k_unit.shape[0]``; a world's network padded by parked particles, see
``warpfilm.gel.Gel.concatenate``); bonds and angles never leave a world, the excluded volume's
list and every cell list are keyed by world, and per-world constants are arrays indexed by the
particle's world (``net_world``), so no force crosses worlds.

This module owns the network's structs (``GelNetwork``, ``AngleIncidence``), the particle's
world (``particle_world``, ``net_world``) and the build: the packing relaxation
(``pack_relax``), the bonds (``build_bonds``), the angles (``build_angles``, ``bond_angle``)
and the angle incidence rows of the gathered layout (``incidence_*``); for a graded network
(docs/model.md §5 Decision) the spacing field (``field_scale``) and the build with local
spacings (``pack_relax_graded``; ``build_bonds`` and ``build_angles`` read the local scale). The other gel kernel
modules take these structs from ``gel_network_kernels``: ``gel_forces`` (the network's springs),
``gel_exclusion`` (its excluded volume), ``cell_gel`` (cell–gel contact), ``gel_motion`` (gel on
glass, integration, compression).
"""
import functools

import warp as wp

from .geometry import geometry

#: the packing of an angle's two bond slots: ``ang_ab = b₁·ANG_PACK + b₂``
ANG_PACK = 64


@functools.cache
def gel_network_kernels(real):
    vec = geometry(real).vec

    @wp.struct
    class GelNetwork:
        """The network of the model (``warpfilm.gel.Gel``), as the bond and angle kernels read
        it: ``k_unit`` (B,) [pN/µm] spring constant per unit modulus factor and ``k_angle`` (B,)
        [pN·µm/rad²], one per world (B = 1 for a single system; particle i is in world
        ``net_world(net, i)``), ``bond_j``/``bond_l0`` (m, 32) neighbours and rest lengths [µm],
        ``bond_n`` (m,), ``ang_ab``/``ang_c0`` (m, 24) packed bond-slot pairs and rest cosines,
        ``ang_n`` (m,), ``ymod`` (m,) local modulus / Y, ``hscale`` (m,) the local spacing over the
        fine spacing s = h/a₀ of a graded network (docs/model.md §5; empty for a uniform one:
        only the ``*_graded`` kernels read it), ``active`` (4,) the device counts of the active
        region (``kernels.gel_active``): particles i < ``active[0]`` are integrated and feel
        forces; i < ``active[1]`` (the halo) hold every particle that shares a bond, an angle or
        an excluded-volume pair with one of them (they enter the excluded volume's list, and
        their energy halves are summed when the energy is asked for); ``active[2]`` the
        outermost active shell; without an active region ``active[0]`` = ``active[1]`` = m."""

        k_unit: wp.array(dtype=real)
        k_angle: wp.array(dtype=real)
        bond_j: wp.array2d(dtype=wp.int32)
        bond_l0: wp.array2d(dtype=real)
        bond_n: wp.array(dtype=wp.int32)
        ang_ab: wp.array2d(dtype=wp.int32)
        ang_c0: wp.array2d(dtype=real)
        ang_n: wp.array(dtype=wp.int32)
        ymod: wp.array(dtype=real)
        hscale: wp.array(dtype=real)
        active: wp.array(dtype=wp.int32)

    @wp.struct
    class AngleIncidence:
        """The angle springs as their end particles see them (ELL rows, built once with the
        network: ``warpfilm.gel.Gel.angle_incidence``): particle p is an end of ``inc_n[p]``
        angles, the t-th at vertex ``inc_i[p, t]`` with other end ``inc_o[p, t]`` and rest cosine
        ``inc_c0[p, t]``, each row sorted by (vertex, other end); the rows are slot-major on a
        CUDA device (``warpfilm.terms.gel.slot_rows``)."""

        inc_n: wp.array(dtype=wp.int32)
        inc_i: wp.array2d(dtype=wp.int32)
        inc_o: wp.array2d(dtype=wp.int32)
        inc_c0: wp.array2d(dtype=real)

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

    @wp.func
    def harmonic_mean(a: real, b: real) -> real:
        """The harmonic mean of two particles' modulus factors: the stiffness factor of a bond
        or an excluded-volume pair between them."""
        return real(2.0) * a * b / (a + b)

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
        hscale: wp.array(dtype=real),
        x: wp.array(dtype=vec),
        bond_j: wp.array2d(dtype=wp.int32),
        bond_l0: wp.array2d(dtype=real),
        bond_n: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """Every neighbour within ``cutoff`` becomes a bond with its current length as rest length;
        in a graded network (``hscale`` not empty) within ``cutoff``·(sᵢ + sⱼ)/2 (symmetric, so
        both rows hold it)."""
        i = wp.tid()
        xi = x[i]
        graded = hscale.shape[0] > 0
        si = real(1.0)
        reach = cutoff
        if graded:
            si = hscale[i]
            reach = real(1.6) * cutoff * si
        kmax = bond_j.shape[1]
        nb = int(0)
        query = wp.hash_grid_query(grid, xi, reach)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            if j != i:
                dist = wp.length(x[j] - xi)
                cut = cutoff
                if graded:
                    cut = real(0.5) * cutoff * (si + hscale[j])
                if dist < cut:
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
        hscale: wp.array(dtype=real),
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
        ``ang_ab.shape[1]`` such pairs in bond order are kept. In a graded network (``hscale`` not
        empty) the cut-off is the vertex's ``cutoff3``·sᵢ."""
        i = wp.tid()
        amax = ang_ab.shape[1]
        na = int(0)
        xi = x[i]
        nb = bond_n[i]
        c3 = cutoff3
        if hscale.shape[0] > 0:
            c3 = cutoff3 * hscale[i]
        for b1 in range(nb):
            if bond_l0[i, b1] < c3:
                for b2 in range(b1 + 1, nb):
                    if bond_l0[i, b2] < c3 and na < amax:
                        z0 = bond_angle(x[bond_j[i, b1]] - xi, x[bond_j[i, b2]] - xi)
                        if z0 <= max_angle:
                            ang_ab[i, na] = b1 * ANG_PACK + b2
                            ang_c0[i, na] = wp.cos(z0)
                            na += 1
        ang_n[i] = na

    # -- the graded network's build (docs/model.md §5 Decision "A graded network")
    @wp.func
    def field_scale(x: vec, centre: vec, fine_radius: real, fine_height: real, slope: real, smax: real) -> real:
        """s = h/a₀ of the spacing field at x: 1 within ``fine_radius`` of ``centre``, then
        1 + ``slope``·(r − R_f) (slope = (q − 1)/a₀ [1/µm]), at most ``smax``; with
        ``fine_height`` H > 0 (the lens) r − R_f is H(√(ρ²/R_f² + z²/H²) − 1)
        (``warpfilm.grading.FineRegion.scale``)."""
        d = x - centre
        e = wp.length(d) - fine_radius
        if fine_height > real(0.0):
            e = fine_height * (wp.sqrt((d[0] * d[0] + d[1] * d[1]) / (fine_radius * fine_radius)
                                       + d[2] * d[2] / (fine_height * fine_height)) - real(1.0))
        return wp.min(smax, real(1.0) + slope * wp.max(e, real(0.0)))

    @wp.kernel
    def pack_relax_graded(
        grids: wp.array(dtype=wp.uint64),
        d0: real,
        centre: vec,
        fine_radius: real,
        fine_height: real,
        slope: real,
        smax: real,
        lo: vec,
        hi: vec,
        x: wp.array(dtype=vec),
        x_out: wp.array(dtype=vec),
    ):
        """``pack_relax`` with the local diameter of the spacing field: pair diameter
        d0·(sᵢ + sⱼ)/2, move capped at d0·sᵢ/4. ``grids[l]`` holds every particle in cells of
        d0·2^l; a particle of scale s queries level floor(log2 s), so its reach spans 1–2.3
        cells whatever s (one grid of d0 cells made a coarse particle visit ~10⁴ cells). The
        reach is the largest pair diameter possible: s is Lipschitz (|sⱼ − sᵢ| ≤ slope·r), so
        r < d0(sᵢ + sⱼ)/2 needs r < d0 sᵢ/(1 − d0·slope/2) — 1.105 d0 sᵢ at the default ratio."""
        i = wp.tid()
        xi = x[i]
        si = field_scale(xi, centre, fine_radius, fine_height, slope, smax)
        dx = vec(real(0.0), real(0.0), real(0.0))
        level = wp.min(int(wp.floor(wp.log2(si))), grids.shape[0] - 1)
        reach = d0 * si / wp.max(real(0.5), real(1.0) - real(0.5) * d0 * slope)
        query = wp.hash_grid_query(grids[wp.max(level, 0)], xi, reach)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            if j != i:
                r = xi - x[j]
                dist = wp.length(r)
                dij = real(0.5) * d0 * (si + field_scale(x[j], centre, fine_radius, fine_height, slope, smax))
                if dist < dij and dist > real(1.0e-9):
                    dx += r * (real(0.5) * (dij - dist) / dist)
        ld = wp.length(dx)
        cap = real(0.25) * d0 * si
        if ld > cap:
            dx = dx * (cap / ld)
        y = xi + dx
        x_out[i] = vec(wp.clamp(y[0], lo[0], hi[0]), wp.clamp(y[1], lo[1], hi[1]), wp.clamp(y[2], lo[2], hi[2]))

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
            t = wp.atomic_add(fill, j, 1)
            inc.inc_i[j, t] = i
            inc.inc_o[j, t] = k
            inc.inc_c0[j, t] = c0
            t = wp.atomic_add(fill, k, 1)
            inc.inc_i[k, t] = i
            inc.inc_o[k, t] = j
            inc.inc_c0[k, t] = c0

    @wp.kernel
    def incidence_sort(inc: AngleIncidence):
        """Per particle: sort its row by (vertex, other end), so the sums have one order."""
        p = wp.tid()
        n = inc.inc_n[p]
        for t in range(1, n):
            vi = inc.inc_i[p, t]
            vo = inc.inc_o[p, t]
            vc = inc.inc_c0[p, t]
            s = t
            while s > 0:
                pi = inc.inc_i[p, s - 1]
                po = inc.inc_o[p, s - 1]
                if pi < vi or (pi == vi and po < vo):
                    break
                inc.inc_i[p, s] = pi
                inc.inc_o[p, s] = po
                inc.inc_c0[p, s] = inc.inc_c0[p, s - 1]
                s -= 1
            inc.inc_i[p, s] = vi
            inc.inc_o[p, s] = vo
            inc.inc_c0[p, s] = vc

    class K:
        pass

    k = K()
    for name in (
        "GelNetwork", "AngleIncidence", "particle_world", "net_world", "harmonic_mean", "pack_relax", "build_bonds",
        "bond_angle", "build_angles", "incidence_count", "incidence_fill", "incidence_sort", "field_scale",
        "pack_relax_graded",
    ):
        setattr(k, name, locals()[name])
    return k
