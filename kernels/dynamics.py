"""Newton–Euler integration with implicit linear drag, noise, growth and division.

docs/model.md eqs. (13)–(14) (ambient drag), (15)–(16) (substrate friction, as drag blocks from
``substrate``), (17) (Newton–Euler), §2 (growth and division), §8 (noise).
"""

import functools
import math

import warp as wp

from .contact import contact_kernels
from .geometry import geometry
from .guards import ERR_DISPLACEMENT, ERR_NONFINITE_FORCE, ERR_NONFINITE_STATE

_GOLDEN = wp.constant(wp.uint32(0x9E3779B9))
_MUR1 = wp.constant(wp.uint32(0x85EBCA6B))
_MUR2 = wp.constant(wp.uint32(0xC2B2AE35))


@wp.func
def mix32(a: wp.uint32, b: wp.uint32) -> wp.uint32:
    """A 32-bit hash combining two words (murmur3 finaliser style)."""
    h = a ^ (b + _GOLDEN + (a << wp.uint32(6)) + (a >> wp.uint32(2)))
    h = h ^ (h >> wp.uint32(16))
    h = h * _MUR1
    h = h ^ (h >> wp.uint32(13))
    h = h * _MUR2
    h = h ^ (h >> wp.uint32(16))
    return h


@wp.func
def rng_for(seed: int, stream: int, cell_id: int) -> wp.uint32:
    """RNG state keyed on (seed, stream, persistent cell id): independent of array order."""
    h = mix32(mix32(wp.uint32(seed), wp.uint32(stream)), wp.uint32(cell_id))
    return wp.rand_init(wp.int32(h))


