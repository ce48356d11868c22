"""CUDA path vs CPU path on the same small scenes (float64 and float32): max differences.

Cells: a 60-cell colony on glass, 400 steps of the full cell model, compared after 1, 10, 50
and 400 steps. The dense colony is chaotic (a 1e-14 µm perturbation grows to ~0.1 µm in 100
steps), so the CPU run is also compared with a CPU run from positions perturbed by 1e-14 µm
(float64; 1e-6 µm, about one ulp, in float32):
the GPU path is consistent when its difference stays at that chaos floor. Gel: a 12 x 12 x 8 µm
gel on glass (built once on the CPU, the same particles rebuilt into a network on each device)
with a cell pressing into it, 300 steps. Atomics sum in a different order on the GPU, so
the two paths agree to round-off amplified by the dynamics, not bitwise.

    python benchmarks/gpu_consistency.py [--device cuda:0]
"""
import argparse
import json
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.testing import packed_colony as colony

CHECKS = (1, 10, 50, 400)


def cells_run(device, precision, eps=0.0):
    """Snapshots (ordered by cell id) after each of CHECKS steps."""
    rng = np.random.default_rng(3)
    x, d, ln = colony(60, rng)
    x = x + eps * np.random.default_rng(9).normal(size=x.shape)
    p = wf.Parameters(numerics=wf.NumericsParams(precision=precision))
    m = wf.Model(p, box=wf.Box((-40, -40, 0), (40, 40, 20)), device=device)
    sim = wf.Simulation(m, capacity=256)
    sim.add_cells(x, d, ln)
    out, done = [], 0
    for k in CHECKS:
        sim.step(k - done)
        done = k
        s = sim.state.to_numpy()
        o = np.argsort(s["id"])
        out.append({"id": s["id"][o], "position": s["position"][o].astype(np.float64),
                    "director": s["director"][o].astype(np.float64)})
    return out


def gel_run(device, precision, x_gel, anchor, steps=300):
    p = wf.Parameters(gel=wf.GelParams(void_radius=2.5), numerics=wf.NumericsParams(precision=precision))
    m = wf.Model(p, effects=["gel", "cell_gel", "cell_gel_adhesion", "substrate", "gel_substrate", "cell_contact"],
                 box=wf.Box((-6, -6, 0), (6, 6, 8)), device=device)
    Gel(m, x_gel, anchor, np.ones(len(x_gel)))
    sim = wf.Simulation(m, capacity=4)
    sim.add_cells([[0, 0, 2.0]], [[1, 0, 0.1]], [3.4])  # its tips start inside the gel
    sim.step(steps)
    return sim.state.to_numpy(), sim.state.gel_x.numpy().astype(np.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--precisions", nargs="+", default=["float64", "float32"])
    a = ap.parse_args()
    out = {}
    for prec in a.precisions:
        c0, c1, cp = (cells_run("cpu", prec), cells_run(a.device, prec),
                      cells_run("cpu", prec, eps=1e-14 if prec == "float64" else 1e-6))
        rows = []
        for k, s0, s1, sp in zip(CHECKS, c0, c1, cp):
            same = np.array_equal(s0["id"], s1["id"])
            dx = np.abs(s0["position"] - s1["position"]).max() if same else float("nan")
            dn = np.abs(s0["director"] - s1["director"]).max() if same else float("nan")
            fx = np.abs(s0["position"] - sp["position"]).max()
            rows.append({"steps": k, "cells": len(s0["id"]), "same_ids": bool(same), "max_dx_um": float(dx),
                         "max_dn": float(dn), "chaos_floor_dx_um": float(fx)})
            print(f"cells {prec} after {k:4d} steps: {len(s0['id'])} vs {len(s1['id'])} cells, GPU-CPU max |dx| = "
                  f"{dx:.3g} um, |dn| = {dn:.3g}; CPU vs CPU from perturbed positions (chaos floor): {fx:.3g} um")
        out[f"cells_{prec}"] = rows
        pb = wf.Parameters(gel=wf.GelParams(void_radius=2.5), numerics=wf.NumericsParams(precision="float64"))
        mb = wf.Model(pb, effects=["gel", "substrate", "gel_substrate"], box=wf.Box((-6, -6, 0), (6, 6, 8)), device="cpu")
        g = Gel.build(mb, void_centres=[[0, 0, 0.75]])
        xg, anc = g.x_ref.numpy().astype(np.float64), g.anchor.numpy()  # the built (stress-free) positions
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
