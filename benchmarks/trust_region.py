"""Which cells the trust region clips, and what pushes them (issue 36: 5–14 clipped cell-steps a
step in paper-size 12 h runs).

    python benchmarks/trust_region.py RUN.h5 [--steps 20] [--device cpu]

Resumes RUN.h5's newest checkpoint (e.g. the paper-size G-II's 12 h state that
benchmarks/gpu_session.sh ``paper`` carries back, cut by benchmarks/checkpoint_only.py) and steps it
one step at a time. Before each step every force term is evaluated on its own (as the guard's
diagnosis does: the scratch accumulator, the state untouched); after it, a cell whose centre-line
reach |Δx| + |Δn̂|·L/2 equals ``numerics.displacement_cap`` was clipped (checked against the
run's own ``capped`` counter). Prints, for the clipped cells against all others, the median of
each term's force and moment and the cells' traits (length, since-division, tilt, height, on the
glass, touching the gel), and the share of clipped cells in which each term gives the largest
force; writes benchmarks/results/trust_region.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--implicit-factor", type=float, default=None,
                    help="resume with this numerics.implicit_factor instead of the run's (a candidate remedy)")
    a = ap.parse_args(argv)

    from warpfilm.io import open_run
    from warpfilm.runner import build

    with open_run(a.run) as run:
        ck, scene, net = run.checkpoint(), run.scene, run.gel_network()
    if a.implicit_factor is not None:
        import dataclasses

        nm = scene.params.numerics.replace(implicit_factor=a.implicit_factor)
        scene = dataclasses.replace(scene, params=scene.params.replace(numerics=nm))
    t0 = time.perf_counter()
    model, sim = build([scene], device=a.device, gel_networks=[net] if net is not None else None)
    sim.restore([ck])
    print(f"built and restored in {time.perf_counter() - t0:.0f} s: {sim.count} cells at t = {sim.state.time / 3600:.3f} h")
    cap = float(model.params.numerics.displacement_cap)
    c = model.params.cell
    names = [t.name for t in sim.solver.terms]
    rows = {"clipped": [], "other": []}
    n_counter = 0
    n_found = 0
    prev = {}  # id -> (clipped, Δn̂) of the step before
    repeat, cos_prev = [], []
    for s in range(a.steps):
        st = sim.state
        n = int(st.count.numpy().sum())
        ids = st.cell_id.numpy()[:n].copy()
        x0, d0, L0 = st.x.numpy()[:n].astype(np.float64), st.n.numpy()[:n].astype(np.float64), st.length.numpy()[:n].astype(np.float64)
        per = {}
        for t in sim.solver.terms:
            sim.acc.clear()
            for op in t.ops(model, st, sim.acc, model.dt):
                op()
            per[t.name] = (np.linalg.norm(sim.acc.f.numpy()[:n], axis=1), np.linalg.norm(sim.acc.m.numpy()[:n], axis=1))
        sim.acc.clear()
        capped0 = int(st.capped.numpy()[0])
        sim.step(1)
        st = sim.state
        n_counter += int(st.capped.numpy()[0]) - capped0
        m = int(st.count.numpy().sum())
        pos = {int(i): k for k, i in enumerate(st.cell_id.numpy()[:m])}
        x1, d1 = st.x.numpy()[:m].astype(np.float64), st.n.numpy()[:m].astype(np.float64)
        for k in range(n):
            j = pos.get(int(ids[k]))
            if j is None or L0[k] >= c.division_length - 1e-6:  # divided in this step: its motion is not a step's
                continue
            dn = d1[j] - d0[k]
            reach = np.linalg.norm(x1[j] - x0[k]) + np.linalg.norm(dn) * 0.5 * L0[k]
            clipped = reach >= cap * (1.0 - 2e-3)
            n_found += clipped
            pk = prev.get(int(ids[k]))
            if clipped and pk is not None:
                repeat.append(pk[0])
                if pk[0] and np.linalg.norm(pk[1]) > 0 and np.linalg.norm(dn) > 0:
                    cos_prev.append(float(np.dot(pk[1], dn) / (np.linalg.norm(pk[1]) * np.linalg.norm(dn))))
            prev[int(ids[k])] = (bool(clipped), dn)
            r = {"length": L0[k], "z": x0[k][2], "tilt": abs(d0[k][2]),
                 "rho": float(np.hypot(x0[k][0], x0[k][1])), "reach": reach,
                 "reach_translation": float(np.linalg.norm(x1[j] - x0[k])),
                 "reach_rotation": float(np.linalg.norm(dn) * 0.5 * L0[k]),
                 "lowest": x0[k][2] - 0.5 * L0[k] * abs(d0[k][2]) - c.radius}
            for name in names:
                r[f"F_{name}"] = float(per[name][0][k])
                r[f"M_{name}"] = float(per[name][1][k])
            rows["clipped" if clipped else "other"].append(r)
        print(f"  step {s + 1}/{a.steps}: {n} cells, capped counter +{int(st.capped.numpy()[0]) - capped0}, "
              f"found {sum(1 for _ in rows['clipped'])} clipped so far")
    keys = ["length", "z", "lowest", "tilt", "rho", "reach", "reach_translation", "reach_rotation"] + [f"F_{t}" for t in names] + [f"M_{t}" for t in names]
    table = {}
    print(f"\n{a.steps} steps: trust-region counter {n_counter}, clipped found by the reach test {n_found} "
          f"(cap {cap} um)")
    print(f"{'median of':>22s} {'clipped':>12s} {'others':>12s}  (n = {len(rows['clipped'])}, {len(rows['other'])})")
    for k in keys:
        cv = np.median([r[k] for r in rows["clipped"]]) if rows["clipped"] else float("nan")
        ov = np.median([r[k] for r in rows["other"]]) if rows["other"] else float("nan")
        table[k] = {"clipped": float(cv), "other": float(ov)}
        print(f"{k:>22s} {cv:12.4g} {ov:12.4g}")
    dom = {}
    for r in rows["clipped"]:
        t = max(names, key=lambda nm: r[f"F_{nm}"])
        dom[t] = dom.get(t, 0) + 1
    on_glass = lambda rr: rr["lowest"] < 0.1  # noqa: E731
    traits = {"share_on_glass": {g: float(np.mean([on_glass(r) for r in rows[g]])) if rows[g] else None for g in rows},
              "share_newborn": {g: float(np.mean([r["length"] < c.newborn_length + 0.2 for r in rows[g]])) if rows[g] else None
                                for g in rows},
              "share_upright": {g: float(np.mean([r["tilt"] > 0.7 for r in rows[g]])) if rows[g] else None for g in rows},
              "share_rotation_dominated": {g: float(np.mean([r["reach_rotation"] > r["reach_translation"] for r in rows[g]]))
                                           if rows[g] else None for g in rows},
              "clipped_the_step_before_too": float(np.mean(repeat)) if repeat else None,
              "cos_successive_rotation_when_clipped_twice": float(np.mean(cos_prev)) if cos_prev else None,
              "largest_force_term_among_clipped": dom}
    print("largest force among the clipped:", dom)
    for k, v in traits.items():
        if isinstance(v, dict) and "clipped" in v:
            print(f"  {k}: clipped {v['clipped']}, others {v['other']}")
        elif k != "largest_force_term_among_clipped":
            print(f"  {k}: {v}")
    out = HERE / "results" / "trust_region.json"
    out.write_text(json.dumps({"command": "python benchmarks/trust_region.py " + " ".join(sys.argv[1:] if argv is None else argv),
                               "machine": f"{platform.machine()}, {os.cpu_count()} cores, device {a.device}",
                               "date": time.strftime("%Y-%m-%d"), "cells": int(sim.state.count.numpy().sum()), "steps": a.steps,
                               "counter": n_counter, "found": int(n_found), "medians": table, "traits": traits},
                              indent=1, default=float))
    print(f"wrote {out.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
