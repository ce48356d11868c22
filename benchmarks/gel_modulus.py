"""Measured moduli of the gel network (uniaxial along x, y, z and simple shear).

    python benchmarks/gel_modulus.py [--size 14] [--modulus 1000]
"""
import argparse
import json
from pathlib import Path

import warpfilm as wf
from warpfilm.gel import measure_modulus


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=float, default=14.0)
    ap.add_argument("--modulus", type=float, default=1e3)
    ap.add_argument("--precision", default="float64")
    a = ap.parse_args()
    p = wf.Parameters(gel=wf.GelParams(modulus=a.modulus), numerics=wf.NumericsParams(precision=a.precision))
    rows = []
    print(f"block {a.size}^3 um^3, requested Y = {a.modulus:g} Pa, {a.precision}")
    for axis in range(3):
        r = measure_modulus(p, (a.size,) * 3, axis=axis)
        rows.append({"axis": "xyz"[axis], "young": r["young"], "poisson": r["poisson"], "particles": r["particles"]})
        print(f"  uniaxial {'xyz'[axis]}: Y = {r['young']:.1f} Pa ({r['young'] / a.modulus:.3f} of requested), nu = {r['poisson']:.3f}")
    r = measure_modulus(p, (a.size,) * 3, axis=2, mode="shear")
    ym = sum(x["young"] for x in rows) / 3
    nu = sum(x["poisson"] for x in rows) / 3
    print(f"  shear xz: G = {r['shear']:.1f} Pa; isotropic Y/(2(1+nu)) = {ym / (2 * (1 + nu)):.1f} Pa")
    rows.append({"mode": "shear", "shear": r["shear"], "isotropic_prediction": ym / (2 * (1 + nu))})
    out = Path("benchmarks/results/gel_modulus.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"size": a.size, "modulus": a.modulus, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
