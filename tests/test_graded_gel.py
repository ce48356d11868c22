"""The graded gel (docs/model.md §5 Decision "A graded network", warpfilm.grading): fine where the
cells are, coarse far away. Stress-free at rest, forces = −∇ energy across the transition (springs,
angles, excluded volume, gel on glass), the per-particle constants scale as the Decision says,
a cell at the fine region's edge trips the guard with its message, a graded run resumes bit for
bit, and the network holds far fewer particles than the uniform one."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.grading import FineRegion, fine_radius
from warpfilm.runner import build, resume, start
from warpfilm.scene import load_scene
from warpfilm.simulation import FineRegionExceeded
from warpfilm.terms.gel import GelNetwork, GelSubstrate
from warpfilm.testing import assert_gel_forces_are_minus_gradient, gel_energy_forces

GRADED = ['gel.grading="on"', "gel.fine_radius=5", "gel.grading_ratio=1.5", "gel.max_spacing=4"]


def _small(extra=(), effects=None):
    sets = ["box.lo=[-10.0,-10.0,0.0]", "box.hi=[10.0,10.0,10.0]", *GRADED, *extra]
    if effects is not None:
        sets.append("effects=" + str(list(effects)).replace("'", '"'))
    return load_scene("g2-small", sets)


def test_spacing_field_grows_by_the_ratio_and_is_capped():
    p = wf.Parameters(gel=wf.GelParams(grading="on", grading_ratio=1.2, max_spacing=4.0))
    r = FineRegion.of(p, (0.0, 0.0, 0.0), 10.0)
    a0 = p.gel.spacing
    x = np.array([[0, 0, 0], [10, 0, 0], [10 + a0, 0, 0], [10 + 10 * a0, 0, 0], [1e3, 0, 0]], float)
    np.testing.assert_allclose(r.scale(x), [1.0, 1.0, 1.2, 3.0, 4.0])
    # the sampled density is ρ₀ s⁻³: the count in a box matches the integral
    rng = np.random.default_rng(3)
    pts = r.sample((-30, -30, -30), (30, 30, 30), rng)
    expect = r.expected_count((-30, -30, -30), (30, 30, 30), cell=0.5)
    assert abs(pts.shape[0] - expect) < 4 * np.sqrt(expect)


def test_count_within_a_ball_is_the_balls_share_of_the_density():
    """``expected_count_within`` (the estimate's active region): a uniform field gives ρ₀·(4/3)πr³
    inside the box, the whole box's count beyond its corners, and on a graded field the count of
    points sampled at its density inside each ball."""
    p = wf.Parameters(gel=wf.GelParams(grading="on", grading_ratio=1.2, max_spacing=4.0))
    a0 = p.gel.spacing
    lo, hi = (-30, -30, -30), (30, 30, 30)
    uniform = FineRegion.of(p, (0.0, 0.0, 0.0), 1e3)
    got = uniform.expected_count_within(lo, hi, [20.0, 5.0, 100.0], cell=0.5)
    np.testing.assert_allclose(got[:2], 4.0 / 3.0 * np.pi * np.array([20.0, 5.0]) ** 3 / a0**3, rtol=0.02)
    assert got[2] == pytest.approx(uniform.expected_count(lo, hi, cell=0.5), rel=1e-9)
    r = FineRegion.of(p, (2.0, -1.0, 0.0), 10.0)
    pts = r.sample(lo, hi, np.random.default_rng(5))
    d = np.linalg.norm(pts - np.array(r.centre), axis=1)
    radii = np.array([8.0, 15.0, 25.0, 40.0])
    expect = r.expected_count_within(lo, hi, radii, cell=0.5)
    assert np.all(np.diff(expect) > 0)
    for rad, e in zip(radii, expect):
        assert abs(np.sum(d <= rad) - e) < 4 * np.sqrt(e) + 0.01 * e


def test_fine_radius_is_sized_from_the_scene():
    sc = load_scene("g2")
    r12 = fine_radius(sc.params, sc.effects, 1, sc.settings())
    r6 = fine_radius(sc.params, sc.effects, 1, sc.settings(6 * 3600.0))
    assert r12 > r6 > sc.params.gel.void_radius
    assert fine_radius(sc.params.replace(gel=sc.params.gel.replace(fine_radius=17.0)), sc.effects, 1,
                       sc.settings()) == 17.0


@pytest.fixture(scope="module")
def graded():
    model, sim = build([_small()], device="cpu")
    return model, sim


def test_graded_network_is_stress_free_at_rest_and_coarse_far_away(graded):
    model, sim = graded
    gel = sim.gel
    hs = gel.hscale.numpy()
    assert gel.graded and hs.min() == 1.0 and hs.max() > 2.5
    x = gel.x_ref.numpy()
    r = np.linalg.norm(x - np.asarray(gel.region.centre), axis=1)
    assert np.all(hs[r <= gel.region.radius] == 1.0)
    # the mean distance of bonded neighbours grows with the local spacing
    bn, bl = gel.bond_n.numpy(), gel.bond_l0.numpy()
    far = hs > 2.5
    near = hs == 1.0
    mean_len = lambda sel: np.mean([bl[i, :bn[i]].mean() for i in np.flatnonzero(sel) if bn[i]])
    assert mean_len(far) > 2.0 * mean_len(near)
    # at rest: no force on any particle, no motion
    x0 = sim.state.gel_x.numpy().copy()
    sim.step(50)
    assert np.abs(sim.state.gel_x.numpy() - x0).max() < 1e-5
    uniform = wf.Model(model.params.replace(gel=model.params.gel.replace(grading="off")), model.effects, model.box)
    from warpfilm.gel import estimate_particles

    assert gel.count < 0.5 * estimate_particles(uniform)



def test_forces_are_the_energy_gradient_across_the_transition():
    """A float64 graded block: springs, angles (k_ζ ∝ s³), excluded volume and the gel on glass
    (∝ s²) — the forces on particles straddling the fine region's edge are −∇E."""
    sc = _small(["numerics.precision=\"float64\"", "box.hi=[6.0,6.0,6.0]", "box.lo=[-6.0,-6.0,0.0]",
                 "gel.fine_radius=3.5", "gel.void_radius=1.5"])
    model, sim = build([sc], device="cpu")
    gel = sim.gel
    terms = [GelNetwork(model, 2), GelSubstrate(model, 2)]
    hs = gel.hscale.numpy()
    x = gel.x_ref.numpy()
    rng = np.random.default_rng(5)
    xd = x + rng.normal(scale=0.03, size=x.shape)
    st = sim.state
    st.gel_x.assign(xd)
    e0, f = gel_energy_forces(model, st, terms)
    r = np.linalg.norm(x - np.asarray(gel.region.centre), axis=1)
    edge = np.flatnonzero(np.abs(r - gel.region.radius) < 1.5)
    picks = [i for i in edge if gel.bond_n.numpy()[i] > 4][:6] + list(np.flatnonzero(hs > 1.5)[:4])
    assert any(hs[i] == 1.0 for i in picks) and any(hs[i] > 1.0 for i in picks)
    assert_gel_forces_are_minus_gradient(model, st, terms, xd, f, picks)


def test_per_particle_constants_scale_with_the_local_spacing():
    """Spring k ∝ (sᵢ+sⱼ)/2: a bond between two particles of scale s stretched by ε pulls s
    times as hard as a fine one."""
    p = wf.Parameters(gel=wf.GelParams(grading="on", grading_ratio=2.0, max_spacing=4.0),
                      numerics=wf.NumericsParams(precision="float64"))
    model = wf.Model(p, effects=("gel",), box=wf.Box((-20, -20, -20), (20, 20, 20)), device="cpu")
    a0 = p.gel.spacing
    region = FineRegion.of(p, (0.0, 0.0, 0.0), 2.0)
    # two pairs: one inside (s = 1), one far out (s = 4), each at its local rest distance
    x = np.array([[0.0, 0.0, 0.0], [a0, 0.0, 0.0], [15.0, 0.0, 0.0], [15.0 + 4 * a0, 0.0, 0.0]])
    gel = Gel(model, x, np.zeros(4, np.int32), np.ones(4), region=region)
    np.testing.assert_allclose(gel.hscale.numpy(), [1, 1, 4, 4])
    assert gel.bond_n.numpy().tolist() == [1, 1, 1, 1]
    st = wf.State(model, 2)
    eps = 0.01
    xd = x.copy()
    xd[1, 0] += eps
    xd[3, 0] += eps
    st.gel_x.assign(xd)
    _, f = gel_energy_forces(model, st, [GelNetwork(model, 2)])
    assert f[0, 0] > 0 and f[2, 0] > 0
    np.testing.assert_allclose(f[2, 0] / f[0, 0], 4.0, rtol=1e-9)


def test_a_cell_at_the_fine_regions_edge_trips_the_guard():
    sc = _small()
    model, sim = build([sc], device="cpu")
    st = sim.state
    x = st.x.numpy()
    x[0] = (sim.gel.region.radius - 1.0, 0.0, 0.8)
    for s in sim.states:
        s.x.assign(x)
    with pytest.raises(FineRegionExceeded, match="gel.fine_radius=") as e:
        sim.check()
    assert "coarse gel" in str(e.value) and "cannot be resumed" in str(e.value)


def test_the_guard_stops_a_run_with_exit_3(tmp_path):
    from test_cli import run_cli

    out = tmp_path / "g.h5"
    r = run_cli("run", "g2-small", "--out", str(out), "--device", "cpu", "--quiet", "--duration", "600",
                "--set", "box.lo=[-10.0,-10.0,0.0]", "--set", "box.hi=[10.0,10.0,10.0]",
                "--set", 'gel.grading="on"', "--set", "gel.fine_radius=4.0")
    assert r.returncode == 3, r.stderr
    assert "fine region" in r.stderr and "gel.fine_radius=" in r.stderr


def test_resume_of_a_graded_run_is_bit_identical(tmp_path):
    import h5py

    sc = _small(["run.duration=540", "run.frame_interval=180", "run.gel_every=1"])
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    start(sc, a, device="cpu", progress=False)
    start(sc, b, device="cpu", progress=False, wall_limit=0.0)
    resume(b, device="cpu", progress=False)
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert "fine_region" in fa["gel/network"].attrs
        for g in ("cells", "gel", "frames"):
            for name, ds in fa[g].items():
                if isinstance(ds, h5py.Dataset):
                    assert np.array_equal(ds[()], fb[g][name][()], equal_nan=True), (g, name)
    with wf.open_run(b) as run:
        assert run.gel_network()["region"]["radius"] == 5.0


def test_patterned_stiffness_on_a_graded_network():
    """The soft cylinder reaches into the coarse gel unchanged: every particle inside it, fine or
    coarse, has the soft factor, and the graded patterned network is stress-free at rest and stays
    still over 200 steps (the paper-size patterned-gel scene uses the graded gel)."""
    sets = ["box.lo=[-10.0,-10.0,0.0]", "box.hi=[10.0,10.0,10.0]", *GRADED, "gel.soft_cylinder_radius=4.0"]
    model, sim = build([load_scene("patterned-gel-small", sets)], device="cpu")
    gel = sim.gel
    x = gel.x_ref.numpy().astype(np.float64)
    s = gel.hscale.numpy()
    ymod = gel.ymod.numpy()
    inside = np.hypot(x[:, 0], x[:, 1]) < 4.0
    assert np.any(inside & (s > 1.5)) and np.any(inside & (s == 1.0))  # the cylinder crosses the transition
    np.testing.assert_allclose(ymod[inside], 0.1)
    np.testing.assert_allclose(ymod[~inside], 1.0)
    x0 = sim.state.gel_x.numpy().copy()
    sim.step(200)
    sim.check()
    moved = np.linalg.norm(sim.state.gel_x.numpy() - x0, axis=1)
    far = np.linalg.norm(x - np.array([0.0, 0.0, 0.0]), axis=1) > 6.0  # away from the seed cell's void
    assert np.all(np.isfinite(moved)) and moved[far].max() < 0.05 * model.params.gel.spacing


def _squeezed_graded_block():
    """A float64 graded block (fine within 3 µm, s up to 4) squeezed by 25 % about the fine
    region's centre, so that unbonded pairs of every scale come within their reach."""
    sc = load_scene("lateral-compression-small", [*GRADED, "numerics.precision=\"float64\"", "box.lo=[-9.0,-9.0,0.0]",
                                                  "box.hi=[9.0,9.0,9.0]", "gel.fine_radius=3.0", "gel.void_radius=1.5"])
    model, sim = build([sc], device="cpu")
    gel = sim.gel
    c = np.asarray(gel.region.centre)
    x = gel.x_ref.numpy()
    xd = c + 0.75 * (x - c) + np.random.default_rng(11).normal(scale=0.02, size=x.shape)
    return model, sim, xd


def test_excluded_volume_acts_at_every_scale():
    """The graded network's excluded volume under lateral compression (docs/model.md §5): every
    unbonded pair within ½(sᵢ + sⱼ)·r_ex repels with k_ex·½(sᵢ + sⱼ) — fine, coarse and mixed
    pairs alike (before, only fine pairs had it, and a 20 % lateral compression folded the coarse
    gel). The energy equals the hand sum over all pairs, the forces are −∇E on fine, coarse and
    edge particles, they sum to zero, and the Verlet rows are exactly the unbonded pairs within
    ½(sᵢ + sⱼ)(r_ex + skin). Without the compression the same squeezed network has pairs between
    fine particles only (the far field's strains are small; G-II and G-I are unchanged)."""
    from warpfilm.terms.gel import GelExclusion

    model, sim, xd = _squeezed_graded_block()
    gel, gp = sim.gel, model.params.gel
    ex = GelExclusion(model)
    st = sim.state
    st.gel_x.assign(xd)
    e0, f = gel_energy_forces(model, st, [ex])
    hs = gel.hscale.numpy().astype(np.float64)
    m = gel.count
    bn, bj = gel.bond_n.numpy(), gel.bond_j.numpy()
    bonded = np.zeros((m, m), bool)
    bonded[np.repeat(np.arange(m), bn), bj[np.arange(bj.shape[1])[None, :] < bn[:, None]]] = True
    iu, ju = np.triu_indices(m, 1)
    d = np.linalg.norm(xd[iu] - xd[ju], axis=1)
    sbar = 0.5 * (hs[iu] + hs[ju])
    r_ex = gp.exclusion_range * gp.spacing
    act = (d < r_ex * sbar) & ~bonded[iu, ju]
    k = gp.exclusion_stiffness * gel.k_unit * sbar[act]
    e_hand = np.sum(0.5 * k * (r_ex * sbar[act] - d[act]) ** 2)
    assert e0 > 0 and np.sum(act & (sbar > 1.5)) > 20 and np.sum(act & (sbar == 1.0)) > 20, np.sum(act)
    np.testing.assert_allclose(e0, e_hand, rtol=1e-9)
    np.testing.assert_allclose(f.sum(0), 0, atol=1e-9 * np.abs(f).max())  # equal and opposite
    # the Verlet rows: the unbonded pairs within ½(sᵢ + sⱼ)(r_ex + skin), in each particle's row
    skin = gp.exclusion_skin * gp.spacing
    near = (d < (r_ex + skin) * sbar) & ~bonded[iu, ju]
    want = {(a, b) for a, b in zip(iu[near], ju[near])} | {(b, a) for a, b in zip(iu[near], ju[near])}
    pn, pj = ex.pl.pair_n.numpy(), ex.pl.pair_j.numpy()
    got = {(a, b) for a in range(m) for b in pj[a, :pn[a]]}
    assert got == want
    coarse = np.flatnonzero((hs > 1.5) & (np.abs(f).sum(1) > 0))[:4]
    r = np.linalg.norm(gel.x_ref.numpy() - np.asarray(gel.region.centre), axis=1)
    edge = np.flatnonzero((np.abs(r - gel.region.radius) < 1.0) & (np.abs(f).sum(1) > 0))[:3]
    fine = np.flatnonzero((hs == 1.0) & (np.abs(f).sum(1) > 0))[:2]
    assert len(coarse) == 4 and len(edge) == 3
    assert_gel_forces_are_minus_gradient(model, st, [ex], xd, f, [*coarse, *edge, *fine])
    plain = build([_small(["numerics.precision=\"float64\"", "box.lo=[-9.0,-9.0,0.0]", "box.hi=[9.0,9.0,9.0]",
                           "gel.fine_radius=3.0", "gel.void_radius=1.5"])], device="cpu")
    ex2 = GelExclusion(plain[0])
    plain[1].state.gel_x.assign(xd)
    gel_energy_forces(plain[0], plain[1].state, [ex2])
    rows = ex2.pl.pair_n.numpy()
    pj2 = ex2.pl.pair_j.numpy()
    hs2 = plain[1].gel.hscale.numpy()
    assert rows.sum() > 0 and rows[hs2 > 1].sum() == 0
    assert all(hs2[j] == 1 for a in np.flatnonzero(rows) for j in pj2[a, :rows[a]])


def test_twenty_percent_compression_of_a_graded_block_stays_affine():
    """20 % biaxial compression (a 600 s ramp in the fast preset's 12 s steps) of a graded block,
    fine within 6 µm: no bond turns over or shortens below 0.2 of its affine length anywhere
    (before the coarse gel had the excluded volume a bond at the transition turned over here,
    r·r₀/|r₀|² = −0.03; the uniform block's smallest 0.50), the centre is strained about as the
    anchors are (the packing's seed moves it by ±0.02, uniform alike), and the coarse gel has
    excluded-volume pairs (benchmarks/graded_compression.py measures it over seeds)."""
    from warpfilm.params import CompressionParams
    from warpfilm.strainfit import central_strain

    p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=600.0, strain=0.2, interior="affine"),
                      gel=wf.GelParams(void_radius=0.0, grading="on", fine_radius=6.0),
                      numerics=wf.NumericsParams(steps_per_doubling=300.0))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-20, -20, 0), (20, 20, 8)), device="cpu")
    g = Gel.build(m, void_centres=[(0.0, 0.0, 4.0)], fine_radius=6.0)
    sim = wf.Simulation(m, capacity=2)
    sim.step(int(round(720.0 / m.dt)))
    sim.check()
    xr, x = g.x_ref.numpy().astype(np.float64), sim.state.gel_x.numpy().astype(np.float64)
    hs = g.hscale.numpy()
    eps = central_strain(xr, x, g.anchor.numpy() == 0, half_width=4.0)
    assert eps == pytest.approx(-0.2, abs=0.03), eps
    bj, bn = g.bond_j.numpy(), g.bond_n.numpy()
    i = np.repeat(np.arange(g.count), bn)
    j = bj[np.arange(bj.shape[1])[None, :] < bn[:, None]]
    ratio = np.sum((x[j] - x[i]) * (xr[j] - xr[i]), axis=1) / np.sum((xr[j] - xr[i]) ** 2, axis=1)
    assert ratio.min() > 0.2, ratio.min()
    assert ratio[(hs[i] == 1) & (hs[j] == 1)].min() > 0.3
    ex = sim.solver.terms[0].exclusion
    assert ex.pl.pair_n.numpy()[hs > 2].sum() > 0


