"""Worlds with a gel (issue 15): a batch of gel worlds gives, world by world, bit for bit the
state of the separate runs; no gel force (network, excluded volume, gel on glass, cell–gel)
ever crosses worlds, though all worlds fill the same box."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm import stress
from warpfilm.gel import Gel
from warpfilm.model import Model
from warpfilm.scene import load_scene
from warpfilm.simulation import Simulation
from warpfilm.terms.base import Accumulators
from warpfilm.terms.gel import CellGel, GelNetwork, GelSubstrate
from warpfilm.worlds import build_gels

#: a 12 x 12 x 8 µm block (~1300 particles) with a seed void of 1.5 µm: the cell presses on the
#: gel within the first steps
SMALL = ["box.lo=[-6.0,-6.0,0.0]", "box.hi=[6.0,6.0,8.0]", "gel.void_radius=1.5"]


def _with(p, **kw):
    d = p.to_dict()
    for k, v in kw.items():
        s, f = k.split("__")
        d[s][f] = v
    return type(p).from_dict(d)


def _worlds(p0, n):
    """n worlds differing in seed (so in their networks and particle counts), gel modulus,
    cell–gel adhesion Γ and the cells' shell modulus E₀."""
    return [_with(p0, dynamics__seed=3 + k, gel__modulus=1000.0 * (1 + 0.5 * k), gel__cell_adhesion=50.0 + 20 * k,
                  cell__shell_modulus=300.0 * (1 + 0.1 * k)) for k in range(n)]


def _separate(scene, p, steps, position=None):
    m = Model(p, scene.effects, scene.box, device="cpu")
    Gel.build(m, void_centres=scene.seeds["position"])
    s = Simulation(m, capacity=16)
    pos = scene.seeds["position"] if position is None else position
    s.add_cells(pos, scene.seeds["director"], scene.seeds["length"])
    s.step(steps)
    return s


def _batch(scene, worlds, steps, positions=None):
    m = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    build_gels(m, void_centres=scene.seeds["position"])
    s = Simulation(m, capacity=16)
    for w in range(len(worlds)):
        pos = scene.seeds["position"] if positions is None else positions[w]
        s.add_cells(pos, scene.seeds["director"], scene.seeds["length"], world=w)
    s.step(steps)
    return s


def _cell_gel_force(sim) -> float:
    """|Σ cell–gel force on the cells| [pN] of the current state: the cell presses on the gel."""
    m = sim.model
    t = next(t for t in sim.solver.terms if isinstance(t, CellGel))
    acc = Accumulators(m, sim.state.slots)
    for op in t.ops(m, sim.state, acc, m.dt):
        op()
    return float(np.abs(acc.f.numpy()).sum())


def _assert_world_equal(batch, w, sep):
    b, s = batch.state.to_numpy(w), sep.state.to_numpy()
    for k in b:
        np.testing.assert_array_equal(b[k], s[k], err_msg=f"world {w}: cells' {k}")
    sl = batch.model.gel.world_slice(w)
    for k in ("gel_x", "gel_v"):
        np.testing.assert_array_equal(getattr(batch.state, k).numpy()[sl], getattr(sep.state, k).numpy(),
                                      err_msg=f"world {w}: {k}")


@pytest.mark.parametrize("name", ["g2-small", "lateral-compression-small"])
def test_gel_worlds_equal_separate_runs_bit_for_bit(name):
    extra = ["compression.start=30", "compression.ramp=120"] if name == "lateral-compression-small" else []
    scene = load_scene(name, SMALL + extra)
    worlds = _worlds(scene.params, 3)
    steps = 120
    seps = [_separate(scene, p, steps) for p in worlds]
    batch = _batch(scene, worlds, steps)
    gel = batch.model.gel
    assert gel.nworlds == 3 and len(set(gel.world_counts)) > 1  # unequal networks: padded
    for w, sep in enumerate(seps):
        own = gel.world_gels[w]
        assert own.count == sep.model.gel.count
        np.testing.assert_array_equal(own.x_ref.numpy(), sep.model.gel.x_ref.numpy())
        np.testing.assert_array_equal(own.bond_j.numpy(), sep.model.gel.bond_j.numpy())
        assert own.k_unit == sep.model.gel.k_unit and own.mass == sep.model.gel.mass
        assert _cell_gel_force(sep) > 1.0  # the cell presses on the gel
        _assert_world_equal(batch, w, sep)
        # the per-particle virials: world w's slice is its separate run's
        np.testing.assert_array_equal(stress.gel_virials(batch, all_worlds=True)[gel.world_slice(w)], stress.gel_virials(sep))
    # the moduli differ: so do the networks' spring constants
    assert len({g.k_unit for g in gel.world_gels}) == 3
    # the parked padding never moved (anchored on the centre axis, where the strain moves nothing)
    x = batch.state.gel_x.numpy()
    for w in range(3):
        park = slice(w * gel.world_size + gel.world_counts[w], (w + 1) * gel.world_size)
        np.testing.assert_array_equal(x[park], gel.x_ref.numpy()[park])
    if name == "lateral-compression-small":  # the anchors did move
        anch = gel.world_gels[0].anchor.numpy() != 0
        sl = gel.world_slice(0)
        assert np.abs(x[sl][anch] - gel.world_gels[0].x_ref.numpy()[anch]).max() > 0.01


