"""Gel step throughput: particle-steps/s of the network (pair + angle springs, drag,
gel–substrate, heavy-ball implicit integration) for gel blocks of N particles, plus build time
and memory per particle, and the memory-bandwidth floor: the bytes one step must move
(every array element a kernel reads or writes counted once, gathers of neighbours assumed to
hit the cache — a lower bound) divided by the device's copy bandwidth measured in the same
run (``wp.copy`` of a 256 MB array: read + write). Prints a table and writes JSON.

    python benchmarks/gel_throughput.py [--device cpu] [--sizes 1e4 1e5 1e6] [--steps 50] [--no-exclusion] [--tag T]

The slot arrays' storage (particle-major rows or slot-major columns, ``WARPFILM_GEL_LAYOUT``;
default: columns on a CUDA device) is recorded as ``storage``. Runs whatever ``warpfilm`` it imports (PYTHONPATH=some/checkout to time another copy of the
package: gpu_session.sh ``speed`` times a baseline this way); the step-bytes count follows the
layout that package runs.
"""
import argparse
import json
import os
import platform
import time
from datetime import date
from pathlib import Path

import warp as wp

import warpfilm as wf
from warpfilm.gel import Gel


def gel_term(sim):
    return next(t for t in sim.solver.terms if t.name == "gel")


def step_bytes(gel, sim=None) -> float:
    """Lower bound of the bytes one gel step moves per particle (docs/numerics.md §Bandwidth):
    every array element a kernel reads or writes counted once, neighbour gathers assumed to
    hit the cache, for the layout the simulation runs (``GelNetwork.layout``: "gather", the
    fused kernel; "scatter", bonds + atomic angles) and its excluded volume (the Verlet list
    of this code, or the per-step cell-list walk of a baseline without one)."""
    r = 4 if gel.model.real == wp.float32 else 8
    nb, na = gel.mean_bonds, gel.mean_angles
    vec, mat = 3 * r, 9 * r
    term = gel_term(sim) if sim is not None else None
    layout = getattr(term, "layout", "scatter")
    ex = getattr(term, "exclusion", None)
    acc_rmw = 2 * (vec + mat)  # read-modify-write of f and jac
    npairs = float(ex.pl.pair_n.numpy().mean()) if ex is not None and hasattr(ex, "pl") else 0.0
    if layout == "gather":
        net = vec + 4 + nb * (4 + r) + r + 4 + na * (4 + r) + 4 + 2 * na * (8 + r) + acc_rmw
        if ex is not None:
            net += 4 + 4 * npairs
    else:
        bonds = vec + 4 + nb * (4 + r) + r + acc_rmw  # x, bond_n, bond_j + l0 rows, ymod; f, jac
        angles = 4 + na * (4 + r) + 2 * vec  # ang_n, ang_ab + c0 rows; atomic read-modify-write of f
        net = bonds + angles
        if ex is not None and hasattr(ex, "pl"):
            net += vec + 4 + 4 * npairs + acc_rmw
    if ex is not None:
        if hasattr(ex, "pl"):
            net += 2 * vec  # the Verlet list's displacement check (x, x_build); builds not counted
        else:  # a cell list rebuilt every step: keys (x in, key + index out), a radix sort
            # (≥ 2 passes of key + index in and out), sorted positions, the walk (x, x_ref, f, jac)
            net += (vec + 8) + 2 * 16 + (4 + 2 * vec) + (2 * vec + vec + acc_rmw)
    substrate = vec  # x read (the few touching particles write f, jac: not counted)
    integrate = 2 * vec + vec + mat + 4 + 2 * vec + vec + mat  # x, v, f, jac, anchor; write x, v, zero f, jac
    return float(net + substrate + integrate)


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


