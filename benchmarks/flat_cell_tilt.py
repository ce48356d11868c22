"""Tilt stiffness of a flat cell at its adhesive equilibrium vs Σ₀ and L (model property).

With forces the gradient of energy (10) (MODEL.md §6 Decision), the πR n_z² H(δ) term lowers
the energy of a slightly tilted cell that still lies along its whole length, so a flat cell
is unstable to tilting when 2πRΣ₀L beats the stabilising terms. This prints d²E/dθ² (at the
z that minimises E for each tilt) in pN·µm/rad²; negative = the flat state is unstable.

    python benchmarks/flat_cell_tilt.py
"""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import warpfilm as wf  # noqa: E402
from warpfilm.model import flat_equilibrium_overlap  # noqa: E402

R = 0.8


def energy(p, z, th, L):
    n = np.array([np.cos(th), 0, np.sin(th)])
    return sum(wf.evaluate_substrate([[0, 0, z]], [n], [L], part=pt, params=p).energy[0] for pt in ("elastic", "adhesion"))


def tilt_stiffness(p, L, h=1e-3):
    zs = np.linspace(R - 0.5, R, 101)
    z0 = zs[int(np.argmin([energy(p, z, 0, L) for z in zs]))]
    zz = np.linspace(z0 - 0.01, z0 + 0.01, 201)
    z0 = zz[int(np.argmin([energy(p, z, 0, L) for z in zz]))]

    def emin(th):
        return min(energy(p, z, th, L) for z in np.linspace(z0 - 0.005, z0 + 0.005, 101))

    return (emin(h) - 2 * emin(0) + emin(-h)) / h**2


def main():
    rows = []
    print(f"{'Sigma0 [pN/um]':>15} {'delta_eq [um]':>14} {'L=1.0':>9} {'L=1.8':>9} {'L=3.6':>9}")
    for sig in (2, 5, 10, 12, 15, 20):
        p = wf.Parameters(substrate=wf.SubstrateParams(adhesion=float(sig), quadrature_points=16))
        ks = [tilt_stiffness(p, L) for L in (1.0, 1.8, 3.6)]
        rows.append({"adhesion": sig, "delta_eq": flat_equilibrium_overlap(p), "tilt_stiffness": ks})
        print(f"{sig:15g} {flat_equilibrium_overlap(p):14.4f} " + " ".join(f"{k:9.1f}" for k in ks))
    out = Path("benchmarks/results/flat_cell_tilt.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
