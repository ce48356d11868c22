"""The noise as a white random force (docs/model.md §8 Decision): its per-step amplitude scales
as √(Δt_ref/Δt), Δt_ref = 0.36 s, so the noise-driven random walk does not depend on the step,
and runs at the default step are bit for bit those of the fixed per-step amplitude."""
import numpy as np
import pytest
import warp as wp

import warpfilm as wf
from warpfilm.kernels.integrator import integrator_kernels
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.terms.dynamics import DT_REF, Noise, noise_step_factor

NOISE = 1.5e-4  # force 0.029 pN: at 1.2 s a step moves a cell 0.01 µm (trust region 0.05 µm)
CELLS = 4096
DURATION = 360.0  # s: 4000, 1000 and 300 steps


def _free_cells_msd(dt, id0):
    """Mean-square displacement [µm²] of CELLS free cells (noise only: no contacts, substrate or
    growth) after DURATION, and its standard error. ``id0``: first persistent id, so that each
    Δt draws its own noise (the draws are keyed on (seed, step, id))."""
    p = wf.Parameters(dynamics=wf.DynamicsParams(noise=NOISE),
                      numerics=wf.NumericsParams(precision="float64", time_step=dt))
    model = wf.Model(p, effects=("noise",), box=wf.Box((-40, -40, -40), (40, 40, 40)), device="cpu")
    sim = wf.Simulation(model, capacity=2 * CELLS)
    g = np.arange(CELLS)
    x = np.stack([g % 16, g // 16 % 16, g // 256], 1) * 4.0 - 30.0  # 16 × 16 × 16 cells, 4 µm apart
    d = np.random.default_rng(3).normal(size=(CELLS, 3))
    sim.add_cells(x, d, np.full(CELLS, 2.0), ids=id0 + g)
    x0 = sim.state.to_numpy()["position"]
    sim.step(int(round(DURATION / dt)))
    assert abs(sim.state.time - DURATION) < 1e-6 and sim.state.capped.numpy().sum() == 0
    r2 = ((sim.state.to_numpy()["position"] - x0) ** 2).sum(1)
    return r2.mean(), r2.std(ddof=1) / np.sqrt(CELLS)


def test_noise_driven_msd_does_not_depend_on_the_step():
    """Overdamped free cells: a step moves a cell by F Δt/η₀ in a random direction, so after T the
    MSD is (T/Δt)(F Δt/η₀)² = T Δt_ref F₀²/η₀² at every Δt (F = F₀ √(Δt_ref/Δt)). With a fixed
    per-step amplitude it would be ∝ Δt (0.25, 1, 3.3 × at 0.09, 0.36, 1.2 s)."""
    c, d = wf.CellParams(), wf.DynamicsParams()
    f0 = NOISE * c.shell_modulus * c.radius**2
    expect = DURATION * DT_REF * f0**2 / d.ambient_viscosity**2
    res = {dt: _free_cells_msd(dt, (k + 1) * 1_000_000) for k, dt in enumerate((0.09, 0.36, 1.2))}
    print({dt: (f"{m:.5f} ± {e:.5f} µm²", f"{m / expect:.3f}") for dt, (m, e) in res.items()}, f"expected {expect:.5f}")
    for dt, (m, e) in res.items():
        assert abs(m - expect) < 4 * e, (dt, m, e, expect)
    dts = list(res)
    for a, b in zip(dts, dts[1:]):
        (ma, ea), (mb, eb) = res[a], res[b]
        assert abs(ma - mb) < 4 * np.hypot(ea, eb), (a, b, res)


def test_step_factor_is_exactly_one_at_the_default_step():
    assert wf.Model(wf.Parameters(), device="cpu").dt == DT_REF  # t_double / steps_per_doubling
    assert noise_step_factor(DT_REF) == 1.0
    assert noise_step_factor(0.09) == pytest.approx(2.0, rel=1e-15)
    p = wf.Parameters(dynamics=wf.DynamicsParams(noise=3e-7))
    c = p.cell
    for real in (wp.float32, wp.float64):
        b = Noise.bind(p, real, dt=DT_REF)
        assert b.force == real(3e-7 * c.shell_modulus * c.radius**2).value
        assert b.moment == real(3e-7 * c.shell_modulus * c.radius**3).value
        b = Noise.bind(p, real, dt=1.2)
        np.testing.assert_allclose([b.force, b.moment], np.array([c.radius**2, c.radius**3]) * 3e-7 * c.shell_modulus
                                   * np.sqrt(0.3), rtol=1e-6)
    # a model binds at its own step
    for dt in (0.36, 0.09):
        q = p.replace(numerics=wf.NumericsParams(time_step=dt))
        model = wf.Model(q, device="cpu")
        noise = next(t for t in wf.Simulation(model, capacity=4).solver.terms if t.name == "noise")
        assert model.dt == dt and noise.p.structs[0].force == Noise.bind(p, model.real, dt=dt).force
        assert noise.p.structs[0].force != Noise.bind(p, model.real, dt=0.36 if dt != 0.36 else 1.2).force


def _fixed_amplitude_bind(p, real, device=None, effects=(), *, dt):
    """``Noise.bind`` as it was before the Decision: the per-step amplitude without any factor."""
    c, d = p.cell, p.dynamics
    b = integrator_kernels(real).NoiseParams()
    b.seed = d.seed
    b.force = d.noise * c.shell_modulus * c.radius**2
    b.moment = d.noise * c.shell_modulus * c.radius**3
    return b


def _colony(hours, *sets):
    _, sim = build_scene(load_scene("colony", ["run.stop_count=100000", *sets]), device="cpu")
    sim.run(hours * 3600)
    return sim.state.to_numpy()


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_default_step_runs_are_bit_identical_to_the_fixed_amplitude(monkeypatch, precision):
    """The colony at the default step (0.36 s) through its first divisions equals, bit for bit,
    the same run with the factor's code path replaced by the old fixed-amplitude binding; at
    another step the two differ (the factor is applied there)."""
    prec = f'numerics.precision="{precision}"'
    now = _colony(2.0, prec)
    other = _colony(0.25, prec, "numerics.time_step=0.09")
    monkeypatch.setattr(Noise, "bind", staticmethod(_fixed_amplitude_bind))
    before = _colony(2.0, prec)
    other_before = _colony(0.25, prec, "numerics.time_step=0.09")
    assert len(now["id"]) >= 3
    for k in now:
        assert np.array_equal(now[k], before[k]), k
    assert not np.array_equal(other["position"], other_before["position"])
