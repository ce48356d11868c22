"""Accuracy–cost study: for each numerical knob, error of the observables against a fine
reference, and wall time (issue: what accuracy costs).

Cells: the default colony on glass (with stress output) grown for ``--hours`` (default 7 h,
about 100 cells), frames every 15 min. Knobs: time step (numerics.steps_per_doubling),
mass scaling (numerics.density, reported as the quasi-static ratio relaxation/doubling time),
substrate quadrature points, float32 vs float64, adhesion regularisation δ_reg, point vs line
contact for near-parallel cells (the line variant against the point law). Gel: a
16 × 16 × 8 µm³ G-II block grown for 4 h, knob the gel spacing (gel.lattice_constant).

Observables: cell count, biofilm radius and height [µm], S, mean pressure [Pa], fraction of
vertical cells, verticalisation onset (first frame with ≥ 10% vertical cells) [h]; for the gel,
cell count, radius, height and the gel displacement next to the void [µm]. Errors are relative
(|x − x_ref|/|x_ref|) except for S and the vertical fraction (absolute, both lie in [0, 1]) and
the onset (absolute, in h). Growth, noise and contacts make the colony
chaotic, so any change of a knob decorrelates the run from the reference; the same reference
run with other seeds gives the *seed floor* (the spread that no knob can go below), and each
error is reported next to it.

    python benchmarks/accuracy_cost.py [--hours 7] [--seeds 3] [--quick]

Writes benchmarks/results/accuracy_cost.json and docs/img/accuracy_cost.png.
"""
import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import warpfilm as wf  # noqa: E402
from warpfilm.analysis import Nematic, Shape, StressInvariants  # noqa: E402
from warpfilm.runner import start  # noqa: E402
from warpfilm.scene import load_scene  # noqa: E402

OBS = ("count", "radius", "height", "S", "pressure", "vertical", "onset_h")
GEL_OBS = ("count", "radius", "height", "gel_disp")


def colony_run(overrides, hours, seed, tmp):
    ov = ["run.stop_count=100000", "run.frame_interval=900.0", f"dynamics.seed={seed}", *overrides]
    scene = load_scene("colony", ov)
    out = Path(tmp) / "r.h5"
    t0 = time.perf_counter()
    start(scene, out, device="cpu", duration=hours * 3600.0, overwrite=True, progress=False, stream=open("/dev/null", "w"))
    wall = time.perf_counter() - t0
    with wf.open_run(out) as run:
        frames = run.frames
        last = frames[-1]
        sh = Shape().compute(last)
        onset = next((f.time / 3600 for f in frames if Shape().compute(f).vertical_fraction >= 0.1), float("nan"))
        obs = {"count": sh.count, "radius": sh.radius, "height": sh.height, "S": Nematic().compute(last).order,
               "pressure": float(StressInvariants().compute(last).pressure.mean()), "vertical": sh.vertical_fraction,
               "onset_h": onset}
        ratio = wf.Model(scene.params, scene.effects, scene.box, device="cpu").stability.relaxation_ratio
    return obs, wall, ratio


def gel_run(overrides, hours, seed, tmp):
    ov = ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 8.0]", "run.stop_count=100000", "run.frame_interval=3600.0",
          f"dynamics.seed={seed}", *overrides]
    scene = load_scene("g2-small", ov)
    t0 = time.perf_counter()
    model, sim = scene.build(device="cpu")
    x0 = sim.gel.x.numpy().astype(np.float64)
    sim.run(hours * 3600.0)
    wall = time.perf_counter() - t0
    x = sim.gel.x.numpy().astype(np.float64)
    near = np.linalg.norm(x0 - [0, 0, 1.0], axis=1) < 5.0
    fr = wf.analysis.as_frame({**sim.state.to_numpy(), "radius": np.full(sim.count, 0.8)})
    sh = Shape().compute(fr)
    obs = {"count": sh.count, "radius": sh.radius, "height": sh.height,
           "gel_disp": float(np.linalg.norm(x - x0, axis=1)[near].mean())}
    return obs, wall, sim.gel.count