def test_overlapping_worlds_exchange_no_gel_force():
    """Two worlds of the same network in the same box: world 0's cell presses on its gel,
    world 1's cell is far above the gel. World 1's gel is its separate run's bit for bit, and
    visibly not world 0's."""
    scene = load_scene("g2-small", SMALL)
    p = scene.params
    far = [[0.0, 0.0, 500.0]]
    steps = 150
    batch = _batch(scene, [p, p], steps, positions=[scene.seeds["position"], far])
    sep0 = _separate(scene, p, steps)
    sep1 = _separate(scene, p, steps, position=far)
    _assert_world_equal(batch, 0, sep0)
    _assert_world_equal(batch, 1, sep1)
    gel = batch.model.gel
    x = batch.state.gel_x.numpy()
    x0, x1 = x[gel.world_slice(0)], x[gel.world_slice(1)]
    assert gel.world_counts[0] == gel.world_counts[1]
    assert _cell_gel_force(sep0) > 1.0 and _cell_gel_force(sep1) == 0.0
    assert np.abs(x0 - x1).max() > 20 * np.abs(x1 - gel.world_gels[1].x_ref.numpy()).max()


def _pressed_states(scene, worlds, rng):
    """A batch model and the separate models of ``worlds``, the gel of each squeezed with noise
    (unbonded pairs within the excluded volume's reach) and a cell lengthened into it (placed
    a little differently in each world), the same configuration in the batch's world slots and in each separate state."""
    batch = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    build_gels(batch, void_centres=scene.seeds["position"])
    bst = wf.State(batch, 4)
    seps = []
    xb = bst.gel_x.numpy()
    for w, p in enumerate(worlds):
        m = Model(p, scene.effects, scene.box, device="cpu")
        Gel.build(m, void_centres=scene.seeds["position"])
        st = wf.State(m, 4)
        xr = m.gel.x_ref.numpy().astype(np.float64)
        c = np.array([0.0, 0.0, 0.75])
        x = (c + (xr - c) * 0.9 + rng.normal(scale=0.06, size=xr.shape)).astype(xr.dtype)
        st.gel_x.assign(x)
        xb[batch.gel.world_slice(w)] = x
        cells = ([[0.3 * w, 0.0, 0.75]], [[1.0, 0.2 * w, 0.0]], [2.4 + 0.3 * w])  # each world its own cell
        st.set_cells(*cells)
        bst.set_cells(*cells, world=w)
        seps.append((m, st))
    bst.gel_x.assign(xb)
    return batch, bst, seps


def _term_forces(model, state, term, ops="ops"):
    acc = Accumulators(model, state.slots, energy=True)
    for op in getattr(term, ops)(model, state, acc, model.dt):
        op()
    return {k: getattr(acc, k).numpy().copy() for k in ("f", "m", "jac_uu", "energy", "gel_f", "gel_jac", "gel_energy")}


@pytest.mark.parametrize("term", ["network-scatter", "network-gather", "exclusion-walk", "cell_gel", "cell_gel-serial",
                                  "gel_substrate"])
