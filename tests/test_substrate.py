"""Cell–substrate elastic (7–9), adhesion (10–12) and friction (15–16) by quadrature."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.model import flat_equilibrium_overlap

R, E0 = 0.8, 300.0


def params(**kw):
    return wf.Parameters(substrate=wf.SubstrateParams(**kw))


def energy(part, p, x, n, L):
    return wf.evaluate_substrate([x], [n], [L], part=part, params=p).energy[0]


def pint(k, alpha, a, c, s1, s2):
    """∫_{s1}^{s2} s^k (a − c s)^α ds in closed form (k = 0, 1; a − c s ≥ 0 on the interval)."""
    if s2 <= s1:
        return 0.0
    if abs(c) < 1e-14:
        return a**alpha * (s2 ** (k + 1) - s1 ** (k + 1)) / (k + 1)
    t1, t2 = max(a - c * s1, 0.0), max(a - c * s2, 0.0)
    if k == 0:
        return (t1 ** (alpha + 1) - t2 ** (alpha + 1)) / ((alpha + 1) * c)
    return (a * (t1 ** (alpha + 1) - t2 ** (alpha + 1)) / (alpha + 1)
            - (t1 ** (alpha + 2) - t2 ** (alpha + 2)) / (alpha + 2)) / c**2


def closed_form(p, z, c, L, Rc=0.5, Ec=30e3):
    """Closed forms on the contact interval (δ linear in s, no regularisation) of docs/model.md §6:
    returns (E_el, F_el, S_el, E_ad, F_ad, S_ad) — energies (7) (hard core included) and
    −Σ₀A (10), z-forces ∫f ds and first moments ∫ s f ds of the force density, the Heaviside
    point force −Σ₀πR|n_z| at s₀ included in F_ad, S_ad."""
    sig = p.substrate.adhesion
    h = L / 2
    a0 = R - z
    dc = R - Rc
    if abs(c) < 1e-14:
        sa, sb = (-h, h) if a0 > 0 else (0, 0)
    else:
        s0 = a0 / c
        sa, sb = (-h, min(h, s0)) if c > 0 else (max(-h, s0), h)
    if sb <= sa:
        return (0.0,) * 6
    pp, q, sr = 1 - c * c, c * c, np.sqrt(R)
    if abs(c) < 1e-14:
        soft, core = ((sa, sb), (0, 0)) if a0 <= dc else ((0, 0), (sa, sb))
    else:
        sc = min(max((a0 - dc) / c, sa), sb)
        soft, core = ((sc, sb), (sa, sc)) if c > 0 else ((sa, sc), (sc, sb))
    es = E0 * sr * (sr * pp * dc**2 + 4 / 3 * q * dc**1.5)     # soft integrand at δ_c
    fs = E0 * sr * (2 * sr * pp * dc + 2 * q * dc**0.5)        # its slope
    out = []
    for k in (0, 1):  # k = 0: energy and force; k = 1: first moment
        I = lambda al, iv: pint(k, al, a0, c, *iv)                 # noqa: E731  ∫ s^k δ^α
        J = lambda al, iv: pint(k, al, a0 - dc, c, *iv)            # noqa: E731  ∫ s^k (δ − δ_c)^α
        e = (E0 * sr * (sr * pp * I(2, soft) + 4 / 3 * q * I(1.5, soft))
             + es * J(0, core) + fs * J(1, core) + Ec * sr * (sr * pp * J(2, core) + 4 / 3 * q * J(1.5, core)))
        f = (E0 * sr * (2 * sr * pp * I(1, soft) + 2 * q * I(0.5, soft))
             + fs * J(0, core) + Ec * sr * (2 * sr * pp * J(1, core) + 2 * q * J(0.5, core)))
        ea = -sig * (sr * pp * I(0.5, (sa, sb)) + (np.pi * R * q * (sb - sa) if k == 0 else 0.0))
        fa = -sig * 0.5 * sr * pp * I(-0.5, (sa, sb))
        out.append((e, f, ea, fa))
    (e_el, f_el, e_ad, f_ad), (_, s_el, _, s_ad) = out
    if abs(c) >= 1e-14 and -h < a0 / c < h:  # Heaviside point force at s₀
        fh = -sig * np.pi * R * abs(c)
        f_ad += fh
        s_ad += a0 / c * fh
    return e_el, f_el, s_el, e_ad, f_ad, s_ad


def test_flat_cell_analytic():
    p = params()
    z, L = 0.75, 2.0
    d = R - z
    el = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="elastic", params=p)
    ad = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="adhesion", params=p)
    np.testing.assert_allclose(el.energy[0], E0 * R * d * d * L, rtol=1e-12)
    np.testing.assert_allclose(el.force[0], [0, 0, 2 * E0 * R * d * L], rtol=1e-12)
    sig = p.substrate.adhesion
    np.testing.assert_allclose(ad.energy[0], -sig * np.sqrt(R * d) * L, rtol=1e-12)
    np.testing.assert_allclose(ad.force[0], [0, 0, -0.5 * sig * np.sqrt(R / d) * L], rtol=1e-12)
    np.testing.assert_allclose(el.moment, 0, atol=1e-12)


def test_vertical_cell_is_hertz_sphere():
    """A vertical cell touches by its tip: E_el = 8/15 E₀R^½δ^{5/2}, the Hertz sphere."""
    p = params(quadrature_points=32)
    d, L = 0.1, 2.0
    z = L / 2 + R - d
    el = energy("elastic", p, [0, 0, z], [0, 0, 1], L)
    np.testing.assert_allclose(el, 8 / 15 * E0 * np.sqrt(R) * d**2.5, rtol=1e-6)


def random_cells(rng, count, zlo=-0.6):
    """Cells tilted in a random vertical plane, lengths 0.5–3.6 µm, heights from deep in the
    hard core (δ up to R − z = 0.6 µm + tilt) to just touching."""
    out = []
    while len(out) < count:
        th = rng.uniform(-np.pi / 2, np.pi / 2)
        c = np.sin(th)
        n = np.array([np.cos(th) * np.cos(0.7), np.cos(th) * np.sin(0.7), c])
        L = rng.uniform(0.5, 3.6)
        z = rng.uniform(R + zlo, R + 0.5 * L * abs(c))
        if closed_form(params(), z, c, L)[0] > 0:
            out.append((np.array([0.3, -0.2, z]), n, L))
    return out


@pytest.mark.parametrize("points", [8, 32])
def test_z_force_is_height_gradient(points, rng):
    """docs/model.md §6 Decision (2026-12-15): F = −∂E/∂z ẑ. Reference: central differences of the
    closed-form energies (7) and (10) with the hard core (no regularisation). With the
    clustered rule the elastic part is exact to round-off at 32 points."""
    p = params(quadrature_points=points, adhesion_regularization=0.0)
    tol_el, tol_ad = (1e-9, 1e-7) if points == 8 else (1e-9, 1e-9)
    for x, n, L in random_cells(rng, 40):
        el = wf.evaluate_substrate([x], [n], [L], part="elastic", params=p)
        ad = wf.evaluate_substrate([x], [n], [L], part="adhesion", params=p)
        hz = 1e-6
        up, dn = closed_form(p, x[2] + hz, n[2], L), closed_form(p, x[2] - hz, n[2], L)
        fz_el = -(up[0] - dn[0]) / (2 * hz)
        fz_ad = -(up[3] - dn[3]) / (2 * hz)
        assert el.force[0][:2].tolist() == [0.0, 0.0] and ad.force[0][:2].tolist() == [0.0, 0.0]
        np.testing.assert_allclose(el.force[0][2], fz_el, rtol=max(tol_el, 1e-7), atol=1e-6)
        np.testing.assert_allclose(ad.force[0][2], fz_ad, rtol=tol_ad, atol=1e-5)


@pytest.mark.parametrize("points", [8, 32])
def test_moment_is_lever_arm_integral(points, rng):
    """M = ∫ (s n̂) × f(s) ẑ ds (eqs. 9, 12), the weights not differentiated; reference: the
    closed form of the first moment of the force density on the contact interval, the
    Heaviside point force at s₀ included. The moment is ⊥ n̂ and ⊥ ẑ."""
    p = params(quadrature_points=points, adhesion_regularization=0.0)
    tol_el, tol_ad = (1e-12, 1e-8) if points == 8 else (1e-12, 1e-11)
    for x, n, L in random_cells(rng, 40):
        cf = closed_form(p, x[2], n[2], L)
        axis = np.cross(n, [0.0, 0.0, 1.0])
        for part, ref, f_ref, tol in (("elastic", cf[2], cf[1], tol_el), ("adhesion", cf[5], cf[4], tol_ad)):
            m = wf.evaluate_substrate([x], [n], [L], part=part, params=p).moment[0]
            np.testing.assert_allclose(m, ref * axis, rtol=0, atol=tol * max(abs(f_ref), 1.0) * L + 1e-9)
            assert abs(m @ n) < 1e-9 * max(1.0, abs(ref)) and abs(m[2]) < 1e-9 * max(1.0, abs(ref))


def test_heaviside_point_force_at_lift_off():
    """The H-term of (10): force −Σ₀πR|n_z| (not −Σ₀πR n_z² as printed in (11)) acting at s₀,
    so its moment is s₀ n̂ × ẑ times that force; nothing when the contact reaches both ends."""
    sig, th, L = 10.0, 0.6, 3.0
    c = np.sin(th)
    n = np.array([np.cos(th), 0, c])
    p = params(adhesion=sig, adhesion_regularization=0.0, quadrature_points=16)
    z = R + 0.3 * L / 2 * c  # s₀ inside the centre line
    s0 = (R - z) / c
    ad = wf.evaluate_substrate([[0, 0, z]], [n], [L], part="adhesion", params=p)
    fa = -sig * 0.5 * np.sqrt(R) * (1 - c * c) * pint(0, -0.5, R - z, c, -L / 2, s0)
    sa = -sig * 0.5 * np.sqrt(R) * (1 - c * c) * pint(1, -0.5, R - z, c, -L / 2, s0)
    fh = -sig * np.pi * R * abs(c)
    np.testing.assert_allclose(ad.force[0][2], fa + fh, rtol=1e-9)
    np.testing.assert_allclose(ad.moment[0], (sa + s0 * fh) * np.cross(n, [0, 0, 1]), rtol=1e-9)
    # contact along the whole cell (both ends below R): no point force
    z2 = R - 0.05 - L / 2 * c
    ad2 = wf.evaluate_substrate([[0, 0, z2]], [n], [L], part="adhesion", params=p)
    fa2 = -sig * 0.5 * np.sqrt(R) * (1 - c * c) * pint(0, -0.5, R - z2, c, -L / 2, L / 2)
    np.testing.assert_allclose(ad2.force[0][2], fa2, rtol=1e-6)


@pytest.mark.parametrize("th", [0.0, 0.05, 0.3, 1.0, np.pi / 2])
def test_quadrature_converges_to_closed_form(th):
    """Energies, forces and moments against the closed form, soft and hard-core contacts:
    the rule in √δ (√(δ − δ_c) on the core part) is exact for the power-law integrands of
    the soft shell once it has 3 points; on a core part the adhesion's δ^{±1/2} is smooth
    and converges exponentially; a flat cell is exact for any number."""
    L = 3.0
    c = np.sin(th)
    n = [np.cos(th), 0, c]
    for depth in (0.1, 0.45):  # soft shell only; into the hard core (δ_c = 0.3 µm)
        z = R - depth + 0.3 * c * L / 2  # contact interval ends inside the cell when tilted
        errs = []
        for q in (1, 2, 4, 8, 16):
            p = params(quadrature_points=q, adhesion_regularization=0.0)
            ref = closed_form(p, z, c, L)
            el = wf.evaluate_substrate([[0, 0, z]], [n], [L], part="elastic", params=p)
            ad = wf.evaluate_substrate([[0, 0, z]], [n], [L], part="adhesion", params=p)
            got = (el.energy[0], el.force[0][2], ad.energy[0], ad.force[0][2])
            want = (ref[0], ref[1], ref[3], ref[4])
            errs.append(max(abs(g - w) / abs(w) for g, w in zip(got, want)))
        assert errs[2] < (1e-5 if depth == 0.1 else 1e-3) and errs[4] < 1e-11, errs
        if th == 0.0:
            assert max(errs) < 1e-12, errs


def test_hard_core_continuous_in_value_and_slope():
    """Past δ_c = R − R_c the integrand of (7) continues with matching value and slope plus
    the E_c form (docs/model.md §6 Decision, 2026-12-15): energy and force of a flat cell are
    continuous at δ_c; past it the flat-cell force is 2E₀R δ_c L + 2E_c R (δ − δ_c) L."""
    L, dc = 2.0, R - 0.5
    p = params()
    fz = lambda d: wf.evaluate_substrate([[0, 0, R - d]], [[1, 0, 0]], [L], part="elastic", params=p)  # noqa: E731
    for eps in (1e-5, 1e-7):
        lo, hi = fz(dc - eps), fz(dc + eps)
        assert abs(hi.energy[0] - lo.energy[0]) < 2 * eps * hi.force[0][2] * 1.001
        np.testing.assert_allclose(hi.force[0][2], lo.force[0][2], rtol=2 * eps * (1 + 30e3 / E0) / dc)
    # the analytic flat-cell law on both sides
    for d in (0.1, 0.3, 0.35, 0.5):
        e = fz(d)
        x = max(d - dc, 0.0)
        soft = 2 * E0 * R * min(d, dc) * L
        core = 2 * 30e3 * R * x * L
        np.testing.assert_allclose(e.force[0][2], soft + core, rtol=1e-12)
        np.testing.assert_allclose(e.energy[0], E0 * R * L * (min(d, dc) ** 2 + 2 * dc * x) + 30e3 * R * L * x * x,
                                   rtol=1e-12)


def test_flat_rest_overlap_balances_the_load():
    """flat_equilibrium_overlap: zero net z-force of a flat cell, in the shell and (large Σ₀)
    with the hard core carrying part of the load."""
    for sig in (1.0, 150.0, 450.0, 2000.0):
        p = params(adhesion=sig)
        z = R - flat_equilibrium_overlap(p)
        fz = sum(wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [2.0], part=pt, params=p).force[0][2]
                 for pt in ("elastic", "adhesion"))
        assert abs(fz) < 1e-7 * 2 * 30e3 * R * 2.0, (sig, fz)


def flat_rest_height(p, L):
    """Height of a flat cell where elastic (8) balances adhesion (11)."""
    return R - flat_equilibrium_overlap(p)


@pytest.mark.parametrize("sigma", [150.0, 450.0])
def test_flat_cell_at_rest_is_stable_against_tilt(sigma):
    """A flat cell at its adhesive rest height, tilted by ±θ about any horizontal axis,
    feels a moment that turns it back (M·(n̂ × ẑ) has the sign of −n_z), for newborn to
    dividing lengths, at the default Σ₀ and at 3× it; up to tilts where one end has lifted."""
    p = params(adhesion=sigma)
    for L in (0.5, 1.0, 1.8, 3.6):
        z = flat_rest_height(p, L)
        f0 = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="elastic", params=p).force[0][2]
        f0 += wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="adhesion", params=p).force[0][2]
        assert abs(f0) < 1e-6 * 2 * E0 * R * L
        for th in (1e-4, 1e-2, 0.05, 0.2, -0.05):
            for phi in (0.0, 1.1):
                n = [np.cos(th) * np.cos(phi), np.cos(th) * np.sin(phi), np.sin(th)]
                m = sum(wf.evaluate_substrate([[0, 0, z]], [n], [L], part=part, params=p).moment[0]
                        for part in ("elastic", "adhesion"))
                axis = np.cross(n, [0, 0, 1])
                assert np.sign(m @ axis) == -np.sign(th), (L, th, phi, m)


def test_adhesion_finite_as_flat_cell_touches_down():
    """δ → 0⁺ for a flat cell: force bounded by 3/2 Σ₀R^½L/√δ_reg, and continuous."""
    p = params()
    L = 2.0
    deltas = np.logspace(-12, -1, 60)
    f = np.array([wf.evaluate_substrate([[0, 0, R - d]], [[1, 0, 0]], [L], part="adhesion", params=p).force[0][2]
                  for d in deltas])
    assert np.all(np.isfinite(f))
    bound = 1.5 * p.substrate.adhesion * np.sqrt(R) * L / np.sqrt(0.01)
    assert np.abs(f).max() <= bound * (1 + 1e-12)
    above = wf.evaluate_substrate([[0, 0, R + 1e-9]], [[1, 0, 0]], [L], part="adhesion", params=p)
    assert above.force[0][2] == 0 and above.energy[0] == 0


def test_friction_flat_cell_analytic_and_dissipative(rng):
    p = params()
    z, L = 0.75, 2.0
    d = R - z
    u = np.array([0.3, -0.1, 0.2])
    fr = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="friction", velocities=[u], params=p)
    zeta = 2e5 * np.sqrt(R * d) / R * L
    np.testing.assert_allclose(fr.force[0], -zeta * np.array([u[0], u[1], 0]), rtol=1e-10)
    for _ in range(20):
        th = rng.uniform(-1.5, 1.5)
        n = [np.cos(th), 0, np.sin(th)]
        uu, ww = rng.normal(size=3), rng.normal(size=3)
        ww -= np.dot(ww, n) * np.asarray(n)
        e = wf.evaluate_substrate([[0, 0, R - 0.05]], [n], [2.5], part="friction", velocities=[uu],
                                  angular_velocities=[ww], params=p)
        power = e.force[0] @ uu + e.moment[0] @ ww
        assert power <= 1e-9


def test_no_contact_no_force():
    p = params()
    for n in ([1, 0, 0], [0, 0, 1], [0.6, 0, 0.8]):
        x = [0, 0, R + 0.5 * 3.0 * abs(n[2]) + 1e-6]
        for part in ("elastic", "adhesion", "friction"):
            e = wf.evaluate_substrate([x], [n], [3.0], part=part, velocities=[[1, 1, 1]], params=p)
            assert np.all(e.force == 0) and np.all(e.moment == 0) and e.energy[0] == 0
