"""Gel step throughput: particle-steps/s of the network (pair + angle springs, drag,
gel–substrate, heavy-ball implicit integration) for gel blocks of N particles, plus build time
and memory per particle, and the memory-bandwidth floor: the bytes one step must move
(every array element a kernel reads or writes counted once, gathers of neighbours assumed to
hit the cache — a lower bound) divided by the device's copy bandwidth measured in the same
run (``wp.copy`` of a 256 MB array: read + write). Prints a table and writes JSON.

    python benchmarks/gel_throughput.py [--device cpu] [--sizes 1e4 1e5 1e6] [--steps 50]
"""
import argparse
import json
import platform
import time
from datetime import date
from pathlib import Path

import warp as wp

import warpfilm as wf
from warpfilm.gel import Gel


def step_bytes(gel) -> float:
    """Lower bound of the bytes one gel step moves per particle (docs/numerics.md §Bandwidth)."""
    r = 4 if gel.model.real == wp.float32 else 8
    nb, na = gel.mean_bonds, gel.mean_angles
    vec, mat = 3 * r, 9 * r
    bonds = vec + 4 + nb * (4 + r) + r + vec + mat  # x, bond_n, bond_j + l0 rows, ymod; write f, jac
    angles = 4 + na * (4 + r) + 2 * vec  # ang_n, ang_ab + c0 rows; atomic read-modify-write of f
    substrate = vec  # x read (the few touching particles write f, jac: not counted)
    integrate = 2 * vec + vec + mat + 4 + 2 * vec + vec + mat  # x, v, f, jac, anchor; write x, v, zero f, jac
    return float(bonds + angles + substrate + integrate)


def copy_bandwidth(device) -> float:
    """Bytes/s of a device-to-device copy of 256 MB (read + write counted)."""
    n = 1 << 26
    a = wp.zeros(n, dtype=wp.float32, device=device)
    b = wp.zeros(n, dtype=wp.float32, device=device)
    wp.copy(b, a)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(5):
        wp.copy(b, a)
    wp.synchronize_device(device)
    return 5 * 2 * 4 * n / (time.perf_counter() - t0)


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
    sim = wf.Simulation(model, capacity=2)
    sim.step(5)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    return {"particles": gel.count, "build_s": build, "step_ms": 1e3 * wall / steps,
            "particle_steps_per_s": gel.count * steps / wall, "bytes_per_particle": gel.memory_bytes_per_particle(),
            "bonds_per_particle": gel.mean_bonds, "angles_per_particle": gel.mean_angles,
            "step_bytes_per_particle": step_bytes(gel)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--out", default="benchmarks/results/gel_throughput.json")
    a = ap.parse_args()
    rows = [bench(int(n), a.device, a.steps, a.precision) for n in a.sizes]
    bw = copy_bandwidth(a.device)
    for r in rows:
        r["floor_ms"] = 1e3 * r["step_bytes_per_particle"] * r["particles"] / bw
        r["over_floor"] = r["step_ms"] / r["floor_ms"]
    dev = wp.get_device(a.device)
    name = dev.name if dev.is_cuda else platform.processor() or platform.machine()
    print(f"device {a.device} ({name}), {a.precision}, {date.today()}")
    print(f"copy bandwidth {bw / 1e9:.3g} GB/s (read + write)")
    print(f"{'particles':>10} {'build [s]':>10} {'step [ms]':>10} {'particle-steps/s':>17} {'B/particle':>11} "
          f"{'B/step/part':>11} {'floor [ms]':>10} {'x floor':>8}")
    for r in rows:
        print(f"{r['particles']:10d} {r['build_s']:10.2f} {r['step_ms']:10.3f} {r['particle_steps_per_s']:17.3g} "
              f"{r['bytes_per_particle']:11.0f} {r['step_bytes_per_particle']:11.0f} {r['floor_ms']:10.3f} "
              f"{r['over_floor']:8.1f}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": a.device, "device_name": name, "date": str(date.today()),
                                "copy_bandwidth_GBps": bw / 1e9, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
