"""Cell–cell hard-core/soft-shell Hertz contact, MODEL.md eqs. (1)–(2).

Arrays are capacity-sized; ``count[0]`` is the live cell count on the device, threads with
``tid >= count[0]`` exit at once. Forces [pN] and moments [pN·µm] are accumulated per pair
with atomics (each unordered pair is visited once, by the lower slot index).
"""

import functools
import math

import warp as wp

from .geometry import geometry


@functools.cache
def contact_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat

    @wp.func
    def line_law(delta: real, m: real, e0: real, ec: real, delta_c: real):
        """Line-contact variant of (1) for near-parallel cells (MODEL.md §3, accuracy study):
        F = π/4 E₀ m δ with contact length m, continued past δ_c with E_c like (1). Returns
        (U, |F|, dF/dδ); U = π/8 E₀ m δ² (+ the matching continuation)."""
        q = real(0.25 * math.pi) * m
        u = real(0.5) * q * e0 * delta * delta
        fm = q * e0 * delta
        k = q * e0
        if delta > delta_c:
            dd = delta - delta_c
            u = real(0.5) * q * e0 * delta_c * delta_c + q * e0 * delta_c * dd + real(0.5) * q * ec * dd * dd
            fm = q * (e0 * delta_c + ec * dd)
            k = q * ec
        return u, fm, k

    @wp.func
    def cell_pair(
        xi: vec, ni: vec, hi: real, idi: int,
        xj: vec, nj: vec, hj: real, idj: int,
        radius: real, sqrt_r: real, e0: real, ec: real, delta_c: real, par_tol: real, line: real,
    ):
        """One pair: returns ``(U, F_i, M_i, M_j, delta, k, e, r_i, r_j, k_rot)``; F_j = −F_i
        (eqs. 1–2); k = dF/dδ [pN/µm], e the unit normal i→j, r_i, r_j the moment arms [µm],
        k_rot = |F|·arm_rate [pN·µm/rad], the torque stiffness of the near-parallel blend.
        ``line`` = 1 blends in the line-contact law for |n̂_i × n̂_j| below ``par_tol`` (fully
        line below par_tol/2, point above par_tol; m = overlap of the two segments along the
        mean axis; a pair with m = 0 stays a point contact); 0 = point contact everywhere."""
        tie = real(1.0)
        if idi > idj:
            tie = real(-1.0)
        dist, e, s_arm, t_arm, arm_rate = g.segment_contact(xi, ni, hi, xj, nj, hj, par_tol, tie)
        delta = real(2.0) * radius - dist
        u, fm, k = g.hertz(delta, sqrt_r, e0, ec, delta_c)
        if line > real(0.0) and delta > real(0.0):
            sin_t = wp.length(wp.cross(ni, nj))
            if sin_t < par_tol:
                sg = real(1.0)
                if wp.dot(ni, nj) < real(0.0):
                    sg = real(-1.0)
                ax = wp.normalize(ni + nj * sg)
                ci = wp.dot(xi, ax)
                cj = wp.dot(xj, ax)
                hj_ax = hj * wp.abs(wp.dot(nj, ax))
                hi_ax = hi * wp.abs(wp.dot(ni, ax))
                m = wp.min(ci + hi_ax, cj + hj_ax) - wp.max(ci - hi_ax, cj - hj_ax)
                if m > real(0.0):
                    w = line * (real(1.0) - g.smoothstep(real(0.5) * par_tol, par_tol, sin_t))
                    ul, fl, kl = line_law(delta, m, e0, ec, delta_c)
                    u = w * ul + (real(1.0) - w) * u
                    fm = w * fl + (real(1.0) - w) * fm
                    k = w * kl + (real(1.0) - w) * k
        fi = e * (-fm)  # pushes i away from j
        ri = ni * s_arm
        rj = nj * t_arm
        mi = wp.cross(ri, fi)
        mj = wp.cross(rj, -fi)
        return u, fi, mi, mj, delta, k, e, ri, rj, fm * arm_rate

    @wp.kernel
    def cell_contact(
        # Model:
        inv_width: real,
        dims: wp.vec3i,
        cl_start: wp.array(dtype=wp.int32),
        cl_end: wp.array(dtype=wp.int32),
        cl_order: wp.array(dtype=wp.int32),
        search_radius: real,
        radius: real,
        e0: real,
        ec: real,
        delta_c: real,
        par_tol: real,
        line: real,
        stiff_dt: real,
        k_floor: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        cell_id: wp.array(dtype=wp.int32),
        # Out:
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
        max_overlap: wp.array(dtype=real),
    ):
        """Cell-list pair loop (``terms.CellList``). ``energy`` (capacity,) may be empty (shape 0) to skip it;
        each cell gets half of each pair energy [pN·µm]. ``max_overlap[0]`` ← max δ [µm].
        With ``stiff_dt`` = Δt > 0 each cell's own contact stiffness Δt·max(k, k_floor) g gᵀ
        is added to its implicit blocks ``jac_*`` (linearly implicit step; the floor keeps the
        hardening Hertz law, k(0) = 0, from overshooting; docs/numerics.md)."""
        i = wp.tid()
        if i >= count[0]:
            return
        xi = x[i]
        ni = n[i]
        hi = real(0.5) * length[i]
        sqrt_r = wp.sqrt(radius)
        two_r = real(2.0) * radius
        fi_sum = vec(real(0.0), real(0.0), real(0.0))
        mi_sum = vec(real(0.0), real(0.0), real(0.0))
        ui_sum = real(0.0)
        dmax = real(0.0)
        ju = mat()
        juw = mat()
        jw = mat()
        nlive = count[0]
        cells, ncells = g.cl_cells(xi, search_radius, inv_width, dims)
        for t in range(ncells):
            c = cells[t]
            q = cl_start[c]
            q_end = cl_end[c]
            while q < q_end:
                j = cl_order[q]
                q += 1
                if j <= i or j >= nlive:
                    continue
                hj = real(0.5) * length[j]
                xj = x[j]
                if wp.length(xj - xi) >= hi + hj + two_r:
                    continue
                u, fij, mi, mj, delta, kc, e, ri, rj, krot = cell_pair(
                    xi, ni, hi, cell_id[i], xj, n[j], hj, cell_id[j],
                    radius, sqrt_r, e0, ec, delta_c, par_tol, line,
                )
                if delta > real(0.0):
                    fi_sum += fij
                    mi_sum += mi
                    ui_sum += u
                    dmax = wp.max(dmax, delta)
                    wp.atomic_add(f, j, -fij)
                    wp.atomic_add(m, j, mj)
                    if energy.shape[0] > 0:
                        wp.atomic_add(energy, j, real(0.5) * u)
                    if stiff_dt > real(0.0):
                        kdt = wp.max(kc, k_floor) * stiff_dt
                        ju, juw, jw = g.add_rank1(ju, juw, jw, kdt, e, ri)
                        eye = wp.identity(n=3, dtype=real)
                        jw += (eye - wp.outer(ni, ni)) * (krot * stiff_dt)
                        z = mat()
                        bu, buw, bw = g.add_rank1(z, z, z, kdt, e, rj)
                        nj = n[j]
                        bw += (eye - wp.outer(nj, nj)) * (krot * stiff_dt)
                        wp.atomic_add(jac_uu, j, bu)
                        wp.atomic_add(jac_uw, j, buw)
                        wp.atomic_add(jac_ww, j, bw)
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

    @wp.kernel
    def cell_virial(
        # Model:
        inv_width: real,
        dims: wp.vec3i,
        cl_start: wp.array(dtype=wp.int32),
        cl_end: wp.array(dtype=wp.int32),
        cl_order: wp.array(dtype=wp.int32),
        search_radius: real,
        radius: real,
        e0: real,
        ec: real,
        delta_c: real,
        par_tol: real,
        line: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        cell_id: wp.array(dtype=wp.int32),
        # Out:
        w: wp.array(dtype=mat),
    ):
        """Per-cell contact virial of (18), W_i = Σ_j r_ij ⊗ F_ij [pN·µm]: r_ij from the centre of
        i to the contact point (midway through the overlap), F_ij the force on i. Adds into
        ``w`` (capacity,) mat33; σ_i = W_i / V_i. Σ_i W_i is the global pair virial."""
        i = wp.tid()
        if i >= count[0]:
            return
        xi = x[i]
        ni = n[i]
        hi = real(0.5) * length[i]
        sqrt_r = wp.sqrt(radius)
        two_r = real(2.0) * radius
        acc = mat()
        nlive = count[0]
        cells, ncells = g.cl_cells(xi, search_radius, inv_width, dims)
        for t in range(ncells):
            c = cells[t]
            q = cl_start[c]
            q_end = cl_end[c]
            while q < q_end:
                j = cl_order[q]
                q += 1
                if j == i or j >= nlive:
                    continue
                hj = real(0.5) * length[j]
                xj = x[j]
                if wp.length(xj - xi) >= hi + hj + two_r:
                    continue
                u, fij, mi, mj, delta, kc, e, ri, rj, krot = cell_pair(
                    xi, ni, hi, cell_id[i], xj, n[j], hj, cell_id[j],
                    radius, sqrt_r, e0, ec, delta_c, par_tol, line,
                )
                if delta > real(0.0):
                    acc += wp.outer(ri + e * (radius - real(0.5) * delta), fij)
        w[i] = w[i] + acc

    @wp.kernel
    def cell_contact_batch(
        # Model:
        radius: real,
        e0: real,
        ec: real,
        delta_c: real,
        par_tol: real,
        line: real,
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
        sqrt_r = wp.sqrt(radius)
        for j in range(i + 1, ncell):
            u, fij, mi, mj, delta, kc, e, ri, rj, krot = cell_pair(
                x[b, i], n[b, i], real(0.5) * length[b, i], i,
                x[b, j], n[b, j], real(0.5) * length[b, j], j,
                radius, sqrt_r, e0, ec, delta_c, par_tol, line,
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
    k.cell_pair = cell_pair
    k.line_law = line_law
    k.cell_contact = cell_contact
    k.cell_contact_batch = cell_contact_batch
    k.cell_virial = cell_virial
    return k
