"""The gel's active region and multi-rate sweep (docs/model.md §5 Decision "An active region").

    python benchmarks/gel_active.py steps [--base /tmp/imp_base] [--repeat 1]   # ms/step of `warpfilm run g2`, 100 steps
    python benchmarks/gel_active.py project [--every 1 4]                       # ms/step vs active particles; 12 h projection
    python benchmarks/gel_active.py cavity [--factor 4]                         # Lamé cavity with the held wall at R_act
    python benchmarks/gel_active.py late CHECKPOINT.h5 [--steps 100] [--repeat 1] # ms/step of a late colony (resumed)

Each prints a table and writes its part of benchmarks/results/gel_active.json (device, date, command).

*steps*: `warpfilm run g2 --device cpu --duration 36` (the first 100 steps of the paper-size G-II,
its stepping seconds as the run prints them) for this checkout and, with ``--base``, an importable
package of the baseline (benchmarks/gpu_session.sh's ``pkg``), alternated ``--repeat`` times.

*project*: the paper-size G-II (g2) built once with the active region; R_act forced to a ladder of
radii (the device keeps the larger of it and the cells' need), each timed over 20 steps: ms/step
against the active particles. The run's R_act(t) is projected from the growth law's biofilm
(``warpfilm.grading.fine_radius`` at time t less its margin: the lens the fine region is sized
for), and the 12 h run's CPU time from the measured ms/step at its n_act(t).

*late*: the CPU's ms/step of a late colony: ``warpfilm resume`` of a run file cut to its
checkpoint (benchmarks/checkpoint_only.py; the paper-size G-II's 12 h state comes back from a GPU
session, benchmarks/gpu_session.sh ``paper``, and is kept out of git) for ``--steps`` more steps,
on a copy, ``--repeat`` times. The run's own scene (its active region as it was run) is kept.

*cavity*: ``graded_gel.cavity_run``'s pressurised cavity (wall displaced by u₀ at a, held at the
exact field beyond b) with the active region on: the particles beyond R_act = factor·a (rounded
out to the shell) are held at zero displacement. The wall's radial force against the same
cavity without the region, and u(r) between 1.5a and 0.85 R_act against the Lamé field of a
cavity in a rigid shell at R_act.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "gel_active.json"


def _record(part, data):
    d = json.loads(OUT.read_text()) if OUT.exists() else {}
    d[part] = {"command": "python benchmarks/gel_active.py " + " ".join(sys.argv[1:]),
               "device": f"cpu ({platform.machine()}, {os.cpu_count()} cores), Warp's CPU device",
               "date": time.strftime("%Y-%m-%d"), **data}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(d, indent=1, default=float))
    print(f"wrote {OUT.relative_to(HERE.parent)}")


def _run_g2(pythonpath, sets, tag):
    env = dict(os.environ, PYTHONPATH=pythonpath)
    out = f"/tmp/gel_active_{tag}.h5"
    cmd = [sys.executable, "-m", "warpfilm", "run", "g2", "--device", "cpu", "--duration", "36", "--out", out,
           "--overwrite", "--quiet"] + [a for s in sets for a in ("--set", s)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd="/tmp", capture_output=True, text=True)
    wall = time.perf_counter() - t0
    m = re.search(r"after (\d+) steps; ([0-9.]+) s stepping", r.stdout + r.stderr)
    if r.returncode != 0 or m is None:
        raise RuntimeError(f"{tag}: {' '.join(cmd)} failed: {(r.stdout + r.stderr)[-800:]}")
    steps, stepping = int(m.group(1)), float(m.group(2))
    return {"tag": tag, "sets": sets, "steps": steps, "stepping_s": stepping, "ms_per_step": 1e3 * stepping / steps,
            "wall_s": wall}


def cmd_steps(a):
    here = str(HERE.parent)
    rows = []
    for rep in range(a.repeat):
        if a.base:
            rows.append(_run_g2(a.base, [], f"base{rep}"))
            print(rows[-1])
        rows.append(_run_g2("", [], f"new{rep}"))  # the scene as shipped (active region on)
        print(rows[-1])
    print(f"{'run':>8s} {'steps':>6s} {'stepping s':>11s} {'ms/step':>9s}")
    for r in rows:
        print(f"{r['tag']:>8s} {r['steps']:6d} {r['stepping_s']:11.1f} {r['ms_per_step']:9.1f}")
    _record("steps", {"rows": rows, "checkout": here, "base": a.base,
                      "note": "the 2-core machine was shared (other processes running): alternated runs"})


def cmd_late(a):
    import shutil

    import h5py

    with h5py.File(a.checkpoint, "r") as f:
        t, step = float(f["frames/time"][-1]), int(f["frames/step"][-1])
        count = int(f["frames/count"][-1])
        dt = float(f.attrs["time_step"])
    rows = []
    for rep in range(a.repeat):
        tmp = f"/tmp/gel_active_late{rep}.h5"
        shutil.copyfile(a.checkpoint, tmp)
        cmd = [sys.executable, "-m", "warpfilm", "resume", tmp, "--device", "cpu", "--quiet",
               "--duration", repr(t + a.steps * dt + 1e-6 * dt)]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd="/tmp", capture_output=True, text=True)
        wall = time.perf_counter() - t0
        m = re.search(r"after (\d+) steps; ([0-9.]+) s stepping", r.stdout + r.stderr)
        if r.returncode != 0 or m is None:
            raise RuntimeError(f"{' '.join(cmd)} failed: {(r.stdout + r.stderr)[-800:]}")
        steps, stepping = int(m.group(1)), float(m.group(2))
        rows.append({"rep": rep, "cells": count, "t_h": t / 3600.0, "from_step": step, "steps": steps,
                     "stepping_s": stepping, "ms_per_step": 1e3 * stepping / steps, "wall_s": wall})
        print(rows[-1])
        os.remove(tmp)
    print(f"{'rep':>4s} {'cells':>6s} {'steps':>6s} {'stepping s':>11s} {'ms/step':>9s}")
    for r in rows:
        print(f"{r['rep']:4d} {r['cells']:6d} {r['steps']:6d} {r['stepping_s']:11.1f} {r['ms_per_step']:9.1f}")
    _record("late", {"rows": rows, "checkpoint": os.path.basename(a.checkpoint)})


def _lens_radius(params, effects, t):
    """The biofilm's radius the growth law gives at time t (``fine_radius`` less its margin)."""
    from warpfilm.grading import fine_radius

    c, gp = params.cell, params.gel
    margin = c.division_length + 2.0 * (c.radius + gp.particle_radius) + 3.0 * gp.spacing
    settings = {"duration": max(t, 1.0), "stop_count": 0}
    return fine_radius(params.replace(gel=gp.replace(fine_radius=0.0)), effects, 1, settings) - margin


