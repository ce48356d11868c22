"""Lateral compression of a bare gel block: is 20% biaxial strain, as a step or a ramp, carried
affinely into the block, or does the network fold next to the anchors (docs/model.md §5
excluded volume, §Scenes the ramp Decision)?

A 24 × 24 × 10 µm³ gel (1 kPa, Δt = 1.8 s, effects gel + lateral_compression only) is
compressed by ``strain`` in x and y from t = 0 over ``ramp`` seconds and relaxed to 3600 s.
Printed: the mean x-displacement of the particles within |y| < 3 µm in 3 µm bins of x
(affine: −strain × bin centre); ``interior``, the largest deviation from affine of those bin
means over the bins with |x| ≤ 7.5 µm (the anchors hold |x| > 10.5 µm); ``rms``, the r.m.s.
deviation from affine of the in-plane displacement of every particle with |x|, |y| ≤ 7.5 µm;
``min_bond``, the smallest r·r₀/|r₀|² over all bonds and over the bonds with both ends in that
interior (< 0: a bond turned over — a fold), and how many bonds turned.

    python benchmarks/compression_ramp.py [--exclusion-stiffness K] [--exclusion-range F] [--quick]
                                          [--interior anchors|affine]

Only the anchors move unless ``--interior affine`` (``compression.interior``; the scene default
is "affine" since 2026-12-24, benchmarks/compression_lag.py says why).
"""
import argparse
import json
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.params import CompressionParams

ROOT = Path(__file__).resolve().parent.parent
CASES = ((0.02, 0.0), (0.2, 0.0), (0.2, 300.0), (0.2, 600.0), (0.2, 1200.0), (0.2, 1800.0))


def profile(strain, ramp, t_end=3600.0, gel=None, seed=1, interior="anchors"):
    """Compress and relax; returns a dict of the measures above (µm). ``seed``: the packing's
    (``dynamics.seed``; 1 is the default). ``interior``: ``compression.interior`` — "anchors"
    (only the anchors move: the case this script was written for, and the one every figure
    of it in benchmarks/RESULTS.md measured) or "affine" (the default since 2026-12-24)."""
    gp = wf.GelParams(void_radius=0.0, **(gel or {}))
    p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=ramp, strain=strain, interior=interior), gel=gp,
                      numerics=wf.NumericsParams(steps_per_doubling=2000.0), dynamics=wf.DynamicsParams(seed=seed))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-12, -12, 0), (12, 12, 10)), device="cpu")
    g = Gel.build(m)
    sim = wf.Simulation(m, capacity=2)
    sim.step(int(round(t_end / m.dt)))
    sim.check()
    ex = sim.solver.terms[0].exclusion  # the Verlet list: its last row fill and build count
    xr, x = g.x_ref.numpy().astype(np.float64), sim.state.gel_x.numpy().astype(np.float64)
    u, aff = x - xr, -strain * xr
    mid = np.abs(xr[:, 1]) < 3
    edges = np.arange(-12, 12.01, 3.0)
    centres = 0.5 * (edges[1:] + edges[:-1])
    prof = [float(np.mean(u[mid & (xr[:, 0] >= a) & (xr[:, 0] < a + 3), 0])) for a in edges[:-1]]
    inner_bins = np.abs(centres) <= 7.5
    inner = np.all(np.abs(xr[:, :2]) <= 7.5, axis=1)
    dev = (u - aff)[inner, :2]
    bj, bn = g.bond_j.numpy(), g.bond_n.numpy()
    i = np.repeat(np.arange(g.count), bn)
    j = np.concatenate([bj[k, :bn[k]] for k in range(g.count)])
    r0, r = xr[j] - xr[i], x[j] - x[i]
    ratio = np.sum(r * r0, axis=1) / np.sum(r0 * r0, axis=1)
    both = inner[i] & inner[j]
    return {"strain": strain, "ramp_s": ramp, "mean_dx_um": prof, "bin_centres_um": list(centres),
            "interior_um": float(np.max(np.abs(np.array(prof)[inner_bins] + strain * centres[inner_bins]))),
            "rms_um": float(np.sqrt(np.mean(np.sum(dev * dev, axis=1)))),
            "min_bond": float(np.min(ratio)), "min_bond_interior": float(np.min(ratio[both])),
            "turned_bonds": int(np.sum(ratio < 0) // 2),
            "max_pairs": int(ex.pl.pair_n.numpy().max()) if ex is not None else 0,
            "list_builds": ex.builds if ex is not None else 0, "steps": int(sim.state.step.numpy()[0])}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--exclusion-stiffness", type=float, default=None)
    ap.add_argument("--exclusion-range", type=float, default=None)
    ap.add_argument("--quick", action="store_true", help="only the 20%% step and the 30 min ramp")
    ap.add_argument("--interior", choices=("anchors", "affine"), default="anchors",
                    help="compression.interior (default anchors: the recorded figures)")
    ap.add_argument("--out", default="benchmarks/results/compression_ramp.json")
    a = ap.parse_args()
    gel = {k: v for k, v in (("exclusion_stiffness", a.exclusion_stiffness), ("exclusion_range", a.exclusion_range))
           if v is not None}
    rows = []
    for strain, ramp in (((0.2, 0.0), (0.2, 1800.0)) if a.quick else CASES):
        r = profile(strain, ramp, gel=gel, interior=a.interior)
        rows.append(r)
        print(f"strain {strain:4.2f} ramp {ramp:6.0f} s: " + " ".join(f"{v:6.3f}" for v in r["mean_dx_um"])
              + f"   interior {r['interior_um']:.3f} rms {r['rms_um']:.3f} um, min_bond {r['min_bond']:+.2f} "
              f"(interior {r['min_bond_interior']:+.2f}), {r['turned_bonds']} bonds turned"
              + "   affine: " + " ".join(f"{-strain * c:6.3f}" for c in (r["bin_centres_um"][0], r["bin_centres_um"][-1])),
              flush=True)
    out = ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    gp = wf.GelParams(**gel)
    out.write_text(json.dumps({"exclusion_stiffness": gp.exclusion_stiffness, "exclusion_range": gp.exclusion_range,
                               "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