def bench(n, device, steps, precision, exclusion=True, layout=None):
    a = 1.15
    side = (n / (2.0 / a**3) / 0.5) ** (1 / 3)  # box with height = side / 2
    gp = wf.GelParams(modulus=1e3, void_radius=0.0)
    if not exclusion:
        gp = gp.replace(exclusion_stiffness=0.0)
    p = wf.Parameters(gel=gp, numerics=wf.NumericsParams(precision=precision))
    box = wf.Box((0.0, 0.0, 0.0), (side, side, side / 2))
    model = wf.Model(p, effects=["substrate", "gel", "gel_substrate"], box=box, device=device)
    t0 = time.perf_counter()
    gel = Gel.build(model)
    wp.synchronize_device(model.device)
    build = time.perf_counter() - t0
    sim = wf.Simulation(model, capacity=2)
    if layout is not None:  # the other layout of this package's GelNetwork (CPU timing of "gather")
        gel_term(sim).__init__(model, 2, layout=layout)
        sim.solver._programs.clear()
    sim.step(5)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    term = gel_term(sim)
    ex = getattr(term, "exclusion", None)
    return {"particles": gel.count, "build_s": build, "step_ms": 1e3 * wall / steps,
            "particle_steps_per_s": gel.count * steps / wall, "bytes_per_particle": gel.memory_bytes_per_particle(),
            "bonds_per_particle": gel.mean_bonds, "angles_per_particle": gel.mean_angles,
            "layout": getattr(term, "layout", "scatter"),
            "storage": "columns" if not gel.bond_j.is_contiguous else "rows",
            "exclusion": "off" if ex is None else ("verlet" if hasattr(ex, "pl") else "cell-list walk"),
            "list_builds": ex.builds if ex is not None and hasattr(ex, "pl") else None,
            "graphs": bool(getattr(sim, "use_graphs", False)),
            "step_bytes_per_particle": step_bytes(gel, sim)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--precision", default="float32")
    ap.add_argument("--no-exclusion", action="store_true", help="gel.exclusion_stiffness = 0")
    ap.add_argument("--layout", choices=["gather", "scatter"], default=None, help="override the device's layout")
    ap.add_argument("--tag", default="", help="a label printed and stored (e.g. new, baseline)")
    ap.add_argument("--out", default="benchmarks/results/gel_throughput.json")
    a = ap.parse_args()
    rows = [bench(int(n), a.device, a.steps, a.precision, exclusion=not a.no_exclusion, layout=a.layout)
            for n in a.sizes]
    bw = copy_bandwidth(a.device)
    for r in rows:
        r["floor_ms"] = 1e3 * r["step_bytes_per_particle"] * r["particles"] / bw
        r["over_floor"] = r["step_ms"] / r["floor_ms"]
    dev = wp.get_device(a.device)
    name = dev.name if dev.is_cuda else platform.processor() or platform.machine()
    print(f"{a.tag + ': ' if a.tag else ''}warpfilm from {os.path.dirname(wf.__file__)}; device {a.device} ({name}), "
          f"{a.precision}, {date.today()}; layout {rows[0]['layout']}, slot storage {rows[0].get('storage')}, excluded volume {rows[0]['exclusion']}, "
          f"graphs {rows[0]['graphs']}")
    print(f"copy bandwidth {bw / 1e9:.3g} GB/s (read + write)")
    print(f"{'particles':>10} {'build [s]':>10} {'step [ms]':>10} {'particle-steps/s':>17} {'B/particle':>11} "
          f"{'B/step/part':>11} {'floor [ms]':>10} {'x floor':>8}")
    for r in rows:
        print(f"{r['particles']:10d} {r['build_s']:10.2f} {r['step_ms']:10.3f} {r['particle_steps_per_s']:17.3g} "
              f"{r['bytes_per_particle']:11.0f} {r['step_bytes_per_particle']:11.0f} {r['floor_ms']:10.3f} "
              f"{r['over_floor']:8.1f}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"tag": a.tag, "package": os.path.dirname(wf.__file__), "device": a.device,
                               "device_name": name, "date": str(date.today()),
                                "copy_bandwidth_GBps": bw / 1e9, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