def cmd_project(a):
    import warp as wp

    from warpfilm.runner import build
    from warpfilm.scene import load_scene

    rows = []
    sc = load_scene("g2", ['gel.active_region="on"'])
    t0 = time.perf_counter()
    model, sim = build([sc], device="cpu")
    print(f"built g2 in {time.perf_counter() - t0:.0f} s: {sim.gel.count} particles")
    g = sim.gel
    sim.step(2)
    for every in a.every:
        c = g.active.numpy()
        c[3] = every  # gel.step_every, as the device reads it (the same as building with it)
        g.active.assign(c)
        for r_act in a.radii:
            rv = g.active_radius.numpy()
            rv[0][0] = r_act  # the device keeps the larger of it and what the one cell needs
            g.active_radius.assign(rv)
            sim.step(every)  # the counts follow
            sim.check()
            wp.synchronize()
            t0 = time.perf_counter()
            sim.step(a.steps)
            sim.check()
            wp.synchronize()
            ms = 1e3 * (time.perf_counter() - t0) / a.steps
            n, h, r = g.active_counts()
            rows.append({"every": every, "r_act": r, "active": n, "halo": h, "ms_per_step": ms})
            print(f"  every {every}: R_act {r:6.1f} um  active {n:7d}  halo {h:7d}  {ms:8.1f} ms/step")
    # projection: R_act(t) = factor × max(void, lens(t) + reach) → n_act(t) from the shell table
    sc = load_scene("g2")
    p = sc.params
    gp = p.gel
    reach = p.cell.radius + gp.particle_radius + 2.0 * gp.spacing
    dt = 0.36
    hours = np.arange(0.0, 12.0, 0.25) + 0.125
    proj = []
    for every in a.every:
        mine = [r for r in rows if r["every"] == every]
        n_meas = np.array([r["active"] for r in mine], float)
        ms_meas = np.array([r["ms_per_step"] for r in mine])
        o = np.argsort(n_meas)
        total, counts = 0.0, []
        for h in hours:
            r_act = gp.active_factor * max(gp.void_radius, _lens_radius(p, sc.effects, h * 3600.0) + reach)
            n = float(np.interp(r_act, [r["r_act"] for r in sorted(mine, key=lambda r: r["r_act"])],
                                sorted(n_meas)))
            ms = float(np.interp(n, n_meas[o], ms_meas[o]))
            counts.append((float(h), r_act, n, ms))
            total += ms * 1e-3 * 0.25 * 3600.0 / dt
        proj.append({"every": every, "projected_stepping_h": total / 3600.0, "by_time": counts})
        print(f"every {every}: projected 12 h G-II stepping on this CPU: {total / 3600.0:.2f} h "
              f"(gel only as measured with 1 cell; cells' own cost at 3000 cells adds ~3-4 ms/step)")
    _record("project", {"rows": rows, "projection": proj,
                        "note": "R_act forced up a ladder on the paper-size g2 with one cell; shared 2-core CPU"})


