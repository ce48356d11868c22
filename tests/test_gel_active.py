"""The gel's active region (``gel.active_region``, docs/model.md §5 Decision "An active region"):
particles ordered by shells about the fine region's centre, only those within R_act stepping,
R_act growing with the biofilm and never shrinking; forces = −∇E across the active front; with
every particle active the same trajectory bit for bit as with the region off; held particles
never move; a resumed run continues with its R_act bit for bit; the guard; the seeds' ball
(several seeds: the fine and active regions are centred on them and hold them)."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.gel import Gel, shell_index
from warpfilm.grading import seed_ball
from warpfilm.params import ParameterError
from warpfilm.runner import build, scene_region
from warpfilm.scene import load_scene
from warpfilm.simulation import FineRegionExceeded
from warpfilm.terms.gel import GelNetwork, GelSubstrate
from warpfilm.testing import assert_gel_forces_are_minus_gradient, gel_energy_forces

SMALL = ["box.lo=[-14.0,-14.0,0.0]", "box.hi=[14.0,14.0,12.0]", 'gel.grading="on"', "gel.fine_radius=9",
         "gel.grading_ratio=1.5", "gel.max_spacing=4"]
ACTIVE = ['gel.active_region="on"', "gel.active_factor=2"]


def _scene(extra=()):
    return load_scene("g2-small", SMALL + list(extra))


def _network(sim):
    """The stored-network dict of a simulation's gel (what a run file gives a resume)."""
    g = sim.gel
    net = {name: getattr(g, name).numpy() for name in ("x_ref", "anchor", "ymod", "bond_j", "bond_l0", "bond_n",
                                                       "ang_ab", "ang_c0", "ang_n")}
    net["region"] = dict(centre=g.region.centre, radius=g.region.radius, a0=g.region.a0, ratio=g.region.ratio,
                         max_factor=g.region.max_factor)
    return net


@pytest.fixture(scope="module")
def active():
    return build([_scene(ACTIVE)], device="cpu")


def test_particles_are_ordered_by_shells_and_the_region_starts_small(active):
    model, sim = active
    g = sim.gel
    sh = shell_index(g.x_ref.numpy(), g.region.centre, g.shell_width)
    assert np.all(np.diff(sh) >= 0)
    sim.step(1)
    n_act, n_halo, r_act = g.active_counts()
    assert 0 < n_act < n_halo <= g.count
    # R_act = factor × (tip + reach), the tip of the seed cell
    st = sim.state
    x, n, ln = st.x.numpy()[0], st.n.numpy()[0], st.length.numpy()[0]
    c = np.asarray(g.region.centre)
    tip = max(np.linalg.norm(x + 0.5 * ln * n - c), np.linalg.norm(x - 0.5 * ln * n - c))
    p = model.params
    expect = p.gel.active_factor * max(p.gel.void_radius, tip + p.cell.radius + p.gel.particle_radius
                                       + 2 * p.gel.spacing)
    assert abs(r_act - expect) < 0.05
    r = np.linalg.norm(g.x_ref.numpy().astype(np.float64) - c, axis=1)
    assert r[:n_act].max() >= r_act - 1e-6 and r[n_act:].min() >= r_act - g.shell_width  # whole shells


def test_held_particles_do_not_move_and_the_region_never_shrinks(active):
    model, sim = active
    g = sim.gel
    sim.step(20)
    n0, h0, r0 = g.active_counts()
    # a cell pushed outward for one step widens the region ...
    st = sim.state
    x = st.x.numpy()
    keep = x.copy()
    x[0, 0] += 3.0
    for s in sim.states:
        s.x.assign(x)
    sim.step(1)
    n1, h1, r1 = g.active_counts()
    assert r1 > r0 + 5.0 and n1 > n0 and h1 >= h0
    # ... and moving it back does not narrow it
    for s in sim.states:
        s.x.assign(keep)
    sim.step(5)
    assert g.active_counts()[2] == r1 and g.active_counts()[0] == n1
    for s in sim.states:
        xg = s.gel_x.numpy()
        assert np.array_equal(xg[n1:], g.x_ref.numpy()[n1:])
        assert not np.any(s.gel_v.numpy()[n1:])



