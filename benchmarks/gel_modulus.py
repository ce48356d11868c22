"""Measured moduli of the gel network (uniaxial along x, y, z and simple shear).

    python benchmarks/gel_modulus.py [--size 14] [--modulus 1000] [--exclusion-stiffness K] [--exclusion-range F]

``measure_modulus`` is also what tests/test_gel.py checks the calibration (``NONAFFINE``) with.
"""
import argparse
import json
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.params import ParameterError
from warpfilm.stress import gel_stress


def measure_modulus(params, size=(14.0, 14.0, 14.0), axis: int = 2, mode: str = "uniaxial", strain: float = 1e-3,
                    steps: int = 2500, device="cpu") -> dict:
    """Load a gel block and measure its modulus from the interior (docs/model.md §5: measured, not assumed).

    ``mode = "uniaxial"``: slabs 1.2 µm thick at both ends of ``axis`` are anchored along
    ``axis`` only (free to contract sideways), one is displaced by ``strain`` × length;
    returns Young's modulus Y = σ_aa/ε_aa and Poisson's ratio ν = −ε_bb/ε_aa.
    ``mode = "shear"``: both slabs fully anchored, displaced along the next axis by
    ``strain`` × height; returns G = σ_ab/(2ε_ab). Stress by the virial and strain by an
    affine fit of the displacements, both over the central 60% of the block."""
    if mode not in ("uniaxial", "shear"):
        raise ParameterError(f"mode = {mode!r} is not allowed: expected 'uniaxial' or 'shear'")
    gp = params.gel.replace(anchor_width=0.0, void_radius=0.0)
    p = wf.Parameters(cell=params.cell, gel=gp, dynamics=params.dynamics, numerics=params.numerics)
    model = wf.Model(p, effects=["gel"], box=wf.Box((0.0, 0.0, 0.0), tuple(size)), device=device)
    gel = Gel.build(model)
    x0 = gel.x_ref.numpy().astype(np.float64)
    lo, hi = x0[:, axis].min(), x0[:, axis].max()
    ends = (x0[:, axis] > hi - 1.2) | (x0[:, axis] < lo + 1.2)
    anchor = np.zeros(gel.count, dtype=np.int32)
    xr = x0.copy()
    if mode == "uniaxial":
        anchor[ends] = 1 << axis
        xr[:, axis] += strain * (x0[:, axis] - lo)
    else:
        anchor[ends] = 7
        xr[:, (axis + 1) % 3] += strain * (x0[:, axis] - lo)
    gel.anchor.assign(anchor)
    gel.x_ref.assign(xr.astype(model.np_real))
    sim = wf.Simulation(model, capacity=2)
    sim.state.gel_x.assign(xr.astype(model.np_real))  # start from the affine guess
    sim.step(steps)
    sim.check()
    x = sim.state.gel_x.numpy().astype(np.float64)
    centre, ext = x0.mean(0), np.asarray(size, dtype=np.float64)
    inner = np.all(np.abs(x0 - centre) < 0.3 * ext, axis=1)
    fit, *_ = np.linalg.lstsq(np.c_[x0[inner], np.ones(inner.sum())], (x - x0)[inner], rcond=None)
    grad = fit[:3].T
    eps = 0.5 * (grad + grad.T)
    sig = gel_stress(sim)[inner].mean(0)
    b = (axis + 1) % 3
    out = {"particles": gel.count, "residual_velocity": float(np.abs(sim.state.gel_v.numpy()).max()), "strain": eps,
           "stress": sig}
    if strain == 0.0:  # the unloaded block: only its stress
        pass
    elif mode == "uniaxial":
        out["young"] = sig[axis, axis] / eps[axis, axis]
        out["poisson"] = -0.5 * (eps[b, b] + eps[(axis + 2) % 3, (axis + 2) % 3]) / eps[axis, axis]
    else:
        out["shear"] = sig[axis, b] / (2.0 * eps[axis, b])
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=float, default=14.0)
    ap.add_argument("--modulus", type=float, default=1e3)
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--exclusion-stiffness", type=float, default=wf.GelParams().exclusion_stiffness)
    ap.add_argument("--exclusion-range", type=float, default=wf.GelParams().exclusion_range)
    ap.add_argument("--out", default="benchmarks/results/gel_modulus.json")
    a = ap.parse_args()
    gp = wf.GelParams(modulus=a.modulus, exclusion_stiffness=a.exclusion_stiffness, exclusion_range=a.exclusion_range)
    p = wf.Parameters(gel=gp, numerics=wf.NumericsParams(precision=a.precision))
    rows = []
    print(f"block {a.size}^3 um^3, requested Y = {a.modulus:g} Pa, {a.precision}, excluded volume "
          f"k_ex/k_r = {gp.exclusion_stiffness:g}, r_ex = {gp.exclusion_range:g} spacings")
    for axis in range(3):
        r = measure_modulus(p, (a.size,) * 3, axis=axis)
        rows.append({"axis": "xyz"[axis], "young": r["young"], "poisson": r["poisson"], "particles": r["particles"]})
        print(f"  uniaxial {'xyz'[axis]}: Y = {r['young']:.1f} Pa ({r['young'] / a.modulus:.3f} of requested), nu = {r['poisson']:.3f}")
    r = measure_modulus(p, (a.size,) * 3, axis=2, mode="shear")
    x0 = measure_modulus(p, (a.size,) * 3, axis=2, strain=0.0, steps=200)
    print(f"  unloaded: mean stress {np.trace(x0['stress']) / 3:.3g} Pa, largest component "
          f"{np.abs(x0['stress']).max():.3g} Pa, residual velocity {x0['residual_velocity']:.3g} um/s")
    ym = sum(x["young"] for x in rows) / 3
    nu = sum(x["poisson"] for x in rows) / 3
    print(f"  shear xz: G = {r['shear']:.1f} Pa; isotropic Y/(2(1+nu)) = {ym / (2 * (1 + nu)):.1f} Pa")
    rows.append({"mode": "shear", "shear": r["shear"], "isotropic_prediction": ym / (2 * (1 + nu))})
    rows.append({"mode": "unloaded", "stress": x0["stress"].tolist()})
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"size": a.size, "modulus": a.modulus, "exclusion_stiffness": gp.exclusion_stiffness,
                               "exclusion_range": gp.exclusion_range, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
