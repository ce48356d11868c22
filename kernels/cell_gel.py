"""Cell–gel contact, docs/model.md eqs. (3)–(6): Hertz repulsion with R_eq and the hard core,
and the JKR-type adhesion, between a cell's centre line and a gel particle.

The pair law is ``cell_gel_pair`` (binding ``CellGelParams``, one per world). The step runs it
twice, without atomics: the cells' side parallel over (cell, covering gel cell) into
``CellGelPartials`` (``cell_gel``) summed per cell in one order (``cell_gel_reduce``), and the
particles' side gathered by each gel particle over a cell list of the cell centres
(``cell_gel_clear``, ``cell_gel_mark``, ``cell_gel_particles``). ``pair_walk`` compiles the
one-thread-per-cell loop as the reference forces (``cell_gel_serial``) and as the cell–gel part
of the virial (``cell_gel_virial``); ``cell_gel_batch`` is the evaluation API's brute force.
A particle's world is ``gel_network``'s ``particle_world``.
"""
import functools
import math

import warp as wp

from .gel_network import gel_network_kernels
from .geometry import geometry


@functools.cache
def cell_gel_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    particle_world = gel_network_kernels(real).particle_world
    # π/2 in Python's double: ``real(0.5 * math.pi)`` in the kernel multiplied float32 literals
    # (float32 π/2 in float64 runs, issue 27; kernels/contact.py ``quarter_pi``)
    half_pi = 0.5 * math.pi

    @wp.struct
    class CellGelParams:
        """The binding of the cell–gel term (``warpfilm.terms.gel.CellGel.bind``): ``radius`` R and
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
            u = u - real(half_pi) * gamma_cg * r_eq * delta * delta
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
        active: wp.array(dtype=wp.int32),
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
        cells: its world's grid of the cells' list, its world's live slots. Only particles that
        step (j < ``active[0]``, ``GelNetwork.active``) gather: held gel feels nothing."""
        j = wp.tid()
        if j >= active[0]:
            return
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

    class K:
        pass

    k = K()
    for name in (
        "CellGelParams", "cell_gel_pair", "cell_gel_serial", "CellGelPartials", "cell_gel", "cell_gel_clear",
        "cell_gel_mark", "cell_gel_particles", "cell_gel_reduce", "cell_gel_virial", "cell_gel_batch",
    ):
        setattr(k, name, locals()[name])
    return k
