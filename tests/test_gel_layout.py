"""The gel's fast layouts (issue 19/16): the excluded volume's Verlet list and the gathered
angle springs give the forces of the reference implementations (cell-list walk, scattered
atomics) to round-off, and the Verlet list is rebuilt on the device exactly when needed."""
import numpy as np
import pytest
import warp as wp

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.terms.base import Accumulators
from warpfilm.terms.gel import GelExclusion


def _model(box=((0, 0, 0), (8, 8, 8)), **gel):
    p = wf.Parameters(gel=wf.GelParams(void_radius=0.0, **gel), numerics=wf.NumericsParams(precision="float64"))
    return wf.Model(p, effects=("gel",), box=wf.Box(*box), device="cpu")


def _squeezed(rng, model, factor=0.87):
    """A built block squeezed about its centre with noise: many unbonded pairs within r_ex."""
    gel = Gel.build(model)
    xr = gel.x_ref.numpy().astype(np.float64)
    c = xr.mean(0)
    x = c + (xr - c) * factor + rng.normal(scale=0.08, size=xr.shape)
    st = wf.State(model, 2)
    st.gel_x.assign(x)
    return gel, st, x


def _run(model, ops):
    for op in ops:
        op()


def _forces(model, st, ex, reference=False):
    acc = Accumulators(model, 2, energy=True)
    dt = model.dt
    _run(model, ex.reference_ops(model, st, acc, dt) if reference else ex.ops(model, st, acc, dt))
    return acc.gel_energy.numpy().copy(), acc.gel_f.numpy().copy(), acc.gel_jac.numpy().copy()


def test_verlet_list_forces_equal_the_cell_list_walk(rng):
    model = _model()
    gel, st, x = _squeezed(rng, model)
    ex = GelExclusion(model)
    e, f, j = _forces(model, st, ex)
    e_ref, f_ref, j_ref = _forces(model, st, ex, reference=True)
    assert np.count_nonzero(np.abs(f).sum(1)) > gel.count // 2  # most particles feel it
    scale = np.abs(f_ref).max()
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(j, j_ref, rtol=0, atol=1e-12 * np.abs(j_ref).max())
    np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-12 * np.abs(e_ref).max())
    # the virial: list = walk
    w = wp.zeros(gel.count, dtype=model.mat, device=model.device)
    w_ref = wp.zeros(gel.count, dtype=model.mat, device=model.device)
    ex.gel_virial(model, st, w)
    _run(model, ex.reference_ops(model, st, None, 0.0, virial=w_ref))
    np.testing.assert_allclose(w.numpy(), w_ref.numpy(), rtol=0, atol=1e-12 * np.abs(w_ref.numpy()).max())


def test_verlet_list_rebuilds_only_past_half_the_skin_and_result_is_independent_of_builds(rng):
    model = _model()
    gel, st, x = _squeezed(rng, model)
    ex = GelExclusion(model)
    _forces(model, st, ex)
    assert ex.builds == 1
    skin = ex.skin
    # every particle moves by less than skin/2: no rebuild, and the stale list gives the
    # forces of a fresh one bit for bit (rows sorted by index, the pair law exact)
    step = rng.normal(size=x.shape)
    step *= 0.45 * skin / np.linalg.norm(step, axis=1, keepdims=True)
    st.gel_x.assign(x + step)
    e1, f1, j1 = _forces(model, st, ex)
    assert ex.builds == 1
    fresh = GelExclusion(model)
    e2, f2, j2 = _forces(model, st, fresh)
    assert fresh.builds == 1
    assert np.array_equal(f1, f2) and np.array_equal(j1, j2) and np.array_equal(e1, e2)
    # one particle moves by more than skin/2: the next evaluation rebuilds
    x2 = x + step
    x2[7] += np.array([0.55 * skin, 0.0, 0.0])
    st.gel_x.assign(x2)
    _forces(model, st, ex)
    assert ex.builds == 2


