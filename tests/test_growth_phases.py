"""Growth phases of a colony on glass (docs/model.md §Colonies on glass, experiment: Drescher et
al. 2016): the first cells grow as a line and a 2D layer on the glass — no cell stands up
(|n_z| > 0.8) while N < 30, and at least 95% of the cells touch the glass (lowest point within
0.1 µm of z = 0) in every frame with N ≤ 80. And under a stiff gel the glass is never crossed:
no cell's centre line below z = 0 at 10 kPa (1 kPa: tests/test_g2_small.py)."""
import numpy as np
import pytest

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene

FRAME = 300.0  # s between the samples


def lowest_points(s, radius):
    """Lowest point of each cell's surface [µm] and of its centre line."""
    zc = s["position"][:, 2] - 0.5 * s["length"] * np.abs(s["director"][:, 2])
    return zc - radius, zc


def grow(scene_name, overrides, until_count, max_time):
    """Frames (every FRAME s of simulated time) of a scene on the CPU until ``until_count``
    cells exist or ``max_time`` [s] has passed."""
    scene = load_scene(scene_name, overrides)
    model, sim = build_scene(scene, device="cpu")
    frames = []
    t = 0.0
    while True:
        s = sim.state.to_numpy()
        frames.append(s)
        if s["id"].shape[0] >= until_count or t >= max_time:
            return model, frames
        sim.run(FRAME)
        t += FRAME


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_colony_on_glass_grows_as_a_layer_before_standing_up(seed):
    model, frames = grow("colony", [f"dynamics.seed={seed}", "run.stop_count=100000"], 81, 12 * 3600.0)
    r = model.params.cell.radius
    assert frames[-1]["id"].shape[0] > 80
    for s in frames:
        n = s["id"].shape[0]
        low, _ = lowest_points(s, r)
        if n < 30:
            assert np.abs(s["director"][:, 2]).max() <= 0.8, (seed, n, np.abs(s["director"][:, 2]).max())
        if n <= 80:
            on_glass = np.mean(low < 0.1)
            assert on_glass >= 0.95, (seed, n, on_glass)


def test_cells_under_a_stiff_gel_stay_above_the_glass():
    """g2-small at 10 kPa for 3 h: the lowest point of every centre line stays at z ≥ 0 (the
    hard core meets the glass) in every sample; the deepest indentation is printed against δ_c
    (measured over seeds and moduli: benchmarks/glass_indentation.py, docs/model.md §6)."""
    modulus = 10000.0
    model, frames = grow("g2-small", [f"gel.modulus={modulus}", "run.stop_count=100000"], 10**9, 3.0 * 3600.0)
    c = model.params.cell
    deepest = 0.0
    for s in frames:
        _, zc = lowest_points(s, c.radius)
        assert zc.min() >= 0.0, (modulus, zc.min())
        deepest = max(deepest, c.radius - zc.min())
    assert frames[-1]["id"].shape[0] >= 4
    dc = c.radius - c.core_radius
    print(f"\ng2-small at {modulus:g} Pa: deepest indentation {deepest:.3f} um (delta_c = {dc:.2f} um)")
    # the gel presses cells into the hard core, which stops them within half its radius
    assert dc < deepest < dc + 0.5 * c.core_radius, deepest
