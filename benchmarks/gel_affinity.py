"""How affine 20% biaxial compression stays in the gel's interior, against the linear response
of the same block, over packing seeds and excluded-volume / angle-spring settings
(docs/analysis.md §Gel affinity; the measures are benchmarks/compression_ramp.py's).

For each setting and seed: the 2% step (linear: the excluded volume does not act) and the 20%
step (and optionally the 30 min ramp); ``interior`` = largest deviation from affine of the
bin means of x-displacement over |x| ≤ 7.5 µm; ``beyond_linear`` = the same deviation after
subtracting 10 × the 2% deviation, bin by bin — the part that the large strain adds (folding,
exclusion) to the block's own linear heterogeneity.

    python benchmarks/gel_affinity.py [--seeds 1 2 3 4] [--set exclusion_stiffness=1,exclusion_range=1.4 ...] [--ramp]
"""
import argparse
import json
from pathlib import Path

import numpy as np
from compression_ramp import profile

ROOT = Path(__file__).resolve().parent.parent


def parse(s):
    out = {}
    for kv in filter(None, s.split(",")):
        k, v = kv.split("=")
        out[k] = int(v) if v.lstrip("-").isdigit() else float(v)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--set", action="append", default=None,
                    help="a gel setting, k=v[,k=v]; repeat for several (default: the defaults)")
    ap.add_argument("--ramp", action="store_true", help="also the 30 min ramp")
    ap.add_argument("--out", default="benchmarks/results/gel_affinity.json")
    a = ap.parse_args()
    settings = [parse(s) for s in (a.set or [""])]
    rows = []
    lin_cache = {}
    for gel in settings:
        lin_key = tuple(sorted(gel.items()))  # (r_ex at the bond cut-off acts at 2% already)
        for seed in a.seeds:
            key = (lin_key, seed)
            if key not in lin_cache:
                lin_cache[key] = profile(0.02, 0.0, gel=gel, seed=seed)
            lin = lin_cache[key]
            centres = np.array(lin["bin_centres_um"])
            inner = np.abs(centres) <= 7.5
            dev2 = np.array(lin["mean_dx_um"]) + 0.02 * centres
            for ramp in ((0.0, 1800.0) if a.ramp else (0.0,)):
                r = profile(0.2, ramp, gel=gel, seed=seed)
                dev20 = np.array(r["mean_dx_um"]) + 0.2 * centres
                row = {"gel": gel, "seed": seed, "ramp_s": ramp, "interior_2pct_um": lin["interior_um"],
                       "interior_um": r["interior_um"], "linear_x10_um": float(np.max(np.abs(10 * dev2[inner]))),
                       "beyond_linear_um": float(np.max(np.abs(dev20[inner] - 10 * dev2[inner]))),
                       "rms_um": r["rms_um"], "min_bond_interior": r["min_bond_interior"],
                       "turned_bonds": r["turned_bonds"], "max_pairs": r["max_pairs"], "list_builds": r["list_builds"]}
                rows.append(row)
                print(f"{str(gel or 'defaults'):55s} seed {seed} ramp {ramp:5.0f} s: interior {row['interior_um']:.3f} "
                      f"(2% x10 {row['linear_x10_um']:.3f}, beyond linear {row['beyond_linear_um']:.3f}) rms "
                      f"{row['rms_um']:.3f} um, min interior bond {row['min_bond_interior']:+.2f}, "
                      f"{row['turned_bonds']} turned, max pairs {row['max_pairs']}, {row['list_builds']} list builds",
                      flush=True)
    print(f"{'setting':55s} {'interior mean':>13} {'max':>6} {'beyond-linear mean':>18} {'max':>6}")
    for gel in settings:
        sel = [r for r in rows if r["gel"] == gel and r["ramp_s"] == 0.0]
        iv, bl = [r["interior_um"] for r in sel], [r["beyond_linear_um"] for r in sel]
        print(f"{str(gel or 'defaults'):55s} {np.mean(iv):13.3f} {np.max(iv):6.3f} {np.mean(bl):18.3f} {np.max(bl):6.3f}")
    out = ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    main()
