"""The cells' Newton–Euler step with implicit linear drag, its drag virial, and the noise.

docs/model.md eqs. (13)–(14) (ambient drag), (15)–(16) (substrate friction, as drag blocks from
``substrate``), (17) (Newton–Euler), (19) (the drag virial), §8 (noise). ``integrate`` (binding
``IntegratorParams``) takes the per-cell 6×6 solve of the block scheme or the coupled solve's
q⁺ (``implicit``), with the trust region and the guards; ``drag_virial`` is the ambient drag's
part of the virial; ``noise_forces`` (binding ``NoiseParams``) the random forces and moments.
``rng_for`` (module level) is the RNG keyed on (seed, stream, step, cell id) that the noise and
the growth-rate draws (``population``) share.
"""

import functools
import math

import warp as wp

from .geometry import geometry
from .guards import ERR_DISPLACEMENT, ERR_NONFINITE_FORCE, ERR_NONFINITE_STATE

_C1 = wp.constant(wp.uint32(0xCC9E2D51))
_C2 = wp.constant(wp.uint32(0x1B873593))
_C3 = wp.constant(wp.uint32(0xE6546B64))
_MUR1 = wp.constant(wp.uint32(0x85EBCA6B))
_MUR2 = wp.constant(wp.uint32(0xC2B2AE35))
_KEY0 = wp.constant(wp.uint32(0x5BD1E995))  # the hash's initial value (any constant)
_TWO32 = wp.constant(wp.int64(4294967296))

#: the key's streams (docs/model.md §8): the per-step noise and the growth-rate draws
STREAM_NOISE = 0
STREAM_GROWTH = 1


@wp.func
def absorb32(h: wp.uint32, k: wp.uint32) -> wp.uint32:
    """One word into a running hash (MurmurHash3's block step): k is scrambled by multiply and
    rotate before it meets h, so no word enters the key additively."""
    k = k * _C1
    k = (k << wp.uint32(15)) | (k >> wp.uint32(17))
    k = k * _C2
    h = h ^ k
    h = (h << wp.uint32(13)) | (h >> wp.uint32(19))
    return h * wp.uint32(5) + _C3


@wp.func
def fmix32(h: wp.uint32) -> wp.uint32:
    """MurmurHash3's finaliser: every input bit reaches every output bit."""
    h = h ^ (h >> wp.uint32(16))
    h = h * _MUR1
    h = h ^ (h >> wp.uint32(13))
    h = h * _MUR2
    h = h ^ (h >> wp.uint32(16))
    return h


@wp.func
def rng_key(seed: int, stream: int, step: wp.int64, cell_id: int) -> wp.uint32:
    """The 32-bit key of one draw: MurmurHash3 of the words (seed, stream, step's low and high
    halves, persistent cell id), each absorbed in turn. No word is added to another before it is
    hashed, so seeds, steps and ids have no arithmetic relation in the key (docs/model.md §8)."""
    h = absorb32(_KEY0, wp.uint32(seed))
    h = absorb32(h, wp.uint32(stream))
    h = absorb32(h, wp.uint32(step % _TWO32))
    h = absorb32(h, wp.uint32(step / _TWO32))
    h = absorb32(h, wp.uint32(cell_id))
    return fmix32(h ^ wp.uint32(20))


@wp.func
def rng_for(seed: int, stream: int, step: wp.int64, cell_id: int) -> wp.uint32:
    """RNG state keyed on (seed, stream, step, persistent cell id): independent of array order
    and of the other draws' keys."""
    return wp.rand_init(wp.int32(rng_key(seed, stream, step, cell_id)))


@functools.cache
def integrator_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    pi = math.pi
    sphere_k = 4.0 / 3.0 * math.pi

    @wp.struct
    class NoiseParams:
        """The binding of the noise term (``warpfilm.terms.dynamics.Noise.bind``), one per world:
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
        st = rng_for(p.seed, STREAM_NOISE, step[0], cell_id[i])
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

    class K:
        pass

    k = K()
    for name in (
        "NoiseParams", "noise_forces", "IntegratorParams", "integrate", "drag_virial",
    ):
        setattr(k, name, locals()[name])
    return k
