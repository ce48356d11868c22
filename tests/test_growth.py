"""Growth and division (docs/model.md §2), capacity growth, ids, determinism."""
import numpy as np

import warpfilm as wf


def make(effects=("cell_contact", "growth", "substrate", "noise"), capacity=4, cv=0.0, noise=0.0, seed=1,
         precision="float32", **num):
    p = wf.Parameters(
        cell=wf.CellParams(growth_rate_cv=cv),
        dynamics=wf.DynamicsParams(noise=noise, seed=seed),
        numerics=wf.NumericsParams(precision=precision, **num),
    )
    model = wf.Model(p, effects=effects, box=wf.Box((-60, -60, 0), (60, 60, 30)), device="cpu")
    return model, wf.Simulation(model, capacity=capacity)


def test_growth_law_and_division_geometry():
    """L(t) follows ΔL = γ(4/3 R + L)Δt; division keeps the head-to-tail extent."""
    model, sim = make(effects=("growth",))
    c = model.params.cell
    x0, n0 = np.array([1.0, 2.0, 3.0]), np.array([0.6, 0.8, 0.0])
    sim.add_cells([x0], [n0], [c.division_length - 1e-3])
    gamma = sim.state.gamma.numpy()[0]
    assert gamma == np.float32(c.growth_rate)
    # step until the division: the step that reaches L_max divides, after its growth
    L = c.division_length - 1e-3
    steps = 0
    while L < c.division_length:
        L = min(L + np.float32(gamma) * (4 / 3 * c.radius + L) * model.dt, c.division_length)
        steps += 1
    sim.step(steps - 1)
    assert sim.state.live_count() == 1
    sim.step(1)
    s = sim.state.to_numpy()
    assert sim.state.live_count() == 2
    l0 = c.division_length / 2 - c.radius
    np.testing.assert_allclose(s["length"], [l0, l0], atol=1e-6)
    ends = np.concatenate([s["position"] + (s["length"][:, None] / 2 + c.radius) * s["director"],
                           s["position"] - (s["length"][:, None] / 2 + c.radius) * s["director"]])
    proj = ends @ n0
    # together the daughters span the mother's head-to-tail length L_max + 2R
    np.testing.assert_allclose(proj.max() - proj.min(), c.division_length + 2 * c.radius, atol=1e-4)
    np.testing.assert_allclose(s["position"].mean(0), x0, atol=1e-4)
    assert sorted(s["id"]) == [1, 2] and list(s["parent_id"]) == [0, 0]


def test_population_after_k_doublings_is_2_to_the_k():
    model, sim = make(capacity=2)
    sim.add_cells([[0, 0, 0.75]], [[1, 0, 0]], [1.0])
    t_double = model.params.cell.doubling_time
    sim.run(5.5 * t_double)
    s = sim.state.to_numpy()
    assert sim.state.live_count() == 32
    # ids unique, every parent is a former id, 2·(2^k − 1) ids handed out after the seed
    assert len(set(s["id"])) == 32
    assert s["id"].max() == 2 * (1 + 2 + 4 + 8 + 16)
    assert sim.capacity >= 64  # grown from 2 without losing cells
    assert np.all(np.isfinite(s["position"]))


def test_capacity_growth_keeps_every_cell():
    model, sim = make(effects=("growth",), capacity=2, cv=0.2)
    sim.add_cells(np.array([[4.0 * i, 0, 0] for i in range(3)]), [[1, 0, 0]] * 3, [1.0, 2.0, 3.0])
    seen = set()
    for _ in range(40):
        sim.run(600.0)
        s = sim.state.to_numpy()
        ids, parents = set(s["id"]), set(s["parent_id"])
        # every parent is a former cell: nothing disappears without its daughters
        assert parents - {-1} <= seen | set(range(3)) | ids
        seen |= ids
        assert len(ids) == sim.state.live_count()
    assert sim.state.live_count() > 40
    assert sim.capacity >= sim.state.live_count()


def test_growth_rates_drawn_from_truncated_normal():
    model, sim = make(effects=("growth",), capacity=4096, cv=0.2)
    k = 4000
    sim.add_cells(np.zeros((k, 3)) + [[0, 0, 50]], [[1, 0, 0]] * k, [1.0] * k)
    g = sim.state.gamma.numpy()[:k] / model.params.cell.growth_rate
    assert abs(g.mean() - 1) < 0.02 and abs(g.std() - 0.2) < 0.02 and g.min() > 0


def test_same_seed_is_bitwise_identical():
    runs = []
    for _ in range(2):
        model, sim = make(cv=0.2, noise=1e-7, seed=7)
        sim.add_cells([[0, 0, 0.75]], [[1, 0, 0]], [1.0])
        sim.run(4.2 * 3600)
        runs.append(sim.state.to_numpy())
    assert runs[0]["id"].shape[0] >= 6, runs[0]["id"].shape
    for k in runs[0]:
        np.testing.assert_array_equal(runs[0][k], runs[1][k])
    model, sim = make(cv=0.2, noise=1e-7, seed=8)
    sim.add_cells([[0, 0, 0.75]], [[1, 0, 0]], [1.0])
    sim.run(3.2 * 3600)
    other = sim.state.to_numpy()
    assert other["position"].shape != runs[0]["position"].shape or not np.array_equal(other["position"], runs[0]["position"])


def test_noise_keyed_on_id_not_slot():
    """Permuting the slots of the same cells gives each id the same noise force."""
    forces = []
    for order in ([0, 1, 2], [2, 0, 1]):
        model, sim = make(effects=("noise",), noise=1e-3)
        x = np.array([[0, 0, 5.0], [10, 0, 5], [20, 0, 5]])[order]
        sim.add_cells(x, [[1, 0, 0]] * 3, [1.0] * 3, ids=np.array([10, 11, 12])[order])
        sim.solver.eval_forces(sim.state)
        f = sim.acc.f.numpy()[:3]
        forces.append(f[np.argsort(np.array([10, 11, 12])[order])])
    np.testing.assert_array_equal(forces[0], forces[1])
    np.testing.assert_allclose(np.linalg.norm(forces[0], axis=1), 1e-3 * 300 * 0.8**2, rtol=1e-5)
