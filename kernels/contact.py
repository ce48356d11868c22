"""Cell–cell hard-core/soft-shell Hertz contact, docs/model.md eqs. (1)–(2).

Arrays are capacity-sized per world (``geometry.world_slot``); ``count[w]`` is world w's live
cell count on the device, threads of dead slots exit at once. Forces [pN] and moments [pN·µm] are accumulated per pair
with atomics (each unordered pair is visited once, by the lower slot index).
"""

import functools
import math

import warp as wp

from .geometry import ARM_RATE, geometry


@functools.cache
def contact_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    # π/4 computed here, in Python's double: inside a kernel ``0.25 * math.pi`` is a product of
    # two float literals, which Warp types as float32, so ``real(0.25 * math.pi)`` was π/4
    # rounded to float32 even when real = float64 (issue 27); ``real(<a Python float>)`` of a
    # closure constant is emitted in ``real`` exactly
    quarter_pi = 0.25 * math.pi

    @wp.func
    def line_law(delta: real, m: real, e0: real, ec: real, delta_c: real):
        """Line-contact variant of (1) for near-parallel cells (docs/model.md §3, accuracy study):
        F = π/4 E₀ m δ with contact length m, continued past δ_c with E_c like (1). Returns
        (U, |F|, dF/dδ); U = π/8 E₀ m δ² (+ the matching continuation)."""
        q = real(quarter_pi) * m
        u = real(0.5) * q * e0 * delta * delta
        fm = q * e0 * delta
        k = q * e0
        if delta > delta_c:
            dd = delta - delta_c
            u = real(0.5) * q * e0 * delta_c * delta_c + q * e0 * delta_c * dd + real(0.5) * q * ec * dd * dd
            fm = q * (e0 * delta_c + ec * dd)
            k = q * ec
        return u, fm, k

    @wp.struct
    class CellContactParams:
        """The binding of the cell–cell term (``warpfilm.terms.contact.CellContact.bind``): field names
        are the parameter names. ``radius`` R [µm], ``shell_modulus`` E₀ and ``core_modulus``
        E_c [Pa], ``core_overlap`` δ_c = R − R_c [µm], ``parallel_tolerance`` [1],
        ``line_contact`` 1 for the line law of near-parallel pairs (``contact_law``), else 0;
        ``search_radius`` [µm] of the cell-list query; ``k_floor`` [pN/µm] stiffness floor of
        the implicit blocks."""

        radius: real
        shell_modulus: real
        core_modulus: real
        core_overlap: real
        parallel_tolerance: real
        line_contact: real
        search_radius: real
        k_floor: real

    @wp.struct
    class PairList:
        """The contact walk's pair list for the globally implicit step (``numerics.scheme =
        "global"``, docs/numerics.md §Global scheme), capacity-sized with its count on the device:
        pair p couples slots ``ij[p]`` = (i, j) by the stiffness Δt·k (``k`` [pN·µm⁻¹·s]) along
        the unit normal ``e`` (i → j) with ``ai`` = r_i × ê, ``aj`` = r_j × ê [µm] (G = (g_i, −g_j),
        g = (ê, r × ê), the pair's block of Δt K is Δt k G Gᵀ), and the near-parallel torque
        stiffness Δt·k_rot (``kr`` [pN·µm·s]) on the relative rotation (P_i ω_i − P_j ω_j),
        P = I − n̂n̂ᵀ. ``count[0]`` pairs were found; beyond the capacity a pair is not stored
        and enters its cells' own blocks twice (the block scheme's factor 2: stable, coupling
        lagged), and the host reports and grows the list. All arrays shape 0: no pair list
        (block scheme)."""

        ij: wp.array(dtype=wp.vec2i)
        k: wp.array(dtype=real)
        e: wp.array(dtype=vec)
        ai: wp.array(dtype=vec)
        aj: wp.array(dtype=vec)
        kr: wp.array(dtype=real)
        count: wp.array(dtype=wp.int32)

    @wp.func
    def magnitude_law(delta: real, m: real, sqrt_r: real, p: CellContactParams):
        """(U, |F|, dF/dδ) of a contact of overlap δ: Hertz (1), or the line law of length m
        when ``p.line_contact`` is on and m > 0."""
        u, fm, k = g.hertz(delta, sqrt_r, p.shell_modulus, p.core_modulus, p.core_overlap)
        if p.line_contact > real(0.0) and m > real(0.0) and delta > real(0.0):
            u, fm, k = line_law(delta, m, p.shell_modulus, p.core_modulus, p.core_overlap)
        return u, fm, k

    @wp.func
    def cell_pair(
        xi: vec, ni: vec, hi: real, idi: int,
        xj: vec, nj: vec, hj: real, idj: int,
        p: CellContactParams, sqrt_r: real,
    ):
        """One pair: returns ``(U, F_i, M_i, M_j, delta, k, e, r_i, r_j, k_rot, W_i, W_j)``;
        F_j = −F_i. ``delta`` the overlap of the exact closest points [µm] (> 0: in contact),
        k = dF/dδ [pN/µm], e the unit normal i→j, r_i, r_j the moment arms and k_rot [pN·µm/rad]
        the torque stiffness that the implicit blocks use (``segment_contact``); W_i, W_j each
        cell's part of the virial (18) [pN·µm] (W_i + W_j = (x_j − x_i) ⊗ F_i).

        The energy (docs/model.md §3, near-parallel contacts) is
        U = w U_pt + (1 − w) U_mid, w = smoothstep(tol/2, tol, |n̂_i × n̂_j|): U_pt = U(δ) of
        eq. (1) at the exact closest points, U_mid the same law at δ_mid = 2R − |P_j − P_i|,
        P the overlap midpoints of ``overlap_midpoints`` (the contact point of parallel rods,
        continuous under tilt). Forces and moments are the exact negative gradient of U: the
        point part acts at the closest points; the mid part differentiates δ_mid through the
        midpoints' dependence on (c, f, b); the blend adds the couple
        ±(U_pt − U_mid) w′ (n̂_i·n̂_j) k̂, k̂ = n̂_i × n̂_j / |n̂_i × n̂_j|. U depends only on the
        relative configuration, so linear and angular momentum are conserved exactly
        (M_i + M_j + (x_i − x_j) × F_i = 0). Outside the band (w = 1) this is the point contact
        of eqs. (1)–(2). ``p.line_contact`` = 1 uses the line law for U_mid where the two
        segments overlap along the mean axis (m > 0); its forces and moments are the exact
        gradient too: the line law is linear in m, and ∂U/∂m = U/m enters through m's dependence
        on the centres (along the mean axis) and on the orientations (the axis and the projected
        half-lengths h|n̂·â|)."""
        par_tol = p.parallel_tolerance
        radius = p.radius
        tie = real(1.0)
        if idi > idj:
            tie = real(-1.0)
        zero = vec(real(0.0), real(0.0), real(0.0))
        dist, e, s, t = g.segment_closest(xi, ni, hi, xj, nj, hj, tie)
        delta = real(2.0) * radius - dist
        cr = wp.cross(ni, nj)
        sin_t = wp.length(cr)
        w = g.smoothstep(real(0.5) * par_tol, par_tol, sin_t)
        u = real(0.0)
        k = real(0.0)
        fi = zero
        mi = zero
        mj = zero
        wi = mat()
        wj = mat()
        ri = ni * s
        rj = nj * t
        krot = real(0.0)
        if delta > real(0.0):
            u_pt, fm_pt, k_pt = g.hertz(delta, sqrt_r, p.shell_modulus, p.core_modulus, p.core_overlap)
            if w > real(0.0):
                fpt = e * (-fm_pt)  # pushes i away from j
                u = w * u_pt
                k = w * k_pt
                fi = fpt * w
                mi = wp.cross(ri, fpt) * w
                mj = wp.cross(rj, -fpt) * w
                a = e * (radius - real(0.5) * delta)
                wi = wp.outer(ri + a, fpt) * w
                wj = wp.outer(rj - a, -fpt) * w
            r = xi - xj
            b = wp.dot(ni, nj)
            s_mid, t_mid, ds, dt = g.overlap_midpoints(wp.dot(ni, r), wp.dot(nj, r), b, hi, hj)
            if w < real(1.0):
                dvec = nj * t_mid - (r + ni * s_mid)  # P_j − P_i
                dm = wp.length(dvec)
                um = e
                if dm > real(1.0e-9) * (real(1.0) + hi + hj):
                    um = dvec / dm
                delta_m = real(2.0) * radius - dm
                u_m = real(0.0)
                if delta_m > real(0.0):
                    m_len = real(0.0)
                    gmx = zero  # ∂m/∂x_i (∂m/∂x_j = −∂m/∂x_i)
                    gmni = zero  # ∂m/∂n̂_i
                    gmnj = zero  # ∂m/∂n̂_j
                    if p.line_contact > real(0.0):
                        # m = overlap of the segments along the mean axis a = v/|v|, v = n̂_i ± n̂_j:
                        # centres at a·x, half-extents h |n̂·a| = h |v|/2 (unit directors)
                        sg = real(1.0)
                        if b < real(0.0):
                            sg = real(-1.0)
                        v = ni + nj * sg
                        vl = wp.length(v)
                        ax = v / vl
                        dc = wp.dot(r, ax)  # a·x_i − a·x_j
                        hi_ax = real(0.5) * hi * vl
                        hj_ax = real(0.5) * hj * vl
                        # m = top − bot; each end's slopes in (a·r, |v|)
                        top = dc + hi_ax
                        top_c = real(1.0)
                        top_v = real(0.5) * hi
                        if hj_ax < top:
                            top = hj_ax
                            top_c = real(0.0)
                            top_v = real(0.5) * hj
                        bot = dc - hi_ax
                        bot_c = real(1.0)
                        bot_v = real(-0.5) * hi
                        if -hj_ax > bot:
                            bot = -hj_ax
                            bot_c = real(0.0)
                            bot_v = real(-0.5) * hj
                        m_len = top - bot
                        gdc = top_c - bot_c  # ∂m/∂(a·r)
                        gvl = (top_v - bot_v) * sg / vl  # ∂m/∂|v| · ∂|v|/∂b, |v|² = 2 + 2 sg b
                        rp = (r - ax * dc) / vl  # ∂(a·r)/∂n̂_i (sg × that for n̂_j)
                        gmx = ax * gdc
                        gmni = rp * gdc + nj * gvl
                        gmnj = rp * (gdc * sg) + ni * gvl
                    u_m, fm_m, k_m = magnitude_law(delta_m, m_len, sqrt_r, p)
                    # ∂d_mid = u·(∂P_j − ∂P_i), P_i = x_i + s n̂_i, P_j = x_j + t n̂_j, (s, t)(c, f, b)
                    gq = ds * (-wp.dot(um, ni)) + dt * wp.dot(um, nj)  # ∂d/∂(c, f, b) through (s, t)
                    gx = -um + ni * gq[0] + nj * gq[1]  # ∂d/∂x_i
                    gni = um * (-s_mid) + r * gq[0] + nj * gq[2]  # ∂d/∂n̂_i
                    gnj = um * t_mid + r * gq[1] + ni * gq[2]  # ∂d/∂n̂_j
                    om = real(1.0) - w
                    fmid = gx * fm_m  # −∂U/∂x_i = |F| ∂d/∂x_i
                    u += om * u_m
                    k += om * k_m
                    mi += wp.cross(ni, gni) * (fm_m * om)
                    mj += wp.cross(nj, gnj) * (fm_m * om)
                    if p.line_contact > real(0.0) and m_len > real(0.0):
                        # the line law is linear in m: ∂U/∂m = U/m, through m's dependence on the
                        # two cells' positions and orientations
                        dudm = u_m / m_len
                        fmid -= gmx * dudm
                        mi -= wp.cross(ni, gmni) * (dudm * om)
                        mj -= wp.cross(nj, gmnj) * (dudm * om)
                    fi += fmid * om
                    a = um * (radius - real(0.5) * delta_m)
                    wi += wp.outer(ni * s_mid + a, fmid) * om
                    wj += wp.outer(nj * t_mid - a, -fmid) * om
                if w > real(0.0):
                    # the blend weight's own gradient: a couple, ∂σ/∂n̂_i = n̂_j × k̂
                    cpl = cr * ((u_pt - u_m) * g.smoothstep_slope(real(0.5) * par_tol, par_tol, sin_t) * b / sin_t)
                    mi += cpl
                    mj -= cpl
            # arms and torque stiffness of the implicit blocks
            ri = ni * (w * s + (real(1.0) - w) * s_mid)
            rj = nj * (w * t + (real(1.0) - w) * t_mid)
            if sin_t < real(2.0) * par_tol:
                krot = fm_pt * (real(ARM_RATE) / par_tol) * (wp.abs(s - s_mid) + wp.abs(t - t_mid))
        return u, fi, mi, mj, delta, k, e, ri, rj, krot, wi, wj

    def pair_walk(virial: bool):
        """The cell-list pair loop, compiled in two modes from this one body (``wp.static``),
        each unordered pair once, by the lower slot: forces (``w`` unused) or the per-cell
        virial (only ``w`` written, both cells' parts)."""

        def walk(
            # Model (one per world):
            params: wp.array(dtype=CellContactParams),
            grid: g.CellGrid,
            stiff_dt: real,
            # State in:
            count: wp.array(dtype=wp.int32),
            x: wp.array(dtype=vec),
            n: wp.array(dtype=vec),
            length: wp.array(dtype=real),
            cell_id: wp.array(dtype=wp.int32),
            # Out (forces):
            f: wp.array(dtype=vec),
            m: wp.array(dtype=vec),
            jac_uu: wp.array(dtype=mat),
            jac_uw: wp.array(dtype=mat),
            jac_ww: wp.array(dtype=mat),
            energy: wp.array(dtype=real),
            max_overlap: wp.array(dtype=real),
            pairs: PairList,
            # Out (virial):
            w: wp.array(dtype=mat),
        ):
            i = wp.tid()
            wld, base, live = g.world_slot(i, x.shape[0], count)
            if not live:
                return
            p = params[wld]
            xi = x[i]
            ni = n[i]
            hi = real(0.5) * length[i]
            radius = p.radius
            sqrt_r = wp.sqrt(radius)
            two_r = real(2.0) * radius
            fi_sum = vec(real(0.0), real(0.0), real(0.0))
            mi_sum = vec(real(0.0), real(0.0), real(0.0))
            ui_sum = real(0.0)
            dmax = real(0.0)
            ju = mat()
            juw = mat()
            jw = mat()
            acc = mat()
            nlive = base + count[wld]
            key0 = g.cl_world_offset(wld, grid.dims)
            cells, ncells = g.cl_cells(xi, p.search_radius, grid.inv_width, grid.dims)
            for t in range(ncells):
                c = key0 + cells[t]
                q = grid.start[c]
                q_end = grid.end[c]
                while q < q_end:
                    j = grid.order[q]
                    q += 1
                    if j <= i or j >= nlive:
                        continue
                    hj = real(0.5) * length[j]
                    xj = x[j]
                    if wp.length(xj - xi) >= hi + hj + two_r:
                        continue
                    u, fij, mi, mj, delta, kc, e, ri, rj, krot, wi, wj = cell_pair(
                        xi, ni, hi, cell_id[i], xj, n[j], hj, cell_id[j], p, sqrt_r
                    )
                    if delta > real(0.0):
                        if wp.static(virial):
                            acc += wi
                            wp.atomic_add(w, j, wj)
                        else:
                            fi_sum += fij
                            mi_sum += mi
                            ui_sum += u
                            dmax = wp.max(dmax, delta)
                            wp.atomic_add(f, j, -fij)
                            wp.atomic_add(m, j, mj)
                            if energy.shape[0] > 0:
                                wp.atomic_add(energy, j, real(0.5) * u)
                            if stiff_dt > real(0.0):
                                kdt = wp.max(kc, p.k_floor) * stiff_dt
                                krdt = krot * stiff_dt
                                if pairs.k.shape[0] > 0:
                                    slot = wp.atomic_add(pairs.count, 0, 1)
                                    if slot < pairs.k.shape[0]:
                                        pairs.ij[slot] = wp.vec2i(i, j)
                                        pairs.k[slot] = kdt
                                        pairs.e[slot] = e
                                        pairs.ai[slot] = wp.cross(ri, e)
                                        pairs.aj[slot] = wp.cross(rj, e)
                                        pairs.kr[slot] = krdt
                                    else:  # list full: this pair block-Jacobi (factor 2), counted
                                        kdt = real(2.0) * kdt
                                        krdt = real(2.0) * krdt
                                ju, juw, jw = g.add_rank1(ju, juw, jw, kdt, e, ri)
                                eye = wp.identity(n=3, dtype=real)
                                jw += (eye - wp.outer(ni, ni)) * krdt
                                z = mat()
                                bu, buw, bw = g.add_rank1(z, z, z, kdt, e, rj)
                                nj = n[j]
                                bw += (eye - wp.outer(nj, nj)) * krdt
                                wp.atomic_add(jac_uu, j, bu)
                                wp.atomic_add(jac_uw, j, buw)
                                wp.atomic_add(jac_ww, j, bw)
            if wp.static(virial):
                wp.atomic_add(w, i, acc)
            else:
                wp.atomic_add(f, i, fi_sum)
                wp.atomic_add(m, i, mi_sum)
                if stiff_dt > real(0.0):
                    wp.atomic_add(jac_uu, i, ju)
                    wp.atomic_add(jac_uw, i, juw)
                    wp.atomic_add(jac_ww, i, jw)
                if energy.shape[0] > 0:
                    wp.atomic_add(energy, i, real(0.5) * ui_sum)
                if dmax > real(0.0):
                    wp.atomic_max(max_overlap, 0, dmax)

        walk.__name__ = walk.__qualname__ = "cell_virial" if virial else "cell_contact"
        return wp.kernel(walk)

    #: forces: ``energy`` (capacity,) may be empty (shape 0) to skip it; each cell gets half of
    #: each pair energy [pN·µm]; ``max_overlap[0]`` ← max δ [µm]. With ``stiff_dt`` = Δt > 0 each
    #: cell's own contact stiffness Δt·max(k, k_floor) g gᵀ is added to its implicit blocks
    #: ``jac_*`` (linearly implicit step; the floor keeps the hardening Hertz law, k(0) = 0, from
    #: overshooting; docs/numerics.md). ``pairs`` (``PairList``, shape 0 for the block scheme):
    #: with ``stiff_dt`` > 0 every contact is also appended to it (globally implicit step).
    cell_contact = pair_walk(False)
    #: per-cell contact virial of (18), W_i = Σ_j r_ij ⊗ F_ij [pN·µm] added into ``w``: r_ij from
    #: the centre of i to the contact point (midway through the overlap; in the near-parallel
    #: band each part of the force at its own contact point, ``cell_pair``), F_ij the force on
    #: i; σ_i = W_i / V_i, and Σ_i W_i is the global pair virial Σ (x_j − x_i) ⊗ F_ij.
    cell_virial = pair_walk(True)

    @wp.kernel
    def cell_contact_batch(
        # Model:
        p: CellContactParams,
        # State in: (batch, cells) configurations
        x: wp.array2d(dtype=vec),
        n: wp.array2d(dtype=vec),
        length: wp.array2d(dtype=real),
        # Out:
        energy: wp.array2d(dtype=real),
        f: wp.array2d(dtype=vec),
        m: wp.array2d(dtype=vec),
    ):
        """Evaluation API: all pairs of each configuration by brute force, same pair law
        as ``cell_contact`` (each pair once, atomics). Slot index stands in for the
        persistent id. Outputs must be zeroed by the caller."""
        b, i = wp.tid()
        ncell = x.shape[1]
        sqrt_r = wp.sqrt(p.radius)
        for j in range(i + 1, ncell):
            u, fij, mi, mj, delta, kc, e, ri, rj, krot, wi, wj = cell_pair(
                x[b, i], n[b, i], real(0.5) * length[b, i], i,
                x[b, j], n[b, j], real(0.5) * length[b, j], j, p, sqrt_r
            )
            if delta > real(0.0):
                wp.atomic_add(f, b, i, fij)
                wp.atomic_add(m, b, i, mi)
                wp.atomic_add(energy, b, i, real(0.5) * u)
                wp.atomic_add(f, b, j, -fij)
                wp.atomic_add(m, b, j, mj)
                wp.atomic_add(energy, b, j, real(0.5) * u)

    class K:
        pass

    k = K()
    k.CellContactParams = CellContactParams
    k.PairList = PairList
    k.cell_pair = cell_pair
    k.line_law = line_law
    k.cell_contact = cell_contact
    k.cell_contact_batch = cell_contact_batch
    k.cell_virial = cell_virial
    return k
