"""The lens-shaped fine region (``gel.fine_shape = "lens"``, docs/model.md §5 Decision "A lens-shaped
fine region"): the graded network's fine gel fills the half of an oblate spheroid as wide as the ball
and lower, since a biofilm on glass spreads flat. Its growth function (``FineRegion.excess``) is
1-Lipschitz and zero on the surface, so layers still grow by at most the ratio and the guard and the
search radii stay on the safe side; the kernel's field is the host's; the built network is fine
exactly inside the lens and stress-free; a cell rising through the lens's top trips the guard,
naming the height to use; the knobs are refused where they mean nothing."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.grading import HEIGHT_ON_GLASS, FineRegion, colony_radius, expected_cells, fine_height, fine_radius
from warpfilm.params import ParameterError
from warpfilm.runner import build
from warpfilm.scene import load_scene
from warpfilm.simulation import FineRegionExceeded
from warpfilm.terms.gel import GelNetwork, GelSubstrate
from warpfilm.testing import gel_energy_forces

LENS = ['gel.grading="on"', 'gel.fine_shape="lens"', "gel.fine_radius=9", "gel.fine_height=5",
        "gel.grading_ratio=1.5", "gel.max_spacing=4"]


def _params():
    return wf.Parameters(gel=wf.GelParams(grading="on", fine_shape="lens", grading_ratio=1.2, max_spacing=6.0))


def test_excess_is_zero_on_the_lens_and_one_lipschitz():
    p = _params()
    lens = FineRegion.of(p, (1.0, -2.0, 0.5), 20.0, 8.0)
    c = np.array(lens.centre)
    # on the surface: the rim, the top, and points between
    t = np.linspace(0.0, 0.5 * np.pi, 7)
    surf = c + np.stack([20.0 * np.cos(t), np.zeros_like(t), 8.0 * np.sin(t)], axis=1)
    np.testing.assert_allclose(lens.excess(surf), 0.0, atol=1e-12)
    assert lens.excess(c[None, :])[0] == pytest.approx(-8.0)
    # 1-Lipschitz: |Δe| ≤ |Δx| for random pairs near and far (so at most the distance to the lens)
    rng = np.random.default_rng(1)
    a = c + rng.uniform(-60, 60, size=(20000, 3))
    b = a + rng.normal(scale=rng.uniform(0.01, 10.0, size=(20000, 1)), size=(20000, 3))
    assert np.all(np.abs(lens.excess(a) - lens.excess(b)) <= np.linalg.norm(a - b, axis=1) * (1 + 1e-12))
    # along the axis above the lens it is the distance; the ball is r − R
    above = c + np.array([[0.0, 0.0, 8.0 + d] for d in (0.5, 3.0, 30.0)])
    np.testing.assert_allclose(lens.excess(above), [0.5, 3.0, 30.0])
    ball = FineRegion.of(p, c, 20.0)
    np.testing.assert_allclose(ball.excess(a), np.linalg.norm(a - c, axis=1) - 20.0)
    with pytest.raises(ValueError, match="oblate"):
        FineRegion.of(p, c, 5.0, 6.0)


def test_the_kernels_field_is_the_hosts():
    """``field_scale`` (the packing's) equals ``FineRegion.scale`` for the ball and the lens."""
    import warp as wp

    from warpfilm.kernels.gel_network import gel_network_kernels

    k = gel_network_kernels(wp.float64)

    @wp.kernel
    def probe(x: wp.array(dtype=wp.vec3d), c: wp.vec3d, r: wp.float64, h: wp.float64, slope: wp.float64,
              smax: wp.float64, out: wp.array(dtype=wp.float64)):
        i = wp.tid()
        out[i] = k.field_scale(x[i], c, r, h, slope, smax)

    p = _params()
    rng = np.random.default_rng(2)
    x = rng.uniform(-50, 50, size=(4000, 3))
    for h in (0.0, 9.0):
        reg = FineRegion.of(p, (0.5, 0.0, 1.0), 15.0, h)
        out = wp.zeros(len(x), dtype=wp.float64, device="cpu")
        wp.launch(probe, dim=len(x), inputs=[wp.array(x, dtype=wp.vec3d, device="cpu"), wp.vec3d(*reg.centre),
                                              reg.radius, reg.height, (reg.ratio - 1.0) / reg.a0, reg.max_factor],
                  outputs=[out], device="cpu")
        np.testing.assert_allclose(out.numpy(), reg.scale(x), rtol=1e-12)


def test_height_is_sized_from_the_scene_below_the_radius():
    sc = load_scene("g2", ['gel.fine_shape="lens"'])
    st = sc.settings()
    r, h = fine_radius(sc.params, sc.effects, 1, st), fine_height(sc.params, sc.effects, 1, st)
    r_h = colony_radius(sc.params, sc.effects, expected_cells(sc.params, sc.effects, 1, st)) / 1.6
    c, gp = sc.params.cell, sc.params.gel
    margin = c.division_length + 2.0 * (c.radius + gp.particle_radius) + 3.0 * gp.spacing
    assert h == pytest.approx(HEIGHT_ON_GLASS * r_h + margin)
    assert 0.5 * r < h < r
    ball = load_scene("g2", ['gel.fine_shape="ball"'])
    assert fine_height(ball.params, ball.effects, 1, st) == 0.0
    set_h = load_scene("g2", ['gel.fine_shape="lens"', "gel.fine_height=12"])
    assert fine_height(set_h.params, set_h.effects, 1, st) == 12.0


@pytest.fixture(scope="module")
def lens_run():
    sc = load_scene("g2-small", ["box.lo=[-12.0,-12.0,0.0]", "box.hi=[12.0,12.0,12.0]", *LENS])
    return build([sc], device="cpu")


def test_the_network_is_fine_exactly_inside_the_lens_and_at_rest(lens_run):
    model, sim = lens_run
    gel = sim.gel
    assert gel.region.height == 5.0 and gel.region.radius == 9.0
    x, hs = gel.x_ref.numpy().astype(np.float64), gel.hscale.numpy()
    e = gel.region.excess(x)
    assert np.all(hs[e <= 0] == 1.0) and np.all(hs[e > 1e-6] > 1.0)
    # lower than the ball: fine gel reaches 9 um along the glass but only 5 um up
    c = np.asarray(gel.region.centre)
    fine = hs == 1.0
    assert np.hypot(x[fine, 0] - c[0], x[fine, 1] - c[1]).max() > 8.0
    assert (x[fine, 2] - c[2]).max() < 5.1
    assert np.sum((x[:, 2] - c[2] > 5.5) & (np.linalg.norm(x - c, axis=1) < 8.5) & ~fine) > 20
    # stress-free: no force anywhere at the built positions, nothing moves
    _, f = gel_energy_forces(model, sim.state, [GelNetwork(model, 2), GelSubstrate(model, 2)])
    assert np.abs(f).max() < 1e-3
    x0 = sim.state.gel_x.numpy().copy()
    sim.step(30)
    assert np.abs(sim.state.gel_x.numpy() - x0).max() < 1e-5


def test_a_cell_through_the_lens_top_trips_the_guard_naming_the_height(lens_run):
    model, sim = lens_run
    region = sim.gel.region
    x = sim.state.x.numpy()
    n = sim.state.n.numpy()
    c = np.asarray(region.centre)
    # lying on the glass 1 um out: inside the lens (and the ball of the same radius) — no stop
    x[0] = c + (1.0, 0.0, 0.0)
    n[0] = (1.0, 0.0, 0.0)
    for s in sim.states:
        s.x.assign(x)
        s.n.assign(n)
    sim.check()
    # standing up at the centre, its tip 1 um + half its length above: within the ball's reach,
    # beyond the lens's top
    x[0] = c + (0.0, 0.0, 1.0)
    n[0] = (0.0, 0.0, 1.0)
    for s in sim.states:
        s.x.assign(x)
        s.n.assign(n)
    reach = model.params.cell.radius + model.params.gel.particle_radius + 2.0 * region.a0  # the guard's
    d, _ = FineRegion(region.centre, region.radius, region.a0, region.ratio, region.max_factor).check(
        x[:1], n[:1], sim.state.length.numpy()[:1], reach)
    assert d < region.radius
    with pytest.raises(FineRegionExceeded, match="gel.fine_height=") as e:
        sim.check()
    assert "lens-shaped" in str(e.value) and "coarse gel" in str(e.value)


@pytest.mark.parametrize("sets, match", [
    (['gel.fine_shape="lens"'], "gel.grading"),
    (['gel.grading="on"', "gel.fine_height=5"], "gel.fine_shape"),
    (['gel.grading="on"', 'gel.fine_shape="lens"', "gel.fine_radius=5", "gel.fine_height=6"], "at most"),
])
def test_lens_knobs_are_refused_where_they_mean_nothing(sets, match):
    with pytest.raises(ParameterError, match=match):
        load_scene("g2-small", sets)


def test_the_lens_is_refused_without_glass():
    with pytest.raises(ParameterError, match="substrate"):
        load_scene("g1-small", ['gel.grading="on"', 'gel.fine_shape="lens"'])
