"""The gel network (docs/model.md §4–5): gradients, symmetry, cut-offs, builder, stress-free, elastic."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.stress import gel_stress
from warpfilm.terms.base import Accumulators
from warpfilm.terms.gel import GelNetwork, GelSubstrate, gel_equilibrium_overlap


def small_model(effects=("gel",), box=((0, 0, 0), (6, 6, 6)), **gel):
    p = wf.Parameters(gel=wf.GelParams(**gel), numerics=wf.NumericsParams(precision="float64"))
    return wf.Model(p, effects=effects, box=wf.Box(*box), device="cpu")


def cluster(rng, k=14, dmin=0.75):
    pts = []
    while len(pts) < k:
        q = rng.uniform(2.0, 4.0, size=3)
        if all(np.linalg.norm(q - p) > dmin for p in pts):
            pts.append(q)
    return np.array(pts)


def gel_energy_forces(model, state, terms):
    """Energy and forces of ``terms`` on the gel particles of ``state``."""
    acc = Accumulators(model, 2, energy=True)
    for t in terms:
        for op in t.ops(model, state, acc, 0.0):
            op()
    return acc.gel_energy.numpy().sum(), acc.gel_f.numpy().copy()


def test_network_forces_are_energy_gradient(rng):
    model = small_model()
    x = cluster(rng)
    gel = Gel(model, x, np.zeros(len(x), np.int32), np.ones(len(x)))
    assert gel.ang_n.numpy().sum() > 0 and gel.bond_n.numpy().sum() > 0
    terms = [GelNetwork(model, 2)]
    st = wf.State(model, 2)
    xd = x + rng.normal(scale=0.05, size=x.shape)  # deformed: springs loaded
    st.gel_x.assign(xd)
    e0, f = gel_energy_forces(model, st, terms)
    assert e0 > 0
    h = 1e-6
    for i in range(len(x)):
        for a in range(3):
            for sgn, store in ((1, "p"), (-1, "m")):
                xx = xd.copy()
                xx[i, a] += sgn * h
                st.gel_x.assign(xx)
                e, _ = gel_energy_forces(model, st, terms)
                if sgn == 1:
                    ep = e
                else:
                    em = e
            np.testing.assert_allclose(f[i, a], -(ep - em) / (2 * h), atol=1e-6 * max(1, np.abs(f).max()))
    np.testing.assert_allclose(f.sum(0), 0, atol=1e-9 * np.abs(f).max())  # equal and opposite


def test_network_starts_stress_free_and_has_cutoff(rng):
    model = small_model()
    x = cluster(rng)
    gel = Gel(model, x, np.zeros(len(x), np.int32), np.ones(len(x)))
    e, f = gel_energy_forces(model, wf.State(model, 2), [GelNetwork(model, 2)])
    assert abs(e) < 1e-20 and np.abs(f).max() < 1e-12  # round-off of the rest cosines only
    n = gel.bond_n.numpy()
    bj = gel.bond_j.numpy()
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    for i in range(len(x)):
        expected = set(np.where((d[i] < gel.cutoff) & (d[i] > 0))[0])
        assert set(bj[i, : n[i]]) == expected  # exactly the pairs within R^c_gel,2, both ways


def test_angles_near_180_degrees_stay_finite():
    model = small_model(max_rest_angle=179.0, angle_cutoff=1.5)
    x = np.array([[3.0, 3.0, 3.0], [3.9, 3.0, 3.0], [2.1, 3.0, 3.0]])  # straight chain: ζ₀ = π
    gel = Gel(model, x, np.zeros(3, np.int32), np.ones(3))
    assert gel.ang_n.numpy()[0] == 0  # ζ₀ = 180° > max_rest_angle: no spring through the cusp
    x2 = np.array([[3.0, 3.0, 3.0], [3.9, 3.0, 3.0], [2.1, 3.1, 3.0]])
    gel = Gel(model, x2, np.zeros(3, np.int32), np.ones(3))
    assert gel.ang_n.numpy()[0] == 1
    st = wf.State(model, 2)
    for y in (0.0, 1e-12, 1e-6, 0.2):
        st.gel_x.assign(np.array([[3.0, 3.0, 3.0], [3.9, 3.0, 3.0], [2.1, y + 3.0, 3.0]]))
        e, f = gel_energy_forces(model, st, [GelNetwork(model, 2)])
        assert np.all(np.isfinite(f)) and np.isfinite(e)


def test_gel_substrate_gradient_and_equilibrium():
    model = small_model(effects=("gel", "gel_substrate", "substrate"))
    gp = model.params.gel
    z_eq = gp.particle_radius - gel_equilibrium_overlap(gp)
    x = np.array([[3.0, 3.0, z_eq], [0.5, 0.5, 0.7], [5.0, 5.0, 1.2]])
    Gel(model, x, np.zeros(3, np.int32), np.ones(3))
    terms = [GelSubstrate(model, 2)]
    st = wf.State(model, 2)
    e, f = gel_energy_forces(model, st, terms)
    assert abs(f[0, 2]) < 1e-9  # resting particle in equilibrium
    assert f[2, 2] == 0  # beyond contact
    h = 1e-7
    for i in (0, 1):
        xp, xm = x.copy(), x.copy()
        xp[i, 2] += h
        xm[i, 2] -= h
        st.gel_x.assign(xp)
        ep, _ = gel_energy_forces(model, st, terms)
        st.gel_x.assign(xm)
        em, _ = gel_energy_forces(model, st, terms)
        np.testing.assert_allclose(f[i, 2], -(ep - em) / (2 * h), rtol=1e-6, atol=1e-9)


def cell_gel_setup(xg, xc, nc, L, adhesion=True):
    eff = ["gel", "cell_gel"] + (["cell_gel_adhesion"] if adhesion else [])
    model = small_model(effects=eff, box=((-5, -5, -5), (5, 5, 5)))
    gel = Gel(model, np.atleast_2d(xg), np.zeros(len(np.atleast_2d(xg)), np.int32), np.ones(len(np.atleast_2d(xg))))
    sim = wf.Simulation(model, capacity=4, energy=True)
    sim.add_cells([xc], [nc], [L])
    return model, gel, sim


def cell_gel_eval(sim, gel, xg=None, xc=None, nc=None):
    if xg is not None:
        sim.state.gel_x.assign(np.atleast_2d(xg))
    if xc is not None:
        sim.state.x.assign(np.vstack([xc, sim.state.x.numpy()[1:]]))
    if nc is not None:
        sim.state.n.assign(np.vstack([nc, sim.state.n.numpy()[1:]]))
    sim.solver.eval_forces(sim.state)
    e = sim.acc.energy.numpy()[0] + sim.acc.gel_energy.numpy().sum()
    return e, sim.acc.f.numpy()[0].copy(), sim.acc.m.numpy()[0].copy(), sim.acc.gel_f.numpy().copy()


@pytest.mark.parametrize("adhesion", [False, True])
def test_cell_gel_gradient_equal_opposite_cutoff(rng, adhesion):
    from conftest import fd_force_moment

    for _ in range(12):
        nc = rng.normal(size=3)
        nc /= np.linalg.norm(nc)
        L = rng.uniform(0.5, 3.6)
        s = rng.uniform(-L / 2, L / 2)
        perp = np.cross(nc, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        delta = rng.uniform(0.02, 0.5)  # across the hard-core switch δ_c = 0.3
        xg = np.array([s * nc + perp * (1.8 - delta)])
        model, gel, sim = cell_gel_setup(xg, np.zeros(3), nc, L, adhesion)
        e0, fc, mc, fg = cell_gel_eval(sim, gel)
        assert e0 != 0
        np.testing.assert_allclose(fc, -fg.sum(0), atol=1e-10)  # equal and opposite
        f_fd, m_fd = fd_force_moment(lambda x, n: cell_gel_eval(sim, gel, xc=x, nc=n)[0], np.zeros(3), nc, h=1e-7, ha=1e-7)
        sc = max(1, np.abs(fc).max())
        np.testing.assert_allclose(fc, f_fd, atol=1e-5 * sc)
        np.testing.assert_allclose(mc, m_fd, atol=1e-5 * sc * L)
    # beyond R + R_gel of the centre line: nothing
    model, gel, sim = cell_gel_setup(np.array([[0.0, 1.8 + 1e-6, 0.0]]), np.zeros(3), [1, 0, 0], 2.0, True)
    e, fc, mc, fg = cell_gel_eval(sim, gel)
    assert e == 0 and np.all(fc == 0) and np.all(fg == 0)


def test_builder_deterministic_and_void():
    model = small_model(effects=("gel", "substrate", "gel_substrate"), box=((-6, -6, 0), (6, 6, 6)), void_radius=2.5)
    a = Gel.build(model, void_centres=[[0, 0, 0.75]])
    b = Gel.build(model, void_centres=[[0, 0, 0.75]])
    for k in ("x_ref", "bond_j", "bond_l0", "bond_n", "ang_ab", "ang_c0", "anchor"):
        np.testing.assert_array_equal(getattr(a, k).numpy(), getattr(b, k).numpy())
    x = a.x_ref.numpy()
    assert np.linalg.norm(x - [0, 0, 0.75], axis=1).min() >= 2.5
    assert x[:, 2].min() >= a.model.params.gel.particle_radius - gel_equilibrium_overlap(a.model.params.gel) - 1e-9
    anch = a.anchor.numpy() != 0
    assert anch.any() and (np.abs(x[anch, :2]) > 6 - 1.5 - 1e-9).any(axis=1).all()


def test_initial_gel_on_glass_is_stress_free_and_stays_put():
    model = small_model(effects=("gel", "substrate", "gel_substrate"), box=((-6, -6, 0), (6, 6, 8)))
    gel = Gel.build(model, void_centres=[[0, 0, 0.75]])
    sim = wf.Simulation(model, capacity=2)
    sig = gel_stress(sim).mean(0)
    assert abs(np.trace(sig) / 3) < 10.0  # Pa: below 0.01 kPa
    x0 = gel.x_ref.numpy().copy()
    sim.step(200)
    drift = np.abs(sim.state.gel_x.numpy() - x0).max()
    assert drift < 1e-6, drift
    assert abs(np.trace(gel_stress(sim).mean(0)) / 3) < 10.0


@pytest.mark.parametrize("modulus", [10.0, 1e3, 1e5])
def test_youngs_modulus_matches_request(modulus):
    from benchmarks.gel_modulus import measure_modulus

    p = wf.Parameters(gel=wf.GelParams(modulus=modulus), numerics=wf.NumericsParams(precision="float32"))
    r = measure_modulus(p, (12.0, 12.0, 12.0), axis=2, steps=2000)
    assert abs(r["young"] / modulus - 1) < 0.10, r["young"]
    assert 0.1 < r["poisson"] < 0.4


def test_moduli_isotropic_along_xyz_and_shear():
    from benchmarks.gel_modulus import measure_modulus

    p = wf.Parameters(gel=wf.GelParams(modulus=1e3), numerics=wf.NumericsParams(precision="float64"))
    ys, nus = [], []
    for axis in range(3):
        r = measure_modulus(p, (12.0, 12.0, 12.0), axis=axis, steps=2000)
        ys.append(r["young"])
        nus.append(r["poisson"])
    assert all(abs(y / 1e3 - 1) < 0.10 for y in ys), ys
    assert (max(ys) - min(ys)) / np.mean(ys) < 0.10, ys
    g = measure_modulus(p, (12.0, 12.0, 12.0), axis=2, mode="shear", steps=2000)["shear"]
    iso = 1e3 / (2 * (1 + np.mean(nus)))
    assert abs(g / iso - 1) < 0.10, (g, iso)


def test_cell_pressed_into_gel_and_released_gel_returns():
    """Elastic: a cell pushed into the gel and removed leaves the gel where it was."""
    model = small_model(effects=("gel", "cell_gel", "substrate", "gel_substrate"), box=((-6, -6, 0), (6, 6, 8)),
                        void_radius=2.5, modulus=1e3)
    gel = Gel.build(model, void_centres=[[0, 0, 0.75]])
    x0 = gel.x_ref.numpy().copy()
    sim = wf.Simulation(model, capacity=4)
    sim.add_cells([[0, 0, 2.0]], [[1, 0, 0]], [2.0])
    # press: move the cell upward into the gel in small prescribed steps
    for k in range(60):
        xc = sim.state.x.numpy()
        xc[0] = [0, 0, 2.0 + 0.03 * k]
        for st in sim.states:
            st.x.assign(xc)
        sim.step(2)
    pressed = np.abs(sim.state.gel_x.numpy() - x0).max()
    assert pressed > 0.2
    # release: take the cell away and let the gel relax
    xc = sim.state.x.numpy()
    xc[0] = [0, 0, 500.0]  # far above the gel, clear of everything
    for st in sim.states:
        st.x.assign(xc)
    sim.step(2000)
    back = np.abs(sim.state.gel_x.numpy() - x0).max()
    assert back < 1e-3 * pressed, (pressed, back)
    anch = gel.anchor.numpy() != 0
    np.testing.assert_array_equal(sim.state.gel_x.numpy()[anch], x0[anch])


# -- excluded volume (docs/model.md §5): repulsion between unbonded particles closer than r_ex
def _exclusion_setup(rng, k=14):
    """A cluster whose network is built from a spread configuration, then squeezed so that
    unbonded pairs come within r_ex."""
    model = small_model(effects=("gel",), angle_cutoff=0.0)
    x = cluster(rng, k=k)
    x = 3.0 + (x - 3.0) * 1.3  # spread: fewer bonds
    gel = Gel(model, x, np.zeros(len(x), np.int32), np.ones(len(x)))
    st = wf.State(model, 2)
    xs = 3.0 + (x - 3.0) * 0.6  # squeezed: unbonded pairs within the reach
    return model, gel, st, xs


def test_exclusion_forces_are_the_energy_gradient_and_only_unbonded(rng):
    from warpfilm.terms.gel import GelExclusion

    model, gel, st, xs = _exclusion_setup(rng)
    ex = GelExclusion(model)
    st.gel_x.assign(xs)
    e0, f = gel_energy_forces(model, st, [ex])
    assert e0 > 0
    h = 1e-6
    for i in range(len(xs)):
        for a in range(3):
            es = []
            for sgn in (1, -1):
                xx = xs.copy()
                xx[i, a] += sgn * h
                st.gel_x.assign(xx)
                es.append(gel_energy_forces(model, st, [ex])[0])
            np.testing.assert_allclose(f[i, a], -(es[0] - es[1]) / (2 * h), atol=1e-6 * np.abs(f).max())
    np.testing.assert_allclose(f.sum(0), 0, atol=1e-9 * np.abs(f).max())  # equal and opposite
    # the same energy by hand: unbonded pairs only
    bonded = set()
    bj, bn = gel.bond_j.numpy(), gel.bond_n.numpy()
    for i in range(len(xs)):
        bonded |= {(min(i, j), max(i, j)) for j in bj[i, :bn[i]]}
    gp = model.params.gel
    r_ex, k = gp.exclusion_range * gp.spacing, gp.exclusion_stiffness * gel.k_unit
    e_hand, unbonded, skipped = 0.0, 0, 0
    for i in range(len(xs)):
        for j in range(i + 1, len(xs)):
            d = np.linalg.norm(xs[i] - xs[j])
            if d < r_ex and (i, j) not in bonded:
                e_hand += 0.5 * k * (r_ex - d) ** 2
                unbonded += 1
            elif d < r_ex:
                skipped += 1  # bonded pairs inside the reach: their bond acts, not the exclusion
    assert unbonded > 5 and skipped > 5
    np.testing.assert_allclose(e0, e_hand, rtol=1e-9)


def test_built_network_feels_no_exclusion_and_reach_is_checked():
    from warpfilm.terms.gel import GelExclusion

    model = small_model(effects=("gel",), box=((0, 0, 0), (8, 8, 8)))
    Gel.build(model)
    e, f = gel_energy_forces(model, wf.State(model, 2), [GelExclusion(model)])
    assert e == 0 and np.all(f == 0)
    with pytest.raises(wf.ParameterError, match="exclusion_range"):
        wf.GelParams(exclusion_range=1.6)


def test_exclusion_virial_sums_to_the_global_virial(rng):
    from warpfilm.stress import gel_virials

    model, gel, st, xs = _exclusion_setup(rng)
    sim = wf.Simulation(model, capacity=2)
    sim.state.gel_x.assign(xs)
    sim.solver.eval_forces(sim.state)
    f = sim.acc.gel_f.numpy()
    glob = -np.einsum("ia,ib->ab", xs, f)
    assert np.abs(glob).max() > 1
    np.testing.assert_allclose(gel_virials(sim).sum(0), glob, atol=1e-9 * np.abs(glob).max())


@pytest.mark.parametrize("ramp", [0.0, 900.0])
def test_twenty_percent_compression_does_not_fold(ramp):
    """20% biaxial compression of a small block, as a step and as a ramp: with the excluded
    volume no bond in the interior turns over and the interior follows the affine map; without
    it the network folds (benchmarks/compression_ramp.py is the full-size measurement). Only the
    anchors move (``compression.interior`` = "anchors"), the case that folded."""
    from warpfilm.params import CompressionParams

    out = {}
    for k_ex in (1.0, 0.0):
        p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=ramp, strain=0.2, interior="anchors"),
                          gel=wf.GelParams(void_radius=0.0, exclusion_stiffness=k_ex),
                          numerics=wf.NumericsParams(steps_per_doubling=2000.0))
        m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-8, -8, 0), (8, 8, 6)), device="cpu")
        g = Gel.build(m)
        sim = wf.Simulation(m, capacity=2)
        sim.step(int(round(2400.0 / m.dt)))
        sim.check()
        xr, x = g.x_ref.numpy().astype(np.float64), sim.state.gel_x.numpy().astype(np.float64)
        bj, bn = g.bond_j.numpy(), g.bond_n.numpy()
        i = np.repeat(np.arange(g.count), bn)
        j = np.concatenate([bj[q, :bn[q]] for q in range(g.count)])
        ratio = np.sum((x[j] - x[i]) * (xr[j] - xr[i]), axis=1) / np.sum((xr[j] - xr[i]) ** 2, axis=1)
        inner = np.all(np.abs(xr[:, :2]) <= 4.0, axis=1)
        dev = (x - xr + 0.2 * xr)[inner, :2]
        out[k_ex] = (ratio[inner[i] & inner[j]].min(), np.sqrt(np.mean(np.sum(dev * dev, axis=1))))
    assert out[1.0][0] > 0.3, out  # no bond in the interior turned (affine: ≥ 0.64)
    assert out[1.0][1] < 0.3, out
    assert out[0.0][0] < 0 or out[0.0][1] > 2 * out[1.0][1], out  # without it: folded


def _block(interior, strain=0.2, ramp=600.0, start=0.0, box=((-16, -16, 0), (16, 16, 6))):
    """A bare uniform block under a biaxial ramp at the fast preset's step (12 s)."""
    from warpfilm.params import CompressionParams

    p = wf.Parameters(compression=CompressionParams(start=start, ramp=ramp, strain=strain, interior=interior),
                      gel=wf.GelParams(void_radius=0.0), numerics=wf.NumericsParams(steps_per_doubling=300.0))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box(*box), device="cpu")
    g = Gel.build(m)
    return m, g, wf.Simulation(m, capacity=2)


