"""A scene stepped with captured graphs, then checked (CUDA graph path smoke test); with
``--compare`` also stepped launch by launch (``numerics.graph = "off"``) from the same start and
the two states compared bit for bit (cells and gel particles).

    python benchmarks/graph_check.py [SCENE] [--device cuda:0] [--steps 200] [--compare] [--set k=v ...]
"""
import argparse
import sys

import numpy as np

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene

ap = argparse.ArgumentParser()
ap.add_argument("scene", nargs="?", default="g2-small")
ap.add_argument("--device", default="cuda:0")
ap.add_argument("--steps", type=int, default=200)
ap.add_argument("--compare", action="store_true", help="also launch by launch, and compare bit for bit")
ap.add_argument("--set", action="append", default=[])
a = ap.parse_args()


def run(graph):
    model, sim = build_scene(load_scene(a.scene, [*a.set, f'numerics.graph="{graph}"']), device=a.device)
    sim.step(a.steps)
    sim.check()
    out = sim.state.to_numpy()
    if sim.gel is not None:
        out["gel_x"], out["gel_v"] = sim.state.gel_x.numpy(), sim.state.gel_v.numpy()
    return sim, out


sim, on = run("auto")
print(f"{a.scene} on {a.device}, graphs {sim.use_graphs} ({len(sim._graphs)} captured): {a.steps} steps ok, "
      f"{sim.state.live_count()} cells")
if a.compare:
    sim_off, off = run("off")
    diff = [k for k in on if not np.array_equal(on[k], off[k])]
    gx = np.abs(on["gel_x"] - off["gel_x"]).max() if "gel_x" in on else 0.0
    print(f"graphs on vs off after {a.steps} steps: {'bit-identical' if not diff else 'DIFFERENT in ' + ', '.join(diff)}"
          f" (max |dx| gel {gx:.3g} um)")
    sys.exit(1 if diff else 0)
