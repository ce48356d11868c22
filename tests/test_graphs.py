"""Captured graphs: the steps between host checks replayed as one graph give the same state,
bit for bit, as step-by-step launches — through divisions, capacity growth and the gel."""
import numpy as np
import pytest

from warpfilm.scene import load_scene


def _run(name, overrides, graph, duration):
    _, sim = load_scene(name, [*overrides, f'numerics.graph="{graph}"']).build(device="cpu")
    sim.run(duration)
    out = sim.state.to_numpy()
    if sim.gel is not None:
        out["gel"] = sim.gel.x.numpy()
    return out, sim


@pytest.mark.parametrize("name,overrides,duration", [
    ("colony", ["run.stop_count=100000", "run.capacity=4"], 4.5 * 3600),
    ("lateral-compression-small", ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]", "compression.start=600.0",
                                   "compression.ramp=600.0"], 3600.0),
])
def test_graph_replay_is_bit_identical(name, overrides, duration):
    a, sa = _run(name, overrides, "off", duration)
    b, sb = _run(name, overrides, "on", duration)
    assert sb.use_graphs and sb._graphs and not sa._graphs
    assert sa.capacity == sb.capacity
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    if name == "colony":
        assert sa.capacity > 4 and a["id"].shape[0] >= 8  # grew, divided
