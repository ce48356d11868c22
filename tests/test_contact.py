"""Cell–cell Hertz contact, docs/model.md eqs. (1)–(2)."""
import numpy as np
import pytest
from conftest import fd_force_moment, rot

import warpfilm as wf

P = wf.Parameters()
R, RC, E0, EC = 0.8, 0.5, 300.0, 30e3
DC = R - RC


def pair_energy(x, n, lengths, params=P):
    return wf.evaluate_cell_contact(x, n, lengths, params).energy.sum()


def hertz_force(delta):
    if delta <= 0:
        return 0.0
    if delta < DC:
        return 2.5 * E0 * np.sqrt(R) * delta**1.5
    return 2.5 * (E0 * np.sqrt(R) * DC**1.5 + EC * np.sqrt(R) * (delta - DC) ** 1.5)


@pytest.mark.parametrize("delta", [0.05, 0.2, 0.299, 0.301, 0.35, 0.45])
def test_parallel_cells_analytic(delta):
    """Two parallel cells at centre-line distance 2R − δ: |F| from eq. (1), no moment."""
    x = np.array([[0, 0, 0], [0.0, 2 * R - delta, 0]])
    n = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    ev = wf.evaluate_cell_contact(x, n, [2.0, 2.0])
    np.testing.assert_allclose(ev.force[1], [0, hertz_force(delta), 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ev.force[0], -ev.force[1], atol=1e-12)
    np.testing.assert_allclose(ev.moment, 0, atol=1e-9)


def configs(rng, k):
    """Random touching pairs spanning both Hertz branches and the switch."""
    out = []
    while len(out) < k:
        n1, n2 = rng.normal(size=3), rng.normal(size=3)
        n1 /= np.linalg.norm(n1)
        n2 /= np.linalg.norm(n2)
        l1, l2 = rng.uniform(0.5, 3.6, size=2)
        x1 = rng.normal(size=3)
        x2 = x1 + rng.normal(size=3) * 1.2
        ev = wf.evaluate_cell_contact([x1, x2], [n1, n2], [l1, l2])
        if ev.energy.sum() > 0:
            # keep pairs clearly non-parallel (the arm blend band is tested separately)
            if np.linalg.norm(np.cross(n1, n2)) > 0.05:
                out.append((np.array([x1, x2]), np.array([n1, n2]), np.array([l1, l2])))
    return out


def test_force_and_moment_are_energy_gradient(rng):
    for x, n, ln in configs(rng, 25):
        ev = wf.evaluate_cell_contact(x, n, ln)
        for i in range(2):
            def e_of(xi, ni, i=i):
                xx, nn = x.copy(), n.copy()
                xx[i], nn[i] = xi, ni
                return pair_energy(xx, nn, ln)

            f, m = fd_force_moment(e_of, x[i], n[i], h=1e-7, ha=1e-7)
            scale = max(1.0, np.abs(ev.force).max())
            np.testing.assert_allclose(ev.force[i], f, atol=2e-5 * scale)
            np.testing.assert_allclose(ev.moment[i], m, atol=2e-5 * scale * 3)


def test_switch_point_continuity():
    """Force and energy continuous across δ = δ_c (the hard-core switch)."""
    eps = 1e-9
    x = lambda d: np.array([[0, 0, 0], [0, 2 * R - d, 0]])  # noqa: E731
    n = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    lo = wf.evaluate_cell_contact(x(DC - eps), n, [1, 1])
    hi = wf.evaluate_cell_contact(x(DC + eps), n, [1, 1])
    np.testing.assert_allclose(lo.force, hi.force, atol=1e-5)
    np.testing.assert_allclose(lo.energy, hi.energy, atol=1e-7)


def test_equal_opposite_and_angular_momentum(rng):
    for x, n, ln in configs(rng, 20):
        ev = wf.evaluate_cell_contact(x, n, ln)
        np.testing.assert_allclose(ev.force[0], -ev.force[1], atol=1e-12)
        # total torque about the origin vanishes: the pair force acts along the contact line
        tot = ev.moment.sum(0) + np.cross(x[0], ev.force[0]) + np.cross(x[1], ev.force[1])
        np.testing.assert_allclose(tot, 0, atol=1e-8 * max(1, np.abs(ev.force).max()))


def test_zero_beyond_contact(rng):
    for _ in range(30):
        x1 = rng.normal(size=3)
        n1, n2 = rng.normal(size=3), rng.normal(size=3)
        off = rng.normal(size=3)
        off = off / np.linalg.norm(off) * rng.uniform(2 * R + 3.6 + 1e-6, 10)
        ev = wf.evaluate_cell_contact([x1, x1 + off], [n1, n2], [3.6, 3.6])
        assert np.all(ev.force == 0) and np.all(ev.energy == 0)
    # just outside: tip-to-tip at distance 2R + 1e-9
    ev = wf.evaluate_cell_contact([[0, 0, 0], [2.0 + 2 * R + 1e-9, 0, 0]], [[1, 0, 0], [1, 0, 0]], [2, 2])
    assert np.all(ev.force == 0)


def test_translation_rotation_invariance(rng):
    for x, n, ln in configs(rng, 10):
        ev = wf.evaluate_cell_contact(x, n, ln)
        ax, ang, t = rng.normal(size=3), rng.uniform(0, 6), rng.normal(size=3) * 5
        xr = np.array([rot(v, ax, ang) for v in x]) + t
        nr = np.array([rot(v, ax, ang) for v in n])
        evr = wf.evaluate_cell_contact(xr, nr, ln)
        np.testing.assert_allclose(evr.energy, ev.energy, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(evr.force, [rot(v, ax, ang) for v in ev.force], atol=1e-8)
        np.testing.assert_allclose(evr.moment, [rot(v, ax, ang) for v in ev.moment], atol=1e-8)


def test_float32_close_to_float64(rng):
    for x, n, ln in configs(rng, 10):
        a = wf.evaluate_cell_contact(x, n, ln, precision="float64")
        b = wf.evaluate_cell_contact(x, n, ln, precision="float32")
        np.testing.assert_allclose(b.force, a.force, atol=2e-3 * max(1, np.abs(a.force).max()))


def test_batch_matches_single(rng):
    cs = configs(rng, 4)
    xb = np.stack([c[0] for c in cs])
    nb = np.stack([c[1] for c in cs])
    lb = np.stack([c[2] for c in cs])
    evb = wf.evaluate_cell_contact(xb, nb, lb)
    for b, (x, n, ln) in enumerate(cs):
        ev = wf.evaluate_cell_contact(x, n, ln)
        np.testing.assert_array_equal(evb.force[b], ev.force)


def test_hash_grid_term_matches_brute_force(rng):
    """The simulation's hash-grid contact term finds every contact the all-pairs loop finds."""
    p = wf.Parameters(numerics=wf.NumericsParams(precision="float64"))
    for trial in range(4):
        k = 120
        x = rng.uniform(-6, 6, size=(k, 3))
        x[:, 2] = rng.uniform(0, 6, size=k) + 0.5 * trial
        n = rng.normal(size=(k, 3))
        ln = rng.uniform(0, 3.6, size=k)
        model = wf.Model(p, effects=["cell_contact"], box=wf.Box((-20, -20, -5), (20, 20, 20)), device="cpu")
        sim = wf.Simulation(model, capacity=256)
        sim.add_cells(x, n, ln)
        sim.solver.eval_forces(sim.state)
        f = sim.acc.f.numpy()[:k]
        m = sim.acc.m.numpy()[:k]
        ev = wf.evaluate_cell_contact(x, n, ln, p)
        assert np.count_nonzero(np.abs(ev.force).sum(1)) > 20
        np.testing.assert_allclose(f, ev.force, atol=1e-9 * max(1, np.abs(ev.force).max()))
        np.testing.assert_allclose(m, ev.moment, atol=1e-9 * max(1, np.abs(ev.force).max()))


def _line_params():
    return wf.Parameters(numerics=wf.NumericsParams(contact_law="line"))


def test_line_contact_law_for_parallel_cells():
    """numerics.contact_law = "line": parallel overlapping cells feel π/4 E₀ m δ along the normal
    (docs/model.md §3 variant), m the overlap length; past δ_c the core continues it; the point law
    is unchanged. The energy is ∝ m, so where shifting a cell along the axis changes m (offset
    cells) its gradient has an axial part U/m that slides them apart (none for the centred pair)."""
    c = wf.CellParams()
    for offset, m in ((0.0, 2.0), (1.0, 1.0)):
        for delta in (0.1, 0.25, 0.4):
            x = [[0, 0, 0], [offset, 1.6 - delta, 0]]
            n = [[1, 0, 0], [1, 0, 0]]
            ev = wf.evaluate_cell_contact(x, n, [2.0, 2.0], _line_params())
            dc = c.radius - c.core_radius
            f = np.pi / 4 * m * (c.shell_modulus * min(delta, dc) + c.core_modulus * max(delta - dc, 0.0))
            # exact in float64 (π/4 was float32-rounded, 2.8e-8, before issue 27)
            axial = ev.energy.sum() / m if offset else 0.0
            np.testing.assert_allclose(ev.force[1], [axial, f, 0], rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(ev.force[0], -ev.force[1], atol=1e-12)
    pt = wf.evaluate_cell_contact([[0, 0, 0], [0, 1.5, 0]], [[1, 0, 0]] * 2, [2.0, 2.0])
    hertz = 2.5 * c.shell_modulus * np.sqrt(c.radius) * 0.1**1.5
    np.testing.assert_allclose(pt.force[1][1], hertz, rtol=1e-9)


def test_line_contact_force_is_the_gradient_of_its_energy_along_the_normal():
    x0 = np.array([[0.0, 0, 0], [0.3, 1.45, 0]])
    n = [[1, 0, 0], [1, 0, 0]]
    h = 1e-6
    e = [wf.evaluate_cell_contact(x0 + [[0, 0, 0], [0, s * h, 0]], n, [2.0, 2.5], _line_params()).energy.sum()
         for s in (1, -1)]
    f = wf.evaluate_cell_contact(x0, n, [2.0, 2.5], _line_params()).force[1][1]
    np.testing.assert_allclose(f, -(e[0] - e[1]) / (2 * h), rtol=1e-6)


def test_line_contact_blends_to_the_point_law_outside_the_band():
    """Beyond the parallel tolerance (0.02 rad) the two laws agree; inside, the line law."""
    tilt = 0.05
    n2 = [np.cos(tilt), np.sin(tilt), 0]
    x = [[0, 0, 0], [0, 1.5, 0]]
    a = wf.evaluate_cell_contact(x, [[1, 0, 0], n2], [2.0, 2.0], _line_params()).force
    b = wf.evaluate_cell_contact(x, [[1, 0, 0], n2], [2.0, 2.0]).force
    np.testing.assert_allclose(a, b, atol=1e-12)


# -- near-parallel contacts (docs/model.md §3): U = w U_pt + (1 − w) U_mid inside the band
TOL = wf.NumericsParams().parallel_tolerance


def _tilted(x2, tilt, plane):
    """Cell 1 along x at the origin, cell 2 at x2 tilted by ``tilt`` [rad] towards ``plane``."""
    d = np.array([np.cos(tilt), 0.0, 0.0]) + np.sin(tilt) * np.asarray(plane, float)
    return np.array([[0.0, 0, 0], x2]), np.array([[1.0, 0, 0], d])


def band_configs(rng, k, lo=0.0, hi=2 * TOL):
    """Random overlapping pairs with |n̂₁ × n̂₂| uniform in [lo, hi] (inside, across and just
    outside the blend band), tilted in a random plane."""
    out = []
    while len(out) < k:
        ln = rng.uniform(0.8, 3.6, 2)
        x2 = [rng.uniform(-1.5, 1.5), rng.uniform(1.15, 1.58), rng.uniform(-0.2, 0.2)]
        phi = rng.uniform(0, 2 * np.pi)
        x, n = _tilted(x2, np.arcsin(rng.uniform(lo, hi)), [0, np.cos(phi), np.sin(phi)])
        if wf.evaluate_cell_contact(x, n, ln).energy.sum() > 0:
            out.append((x, n, ln))
    return out


def _net_torque(x, ev):
    return ev.moment[0] + ev.moment[1] + np.cross(x[1] - x[0], ev.force[1])


def test_issue_example_balances_torque():
    """The configuration of issue 19: net torque was 0.053 pN·µm for |F| = 21.2 pN."""
    x, n = np.array([[0.0, 0, 0], [0.5, 1.5, 0]]), np.array([[1, 0, 0], [np.cos(0.01), 0, np.sin(0.01)]])
    ev = wf.evaluate_cell_contact(x, n, [3.0, 3.0])
    assert np.linalg.norm(ev.force[0]) > 20
    np.testing.assert_allclose(_net_torque(x, ev), 0, atol=1e-12 * np.linalg.norm(ev.force[0]))


def test_torque_balance_inside_and_outside_the_band(rng):
    """M_i + M_j + (x_j − x_i) × F_j = 0 to round-off: U depends only on the relative configuration."""
    for x, n, ln in band_configs(rng, 40) + configs(rng, 10):
        for precision, rtol in (("float64", 1e-12), ("float32", 1e-5)):
            ev = wf.evaluate_cell_contact(x, n, ln, precision=precision)
            scale = np.abs(ev.force).max() * (1 + ln.max())
            np.testing.assert_allclose(ev.force[0], -ev.force[1], atol=rtol * scale)
            np.testing.assert_allclose(_net_torque(x, ev), 0, atol=rtol * scale)


def test_near_parallel_force_and_moment_are_the_energy_gradient(rng):
    """Inside the band, across it and outside: force and moment = −∇U by central differences."""
    for x, n, ln in band_configs(rng, 30):
        ev = wf.evaluate_cell_contact(x, n, ln)
        scale = max(1.0, np.abs(ev.force).max())
        for i in range(2):
            def e_of(xi, ni, i=i):
                xx, nn = x.copy(), n.copy()
                xx[i], nn[i] = xi, ni
                return pair_energy(xx, nn, ln)

            f, m = fd_force_moment(e_of, x[i], n[i], h=1e-7, ha=1e-7)
            np.testing.assert_allclose(ev.force[i], f, atol=2e-6 * scale)
            np.testing.assert_allclose(ev.moment[i], m, atol=2e-6 * scale * 3)


@pytest.mark.parametrize("edge", [0.5 * TOL, TOL])
def test_continuous_across_the_band_edges(rng, edge):
    """Energy, force and moment continuous at |n̂₁ × n̂₂| = tol/2 and tol (the smoothstep's ends)."""
    eps = 1e-10
    for _ in range(10):
        ln = rng.uniform(0.8, 3.6, 2)
        x2 = [rng.uniform(-1.5, 1.5), rng.uniform(1.15, 1.5), 0.0]
        phi = rng.uniform(0, 2 * np.pi)
        plane = [0, np.cos(phi), np.sin(phi)]
        a = [wf.evaluate_cell_contact(*_tilted(x2, np.arcsin(edge + sg * eps), plane), ln) for sg in (-1, 1)]
        scale = max(1.0, np.abs(a[0].force).max()) * (1 + ln.max())
        np.testing.assert_allclose(a[0].energy, a[1].energy, atol=1e-7 * scale)
        np.testing.assert_allclose(a[0].force, a[1].force, atol=1e-6 * scale)
        np.testing.assert_allclose(a[0].moment, a[1].moment, atol=1e-6 * scale)


def test_moment_continuous_through_parallel():
    """Tilting cell 2 in the plane of both axes through 0: the point contact's closest point jumps
    from one end to the other (torque ±|F| L/2); the contact energy's moment stays continuous —
    its largest change between samples shrinks with the sample spacing (no jump)."""
    steps = []
    for k in (401, 1601):
        tilts = np.linspace(-2 * TOL, 2 * TOL, k)
        cfg = [_tilted([0.3, 1.4, 0.0], t, [0, 1, 0]) for t in tilts]
        ev = wf.evaluate_cell_contact(np.stack([c[0] for c in cfg]), np.stack([c[1] for c in cfg]),
                                      np.full((k, 2), 3.0))
        assert np.all(np.linalg.norm(ev.force[:, 1], axis=1) > 10)
        steps.append(np.abs(np.diff(ev.moment[:, 1, 2])).max())
    # a jump keeps its size under refinement; a continuous, Lipschitz moment steps 4x less
    assert steps[1] < 0.3 * steps[0], steps


def test_torque_stiffness_bound_of_the_implicit_blocks(rng):
    """|dM/dθ| across the band stays below k_rot = |F| ARM_RATE/tol (|s − s_mid| + |t − t_mid|),
    the torque stiffness the implicit step adds (docs/numerics.md §Integrator)."""
    import warp as wp

    from warpfilm.kernels.geometry import geometry

    g = geometry(wp.float64)

    @wp.kernel
    def rate(x2: wp.array(dtype=wp.vec3d), n2: wp.array(dtype=wp.vec3d), h1: wp.float64, h2: wp.float64,
             tol: wp.float64, out: wp.array(dtype=wp.float64)):
        i = wp.tid()
        z = wp.float64(0.0)
        dist, e, s, t, r = g.segment_contact(wp.vec3d(z, z, z), wp.vec3d(wp.float64(1.0), z, z), h1, x2[i], n2[i], h2,
                                             tol, wp.float64(1.0))
        out[i] = r

    tilts = np.linspace(-2 * TOL, 2 * TOL, 401)
    worst = 0.0
    for _ in range(8):
        ln = rng.uniform(1.0, 3.6, 2)
        x2 = [rng.uniform(-1.5, 1.5), rng.uniform(1.2, 1.55), 0.0]
        phi = rng.uniform(0, 2 * np.pi)
        plane = np.array([0, np.cos(phi), np.sin(phi)])
        cfg = [_tilted(x2, t, plane) for t in tilts]
        xb, nb = np.stack([c[0] for c in cfg]), np.stack([c[1] for c in cfg])
        ev = wf.evaluate_cell_contact(xb, nb, np.tile(ln, (len(tilts), 1)))
        m = ev.moment[:, 1] @ np.cross([1, 0, 0], plane)
        f = np.linalg.norm(ev.force[:, 1], axis=1)
        out = wp.zeros(len(tilts), dtype=wp.float64)
        wp.launch(rate, len(tilts), inputs=[wp.array(xb[:, 1], dtype=wp.vec3d), wp.array(nb[:, 1], dtype=wp.vec3d),
                                            ln[0] / 2, ln[1] / 2, TOL, out])
        bound = f * out.numpy()
        dm = np.abs(np.diff(m) / np.diff(tilts))
        inside = np.minimum(bound[1:], bound[:-1])
        assert np.all(dm[inside == 0] < 1e-9 + 1e3 * f.max())  # outside the band: ordinary Hertz
        worst = max(worst, (dm[inside > 0] / np.maximum(bound[1:], bound[:-1])[inside > 0]).max())
    assert 0.05 < worst < 1.0, worst


def test_line_variant_balances_torque_in_the_band(rng):
    """numerics.contact_law = "line": the energy, contact length m included, depends only on the
    relative configuration (docs/model.md §3), so forces are equal and opposite and the torques
    balance to round-off."""
    for x, n, ln in band_configs(rng, 15, hi=TOL):
        ev = wf.evaluate_cell_contact(x, n, ln, _line_params())
        scale = np.abs(ev.force).max() * (1 + ln.max())
        np.testing.assert_allclose(ev.force[0], -ev.force[1], atol=1e-12 * scale)
        np.testing.assert_allclose(_net_torque(x, ev), 0, atol=1e-12 * scale)


# -- issue 27: exactness
@pytest.mark.parametrize("tol", [1e-6, 1.5e-6])
def test_energy_continuous_where_the_closest_point_solve_switches(tol):
    """The closest-point routine switched to the one-sided overlap midpoint at |n̂₁×n̂₂|² = 10⁻¹²,
    whose distance is not the minimum: with numerics.parallel_tolerance = 10⁻⁶ the issue's pair
    (L = 4 µm, cell 2 at (1.5, 1.45, 0) tilted about z) jumped by 2.1·10⁻⁵ of its energy there.
    Energy and force are continuous through that tilt (float64)."""
    p = wf.Parameters(numerics=wf.NumericsParams(parallel_tolerance=tol))
    ev = []
    for sg in (-1, 1):
        th = np.arcsin(1e-6 * (1 + sg * 1e-9))
        ev.append(wf.evaluate_cell_contact([[0, 0, 0], [1.5, 1.45, 0]], [[1, 0, 0], [np.cos(th), np.sin(th), 0]],
                                           [4.0, 4.0], p))
    u = [e.energy.sum() for e in ev]
    assert abs(u[1] - u[0]) < 1e-12 * u[0], (u, (u[1] - u[0]) / u[0])
    np.testing.assert_allclose(ev[0].force, ev[1].force, rtol=1e-9, atol=1e-12)


def _fd(energy, h):
    """−dE/ds at 0 by the fourth-order central stencil."""
    return -(8 * (energy(h) - energy(-h)) - (energy(2 * h) - energy(-2 * h))) / (12 * h)


def test_float64_line_law_is_exact():
    """Issue 27: ``real(0.25 * math.pi)`` multiplied two float32 literals in the kernel (Warp types
    Python float literals as float32) and only then converted, so float64 runs used π/4 rounded to
    float32 (2.8·10⁻⁸ relative). Parallel cells on the line law: force = π/4 E₀ m δ to round-off,
    and = −dU/dδ."""
    c = wf.CellParams()
    x0 = np.array([[0.0, 0, 0], [0.3, 1.45, 0]])
    n = [[1, 0, 0], [1, 0, 0]]
    ln = [2.0, 2.5]
    delta, m = 1.6 - 1.45, 2.0 - 0.3 + 0.25  # overlap along x: [−1, 1] ∩ [−0.95, 1.55]
    ev = wf.evaluate_cell_contact(x0, n, ln, _line_params())
    f = ev.force[1][1]
    exact = np.pi / 4 * m * c.shell_modulus * delta
    assert abs(f - exact) < 1e-13 * exact, (f, exact, (f - exact) / exact)
    assert abs(ev.energy.sum() - np.pi / 8 * m * c.shell_modulus * delta**2) < 1e-13 * ev.energy.sum()
    fd = _fd(lambda s: wf.evaluate_cell_contact(x0 + [[0, 0, 0], [0, s, 0]], n, ln, _line_params()).energy.sum(), 1e-4)
    assert abs(f - fd) < 1e-10 * abs(f), (f, fd, (f - fd) / f)


def test_float64_cell_gel_adhesion_energy_and_force_agree():
    """Issue 27: the adhesion energy used ``real(0.5 * math.pi)`` (float32 π/2, see the line law
    above) and its force ``real(math.pi)`` (exact), so in float64 the adhesion's force was not the
    gradient of its energy (2.8·10⁻⁸ relative). Adhesion part (with minus without) of a cell
    against a particle pressed in by δ: energy −π γ R_eq δ²/2 and force −dU/dz agree to round-off."""
    p = wf.Parameters()
    r, rg, gam = p.cell.radius, p.gel.particle_radius, p.gel.cell_adhesion
    r_eq = 2 * rg * r / (r + rg)

    def adh(z):
        a, b = (wf.evaluate_cell_gel([[0, 0, 0]], [[1, 0, 0]], [2.0], [[0.2, 0, z]], adhesion=ad) for ad in (True, False))
        return a.energy[0] - b.energy[0], a.gel_force[0][2] - b.gel_force[0][2]

    z0 = 1.65
    delta = r + rg - z0
    u, f = adh(z0)
    assert abs(u + 0.5 * np.pi * gam * r_eq * delta**2) < 1e-13 * abs(u), (u, -0.5 * np.pi * gam * r_eq * delta**2)
    fd = _fd(lambda s: adh(z0 + s)[0], 1e-4)
    assert abs(f - fd) < 1e-10 * abs(f), (f, fd, (f - fd) / f)


def _line_overlap(x, n, ln):
    """m of the line law: the overlap of the two segments along their mean axis [µm]."""
    sg = 1.0 if n[0] @ n[1] >= 0 else -1.0
    ax = (n[0] + sg * n[1]) / np.linalg.norm(n[0] + sg * n[1])
    dc = (x[0] - x[1]) @ ax
    hi, hj = 0.5 * ln[0] * abs(n[0] @ ax), 0.5 * ln[1] * abs(n[1] @ ax)
    return min(dc + hi, hj) - max(dc - hi, -hj)


def test_line_variant_force_and_moment_are_the_energy_gradient(rng):
    """numerics.contact_law = "line" (docs/model.md §3): inside the band, across it and just
    outside, force and moment are −∇U by central differences — the blend weight's orientation
    dependence (the couple) and the contact length m's dependence on the two cells' positions and
    orientations included (issue 27: m was held fixed, so the moment missed ∂U/∂m ∂m/∂θ)."""
    p = _line_params()
    done = 0
    for x, n, ln in band_configs(rng, 60):
        if _line_overlap(x, n, ln) < 0.1:
            continue  # tip contacts stay point contacts (m = 0)
        done += 1
        ev = wf.evaluate_cell_contact(x, n, ln, p)
        scale = max(1.0, np.abs(ev.force).max())
        for i in range(2):
            def e_of(xi, ni, i=i):
                xx, nn = x.copy(), n.copy()
                xx[i], nn[i] = xi, ni
                return pair_energy(xx, nn, ln, p)

            f, m = fd_force_moment(e_of, x[i], n[i], h=1e-7, ha=1e-7)
            np.testing.assert_allclose(ev.force[i], f, atol=2e-6 * scale)
            np.testing.assert_allclose(ev.moment[i], m, atol=6e-6 * scale)
    assert done >= 20, done


def test_parallel_tolerance_help_says_the_energy_blends():
    """Issue 27: the help of numerics.parallel_tolerance (``warpfilm params``) said the contact
    point blends; since the near-parallel contact energy it is the energy (docs/model.md §3)."""
    doc = {name: d for name, _, _, _, d in wf.NumericsParams.describe()}["numerics.parallel_tolerance"]
    assert "energy" in doc and "contact point blends" not in doc, doc
