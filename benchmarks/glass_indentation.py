"""How deep cells press into the glass under a gel (docs/model.md §Substrate, hard core).

Grows ``g2-small`` (cells between a gel block and the glass) at several gel moduli and seeds
(``--device``, default the CPU), samples every ``--sample`` s, and reports the deepest indentation of any cell's
centre line, δ_max = R − min_cells(z − L/2 |n_z|), against the shell thickness δ_c = R − R_c
(past δ_c the hard core, E_c, carries the load), and the lowest centre line (which must stay
at z ≥ 0: no cell passes into the glass).

    python benchmarks/glass_indentation.py [--moduli 1000 10000] [--seeds 1 2 3] [--hours 5] [--device cuda:0]

Writes benchmarks/results/glass_indentation.json.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def run(modulus, seed, hours, sample, device):
    scene = load_scene("g2-small", [f"gel.modulus={modulus}", f"dynamics.seed={seed}", "run.stop_count=100000"])
    model, sim = build_scene(scene, device=device)
    c = model.params.cell
    rows, t, t0 = [], 0.0, time.perf_counter()
    while True:
        s = sim.state.to_numpy()
        zc = s["position"][:, 2] - 0.5 * s["length"] * np.abs(s["director"][:, 2])
        rows.append({"t_h": t / 3600, "N": int(zc.size), "deepest_um": float(c.radius - zc.min()),
                     "lowest_centre_line_um": float(zc.min())})
        if t >= hours * 3600 - 1e-9:
            break
        sim.run(sample)
        t += sample
    return {"modulus_Pa": modulus, "seed": seed, "rows": rows, "wall_s": time.perf_counter() - t0,
            "deepest_um": max(r["deepest_um"] for r in rows[1:]),
            "lowest_centre_line_um": min(r["lowest_centre_line_um"] for r in rows),
            "delta_c_um": c.radius - c.core_radius}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moduli", type=float, nargs="+", default=[1000.0, 10000.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--hours", type=float, default=5.0)
    ap.add_argument("--sample", type=float, default=600.0)
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args()
    res = []
    out = Path(__file__).resolve().parent / "results" / "glass_indentation.json"
    print(f"{'E_gel [Pa]':>10} {'seed':>4} {'N end':>5} {'deepest [um]':>12} {'past delta_c [um]':>17} "
          f"{'lowest centre line [um]':>23} {'wall s':>7}", flush=True)
    for m in a.moduli:
        for sd in a.seeds:
            r = run(m, sd, a.hours, a.sample, a.device)
            res.append(r)
            print(f"{m:10g} {sd:4d} {r['rows'][-1]['N']:5d} {r['deepest_um']:12.3f} "
                  f"{r['deepest_um'] - r['delta_c_um']:17.3f} {r['lowest_centre_line_um']:23.3f} {r['wall_s']:7.0f}",
                  flush=True)
            out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "device": a.device, "command":
                                       "python benchmarks/glass_indentation.py " + " ".join(
                                           ["--moduli", *map(str, a.moduli), "--seeds", *map(str, a.seeds), "--hours",
                                            str(a.hours), "--device", a.device]), "runs": res}, indent=1))
    for m in a.moduli:
        d = [r["deepest_um"] for r in res if r["modulus_Pa"] == m]
        print(f"E_gel = {m:g} Pa: deepest indentation {np.mean(d):.3f} um (seeds {min(d):.3f}-{max(d):.3f}), "
              f"delta_c = {res[0]['delta_c_um']:.2f} um")


if __name__ == "__main__":
    main()