def _central_strain(interior, strain=0.2, ramp=600.0, t_end=600.0, start=0.0):
    """Mean du_x/dx of the free particles with |x_ref|, |y_ref| ≤ 6 µm after ``t_end`` of the
    ramp, the anchors' strain then, and every particle's position."""
    m, g, sim = _block(interior, strain, ramp, start)
    sim.step(int(round(t_end / m.dt)))
    sim.check()
    from warpfilm.strainfit import central_strain

    eps = central_strain(g.x_ref.numpy(), sim.state.gel_x.numpy(), g.anchor.numpy() == 0, half_width=6.0)
    return eps, float(sim.control.anchor_strain.numpy()[0, 0]), sim.state.gel_x.numpy()


def test_compression_carries_the_interior_affinely():
    """A 32 µm block ramped 20% in 50 steps of 12 s: with ``interior`` = "affine" (the default)
    its centre is strained as the anchors are (the gel is quasi-static on the ramp's scale);
    with "anchors" the centre lags far behind — the numerical relaxation needs ~n² steps across
    n spacings (docs/model.md §12, the Decision; benchmarks/compression_lag.py at 60 µm)."""
    affine, walls, _ = _central_strain("affine")
    anchors, _, _ = _central_strain("anchors")
    assert walls == pytest.approx(-0.2, abs=1e-6)
    assert affine == pytest.approx(walls, abs=0.01), (affine, walls)
    assert anchors > 0.5 * walls, (anchors, walls)  # lags: less than half the anchors' strain
    # before the ramp starts the increment is zero and nothing is carried: every particle bit for
    # bit where the anchors-only motion puts it
    a = _central_strain("affine", t_end=480.0, start=600.0)[2]
    b = _central_strain("anchors", t_end=480.0, start=600.0)[2]
    assert np.array_equal(a, b)


