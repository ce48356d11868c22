"""Cell-step throughput of the full cell model (contact, substrate, noise, growth, division).

Builds dense colonies of N cells on the substrate (jittered lattice, a few layers, random
in-plane directors), runs a warm-up then times steps. Prints a table and writes JSON.

    python benchmarks/cell_throughput.py [--device cpu] [--sizes 200 2000] [--steps 400]
"""
import argparse
import json
import platform
import time
from datetime import date
from pathlib import Path

import numpy as np
import warp as wp

import warpfilm as wf
from warpfilm.testing import packed_colony as colony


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
