"""A scene stepped with captured graphs, then checked (CUDA graph path smoke test).

    python benchmarks/graph_check.py [SCENE] [--device cuda:0] [--steps 200] [--set k=v ...]
"""
import argparse

from warpfilm.scene import load_scene
from warpfilm.simulation import build_scene

ap = argparse.ArgumentParser()
ap.add_argument("scene", nargs="?", default="g2-small")
ap.add_argument("--device", default="cuda:0")
ap.add_argument("--steps", type=int, default=200)
ap.add_argument("--set", action="append", default=[])
a = ap.parse_args()
model, sim = build_scene(load_scene(a.scene, a.set), device=a.device)
sim.step(a.steps)
sim.check()
print(f"{a.scene} on {a.device}, graphs {sim.use_graphs}: {a.steps} steps ok, {sim.state.live_count()} cells")