def test_under_lateral_compression_the_guard_reads_the_cells_in_the_reference_state():
    """The fine particles move with the anchors' strain ε (the carried interior), so a cell tip at
    15 µm from the centre of a 20 µm fine region (plus the 3.3 µm reach: inside) at ε = −0.2 sits,
    in the reference state, at 18.75 µm (+ 4.1: beyond) — next to what was coarse gel: the guard
    trips there, and not at ε = 0. The active region is refused with the compression (its held
    particles would not be carried)."""
    sets = ["box.lo=[-22.0,-22.0,0.0]", "box.hi=[22.0,22.0,8.0]", *GRADED, "gel.fine_radius=20"]
    sc = load_scene("lateral-compression-small", sets)
    model, sim = build([sc], device="cpu")
    st = sim.state
    x, n, length = st.x.numpy(), st.n.numpy(), st.length.numpy()
    assert abs(n[0, 0]) == pytest.approx(1.0)
    x[0] = (15.0 - 0.5 * length[0], 0.0, 0.8)
    for s in sim.states:
        s.x.assign(x)
    sim.check()  # ε = 0: inside
    sim.control.anchor_strain.assign(np.array([[-0.2, -0.2, 0.0]], dtype=model.np_real))
    with pytest.raises(FineRegionExceeded, match="gel.fine_radius="):
        sim.check()
    with pytest.raises(wf.ParameterError, match="active_region"):
        build([load_scene("lateral-compression-small", sets + ['gel.active_region="on"'])], device="cpu")


