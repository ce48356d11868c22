"""The graded gel against the uniform one (docs/model.md §5 Decision "A graded network").

    python benchmarks/graded_gel.py modulus [--size 24]        # Y, ν, G: fine, coarse, straddling block
    python benchmarks/graded_gel.py cavity [--box 40]          # pressurised cavity u(r) vs u₀a²/r², transient
    python benchmarks/graded_gel.py cost                       # particles and memory of the paper-size scenes
    python benchmarks/graded_gel.py steptime                   # CPU time per step, paper-size G-II graded vs uniform

Each prints a table and writes benchmarks/results/graded_<what>.json (device, date, command).

*modulus*: ``gel_modulus.measure_modulus``'s loading (uniaxial along z, simple shear xz) on a
block whose graded network has its fine region (a) around the block (all fine: the uniform
network's), (b) a half ball on the block's bottom face of radius size/4 (the measured central
60 % is coarse, s from ~1.5 up), (c) a ball of radius size/5 at the block's centre (the
transition runs through the measured part); its k_r calibrated on the fine region's interior; stress volume-weighted (Σ W_i / Σ V_i, V_i = s_i³/ρ₀).

*cavity*: a spherical cavity of radius a in a ball of gel of radius b, its wall (a shell of 1 µm)
and every particle outside b held at the exact field u(r) = u₀ a² (1/r² − r/b³)/(1/a² − a/b³)
(linear elasticity, u(a) = u₀, u(b) = 0, any ν; each held particle at its own r, so a rough
boundary does not move it — held at zero beyond b, the boundary sat about half a local spacing
out: +24 % next to b in a coarse layer, in graded_cavity.json of 2026-12-18). Radial displacement binned in 1 µm shells from
1.5 a to 0.85 b after relaxation, for the uniform network and a graded one whose fine region
ends at 2a; the transient u(r, t) of both at the same times (a reflection at the transition
would show as a graded–uniform difference growing there).
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import warpfilm as wf
from warpfilm.gel import Gel, estimate_particles
from warpfilm.stress import gel_virials

HERE = Path(__file__).resolve().parent


def _record(what, rows, extra=None):
    out = HERE / "results" / f"graded_{what}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    data = {"what": what, "command": "python benchmarks/graded_gel.py " + " ".join(sys.argv[1:]),
            "device": f"cpu ({platform.machine()}), Warp's CPU device", "date": time.strftime("%Y-%m-%d"),
            "rows": rows, **(extra or {})}
    out.write_text(json.dumps(data, indent=1, default=float))
    print(f"wrote {out.relative_to(HERE.parent)}")


def _params(modulus=1e3, **gel):
    return wf.Parameters(gel=wf.GelParams(modulus=modulus, anchor_width=0.0, void_radius=0.0, **gel),
                         numerics=wf.NumericsParams(precision="float64"))


def _block_gel(p, size, centre=None, fine_radius=None):
    model = wf.Model(p, effects=["gel"], box=wf.Box((0.0, 0.0, 0.0), tuple(size)), device="cpu")
    if centre is None:
        Gel.build(model)
    else:
        Gel.build(model, void_centres=np.asarray([centre], dtype=np.float64), fine_radius=fine_radius)
    return model


def measure(p, size, axis=2, mode="uniaxial", strain=1e-3, steps=6000, centre=None, fine_radius=None):
    """Young's modulus and Poisson's ratio (uniaxial along ``axis``) or G (shear), from the
    central 60 % of the block; the stress volume-weighted."""
    model = _block_gel(p, size, centre, fine_radius)
    gel = model.gel
    x0 = gel.x_ref.numpy().astype(np.float64)
    lo, hi = x0[:, axis].min(), x0[:, axis].max()
    s = gel.hscale.numpy().astype(np.float64) if gel.graded else np.ones(gel.count)
    slab = 1.2 * np.maximum(s, 1.0)
    ends = (x0[:, axis] > hi - slab) | (x0[:, axis] < lo + slab)
    anchor = np.zeros(gel.count, dtype=np.int32)
    xr = x0.copy()
    b = (axis + 1) % 3
    if mode == "uniaxial":
        anchor[ends] = 1 << axis
        xr[:, axis] += strain * (x0[:, axis] - lo)
    else:
        anchor[ends] = 7
        xr[:, b] += strain * (x0[:, axis] - lo)
    gel.anchor.assign(anchor)
    gel.x_ref.assign(xr.astype(model.np_real))
    sim = wf.Simulation(model, capacity=2)
    sim.state.gel_x.assign(xr.astype(model.np_real))
    sim.step(steps)
    sim.check()
    x = sim.state.gel_x.numpy().astype(np.float64)
    ctr, ext = x0.mean(0), np.asarray(size, dtype=np.float64)
    inner = np.all(np.abs(x0 - ctr) < 0.3 * ext, axis=1)
    fit, *_ = np.linalg.lstsq(np.c_[x0[inner], np.ones(inner.sum())], (x - x0)[inner], rcond=None)
    grad = fit[:3].T
    eps = 0.5 * (grad + grad.T)
    w = gel_virials(sim)[inner]
    vol = s[inner] ** 3 / p.gel.number_density
    sig = w.sum(0) / vol.sum()
    out = {"particles": gel.count, "inner": int(inner.sum()), "s_inner": [float(s[inner].min()), float(s[inner].max())],
           "residual_velocity": float(np.abs(sim.state.gel_v.numpy()).max())}
    if mode == "uniaxial":
        out["young"] = float(sig[axis, axis] / eps[axis, axis])
        out["poisson"] = float(-0.5 * (eps[b, b] + eps[(axis + 2) % 3, (axis + 2) % 3]) / eps[axis, axis])
    else:
        out["shear"] = float(sig[axis, b] / (2.0 * eps[axis, b]))
    return out


def cmd_modulus(a):
    size = (a.size,) * 3
    c = 0.5 * a.size
    cases = {
        "uniform": dict(p=_params()),
        "graded, all fine": dict(p=_params(grading="on"), centre=(c, c, c), fine_radius=a.size),
        "graded, coarse (fine region below the measured part)": dict(
            p=_params(grading="on", grading_ratio=a.ratio), centre=(c, c, 0.0), fine_radius=0.25 * a.size),
        "graded, straddling (fine region in the middle)": dict(
            p=_params(grading="on", grading_ratio=a.ratio), centre=(c, c, c), fine_radius=0.2 * a.size),
    }
    if a.graded_only:  # the uniform network's values from an earlier run (its block size differs)
        cases = {k: v for k, v in cases.items() if k.startswith("graded, coarse") or k.startswith("graded, straddling")}
    if a.case:  # e.g. --case straddling: only the cases whose name holds it
        cases = {k: v for k, v in cases.items() if a.case in k}
    rows = []
    print(f"block {a.size:g}^3 um, requested Y = 1000 Pa, float64, {a.steps} steps; grading ratio {a.ratio:g}")
    print(f"{'case':44s} {'N':>7s} {'s inner':>11s} {'Y [Pa]':>8s} {'nu':>6s} {'G [Pa]':>8s} {'Y/2(1+nu)':>9s}")
    for name, kw in cases.items():
        u = measure(kw["p"], size, steps=a.steps, centre=kw.get("centre"), fine_radius=kw.get("fine_radius"))
        g = measure(kw["p"], size, mode="shear", steps=a.steps, centre=kw.get("centre"),
                    fine_radius=kw.get("fine_radius"))
        row = {"case": name, **u, "shear": g["shear"], "isotropic_shear": u["young"] / (2 * (1 + u["poisson"]))}
        rows.append(row)
        print(f"{name:44s} {u['particles']:7d} {u['s_inner'][0]:5.2f}-{u['s_inner'][1]:<5.2f} {u['young']:8.1f} "
              f"{u['poisson']:6.3f} {g['shear']:8.1f} {row['isotropic_shear']:9.1f}")
    ref = rows[0] if not a.graded_only else json.loads((HERE / "results" / "graded_modulus.json").read_text())["rows"][0]
    for r in rows[0 if a.graded_only else 1:]:
        r["young_vs_uniform"] = r["young"] / ref["young"] - 1
        r["shear_vs_uniform"] = r["shear"] / ref["shear"] - 1
        r["poisson_vs_uniform"] = r["poisson"] - ref["poisson"]
        print(f"  {r['case']}: Y {100 * r['young_vs_uniform']:+.1f} %, G {100 * r['shear_vs_uniform']:+.1f} %, "
              f"nu {r['poisson_vs_uniform']:+.3f} against the uniform network")
    _record("modulus" + (f"_{a.tag}" if a.tag else ""), rows, {"size": a.size, "steps": a.steps, "ratio": a.ratio,
                                                          "reference": ref["case"] + " (graded_modulus.json)"})


def cavity_run(p, box, a, b, u0, steps, snaps, exact, fine_radius=None, wall_force=False):
    """(shell mids, {step: u(r)}, particles); with ``wall_force`` also the wall's radial force
    [pN] after the last step, the radius beyond which an active region (``gel.active_region``)
    holds the gel (inf without one) and its active particles (benchmarks/gel_active.py)."""
    half = 0.5 * box
    c = np.array([half, half, half])
    model = wf.Model(p.replace(gel=p.gel.replace(void_radius=a)), effects=["gel"],
                     box=wf.Box((0.0, 0.0, 0.0), (box, box, box)), device="cpu")
    Gel.build(model, void_centres=np.asarray([c]), fine_radius=fine_radius)
    gel = model.gel
    x0 = gel.x_ref.numpy().astype(np.float64)
    d = x0 - c
    r = np.linalg.norm(d, axis=1)
    wall = r < a + 1.0
    outside = r > b
    anchor = np.zeros(gel.count, dtype=np.int32)
    anchor[wall | outside] = 7
    xr = x0.copy()
    # the wall shell and every anchored particle beyond b follow the exact field (a Dirichlet
    # condition at each anchored particle's own position): the solution then holds between
    # them whatever the boundary's roughness. (Anchoring those beyond b at zero displacement put
    # the effective boundary about half a local spacing beyond b: +24 % near b in the graded
    # network, whose spacing there is ~3.5 µm, exactly the exact field's change for b → b + 1.75 µm.)
    held = wall | outside
    xr[held] += (exact(r[held]) / r[held])[:, None] * d[held]
    gel.anchor.assign(anchor)
    gel.x_ref.assign(xr.astype(model.np_real))
    sim = wf.Simulation(model, capacity=2)
    edges = np.arange(np.ceil(1.5 * a), np.floor(0.85 * b) + 1e-9, 1.0)
    mid = 0.5 * (edges[1:] + edges[:-1])
    sel = ~(wall | outside)
    idx = np.digitize(r[sel], edges) - 1

    def profile():
        x = sim.state.gel_x.numpy().astype(np.float64)
        ur = np.sum((x - x0)[sel] * (d[sel] / r[sel, None]), axis=1)
        return np.array([ur[idx == k].mean() if np.any(idx == k) else np.nan for k in range(len(mid))])

    out, done = {}, 0
    for t in sorted(set(snaps) | {steps}):
        sim.step(t - done)
        done = t
        out[t] = profile()
    if not wall_force:
        return mid, out, gel.count
    sim.solver.eval_forces(sim.state)
    f = sim.solver.acc.gel_f.numpy().astype(np.float64)
    force = float(-np.sum(np.sum(f[wall] * (d[wall] / r[wall, None]), axis=1)))
    held, n_act = np.inf, gel.count
    if gel.active_region is not None:
        n_act = gel.active_counts()[0]
        held = float((gel.active.numpy()[2] + 1) * gel.shell_width)
    return mid, out, gel.count, force, held, n_act


def cmd_cavity(a):
    p = _params()
    box, rad, b, u0 = a.box, a.radius, 0.45 * a.box, a.u0
    snaps = [a.steps // 16, a.steps // 8, a.steps // 4, a.steps // 2]
    exact = lambda r: u0 * (1 / r**2 - r / b**3) / (1 / rad**2 - rad / b**3)
    t0 = time.perf_counter()
    if a.graded_only:  # the analytic field stands in for the uniform network (measured to ±3 % at box 40)
        mid, _, _ = cavity_run(p.replace(gel=p.gel.replace(grading="on", grading_ratio=a.ratio)), box, rad, b, u0,
                               1, [], exact, fine_radius=2.0 * rad)
        uni = {t: exact(mid) for t in [*snaps, a.steps]}
        nu_ = 0
    else:
        mid, uni, nu_ = cavity_run(p, box, rad, b, u0, a.steps, snaps, exact)
    t_uni = time.perf_counter() - t0
    t0 = time.perf_counter()
    pg = p.replace(gel=p.gel.replace(grading="on", grading_ratio=a.ratio))
    _, gra, ng = cavity_run(pg, box, rad, b, u0, a.steps, snaps, exact, fine_radius=2.0 * rad)
    t_gra = time.perf_counter() - t0
    ue = exact(mid)
    print(f"cavity a = {rad:g} um in a ball of b = {b:g} um (box {box:g} um), wall displaced by {u0:g} um; "
          f"{a.steps} steps; uniform {nu_} particles ({t_uni:.0f} s), graded {ng} ({t_gra:.0f} s, fine region 2a, "
          f"ratio {a.ratio:g})")
    print(f"{'r [um]':>7s} {'exact':>9s} {'uniform':>9s} {'graded':>9s} {'uni err':>8s} {'gra err':>8s}")
    end = a.steps
    rows = []
    for k, r in enumerate(mid):
        eu, eg = uni[end][k] / ue[k] - 1, gra[end][k] / ue[k] - 1
        rows.append({"r": r, "exact": ue[k], "uniform": uni[end][k], "graded": gra[end][k], "uniform_err": eu,
                     "graded_err": eg})
        print(f"{r:7.1f} {ue[k]:9.5f} {uni[end][k]:9.5f} {gra[end][k]:9.5f} {100 * eu:+7.1f}% {100 * eg:+7.1f}%")
    trans = []
    for t in snaps:
        diff = (gra[t] - uni[t]) / u0
        trans.append({"step": t, "max_graded_minus_uniform_over_u0": float(np.nanmax(np.abs(diff))),
                      "at_r": float(mid[int(np.nanargmax(np.abs(diff)))])})
        print(f"  transient, step {t:6d}: max |u_graded − u_uniform| / u0 = {trans[-1]['max_graded_minus_uniform_over_u0']:.4f} "
              f"at r = {trans[-1]['at_r']:.1f} um")
    _record("cavity" + (f"_{a.tag}" if a.tag else ""), rows, {"box": box, "a": rad, "b": b, "u0": u0, "steps": a.steps, "ratio": a.ratio,
                             "particles": {"uniform": nu_, "graded": ng}, "wall_s": {"uniform": t_uni, "graded": t_gra},
                             "transient": trans})


def cmd_cost(a):
    from warpfilm.runner import scene_region
    from warpfilm.scene import load_scene

    rows = []
    print(f"{'scene':22s} {'uniform':>10s} {'graded':>10s} {'ratio':>6s} {'R_f [um]':>8s} {'uni GB':>7s} {'gra GB':>7s}")
    for name in ("g1", "g2", "lateral-compression", "patterned-gel"):
        sc = load_scene(name, ['gel.grading="on"'])
        model = wf.Model(sc.params, sc.effects, sc.box)
        region = scene_region(sc)
        nu_, ng = estimate_particles(model), estimate_particles(model, region)
        rows.append({"scene": name, "uniform": nu_, "graded": ng, "ratio": nu_ / ng, "fine_radius": region.radius,
                     "uniform_GB": nu_ * 572 / 1e9, "graded_GB": ng * 576 / 1e9})
        print(f"{name:22s} {nu_:10.3g} {ng:10.3g} {nu_ / ng:6.1f} {region.radius:8.1f} {nu_ * 572 / 1e9:7.2f} "
              f"{ng * 576 / 1e9:7.2f}")
    _record("cost", rows)


def _built(scene_sets, label):
    from warpfilm.runner import build
    from warpfilm.scene import load_scene

    sc = load_scene("g2", scene_sets)
    t0 = time.perf_counter()
    model, sim = build([sc], device="cpu")
    t_build = time.perf_counter() - t0
    sim.step(2)  # compile, first launches
    sim.check()
    print(f"  built {label}: {sim.gel.count} particles in {t_build:.0f} s", flush=True)
    return {"case": label, "sim": sim, "particles": sim.gel.count, "build_s": t_build}


def _step_time(b, steps):
    sim = b["sim"]
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    sim.check()
    dt = (time.perf_counter() - t0) / steps
    cpu = (time.process_time() - c0) / steps  # Warp's CPU kernels run on one thread: this process's own time
    return {"case": b["case"], "particles": b["particles"], "build_s": b["build_s"], "step_s": dt, "cpu_step_s": cpu,
            "particle_steps_per_s": b["particles"] / dt, "cpu_particle_steps_per_s": b["particles"] / cpu}


def cmd_steptime(a):
    """CPU time per step of the paper-size G-II, graded (the whole box) against uniform (its
    1/8 box, 100 × 100 × 60 µm, whose per-particle cost is the full box's: the uniform full box
    is 6.3·10⁶ particles, a ~20 min build here): each built once, then stepped in turn
    ``--repeat`` times (alternated in one process; wall and this process's CPU time)."""
    box8 = ["box.lo=[-50.0,-50.0,0.0]", "box.hi=[50.0,50.0,60.0]", 'gel.grading="off"', 'gel.active_region="off"',
            'gel.fine_shape="ball"']
    built = [_built(['gel.grading="on"'], "graded, paper size"), _built(box8, "uniform, 1/8 of the paper-size box")]
    rows = []
    for k in range(a.repeat):
        for b in built:
            rows.append(_step_time(b, a.steps))
            r = rows[-1]
            print(f"  {r['case']:38s} {r['particles']:9d} particles  build {r['build_s']:6.1f} s  "
                  f"{1e3 * r['step_s']:8.1f} ms/step wall, {1e3 * r['cpu_step_s']:8.1f} ms/step CPU  "
                  f"{r['cpu_particle_steps_per_s']:.3g} particle-steps per CPU-s", flush=True)
    g = [r for r in rows if r["case"].startswith("graded")]
    u = [r for r in rows if r["case"].startswith("uniform")]
    out = {}
    for key, rate in (("step_s", "particle_steps_per_s"), ("cpu_step_s", "cpu_particle_steps_per_s")):
        full_uniform = 6.26e6 / np.mean([r[rate] for r in u])
        graded = np.mean([r[key] for r in g])
        out[key] = {"uniform_full_from_rate": full_uniform, "graded": graded, "ratio": full_uniform / graded}
        print(f"paper-size G-II per step on this CPU ({'wall' if key == 'step_s' else 'CPU'} time): graded "
              f"{graded:.3f} s measured; uniform {full_uniform:.2f} s (its 1/8 box's rate × 6.26·10⁶ particles); "
              f"ratio {full_uniform / graded:.1f}")
    _record("steptime", rows, out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("modulus")
    m.add_argument("--size", type=float, default=24.0)
    m.add_argument("--steps", type=int, default=6000)
    m.add_argument("--ratio", type=float, default=1.2)
    m.add_argument("--graded-only", action="store_true", help="only the coarse and straddling blocks")
    m.add_argument("--tag", default="", help="suffix of the results file")
    m.add_argument("--case", default="", help="only the cases whose name holds this text (e.g. straddling)")
    c = sub.add_parser("cavity")
    c.add_argument("--box", type=float, default=40.0)
    c.add_argument("--radius", type=float, default=3.0)
    c.add_argument("--u0", type=float, default=0.05)
    c.add_argument("--steps", type=int, default=4000)
    c.add_argument("--ratio", type=float, default=1.2)
    c.add_argument("--graded-only", action="store_true", help="no uniform run: compare the graded one with the exact field")
    c.add_argument("--tag", default="", help="suffix of the results file")
    sub.add_parser("cost")
    t = sub.add_parser("steptime")
    t.add_argument("--steps", type=int, default=20)
    t.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    {"modulus": cmd_modulus, "cavity": cmd_cavity, "cost": cmd_cost, "steptime": cmd_steptime}[a.cmd](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
