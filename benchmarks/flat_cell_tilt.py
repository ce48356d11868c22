"""Tilt stiffness of a flat cell at its adhesive rest height, against Σ₀ and L (model property).

With the lever-arm moments of docs/model.md §6 (Decision of 2026-12-15; docs/model.md §Substrate)
a tilt by θ about a horizontal axis â = n̂ × ẑ gives the moment M·â = −k_θ θ + O(θ²), with
k_θ = ∫ s² k(s) ds > 0 while the cell lies along its whole length (k the curvature of the
integrands of (7) and (10)); this prints k_θ = −d(M·â)/dθ [pN·µm/rad] at θ = 0 by central
differences of the simulation's own moment, and M·â/θ at θ = 0.2 rad (one end lifted for the
short cells). Positive = the flat state turns back. The rest height is where the flat cell's
elastic (8) and adhesion (11) forces balance, δ_eq = (Σ₀/(4E₀R^½))^{2/3} (δ_eq > δ_reg).

    python benchmarks/flat_cell_tilt.py

Writes benchmarks/results/flat_cell_tilt.json.
"""
import json
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.model import flat_equilibrium_overlap

R = 0.8
LENGTHS = (1.0, 1.8, 3.6)
SIGMAS = (10, 50, 100, 150, 300, 450)


def moment(p, z, th, L):
    n = np.array([np.cos(th), 0, np.sin(th)])
    axis = np.cross(n, [0, 0, 1])
    return sum(wf.evaluate_substrate([[0, 0, z]], [n], [L], part=pt, params=p).moment[0] @ axis
               for pt in ("elastic", "adhesion"))


def main():
    rows = []
    print(f"{'Sigma0 [pN/um]':>15} {'delta_eq [um]':>14} " + " ".join(f"{'k L=' + str(L):>10}" for L in LENGTHS)
          + " " + " ".join(f"{'M/th(.2) L=' + str(L):>14}" for L in LENGTHS))
    for sig in SIGMAS:
        p = wf.Parameters(substrate=wf.SubstrateParams(adhesion=float(sig), quadrature_points=8))
        de = flat_equilibrium_overlap(p)
        z = R - de
        h = 1e-5
        ks = [-(moment(p, z, h, L) - moment(p, z, -h, L)) / (2 * h) for L in LENGTHS]
        big = [-moment(p, z, 0.2, L) / 0.2 for L in LENGTHS]
        rows.append({"adhesion": sig, "delta_eq": de, "lengths": LENGTHS, "tilt_stiffness": ks, "moment_over_theta_0.2": big})
        print(f"{sig:15g} {de:14.4f} " + " ".join(f"{k:10.1f}" for k in ks) + " " + " ".join(f"{b:14.1f}" for b in big))
    out = Path(__file__).resolve().parent / "results" / "flat_cell_tilt.json"
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