def test_every_gel_kernel_keeps_to_its_world(term, rng):
    """Each gel term's forces (both network layouts, the excluded volume's reference walk, the
    cell–gel walks, the gel on glass) on a squeezed gel with a cell in it: world by world bit
    for bit those of the separate model — overlapping worlds, different networks and
    parameters."""
    scene = load_scene("g2-small", SMALL)
    worlds = _worlds(scene.params, 2)
    batch, bst, seps = _pressed_states(scene, worlds, rng)

    def make(model, st):
        if term.startswith("network"):
            return GelNetwork(model, st.slots, layout=term.split("-")[1]), "ops"
        if term == "exclusion-walk":
            return GelNetwork(model, st.slots).exclusion, "reference_ops"
        if term.startswith("cell_gel"):
            return CellGel(model, st.slots), "serial_ops" if term.endswith("serial") else "ops"
        return GelSubstrate(model, st.slots), "ops"

    fb = _term_forces(batch, bst, *make(batch, bst))
    touched = 0
    for w, (m, st) in enumerate(seps):
        fs = _term_forces(m, st, *make(m, st))
        sl, cells = batch.gel.world_slice(w), bst.world_range(w)
        for k, v in fb.items():
            part = sl if k.startswith("gel") else cells
            ref = fs[k] if k.startswith("gel") else fs[k][:st.slots]
            np.testing.assert_array_equal(v[part], ref, err_msg=f"{term}, world {w}: {k}")
        touched += np.count_nonzero(np.abs(fs["gel_f"]).sum(1))
    assert touched > 10  # the term acts
    # parked particles feel nothing
    park = np.ones(batch.gel.count, dtype=bool)
    for w in range(2):
        park[batch.gel.world_slice(w)] = False
    assert park.any() or len(set(batch.gel.world_counts)) == 1
    assert not np.any(fb["gel_f"][park])


def test_one_world_build_is_the_plain_build():
    scene = load_scene("g2-small", SMALL)
    m1 = Model(scene.params, scene.effects, scene.box, device="cpu")
    g1 = build_gels(m1, void_centres=scene.seeds["position"])
    m2 = Model(scene.params, scene.effects, scene.box, device="cpu")
    g2 = Gel.build(m2, void_centres=scene.seeds["position"])
    assert m1.gel is g1 and g1.world_gels == (g1,) and g1.world_slice(0) == slice(0, g1.count)
    for name in ("x_ref", "anchor", "ymod", "bond_j", "bond_l0", "ang_ab", "ang_c0"):
        np.testing.assert_array_equal(getattr(g1, name).numpy(), getattr(g2, name).numpy())
    with pytest.raises(IndexError):
        g1.world_slice(1)


def test_build_worlds_from_stored_networks_equals_the_build():
    """Resume: the worlds' stored networks give the same batch gel as building them."""
    scene = load_scene("g2-small", SMALL)
    worlds = _worlds(scene.params, 2)
    a = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    ga = build_gels(a, void_centres=scene.seeds["position"])
    nets = [{k: getattr(g, k).numpy() for k in ("x_ref", "anchor", "ymod", "bond_j", "bond_l0", "bond_n", "ang_ab",
                                                  "ang_c0", "ang_n")} for g in ga.world_gels]
    b = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    gb = build_gels(b, networks=nets)
    for name in ("x_ref", "anchor", "ymod", "bond_j", "bond_l0", "bond_n", "ang_ab", "ang_c0", "ang_n"):
        np.testing.assert_array_equal(getattr(ga, name).numpy(), getattr(gb, name).numpy())
    np.testing.assert_array_equal(ga.net.k_unit.numpy(), gb.net.k_unit.numpy())
    np.testing.assert_array_equal(ga.world_mass.numpy(), gb.world_mass.numpy())
    with pytest.raises(ValueError, match="3 stored networks for 2 worlds"):
        build_gels(b, networks=nets + nets[:1])


def test_build_worlds_with_a_void_per_world():
    """Each world may have its own seed cells, so its own void (``void_centres`` per world)."""
    scene = load_scene("g2-small", SMALL)
    worlds = _worlds(scene.params, 2)
    voids = [np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 1.0, 0.0]])]
    m = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    g = build_gels(m, voids)
    assert m.world_gels == g.world_gels
    for w, p in enumerate(worlds):
        mw = Model(p, scene.effects, scene.box, device="cpu")
        np.testing.assert_array_equal(g.world_gels[w].x_ref.numpy(), Gel.build(mw, voids[w]).x_ref.numpy())
        np.testing.assert_array_equal(g.x_ref.numpy()[g.world_slice(w)], g.world_gels[w].x_ref.numpy())
    with pytest.raises(ValueError, match="void centres of 1 worlds for 2 worlds"):
        build_gels(m, voids[:1])