def test_a_graded_compression_resumes_bit_for_bit():
    """Checkpointed half way up a carried 20 % ramp of a graded block (the excluded volume at every
    scale, its Verlet list rebuilt on the way) and restored into a fresh simulation: the rest of
    the ramp puts every particle where the uninterrupted run does (the list only selects
    candidates; its builds do not change a bit)."""
    from warpfilm.params import CompressionParams

    def block():
        p = wf.Parameters(compression=CompressionParams(start=60.0, ramp=480.0, strain=0.2, interior="affine"),
                          gel=wf.GelParams(void_radius=0.0, grading="on", fine_radius=5.0, grading_ratio=1.5,
                                           max_spacing=4.0),
                          numerics=wf.NumericsParams(steps_per_doubling=300.0))
        m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-14, -14, 0), (14, 14, 6)), device="cpu")
        Gel.build(m, void_centres=[(0.0, 0.0, 3.0)], fine_radius=5.0)
        return wf.Simulation(m, capacity=2)

    straight = block()
    straight.step(50)
    first = block()
    first.step(23)
    ck = first.checkpoint()
    second = block()
    second.restore(ck)
    second.step(27)
    assert straight.solver.terms[0].exclusion.builds > 3
    assert np.array_equal(second.state.gel_x.numpy(), straight.state.gel_x.numpy())