def test_verlet_list_overflow_halts_the_run_with_a_named_guard(monkeypatch):
    import warpfilm.terms.gel as wg
    from warpfilm.params import CompressionParams

    monkeypatch.setattr(wg, "pair_slots", lambda gp: 2)
    p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=0.0, strain=0.2),
                      gel=wf.GelParams(void_radius=0.0))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-5, -5, 0), (5, 5, 4)), device="cpu")
    Gel.build(m)
    sim = wf.Simulation(m, capacity=2)
    with pytest.raises(wf.SimulationError, match="Verlet-list row") as e:
        sim.step(40)
        sim.check()
    assert f"run stopped at step {sim.state.steps} (t ~ {sim.state.time:.6g} s)" in str(e.value)


def test_exclusion_step_in_graph_order_is_one_recorded_sequence():
    """The list's operations are the same recorded sequence every step (gated on the device):
    stepping twice replays the program of the first step (no host decision)."""
    model = _model(box=((0, 0, 0), (6, 6, 6)))
    Gel.build(model)
    sim = wf.Simulation(model, capacity=2)
    sim.step(2)
    progs = dict(sim.solver._programs)
    sim.step(2)
    assert sim.solver._programs.keys() == progs.keys()
    assert all(sim.solver._programs[k] is progs[k] for k in progs)


def _network_forces(model, st, term):
    acc = Accumulators(model, 2, energy=True)
    _run(model, term.ops(model, st, acc, model.dt))
    return acc.gel_energy.numpy().copy(), acc.gel_f.numpy().copy(), acc.gel_jac.numpy().copy()


@pytest.mark.parametrize("exclusion", [1.0, 0.0])
def test_gathered_network_equals_the_scattered_one(rng, exclusion):
    """The gathered layout (bonds, angles as vertex and as end from the incidence rows, excluded
    volume, one kernel) gives the scattered layout's forces, stiffness and energy to round-off,
    with a patterned modulus (the angle stiffness is its vertex's)."""
    from warpfilm.terms.gel import GelNetwork

    model = _model(exclusion_stiffness=exclusion)
    gel, st, x = _squeezed(rng, model)
    ymod = rng.uniform(0.3, 1.0, size=gel.count)
    gel.ymod.assign(ymod)
    scatter = GelNetwork(model, 2, layout="scatter")
    gather = GelNetwork(model, 2, layout="gather")
    assert gather.incidence.inc_n.numpy().sum() == 2 * gel.ang_n.numpy().sum() > 0
    e_s, f_s, j_s = _network_forces(model, st, scatter)
    e_g, f_g, j_g = _network_forces(model, st, gather)
    assert np.abs(f_s).max() > 1
    np.testing.assert_allclose(f_g, f_s, rtol=0, atol=1e-12 * np.abs(f_s).max())
    np.testing.assert_allclose(j_g, j_s, rtol=0, atol=1e-12 * np.abs(j_s).max())
    np.testing.assert_allclose(e_g.sum(), e_s.sum(), rtol=1e-12)
    np.testing.assert_allclose(f_g.sum(0), 0, atol=1e-9 * np.abs(f_g).max())  # equal and opposite


def test_gathered_network_is_the_energy_gradient(rng):
    from warpfilm.terms.gel import GelNetwork

    model = _model(box=((0, 0, 0), (4, 4, 4)))
    gel, st, x = _squeezed(rng, model, factor=0.9)
    term = GelNetwork(model, 2, layout="gather")
    e0, f, _ = _network_forces(model, st, term)
    h = 1e-6
    for i in rng.choice(gel.count, size=6, replace=False):
        for a in range(3):
            es = []
            for sgn in (1, -1):
                xx = x.copy()
                xx[i, a] += sgn * h
                st.gel_x.assign(xx)
                es.append(_network_forces(model, st, term)[0].sum())
            np.testing.assert_allclose(f[i, a], -(es[0] - es[1]) / (2 * h), atol=1e-6 * np.abs(f).max())