# -- the batch runner with a gel (warpfilm.worlds): each world's run file is its run alone's
def _gel_scene(**sets):
    extra = [f"{k}={v}" for k, v in sets.items()]
    return load_scene("g2-small", SMALL + ["run.duration=540", "run.frame_interval=180", "run.gel_every=1",
                                           "run.checkpoint_every=1",
                                           'effects=["cell_contact", "growth", "substrate", "noise", "gel", '
                                           '"gel_substrate", "cell_gel", "cell_gel_adhesion", "stress"]'] + extra)


GEL_WORLDS = [{"dynamics.seed": 21}, {"dynamics.seed": 22, "gel.modulus": 2000.0, "gel.cell_adhesion": 80.0},
              {"dynamics.seed": 23, "cell.shell_modulus": 400.0, "run.duration": 360}]


def _datasets(path):
    import h5py

    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def test_gel_batch_run_files_equal_separate_runs_and_resume(tmp_path):
    from warpfilm.runner import resume, start

    scenes = [_gel_scene(**s) for s in GEL_WORLDS]
    seps = []
    for k, s in enumerate(scenes):
        seps.append(tmp_path / f"s{k}.h5")
        start(s, seps[-1], device="cpu", progress=False)
    outs = [tmp_path / f"b{k}.h5" for k in range(len(scenes))]
    start(scenes, outs, device="cpu", progress=False)
    res = [tmp_path / f"r{k}.h5" for k in range(len(scenes))]
    start(scenes, res, device="cpu", wall_limit=0.0, progress=False)  # stops at its first host check
    resume(res, device="cpu", progress=False)
    for a, b, r in zip(seps, outs, res):
        da = _datasets(a)
        assert any(k.startswith("gel") for k in da) and any("stress" in k for k in da), sorted(da)
        for other in (b, r):
            db = _datasets(other)
            assert da.keys() == db.keys(), (a, other)
            # the checkpoints' counters too (count, next_id, step, overflow, capped per world, capacity)
            # a resumed file holds other checkpoints (the one at its stop): every other dataset equal
            keys = [k for k in da if other == b or not k.startswith("checkpoint/")]
            diff = [k for k in keys if not np.array_equal(da[k], db[k], equal_nan=True)]
            assert not diff, (other.name, diff)


def test_a_retired_gel_world_is_not_stepped():
    """A retired world's gel particles get no forces and do not move; the others go on."""
    from warpfilm.runner import build

    model, sim = build([_gel_scene(**{"dynamics.seed": 21}), _gel_scene(**{"dynamics.seed": 22})], device="cpu")
    sim.step(20)
    sim.retire(1)
    s0, s1 = model.gel.world_slice(0), model.gel.world_slice(1)
    before = sim.state.gel_x.numpy().copy()
    sim.step(20)
    after = sim.state.gel_x.numpy()
    assert np.array_equal(before[s1], after[s1])
    assert not np.array_equal(before[s0], after[s0])
    sim.solver.eval_forces(sim.state)
    f = sim.solver.acc.gel_f.numpy()
    assert not np.any(f[s1]) and np.any(f[s0])
    sim.unretire({1: 1})
    assert sim.state.live.numpy().tolist() == [1, 1]


def test_world_networks_are_stored_once():
    """The worlds' own networks are views of the batch's arrays (the device holds each network
    once), their bond rows the world's own indices."""
    scene = load_scene("g2-small", SMALL)
    worlds = _worlds(scene.params, 2)
    m = Model(scene.params, scene.effects, scene.box, device="cpu", worlds=worlds)
    g = build_gels(m, scene.seeds["position"])
    for w, own in enumerate(g.world_gels):
        sl = g.world_slice(w)
        for name in ("x_ref", "anchor", "ymod", "bond_l0", "bond_n", "ang_ab", "ang_c0", "ang_n"):
            a = getattr(own, name)
            assert a.deleter is None and a.ptr == getattr(g, name)[sl].ptr, name  # a view, not a copy
        bj, n = own.bond_j.numpy(), own.bond_n.numpy()
        valid = np.arange(bj.shape[1])[None, :] < n[:, None]
        np.testing.assert_array_equal(g.bond_j.numpy()[sl][valid], bj[valid] + sl.start)
        assert bj[valid].max() < own.count
        with pytest.raises(RuntimeError, match="batch"):
            own.angle_incidence()
