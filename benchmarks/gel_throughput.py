"""Gel step throughput: particle-steps/s of the network (pair + angle springs, drag,
gel–substrate, heavy-ball implicit integration) for gel blocks of N particles, plus build time
and memory per particle. Prints a table and writes JSON.

    python benchmarks/gel_throughput.py [--device cpu] [--sizes 1e4 1e5 1e6] [--steps 50]
"""
import argparse
import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import warp as wp  # noqa: E402

import warpfilm as wf  # noqa: E402
from warpfilm.gel import Gel  # noqa: E402


def bench(n, device, steps, precision):
    a = 1.15
    side = (n / (2.0 / a**3) / 0.5) ** (1 / 3)  # box with height = side / 2
    p = wf.Parameters(gel=wf.GelParams(modulus=1e3, void_radius=0.0), numerics=wf.NumericsParams(precision=precision))
    box = wf.Box((0.0, 0.0, 0.0), (side, side, side / 2))
    model = wf.Model(p, effects=["substrate", "gel", "gel_substrate"], box=box, device=device)
    t0 = time.perf_counter()
    gel = Gel.build(model)
    wp.synchronize_device(model.device)
    build = time.perf_counter() - t0
    sim = wf.Simulation(model, capacity=2, gel=gel)
    sim.step(5)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    return {"particles": gel.count, "build_s": build, "step_ms": 1e3 * wall / steps,
            "particle_steps_per_s": gel.count * steps / wall, "bytes_per_particle": gel.memory_bytes_per_particle(),
            "bonds_per_particle": gel.mean_bonds, "angles_per_particle": gel.mean_angles}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--out", default="benchmarks/results/gel_throughput.json")
    a = ap.parse_args()
    rows = [bench(int(n), a.device, a.steps, a.precision) for n in a.sizes]
    dev = wp.get_device(a.device)
    name = dev.name if dev.is_cuda else platform.processor() or platform.machine()
    print(f"device {a.device} ({name}), {a.precision}, {date.today()}")
    print(f"{'particles':>10} {'build [s]':>10} {'step [ms]':>10} {'particle-steps/s':>17} {'B/particle':>11}")
    for r in rows:
        print(f"{r['particles']:10d} {r['build_s']:10.2f} {r['step_ms']:10.3f} {r['particle_steps_per_s']:17.3g} "
              f"{r['bytes_per_particle']:11.0f}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": a.device, "device_name": name, "date": str(date.today()), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
