"""Cell–substrate elastic (7–9), adhesion (10–12) and friction (15–16) by quadrature."""
import numpy as np
import pytest

import warpfilm as wf
from conftest import fd_force_moment

R, E0 = 0.8, 300.0


def params(**kw):
    return wf.Parameters(substrate=wf.SubstrateParams(**kw))


def energy(part, p, x, n, L):
    return wf.evaluate_substrate([x], [n], [L], part=part, params=p).energy[0]


def closed_form(p, z, c, L):
    """Closed forms of (7) and (10) on the contact interval (δ linear in s), no regularisation."""
    s = p.substrate
    h = L / 2
    a0 = R - z
    if abs(c) < 1e-14:
        sa, sb = (-h, h) if a0 > 0 else (0, 0)
    else:
        s0 = a0 / c
        sa, sb = (-h, min(h, s0)) if c > 0 else (max(-h, s0), h)
    if sb <= sa:
        return 0.0, 0.0
    da, db = a0 - c * sa, a0 - c * sb
    pp, q = 1 - c * c, c * c

    def integ(F, phi):  # ∫ φ(δ(s)) ds, F the antiderivative of φ
        if abs(c) < 1e-14:
            return (sb - sa) * phi(da)
        return abs(F(da) - F(db)) / abs(c)

    i2 = integ(lambda d: d**3 / 3, lambda d: d**2)
    i32 = integ(lambda d: 0.4 * d**2.5, lambda d: d**1.5)
    i12 = integ(lambda d: 2 / 3 * d**1.5, lambda d: d**0.5)
    e_el = E0 * np.sqrt(R) * (np.sqrt(R) * pp * i2 + 4 / 3 * q * i32)
    e_ad = -s.adhesion * (np.sqrt(R) * pp * i12 + np.pi * R * q * (sb - sa))
    return e_el, e_ad


def test_flat_cell_analytic():
    p = params()
    z, L = 0.75, 2.0
    d = R - z
    el = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="elastic", params=p)
    ad = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [L], part="adhesion", params=p)
    np.testing.assert_allclose(el.energy[0], E0 * R * d * d * L, rtol=1e-12)
    np.testing.assert_allclose(el.force[0], [0, 0, 2 * E0 * R * d * L], rtol=1e-12)
    np.testing.assert_allclose(ad.energy[0], -10.0 * np.sqrt(R * d) * L, rtol=1e-12)
    np.testing.assert_allclose(ad.force[0], [0, 0, -0.5 * 10.0 * np.sqrt(R / d) * L], rtol=1e-12)
    np.testing.assert_allclose(el.moment, 0, atol=1e-12)


def test_vertical_cell_is_hertz_sphere():
    """A vertical cell touches by its tip: E_el = 8/15 E₀R^½δ^{5/2}, the Hertz sphere."""
    p = params(quadrature_points=32)
    d, L = 0.1, 2.0
    z = L / 2 + R - d
    el = energy("elastic", p, [0, 0, z], [0, 0, 1], L)
    np.testing.assert_allclose(el, 8 / 15 * E0 * np.sqrt(R) * d**2.5, rtol=1e-6)


@pytest.mark.parametrize("part", ["elastic", "adhesion"])
def test_force_moment_equal_energy_gradient(part, rng):
    p = params(quadrature_points=8)
    cases = 0
    while cases < 30:
        th = rng.uniform(-np.pi / 2, np.pi / 2)
        n = np.array([np.cos(th), 0.0, np.sin(th)])
        n = np.array([n[0] * np.cos(0.7), n[0] * np.sin(0.7), n[2]])
        L = rng.uniform(0.5, 3.6)
        z = rng.uniform(R - 0.3, R + 0.5 * L * abs(n[2]))
        x = np.array([0.3, -0.2, z])
        ev = wf.evaluate_substrate([x], [n], [L], part=part, params=p)
        if ev.energy[0] == 0:
            continue
        cases += 1
        f, m = fd_force_moment(lambda xx, nn: energy(part, p, xx, nn, L), x, n, h=1e-7, ha=1e-7)
        sc = max(1.0, np.abs(ev.force).max())
        np.testing.assert_allclose(ev.force[0], f, atol=1e-5 * sc)
        np.testing.assert_allclose(ev.moment[0], m, atol=1e-5 * sc * L)


def test_heaviside_term_force_is_gradient():
    """MODEL.md §6 Decision: the H-term of (10) gives F_z = −Σ₀πR|n_z| (not −Σ₀πR n_z²)."""
    p = params(adhesion=10.0)
    th = 0.6
    n = [np.cos(th), 0, np.sin(th)]
    L = 3.0
    z = R + 0.3 * L / 2 * np.sin(th)  # s₀ inside the centre line
    sig = 10.0
    ad = wf.evaluate_substrate([[0, 0, z]], [n], [L], part="adhesion", params=p)
    p0 = params(adhesion=10.0)
    # the R^½|n_par|² √δ part, by finite differences of its closed form
    def e_sqrt(zz):
        e_el, e_ad = closed_form(p0, zz, np.sin(th), L)
        h = 0.5 * L
        s0 = (R - zz) / np.sin(th)
        return e_ad + sig * np.pi * R * np.sin(th) ** 2 * (min(h, s0) + h)
    fz_sqrt = -(e_sqrt(z + 1e-7) - e_sqrt(z - 1e-7)) / 2e-7
    np.testing.assert_allclose(ad.force[0][2], fz_sqrt - sig * np.pi * R * abs(np.sin(th)), rtol=1e-4)


@pytest.mark.parametrize("th", [0.0, 0.05, 0.3, 1.0, np.pi / 2])
def test_quadrature_converges_to_closed_form(th):
    L = 3.0
    c = np.sin(th)
    z = R - 0.1 + 0.3 * c * L / 2  # contact interval ends inside the cell when tilted
    n = [np.cos(th), 0, c]
    errs = []
    for q in (1, 2, 4, 8, 16, 32):
        p = params(quadrature_points=q, adhesion_regularization=0.0)
        ref_el, ref_ad = closed_form(p, z, c, L)
        e_el = energy("elastic", p, [0, 0, z], n, L)
        e_ad = energy("adhesion", p, [0, 0, z], n, L)
        errs.append(abs(e_el - ref_el) / abs(ref_el) + abs(e_ad - ref_ad) / abs(ref_ad))
    # algebraic convergence where δ → 0 at an interval end (√δ, δ^{3/2} integrands)
    assert errs[-1] < 2e-4, errs
    assert errs[-1] <= 0.2 * errs[2] + 1e-14, errs
    if th == 0.0:  # flat: constant integrand, exact for any number of points
        assert max(errs) < 1e-12, errs


def test_adhesion_finite_as_flat_cell_touches_down():
    """δ → 0⁺ for a flat cell: force bounded by 3/2 Σ₀R^½L/√δ_reg, and continuous."""
    p = params()
    L = 2.0
    deltas = np.logspace(-12, -1, 60)
    f = np.array([wf.evaluate_substrate([[0, 0, R - d]], [[1, 0, 0]], [L], part="adhesion", params=p).force[0][2]
                  for d in deltas])
    assert np.all(np.isfinite(f))
    bound = 1.5 * 10.0 * np.sqrt(R) * L / np.sqrt(0.01)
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