def err(a, b, key):
    """Relative error; absolute for the bounded S and vertical fraction and for the onset [h]."""
    if key == "onset_h":
        return abs(a - b) if np.isfinite(a) and np.isfinite(b) else float("nan")
    if key in ("S", "vertical"):
        return abs(a - b)
    return abs(a - b) / max(abs(b), 1e-12)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=7.0)
    ap.add_argument("--gel-hours", type=float, default=4.0)
    ap.add_argument("--seeds", type=int, default=3, help="seeds of the reference (seed floor)")
    ap.add_argument("--quick", action="store_true", help="fewer settings (smoke run)")
    a = ap.parse_args()
    knobs = {  # name: (list of (label, overrides, is_default), reference overrides)
        "time step (steps per doubling)": (
            [("1e3 (3.6 s)", ["numerics.steps_per_doubling=1000.0"], False),
             ("3e3 (1.2 s)", ["numerics.steps_per_doubling=3000.0"], False),
             ("1e4 (0.36 s)", [], True)],
            ["numerics.steps_per_doubling=40000.0"]),
        "mass density (quasi-static ratio)": (
            [("0 (overdamped)", [], True), ("1e2", ["numerics.density=100.0"], False),
             ("1e4", ["numerics.density=10000.0"], False)],
            []),
        "substrate quadrature points": (
            [("2", ["substrate.quadrature_points=2"], False), ("4", ["substrate.quadrature_points=4"], False),
             ("8", [], True)],
            ["substrate.quadrature_points=32"]),
        "precision": ([("float32", [], True)], ['numerics.precision="float64"']),
        "contact law, near-parallel pairs": (
            [("point", [], True), ("line", ['numerics.contact_law="line"'], False)],
            []),
        "adhesion regularisation": (
            [("0.05 um", ["substrate.adhesion_regularization=0.05"], False), ("0.01 um", [], True)],
            ["substrate.adhesion_regularization=0.001"]),
    }
    if a.quick:
        knobs = {k: (v[0][-1:], v[1]) for k, v in list(knobs.items())[:2]}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # warm the kernel cache for every precision, so no wall time below includes compilation
        for prec in ("float32", "float64"):
            colony_run([f'numerics.precision="{prec}"'], 0.05, 1, tmp)
            gel_run([f'numerics.precision="{prec}"'], 0.02, 1, tmp)
        # seed floor: the default reference run with other seeds
        base, bwall, bratio = colony_run([], a.hours, 1, tmp)
        floor = {k: [] for k in OBS}
        for s in range(2, 1 + a.seeds):
            o, _, _ = colony_run([], a.hours, s, tmp)
            for k in OBS:
                floor[k].append(err(o[k], base[k], k))
        floor = {k: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan") for k, v in floor.items()}
        print(f"colony {a.hours} h on the CPU; default run: {base['count']} cells in {bwall:.1f} s")
        print("seed floor (default settings, seeds 2.. vs 1): " + ", ".join(f"{k} {v:.3g}" for k, v in floor.items()))
        for knob, (settings, ref_ov) in knobs.items():
            ref, rwall, rratio = colony_run(ref_ov, a.hours, 1, tmp) if ref_ov else (base, bwall, bratio)
            ref_label = " ".join(ref_ov) or "default"
            print(f"\n{knob}: reference {ref_label} ({rwall:.1f} s)")
            print(f"  {'setting':>16} {'wall s':>7} {'q-s ratio':>9} " + " ".join(f"{k:>9}" for k in OBS))
            for label, ov, default in settings:
                if not ov and not ref_ov:
                    o, w, r = base, bwall, bratio
                else:
                    o, w, r = colony_run(ov, a.hours, 1, tmp)
                e = {k: err(o[k], ref[k], k) for k in OBS}
                rows.append({"knob": knob, "setting": label, "default": default, "wall_s": w, "quasi_static_ratio": r,
                             "observables": o, "errors": e, "reference": ref_label, "reference_wall_s": rwall})
                mark = "*" if default else " "
                print(f" {mark}{label:>16} {w:7.1f} {r:9.2e} " + " ".join(f"{e[k]:9.3g}" for k in OBS))
        # gel spacing
        gref, gwall, gm = gel_run(["gel.lattice_constant=0.95"], a.gel_hours, 1, tmp)
        g1, _, _ = gel_run([], a.gel_hours, 1, tmp)
        g2, _, _ = gel_run([], a.gel_hours, 2, tmp)
        gel_floor = {k: err(g2[k], g1[k], k) for k in GEL_OBS}
        print(f"\ngel spacing: reference lattice constant 0.95 um ({gm} particles, {gwall:.1f} s); seed floor "
              + ", ".join(f"{k} {v:.3g}" for k, v in gel_floor.items()))
        for lc in ((1.15,) if a.quick else (1.4, 1.15)):
            o, w, m = gel_run([f"gel.lattice_constant={lc}"], a.gel_hours, 1, tmp)
            e = {k: err(o[k], gref[k], k) for k in GEL_OBS}
            rows.append({"knob": "gel spacing (lattice constant)", "setting": f"{lc} um ({m} particles)",
                         "default": lc == 1.15, "wall_s": w, "observables": o, "errors": e,
                         "reference": "gel.lattice_constant=0.95", "reference_wall_s": gwall})
            print(f" {'*' if lc == 1.15 else ' '}{lc:>6} um {m:7d} particles {w:7.1f} s " +
                  " ".join(f"{k} {e[k]:.3g}" for k in GEL_OBS))
    res = {"hours": a.hours, "gel_hours": a.gel_hours, "seed_floor": floor, "gel_seed_floor": gel_floor, "rows": rows,
           "date": time.strftime("%Y-%m-%d"), "device": "cpu",
           "note": "contact law: the line variant of MODEL.md §3 against the point law (the model's default)"}
    out = ROOT / "benchmarks/results/accuracy_cost.json"
    out.write_text(json.dumps(res, indent=1))
    plot(res, ROOT / "docs/img/accuracy_cost.png")
    print(f"\nwrote {out} and docs/img/accuracy_cost.png")


def plot(res, path):
    """Per knob: each observable's error in units of the seed floor against wall time; the
    default setting is marked, values above 1 are a bias the chaos does not explain."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    knobs = list(dict.fromkeys(r["knob"] for r in res["rows"]))
    ncol = 3
    nrow = (len(knobs) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    for ax in axs.flat[len(knobs):]:
        ax.axis("off")
    for ax, knob in zip(axs.flat, knobs):
        rows = [r for r in res["rows"] if r["knob"] == knob]
        floor = res["gel_seed_floor"] if "gel" in knob else res["seed_floor"]
        wall = [r["wall_s"] for r in rows]
        for k in rows[0]["errors"]:
            f = floor.get(k, float("nan"))
            if not (f and np.isfinite(f)):
                continue
            ax.plot(wall, [max(r["errors"][k] / f, 1e-2) if np.isfinite(r["errors"][k]) else np.nan for r in rows],
                    "o-", label=k, ms=4)
        for r in rows:
            ax.annotate(r["setting"].split(" (")[0] + (" *" if r["default"] else ""), (r["wall_s"], 1e-2),
                        textcoords="offset points", xytext=(0, 4), ha="center", fontsize=7, rotation=90)
        ax.axhline(1.0, color="grey", ls="--", lw=1)
        ax.set_yscale("log")
        ax.set_ylim(5e-3, 50)
        ax.set(xlabel="wall time per run [s]", ylabel="error / seed floor", title=knob)
        ax.title.set_fontsize(9)
    axs.flat[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"accuracy vs cost (CPU, colony {res['hours']} h; gel {res['gel_hours']} h); * = default, "
                 "dashed = seed-to-seed spread", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
