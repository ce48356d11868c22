"""CUDA path vs CPU path on the same small scenes (float64 and float32): max differences.

Cells: a 60-cell colony on glass, 400 steps of the full cell model. Gel: a 12 x 12 x 8 µm gel
on glass (built once on the CPU, the same particles rebuilt into a network on each device)
with a cell pressing into it, 300 steps. Atomics sum in a different order on the GPU, so
the two paths agree to round-off amplified by the dynamics, not bitwise.

    python benchmarks/gpu_consistency.py [--device cuda:0]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import warpfilm as wf  # noqa: E402
from cell_throughput import colony  # noqa: E402
from warpfilm.gel import Gel  # noqa: E402


def cells_run(device, precision, steps=400):
    rng = np.random.default_rng(3)
    x, d, ln = colony(60, rng)
    p = wf.Parameters(numerics=wf.NumericsParams(precision=precision))
    m = wf.Model(p, box=wf.Box((-40, -40, 0), (40, 40, 20)), device=device)
    sim = wf.Simulation(m, capacity=256)
    sim.add_cells(x, d, ln)
    sim.step(steps)
    return sim.state.to_numpy()


def gel_run(device, precision, x_gel, anchor, steps=300):
    p = wf.Parameters(gel=wf.GelParams(void_radius=2.5), numerics=wf.NumericsParams(precision=precision))
    m = wf.Model(p, effects=["gel", "cell_gel", "cell_gel_adhesion", "substrate", "gel_substrate", "cell_contact"],
                 box=wf.Box((-6, -6, 0), (6, 6, 8)), device=device)
    gel = Gel(m, x_gel, anchor, np.ones(len(x_gel)))
    sim = wf.Simulation(m, capacity=4, gel=gel)
    sim.add_cells([[0, 0, 2.0]], [[1, 0, 0.1]], [3.4])  # its tips start inside the gel
    sim.step(steps)
    return sim.state.to_numpy(), gel.x.numpy().astype(np.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--precisions", nargs="+", default=["float64", "float32"])
    a = ap.parse_args()
    out = {}
    for prec in a.precisions:
        c0, c1 = cells_run("cpu", prec), cells_run(a.device, prec)
        same_ids = np.array_equal(np.sort(c0["id"]), np.sort(c1["id"]))
        o0, o1 = np.argsort(c0["id"]), np.argsort(c1["id"])
        dx = np.abs(c0["position"][o0] - c1["position"][o1]).max()
        dn = np.abs(c0["director"][o0] - c1["director"][o1]).max()
        out[f"cells_{prec}"] = {"count_cpu": len(c0["id"]), "count_gpu": len(c1["id"]), "same_ids": bool(same_ids),
                                "max_dx_um": float(dx), "max_dn": float(dn)}
        print(f"cells {prec}: {len(c0['id'])} vs {len(c1['id'])} cells, max |dx| = {dx:.3g} um, max |dn| = {dn:.3g}")
        pb = wf.Parameters(gel=wf.GelParams(void_radius=2.5), numerics=wf.NumericsParams(precision="float64"))
        mb = wf.Model(pb, effects=["gel", "substrate", "gel_substrate"], box=wf.Box((-6, -6, 0), (6, 6, 8)), device="cpu")
        g = Gel.build(mb, void_centres=[[0, 0, 0.75]])
        xg, anc = g.x.numpy().astype(np.float64), g.anchor.numpy()
        (s0, g0), (s1, g1) = gel_run("cpu", prec, xg, anc), gel_run(a.device, prec, xg, anc)
        dgel = np.abs(g0 - g1).max()
        dcell = np.abs(s0["position"] - s1["position"]).max()
        moved = np.abs(g0 - xg).max()
        out[f"gel_{prec}"] = {"particles": len(xg), "max_dx_gel_um": float(dgel), "max_dx_cell_um": float(dcell),
                              "max_gel_displacement_um": float(moved)}
        print(f"gel {prec}: {len(xg)} particles, gel moved up to {moved:.3g} um; CPU vs GPU max |dx| gel {dgel:.3g} um, "
              f"cell {dcell:.3g} um")
        Path("benchmarks/results").mkdir(parents=True, exist_ok=True)
        Path("benchmarks/results/gpu_consistency.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
