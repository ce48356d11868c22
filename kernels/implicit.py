"""The globally linearly implicit step of the cells (numerics.scheme = "global", docs/numerics.md
§Global scheme): the coupled system (M/Δt + C + Δt K) q⁺ = M/Δt q + F of all cells, with every
contact pair's coupling, solved by block-Jacobi-preconditioned conjugate gradients.

``GlobalSolveParams`` is the solve's binding; ``cg_init`` sets up the system and its
preconditioner (``block_solve``: the per-cell Schur solve), ``cg_pair_apply`` (``pair_apply``)
applies the pairs' off-diagonal blocks from the contact walk's ``PairList`` (``contact``),
``cg_precondition``, ``cg_direction`` and ``cg_update`` are the iteration (each returning at once
once ``converged``), ``cg_finish`` the statistics. ``integrate`` (``integrator``, whose
``IntegratorParams`` these kernels read) takes the solution.
"""

import functools
import math

import warp as wp

from .contact import contact_kernels
from .geometry import geometry
from .integrator import integrator_kernels


@functools.cache
def implicit_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    PairList = contact_kernels(real).PairList
    IntegratorParams = integrator_kernels(real).IntegratorParams
    pi = math.pi
    sphere_k = 4.0 / 3.0 * math.pi

    # -- the globally linearly implicit step (numerics.scheme = "global", docs/numerics.md)
    @wp.struct
    class GlobalSolveParams:
        """The binding of the coupled solve (``warpfilm.solver.Solver.bind_global``):
        ``cg_tolerance`` [1] (converged when ‖r‖_{D⁻¹} ≤ tol ‖b‖_{D⁻¹}), ``cg_iterations`` the cap."""

        cg_tolerance: real
        cg_iterations: int

    @wp.func
    def block_solve(iuu: mat, auw: mat, isc: mat, bu: vec, bw: vec):
        """(u, w) = D⁻¹ (bu, bw) for D = [[A_uu, A_uw], [A_uwᵀ, A_ww]] from ``iuu`` = A_uu⁻¹ and
        ``isc`` = S⁻¹, S = A_ww − A_uwᵀ A_uu⁻¹ A_uw (the per-cell Schur solve of ``integrate``)."""
        awu = wp.transpose(auw)
        w = isc * (bw - awu * (iuu * bu))
        u = iuu * (bu - auw * w)
        return u, w

    @wp.func
    def converged(k: int, tol2: wp.float64, rz: wp.array(dtype=wp.float64), bz: wp.array(dtype=wp.float64)) -> bool:
        """Iteration ``k`` has nothing to do: rᵀD⁻¹r ≤ tol² bᵀD⁻¹b (an iteration skipped leaves
        rz[k + 1] = 0, so every later one is skipped too); k < 0 never."""
        if k < 0:
            return False
        return rz[k] <= tol2 * bz[0]

    @wp.kernel
    def cg_init(
        # Model:
        p: IntegratorParams,
        dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
        # In, completed in place to the diagonal blocks D of the coupled matrix:
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
        # Out:
        inv_uu: wp.array(dtype=mat),
        inv_s: wp.array(dtype=mat),
        xu: wp.array(dtype=vec),
        xw: wp.array(dtype=vec),
        ru: wp.array(dtype=vec),
        rw: wp.array(dtype=vec),
        bz: wp.array(dtype=wp.float64),
    ):
        """Set up A q⁺ = b, A = M/Δt + C + Δt K (K with every pair's coupling), b = M/Δt q + F:
        D = the per-cell 6×6 blocks of A (``jac_*`` plus mass and ambient drag, as ``integrate``),
        its factors A_uu⁻¹ and S⁻¹ (the block-Jacobi preconditioner), the start q⁺₀ = q (the
        previous velocities), r = b − D q (the pairs' part follows, ``cg_pair_apply``) and
        bᵀD⁻¹b into ``bz[0]``."""
        i = wp.tid()
        if i >= count[0]:
            return
        radius = p.radius
        li = length[i]
        vol = real(sphere_k) * radius * radius * radius + real(pi) * radius * radius * li
        ell = li + real(2.0) * radius
        mass = p.density * vol
        inertia = mass * (ell * ell / real(12.0) + radius * radius / real(4.0))
        crot = p.ambient_viscosity * ell * ell / real(12.0)
        eye = wp.identity(n=3, dtype=real)
        auu = jac_uu[i] + eye * (mass / dt + p.ambient_viscosity)
        auw = jac_uw[i]
        aww = jac_ww[i] + eye * (inertia / dt + crot)
        jac_uu[i] = auu
        jac_ww[i] = aww
        iuu = wp.inverse(auu)
        isc = wp.inverse(aww - wp.transpose(auw) * iuu * auw)
        inv_uu[i] = iuu
        inv_s[i] = isc
        ui = u[i]
        wi = omega[i]
        bu = ui * (mass / dt) + f[i]
        bw = wi * (inertia / dt) + m[i]
        xu[i] = ui
        xw[i] = wi
        ru[i] = bu - (auu * ui + auw * wi)
        rw[i] = bw - (wp.transpose(auw) * ui + aww * wi)
        zu, zw = block_solve(iuu, auw, isc, bu, bw)
        wp.atomic_add(bz, 0, wp.float64(wp.dot(bu, zu) + wp.dot(bw, zw)))

    @wp.func
    def pair_apply(t: int, sign: real, pairs: PairList, n: wp.array(dtype=vec), vu: wp.array(dtype=vec),
                   vw: wp.array(dtype=vec), yu: wp.array(dtype=vec), yw: wp.array(dtype=vec),
                   pap: wp.array(dtype=wp.float64), k: int):
        """Pair t's part of ``cg_pair_apply``."""
        ij = pairs.ij[t]
        i = ij[0]
        j = ij[1]
        kdt = pairs.k[t]
        e = pairs.e[t]
        ai = pairs.ai[t]
        aj = pairs.aj[t]
        ni = n[i]
        nj = n[j]
        eye = wp.identity(n=3, dtype=real)
        pij = (eye - wp.outer(ni, ni)) * (eye - wp.outer(nj, nj))
        gi = wp.dot(e, vu[i]) + wp.dot(ai, vw[i])
        gj = wp.dot(e, vu[j]) + wp.dot(aj, vw[j])
        kr = pairs.kr[t]
        ti = pij * vw[j]  # P_i P_j ω_j
        tj = wp.transpose(pij) * vw[i]  # P_j P_i ω_i
        s = -sign
        wp.atomic_add(yu, i, e * (s * kdt * gj))
        wp.atomic_add(yw, i, ai * (s * kdt * gj) + ti * (s * kr))
        wp.atomic_add(yu, j, e * (s * kdt * gi))
        wp.atomic_add(yw, j, aj * (s * kdt * gi) + tj * (s * kr))
        if pap.shape[0] > 0:
            wp.atomic_add(pap, k, wp.float64(real(-2.0) * (kdt * gi * gj + kr * wp.dot(vw[i], ti))))

    @wp.kernel
    def cg_pair_apply(
        # Model:
        sp: GlobalSolveParams,
        k: int,
        sign: real,
        nthreads: int,
        # State in:
        pairs: PairList,
        n: wp.array(dtype=vec),
        vu: wp.array(dtype=vec),
        vw: wp.array(dtype=vec),
        rz: wp.array(dtype=wp.float64),
        bz: wp.array(dtype=wp.float64),
        # Out (added):
        yu: wp.array(dtype=vec),
        yw: wp.array(dtype=vec),
        pap: wp.array(dtype=wp.float64),
    ):
        """y += sign · O v with O the pairs' off-diagonal blocks of A: for pair (i, j),
        y_i −= Δt k g_i (g_j·v_j) + Δt k_rot P_i P_j ω_j and symmetrically (g·v = ê·v_u + a·v_ω);
        with ``pap`` not empty, 2 v_iᵀ O_ij v_j is added into ``pap[k]`` (the pairs' part of pᵀAp).
        Skipped when iteration ``k`` has converged (k < 0: the start residual). Launched on
        ``nthreads`` threads (the cell capacity), each taking pairs t, t + nthreads, … (a thread
        per stored pair slot would cost the CPU ~30 ns per empty slot and launch)."""
        t = wp.tid()
        npair = wp.min(pairs.count[0], pairs.k.shape[0])
        if t >= npair:
            return
        if converged(k, wp.float64(sp.cg_tolerance) * wp.float64(sp.cg_tolerance), rz, bz):
            return
        while t < npair:
            pair_apply(t, sign, pairs, n, vu, vw, yu, yw, pap, k)
            t += nthreads

    @wp.kernel
    def cg_precondition(
        # State in:
        count: wp.array(dtype=wp.int32),
        jac_uw: wp.array(dtype=mat),
        inv_uu: wp.array(dtype=mat),
        inv_s: wp.array(dtype=mat),
        ru: wp.array(dtype=vec),
        rw: wp.array(dtype=vec),
        # Out:
        zu: wp.array(dtype=vec),
        zw: wp.array(dtype=vec),
        rz: wp.array(dtype=wp.float64),
    ):
        """z = D⁻¹ r, rz[0] += rᵀz (the start of the iteration)."""
        i = wp.tid()
        if i >= count[0]:
            return
        a, b = block_solve(inv_uu[i], jac_uw[i], inv_s[i], ru[i], rw[i])
        zu[i] = a
        zw[i] = b
        wp.atomic_add(rz, 0, wp.float64(wp.dot(ru[i], a) + wp.dot(rw[i], b)))

    @wp.kernel
    def cg_direction(
        # Model:
        sp: GlobalSolveParams,
        k: int,
        # State in:
        count: wp.array(dtype=wp.int32),
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
        zu: wp.array(dtype=vec),
        zw: wp.array(dtype=vec),
        rz: wp.array(dtype=wp.float64),
        bz: wp.array(dtype=wp.float64),
        # Out:
        pu: wp.array(dtype=vec),
        pw: wp.array(dtype=vec),
        apu: wp.array(dtype=vec),
        apw: wp.array(dtype=vec),
        pap: wp.array(dtype=wp.float64),
    ):
        """Iteration k, part 1: p = z + β p (β = rz[k]/rz[k−1], 0 at k = 0), Ap = D p,
        pap[k] += pᵀDp."""
        i = wp.tid()
        if i >= count[0]:
            return
        if converged(k, wp.float64(sp.cg_tolerance) * wp.float64(sp.cg_tolerance), rz, bz):
            return
        a = zu[i]
        b = zw[i]
        if k > 0:
            beta = real(rz[k] / rz[k - 1])
            a = a + pu[i] * beta
            b = b + pw[i] * beta
        pu[i] = a
        pw[i] = b
        auw = jac_uw[i]
        yu = jac_uu[i] * a + auw * b
        yw = wp.transpose(auw) * a + jac_ww[i] * b
        apu[i] = yu
        apw[i] = yw
        wp.atomic_add(pap, k, wp.float64(wp.dot(a, yu) + wp.dot(b, yw)))

    @wp.kernel
    def cg_update(
        # Model:
        sp: GlobalSolveParams,
        k: int,
        # State in:
        count: wp.array(dtype=wp.int32),
        jac_uw: wp.array(dtype=mat),
        inv_uu: wp.array(dtype=mat),
        inv_s: wp.array(dtype=mat),
        pu: wp.array(dtype=vec),
        pw: wp.array(dtype=vec),
        apu: wp.array(dtype=vec),
        apw: wp.array(dtype=vec),
        pap: wp.array(dtype=wp.float64),
        bz: wp.array(dtype=wp.float64),
        # Out:
        xu: wp.array(dtype=vec),
        xw: wp.array(dtype=vec),
        ru: wp.array(dtype=vec),
        rw: wp.array(dtype=vec),
        zu: wp.array(dtype=vec),
        zw: wp.array(dtype=vec),
        rz: wp.array(dtype=wp.float64),
    ):
        """Iteration k, part 2: α = rz[k]/pap[k], x += αp, r −= αAp, z = D⁻¹r, rz[k+1] += rᵀz."""
        i = wp.tid()
        if i >= count[0]:
            return
        if converged(k, wp.float64(sp.cg_tolerance) * wp.float64(sp.cg_tolerance), rz, bz):
            return
        alpha = real(rz[k] / pap[k])
        xu[i] = xu[i] + pu[i] * alpha
        xw[i] = xw[i] + pw[i] * alpha
        a = ru[i] - apu[i] * alpha
        b = rw[i] - apw[i] * alpha
        ru[i] = a
        rw[i] = b
        c, d = block_solve(inv_uu[i], jac_uw[i], inv_s[i], a, b)
        zu[i] = c
        zw[i] = d
        wp.atomic_add(rz, k + 1, wp.float64(wp.dot(a, c) + wp.dot(b, d)))

    @wp.kernel
    def cg_finish(
        # Model:
        sp: GlobalSolveParams,
        launched: int,
        # In, cleared for the next step:
        rz: wp.array(dtype=wp.float64),
        pap: wp.array(dtype=wp.float64),
        bz: wp.array(dtype=wp.float64),
        pairs: PairList,
        # Out:
        stats: wp.array(dtype=wp.int64),
    ):
        """Single thread, after the ``launched`` iterations of this program (≤ the cap
        ``sp.cg_iterations``): ``stats`` += [1 step, iterations used, 1 if the cap was reached
        unconverged, pairs beyond the list's capacity]; ``stats[4]`` = the most iterations of a
        step, ``stats[5]`` = the most pairs of a step, ``stats[6]`` += 1 if the launched
        iterations (fewer than the cap) ended unconverged (the host then launches more).
        Clears the scalars and the pair count for the next step."""
        cap = sp.cg_iterations
        tol2 = wp.float64(sp.cg_tolerance) * wp.float64(sp.cg_tolerance)
        used = launched
        hit = wp.int64(1)
        for k in range(launched + 1):
            if hit == wp.int64(1) and rz[k] <= tol2 * bz[0]:
                used = k
                hit = wp.int64(0)
        npair = pairs.count[0]
        stats[0] = stats[0] + wp.int64(1)
        stats[1] = stats[1] + wp.int64(used)
        if launched >= cap:
            stats[2] = stats[2] + hit
        else:
            stats[6] = stats[6] + hit
        if npair > pairs.k.shape[0]:
            stats[3] = stats[3] + wp.int64(npair - pairs.k.shape[0])
        stats[4] = wp.max(stats[4], wp.int64(used))
        stats[5] = wp.max(stats[5], wp.int64(npair))
        for k in range(cap + 1):
            rz[k] = wp.float64(0.0)
        for k in range(cap):
            pap[k] = wp.float64(0.0)
        bz[0] = wp.float64(0.0)
        pairs.count[0] = 0

    class K:
        pass

    k = K()
    for name in (
        "GlobalSolveParams", "block_solve", "cg_init", "cg_pair_apply", "cg_precondition", "cg_direction",
        "cg_update", "cg_finish",
    ):
        setattr(k, name, locals()[name])
    return k