def test_a_carried_ramp_resumes_bit_for_bit():
    """Checkpointed half way up a carried ramp and restored into a fresh simulation: the rest of
    the ramp gives every particle where the uninterrupted run puts it (the increment is a
    function of the clock, not stored)."""
    m, _, straight = _block("affine", ramp=480.0, start=120.0)
    straight.step(50)
    m2, _, first = _block("affine", ramp=480.0, start=120.0)
    first.step(22)  # t = 264 s: inside the ramp
    ck = first.checkpoint()
    _, _, second = _block("affine", ramp=480.0, start=120.0)
    second.restore(ck)
    second.step(28)
    assert np.array_equal(second.state.gel_x.numpy(), straight.state.gel_x.numpy())
    assert np.array_equal(second.control.anchor_strain.numpy(), straight.control.anchor_strain.numpy())


def test_a_non_finite_gel_force_names_the_step_it_came_in():
    """A NaN gel position in the fourth step (index 3): the guard of the gel's integrator halts the
    run and the message names that step (the cells' integrator has already counted it)."""
    _, _, sim = _block("anchors", strain=0.0)
    sim.step(3)
    sim.check()
    x = sim.state.gel_x.numpy()
    x[5] = np.nan
    sim.state.gel_x.assign(x)
    sim.step(1)
    with pytest.raises(wf.SimulationError, match="non-finite force on a gel particle") as e:
        sim.check()
    assert "run stopped at step 3 (" in str(e.value) and sim.state.steps == 4
