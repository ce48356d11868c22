"""Do the block and the global scheme share their Δt → 0 limit? One step from the same state.

A colony on glass is grown with the default scheme to ``--cells`` cells (the growth phases'
range where the global scheme was found off, docs/numerics.md §Globally implicit step); from
that state, without growth and noise, each scheme takes one step of Δt for a ladder of Δt, and
the velocities (u, ω) it steps with — the displacement and rotation per Δt — are compared with
the block scheme's at the smallest Δt (both schemes are overdamped: as Δt → 0 each must reach
u = C⁻¹F). Printed: the RMS and largest |Δu| [µm/h] and |Δω| [1/h] over cells, and the
fraction of cells whose tilt rate has the other sign.

    python benchmarks/scheme_limit.py --cells 600 --seed 1
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpfilm.model import Model
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.simulation import Simulation

HERE = Path(__file__).resolve().parent
BOX = ["box.lo=[-100.0,-100.0,0.0]", "box.hi=[100.0,100.0,40.0]"]


def grown(seed, cells, device, sets):
    sc = load_scene("colony", [f"dynamics.seed={seed}", "run.stop_count=100000000", *BOX, *sets])
    _, sim = build_scene(sc, device=device)
    while sim.count < cells:
        sim.step(sim.model.params.numerics.check_interval)
    return sim.state.to_numpy()


def one_step(state, scheme, dt, device, sets, effects):
    sc = load_scene("colony", [*BOX, f'numerics.scheme="{scheme}"', f"numerics.time_step={dt}",
                               'numerics.precision="float64"', "dynamics.noise=0.0", "numerics.cg_iterations=1000",
                               "numerics.cg_tolerance=1e-9", *sets])
    model = Model(sc.params, effects, sc.box, device=device)
    sim = Simulation(model, capacity=2 * len(state["length"]))
    sim.add_cells(state["position"], state["director"], state["length"], velocity=state["velocity"],
                  angular_velocity=state["angular_velocity"], ids=state["id"])
    if scheme == "global":  # the converged solve: every iteration the cap allows, from the first step
        sim.solver.set_iterations(model.params.numerics.cg_iterations)
    sim.step(1, dt=dt)
    d = sim.state.to_numpy()
    u = (d["position"] - state["position"]) / dt * 3600.0  # µm/h
    dn = np.cross(state["director"], d["director"]) / dt * 3600.0  # ≈ ω⊥ [1/h]
    tilt = (d["director"][:, 2] ** 2 - state["director"][:, 2] ** 2) / dt * 3600.0  # d(n_z²)/dt [1/h]
    stats = sim.solver.solve_stats()
    return u, dn, tilt, stats


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dts", type=float, nargs="+", default=[3.6, 0.36, 0.09, 0.0225, 0.005625, 1e-3, 1e-4, 1e-5])
    ap.add_argument("--set", action="append", default=[], help="override for every step (scene field=value)")
    ap.add_argument("--effects", nargs="+", default=["cell_contact", "substrate"])
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    wp.config.quiet = True
    t0 = time.perf_counter()
    st = grown(a.seed, a.cells, a.device, [])
    print(f"grown to {len(st['length'])} cells in {time.perf_counter() - t0:.0f} s "
          f"(vertical fraction {np.mean(np.abs(st['director'][:, 2]) > np.sin(np.radians(45))):.3f})")
    res = {}
    for scheme in ("block", "global"):
        for dt in a.dts:
            res[(scheme, dt)] = one_step(st, scheme, dt, a.device, a.set, a.effects)
    ref = res[("block", min(a.dts))]
    rows = []
    print(f"\nagainst block at Δt = {min(a.dts)} s (u [µm/h], ω⊥ [1/h], d(n_z²)/dt [1/h]); effects {a.effects}")
    print(f"{'scheme':>7} {'dt [s]':>9} {'rms u':>9} {'rms Δu':>9} {'max Δu':>9} {'rms Δω':>9} {'rms Δtilt':>10} "
          f"{'tilt sign≠':>10} {'CG its/step':>11}")
    for (scheme, dt), (u, dn, tilt, stats) in res.items():
        du = np.linalg.norm(u - ref[0], axis=1)
        dw = np.linalg.norm(dn - ref[1], axis=1)
        dtl = tilt - ref[2]
        moving = np.abs(ref[2]) > 1e-3
        flip = float(np.mean(np.sign(tilt[moving]) != np.sign(ref[2][moving]))) if moving.any() else float("nan")
        its = stats["iterations"] / max(stats["steps"], 1) if stats else float("nan")
        r = {"scheme": scheme, "dt": dt, "rms_u": float(np.sqrt(np.mean(np.sum(u**2, 1)))),
             "rms_du": float(np.sqrt(np.mean(du**2))), "max_du": float(du.max()),
             "rms_dw": float(np.sqrt(np.mean(dw**2))), "rms_dtilt": float(np.sqrt(np.mean(dtl**2))),
             "tilt_flip": flip, "cg_its": its}
        rows.append(r)
        print(f"{scheme:>7} {dt:9.4g} {r['rms_u']:9.3g} {r['rms_du']:9.3g} {r['max_du']:9.3g} {r['rms_dw']:9.3g} "
              f"{r['rms_dtilt']:10.3g} {flip:10.3f} {its:11.1f}")
    print("\nglobal against block at the same Δt: RMS |Δu| / RMS |u| (block)")
    for dt in a.dts:
        ub, ug = res[("block", dt)][0], res[("global", dt)][0]
        rel = float(np.sqrt(np.mean(np.sum((ug - ub) ** 2, 1))) / np.sqrt(np.mean(np.sum(ub**2, 1))))
        print(f"  dt {dt:9.4g} s: {rel:.3f}")
        rows.append({"scheme": "global-vs-block", "dt": dt, "rel_du": rel})
    out = Path(a.out or HERE / "results" / f"scheme_limit_{a.cells}_s{a.seed}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"cells": a.cells, "seed": a.seed, "device": a.device, "sets": a.set,
                               "effects": a.effects, "date": time.strftime("%Y-%m-%d"), "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
