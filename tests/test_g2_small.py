"""The small G-II scene on the CPU: cells grow into the gel, which is displaced around them."""
import numpy as np

import warpfilm as wf
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def test_g2_small_cells_grow_into_gel(tmp_path):
    scene = load_scene("g2-small", ["run.stop_count=8"])
    model, sim = build_scene(scene, device="cpu")
    x0 = sim.state.gel_x.numpy().astype(np.float64)
    with wf.io.RunWriter(tmp_path / "g2.h5", sim.model, scene, capacity=sim.capacity) as w:
        sim.run(4.2 * 3600, writer=w, frame_interval=1800.0, stop_count=8)
    s = sim.state.to_numpy()
    x = sim.state.gel_x.numpy().astype(np.float64)
    assert s["id"].shape[0] >= 8
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(s["position"]))
    d = np.linalg.norm(x - x0, axis=1)
    r0 = np.linalg.norm(x0 - [0, 0, 0.75], axis=1)
    # the gel is pushed away near the biofilm and stays put far from it and at the anchors
    assert d[r0 < 6].max() > 0.3
    assert np.median(d[r0 > 15]) < 0.05
    anch = sim.gel.anchor.numpy() != 0
    np.testing.assert_allclose(x[anch], sim.gel.x_ref.numpy()[anch], atol=1e-6)
    # no cell has passed through the gel: every cell is within the grown void region
    assert np.linalg.norm(s["position"][:, :2], axis=1).max() < 10
    run = wf.open_run(tmp_path / "g2.h5")
    assert run.frames[-1].gel["position"].shape == x.shape
    # the glass is never crossed at 1 kPa (the hard core meets it): every centre line at z ≥ 0
    for fr in run.frames:
        c = fr.cells
        assert np.min(c["position"][:, 2] - 0.5 * c["length"] * np.abs(c["director"][:, 2])) >= 0.0
