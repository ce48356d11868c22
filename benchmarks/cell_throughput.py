"""Cell-step throughput of the full cell model (contact, substrate, noise, growth, division).

Builds dense colonies of N cells on the substrate (jittered lattice, a few layers, random
in-plane directors), runs a warm-up then times steps. Prints a table and writes JSON.

    python benchmarks/cell_throughput.py [--device cpu] [--sizes 200 2000] [--steps 400]
"""
import argparse
import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import warp as wp  # noqa: E402

import warpfilm as wf  # noqa: E402


def colony(n, rng, radius=0.8):
    """n cells in a few layers over the glass, 3.0 µm apart along x, 1.6 µm across and up."""
    layers = max(1, int(round(n ** (1 / 3) / 4)))
    per_layer = int(np.ceil(n / layers))
    side = int(np.ceil(np.sqrt(per_layer / 1.9)))
    rows = int(np.ceil(per_layer / side))
    k = np.arange(n)
    lay, rem = k // per_layer, k % per_layer
    i, j = rem % side, rem // side
    x = np.stack([3.0 * (i - side / 2), 1.6 * (j - rows / 2), radius - 0.04 + 1.6 * lay], axis=1)
    x = x + rng.normal(scale=0.05, size=(n, 3)) * [1, 1, 0]
    th = rng.normal(scale=0.3, size=n)
    d = np.stack([np.cos(th), np.sin(th), 0 * th], axis=1)
    return x, d, rng.uniform(1.0, 2.5, size=n)


def bench(n, device, steps, precision, graph="auto"):
    rng = np.random.default_rng(1)
    p = wf.Parameters(numerics=wf.NumericsParams(precision=precision, graph=graph))
    x, d, ln = colony(n, rng)
    half = np.abs(x[:, :2]).max() + 10
    box = wf.Box((-half, -half, 0), (half, half, x[:, 2].max() + 10))
    model = wf.Model(p, box=box, device=device)
    sim = wf.Simulation(model, capacity=2 * n)
    sim.add_cells(x, d, ln)
    sim.step(50)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    count = sim.state.live_count()
    return {"cells": n, "cells_end": count, "steps": steps, "wall_s": wall, "step_ms": 1e3 * wall / steps,
            "cell_steps_per_s": 0.5 * (n + count) * steps / wall, "dt_s": model.dt, "precision": precision, "graph": graph}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=int, nargs="+", default=[200, 2000])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--graph", default="auto", choices=("auto", "on", "off"), help="numerics.graph")
    ap.add_argument("--out", default="benchmarks/results/cell_throughput.json")
    a = ap.parse_args()
    wp.config.quiet = True
    rows = [bench(n, a.device, a.steps, a.precision, a.graph) for n in a.sizes]
    dev = wp.get_device(a.device)
    name = dev.name if dev.is_cuda else platform.processor() or platform.machine()
    print(f"device {a.device} ({name}), {a.precision}, {date.today()}")
    print(f"{'cells':>8} {'step [ms]':>10} {'cell-steps/s':>14}")
    for r in rows:
        print(f"{r['cells']:8d} {r['step_ms']:10.3f} {r['cell_steps_per_s']:14.3g}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": a.device, "device_name": name, "date": str(date.today()), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
