"""Time each operation of a scene's recorded step program alone (CPU or GPU).

    python benchmarks/step_profile.py [SCENE] [--device cpu] [--repeat 20] [--set k=v ...]

Builds the scene, takes 10 steps, then replays every operation of the step (hash-grid
builds, term launches, integration, growth, division) ``--repeat`` times and prints its mean
time.
"""
import argparse
import time

import warp as wp

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def name_of(op):
    owner = getattr(op, "__self__", None)
    if owner is not None and hasattr(owner, "kernel"):
        return owner.kernel.key.split("__")[-1]
    return getattr(op, "op_name", None) or getattr(op, "__qualname__", "op").replace("<lambda>", "host op")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", nargs="?", default="g2-small")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args()
    sc = load_scene(a.scene, a.set)
    model, sim = build_scene(sc, device=a.device)
    sim.step(10)
    prog = sim.solver.program(sim.states[0], sim.states[1], sim.control, model.dt)
    print(f"scene {a.scene} on {a.device}: {sim.state.live_count()} cells"
          + (f", {sim.gel.count} gel particles" if sim.gel is not None else ""))
    total = 0.0
    for op in prog:
        wp.synchronize_device(model.device)
        t0 = time.perf_counter()
        for _ in range(a.repeat):
            op()
        wp.synchronize_device(model.device)
        ms = (time.perf_counter() - t0) / a.repeat * 1e3
        total += ms
        print(f"  {name_of(op):40s} {ms:9.3f} ms")
    print(f"  {'sum':40s} {total:9.3f} ms")


if __name__ == "__main__":
    main()
