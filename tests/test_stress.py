"""Virial stress (docs/model.md §10): a hand-computed pair, per-cell sum = global virial, sign and
magnitude of pressure in a compressed packing, the substrate and drag parts."""
import numpy as np

import warpfilm as wf
from warpfilm.stress import cell_stress, cell_virials


def _sim(x, n, length, effects=("cell_contact",), precision="float64", **dyn):
    p = wf.Parameters(numerics=wf.NumericsParams(precision=precision), dynamics=wf.DynamicsParams(**dyn))
    m = wf.Model(p, effects=effects, box=wf.Box((-20, -20, 0), (20, 20, 20)), device="cpu")
    s = wf.Simulation(m, capacity=max(4, 2 * len(x)))
    s.add_cells(x, n, length)
    return s


def test_parallel_pair_matches_the_hand_computed_tensor():
    d = 1.4  # centre distance, overlap 0.2 um < δ_c
    s = _sim([[0, 0, 5], [0, d, 5]], [[1, 0, 0], [1, 0, 0]], [2.0, 2.0])
    ev = wf.evaluate_cell_contact([[0, 0, 5], [0, d, 5]], [[1, 0, 0], [1, 0, 0]], [2.0, 2.0], precision="float64")
    f = ev.force[0]  # on cell 0, along -y
    w, wv = cell_virials(s)
    delta = 1.6 - d
    r = np.array([0.0, 0.8 - delta / 2, 0.0])  # centre of 0 to the contact point
    np.testing.assert_allclose(w[0], np.outer(r, f), atol=1e-9)
    np.testing.assert_allclose(w[1], np.outer(-r, -f), atol=1e-9)
    assert w[0][1, 1] < 0  # compressive
    sig, _ = cell_stress(s)
    vol = 4 / 3 * np.pi * 0.8**3 + np.pi * 0.64 * 2.0
    np.testing.assert_allclose(sig[0], np.outer(r, f) / vol, atol=1e-9)


