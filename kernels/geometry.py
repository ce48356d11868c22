"""Geometry and contact-law helpers shared by all kernels (``@wp.func`` only).

Units: lengths µm, forces pN, energies pN·µm, moduli Pa (= pN/µm²).
"""

import functools

import warp as wp

#: torque stiffness bound of the near-parallel contact energy per unit force and unit arm jump
#: |s − s_mid| + |t − t_mid|, times ``numerics.parallel_tolerance`` (``segment_contact``): measured
#: largest 10.9 over tilts through the band of 40 random overlapping pairs (tests/test_contact.py)
ARM_RATE = 12.0


def vec_type(real):
    """The 3-vector type of a scalar type (``wp.vec3`` or ``wp.vec3d``)."""
    return wp.vec3d if real == wp.float64 else wp.vec3


def mat_type(real):
    """The 3×3 matrix type of a scalar type (``wp.mat33`` or ``wp.mat33d``)."""
    return wp.mat33d if real == wp.float64 else wp.mat33


@functools.cache
def geometry(real):
    """Build the geometry ``@wp.func`` set for scalar type ``real``; returns a namespace."""
    vec = vec_type(real)
    mat = mat_type(real)

    @wp.func
    def smoothstep(edge0: real, edge1: real, x: real) -> real:
        t = wp.clamp((x - edge0) / (edge1 - edge0), real(0.0), real(1.0))
        return t * t * (real(3.0) - real(2.0) * t)

    @wp.func
    def canonical_perp(d: vec) -> vec:
        """A unit vector ⟂ ``d``, identical for ``d`` and ``−d`` (head–tail symmetric)."""
        ax = wp.abs(d[0])
        ay = wp.abs(d[1])
        az = wp.abs(d[2])
        e = vec(real(1.0), real(0.0), real(0.0))
        if ay <= ax and ay <= az:
            e = vec(real(0.0), real(1.0), real(0.0))
        elif az <= ax and az <= ay:
            e = vec(real(0.0), real(0.0), real(1.0))
        p = wp.normalize(wp.cross(d, e))
        # fix the sign by the largest component so that p(d) == p(-d)
        big = p[0]
        if wp.abs(p[1]) > wp.abs(big):
            big = p[1]
        if wp.abs(p[2]) > wp.abs(big):
            big = p[2]
        if big < real(0.0):
            p = -p
        return p

    @wp.func
    def smoothstep_slope(edge0: real, edge1: real, x: real) -> real:
        """d smoothstep / dx."""
        t = wp.clamp((x - edge0) / (edge1 - edge0), real(0.0), real(1.0))
        return real(6.0) * t * (real(1.0) - t) / (edge1 - edge0)

    @wp.func
    def midpoint_one_sided(c: real, f: real, b: real, h1: real, h2: real):
        """Arc-length coordinates (s, t) of the midpoint of the axial overlap of two segments,
        seen from segment 1, and their derivatives with respect to (c, f, b) as vectors
        (∂/∂c, ∂/∂f, ∂/∂b). c = d₁·r, f = d₂·r, b = d₁·d₂, r = p₁ − p₂: the midpoint of the
        overlap of [−h₁, h₁] with the projection of segment 2, projected onto segment 2 and back
        (each step clamped to the segments). Piecewise linear in (c, f) and |b|."""
        z = vec(real(0.0), real(0.0), real(0.0))
        sg = real(1.0)
        if b < real(0.0):
            sg = real(-1.0)
        bh = wp.abs(b) * h2
        lo = -h1
        dlo = z
        if -c - bh > -h1:
            lo = -c - bh
            dlo = vec(real(-1.0), real(0.0), -sg * h2)
        hi = h1
        dhi = z
        if -c + bh < h1:
            hi = -c + bh
            dhi = vec(real(-1.0), real(0.0), sg * h2)
        s0 = real(0.5) * (lo + hi)
        ds0 = (dlo + dhi) * real(0.5)
        if s0 < -h1 or s0 > h1:
            s0 = wp.clamp(s0, -h1, h1)
            ds0 = z
        t = b * s0 + f
        dt = vec(b * ds0[0], b * ds0[1] + real(1.0), s0 + b * ds0[2])
        if t < -h2 or t > h2:
            t = wp.clamp(t, -h2, h2)
            dt = z
        s = b * t - c
        ds = vec(b * dt[0] - real(1.0), b * dt[1], t + b * dt[2])
        if s < -h1 or s > h1:
            s = wp.clamp(s, -h1, h1)
            ds = z
        return s, t, ds, dt

    @wp.func
    def overlap_midpoints(c: real, f: real, b: real, h1: real, h2: real):
        """The contact point of near-parallel rods (docs/model.md §3): the mean of
        ``midpoint_one_sided`` seen from either segment, so it does not depend on which cell is
        called 1. Returns (s, t, ∂s/∂(c, f, b), ∂t/∂(c, f, b)); see ``midpoint_one_sided``."""
        s1, t1, ds1, dt1 = midpoint_one_sided(c, f, b, h1, h2)
        # seen from segment 2: r' = −r, so c' = −f and f' = −c
        t2, s2, dt2, ds2 = midpoint_one_sided(-f, -c, b, h2, h1)
        ds = (ds1 + vec(-ds2[1], -ds2[0], ds2[2])) * real(0.5)
        dt = (dt1 + vec(-dt2[1], -dt2[0], dt2[2])) * real(0.5)
        return real(0.5) * (s1 + s2), real(0.5) * (t1 + t2), ds, dt

    @wp.func
    def segment_closest(p1: vec, d1: vec, h1: real, p2: vec, d2: vec, h2: real, tie: real):
        """Exact closest points of centre lines ``p1 + s d1`` (|s| ≤ h1) and ``p2 + t d2`` (|t| ≤ h2).

        ``d1, d2`` unit directors, ``h = L/2`` [µm]. Returns ``(dist, e, s, t)``: the minimum
        distance [µm], the unit vector from cell 1 to cell 2 along it and the arc-length
        coordinates of the closest points. Ericson's clamped solve in centred coordinates (no
        large absolute coordinates enter the difference) for every pair that is not exactly
        parallel; for nearly parallel rods (0 < |d1×d2|² ≤ 10⁻¹²) its numerator b f − c =
        −(d1 − b d2)·r is taken as −(d2 × (d1×d2))·r, which does not cancel, so the distance is
        the exact minimum there too (issue 27: the overlap midpoint used before is not). Exactly
        parallel rods (d1×d2 = 0): the one-sided overlap midpoint, an exact minimiser. Zero
        distance (crossing, collinear-overlapping or identical segments): the normal is ``d1×d2`` for crossing rods and a canonical
        perpendicular of ``d1`` otherwise, oriented by ``tie`` (+1 or −1, from the two cells'
        persistent ids), so it is deterministic and independent of array order."""
        r = p1 - p2
        b = wp.dot(d1, d2)
        c = wp.dot(d1, r)
        f = wp.dot(d2, r)
        cr = wp.cross(d1, d2)
        sin2 = wp.dot(cr, cr)
        tiny = real(1.0e-12)
        s = real(0.0)
        t = real(0.0)
        if sin2 > real(0.0):
            num = b * f - c
            if sin2 <= tiny:  # nearly parallel: d1 − b d2 = d2 × (d1 × d2), without the cancellation
                num = -wp.dot(wp.cross(d2, cr), r)
            s = wp.clamp(num / sin2, -h1, h1)
            t = b * s + f
            if t < -h2:
                t = -h2
                s = wp.clamp(b * t - c, -h1, h1)
            elif t > h2:
                t = h2
                s = wp.clamp(b * t - c, -h1, h1)
        else:
            s, t, ds, dt = midpoint_one_sided(c, f, b, h1, h2)
        dvec = d2 * t - (r + d1 * s)  # from P(s) (cell 1) to Q(t) (cell 2)
        dist = wp.length(dvec)
        e = vec(real(0.0), real(0.0), real(0.0))
        eps_len = real(1.0e-9) * (real(1.0) + h1 + h2)
        if dist > eps_len:
            e = dvec / dist
        elif sin2 > tiny:
            e = cr / wp.sqrt(sin2)
            if wp.dot(e, -r) < real(0.0):
                e = -e
        else:
            e = canonical_perp(d1) * tie
        return dist, e, s, t

    @wp.func
    def segment_contact(
        p1: vec, d1: vec, h1: real, p2: vec, d2: vec, h2: real, par_tol: real, tie: real
    ):
        """``segment_closest`` plus the moment arms of the implicit blocks: returns ``(dist, e,
        s_arm, t_arm, arm_rate)``. For near-parallel rods (|d1×d2| < ``par_tol``) the arms blend
        by the weight of the contact energy (smoothstep between tol/2 and tol, docs/model.md §3)
        to the overlap midpoints (``overlap_midpoints``), so they are continuous under tilt
        instead of jumping a rod length; the distance and normal stay exact. ``arm_rate``
        [µm/rad]: ``ARM_RATE``/par_tol × (|s − s_mid| + |t − t_mid|) for |d1×d2| < 2·par_tol (0
        beyond), a bound on the torque stiffness per unit force of the blended contact energy,
        which the implicit step needs (docs/numerics.md)."""
        dist, e, s, t = segment_closest(p1, d1, h1, p2, d2, h2, tie)
        r = p1 - p2
        b = wp.dot(d1, d2)
        s_mid, t_mid, ds, dt = overlap_midpoints(wp.dot(d1, r), wp.dot(d2, r), b, h1, h2)
        sin_t = wp.length(wp.cross(d1, d2))
        w = smoothstep(real(0.5) * par_tol, par_tol, sin_t)
        s_arm = w * s + (real(1.0) - w) * s_mid
        t_arm = w * t + (real(1.0) - w) * t_mid
        arm_rate = real(0.0)
        if sin_t < real(2.0) * par_tol:
            arm_rate = (real(ARM_RATE) / par_tol) * (wp.abs(s - s_mid) + wp.abs(t - t_mid))
        return dist, e, s_arm, t_arm, arm_rate

    @wp.func
    def hertz(delta: real, sqrt_r: real, e0: real, ec: real, delta_c: real):
        """Hard-core/soft-shell Hertz law, docs/model.md eq. (1).

        ``delta`` overlap [µm], ``sqrt_r`` = R^½ [µm^½], ``e0``/``ec`` shell/core moduli [Pa],
        ``delta_c`` = R − R_c [µm]. Returns ``(U, F, k)``: energy [pN·µm], repulsive force
        magnitude F = dU/dδ [pN] and stiffness k = dF/dδ [pN/µm]. U = E₀R^½δ^{5/2} for
        δ < δ_c, continued with matching value and slope plus E_c R^½ (δ−δ_c)^{5/2}.
        """
        u = real(0.0)
        fm = real(0.0)
        k = real(0.0)
        if delta > real(0.0):
            ds = wp.min(delta, delta_c)
            sq = wp.sqrt(ds)
            u = e0 * sqrt_r * ds * ds * sq
            fm = real(2.5) * e0 * sqrt_r * ds * sq
            k = real(3.75) * e0 * sqrt_r * sq
            if delta > delta_c:
                dh = delta - delta_c
                sqh = wp.sqrt(dh)
                u = u + fm * dh + ec * sqrt_r * dh * dh * sqh
                fm = fm + real(2.5) * ec * sqrt_r * dh * sqh
                k = real(3.75) * ec * sqrt_r * sqh
        return u, fm, k

    @wp.func
    def cross_matrix(a: vec) -> mat:
        """[a]×, the matrix with [a]× v = a × v."""
        return mat(
            real(0.0), -a[2], a[1],
            a[2], real(0.0), -a[0],
            -a[1], a[0], real(0.0),
        )

    @wp.func
    def rotate(n: vec, phi: vec) -> vec:
        """Rotate unit vector ``n`` by rotation vector ``phi`` (Rodrigues), renormalised."""
        ang = wp.length(phi)
        out = n
        if ang > real(0.0):
            k = phi / ang
            ca = wp.cos(ang)
            sa = wp.sin(ang)
            out = n * ca + wp.cross(k, n) * sa + k * (wp.dot(k, n) * (real(1.0) - ca))
        return wp.normalize(out)

    @wp.func
    def add_rank1(ju: mat, juw: mat, jw: mat, kdt: real, e: vec, r: vec):
        """Blocks of kdt·g gᵀ, g = (e, r × e): the own-stiffness of a spring of stiffness k
        along ``e`` acting at arm ``r`` (scaled by Δt for the linearly implicit step)."""
        q = wp.cross(r, e)
        return ju + wp.outer(e, e) * kdt, juw + wp.outer(e, q) * kdt, jw + wp.outer(q, q) * kdt

    # -- cell lists (warpfilm's spatial hash: cells of width w, coordinates floor(p/w) wrapped
    # into dims, as wp.HashGrid does; built by kernels.population cell_list_keys/ranges)
    @wp.func
    def cl_wrap(c: int, d: int) -> int:
        r = c % d
        if r < 0:
            r += d
        return r

    @wp.func
    def cl_span(lo: real, hi: real, inv: real, d: int):
        """First cell coordinate (unwrapped) and count of cells covering [lo, hi], at most d."""
        a = int(wp.floor(lo * inv))
        b = int(wp.floor(hi * inv))
        return a, wp.min(b - a + 1, d)

    cl_vec = wp.types.vector(length=27, dtype=wp.int32)

    @wp.func
    def cl_step(c: int, d: int) -> int:
        c += 1
        if c == d:
            c = 0
        return c

    @wp.func
    def cl_cells(p: vec, r: real, inv: real, dims: wp.vec3i):
        """The (at most 27) distinct cells covering the cube p ± r, for a cell width ≥ r:
        (linear indices, count). Wrapped coordinates stepped, not divided, per cell."""
        x0, nx = cl_span(p[0] - r, p[0] + r, inv, dims[0])
        y0, ny = cl_span(p[1] - r, p[1] + r, inv, dims[1])
        z0, nz = cl_span(p[2] - r, p[2] + r, inv, dims[2])
        nx = wp.min(nx, 3)
        ny = wp.min(ny, 3)
        nz = wp.min(nz, 3)
        cells = cl_vec()
        k = int(0)
        wz = cl_wrap(z0, dims[2])
        for a in range(nz):
            wy = cl_wrap(y0, dims[1])
            for b in range(ny):
                base = (wz * dims[1] + wy) * dims[0]
                wx = cl_wrap(x0, dims[0])
                for c in range(nx):
                    cells[k] = base + wx
                    k += 1
                    wx = cl_step(wx, dims[0])
                wy = cl_step(wy, dims[1])
            wz = cl_step(wz, dims[2])
        return cells, k

    @wp.func
    def cl_index(cx: int, cy: int, cz: int, dims: wp.vec3i) -> int:
        """Linear index of the (wrapped) cell (cx, cy, cz)."""
        return (cl_wrap(cz, dims[2]) * dims[1] + cl_wrap(cy, dims[1])) * dims[0] + cl_wrap(cx, dims[0])

    @wp.func
    def cl_point(p: vec, inv: real, dims: wp.vec3i) -> int:
        """Linear cell index of the point p."""
        return cl_index(int(wp.floor(p[0] * inv)), int(wp.floor(p[1] * inv)), int(wp.floor(p[2] * inv)), dims)

    # -- worlds (independent systems batched in one launch): world w owns the slots
    # [w·cap, (w+1)·cap) of every per-cell array, cap = slots / count.shape[0], and holds
    # count[w] live cells from the first of them; its cell-list keys are offset by w·ncell
    @wp.func
    def world_slot(i: int, slots: int, count: wp.array(dtype=wp.int32)):
        """(world, first slot of the world, live) of slot ``i`` of an array of ``slots``."""
        cap = slots // count.shape[0]
        w = i // cap
        base = w * cap
        return w, base, i - base < count[w]

    @wp.func
    def cl_world_offset(w: int, dims: wp.vec3i) -> int:
        """First key of world ``w`` in a cell list of ``dims`` cells per world."""
        return w * dims[0] * dims[1] * dims[2]

    @wp.struct
    class CellGrid:
        """A query of a cell list (``warpfilm.terms.base.CellList``): 1/cell width [1/µm], wrapped
        cell counts, and per cell the range [start, end) of its entries in ``order``."""

        inv_width: real
        dims: wp.vec3i
        start: wp.array(dtype=wp.int32)
        end: wp.array(dtype=wp.int32)
        order: wp.array(dtype=wp.int32)

    class G:
        pass

    g = G()
    g.CellGrid = CellGrid
    g.real, g.vec, g.mat = real, vec, mat
    g.smoothstep = smoothstep
    g.canonical_perp = canonical_perp
    g.segment_contact = segment_contact
    g.segment_closest = segment_closest
    g.overlap_midpoints = overlap_midpoints
    g.smoothstep_slope = smoothstep_slope
    g.hertz = hertz
    g.cross_matrix = cross_matrix
    g.rotate = rotate
    g.add_rank1 = add_rank1
    g.cl_cells, g.cl_point, g.cl_span, g.cl_index = cl_cells, cl_point, cl_span, cl_index
    g.world_slot, g.cl_world_offset = world_slot, cl_world_offset
    return g
