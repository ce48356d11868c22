"""A colony on glass (no gel) grows from one cell to ≥ 200 cells on the CPU."""
import numpy as np

import warpfilm as wf
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def test_colony_on_glass_grows_to_200_cells(tmp_path):
    scene = load_scene("colony", ["run.stop_count=200"])
    model, sim = build_scene(scene, device="cpu")
    with wf.io.RunWriter(tmp_path / "colony.h5", sim.model, scene, capacity=sim.capacity) as w:
        stats = sim.run(scene.run["duration"], writer=w, frame_interval=3600.0, stop_count=200)
    s = sim.state.to_numpy()
    n = s["id"].shape[0]
    assert n >= 200
    for k in ("position", "director", "length", "velocity", "angular_velocity"):
        assert np.all(np.isfinite(s[k])), k
    c = model.params.cell
    zlow = s["position"][:, 2] - 0.5 * s["length"] * np.abs(s["director"][:, 2])
    # on the substrate: no centre line through the glass, nothing flown away
    assert zlow.min() > 0.0
    assert s["position"][:, 2].max() < 40.0
    assert np.mean(zlow < c.radius) > 0.1  # a good share of the cells touches the glass
    # no pair overlaps beyond the hard core: centre-line distance ≥ 2 R_c
    sim.acc.max_overlap.zero_()
    sim.solver.eval_forces(sim.state)
    assert float(sim.acc.max_overlap.numpy()[0]) < 2 * (c.radius - c.core_radius)
    assert stats["cells"] >= 200
    run = wf.open_run(tmp_path / "colony.h5")
    fr = run.frames
    assert len(fr) >= 3 and fr[-1].cells["position"].shape == (n, 3)
    assert fr[0].time == 0.0 and fr[-1].time > 6 * 3600
