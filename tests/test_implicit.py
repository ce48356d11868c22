"""The globally linearly implicit step (``numerics.scheme = "global"``, docs/numerics.md §Global
scheme): the coupled system (M/Δt + C + Δt K) q⁺ = M/Δt q + F with every contact pair's
stiffness k G Gᵀ, solved by block-Jacobi-preconditioned conjugate gradients.

Reference equations: K = Σ_pairs k G Gᵀ, G = (g_i, −g_j), g = (ê, r × ê); a rigid translation
changes no overlap, so K annihilates it (K ≤ 2D only bounds the block scheme). Backward Euler
is first order: the error against a fine-step run falls ∝ Δt."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.testing import packed_colony

EFFECTS = ("cell_contact", "substrate", "noise", "growth")
BOX = wf.Box((-30, -30, 0), (30, 30, 20))


def make(effects=EFFECTS, n=40, capacity=128, noise=1e-7, lift=0.0, energy=False, **num):
    num.setdefault("scheme", "global")
    p = wf.Parameters(numerics=wf.NumericsParams(**num), dynamics=wf.DynamicsParams(noise=noise))
    m = wf.Model(p, effects, BOX, device="cpu")
    sim = wf.Simulation(m, capacity=capacity, energy=energy)
    x, d, ln = packed_colony(n, np.random.default_rng(5))
    sim.add_cells(x + [0.0, 0.0, lift], d, ln)
    return m, sim


def test_scheme_is_validated():
    with pytest.raises(wf.ParameterError, match=r"numerics.scheme = 'jacobi' is not allowed: expected one of"):
        wf.NumericsParams(scheme="jacobi")
    with pytest.raises(wf.ParameterError, match=r"numerics.scheme = 'global' is not allowed with numerics.integrator"):
        wf.NumericsParams(scheme="global", integrator="explicit")
    with pytest.raises(wf.ParameterError, match=r"numerics.cg_tolerance = 0.0 is out of range"):
        wf.NumericsParams(cg_tolerance=0.0)
    with pytest.raises(wf.ParameterError, match=r"numerics.cg_iterations = 0 is out of range"):
        wf.NumericsParams(cg_iterations=0)
    assert wf.NumericsParams().scheme == "block"


def _solve_once(sim):
    """Run one step's operations up to (not including) ``integrate``; return the dense A, b and
    the solution q⁺ of the coupled solve (each cell's 6 unknowns u, ω)."""
    m = sim.model
    a, b = sim.states[sim._cur], sim.states[1 - sim._cur]
    prog = sim.solver.program(a, b, sim.control, m.dt)
    keys = [getattr(getattr(getattr(op, "__self__", None), "kernel", None), "key", "") for op in prog]
    stop = next(i for i, k in enumerate(keys) if k.endswith("integrate"))
    acc = sim.acc
    for op, key in zip(prog[:stop], keys):
        if key.endswith("cg_finish"):
            npair = int(acc.pair_count.numpy()[0])  # read before cg_finish clears it
        op()
    nc = a.live_count()
    uu, uw, ww = (acc.jac_uu.numpy()[:nc], acc.jac_uw.numpy()[:nc], acc.jac_ww.numpy()[:nc])
    big = np.zeros((6 * nc, 6 * nc))
    for i in range(nc):
        big[6 * i:6 * i + 3, 6 * i:6 * i + 3] = uu[i]
        big[6 * i:6 * i + 3, 6 * i + 3:6 * i + 6] = uw[i]
        big[6 * i + 3:6 * i + 6, 6 * i:6 * i + 3] = uw[i].T
        big[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = ww[i]
    pl = acc.pairs
    ij, kk, e, ai, aj, kr = (pl.ij.numpy()[:npair], pl.k.numpy()[:npair], pl.e.numpy()[:npair],
                             pl.ai.numpy()[:npair], pl.aj.numpy()[:npair], pl.kr.numpy()[:npair])
    nn = a.n.numpy()[:nc].astype(np.float64)
    for t in range(npair):
        i, j = ij[t]
        gi, gj = np.concatenate([e[t], ai[t]]), np.concatenate([e[t], aj[t]])
        blk = -kk[t] * np.outer(gi, gj)
        pi_, pj_ = np.eye(3) - np.outer(nn[i], nn[i]), np.eye(3) - np.outer(nn[j], nn[j])
        blk[3:, 3:] -= kr[t] * pi_ @ pj_
        big[6 * i:6 * i + 6, 6 * j:6 * j + 6] += blk
        big[6 * j:6 * j + 6, 6 * i:6 * i + 6] += blk.T
    rhs = np.concatenate([acc.f.numpy()[:nc], acc.m.numpy()[:nc]], axis=1).reshape(-1)  # ρ = 0: b = F
    q = np.concatenate([acc.xu.numpy()[:nc], acc.xw.numpy()[:nc]], axis=1).reshape(-1)
    dblk = np.zeros_like(big)
    for i in range(nc):
        dblk[6 * i:6 * i + 6, 6 * i:6 * i + 6] = big[6 * i:6 * i + 6, 6 * i:6 * i + 6]
    return big, rhs, q, dblk, npair


@pytest.mark.parametrize("dt", [0.36, 36.0])
def test_solve_satisfies_the_coupled_system(dt):
    """After a relaxing start (velocities ≠ 0, the warm start), one step's CG solution satisfies
    A q⁺ = b to the stated tolerance in the preconditioner's norm, and agrees with a dense
    solve; A is symmetric positive definite and holds every contact pair."""
    tol = 1e-6
    m, sim = make(effects=("cell_contact", "substrate"), noise=0.0, precision="float64", time_step=dt,
                  cg_tolerance=tol, cg_iterations=200)
    sim.solver.set_iterations(200)
    sim.step(5)
    big, rhs, q, dblk, npair = _solve_once(sim)
    assert npair > 40  # a packed colony: more pairs than cells
    assert np.allclose(big, big.T, atol=1e-9 * np.abs(big).max())
    assert np.linalg.eigvalsh(big).min() > 0
    dinv = np.linalg.inv(dblk)
    res = rhs - big @ q
    assert np.sqrt(res @ dinv @ res) <= 1.01 * tol * np.sqrt(rhs @ dinv @ rhs)
    exact = np.linalg.solve(big, rhs)
    assert np.linalg.norm(q - exact) <= 1e-3 * np.linalg.norm(exact)
    st = sim.solver.solve_stats()
    assert st["steps"] == 6 and st["at_cap"] == 0 and st["pair_overflow"] == 0


def test_contact_stiffness_annihilates_rigid_translation():
    """In the air (contacts only, ρ = 0) A − C is Δt K, and K·(rigid translation) = 0 only if
    the pairs' off-diagonal blocks are there and right: the block scheme's matrix fails this."""
    m, sim = make(effects=("cell_contact",), noise=0.0, precision="float64", lift=5.0, time_step=3.6)
    sim.step(2)
    big, rhs, q, dblk, npair = _solve_once(sim)
    nc = big.shape[0] // 6
    lengths = sim.state.length.numpy()[:nc]
    ell = lengths + 2 * 0.8
    eta = m.params.dynamics.ambient_viscosity
    drag = np.zeros_like(big)
    for i in range(nc):
        drag[6 * i:6 * i + 3, 6 * i:6 * i + 3] = eta * np.eye(3)
        drag[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = eta * ell[i] ** 2 / 12 * np.eye(3)
    kdt = big - drag
    for axis in range(3):
        v = np.zeros(6 * nc)
        v[axis::6] = 1.0
        assert np.abs(kdt @ v).max() <= 1e-9 * np.abs(kdt).max() * nc
        if axis < 2:  # the contacts' normals lie in the layer: in-plane, the diagonal alone is not
            assert np.abs((dblk - drag) @ v).max() > 1e-3 * np.abs(kdt).max()


def _relaxed(n=40):
    """A packed colony on glass relaxed for 72 s (global scheme, fine steps): the start of the
    convergence test, with overlaps of the soft shell rather than the packing's."""
    m, sim = make(effects=("cell_contact", "substrate"), noise=0.0, precision="float64", time_step=0.36, n=n)
    sim.step(200)
    return sim.state.to_numpy()


def _from(s, dt, scheme, duration):
    p = wf.Parameters(numerics=wf.NumericsParams(scheme=scheme, precision="float64", time_step=dt),
                      dynamics=wf.DynamicsParams(noise=0.0))
    m = wf.Model(p, ("cell_contact", "substrate"), BOX, device="cpu")
    sim = wf.Simulation(m, capacity=128)
    sim.add_cells(s["position"], s["director"], s["length"], ids=s["id"])
    sim.step(int(round(duration / dt)))
    return sim.state.to_numpy()


def test_converges_to_the_reference_as_dt_shrinks():
    """Relaxation on glass for 360 s from the same relaxed packing: the global scheme's
    positions and directors approach the fine-step (0.12 s) run as Δt falls from 36 s to 1.2 s,
    first order (backward Euler) from 12 s down (measured 0.078, 0.060, 0.020, 0.006 µm at
    36, 12, 3.6, 1.2 s: at 36 s the error saturates at the size of the relaxation itself)."""
    s0 = _relaxed()
    ref = _from(s0, 0.12, "global", 360.0)
    err = {}
    for dt in (36.0, 12.0, 3.6, 1.2):
        s = _from(s0, dt, "global", 360.0)
        err[dt] = max(np.abs(s["position"] - ref["position"]).max(), np.abs(s["director"] - ref["director"]).max())
    assert err[36.0] > err[12.0] > err[3.6] > err[1.2], err
    assert err[3.6] < 0.5 * err[12.0] and err[1.2] < 0.5 * err[3.6], err  # ~1/3.3 for first order
    assert err[36.0] < 0.2, err  # µm: a quarter of R at 36 s


@pytest.mark.parametrize("dt", [0.36, 3.6, 36.0, 360.0])
def test_stability_ladder(dt):
    """The packed colony with growth, division and noise on glass, at steps up to 360 s (2 h of
    growth at most): bounded, finite, no guard. Up to 3.6 s every solve converges within the
    default cap; above, the upper layer's cells (ambient drag only, Δt k/η₀ ~ 10⁴) make the
    system stiff enough that some steps reach it (measured at 36 s: 49 of 100 steps with the
    cap 40, 6 with 300) and go on with the last iterate — counted, and still stable."""
    m, sim = make(time_step=dt)
    sim.step(min(300, int(round(7200.0 / dt))))
    sim.check()
    s = sim.state.to_numpy()
    assert np.all(np.isfinite(s["position"])) and np.abs(s["position"][:, :2]).max() < 60.0
    assert s["position"][:, 2].max() < 20.0 and s["position"][:, 2].min() > 0.0
    st = sim.solver.solve_stats()
    assert st["steps"] == min(300, int(round(7200.0 / dt)))
    assert st["max_pairs"] <= sim.acc.pair_capacity  # a full list (at 360 s: one pair-step) was grown
    if dt <= 3.6:
        assert st["at_cap"] == 0, st


@pytest.mark.parametrize("dt", [0.36, 3.6])
def test_energy_never_increases_contacts_only(dt):
    """Contacts only, in the air, growth and noise off: a packed colony relaxes and its energy
    never increases from one step to the next (ΔU ≈ −Δxᵀ(C/Δt + K/2)Δx < 0: K is the Gauss–Newton
    stiffness, above the true Hessian of repulsive contacts). Measured beyond: at 12 and 36 s
    (Δt k/η₀ ~ 10³–10⁴, each step nearly a full Newton step on the deep packing) the first steps
    raise it by up to 0.8% and 1.1% of the start energy with the trust region, by 109% and 1.2%
    without it (docs/numerics.md)."""
    from test_stability import total_energy

    m, sim = make(effects=("cell_contact",), noise=0.0, precision="float64", lift=5.0, time_step=dt, energy=True,
                  cg_tolerance=1e-6, cg_iterations=200)
    sim.solver.set_iterations(200)
    e_start = e_prev = total_energy(sim, 0.0)
    rises = []
    for _ in range(150):
        sim.step(1)
        e = total_energy(sim, 0.0)
        rises.append(e - e_prev)
        e_prev = e
    assert max(rises) <= 1e-9 * abs(e_start), max(rises)
    assert e_prev < 0.5 * e_start


def test_graph_replay_is_bit_identical():
    """The coupled solve is a fixed sequence of launches (device-side convergence): a captured
    graph replays it bit for bit, through divisions and capacity growth."""
    out = []
    for graph in ("off", "on"):
        _, sim = build_scene(load_scene("colony", ["run.stop_count=100000", "run.capacity=4",
                                                   'numerics.scheme="global"', "numerics.time_step=3.6",
                                                   f'numerics.graph="{graph}"']), device="cpu")
        sim.run(4.5 * 3600)
        out.append((sim.state.to_numpy(), sim))
    (a, sa), (b, sb) = out
    assert sb._graphs and not sa._graphs and sa.capacity > 4
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert sa.solver.solve_stats() == sb.solver.solve_stats()


def test_pair_list_overflow_is_reported_and_grown(capfd):
    """A list too small for the contacts: the pairs beyond it are coupled block-Jacobi (stable),
    counted on the device, reported at the next host check, and the list is grown."""
    m, sim = make(check_interval=10)
    sim.solver.resize(sim.capacity, pair_capacity=16)  # the packing has ~80 pairs
    sim.step(10)
    err = capfd.readouterr().err
    st = sim.solver.solve_stats()
    assert st["pair_overflow"] > 0 and "contact pair list full" in err
    assert sim.acc.pair_capacity >= 32
    sim.step(20)
    st2 = sim.solver.solve_stats()
    assert st2["pair_overflow"] == st["pair_overflow"]  # none since the list grew
    assert np.all(np.isfinite(sim.state.to_numpy()["position"]))


def test_iteration_cap_is_counted():
    """An unreachable tolerance in 2 iterations: every step reaches the cap, is counted and goes on."""
    m, sim = make(cg_iterations=2, cg_tolerance=1e-9)
    sim.step(20)
    st = sim.solver.solve_stats()
    assert st["steps"] == 20 and st["at_cap"] == 20 and st["max_iterations"] == 2 and st["short"] == 0
    assert np.all(np.isfinite(sim.state.to_numpy()["position"]))


def test_launched_iterations_grow_at_checks():
    """A tolerance that needs more than the 16 iterations launched at the start: the steps that
    run short are counted, and each host check doubles the launched count up to the cap."""
    m, sim = make(cg_iterations=64, cg_tolerance=1e-7, check_interval=5, time_step=3.6)
    assert sim.solver.launched == 16
    sim.step(5)
    st = sim.solver.solve_stats()
    assert st["short"] > 0 and st["launched"] == 32
    sim.step(10)
    assert sim.solver.launched == 64
