"""Hard cases stay bounded; a step above the stability limit stops with a clear error."""
import numpy as np
import pytest

import warpfilm as wf
from warpfilm.testing import packed_colony as colony

EFFECTS = ("cell_contact", "substrate", "noise", "growth")


def packed(precision="float32", **num):
    p = wf.Parameters(numerics=wf.NumericsParams(precision=precision, **num))
    m = wf.Model(p, EFFECTS, wf.Box((-30, -30, 0), (30, 30, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=128)
    x, d, ln = colony(40, np.random.default_rng(5))
    sim.add_cells(x, d, ln)
    return m, sim


@pytest.fixture(scope="module")
def grown_colony():
    from warpfilm.runner import build_scene
    from warpfilm.scene import load_scene

    scene = load_scene("colony", ["run.stop_count=40"])
    model, sim = build_scene(scene, device="cpu")
    sim.run(40000, stop_count=40)
    return model, sim.state.to_numpy()


def restart(model, s, **num):
    p = wf.Parameters(numerics=wf.NumericsParams(**num))
    m = wf.Model(p, model.effects, model.box, device="cpu")
    sim = wf.Simulation(m, capacity=256)
    sim.add_cells(s["position"], s["director"], s["length"], ids=s["id"])
    return sim


def test_explicit_ladder_matches_estimate_within_factor_2(grown_colony):
    """Below the explicit estimate the run is bounded; at 2x the estimate it stops clearly
    (measured limit between 1x and 2x, benchmarks/timestep_ladder.py)."""
    model, s = grown_colony
    est = wf.stability_estimate(wf.Parameters(numerics=wf.NumericsParams(integrator="explicit")), model.effects)
    sim = restart(model, s, integrator="explicit", time_step=0.5 * est.dt_crit, max_displacement=0.05)
    sim.step(2000)
    sim.check()
    assert np.all(np.isfinite(sim.state.to_numpy()["position"]))
    sim = restart(model, s, integrator="explicit", time_step=2.0 * est.dt_crit, max_displacement=0.05)
    with pytest.raises(wf.SimulationError) as e:
        sim.step(2000)
    msg = str(e.value)
    assert "cell id" in msg and "step " in msg and "critical estimate" in msg


@pytest.mark.parametrize("dt", [0.36, 36.0])
def test_implicit_bounded_far_above_explicit_limit(dt):
    m, sim = packed(time_step=dt)
    sim.step(300)
    s = sim.state.to_numpy()
    assert np.all(np.isfinite(s["position"])) and np.abs(s["position"][:, :2]).max() < 60.0
    assert s["position"][:, 2].max() < 30.0


def test_flat_cell_touch_down_vertical_and_tilting_cells_bounded():
    p = wf.Parameters(numerics=wf.NumericsParams(precision="float64"))
    m = wf.Model(p, ("substrate", "cell_contact"), wf.Box((-30, -30, 0), (30, 30, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=64)
    angles = np.linspace(0, np.pi / 2, 9)
    x = np.array([[6.0 * k, 0, 0.8 + 1e-9 + 0.5 * 2.0 * np.sin(a)] for k, a in enumerate(angles)])
    n = np.array([[np.cos(a), 0, np.sin(a)] for a in angles])
    sim.add_cells(x, n, [2.0] * len(angles))
    for _ in range(20):
        sim.step(50)
        s = sim.state.to_numpy()
        assert np.all(np.isfinite(s["position"]))
        zlow = s["position"][:, 2] - 1.0 * np.abs(s["director"][:, 2])
        assert zlow.min() > 0.0 and s["position"][:, 2].max() < 3.0


def test_far_from_origin_float32():
    """A colony 10³ µm from the origin in float32 behaves like one at the origin."""
    out = []
    for off in (0.0, 1000.0):
        p = wf.Parameters(numerics=wf.NumericsParams(precision="float32"), dynamics=wf.DynamicsParams(noise=0.0))
        m = wf.Model(p, EFFECTS, wf.Box((off - 30, off - 30, 0), (off + 30, off + 30, 20)), device="cpu")
        sim = wf.Simulation(m, capacity=128)
        x, d, ln = colony(40, np.random.default_rng(5))
        sim.add_cells(x + [off, off, 0], d, ln)
        sim.step(300)
        s = sim.state.to_numpy()
        out.append(s["position"] - [off, off, 0])
    assert np.abs(out[0] - out[1]).max() < 1e-2  # 1% of R after the packing relaxes by ~µm


def test_guard_names_the_term_that_went_non_finite():
    m, sim = packed()

    class Broken:  # a force term that returns NaN on cell 5
        name = "broken"

        def ops(self, model, state, acc, dt=0.0):
            def op():
                f = acc.f.numpy()
                f[5] = np.nan
                acc.f.assign(f)
            return [op]

    sim.solver.terms.append(Broken())
    sim.solver._programs.clear()
    with pytest.raises(wf.SimulationError) as e:
        sim.step(60)
    assert "term 'broken'" in str(e.value) and "slot 5" in str(e.value)


def test_guard_names_step_cell_and_cause():
    m, sim = packed()
    st = sim.state
    xx = st.x.numpy()
    xx[3] = [np.nan, 0, 1]
    st.x.assign(xx)
    with pytest.raises(wf.SimulationError) as e:
        sim.step(60)
    msg = str(e.value)
    assert "non-finite" in msg and "slot 3" in msg and "step 1 " in msg and "own state" in msg
    # the device halted the run: later steps changed nothing, the other cells are finite
    s = sim.state.to_numpy()
    assert np.isfinite(np.delete(s["position"], 3, axis=0)).all()
    t_halt = sim.state.time
    with pytest.raises(wf.SimulationError):
        sim.step(60)
    assert sim.state.time == t_halt


@pytest.mark.parametrize("e0,ec", [(100.0, 30e3), (5e3, 30e3), (300.0, 300e3)])
def test_stiffness_sweep_deep_contacts_bounded(e0, ec):
    """Packed colony with overlaps deep in the hard core, across the E₀ sweep and a 10× stiffer core."""
    p = wf.Parameters(cell=wf.CellParams(shell_modulus=e0, core_modulus=ec))
    m = wf.Model(p, EFFECTS, wf.Box((-30, -30, 0), (30, 30, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=128)
    x, d, ln = colony(40, np.random.default_rng(5))
    x[:, 0] *= 0.8  # squeeze along x: overlaps up to ~1.7 µm
    sim.add_cells(x, d, ln)
    sim.step(400)
    s = sim.state.to_numpy()
    assert np.all(np.isfinite(s["position"])) and s["position"][:, 2].max() < 20


def test_mother_pinned_between_neighbours_divides_bounded():
    p = wf.Parameters(cell=wf.CellParams(growth_rate_cv=0.0))
    m = wf.Model(p, EFFECTS, wf.Box((-30, -30, 0), (30, 30, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=16)
    lm, r = 3.6, 0.8
    z = 0.756
    # mother about to divide, pressed at both tips and both sides to the deepest overlap the
    # model allows (hard cores touching, δ = 2(R − R_c) = 0.6 µm)
    deep = 2 * (r - 0.5)
    x = [[0, 0, z], [lm / 2 + r + 1.0 + r - deep, 0, z], [-(lm / 2 + r + 1.0 + r - deep), 0, z],
         [0, 2 * r - deep, z], [0, -(2 * r - deep), z]]
    sim.add_cells(x, [[1, 0, 0]] * 5, [lm - 1e-4, 2.0, 2.0, 3.0, 3.0])
    sim.step(2000)
    s = sim.state.to_numpy()
    assert sim.state.live_count() >= 6
    assert np.all(np.isfinite(s["position"])) and np.abs(s["position"]).max() < 30


@pytest.mark.parametrize("modulus", [10.0, 1e5])
def test_gel_extreme_moduli_with_cell_bounded(modulus):
    from warpfilm.gel import Gel

    p = wf.Parameters(gel=wf.GelParams(modulus=modulus, void_radius=2.5))
    m = wf.Model(p, ("cell_contact", "growth", "substrate", "gel", "gel_substrate", "cell_gel", "cell_gel_adhesion"),
                 wf.Box((-6, -6, 0), (6, 6, 8)), device="cpu")
    gel = Gel.build(m, void_centres=[[0, 0, 0.75]])
    sim = wf.Simulation(m, capacity=16)
    sim.add_cells([[0, 0, 2.0]], [[1, 0, 0.1]], [3.4])  # tips start inside the gel
    sim.step(600)
    g = sim.state.gel_x.numpy()
    s = sim.state.to_numpy()
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(s["position"]))
    assert np.abs(g - gel.x_ref.numpy()).max() < 3.0


R_CELL = 0.8


def total_energy(sim, rho):
    """Potential (all declared terms) + kinetic energy [pN·µm] of the live cells."""
    sim.solver.eval_forces(sim.state)
    n = sim.state.live_count()
    u = sim.acc.energy.numpy()[:n].sum()
    s = sim.state.to_numpy()
    ln = s["length"]
    m = rho * (4 / 3 * np.pi * R_CELL**3 + np.pi * R_CELL**2 * ln)
    inertia = m * ((ln + 2 * R_CELL) ** 2 / 12 + R_CELL**2 / 4)
    k = 0.5 * (m * (s["velocity"] ** 2).sum(1) + inertia * (s["angular_velocity"] ** 2).sum(1)).sum()
    return u + k


def test_energy_conserved_without_drag_growth_noise():
    """Explicit Newton–Euler, η₀ = 0, no noise or growth: three cells collide (side-on, tip-on,
    with spin). Symplectic Euler: the energy oscillates by a few % during contact (O(Δt)) and
    returns; stated drift after the collisions: < 1% at Δt = 0.1 Δt_crit."""
    p = wf.Parameters(dynamics=wf.DynamicsParams(ambient_viscosity=0.0, noise=0.0),
                      numerics=wf.NumericsParams(integrator="explicit", density=4.0, precision="float64", safety=0.1))
    m = wf.Model(p, ("cell_contact",), wf.Box((-20, -20, -20), (20, 20, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=8, energy=True)
    sim.add_cells([[0, 0, 0], [0.3, 1.8, 0.05], [-3.3, -0.3, 0]], [[1, 0, 0], [1, 0.1, 0.05], [1, 0.1, 0]],
                  [2.0, 2.5, 1.5], velocity=[[0, 0, 0], [0, -0.3, 0], [0.3, 0, 0]],
                  angular_velocity=[[0, 0, 0], [0, 0, 0.02], [0, 0, 0]])
    e0 = total_energy(sim, 4.0)
    es = []
    for _ in range(400):
        sim.step(5)
        es.append(total_energy(sim, 4.0))
    es = np.array(es)
    assert (es.max() - es.min()) / e0 < 0.1
    assert abs(es[-1] - e0) / e0 < 0.01


@pytest.mark.parametrize("effects", [("cell_contact",), ("cell_contact", "substrate")])
def test_energy_never_increases_with_drag(effects):
    """Default implicit overdamped scheme, growth and noise off: a packed colony relaxes. With
    contacts only (every force and moment the gradient of one energy) its energy never
    increases from one step to the next. The substrate's lever-arm moment is not the
    orientation gradient of its energy (docs/model.md §Substrate), so on glass the energy is
    no Lyapunov function: there the test asks for the relaxation and bounds the increases."""
    p = wf.Parameters(dynamics=wf.DynamicsParams(noise=0.0), numerics=wf.NumericsParams(precision="float64"))
    m = wf.Model(p, effects, wf.Box((-30, -30, 0), (30, 30, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=128, energy=True)
    x, d, ln = colony(40, np.random.default_rng(5))
    if "substrate" not in effects:
        x = x + [0.0, 0.0, 5.0]
    sim.add_cells(x, d, ln)
    e_prev = total_energy(sim, 0.0)
    e_start = e_prev
    rises = []
    for _ in range(300):
        sim.step(1)
        e = total_energy(sim, 0.0)
        rises.append(e - e_prev)
        e_prev = e
    if "substrate" in effects:
        assert e_prev < e_start - 0.5 * abs(e_start)
        assert max(rises) < 1e-3 * abs(e_start), max(rises)
    else:
        assert max(rises) <= 1e-9 * abs(e_start), max(rises)
        assert e_prev < 0.5 * e_start


@pytest.mark.parametrize(
    "name,x2,n2",
    [
        ("parallel", [0.3, 1.2, 0], [1, 0, 0]),
        ("anti-parallel", [0.3, 1.2, 0], [-1, 0, 0]),
        ("collinear-overlapping", [0.8, 0, 0], [1, 0, 0]),
        ("crossing", [0, 0, 0], [0, 1, 0]),
        ("identical", [0, 0, 0], [1, 0, 0]),
        ("tilt-1e-6", [0.2, 1.3, 0], [1, 1e-6, 0]),
        ("tilt-1e-3", [0.2, 1.3, 0], [1, 1e-3, 0]),
    ],
)
def test_degenerate_pairs_run_bounded(name, x2, n2):
    """Each degenerate geometry as a run: two cells in the air, overdamped, 300 steps."""
    p = wf.Parameters(numerics=wf.NumericsParams(precision="float64"), dynamics=wf.DynamicsParams(noise=0.0))
    m = wf.Model(p, ("cell_contact",), wf.Box((-20, -20, -20), (20, 20, 20)), device="cpu")
    sim = wf.Simulation(m, capacity=4)
    sim.add_cells([[0, 0, 0], x2], [[1, 0, 0], n2], [2.0, 2.0])
    last = sim.state.to_numpy()["position"]
    for _ in range(30):
        sim.step(10)
        s = sim.state.to_numpy()
        assert np.all(np.isfinite(s["position"])) and np.all(np.isfinite(s["director"]))
        assert np.abs(s["position"] - last).max() < 10 * 0.05  # ≤ trust region per step
        last = s["position"]
    # they end apart: no overlap left beyond the soft shell
    ev = wf.evaluate_cell_contact(s["position"], s["director"], s["length"], p)
    assert np.abs(ev.force).max() < 50.0


def test_cell_lifting_off_the_substrate():
    """Explicit Newton–Euler with mass: an adhered cell launched upward leaves the glass cleanly."""
    p = wf.Parameters(dynamics=wf.DynamicsParams(noise=0.0),
                      numerics=wf.NumericsParams(integrator="explicit", density=4.0, precision="float64"))
    m = wf.Model(p, ("substrate",), wf.Box((-20, -20, 0), (20, 20, 40)), device="cpu")
    sim = wf.Simulation(m, capacity=4)
    from warpfilm.model import flat_equilibrium_overlap

    # launched at 6 µm/s: kinetic energy ½ρVv² ≈ 440 pN·µm, about 3x the adhesion well Σ₀√(Rδ_eq)L
    sim.add_cells([[0, 0, 0.8 - flat_equilibrium_overlap(p)]], [[1, 0, 0.05]], [2.0], velocity=[[0, 0, 6.0]])
    zs = []
    for _ in range(100):
        sim.step(20)
        s = sim.state.to_numpy()
        assert np.all(np.isfinite(s["position"]))
        zs.append(s["position"][0, 2])
    assert max(zs) > 0.8 and min(zs) > 0.0  # it left the plane and never went through it
