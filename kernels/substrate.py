"""Cell–substrate interaction with the rigid plane z = 0, docs/model.md §6–7, eqs. (7)–(12), (15)–(16).

Along the centre line s ∈ [−L/2, L/2] the overlap δ(s) = R − z − s n_z is linear in s. The
integrals of (7) and (10) run over the *contact interval* {s : δ(s) > 0}, which is found in
closed form; Gauss–Legendre points (a user setting) are placed on it in the variable √δ
(``part_map``), in which the δ^{−1/2}, δ^{1/2}, δ^{3/2} and δ² integrands are polynomials: the
singular end where the cell leaves the plane is integrated exactly.

Forces and moments (docs/model.md §6, Decision of 2026-12-15): the force is the height gradient of
the energies, F = −∂E/∂z ẑ, written as the integral of a force density f(s) ẑ along the centre
line; the moment is the lever-arm integral of that density, M = ∫ (s n̂) × f(s) ẑ ds =
(n̂ × ẑ) ∫ s f(s) ds (eqs. 9, 12). The orientation weights |n_∥|² = 1 − n_z², n_z² of (7) and (10)
are shape factors and are *not* differentiated with respect to n̂. The Heaviside term of (10)
acts only where the contact ends on the centre line (s₀ inside the cell): a point force
−ẑ Σ₀πR|n_z| at s₀ with moment (s₀ n̂ × ẑ)(−Σ₀πR|n_z|) — the z-gradient of (10) (the printed
(11) has n_z²).

Hard core (Decision of 2026-12-15): where δ(s) > δ_c = R − R_c the integrand of (7) is continued
with matching value and slope, plus the same form with E_c and δ(s) − δ_c. The integrand has a
kink at δ(s) = δ_c; the contact interval is split there (s_c = (R_c − z)/n_z, closed form) and each
part gets the full set of Gauss–Legendre points (in √(δ − δ_c) on the core part).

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

    @wp.struct
    class SubstrateParams:
        """The binding of the substrate term (``warpfilm.terms.substrate.Substrate.bind``), fields named as
        the parameters: ``radius`` R [µm], ``shell_modulus`` E₀ and ``core_modulus`` E_c [Pa],
        ``core_overlap`` δ_c = R − R_c [µm], ``adhesion`` Σ₀ [pN/µm], ``friction`` η₁ [Pa·s],
        ``adhesion_regularization`` δ_reg [µm]; ``nodes``, ``weights`` the Gauss–Legendre rule
        on [0, 1] (``quadrature_points`` of each)."""

        radius: real
        shell_modulus: real
        core_modulus: real
        core_overlap: real
        adhesion: real
        friction: real
        adhesion_regularization: real
        nodes: wp.array(dtype=real)
        weights: wp.array(dtype=real)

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
    def hertz_line(d: real, modulus: real, sqrt_r: real, p: real, q: real):
        """The bracket of (7) per unit length, modulus·R^½[R^½ p δ² + 4/3 q δ^{3/2}] [pN], and its
        slope in δ [pN/µm]; p = |n_∥|², q = n_z², d ≥ 0."""
        sq = wp.sqrt(d)
        e = modulus * sqrt_r * (sqrt_r * p * d * d + real(four_thirds) * q * d * sq)
        f = modulus * sqrt_r * (real(2.0) * sqrt_r * p * d + real(2.0) * q * sq)
        return e, f

    @wp.func
    def shell_core(d: real, dc: real, e0: real, ec: real, sqrt_r: real, p: real, q: real):
        """Elastic integrand of (7) with the hard core: e(δ) [pN] and the force density
        f = de/dδ [pN/µm]. Below δ_c the E₀ form; past δ_c that form continued with matching
        value and slope plus the E_c form of δ − δ_c (as the contact law (1))."""
        e, f = hertz_line(wp.min(d, dc), e0, sqrt_r, p, q)
        if d > dc:
            x = d - dc
            e2, f2 = hertz_line(x, ec, sqrt_r, p, q)
            e = e + f * x + e2
            f = f + f2
        return e, f

    @wp.func
    def shell_core_stiffness(d: real, dc: real, e0: real, ec: real, sqrt_r: real, p: real, q: real, dfloor: real):
        """Curvature d²e/dδ² of the elastic integrand [pN/µm²], the δ^{−1/2} part evaluated
        at max(δ or δ − δ_c, dfloor) so that it stays finite at the interval end and at δ_c."""
        modulus = e0
        x = d
        if d > dc:
            modulus = ec
            x = d - dc
        return modulus * sqrt_r * (real(2.0) * sqrt_r * p + q / wp.sqrt(wp.max(x, dfloor)))

    @wp.func
    def contact_segments(z: real, c: real, h: real, radius: real, dc: real):
        """Contact interval [sa, sb] of the centre line ({s : δ(s) > 0}, sb ≤ sa: no contact),
        split at sm where δ(sm) = δ_c (sm = sb when the core is not reached or c = n_z = 0).
        Returns (sa, sm, sb)."""
        a0 = radius - z
        sa = -h
        sb = h
        sm = h
        if wp.abs(c) < real(1.0e-12):
            if a0 <= real(0.0):
                sb = -h
            sm = sb
        else:
            s0 = a0 / c
            if c > real(0.0):
                if s0 < h:
                    sb = s0
            else:
                if s0 > -h:
                    sa = s0
            sm = sb
            if sb > sa:
                sm = wp.clamp((a0 - dc) / c, sa, sb)
        return sa, sm, sb

    @wp.func
    def part_range(sa: real, sm: real, sb: real):
        """The non-empty parts of the split contact interval, as a range: part 0 is [sa, sm],
        part 1 is [sm, sb]; an interval that is not split costs one part."""
        p0 = int(0)
        p1 = int(2)
        if sm <= sa:
            p0 = 1
        if sm >= sb:
            p1 = 1
        return p0, p1

    @wp.func
    def part_map(sa: real, sm: real, sb: real, a0: real, c: real, dc: real, part: int):
        """The map of Gauss–Legendre nodes u ∈ [0, 1] onto one part of the contact interval
        (δ(s) = a0 − c s). On each part the integration variable is w = √x, x = δ (soft part) or
        δ − δ_c (core part), x linear in s: the δ^{−1/2}, δ^{1/2}, δ^{3/2}, δ² integrands of
        (7)–(12) and their first moments are then polynomials in w, so the rule in w is exact for
        them whatever the interval. Written without cancellation: the distance from the end of
        smaller x is t = J u (2√x₀ + Δw u)/(√x₀ + √x₁), Δw = √x₁ − √x₀ — plain Gauss–Legendre in s
        when x is constant (a flat cell). Returns (base, sign, J, a = J/(√x₀ + √x₁) or 0, √x₀, Δw):
        s = base + sign·t (``node``)."""
        lo = sa
        hi = sm
        if part == 1:
            lo = sm
            hi = sb
        jac = wp.max(hi - lo, real(0.0))
        dl = a0 - c * lo
        dh = a0 - c * hi
        shift = real(0.0)
        if real(0.5) * (dl + dh) > dc:
            shift = dc
        xl = wp.max(dl - shift, real(0.0))
        xh = wp.max(dh - shift, real(0.0))
        r0 = wp.sqrt(wp.min(xl, xh))
        r1 = wp.sqrt(wp.max(xl, xh))
        den = r0 + r1
        a = real(0.0)
        if den > real(0.0):
            a = jac / den
        base = lo
        sign = real(1.0)
        if xl > xh:
            base = hi
            sign = real(-1.0)
        return base, sign, jac, a, r0, r1 - r0

    @wp.func
    def node(base: real, sign: real, jac: real, a: real, r0: real, dw: real, u: real, w: real):
        """Quadrature point of node u (weight w) on a part mapped by ``part_map``: (s, weight)."""
        t = jac * u
        wt = w * jac
        if a > real(0.0):
            t = a * u * (real(2.0) * r0 + dw * u)
            wt = w * real(2.0) * a * (r0 + dw * u)
        return base + sign * t, wt

    @wp.func
    def substrate_integrals(z: real, c: real, h: real, sp: SubstrateParams, stiff: int):
        """Every integral of one cell's substrate term, in one pass over the quadrature points
        (docs/model.md §6; the interval, its split and the points are found once).

        Returns 12 values. The loads (E_el, F_el, S_el, E_ad, F_ad, S_ad): the energies (7) and
        −Σ₀A (10) [pN·µm]; the z-forces F = ∫ f(s) ds [pN], f the force density −∂/∂z of the
        integrand; their first moments S = ∫ s f(s) ds [pN·µm], so that the moment is
        M = S (n̂ × ẑ) (eqs. 9, 12); F_ad and S_ad include the Heaviside point force −Σ₀πR|n_z| at
        s₀ when s₀ is inside the cell. Then the moments (∫ζ, ∫sζ, ∫s²ζ) [pN·s/µm, pN·s, pN·s·µm]
        of the friction density ζ(s) = η₁ a(s)/R (a(s) the integrand of (10)) and, when ``stiff``
        is set (else 0), (∫k, ∫sk, ∫s²k) of the normal stiffness k(s) = −∂f/∂z of the load density
        (the curvature of the integrands of (7), hard core included, and (10); δ floored at
        10⁻³R inside k only). Everything the friction (15)–(16), its virial and the implicit
        blocks need is bilinear in these.
        """
        radius = sp.radius
        e0 = sp.shell_modulus
        ec = sp.core_modulus
        dc = sp.core_overlap
        sigma0 = sp.adhesion
        eta1 = sp.friction
        dreg = sp.adhesion_regularization
        nodes = sp.nodes
        weights = sp.weights
        e_el = real(0.0)
        f_el = real(0.0)
        s_el = real(0.0)
        e_ad = real(0.0)
        f_ad = real(0.0)
        s_ad = real(0.0)
        m0 = real(0.0)
        m1 = real(0.0)
        m2 = real(0.0)
        k0 = real(0.0)
        k1 = real(0.0)
        k2 = real(0.0)
        sa, sm, sb = contact_segments(z, c, h, radius, dc)
        if sb > sa:
            sqrt_r = wp.sqrt(radius)
            p = real(1.0) - c * c  # |n_par|^2
            q = c * c
            a0 = radius - z
            dfloor = real(1.0e-3) * radius
            p0, p1 = part_range(sa, sm, sb)
            for part in range(p0, p1):
                base, sign, jac, am, r0, dw = part_map(sa, sm, sb, a0, c, dc, part)
                for k in range(nodes.shape[0]):
                    s, wj = node(base, sign, jac, am, r0, dw, nodes[k], weights[k])
                    if wj > real(0.0):
                        d = wp.max(a0 - c * s, real(0.0))
                        e, f = shell_core(d, dc, e0, ec, sqrt_r, p, q)
                        gv, gd = adhesion_g(d, dreg)
                        fa = -sigma0 * sqrt_r * p * gd
                        e_el += wj * e
                        f_el += wj * f
                        s_el += wj * s * f
                        e_ad += -wj * sigma0 * sqrt_r * p * gv
                        f_ad += wj * fa
                        s_ad += wj * s * fa
                        wt = wj * (eta1 * (sqrt_r * p * gv + real(math.pi) * radius * q) / radius)
                        m0 += wt
                        m1 += wt * s
                        m2 += wt * s * s
                        if stiff != 0:
                            kel = shell_core_stiffness(d, dc, e0, ec, sqrt_r, p, q, dfloor)
                            df = wp.max(d, dfloor)
                            dr = wp.max(dreg, df)
                            kad = sigma0 * sqrt_r * p * real(0.25) / (dr * wp.sqrt(dr))
                            if df < dreg:
                                kad = sigma0 * sqrt_r * p / (dreg * wp.sqrt(dreg))
                            kw = wj * (kel + kad)
                            k0 += kw
                            k1 += kw * s
                            k2 += kw * s * s
            # the πR n_z² H(δ) part of (10): ∫H ds = sb − sa exactly; its z-gradient is a point
            # force where the contact ends on the centre line
            pir = real(math.pi) * radius
            e_ad += -sigma0 * pir * q * (sb - sa)
            if wp.abs(c) >= real(1.0e-12):
                s0 = a0 / c
                if s0 > -h and s0 < h:
                    fh = -sigma0 * pir * wp.abs(c)
                    f_ad += fh
                    s_ad += s0 * fh
        return e_el, f_el, s_el, e_ad, f_ad, s_ad, m0, m1, m2, k0, k1, k2

    @wp.func
    def substrate_blocks(n: vec, m0: real, m1: real, m2: real, k0: real, k1: real, k2: real, stiff_dt: real):
        """Implicit blocks of the substrate on (u, ω) from the moments of
        ``substrate_integrals``: friction (15)–(16) as a linear drag
        F = −(Cuu u + Cuw ω), M = −(Cuwᵀ u + Cww ω) with weights η₁ a(s)/R (a(s) the integrand
        of (10)), plus ``stiff_dt`` × the normal stiffness of the load density,
        K = ∫ k(s) g gᵀ ds, g = (ẑ, s n̂ × ẑ), k = −∂f/∂z the curvature of the integrands of
        (7) (hard core included) and (10). K is the exact Jacobian of the lever-arm force and
        moment with respect to the normal displacement of each point of the centre line at fixed
        weights (docs/numerics.md). Returns (Juu, Juw, Jww) [pN·s/µm, pN·s, pN·s·µm], symmetric
        positive semi-definite."""
        proj = wp.identity(n=3, dtype=real)
        proj[2, 2] = real(0.0)
        nx = g.cross_matrix(n)
        pn = proj * nx
        npn = nx * pn
        ez = vec(real(0.0), real(0.0), real(1.0))
        a = wp.cross(n, ez)
        cuu = proj * m0 + wp.outer(ez, ez) * (stiff_dt * k0)
        cuw = pn * (-m1) + wp.outer(ez, a) * (stiff_dt * k1)
        cww = npn * (-m2) + wp.outer(a, a) * (stiff_dt * k2)
        return cuu, cuw, cww

    @wp.kernel
    def substrate_forces(
        # Model (one per world):
        params: wp.array(dtype=SubstrateParams),
        stiff_dt: real,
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
        normal-stiffness blocks added to ``jac_*``. ``energy`` may be empty."""
        i = wp.tid()
        w, base, live = g.world_slot(i, x.shape[0], count)
        if not live:
            return
        sp = params[w]
        xi = x[i]
        ni = n[i]
        h = real(0.5) * length[i]
        stiff = int(0)
        if stiff_dt > real(0.0):
            stiff = 1
        e_el, f_el, s_el, e_ad, f_ad, s_ad, m0, m1, m2, k0, k1, k2 = substrate_integrals(xi[2], ni[2], h, sp, stiff)
        ez = vec(real(0.0), real(0.0), real(1.0))
        f[i] = f[i] + ez * (f_el + f_ad)
        m[i] = m[i] + wp.cross(ni, ez) * (s_el + s_ad)
        if energy.shape[0] > 0:
            energy[i] = energy[i] + e_el + e_ad
        cuu, cuw, cww = substrate_blocks(ni, m0, m1, m2, k0, k1, k2, stiff_dt)
        jac_uu[i] = jac_uu[i] + cuu
        jac_uw[i] = jac_uw[i] + cuw
        jac_ww[i] = jac_ww[i] + cww

    @wp.kernel
    def substrate_batch(
        # Model:
        part: int,
        sp: SubstrateParams,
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
        e_el, f_el, s_el, e_ad, f_ad, s_ad, m0, m1, m2, k0, k1, k2 = substrate_integrals(xi[2], ni[2], h, sp, 0)
        if part == 2:
            cuu, cuw, cww = substrate_blocks(ni, m0, m1, m2, k0, k1, k2, real(0.0))
            energy[i] = real(0.0)
            f[i] = -(cuu * u[i] + cuw * omega[i])
            m[i] = -(wp.transpose(cuw) * u[i] + cww * omega[i])
        else:
            if part == 0:
                energy[i] = e_el
                f[i] = ez * f_el
                m[i] = wp.cross(ni, ez) * s_el
            else:
                energy[i] = e_ad
                f[i] = ez * f_ad
                m[i] = wp.cross(ni, ez) * s_ad

    @wp.kernel
    def substrate_virial(
        # Model (one per world):
        params: wp.array(dtype=SubstrateParams),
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
        density f(s) ẑ with ∫f = F_z and ∫s f = S (the moment's magnitude, Heaviside point
        force at s₀ included), so W = S n_∥ ⊗ ẑ − z F_z ẑ ⊗ ẑ. Friction (19, viscous): the drag
        density −η₁ a(s)/R · P(u + ω × s n̂) (P: tangential projector) at r(s), bilinear in s, so
        summed exactly through the density's moments (``substrate_integrals``)."""
        i = wp.tid()
        w, base, live = g.world_slot(i, x.shape[0], count)
        if not live:
            return
        sp = params[w]
        xi = x[i]
        ni = n[i]
        h = real(0.5) * length[i]
        e_el, f_el, s_el, e_ad, f_ad, s_ad, m0, m1, m2, k0, k1, k2 = substrate_integrals(xi[2], ni[2], h, sp, 0)
        fz = f_el + f_ad
        mu = s_el + s_ad
        ez = vec(real(0.0), real(0.0), real(1.0))
        npar = vec(ni[0], ni[1], real(0.0))
        w_int[i] = w_int[i] + wp.outer(npar * mu - ez * (xi[2] * fz), ez)
        # the drag density −ζ(s) P(u + s ω × n̂) acting at r(s) = s n_∥ − z ẑ, summed through its moments
        pu = vec(u[i][0], u[i][1], real(0.0))
        wn = wp.cross(omega[i], ni)
        pw = vec(wn[0], wn[1], real(0.0))
        rz = ez * (-xi[2])
        acc = -(wp.outer(rz, pu) * m0 + (wp.outer(npar, pu) + wp.outer(rz, pw)) * m1 + wp.outer(npar, pw) * m2)
        w_vis[i] = w_vis[i] + acc

    class K:
        pass

    k = K()
    k.SubstrateParams = SubstrateParams
    k.substrate_virial = substrate_virial
    k.substrate_integrals = substrate_integrals
    k.substrate_blocks = substrate_blocks
    k.substrate_forces = substrate_forces
    k.substrate_batch = substrate_batch
    return k
