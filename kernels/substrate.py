"""Cell–substrate interaction with the rigid plane z = 0, MODEL.md §6–7, eqs. (7)–(12), (15)–(16).

Along the centre line s ∈ [−L/2, L/2] the overlap δ(s) = R − z − s n_z is linear in s. The
integrals of (7) and (10) run over the *contact interval* {s : δ(s) > 0}, which is found in
closed form; Gauss–Legendre points (a user setting) are mapped onto it. The energy depends on
the cell only through (z, n_z), so the force is F = −∂E/∂z ẑ and the moment
M = −∂E/∂n_z (n̂ × ẑ). Both are the *exact* derivatives of the quadrature energy (nodes move
with the interval ends and the chain rule includes that), so force is the gradient of the
energy that is reported (MODEL.md §6 Decision), and the quadrature converges to the closed
form as points are added.

Adhesion regularisation: √δ in (10) is replaced below δ_reg by the quadratic
g(δ) = 3/2 δ/√δ_reg − 1/2 δ²/δ_reg^{3/2}, which matches √δ in value and slope at δ_reg, so
the δ^{−1/2} force of (11) is capped at 3/2 Σ₀R^½|n_∥|²/√δ_reg per unit length for a cell
lying flat as δ → 0⁺. δ_reg = 0 switches the regularisation off.
"""

import functools
import math

import warp as wp

from .geometry import geometry


