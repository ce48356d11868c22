"""The cell–gel evaluation API (warpfilm.evaluate_cell_gel): same pair law as the simulation,
force = −∇(energy), equal and opposite, nothing beyond the cut-off, float32/float64, and its
docstring example."""
import doctest

import numpy as np
import pytest
from conftest import fd_force_moment

import warpfilm as wf
import warpfilm.evaluate

P = wf.Parameters()
R, RG = P.cell.radius, P.gel.particle_radius


def configs(rng, k, mg=6):
    """A cell at the origin and ``mg`` gel particles, most of them touching it."""
    out = []
    for _ in range(k):
        nc = rng.normal(size=3)
        nc /= np.linalg.norm(nc)
        L = rng.uniform(0.5, 3.6)
        xg = []
        for _ in range(mg):
            s = rng.uniform(-L / 2 - 0.5, L / 2 + 0.5)
            perp = np.cross(nc, rng.normal(size=3))
            perp /= np.linalg.norm(perp)
            sc = np.clip(s, -L / 2, L / 2)  # beyond the ends: a particle off the cap
            xg.append(sc * nc + perp * (R + RG - rng.uniform(-0.2, 0.5)) + nc * (s - sc))
        out.append((np.zeros((1, 3)), nc[None], np.array([L]), np.array(xg)))
    return out


def test_docstring_example_runs_as_written():
    finder = doctest.DocTestFinder()
    tests = [t for t in finder.find(warpfilm.evaluate.evaluate_cell_gel, "evaluate_cell_gel", globs={})]
    assert tests and tests[0].examples
    runner = doctest.DocTestRunner()
    for t in tests:
        runner.run(t)
    assert runner.failures == 0 and runner.tries >= 4


@pytest.mark.parametrize("adhesion", [False, True])
def test_force_and_moment_are_the_energy_gradient(rng, adhesion):
    for x, n, ln, xg in configs(rng, 10):
        ev = wf.evaluate_cell_gel(x, n, ln, xg, adhesion=adhesion)
        assert ev.energy[0] != 0
        sc = max(1.0, np.abs(ev.force).max())

        def e_cell(xc, nc):
            return wf.evaluate_cell_gel(xc[None], nc[None], ln, xg, adhesion=adhesion).energy.sum()

        f, m = fd_force_moment(e_cell, x[0], n[0], h=1e-7, ha=1e-7)
        np.testing.assert_allclose(ev.force[0], f, atol=1e-5 * sc)
        np.testing.assert_allclose(ev.moment[0], m, atol=1e-5 * sc * ln[0])
        for j in range(len(xg)):
            fj = np.zeros(3)
            for a in range(3):
                e = np.zeros(3)
                e[a] = 1e-7
                fj[a] = -(wf.evaluate_cell_gel(x, n, ln, xg + np.where(np.arange(len(xg))[:, None] == j, e, 0),
                                               adhesion=adhesion).energy.sum()
                          - wf.evaluate_cell_gel(x, n, ln, xg - np.where(np.arange(len(xg))[:, None] == j, e, 0),
                                                 adhesion=adhesion).energy.sum()) / 2e-7
            np.testing.assert_allclose(ev.gel_force[j], fj, atol=1e-5 * sc)
        # equal and opposite, and no net torque about the origin
        np.testing.assert_allclose(ev.force[0], -ev.gel_force.sum(0), atol=1e-10 * sc)
        tot = ev.moment[0] + np.cross(x[0], ev.force[0]) + np.cross(xg, ev.gel_force).sum(0)
        np.testing.assert_allclose(tot, 0, atol=1e-9 * sc)


def test_nothing_beyond_the_cutoff(rng):
    for _ in range(20):
        nc = rng.normal(size=3)
        nc /= np.linalg.norm(nc)
        L = rng.uniform(0.5, 3.6)
        perp = np.cross(nc, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        s = rng.uniform(-L / 2, L / 2)
        xg = [s * nc + perp * (R + RG + 1e-6), nc * (L / 2 + R + RG + 1e-6)]
        ev = wf.evaluate_cell_gel([[0, 0, 0]], [nc], [L], xg)
        assert np.all(ev.force == 0) and np.all(ev.gel_force == 0) and np.all(ev.energy == 0)


def test_matches_the_simulation_term_and_batches(rng):
    """The batch kernel and the simulation's cell-list term give the same forces; a batch of
    configurations equals the configurations one by one; float32 is close to float64."""
    from warpfilm.gel import Gel

    cs = configs(rng, 3)
    p = wf.Parameters(numerics=wf.NumericsParams(precision="float64"))
    for x, n, ln, xg in cs:
        m = wf.Model(p, effects=("gel", "cell_gel", "cell_gel_adhesion"), box=wf.Box((-6, -6, -6), (6, 6, 6)),
                     device="cpu")
        Gel(m, xg, np.zeros(len(xg), np.int32), np.ones(len(xg)))
        s = wf.Simulation(m, capacity=2)
        s.add_cells(x, n, ln)
        s.solver.eval_forces(s.state)
        ev = wf.evaluate_cell_gel(x, n, ln, xg, p)
        np.testing.assert_allclose(s.acc.gel_f.numpy(), ev.gel_force, atol=1e-9 * max(1, np.abs(ev.force).max()))
        np.testing.assert_allclose(s.acc.f.numpy()[0], ev.force[0], atol=1e-9 * max(1, np.abs(ev.force).max()))
        np.testing.assert_allclose(s.acc.m.numpy()[0], ev.moment[0], atol=1e-9 * max(1, np.abs(ev.force).max()))
    xb = np.stack([c[0] for c in cs])
    nb = np.stack([c[1] for c in cs])
    lb = np.stack([c[2] for c in cs])
    gb = np.stack([c[3] for c in cs])
    evb = wf.evaluate_cell_gel(xb, nb, lb, gb)
    ev32 = wf.evaluate_cell_gel(xb, nb, lb, gb, precision="float32")
    for b, (x, n, ln, xg) in enumerate(cs):
        ev = wf.evaluate_cell_gel(x, n, ln, xg)
        np.testing.assert_array_equal(evb.gel_force[b], ev.gel_force)
        np.testing.assert_array_equal(evb.moment[b], ev.moment)
    np.testing.assert_allclose(ev32.gel_force, evb.gel_force, atol=2e-3 * max(1, np.abs(evb.gel_force).max()))


def test_bad_shapes_are_refused():
    with pytest.raises(wf.ParameterError, match="gel_positions"):
        wf.evaluate_cell_gel([[0, 0, 0]], [[1, 0, 0]], [2.0], [0, 0, 1.7])
    with pytest.raises(wf.ParameterError, match="precision"):
        wf.evaluate_cell_gel([[0, 0, 0]], [[1, 0, 0]], [2.0], [[0, 0, 1.7]], precision="half")
