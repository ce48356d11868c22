"""20 % lateral compression of a graded gel against the uniform gel of the same block (issue 36:
lateral compression on the graded network; docs/model.md §5, the excluded volume at every scale).

A bare gel block, (−B, B)² × (0, 12) µm³ (B = ``--box``), 1 kPa, effects gel +
lateral_compression, the carried interior (``compression.interior = "affine"``, the default),
compressed by 20 % in x and y over the scene's 30 min ramp at Δt = 1.8 s, then held to 2400 s;
graded: fine within ``--fine`` µm of the block's centre (spacing × 1.2 a layer up to 8 ×, the
scene's defaults). Per packing seed and network:
- ``eps_c4``, ``eps_c8``: the strain du_x/dx fitted over the free particles within 4 / 8 µm of the
  axis (``warpfilm.strainfit.central_strain``; affine −0.2);
- ``interior_um``: the largest deviation from affine of the 3 µm bin means of x-displacement
  of the particles with |y| < 3 µm over |x| ≤ 7.5 µm (benchmarks/compression_ramp.py's measure;
  the issue's bound 0.15 µm);
- ``dev_um`` by radial bins: the mean in-plane distance from the affine position;
- ``min_bond``: the smallest r·r₀/|r₀|² of any bond (< 0: turned over, a fold), over all bonds and
  over the fine ones; ``short_bonds``: bonds below 0.3 (affine: 0.8 or 1);
- the Verlet list's builds and largest row, particles, stepping seconds.

    python benchmarks/graded_compression.py [--seeds 1 2 3 4] [--box 30] [--fine 10] [--label NAME]
        [--networks off on] [--out benchmarks/results/graded_compression.json]

``--label`` names the code measured (e.g. run with PYTHONPATH at another checkout's package to
measure it: the rows are added to the file under that label).
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.params import CompressionParams
from warpfilm.strainfit import central_strain

ROOT = Path(__file__).resolve().parent.parent
BINS = ((0, 6), (6, 12), (12, 20), (20, 30))


def compress(grading: str, seed: int, box: float, fine: float, ramp: float = 1800.0, t_end: float = 2400.0,
             gel: dict | None = None) -> dict:
    p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=ramp, strain=0.2, interior="affine"),
                      gel=wf.GelParams(void_radius=0.0, grading=grading, **(gel or {})),
                      numerics=wf.NumericsParams(steps_per_doubling=2000.0), dynamics=wf.DynamicsParams(seed=seed))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-box, -box, 0), (box, box, 12)), device="cpu")
    g = Gel.build(m, void_centres=[(0.0, 0.0, 6.0)], fine_radius=fine) if grading == "on" else Gel.build(m)
    sim = wf.Simulation(m, capacity=2)
    t0 = time.perf_counter()
    sim.step(int(round(t_end / m.dt)))
    sim.check()
    wall = time.perf_counter() - t0
    xr, x = g.x_ref.numpy().astype(np.float64), sim.state.gel_x.numpy().astype(np.float64)
    free = g.anchor.numpy() == 0
    u, aff = x - xr, -0.2 * xr
    mid = np.abs(xr[:, 1]) < 3
    edges = np.arange(-7.5, 7.51, 3.0)
    prof = np.array([np.mean(u[mid & (xr[:, 0] >= a) & (xr[:, 0] < a + 3), 0]) for a in edges[:-1]])
    centres = 0.5 * (edges[1:] + edges[:-1])
    rr = np.hypot(xr[:, 0], xr[:, 1])
    dev = np.linalg.norm((u - aff)[:, :2], axis=1)
    bj, bn = g.bond_j.numpy(), g.bond_n.numpy()
    i = np.repeat(np.arange(g.count), bn)
    j = bj[np.arange(bj.shape[1])[None, :] < bn[:, None]]
    ratio = np.sum((x[j] - x[i]) * (xr[j] - xr[i]), axis=1) / np.sum((xr[j] - xr[i]) ** 2, axis=1)
    hs = g.hscale.numpy() if g.graded else np.ones(g.count)
    fine_b = (hs[i] == 1.0) & (hs[j] == 1.0)
    ex = sim.solver.terms[0].exclusion
    return {"network": "graded" if grading == "on" else "uniform", "seed": seed, "particles": int(g.count),
            "eps_c4": float(central_strain(xr, x, free, half_width=4.0)),
            "eps_c8": float(central_strain(xr, x, free, half_width=8.0)),
            "interior_um": float(np.max(np.abs(prof + 0.2 * centres))),
            "dev_um": {f"{a}-{b}": float(np.mean(dev[free & (rr >= a) & (rr < b)])) for a, b in BINS
                       if np.any(free & (rr >= a) & (rr < b))},
            "min_bond": float(ratio.min()), "min_bond_fine": float(ratio[fine_b].min()),
            "short_bonds": int(np.sum(ratio < 0.3) // 2), "turned_bonds": int(np.sum(ratio < 0) // 2),
            "list_builds": ex.builds if ex is not None else 0,
            "max_pairs": int(ex.pl.pair_n.numpy().max()) if ex is not None else 0,
            "steps": int(sim.state.step.numpy()[0]), "stepping_s": wall}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--box", type=float, default=30.0)
    ap.add_argument("--fine", type=float, default=10.0)
    ap.add_argument("--networks", nargs="+", choices=("off", "on"), default=["off", "on"])
    ap.add_argument("--label", default="this checkout")
    ap.add_argument("--out", default="benchmarks/results/graded_compression.json")
    a = ap.parse_args()
    rows = []
    for seed in a.seeds:
        for net in a.networks:
            r = compress(net, seed, a.box, a.fine)
            r["code"], r["box_um"], r["fine_radius_um"] = a.label, a.box, a.fine
            rows.append(r)
            print(f"{a.label:14s} {r['network']:8s} seed {seed}: n {r['particles']:6d}  eps_c4 {r['eps_c4']:+.4f} "
                  f"eps_c8 {r['eps_c8']:+.4f}  interior {r['interior_um']:.3f} um  dev "
                  + " ".join(f"{k}:{v:.3f}" for k, v in r["dev_um"].items())
                  + f"  min_bond {r['min_bond']:+.3f} (fine {r['min_bond_fine']:+.3f}) short {r['short_bonds']} "
                  f"turned {r['turned_bonds']}  builds {r['list_builds']} row {r['max_pairs']}  {r['stepping_s']:.0f} s",
                  flush=True)
    out = ROOT / a.out
    old = json.loads(out.read_text()) if out.exists() else {"rows": []}
    keep = [r for r in old["rows"] if r.get("code") != a.label]
    summary = {}
    for code in sorted({r["code"] for r in keep + rows}):
        for net in ("uniform", "graded"):
            sel = [r for r in keep + rows if r["code"] == code and r["network"] == net]
            if not sel:
                continue
            s = {}
            for key in ("eps_c4", "eps_c8", "interior_um", "min_bond", "min_bond_fine", "stepping_s"):
                v = np.array([r[key] for r in sel])
                half = float(_t975(len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
                s[key] = [float(v.mean()), half]
            summary[f"{code} / {net}"] = s
            print(f"{code:14s} {net:8s} n={len(sel)}: " + "  ".join(f"{k} {m:+.4f} ± {h:.4f}" for k, (m, h) in s.items()))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": keep + rows, "summary": summary}, indent=1))


def _t975(dof: int) -> float:
    """Student's t quantile 0.975 (the 95 % interval of a mean over dof + 1 seeds)."""
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
    return table.get(dof, 1.96)


if __name__ == "__main__":
    main()
