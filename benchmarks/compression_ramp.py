"""Lateral compression of a bare gel block: how the ramp speed decides whether the strain is
affine or folds the network next to the anchors (docs/model.md §Scenes, the ramp Decision).

A 24 × 24 × 10 µm³ gel (1 kPa, Δt = 1.8 s, effects gel + lateral_compression only) is
compressed by ``strain`` in x and y from t = 0 over ``ramp`` seconds and relaxed to 3600 s;
printed is the mean x-displacement of the particles within |y| < 3 µm in 3 µm bins of x
(affine: −strain × bin centre).

    python benchmarks/compression_ramp.py
"""
import json
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.params import CompressionParams

ROOT = Path(__file__).resolve().parent.parent


def profile(strain, ramp, t_end=3600.0):
    p = wf.Parameters(compression=CompressionParams(start=0.0, ramp=ramp, strain=strain),
                      gel=wf.GelParams(void_radius=0.0), numerics=wf.NumericsParams(steps_per_doubling=2000.0))
    m = wf.Model(p, effects=["gel", "lateral_compression"], box=wf.Box((-12, -12, 0), (12, 12, 10)), device="cpu")
    g = Gel.build(m)
    sim = wf.Simulation(m, capacity=2)
    sim.step(int(round(t_end / m.dt)))
    sim.check()
    xr, x = g.x_ref.numpy().astype(np.float64), sim.state.gel_x.numpy().astype(np.float64)
    mid = np.abs(xr[:, 1]) < 3
    edges = np.arange(-12, 12.01, 3.0)
    return [float(np.mean((x - xr)[mid & (xr[:, 0] >= a) & (xr[:, 0] < a + 3), 0])) for a in edges[:-1]], \
        list(0.5 * (edges[1:] + edges[:-1]))


def main():
    rows = []
    for strain, ramp in ((0.02, 0.0), (0.2, 0.0), (0.2, 300.0), (0.2, 600.0), (0.2, 1200.0), (0.2, 1800.0)):
        prof, centres = profile(strain, ramp)
        rows.append({"strain": strain, "ramp_s": ramp, "mean_dx_um": prof, "bin_centres_um": centres})
        print(f"strain {strain:4.2f} ramp {ramp:6.0f} s: " + " ".join(f"{v:6.3f}" for v in prof)
              + "   affine: " + " ".join(f"{-strain * c:6.3f}" for c in (centres[0], centres[-1])))
    out = ROOT / "benchmarks/results/compression_ramp.json"
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
