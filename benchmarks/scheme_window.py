"""Where does the global scheme's excess of vertical cells come from? Short windows from one state.

A colony on glass is grown with the default (block 0.36 s) to ``--cells`` cells for each seed;
from that state every variant (a scheme, a Δt and overrides) grows it on for ``--window``
seconds without noise (division times do not depend on the mechanics, so every variant has the
same cells with the same ids), and its end is compared with the reference variant's (the first
one, by default block 0.09 s): the vertical fraction (|n_z| > sin 45°), ⟨n_z²⟩ and the RMS
distance of the same cells. A variant whose Δ⟨n_z²⟩ has one sign over the seeds, larger than
the control's (block 0.36 s against 0.09 s), is biased; variants that remove it name the cause.

    python benchmarks/scheme_window.py --cells 600 --seeds 1 2 3 --window 1800 \
        --variant 'global0.36=numerics.scheme="global",numerics.time_step=0.36'
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import warp as wp
from verticalization import scene_overrides, set_model_attributes  # benchmarks/ is on the path

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene

HERE = Path(__file__).resolve().parent
BOX = ["box.lo=[-100.0,-100.0,0.0]", "box.hi=[100.0,100.0,40.0]"]
KINEMATIC = ("x", "n", "length", "u", "omega")
POPULATION = ("gamma", "cell_id", "parent_id", "count", "next_id", "clock", "step")
SIN45 = np.sin(np.radians(45.0))


def scene(seed, sets):
    return load_scene("colony", [f"dynamics.seed={seed}", "run.stop_count=100000000", *BOX, *sets])


def transplant(src: dict, dst):
    """Copy the state arrays ``src`` (``grown``) into simulation ``dst``."""
    cap = len(src["x"])
    if dst.capacity < cap:
        dst._grow(cap)
    for buf in dst.states:
        for k in KINEMATIC:
            getattr(buf, k).assign(src[k])
    for k in POPULATION:
        getattr(dst.state, k).assign(src[k])
    dst.count = int(src["count"][0])
    dst.counts = src["count"].astype(np.int64)


def grown(seed, cells, device):
    """The state arrays of the default colony grown to ``cells`` cells (cached under /tmp)."""
    cache = Path("/tmp") / f"scheme_window_s{seed}_{cells}.npz"
    if cache.exists():
        return dict(np.load(cache))
    _, sim = build_scene(scene(seed, []), device=device)
    while sim.count < cells:
        sim.step(sim.model.params.numerics.check_interval)
    d = {k: getattr(sim.state, k).numpy() for k in KINEMATIC + POPULATION}
    np.savez(cache, **d)
    return d


def window(start, seed, sets, duration, device):
    sc = scene(seed, ["dynamics.noise=0.0", *scene_overrides(sets)])
    model, sim = build_scene(sc, device=device)
    set_model_attributes(sim, sets)
    transplant(start, sim)
    dt = model.dt
    n = int(round(duration / dt))
    t0 = time.perf_counter()
    k = model.params.numerics.check_interval
    done = 0
    while done < n:
        m = min(k, n - done)
        sim.step(m)
        done += m
    wall = time.perf_counter() - t0
    d = sim.state.to_numpy()
    o = np.argsort(d["id"])
    stats = sim.solver.solve_stats()
    r = model.params.cell.radius
    low = d["position"][:, 2] - 0.5 * d["length"] * np.abs(d["director"][:, 2]) - r
    return {"id": d["id"][o], "x": d["position"][o], "n": d["director"][o], "glass": (low < 0.1)[o],
            "wall_s": wall, "steps": n,
            "dt": dt, "capped": int(sim.state.capped.numpy().sum()), "cg": stats}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=600)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--window", type=float, default=1800.0, help="s grown on from the state")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--variant", action="append", default=[],
                    help="label=field=value,field=value,@model_attribute=value (the reference block0.09 and the "
                         "control block0.36 come first)")
    ap.add_argument("--common", action="append", default=[], help="override for every variant, the reference too")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    wp.config.quiet = True
    variants = {"block0.09": ["numerics.time_step=0.09"], "block0.36": ["numerics.time_step=0.36"]}
    for v in a.variant:
        label, _, sets = v.partition("=")
        variants[label] = [s for s in sets.split(",") if s]
    variants = {k: [*a.common, *v] for k, v in variants.items()}
    res = {}
    for seed in a.seeds:
        t0 = time.perf_counter()
        start = grown(seed, a.cells, a.device)
        nz = start["n"][: int(start["count"][0]), 2]
        print(f"seed {seed}: {len(nz)} cells at t = {float(start['clock'][0]) / 3600:.2f} h "
              f"(grown in {time.perf_counter() - t0:.0f} s), vertical {np.mean(np.abs(nz) > SIN45):.3f}", flush=True)
        for label, sets in variants.items():
            r = window(start, seed, sets, a.window, a.device)
            res[(seed, label)] = r
            print(f"  {label:>14}: {len(r['id'])} cells, {r['steps']} steps, {r['wall_s']:.1f} s, "
                  f"vertical {np.mean(np.abs(r['n'][:, 2]) > SIN45):.4f}, capped {r['capped']}"
                  + (f", CG {r['cg']['iterations'] / max(r['cg']['steps'], 1):.1f} it/step, at cap {r['cg']['at_cap']}"
                     if r["cg"] else ""), flush=True)
    ref = next(iter(variants))
    rows = []
    print(f"\nwindow {a.window / 3600:.2f} h from {a.cells} cells; difference to {ref} per seed (mean ± SD over seeds)")
    print(f"{'variant':>14} {'Δ vertical':>22} {'Δ <n_z^2>':>22} {'rms |Δx| [µm]':>14} {'wall [s]':>9}")
    for label in variants:
        dv, dz, dx, wall, dzp, frac = [], [], [], [], {}, {}
        for seed in a.seeds:
            r, q = res[(seed, label)], res[(seed, ref)]
            assert np.array_equal(r["id"], q["id"]), "the variants' cells differ"
            dv.append(np.mean(np.abs(r["n"][:, 2]) > SIN45) - np.mean(np.abs(q["n"][:, 2]) > SIN45))
            dz.append(np.mean(r["n"][:, 2] ** 2) - np.mean(q["n"][:, 2] ** 2))
            dx.append(float(np.sqrt(np.mean(np.sum((r["x"] - q["x"]) ** 2, 1)))))
            for part, sel in (("glass", lambda z: z["glass"]), ("upper", lambda z: ~z["glass"])):
                dzp.setdefault(part, []).append(np.mean(r["n"][sel(r), 2] ** 2) - np.mean(q["n"][sel(q), 2] ** 2))
                frac.setdefault(part, []).append(np.mean(sel(r)) - np.mean(sel(q)))
            wall.append(r["wall_s"])
        row = {"variant": label, "sets": variants[label], "d_vertical": dv, "d_nz2": dz, "rms_dx": dx, "wall_s": wall,
               "d_nz2_glass": dzp["glass"], "d_nz2_upper": dzp["upper"], "d_glass_fraction": frac["glass"]}
        rows.append(row)
        sd = (lambda v: np.std(v, ddof=1) if len(v) > 1 else float("nan"))
        print(f"{label:>14} {np.mean(dv):+10.4f} ± {sd(dv):8.4f} {np.mean(dz):+10.4f} ± {sd(dz):8.4f} "
              f"{np.mean(dx):14.3f} {np.mean(wall):9.1f}   on glass Δ<n_z^2> {np.mean(dzp['glass']):+.4f}, "
              f"upper {np.mean(dzp['upper']):+.4f}, Δ on-glass fraction {np.mean(frac['glass']):+.4f}")
    out = Path(a.out or HERE / "results" / f"scheme_window_{a.cells}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"cells": a.cells, "seeds": a.seeds, "window_s": a.window, "device": a.device,
                               "date": time.strftime("%Y-%m-%d"), "rows": rows}, indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
