"""Captured graphs: the steps between host checks replayed as one graph give the same state,
bit for bit, as step-by-step launches — through divisions, capacity growth and the gel."""
import numpy as np
import pytest

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def _run(name, overrides, graph, duration):
    _, sim = build_scene(load_scene(name, [*overrides, f'numerics.graph="{graph}"']), device="cpu")
    sim.run(duration)
    out = sim.state.to_numpy()
    if sim.gel is not None:
        out["gel"] = sim.state.gel_x.numpy()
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


def test_no_hash_grid_rebuilt_in_a_step():
    """Warp 1.19 uploads each CUDA HashGrid's descriptor from one static host buffer per
    dtype and a captured graph replays the upload from that address, so two HashGrids rebuilt
    in one graph get the same descriptor (seen on an H200: an illegal memory access in every
    cells+gel scene). The steps use warpfilm's own cell lists instead; keep it that way."""
    for name in ("g2-small", "lateral-compression-small", "colony"):
        model, sim = build_scene(load_scene(name, []), device="cpu")
        ops = sim.launches_per_step()
        assert not any("hash_grid" in o for o in ops), (name, ops)
        # one sorted list per neighbour search: cells; with cell_gel the gel for the cells and
        # the cells for the gel particles; the excluded volume's Verlet list is built by a
        # gated counting sort (one scan per step)
        lists = 1 + 2 * model.has("cell_gel")
        assert sum(o.startswith("radix_sort") for o in ops) == lists, ops
        verlet = model.has("gel") and model.params.gel.exclusion_stiffness > 0
        assert sum(o == "array_scan(gel pairs)" for o in ops) == verlet, ops


def test_gel_cell_list_finds_every_neighbour():
    """Candidates of a cell-list query contain every gel particle within the radius (random
    particles, random query points, wrap-around included), against brute force."""
    import warpfilm as wf
    from warpfilm.gel import Gel
    from warpfilm.terms.gel import gel_cell_list

    p = wf.Parameters(gel=wf.GelParams(void_radius=2.0))
    m = wf.Model(p, effects=["gel"], box=wf.Box((-5, -4, 0), (5, 4, 6)), device="cpu")
    gel = Gel.build(m)
    rng = np.random.default_rng(0)
    xg = gel.x_ref.numpy().astype(np.float64)
    r = 3.4
    cl = gel_cell_list(m, r)
    cl.build(m, gel.x_ref)
    inv, dims = cl.inv, [int(d) for d in cl.dims]
    start, end, order = cl.start.numpy(), cl.end.numpy(), cl.order.numpy()[:gel.count]
    assert sorted(order.tolist()) == list(range(gel.count))
    hits = 0
    for q in rng.uniform([-7, -6, -2], [7, 6, 8], size=(40, 3)):
        cand = set()
        spans = [(int(np.floor((q[a] - r) * inv)), min(int(np.floor((q[a] + r) * inv)) - int(np.floor((q[a] - r) * inv)) + 1, dims[a]))
                 for a in range(3)]
        for cz in range(spans[2][0], spans[2][0] + spans[2][1]):
            for cy in range(spans[1][0], spans[1][0] + spans[1][1]):
                for cx in range(spans[0][0], spans[0][0] + spans[0][1]):
                    c = ((cz % dims[2]) * dims[1] + cy % dims[1]) * dims[0] + cx % dims[0]
                    cand.update(order[start[c]:end[c]].tolist())
        true = set(np.nonzero(np.linalg.norm(xg - q, axis=1) <= r)[0].tolist())
        assert true <= cand
        hits += len(true)
    assert hits > 1000
