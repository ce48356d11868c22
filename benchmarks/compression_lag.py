"""Does lateral compression reach the centre of the gel during its ramp (docs/model.md §12, the
Decision on ``compression.interior``)?

The ``lateral-compression`` scene's gel (uniform 1 kPa, on glass, the seed cell in its void) in a
60 × 60 × 30 µm³ box, compressed 20 % in x and y from t = 60 s over the scene's 30 min ramp, run
to 2400 s, for each ``compression.interior`` ("anchors": only the anchors move; "affine": every
free particle is carried by the strain's increment each step) at the fast preset's step (12 s)
and at the CPU scenes' block step (1.8 s); the cells (the seed) are stepped by the scene's block
scheme, the gel's update does not depend on the cells' scheme. Printed at five moments: the anchors' strain, the
**central strain** (``warpfilm.strainfit.central_strain``: slope of u_x against x_ref of the free
particles with |x_ref|, |y_ref| ≤ 10 µm about the gel's centre, the place a biofilm grows), the r.m.s. in-plane deviation of all free particles from the affine
map, and the most unbonded neighbours any particle's excluded-volume list holds (its row has
``warpfilm.terms.gel.pair_slots`` = 48; the run halts when one would overflow).

    python benchmarks/compression_lag.py [--box 60] [--interior anchors affine] [--steps-per-doubling 300 2000]
                                         [--out benchmarks/results/compression_lag.json]
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.simulation import SimulationError
from warpfilm.strainfit import central_strain

ROOT = Path(__file__).resolve().parent.parent
START, RAMP, STRAIN = 60.0, 1800.0, 0.2
MOMENTS = (510.0, 960.0, 1410.0, 1860.0, 2400.0)


def measure(interior: str, steps_per_doubling: float, half: float):
    ov = [f"box.lo=[{-half}, {-half}, 0.0]", f"box.hi=[{half}, {half}, {half}]", f"compression.start={START}",
          f"compression.ramp={RAMP}", f"compression.strain={STRAIN}", f'compression.interior="{interior}"',
          f"numerics.steps_per_doubling={steps_per_doubling}"]
    model, sim = build_scene(load_scene("lateral-compression", ov), device="cpu")
    g = sim.gel
    xr = g.x_ref.numpy().astype(np.float64)
    free = g.anchor.numpy() == 0
    centre = np.asarray(g.centre, dtype=np.float64)
    ex = next(t.exclusion for t in sim.solver.terms if getattr(t, "exclusion", None) is not None)
    rows, done, t0, stopped = [], 0, time.perf_counter(), None
    for t in MOMENTS:
        n = int(round(t / model.dt)) - done
        try:
            for k in range(0, n, 50):
                sim.step(min(50, n - k))
                sim.check()
        except SimulationError as e:
            stopped = f"{type(e).__name__}: {str(e).splitlines()[0]}"
            break
        done += n
        x = sim.state.gel_x.numpy().astype(np.float64)
        u = x - xr
        eps = float(sim.control.anchor_strain.numpy()[0, 0])
        dev = (u - eps * np.where(np.arange(3) < 2, xr - centre, 0.0))[free, :2]
        rows.append({"t_s": float(sim.state.clock.numpy()[0]), "anchor_strain": eps,
                     "central_strain": central_strain(xr, x, free, centre, half_width=10.0),
                     "rms_dev_um": float(np.sqrt(np.mean(np.sum(dev * dev, axis=1)))),
                     "max_row": int(ex.pl.pair_n.numpy().max())})
    return {"interior": interior, "dt_s": model.dt, "particles": int(g.count), "rows": rows,
            "stopped": stopped, "wall_s": time.perf_counter() - t0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--box", type=float, default=60.0, help="lateral box size [um]; the height is half of it")
    ap.add_argument("--interior", nargs="+", choices=("anchors", "affine"), default=["anchors", "affine"])
    ap.add_argument("--steps-per-doubling", nargs="+", type=float, default=[300.0, 2000.0],
                    help="numerics.steps_per_doubling of each run (300: the fast preset's 12 s; 2000: 1.8 s)")
    ap.add_argument("--out", default="benchmarks/results/compression_lag.json")
    a = ap.parse_args()
    out = []
    print(f"{'interior':>8} {'dt s':>5} {'t s':>6} {'anchors':>8} {'centre':>8} {'rms dev um':>10} {'max row':>7}")
    for spd in a.steps_per_doubling:
        for interior in a.interior:
            r = measure(interior, spd, a.box / 2)
            out.append(r)
            for q in r["rows"]:
                print(f"{interior:>8} {r['dt_s']:5.1f} {q['t_s']:6.0f} {q['anchor_strain']:8.4f} "
                      f"{q['central_strain']:8.4f} {q['rms_dev_um']:10.3f} {q['max_row']:7d}", flush=True)
            if r["stopped"]:
                print(f"{interior:>8} {r['dt_s']:5.1f}  stopped: {r['stopped']}", flush=True)
            print(f"{'':>8} {'':>5}  ({r['particles']} particles, {r['wall_s']:.0f} s wall)", flush=True)
    p = ROOT / a.out
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"box_um": a.box, "start_s": START, "ramp_s": RAMP, "strain": STRAIN, "runs": out},
                            indent=1))


if __name__ == "__main__":
    main()