def test_sum_of_cell_virials_is_the_global_virial():
    rng = np.random.default_rng(2)
    x = rng.uniform(-3, 3, (40, 3)) + [0, 0, 8]
    n = rng.normal(size=(40, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    length = rng.uniform(1.0, 3.6, 40)
    s = _sim(x, n, length)
    w, _ = cell_virials(s)
    # global pair virial Σ_pairs (x_j − x_i) ⊗ F_ij from two-cell evaluations
    g = np.zeros((3, 3))
    for i in range(40):
        for j in range(i + 1, 40):
            ev = wf.evaluate_cell_contact([x[i], x[j]], [n[i], n[j]], [length[i], length[j]], precision="float64")
            g += np.outer(x[j] - x[i], ev.force[0])
    assert np.abs(g).max() > 10  # the packing has contacts
    np.testing.assert_allclose(w.sum(0), g, rtol=1e-9, atol=1e-9)


def test_compressed_packing_has_positive_pressure_of_the_right_size():
    """A cubic block of parallel cells on a square lattice, squeezed to overlap δ: every
    interior cell has 4 contacts, so p = 4·F·(R − δ/2)/(3V) with F from Hertz."""
    delta, L = 0.1, 2.0
    a = 1.6 - delta
    xs = [[ix * a, iy * a, 10.0 + iz * (L + 1.6 + 1.0)] for ix in range(5) for iy in range(5) for iz in range(2)]
    s = _sim(xs, [[0, 0, 1]] * len(xs), [L] * len(xs))
    sig, _ = cell_stress(s)
    p = -np.trace(sig, axis1=1, axis2=2) / 3
    interior = [k for k, c in enumerate(xs) if 0 < c[0] < 4 * a - 1e-9 and 0 < c[1] < 4 * a - 1e-9]
    c = wf.CellParams()
    ev = wf.evaluate_cell_contact([xs[0], [a, 0, 10.0]], [[0, 0, 1]] * 2, [L, L], precision="float64")
    f = abs(ev.force[0][0])
    vol = 4 / 3 * np.pi * c.radius**3 + np.pi * c.radius**2 * L
    expect = 4 * f * (c.radius - delta / 2) / (3 * vol)
    np.testing.assert_allclose(p[interior], expect, rtol=1e-9)
    assert 1.0 < expect < 100.0  # Pa: a 0.1 um overlap of 300 Pa shells
    assert np.all(p > 0)


def test_substrate_and_drag_parts():
    """A flat cell pressed into the glass: W_zz = −z F_z < 0; a spinning cell: drag part
    −(η₀ℓ²/12) n ⊗ (ω × n)."""
    s = _sim([[0, 0, 0.6]], [[1, 0, 0]], [2.0], effects=("substrate",))
    w, wv = cell_virials(s)
    ev = wf.evaluate_substrate([[0, 0, 0.6]], [[1, 0, 0]], [2.0], part="elastic", precision="float64")
    ea = wf.evaluate_substrate([[0, 0, 0.6]], [[1, 0, 0]], [2.0], part="adhesion", precision="float64")
    fz = ev.force[0][2] + ea.force[0][2]
    np.testing.assert_allclose(w[0][2, 2], -0.6 * fz, rtol=1e-9)
    assert np.abs(w[0] - np.diag(np.diag(w[0]))).max() < 1e-9 * abs(fz)
    om = np.array([0.0, 0.0, 0.3])
    s = _sim([[0, 0, 5]], [[1, 0, 0]], [2.0], effects=("cell_contact",))
    s.state.omega.assign(np.array([om] + [[0, 0, 0]] * 3))
    _, wv = cell_virials(s)
    ell = 2.0 + 1.6
    expect = -wf.DynamicsParams().ambient_viscosity * ell**2 / 12 * np.outer([1, 0, 0], np.cross(om, [1, 0, 0]))
    np.testing.assert_allclose(wv[0], expect, atol=1e-12)


def test_substrate_friction_virial_of_a_sliding_cell():
    """A flat cell sliding along x: friction acts at the contact points (z below the centre),
    so W_vis[2, 0] = −z F_x, and by symmetry W_vis[0, 0] = 0."""
    z, u = 0.75, np.array([0.01, 0.0, 0.0])
    s = _sim([[0, 0, z]], [[1, 0, 0]], [2.0], effects=("substrate",))
    s.state.u.assign(np.array([u] + [[0, 0, 0]] * 3))
    _, wv = cell_virials(s)
    fr = wf.evaluate_substrate([[0, 0, z]], [[1, 0, 0]], [2.0], part="friction", velocities=[u], precision="float64")
    fx = fr.force[0][0]
    assert fx < 0
    np.testing.assert_allclose(wv[0][2, 0], -z * fx, rtol=1e-9)
    assert abs(wv[0][0, 0]) < 1e-9 * abs(fx)


def test_cells_plus_gel_virials_are_the_global_pair_virial():
    """Cells touching each other and a loaded gel: Σ_cells W_i + Σ_gel W_a = Σ_pairs (x_j − x_i) ⊗ F_ij
    = −Σ_bodies x ⊗ F (no external force: no glass), with cell–cell (two of them near-parallel),
    cell–gel (with adhesion) and gel–gel forces all present; the gel side of each cell–gel pair
    carries the other end of it (docs/model.md §10)."""
    from warpfilm.gel import Gel
    from warpfilm.stress import gel_virials

    p = wf.Parameters(numerics=wf.NumericsParams(precision="float64"), gel=wf.GelParams(void_radius=0.0))
    eff = ("cell_contact", "gel", "cell_gel", "cell_gel_adhesion")
    m = wf.Model(p, effects=eff, box=wf.Box((-5, -5, -5), (5, 5, 5)), device="cpu")
    gel = Gel.build(m)
    s = wf.Simulation(m, capacity=8)
    rng = np.random.default_rng(3)
    xg = gel.x_ref.numpy().astype(np.float64)
    s.state.gel_x.assign(xg + rng.normal(scale=0.05, size=xg.shape))  # springs loaded
    t = 0.012  # inside the near-parallel band
    x = np.array([[0.0, 0, 0], [0.4, 1.4, 0], [-0.3, 0.2, 1.45]])
    n = np.array([[1.0, 0, 0], [np.cos(t), np.sin(t), 0], [np.cos(2 * t), 0, np.sin(2 * t)]])
    s.add_cells(x, n, [2.5, 2.0, 3.0])
    s.solver.eval_forces(s.state)
    fc, fg = s.acc.f.numpy()[:3].astype(np.float64), s.acc.gel_f.numpy().astype(np.float64)
    xg = s.state.gel_x.numpy().astype(np.float64)
    glob = -np.einsum("ia,ib->ab", x, fc) - np.einsum("ia,ib->ab", xg, fg)
    wc, _ = cell_virials(s)
    wgel = gel_virials(s)
    # every kind of pair is present
    cc = wf.evaluate_cell_contact(x, n, [2.5, 2.0, 3.0], p)
    assert np.abs(cc.force).max() > 10
    assert np.abs(fc - cc.force).max() > 1  # the gel pushes the cells too
    assert np.abs(fg).max() > 1
    scale = np.abs(glob).max()
    assert scale > 10
    np.testing.assert_allclose(wc.sum(0) + wgel.sum(0), glob, atol=1e-9 * scale)
    # the gel's part alone is not the whole: without the cell–gel ends it would not balance
    m_net = wf.Model(p, effects=("gel",), box=m.box, device="cpu")
    assert np.abs(wgel.sum(0) - _network_only(m_net, gel, s.state.gel_x.numpy())).max() > 1e-3 * scale


def _network_only(model, gel, xg):
    from warpfilm.gel import Gel
    from warpfilm.stress import gel_virials

    Gel(model, gel.x_ref.numpy(), gel.anchor.numpy(), gel.ymod.numpy(),
        network={k: getattr(gel, k).numpy() for k in ("bond_j", "bond_l0", "bond_n", "ang_ab", "ang_c0", "ang_n")})
    s = wf.Simulation(model, capacity=2)
    s.state.gel_x.assign(xg)
    return gel_virials(s).sum(0)