def test_incidence_rows_are_sorted_and_complete():
    model = _model(box=((0, 0, 0), (5, 5, 5)))
    gel = Gel.build(model)
    inc = gel.angle_incidence()
    n = inc.inc_n.numpy()
    vi, vo, c0 = inc.inc_i.numpy(), inc.inc_o.numpy(), inc.inc_c0.numpy()
    assert vi.shape == (gel.count, n.max())  # ELL rows as wide as the longest
    bj, ab, ac, an = gel.bond_j.numpy(), gel.ang_ab.numpy(), gel.ang_c0.numpy(), gel.ang_n.numpy()
    want = {}
    for i in range(gel.count):
        for a in range(an[i]):
            j, k = bj[i, ab[i, a] // 64], bj[i, ab[i, a] % 64]
            want.setdefault(j, []).append((i, k, ac[i, a]))
            want.setdefault(k, []).append((i, j, ac[i, a]))
    for p in range(gel.count):
        row = [(vi[p, s], vo[p, s], c0[p, s]) for s in range(n[p])]
        assert row == sorted(want.get(p, [])), p


def test_cell_gel_parallel_over_gel_cells_equals_the_serial_walk(rng):
    """The cell–gel term parallel over (cell, covering gel cell) with a per-cell sum in fixed
    order gives the one-thread-per-cell walk's forces, moments, stiffness blocks and energy (cells
    and gel particles) to round-off; several cells share gel particles."""
    from warpfilm.terms.gel import CellGel

    p = wf.Parameters(gel=wf.GelParams(void_radius=0.0), numerics=wf.NumericsParams(precision="float64"))
    model = wf.Model(p, effects=("gel", "cell_gel", "cell_gel_adhesion"), box=wf.Box((-6, -6, 0), (6, 6, 6)),
                     device="cpu")
    Gel.build(model)
    sim = wf.Simulation(model, capacity=16, energy=True)
    k = 9
    xc = np.c_[rng.uniform(-4, 4, size=(k, 2)), rng.uniform(1.5, 4.5, size=k)]
    nc = rng.normal(size=(k, 3))
    nc /= np.linalg.norm(nc, axis=1, keepdims=True)
    sim.add_cells(xc, nc, rng.uniform(2.0, 4.0, size=k))
    term = next(t for t in sim.solver.terms if isinstance(t, CellGel))
    out = []
    for ops in (term.ops, term.serial_ops):
        acc = Accumulators(model, sim.capacity, energy=True)
        _run(model, ops(model, sim.state, acc, model.dt))
        out.append([a.numpy().copy() for a in (acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.energy,
                                               acc.gel_f, acc.gel_jac)])
    assert np.count_nonzero(np.abs(out[1][6]).sum(1)) > 20  # many particles touched
    for a, b in zip(*out):
        assert np.abs(b).max() > 0
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize("layout", ["gather", "scatter"])
def test_slot_major_storage_gives_the_same_bits(monkeypatch, layout):
    """The per-particle slot arrays (bonds, angles, incidence, Verlet list) stored slot-major, as
    on a CUDA device (``slot_rows``: coalesced reads of slot b by consecutive particles), give
    exactly the particle-major forces, stiffness and energy: the layout moves addresses, not
    values or the order of a sum."""
    from warpfilm.terms.gel import LAYOUT_ENV, GelNetwork, slot_columns

    out = []
    for mode in ("rows", "columns"):
        monkeypatch.setenv(LAYOUT_ENV, mode)
        model = _model(exclusion_stiffness=1.0)
        gel, st, x = _squeezed(np.random.default_rng(7), model)
        assert slot_columns(model.device) == (mode == "columns")
        assert gel.bond_j.is_contiguous == (mode == "rows")
        out.append((gel.bond_j.numpy().copy(), _network_forces(model, st, GelNetwork(model, 2, layout=layout))))
    (bj_r, (e_r, f_r, j_r)), (bj_c, (e_c, f_c, j_c)) = out
    np.testing.assert_array_equal(bj_c, bj_r)
    assert np.abs(f_r).max() > 1
    np.testing.assert_array_equal(f_c, f_r)
    np.testing.assert_array_equal(j_c, j_r)
    np.testing.assert_array_equal(e_c, e_r)


def test_layout_env_is_checked(monkeypatch):
    from warpfilm.params import ParameterError
    from warpfilm.terms.gel import LAYOUT_ENV, slot_columns

    monkeypatch.setenv(LAYOUT_ENV, "diagonal")
    with pytest.raises(ParameterError, match="WARPFILM_GEL_LAYOUT = 'diagonal' is not allowed"):
        slot_columns("cpu")