@functools.cache
def substrate_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    four_thirds = 4.0 / 3.0
    eight_thirds = 8.0 / 3.0

    @wp.func
    def adhesion_g(delta: real, dreg: real):
        """Regularised √δ and its derivative (see module doc)."""
        val = real(0.0)
        der = real(0.0)
        if delta > real(0.0):
            if delta >= dreg:
                sq = wp.sqrt(delta)
                val = sq
                der = real(0.5) / sq
            else:
                a = real(1.5) / wp.sqrt(dreg)
                b = real(0.5) / (dreg * wp.sqrt(dreg))
                val = a * delta - b * delta * delta
                der = a - real(2.0) * b * delta
        return val, der

    @wp.func
    def contact_interval(z: real, c: real, h: real, radius: real):
        """Contact interval [sa, sb] of the centre line and the derivatives of its ends
        with respect to z and c = n_z. Returns (sa, sb, dsa_dz, dsa_dc, dsb_dz, dsb_dc)
        with sb ≤ sa meaning no contact."""
        a0 = radius - z
        sa = -h
        sb = h
        dsa_dz = real(0.0)
        dsa_dc = real(0.0)
        dsb_dz = real(0.0)
        dsb_dc = real(0.0)
        if wp.abs(c) < real(1.0e-12):
            if a0 <= real(0.0):
                sb = -h
        else:
            s0 = a0 / c
            if c > real(0.0):
                if s0 < h:
                    sb = s0
                    dsb_dz = real(-1.0) / c
                    dsb_dc = -s0 / c
            else:
                if s0 > -h:
                    sa = s0
                    dsa_dz = real(-1.0) / c
                    dsa_dc = -s0 / c
        return sa, sb, dsa_dz, dsa_dc, dsb_dz, dsb_dc

    @wp.func
    def substrate_energy(
        z: real, c: real, h: real, radius: real, e0: real, sigma0: real, dreg: real,
        nodes: wp.array(dtype=real), weights: wp.array(dtype=real),
    ):
        """Quadrature energies (7) and (10) and their exact derivatives.

        Returns (E_el, dE_el/dz, dE_el/dc, E_ad, dE_ad/dz, dE_ad/dc) in pN·µm and pN, where
        E_el = E₀R^½ ∫[R^½|n_∥|²δ² + 4/3 n_z² δ^{3/2}] ds and E_ad = −Σ₀ A_i (eq. 10).
        """
        e_el = real(0.0)
        el_z = real(0.0)
        el_c = real(0.0)
        e_ad = real(0.0)
        ad_z = real(0.0)
        ad_c = real(0.0)
        sa, sb, dsa_dz, dsa_dc, dsb_dz, dsb_dc = contact_interval(z, c, h, radius)
        jac = sb - sa
        if jac > real(0.0):
            sqrt_r = wp.sqrt(radius)
            p = real(1.0) - c * c  # |n_par|^2
            q = c * c
            a0 = radius - z
            dj_dz = dsb_dz - dsa_dz
            dj_dc = dsb_dc - dsa_dc
            for k in range(nodes.shape[0]):
                u = nodes[k]
                w = weights[k]
                s = sa + jac * u
                ds_dz = dsa_dz * (real(1.0) - u) + dsb_dz * u
                ds_dc = dsa_dc * (real(1.0) - u) + dsb_dc * u
                d = wp.max(a0 - c * s, real(0.0))
                dd_dz = real(-1.0) - c * ds_dz
                dd_dc = -s - c * ds_dc
                sqd = wp.sqrt(d)
                # elastic integrand (7) and its partials
                f_el = e0 * sqrt_r * (sqrt_r * p * d * d + real(four_thirds) * q * d * sqd)
                fd_el = e0 * sqrt_r * (real(2.0) * sqrt_r * p * d + real(2.0) * q * sqd)
                fc_el = e0 * sqrt_r * (real(-2.0) * c * sqrt_r * d * d + real(eight_thirds) * c * d * sqd)
                e_el += w * jac * f_el
                el_z += w * (dj_dz * f_el + jac * fd_el * dd_dz)
                el_c += w * (dj_dc * f_el + jac * (fd_el * dd_dc + fc_el))
                # adhesion: the R^½|n_par|² g(δ) part of (10)
                gv, gd = adhesion_g(d, dreg)
                f_ad = -sigma0 * sqrt_r * p * gv
                fd_ad = -sigma0 * sqrt_r * p * gd
                fc_ad = sigma0 * sqrt_r * real(2.0) * c * gv
                e_ad += w * jac * f_ad
                ad_z += w * (dj_dz * f_ad + jac * fd_ad * dd_dz)
                ad_c += w * (dj_dc * f_ad + jac * (fd_ad * dd_dc + fc_ad))
            # the πR n_z² H(δ) part of (10): exact, ∫H ds = jac
            pir = real(math.pi) * radius
            e_ad += -sigma0 * pir * q * jac
            ad_z += -sigma0 * pir * q * dj_dz
            ad_c += -sigma0 * pir * (real(2.0) * c * jac + q * dj_dc)
        return e_el, el_z, el_c, e_ad, ad_z, ad_c

    @wp.func
    def friction_density(d: real, p: real, q: real, sqrt_r: real, radius: real, eta1: real, dreg: real) -> real:
        """Friction drag per unit length η₁ a(s)/R [pN·s/µm²] at overlap d, a(s) the integrand
        of (10) (p = 1 − n_z², q = n_z²), used by (15)–(16) and by their virial."""
        gv, gd = adhesion_g(d, dreg)
        return eta1 * (sqrt_r * p * gv + real(math.pi) * radius * q) / radius

    @wp.func
    def substrate_blocks(
        z: real, n: vec, h: real, radius: real, e0: real, sigma0: real, eta1: real, dreg: real,
        stiff_dt: real, nodes: wp.array(dtype=real), weights: wp.array(dtype=real),
    ):
        """Implicit blocks of the substrate on (u, ω): friction (15)–(16) as a linear drag
        F = −(Cuu u + Cuw ω), M = −(Cuwᵀ u + Cww ω) with weights η₁ a(s)/R (a(s) the integrand
        of (10)), plus ``stiff_dt`` × the own normal stiffness Σ w J ∂²f/∂δ² g gᵀ,
        g = (ẑ, s n̂ × ẑ), of energies (7) and (10) (δ floored at 10⁻³R inside the stiffness
        only). Returns (Juu, Juw, Jww) [pN·s/µm, pN·s, pN·s·µm], symmetric positive semi-definite."""
        c = n[2]
        cuu = mat()
        cuw = mat()
        cww = mat()
        sa, sb, dsa_dz, dsa_dc, dsb_dz, dsb_dc = contact_interval(z, c, h, radius)
        jac = sb - sa
        if jac > real(0.0):
            sqrt_r = wp.sqrt(radius)
            p = real(1.0) - c * c
            q = c * c
            a0 = radius - z
            proj = wp.identity(n=3, dtype=real)
            proj[2, 2] = real(0.0)
            nx = g.cross_matrix(n)
            pn = proj * nx
            npn = nx * pn
            ez = vec(real(0.0), real(0.0), real(1.0))
            dfloor = real(1.0e-3) * radius
            for k in range(nodes.shape[0]):
                s = sa + jac * nodes[k]
                d = wp.max(a0 - c * s, real(0.0))
                wt = weights[k] * jac * friction_density(d, p, q, sqrt_r, radius, eta1, dreg)
                cuu += proj * wt
                cuw += pn * (-wt * s)
                cww += npn * (-wt * s * s)
                if stiff_dt > real(0.0):
                    df = wp.max(d, dfloor)
                    kel = e0 * sqrt_r * (real(2.0) * sqrt_r * p + q / wp.sqrt(df))
                    dr = wp.max(dreg, df)
                    kad = sigma0 * sqrt_r * p * real(0.25) / (dr * wp.sqrt(dr))
                    if df < dreg:
                        kad = sigma0 * sqrt_r * p / (dreg * wp.sqrt(dreg))
                    cuu, cuw, cww = g.add_rank1(cuu, cuw, cww, stiff_dt * weights[k] * jac * (kel + kad), ez, n * s)
        return cuu, cuw, cww

    @wp.kernel
    def substrate_forces(
        # Model:
        radius: real,
        e0: real,
        sigma0: real,
        eta1: real,
        dreg: real,
        stiff_dt: real,
        nodes: wp.array(dtype=real),
        weights: wp.array(dtype=real),
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        # Out:
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
        energy: wp.array(dtype=real),
        jac_uu: wp.array(dtype=mat),
        jac_uw: wp.array(dtype=mat),
        jac_ww: wp.array(dtype=mat),
    ):
        """Elastic + adhesion forces added to ``f``/``m``; friction and (``stiff_dt`` > 0)
        own-stiffness blocks added to ``jac_*``. ``energy`` may be empty."""
        i = wp.tid()
        if i >= count[0]:
            return
        xi = x[i]
        ni = n[i]
        h = real(0.5) * length[i]
        e_el, el_z, el_c, e_ad, ad_z, ad_c = substrate_energy(
            xi[2], ni[2], h, radius, e0, sigma0, dreg, nodes, weights
        )
        ez = vec(real(0.0), real(0.0), real(1.0))
        f[i] = f[i] + ez * (-(el_z + ad_z))
        m[i] = m[i] + wp.cross(ni, ez) * (-(el_c + ad_c))
        if energy.shape[0] > 0:
            energy[i] = energy[i] + e_el + e_ad
        cuu, cuw, cww = substrate_blocks(xi[2], ni, h, radius, e0, sigma0, eta1, dreg, stiff_dt, nodes, weights)
        jac_uu[i] = jac_uu[i] + cuu
        jac_uw[i] = jac_uw[i] + cuw
        jac_ww[i] = jac_ww[i] + cww

    @wp.kernel
    def substrate_batch(
        # Model:
        part: int,
        radius: real,
        e0: real,
        sigma0: real,
        eta1: real,
        dreg: real,
        nodes: wp.array(dtype=real),
        weights: wp.array(dtype=real),
        # State in:
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        # Out:
        energy: wp.array(dtype=real),
        f: wp.array(dtype=vec),
        m: wp.array(dtype=vec),
    ):
        """Evaluation API: part 0 elastic (7–9), 1 adhesion (10–12), 2 friction (15–16)."""
        i = wp.tid()
        xi = x[i]
        ni = n[i]
        h = real(0.5) * length[i]
        ez = vec(real(0.0), real(0.0), real(1.0))
        if part == 2:
            cuu, cuw, cww = substrate_blocks(xi[2], ni, h, radius, e0, sigma0, eta1, dreg, real(0.0), nodes, weights)
            energy[i] = real(0.0)
            f[i] = -(cuu * u[i] + cuw * omega[i])
            m[i] = -(wp.transpose(cuw) * u[i] + cww * omega[i])
        else:
            e_el, el_z, el_c, e_ad, ad_z, ad_c = substrate_energy(
                xi[2], ni[2], h, radius, e0, sigma0, dreg, nodes, weights
            )
            if part == 0:
                energy[i] = e_el
                f[i] = ez * (-el_z)
                m[i] = wp.cross(ni, ez) * (-el_c)
            else:
                energy[i] = e_ad
                f[i] = ez * (-ad_z)
                m[i] = wp.cross(ni, ez) * (-ad_c)

    @wp.kernel
    def substrate_virial(
        # Model:
        radius: real,
        e0: real,
        sigma0: real,
        eta1: real,
        dreg: real,
        nodes: wp.array(dtype=real),
        weights: wp.array(dtype=real),
        # State in:
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        # Out:
        w_int: wp.array(dtype=mat),
        w_vis: wp.array(dtype=mat),
    ):
        """Substrate virial per cell [pN·µm], forces acting at the contact points on the plane,
        r(s) = (s n_x, s n_y, −z) from the centre. Elastic + adhesion (18): the normal load
        f(s) ẑ has ∫f = F_z = −∂E/∂z and ∫s f = −∂E/∂n_z (the moment), so W = (∫s f) n_∥ ⊗ ẑ
        − z F_z ẑ ⊗ ẑ exactly for the quadrature energy. Friction (19, viscous): the drag
        density −η₁ a(s)/R · P(u + ω × s n̂) at each quadrature point (P: tangential projector)."""
        i = wp.tid()
        if i >= count[0]:
            return
        xi = x[i]
        ni = n[i]
        h = real(0.5) * length[i]
        e_el, el_z, el_c, e_ad, ad_z, ad_c = substrate_energy(xi[2], ni[2], h, radius, e0, sigma0, dreg, nodes, weights)
        fz = -(el_z + ad_z)
        mu = -(el_c + ad_c)
        ez = vec(real(0.0), real(0.0), real(1.0))
        npar = vec(ni[0], ni[1], real(0.0))
        w_int[i] = w_int[i] + wp.outer(npar * mu - ez * (xi[2] * fz), ez)
        c = ni[2]
        sa, sb, dsa_dz, dsa_dc, dsb_dz, dsb_dc = contact_interval(xi[2], c, h, radius)
        jac = sb - sa
        acc = mat()
        if jac > real(0.0) and eta1 > real(0.0):
            sqrt_r = wp.sqrt(radius)
            p = real(1.0) - c * c
            q = c * c
            a0 = radius - xi[2]
            ui = u[i]
            wi = omega[i]
            for k in range(nodes.shape[0]):
                s = sa + jac * nodes[k]
                d = wp.max(a0 - c * s, real(0.0))
                wt = weights[k] * jac * friction_density(d, p, q, sqrt_r, radius, eta1, dreg)
                v = ui + wp.cross(wi, ni * s)
                ft = vec(v[0], v[1], real(0.0)) * (-wt)
                acc += wp.outer(vec(s * ni[0], s * ni[1], -xi[2]), ft)
        w_vis[i] = w_vis[i] + acc

    class K:
        pass

    k = K()
    k.substrate_virial = substrate_virial
    k.substrate_energy = substrate_energy
    k.substrate_blocks = substrate_blocks
    k.substrate_forces = substrate_forces
    k.substrate_batch = substrate_batch
    return k