@functools.cache
def dynamics_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    PairList = contact_kernels(real).PairList
    pi = math.pi
    sphere_k = 4.0 / 3.0 * math.pi
    four_thirds = 4.0 / 3.0

    @wp.func
    def draw_growth_rate(seed: int, cell_id: int, gamma0: real, cv: real) -> real:
        """γ ~ N(γ₀, cv·γ₀) truncated below at 0.05 γ₀ by rejection (docs/model.md §2)."""
        st = rng_for(seed, -1, cell_id)
        gam = gamma0
        if cv > real(0.0):
            gam = real(-1.0)
            tries = int(0)
            while gam < real(0.05) * gamma0 and tries < 64:
                gam = gamma0 * (real(1.0) + cv * real(wp.randn(st)))
                tries += 1
            gam = wp.max(gam, real(0.05) * gamma0)
        return gam

    @wp.struct
    class NoiseParams:
        """The binding of the noise term (``warpfilm.terms.Noise.bind``), one per world:
        ``seed``, ``force`` amplitude [pN], ``moment`` amplitude [pN·µm]."""

        seed: int
        force: real
        moment: real

    @wp.kernel
    def noise_forces(
        # Model (one per world):
        params: wp.array(dtype=NoiseParams),
        # State in:
        count: wp.array(dtype=wp.int32),
        step: wp.array(dtype=wp.int64),
        n: wp.array(dtype=vec),
        cell_id: wp.array(dtype=wp.int32),
        # Out:
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
    ):
        """Random force of magnitude ``force`` [pN] and moment ⟂ n̂ of ``moment`` [pN·µm] per
        step (docs/model.md §8), keyed on (seed, step, id) of the cell's world."""
        i = wp.tid()
        w, base, live = g.world_slot(i, n.shape[0], count)
        if not live:
            return
        p = params[w]
        amp_f = p.force
        amp_m = p.moment
        st = rng_for(p.seed, wp.int32(step[0] % wp.int64(2147483647)), cell_id[i])
        df = vec(real(wp.randn(st)), real(wp.randn(st)), real(wp.randn(st)))
        dm = vec(real(wp.randn(st)), real(wp.randn(st)), real(wp.randn(st)))
        ni = n[i]
        dm = dm - ni * wp.dot(dm, ni)
        lf = wp.length(df)
        lm = wp.length(dm)
        if lf > real(0.0):
            f[i] = f[i] + df * (amp_f / lf)
        if lm > real(0.0):
            m[i] = m[i] + dm * (amp_m / lm)

    @wp.struct
    class IntegratorParams:
        """The binding of the integrator (``warpfilm.solver.Solver.bind``), fields named as the
        parameters: ``radius`` R [µm], ``density`` ρ [pN·s²/µm⁴], ``ambient_viscosity`` η₀
        [pN·s/µm], ``max_displacement`` [µm] (guard), ``displacement_cap`` [µm] (trust region,
        0 = off), ``cap_change`` (global scheme: 1 = the trust region bounds the change of the
        velocities from the previous step, 0 = the displacement itself, as the block scheme)."""

        radius: real
        density: real
        ambient_viscosity: real
        max_displacement: real
        displacement_cap: real
        cap_change: int

    @wp.kernel
    def integrate(
        # Model:
        p: IntegratorParams,
        dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        # In, and cleared for the next step:
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
        # In (global scheme; shape 0 for the block scheme): the solved q⁺ = (u⁺, ω⁺)
        solved_u: wp.array(dtype=vec),
        solved_w: wp.array(dtype=vec),
        # Out:
        x_out: wp.array(dtype=vec),
        n_out: wp.array(dtype=vec),
        length_out: wp.array(dtype=real),
        u_out: wp.array(dtype=vec),
        omega_out: wp.array(dtype=vec),
        clock: wp.array(dtype=wp.float64),
        step: wp.array(dtype=wp.int64),
        error: wp.array(dtype=wp.int32),
        capped: wp.array(dtype=wp.int32),
    ):
        """One step of (17), linearly implicit per cell:

            (M/Δt + C + Δt K) q⁺ = M/Δt q + F(x),  q = (u, ω),  x⁺ = x + Δt u⁺,  n̂⁺ = exp(Δt ω⁺) n̂

        M = diag(m, I⊥), m = ρV, I⊥ = m(ℓ²/12 + R²/4), ℓ = L + 2R. C = ambient drag (13)–(14)
        (η₀ for u, η₀ℓ²/12 for ω ⊥ n̂; see docs for the length scale) plus substrate
        friction (15)–(16); Δt K = the cell's own contact stiffness; both arrive in the
        blocks ``jac_*`` (6×6 as three 3×3). Spin about n̂ is dropped (irrelevant for an
        axisymmetric body), so ω×Iω ≡ 0. ρ = 0 is the overdamped limit. Trust region:
        with ``disp_cap`` > 0, a step that would move any point of the cell's centre line
        further than ``disp_cap`` [µm] is scaled down to it (``capped[w]`` counts these, per world
        cell-steps). Global scheme (``solved_u`` not empty): q⁺ is the conjugate-gradient solution
        of the coupled system (``cg_*`` kernels) instead of the per-cell solve, and the trust
        region bounds the *change* q⁺ − q by ``disp_cap`` (a coherent motion, exact in the coupled
        linearisation, is not capped) and the displacement itself by half the guard
        ``max_disp``. Guards set ``error = [count, code, slot, step]``; once set, every later
        step leaves the state as it is (halted on the device, diagnosed by the host at its
        next check). ``f, m, jac_*`` are zeroed for the next step.
        """
        radius = p.radius
        density = p.density
        eta0 = p.ambient_viscosity
        max_disp = p.max_displacement
        disp_cap = p.displacement_cap
        i = wp.tid()
        halted = error[0] > 0
        if i == 0 and not halted:
            clock[0] = clock[0] + wp.float64(dt)
            step[0] = step[0] + wp.int64(1)
        w, base, live = g.world_slot(i, x.shape[0], count)
        if not live:
            return
        li = length[i]
        ni = n[i]
        if halted:  # a guard fired: the state is frozen for the host to diagnose
            x_out[i] = x[i]
            n_out[i] = ni
            length_out[i] = li
            u_out[i] = u[i]
            omega_out[i] = omega[i]
            f[i] = vec(real(0.0), real(0.0), real(0.0))
            m[i] = vec(real(0.0), real(0.0), real(0.0))
            jac_uu[i] = mat()
            jac_uw[i] = mat()
            jac_ww[i] = mat()
            return
        vol = real(sphere_k) * radius * radius * radius + real(pi) * radius * radius * li
        ell = li + real(2.0) * radius
        mass = density * vol
        inertia = mass * (ell * ell / real(12.0) + radius * radius / real(4.0))
        crot = eta0 * ell * ell / real(12.0)
        fi = f[i]
        mi = m[i]
        f[i] = vec(real(0.0), real(0.0), real(0.0))
        m[i] = vec(real(0.0), real(0.0), real(0.0))
        bu = u[i] * (mass / dt) + fi
        bw = omega[i] * (inertia / dt) + mi
        au = mass / dt + eta0
        aw = inertia / dt + crot
        auu = jac_uu[i] + wp.identity(n=3, dtype=real) * au
        auw = jac_uw[i]
        aww = jac_ww[i] + wp.identity(n=3, dtype=real) * aw
        jac_uu[i] = mat()
        jac_uw[i] = mat()
        jac_ww[i] = mat()
        up = vec(real(0.0), real(0.0), real(0.0))
        wp_ = vec(real(0.0), real(0.0), real(0.0))
        u0 = vec(real(0.0), real(0.0), real(0.0))
        w0 = vec(real(0.0), real(0.0), real(0.0))
        if solved_u.shape[0] > 0:
            up = solved_u[i]
            wp_ = solved_w[i]
            if p.cap_change != 0:
                u0 = u[i]
                w0 = omega[i]
        else:
            auu_inv = wp.inverse(auu)
            awu = wp.transpose(auw)
            schur = aww - awu * auu_inv * auw
            wp_ = wp.inverse(schur) * (bw - awu * (auu_inv * bu))
            up = auu_inv * (bu - auw * wp_)
        wp_ = wp_ - ni * wp.dot(wp_, ni)
        if disp_cap > real(0.0):
            reach = (wp.length(up - u0) + wp.length(wp_ - w0) * real(0.5) * li) * dt
            hit = reach > disp_cap
            if hit:
                sc = disp_cap / reach
                up = u0 + (up - u0) * sc
                wp_ = w0 + (wp_ - w0) * sc
                if solved_u.shape[0] > 0:
                    wp_ = wp_ - ni * wp.dot(wp_, ni)
            if solved_u.shape[0] > 0:  # and the displacement itself within half the guard
                reach = (wp.length(up) + wp.length(wp_) * real(0.5) * ell) * dt
                if reach > real(0.5) * max_disp:
                    sc = real(0.5) * max_disp / reach
                    up = up * sc
                    wp_ = wp_ * sc
                    hit = True
            if hit:
                wp.atomic_add(capped, w, 1)
        dx = up * dt
        code = int(0)
        if not (wp.isfinite(fi) and wp.isfinite(mi)):
            code = ERR_NONFINITE_FORCE
        elif not (wp.isfinite(up) and wp.isfinite(wp_) and wp.isfinite(x[i]) and wp.isfinite(ni)):
            code = ERR_NONFINITE_STATE
        elif wp.length(dx) > max_disp or wp.length(wp_) * dt * ell > real(2.0) * max_disp:
            code = ERR_DISPLACEMENT
        xn = x[i] + dx
        nn = g.rotate(ni, wp_ * dt)
        if code != 0:
            if wp.atomic_add(error, 0, 1) == 0:
                error[1] = code
                error[2] = i
                error[3] = wp.int32(step[0])
            xn = x[i]  # the flagged cell keeps its last good state
            nn = ni
            up = vec(real(0.0), real(0.0), real(0.0))
            wp_ = vec(real(0.0), real(0.0), real(0.0))
        x_out[i] = xn
        n_out[i] = nn
        length_out[i] = li
        u_out[i] = up
        omega_out[i] = wp_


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

    @wp.kernel
    def grow(
        # Model:
        radius: real,
        l_max: real,
        dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        gamma: wp.array(dtype=real),
        error: wp.array(dtype=wp.int32),
        # Out:
        length: wp.array(dtype=real),
        div_flag: wp.array(dtype=wp.int32),
    ):
        """ΔL = γ(4/3 R + L)Δt (docs/model.md §2), capped at L_max; flags L ≥ L_max. Nothing grows
        once a guard has fired."""
        i = wp.tid()
        flag = int(0)
        w, base, live = g.world_slot(i, length.shape[0], count)
        if live and error[0] == 0:
            li = length[i]
            li = wp.min(li + gamma[i] * (real(four_thirds) * radius + li) * dt, l_max)
            length[i] = li
            if li >= l_max:
                flag = 1
        div_flag[i] = flag

    @wp.kernel
    def divide(
        # Model:
        radius: real,
        l_max: real,
        seed: wp.array(dtype=int),
        gamma0: real,
        cv: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        next_id: wp.array(dtype=wp.int32),
        div_flag: wp.array(dtype=wp.int32),
        div_offset: wp.array(dtype=wp.int32),
        # Out (in place):
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        gamma: wp.array(dtype=real),
        cell_id: wp.array(dtype=wp.int32),
        parent_id: wp.array(dtype=wp.int32),
    ):
        """Division by prefix-scan compaction, per world: mother i (flagged) keeps slot i as
        daughter 1, daughter 2 goes to the world's slot count + scan[i] (the scan of the whole
        array less its value at the world's first slot). Daughters have L₀ = L_max/2 − R,
        centres x ± (L₀/2 + R) n̂ (head-to-tail length kept), rigid-body velocities, new ids
        next_id + 2·scan[i] + {0, 1}, parent = mother's id, new γ each (the world's seed). A
        mother whose daughter slot would pass the world's capacity waits (the host grows the
        arrays)."""
        i = wp.tid()
        w, base, live = g.world_slot(i, x.shape[0], count)
        if not live or div_flag[i] == 0:
            return
        cap = x.shape[0] // count.shape[0]
        k = div_offset[i] - div_offset[base]
        j = base + count[w] + k
        if j >= base + cap:
            return
        l0 = real(0.5) * l_max - radius
        ni = n[i]
        off = ni * (real(0.5) * l0 + radius)
        xi = x[i]
        ui = u[i]
        wi = omega[i]
        nid = next_id[w] + 2 * k
        mother = cell_id[i]
        x[i] = xi - off
        x[j] = xi + off
        n[j] = ni
        length[i] = l0
        length[j] = l0
        u[i] = ui - wp.cross(wi, off)
        u[j] = ui + wp.cross(wi, off)
        omega[j] = wi
        cell_id[i] = nid
        cell_id[j] = nid + 1
        parent_id[i] = mother
        parent_id[j] = mother
        gamma[i] = draw_growth_rate(seed[w], nid, gamma0, cv)
        gamma[j] = draw_growth_rate(seed[w], nid + 1, gamma0, cv)

    @wp.kernel
    def finish_division(
        capacity: int,
        div_flag: wp.array(dtype=wp.int32),
        div_offset: wp.array(dtype=wp.int32),
        count: wp.array(dtype=wp.int32),
        next_id: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """One thread per world: count += daughters appended, next_id += 2·divisions
        (``capacity``: slots per world)."""
        w = wp.tid()
        cnt = count[w]
        if cnt == 0:
            return
        base = w * capacity
        ndiv = div_offset[base + cnt - 1] + div_flag[base + cnt - 1] - div_offset[base]
        room = capacity - cnt
        app = wp.min(ndiv, room)
        count[w] = cnt + app
        next_id[w] = next_id[w] + 2 * app
        if ndiv > room:
            overflow[0] = 1

    @wp.kernel
    def init_growth_rates(
        seed: wp.array(dtype=int),
        gamma0: real,
        cv: real,
        count: wp.array(dtype=wp.int32),
        cell_id: wp.array(dtype=wp.int32),
        gamma: wp.array(dtype=real),
    ):
        i = wp.tid()
        w, base, live = g.world_slot(i, gamma.shape[0], count)
        if live:
            gamma[i] = draw_growth_rate(seed[w], cell_id[i], gamma0, cv)

    @wp.kernel
    def drag_virial(
        # Model:
        p: IntegratorParams,
        # State in:
        count: wp.array(dtype=wp.int32),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        omega: wp.array(dtype=vec),
        # Out:
        w_vis: wp.array(dtype=mat),
    ):
        """Ambient-drag virial of (19) [pN·µm]: drag density −(η₀/ℓ)(u + ω × s n̂) along the
        rod, ℓ = L + 2R (the density whose totals are the drag coefficients η₀ and η₀ℓ²/12 of
        ``integrate``); the translational part integrates to zero about the centre, leaving
        W = −(η₀ℓ²/12) n̂ ⊗ (ω × n̂)."""
        i = wp.tid()
        w, base, live = g.world_slot(i, n.shape[0], count)
        if not live:
            return
        ni = n[i]
        ell = length[i] + real(2.0) * p.radius
        w_vis[i] = w_vis[i] - wp.outer(ni, wp.cross(omega[i], ni)) * (p.ambient_viscosity * ell * ell / real(12.0))

    @wp.kernel
    def cell_list_keys(
        # Model:
        inv_width: real,
        dims: wp.vec3i,
        worlds: int,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        keys: wp.array(dtype=wp.int32),
        order: wp.array(dtype=wp.int32),
    ):
        """keys[i] = linear cell index of point i within its world, offset by the world's
        first key (point i is in world i // (points / ``worlds``)); order[i] = i (then sorted
        by key: the sort is stable, so each cell's entries stay in slot order)."""
        i = wp.tid()
        w = i // (x.shape[0] // worlds)
        keys[i] = g.cl_world_offset(w, dims) + g.cl_point(x[i], inv_width, dims)
        order[i] = i

    @wp.kernel
    def cell_list_ranges(
        m: int,
        keys: wp.array(dtype=wp.int32),
        # Out:
        start: wp.array(dtype=wp.int32),
        end: wp.array(dtype=wp.int32),
    ):
        """[start[c], end[c]) = the sorted entries of cell c (binary searches, no clearing)."""
        c = wp.tid()
        lo = int(0)
        hi = m
        while lo < hi:
            mid = (lo + hi) // 2
            if keys[mid] < c:
                lo = mid + 1
            else:
                hi = mid
        start[c] = lo
        hi = m
        while lo < hi:
            mid = (lo + hi) // 2
            if keys[mid] <= c:
                lo = mid + 1
            else:
                hi = mid
        end[c] = lo

    class K:
        pass

    k = K()
    k.IntegratorParams = IntegratorParams
    k.NoiseParams = NoiseParams
    k.draw_growth_rate = draw_growth_rate
    k.noise_forces = noise_forces
    k.integrate = integrate
    k.grow = grow
    k.divide = divide
    k.finish_division = finish_division
    k.cell_list_keys, k.cell_list_ranges = cell_list_keys, cell_list_ranges
    k.init_growth_rates = init_growth_rates
    k.drag_virial = drag_virial
    k.GlobalSolveParams = GlobalSolveParams
    k.block_solve = block_solve
    k.cg_init, k.cg_pair_apply, k.cg_precondition = cg_init, cg_pair_apply, cg_precondition
    k.cg_direction, k.cg_update, k.cg_finish = cg_direction, cg_update, cg_finish
    return k