@pytest.mark.parametrize("layout", ["scatter", "gather"])
def test_forces_are_the_energy_gradient_across_the_active_front(layout):
    """float64: springs, angles (scattered or gathered), excluded volume and gel on glass; the
    active particles next to held ones feel −∇E of the energy of every term that touches them,
    held particles feel nothing."""
    sc = _scene(ACTIVE + ['numerics.precision="float64"', "box.lo=[-9.0,-9.0,0.0]", "box.hi=[9.0,9.0,8.0]",
                          "gel.fine_radius=6", "gel.void_radius=1.5", "gel.active_factor=1.2"])
    model, sim = build([sc], device="cpu")
    g = sim.gel
    terms = [GelNetwork(model, 2, layout=layout), GelSubstrate(model, 2)]
    st = sim.state
    x = g.x_ref.numpy()
    rng = np.random.default_rng(11)
    gel_energy_forces(model, st, terms)  # the counts for the seed cell
    n_act, n_halo, _ = g.active_counts()
    assert 0 < n_act < n_halo < g.count
    xd = x.copy()
    xd[:n_act] += rng.normal(scale=0.05, size=(n_act, 3))
    # squeeze a few active pairs inside the excluded volume's reach (unbonded, fine)
    st.gel_x.assign(xd)
    e0, f = gel_energy_forces(model, st, terms)
    assert np.all(f[n_act:] == 0.0)
    bj, bn = g.bond_j.numpy(), g.bond_n.numpy()
    front = [i for i in range(n_act) if np.any(bj[i, :bn[i]] >= n_act)]
    assert len(front) > 10
    picks = front[:: max(1, len(front) // 8)][:8]
    assert_gel_forces_are_minus_gradient(model, st, terms, xd, f, picks)


def test_with_every_particle_active_the_trajectory_is_that_of_the_region_off():
    """The same network (the active run's, shell-ordered) stepped with the region off and with
    it on at a factor that makes every particle active: bit for bit — the active-region paths of
    the kernels change nothing but which particles step."""
    a_model, a_sim = build([_scene(ACTIVE + ["gel.active_factor=100"])], device="cpu")
    net = _network(a_sim)
    b_model, b_sim = build([_scene()], device="cpu", gel_networks=[net])
    assert a_sim.gel.active_region is not None and b_sim.gel.active_region is None
    for sim in (a_sim, b_sim):
        x = sim.state.x.numpy()
        x[0, 0] += 1.5  # into the void's wall: the gel is pushed
        for s in sim.states:
            s.x.assign(x)
        sim.step(60)
        sim.check()
    assert a_sim.gel.active_counts()[0] == a_sim.gel.count
    for name in ("gel_x", "gel_v", "x", "n", "length"):
        assert np.array_equal(getattr(a_sim.state, name).numpy(), getattr(b_sim.state, name).numpy()), name
    assert np.abs(b_sim.state.gel_x.numpy() - net["x_ref"]).max() > 1e-4  # the gel did move


def test_a_restored_checkpoint_continues_with_its_active_radius_bit_for_bit():
    sc = _scene(ACTIVE)
    model, a = build([sc], device="cpu")
    a.step(10)
    x = a.state.x.numpy()
    keep = x.copy()
    x[0, 0] += 2.5  # the region grows past what the cells need now: history a restart must keep
    for s in a.states:
        s.x.assign(x)
    a.step(1)
    for s in a.states:
        s.x.assign(keep)
    a.step(9)
    a.check()
    ck = a.checkpoint()
    r_act = a.gel.active_counts()[2]
    assert ck["gel_active_radius"][0][0] == r_act
    net = _network(a)
    runs = {}
    for tag, c in (("restored", ck), ("without", {k: v for k, v in ck.items() if k != "gel_active_radius"})):
        _, b = build([sc], device="cpu", gel_networks=[net])
        b.restore(c)
        b.step(30)
        runs[tag] = b
    a.step(30)
    for name in ("gel_x", "gel_v", "x", "n"):
        assert np.array_equal(getattr(a.state, name).numpy(), getattr(runs["restored"].state, name).numpy()), name
    assert runs["restored"].gel.active_counts() == a.gel.active_counts()
    assert runs["without"].gel.active_counts()[2] < r_act  # the test can fail: R_act is history


def _resumed_equals_uninterrupted(tmp_path, sets):
    """Run the scene through, and again stopped at once and resumed: every dataset of cells, gel and
    frames equal; returns the last checkpoint's row of radii (R_act, R_near, ...)."""
    import h5py

    from warpfilm.runner import resume, start

    sc = _scene(ACTIVE + sets + ["run.duration=360", "run.frame_interval=120", "run.gel_every=1"])
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    start(sc, a, device="cpu", progress=False)
    start(sc, b, device="cpu", progress=False, wall_limit=0.0)
    resume(b, device="cpu", progress=False)
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for grp in ("cells", "gel", "frames"):
            for name, ds in fa[grp].items():
                if isinstance(ds, h5py.Dataset):
                    assert np.array_equal(ds[()], fb[grp][name][()], equal_nan=True), (grp, name)
        ck = fa["checkpoint"]
        s = int(np.argmax(ck["step"][()]))
        return ck[f"slot{s}"]["gel_active_radius"][0][()]


def test_resume_of_an_active_run_is_bit_identical(tmp_path):
    assert _resumed_equals_uninterrupted(tmp_path, [])[0] > 0


def test_a_cell_beyond_the_active_region_trips_the_guard():
    model, sim = build([_scene(ACTIVE + ["gel.fine_radius=13", "gel.active_factor=1.2"])], device="cpu")
    sim.step(1)
    r_act = sim.gel.active_counts()[2]
    st = sim.state
    x = st.x.numpy()
    x[0] = (r_act + 0.5, 0.0, 0.8)
    for s in sim.states:
        s.x.assign(x)
    with pytest.raises(FineRegionExceeded, match="held gel"):
        sim.check()
    x[0] = (0.0, 0.0, 0.8)
    for s in sim.states:
        s.x.assign(x)
    sim.check()


def test_the_active_region_needs_the_graded_network_and_one_world():
    with pytest.raises(ParameterError, match="gel.grading"):
        wf.GelParams(active_region="on")
    sc = _scene(ACTIVE)
    from warpfilm.worlds import build_gels

    model = wf.Model(sc.params, sc.effects, sc.box, device="cpu",
                     worlds=[sc.params, sc.params.replace(dynamics=sc.params.dynamics.replace(seed=2))])
    with pytest.raises(ParameterError, match="batch of worlds"):
        build_gels(model, [np.zeros((1, 3)), np.zeros((1, 3))], fine_radius=9.0)


def test_several_seeds_centre_the_regions_on_their_ball_and_hold_them():
    """100 seeds on a 40 × 20 µm patch off the origin: the fine region (and the active region's
    centre) is the seeds' ball's centre, and its radius holds every seed."""
    rng = np.random.default_rng(0)
    pos = np.column_stack([rng.uniform(-30, 10, 100), rng.uniform(-25, -5, 100), np.full(100, 0.5)])
    c, rad = seed_ball(pos)
    np.testing.assert_allclose(c[:2], 0.5 * (pos.min(axis=0) + pos.max(axis=0))[:2])
    assert rad >= np.linalg.norm(pos - c, axis=1).max() - 1e-12 and rad < 25.0
    import copy

    from warpfilm.scene import scene_from_dict

    sc = load_scene("g2")
    data = copy.deepcopy(sc.data)
    data["seed"] = {"position": pos.tolist(), "director": [1.0, 0.0, 0.0], "on_substrate": False}
    sc100 = scene_from_dict(data)
    reg = scene_region(sc100)
    np.testing.assert_allclose(reg.centre, c)
    one = scene_region(sc)
    assert reg.radius > one.radius + rad - 1e-9  # sized for 100 seeds' cells and spread over their ball
    assert np.linalg.norm(pos - np.asarray(reg.centre), axis=1).max() < reg.radius


def test_the_builder_centres_the_fine_region_on_the_seeds_ball():
    sc = _scene()
    model = wf.Model(sc.params, sc.effects, sc.box, device="cpu")
    seeds = np.array([[-4.0, -2.0, 0.5], [2.0, -2.0, 0.5], [0.0, 1.0, 0.5]])
    g = Gel.build(model, void_centres=seeds, fine_radius=9.0)
    np.testing.assert_allclose(g.region.centre, [-1.0, -0.5, 0.5])


def test_multi_rate_is_the_same_sweep_every_nth_step():
    """gel.step_every = n: the gel moves only at steps ≡ 0 mod n, carried over between, and one
    sweep of nΔt is the n = 1 step's iteration in the displacement per sweep: with the cells
    gone and the anchors displaced, n = 4 after 4N steps is n = 1 after N steps to round-off."""
    out = {}
    for every in (1, 4):
        model, sim = build([_scene(ACTIVE + ["gel.active_factor=100", f"gel.step_every={every}"])], device="cpu")
        for s in sim.states:
            s.count.zero_()
        sim.control.anchor_disp.assign(np.array([[0.05, 0.0, 0.0]], dtype=np.float32))
        if every == 4:
            sim.step(1)  # step 0: a gel step
            x1 = sim.state.gel_x.numpy().copy()
            sim.step(3)  # steps 1-3: held
            assert np.array_equal(sim.state.gel_x.numpy(), x1)
            sim.step(4 * 30 - 4)
        else:
            sim.step(30)
        out[every] = sim.state.gel_x.numpy().astype(np.float64) - sim.gel.x_ref.numpy()
    assert np.abs(out[1]).max() > 1e-3
    np.testing.assert_allclose(out[4], out[1], atol=1e-5 * np.abs(out[1]).max() + 1e-7)


def test_multi_rate_needs_the_active_region_and_refuses_compression():
    with pytest.raises(ParameterError, match="gel.step_every"):
        wf.GelParams(grading="on", step_every=4)
    sc = load_scene("lateral-compression-small", ['gel.grading="on"', 'gel.active_region="on"', "gel.step_every=2"])
    with pytest.raises(ParameterError, match="lateral_compression"):
        build([sc], device="cpu")


@pytest.mark.parametrize("active", [True, False])
def test_n_sweeps_per_step_are_n_steps_of_the_gel(active):
    """gel.sweeps = n: each step relaxes the gel n times, the cells held. With the cells gone and
    the anchors displaced, N steps of n = 4 sweeps are 4N steps of one sweep, bit for bit (the same
    iteration, swept in place), with and without the active region."""
    sets = (ACTIVE + ["gel.active_factor=100"]) if active else ['gel.grading="on"']
    out = {}
    for sweeps, steps in ((1, 40), (4, 10)):
        model, sim = build([_scene(sets + [f"gel.sweeps={sweeps}"])], device="cpu")
        for s in sim.states:
            s.count.zero_()
        sim.control.anchor_disp.assign(np.array([[0.05, 0.0, 0.0]], dtype=np.float32))
        sim.step(steps)
        out[sweeps] = sim.state.gel_x.numpy().astype(np.float64) - sim.gel.x_ref.numpy()
    assert np.abs(out[1]).max() > 1e-3
    np.testing.assert_array_equal(out[4], out[1])


def test_sweeps_relax_the_gel_further_against_the_cells():
    """With cells pressing on the gel, more sweeps per step leave less unbalanced force on the
    gel particles the cells touch after the same steps (the gel closer to its quasi-static
    state), and gel.sweeps with gel.step_every is refused."""
    resid = {}
    for sweeps in (1, 4):
        model, sim = build([_scene(['gel.grading="on"', "gel.void_radius=1.5", f"gel.sweeps={sweeps}"])],
                           device="cpu")
        sim.step(20)
        sim.solver.eval_forces(sim.state)
        resid[sweeps] = float(np.linalg.norm(sim.solver.acc.gel_f.numpy().astype(np.float64), axis=1).max())
    assert resid[4] < 0.8 * resid[1], resid
    with pytest.raises(ParameterError, match="gel.sweeps = 2 is not allowed with gel.step_every = 2"):
        wf.GelParams(grading="on", active_region="on", step_every=2, sweeps=2)


def _pushed(sim, steps, dx=1.5):
    """Push the seed cell into the void's wall and step: the gel near it moves every step."""
    x = sim.state.x.numpy()
    x[0, 0] += dx
    for s in sim.states:
        s.x.assign(x)
    sim.step(steps)
    sim.check()


def test_a_near_zone_steps_every_step_and_the_rest_every_nth():
    """gel.near_factor: the shells within R_near = near_factor × extent step every step as n = 1;
    the rest of the active region only at steps ≡ 0 mod n, one sweep of nΔt, carried over between.
    R_near sits in component 1 of the checkpointed radius and never exceeds R_act."""
    model, sim = build([_scene(ACTIVE + ["gel.active_factor=3", "gel.step_every=4", "gel.near_factor=1.2"])],
                       device="cpu")
    g = sim.gel
    _pushed(sim, 4)  # steps 0-3: one gel step
    x0 = sim.state.gel_x.numpy().copy()
    sim.step(1)  # step 4: a gel step
    x1 = sim.state.gel_x.numpy().copy()
    r_act, r_near = g.active_radius.numpy()[0][:2]
    c = g.active.numpy()
    n_near, n_region = int(c[6]), int(c[4])
    assert 0 < n_near < n_region <= g.count and 0 < r_near < r_act
    assert r_near == pytest.approx(r_act * 1.2 / 3.0)
    moved = np.abs(x1 - x0).max(axis=1) > 0
    assert moved[:n_near].any() and moved[n_near:n_region].any()  # both zones on a gel step
    sim.step(1)  # step 5: the near zone only
    x2 = sim.state.gel_x.numpy()
    assert np.abs(x2[:n_near] - x1[:n_near]).max() > 0
    assert np.array_equal(x2[n_near:], x1[n_near:])
    assert int(g.active.numpy()[0]) == n_near


def test_a_near_zone_as_wide_as_the_region_is_every_step_bit_for_bit():
    """near_factor = active_factor: every active particle is near, so step_every = 4 with it is the
    plain step (n = 1) bit for bit — the near zone's paths change nothing but which particles wait."""
    runs = {}
    for tag, sets in (("plain", ["gel.active_factor=3"]),
                      ("near", ["gel.active_factor=3", "gel.step_every=4", "gel.near_factor=3"])):
        _, sim = build([_scene(ACTIVE + sets)], device="cpu")
        _pushed(sim, 41)
        runs[tag] = sim
    for name in ("gel_x", "gel_v", "x", "n", "length"):
        assert np.array_equal(getattr(runs["near"].state, name).numpy(), getattr(runs["plain"].state, name).numpy()), name
    assert np.abs(runs["plain"].state.gel_x.numpy() - runs["plain"].gel.x_ref.numpy()).max() > 1e-4


def test_resume_with_a_near_zone_is_bit_identical(tmp_path):
    radii = _resumed_equals_uninterrupted(tmp_path, ["gel.step_every=3", "gel.near_factor=1.5"])
    assert 0 < radii[1] < radii[0]


@pytest.mark.parametrize("sets, match", [
    (["gel.near_factor=1.5"], "gel.step_every"),
    (["gel.step_every=4", "gel.near_factor=0.5"], "out of range"),
    (["gel.step_every=4", "gel.near_factor=3"], "out of range"),  # beyond gel.active_factor = 2
])
def test_near_zone_knobs_are_refused_where_they_mean_nothing(sets, match):
    with pytest.raises(ParameterError, match=match):
        _scene(ACTIVE + sets)


def test_the_estimate_counts_the_near_zone_every_step():
    from warpfilm.gel import active_particles_along

    out = {}
    for tag, sets in (("every", []), ("n4", ["gel.step_every=4"]), ("near", ["gel.step_every=4", "gel.near_factor=1.5"])):
        sc = _scene(ACTIVE + sets)
        model = wf.Model(sc.params, sc.effects, sc.box, device="cpu")
        out[tag] = active_particles_along(model, scene_region(sc), 0.0, np.array([1.0, 8.0, 64.0]), 1e9)
    assert np.all(out["n4"] < out["near"]) and np.all(out["near"] < out["every"])
    np.testing.assert_allclose(out["n4"], out["every"] / 4)