def cmd_cavity(a):
    sys.path.insert(0, str(HERE))
    from graded_gel import _params, cavity_run

    p = _params()
    box, rad, u0 = a.box, a.radius, a.u0
    b = 0.45 * box
    exact = lambda r: u0 * (1 / r**2 - r / b**3) / (1 / rad**2 - rad / b**3)
    out = {}
    for tag, gel in (("full", dict(grading="on", grading_ratio=1.2)),
                     ("active", dict(grading="on", grading_ratio=1.2, active_region="on", active_factor=a.factor))):
        pg = p.replace(gel=p.gel.replace(**gel))
        t0 = time.perf_counter()
        res = cavity_run(pg, box, rad, b, u0, a.steps, [], exact, fine_radius=2.0 * rad, wall_force=True)
        out[tag] = res
        print(f"{tag}: {res[2]} particles, {time.perf_counter() - t0:.0f} s")
    mid, prof_full = out["full"][0], out["full"][1][a.steps]
    prof_act = out["active"][1][a.steps]
    r_wall = out["active"][4]
    ex_b = lambda r: u0 * (1 / r**2 - r / r_wall**3) / (1 / rad**2 - rad / r_wall**3)
    f_full, f_act = out["full"][3], out["active"][3]
    x = (rad / r_wall) ** 3
    nu = 0.24
    c = 4.0 / 3.0 * 3 * (1 - 2 * nu) / (2 * (1 + nu))
    xb = (rad / b) ** 3
    lame = ((1 + c * x) / (1 - x)) / ((1 + c * xb) / (1 - xb))
    print(f"cavity a = {rad:g} um, u0 = {u0:g} um, box {box:g} um (exact field held beyond b = {b:g} um); active "
          f"region factor {a.factor:g}: held beyond {r_wall:.2f} um (whole shells)")
    print(f"wall force: full {f_full:.4g} pN, active {f_act:.4g} pN: ratio {f_act / f_full:.4f} (Lamé, rigid shell "
          f"at {r_wall:.2f} against b: {lame:.4f}); the same pressure displaces the wall by {f_full / f_act - 1:+.2%}")
    rows = []
    print(f"{'r [um]':>7s} {'full':>9s} {'active':>9s} {'Lamé(R)':>9s} {'act/Lamé':>9s} {'act/full':>9s}")
    for k, r in enumerate(mid):
        if r > 0.85 * r_wall:
            break
        e = prof_act[k] / ex_b(r) - 1
        ef = prof_act[k] / prof_full[k] - 1
        rows.append({"r": r, "full": prof_full[k], "active": prof_act[k], "lame_rigid_shell": ex_b(r), "err": e,
                     "active_over_full": ef})
        print(f"{r:7.1f} {prof_full[k]:9.5f} {prof_act[k]:9.5f} {ex_b(r):9.5f} {100 * e:+8.1f}% {100 * ef:+8.1f}%")
    _record("cavity" + (f"_{a.tag}" if a.tag else ""),
            {"box": box, "a": rad, "u0": u0, "b": b, "factor": a.factor, "held_beyond": r_wall, "steps": a.steps,
             "wall_force": {"full": f_full, "active": f_act, "ratio": f_act / f_full, "lame_ratio": lame},
             "displacement_at_equal_pressure": f_full / f_act - 1, "rows": rows,
             "particles": {"full": out["full"][2], "active": out["active"][2]},
             "active_particles": out["active"][5]})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("steps")
    s.add_argument("--base", default="", help="PYTHONPATH of the baseline package (e.g. /tmp/imp_base)")
    s.add_argument("--repeat", type=int, default=1)
    pj = sub.add_parser("project")
    pj.add_argument("--every", type=int, nargs="*", default=[1])
    pj.add_argument("--radii", type=float, nargs="*", default=[20.0, 30.0, 40.0, 55.0, 80.0, 200.0])
    pj.add_argument("--steps", type=int, default=40)
    lt = sub.add_parser("late")
    lt.add_argument("checkpoint")
    lt.add_argument("--steps", type=int, default=100)
    lt.add_argument("--repeat", type=int, default=1)
    c = sub.add_parser("cavity")
    c.add_argument("--box", type=float, default=40.0)
    c.add_argument("--radius", type=float, default=2.0)
    c.add_argument("--u0", type=float, default=0.05)
    c.add_argument("--steps", type=int, default=3000)
    c.add_argument("--factor", type=float, default=4.0)
    c.add_argument("--tag", default="")
    a = ap.parse_args(argv)
    {"steps": cmd_steps, "project": cmd_project, "cavity": cmd_cavity, "late": cmd_late}[a.cmd](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
