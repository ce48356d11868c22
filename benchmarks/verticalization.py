"""Verticalization of colonies on glass, measured (docs/model.md §Colonies on glass).

Grows the default ``colony`` scene (glass, no gel) with several seeds to ``--cells`` cells,
sampling every ``--sample`` s of simulated time, and reports per seed:

- N at the first vertical cell (|n_z| > 0.8) and at 1% / 10% vertical cells;
- the vertical fraction and the fraction touching the glass (lowest point within 0.1 µm of
  z = 0) against N, in bins of N;
- the in-plane pressure p_∥ = −(σ_xx + σ_yy)/2 of the bottom layer (cells touching the glass,
  virial stress of docs/model.md §Stress) averaged over the 10 cells nearest to each of the
  first five verticalization events, at the sample before the event, next to the layer's
  mean p_∥ then;
- whether each event follows a division: the age of the cell that turns vertical (time since
  the sample where its id first appeared) and whether it or one of its contact neighbours
  (centre distance < L_max + 2R) was born less than ``--recent`` s before; against the share of
  all cells that young at that sample (what chance alone gives).

Prints a table, writes benchmarks/results/verticalization.json and the figure
docs/img/verticalization.png (vertical and on-glass fraction against N, mean and spread over
seeds, experimental phase boundaries N ≈ 6, 100, 200, 2000 marked).

    python benchmarks/verticalization.py [--seeds 1 2 3 4] [--cells 1000] [--device cpu]
        [--set substrate.adhesion=20 ...] [--tag NAME]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.stress import cell_stress

ROOT = Path(__file__).resolve().parent.parent
VERTICAL = 0.8
ON_GLASS = 0.1  # µm, lowest point of the surface above z = 0
PHASES = (6, 100, 200, 2000)  # experimental boundaries (Drescher et al. 2016)
BINS = np.array([1, 2, 4, 8, 16, 30, 50, 80, 120, 200, 300, 500, 800, 1200, 2000, 3000, 5000, 10**9])


def sample(sim, radius):
    s = sim.state.to_numpy()
    nz = np.abs(s["director"][:, 2])
    low = s["position"][:, 2] - 0.5 * s["length"] * nz - radius
    return s, nz, low


def scene_overrides(overrides):
    """The scene overrides among ``overrides`` (those not starting with "@")."""
    return [o for o in overrides if not o.startswith("@")]


def set_model_attributes(sim, overrides):
    """Apply the "@attribute=value" entries of ``overrides`` to ``sim.model`` (diagnostic switches
    read when the step is recorded, e.g. ``@updaters_first=false``) and rebind the integrator."""
    for o in overrides:
        if o.startswith("@"):
            k, _, v = o[1:].partition("=")
            setattr(sim.model, k, type(getattr(sim.model, k))(json.loads(v)))
            sim.solver.p = sim.solver.bind(sim.model)


def grow(seed, cells, sample_dt, device, overrides, recent):
    scene = load_scene("colony", [f"dynamics.seed={seed}", "run.stop_count=100000000", *scene_overrides(overrides)])
    model, sim = build_scene(scene, device=device)
    set_model_attributes(sim, overrides)
    p = model.params
    r = p.cell.radius
    reach = p.cell.division_length + 2 * r
    born = {}          # id -> time first seen
    was_vertical = set()
    rows, events = [], []
    prev = None
    t, t0 = 0.0, time.perf_counter()
    first_vertical = None
    while True:
        s, nz, low = sample(sim, r)
        n = s["id"].shape[0]
        for i in s["id"]:
            born.setdefault(int(i), t)
        glass = low < ON_GLASS
        rows.append({"t": t, "N": n, "vertical": float(np.mean(nz > VERTICAL)), "on_glass": float(np.mean(glass)),
                     "max_nz": float(nz.max())})
        new = [k for k in np.flatnonzero(nz > VERTICAL) if int(s["id"][k]) not in was_vertical]
        if new and first_vertical is None:
            first_vertical = n
        for k in new:
            cid = int(s["id"][k])
            was_vertical.add(cid)
            if len(events) >= 5 or prev is None:
                continue
            ps, pstress = prev
            x = s["position"][k]
            d = np.linalg.norm(s["position"] - x, axis=1)
            neigh = s["id"][(d < reach)]
            after_division = any(t - born[int(j)] <= recent for j in neigh)
            age = t - born[cid]
            # baseline: the share of all cells as young as that at this sample
            young = float(np.mean([t - born[int(j)] <= recent for j in s["id"]]))
            # bottom-layer in-plane pressure before the event, around it and over the layer
            pglass = ps["position"][:, 2] - 0.5 * ps["length"] * np.abs(ps["director"][:, 2]) - r < ON_GLASS
            ppar = -(pstress[:, 0, 0] + pstress[:, 1, 1]) / 2
            dprev = np.linalg.norm(ps["position"][:, :2] - x[:2], axis=1)
            near = np.argsort(np.where(pglass, dprev, np.inf))[:10]
            near = near[pglass[near]]
            events.append({"t_h": t / 3600, "N": n, "after_division": bool(after_division), "age_s": age,
                           "cell_newborn": bool(age <= recent), "share_newborn": young,
                           "p_par_local_Pa": float(ppar[near].mean()) if near.size else float("nan"),
                           "p_par_layer_Pa": float(ppar[pglass].mean()) if pglass.any() else float("nan")})
        if n >= cells:
            break
        prev = (s, cell_stress(sim)[0])
        sim.run(sample_dt)
        t += sample_dt
    wall = time.perf_counter() - t0
    n_at = lambda frac: next((rw["N"] for rw in rows if rw["vertical"] >= frac), None)  # noqa: E731
    return {"seed": seed, "wall_s": wall, "first_vertical_N": first_vertical, "N_1pct_vertical": n_at(0.01),
            "N_10pct_vertical": n_at(0.10), "events": events, "rows": rows,
            "min_on_glass_N_le_80": min((rw["on_glass"] for rw in rows if rw["N"] <= 80), default=float("nan")),
            "min_on_glass_N_le_100": min((rw["on_glass"] for rw in rows if rw["N"] <= 100), default=float("nan"))}


def binned(results, key):
    """Mean and min/max over seeds of ``key`` in bins of N (each seed's mean within the bin)."""
    out = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        per_seed = [np.mean([rw[key] for rw in r["rows"] if lo <= rw["N"] < hi]) for r in results
                    if any(lo <= rw["N"] < hi for rw in r["rows"])]
        if per_seed:
            out.append((int(lo), int(hi), float(np.mean(per_seed)), float(np.min(per_seed)), float(np.max(per_seed)),
                        len(per_seed)))
    return out


def figure(results, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for key, colour, label in (("vertical", "C3", "vertical fraction (|n_z| > 0.8)"),
                               ("on_glass", "C0", "fraction touching the glass")):
        for r in results:
            ax.plot([rw["N"] for rw in r["rows"]], [rw[key] for rw in r["rows"]], color=colour, alpha=0.25, lw=0.8)
        b = binned(results, key)
        xs = [np.sqrt(lo * max(lo, hi - 1)) for lo, hi, *_ in b]
        ax.plot(xs, [m for _, _, m, *_ in b], color=colour, lw=2, marker="o", ms=3, label=label + " (mean of seeds)")
    xmax = max(r["rows"][-1]["N"] for r in results) * 1.1
    for nb in PHASES:
        if nb < xmax:
            ax.axvline(nb, color="0.4", ls="--", lw=0.8)
    for x0, x1, name in ((1, 6, "line"), (6, 100, "2D layer"), (200, 2000, "3D disordered"), (2000, 1e9, "3D ordered")):
        if x0 < xmax:
            ax.text(np.sqrt(x0 * min(x1, xmax)), 1.02, name, ha="center", va="bottom", fontsize=8, color="0.3")
    ax.set_xscale("log")
    ax.set_xlim(1, xmax)
    ax.set_ylim(0, 1.08)
    ax.set_xlabel("cells N")
    ax.set_ylabel("fraction of cells")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="center left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def save(a, results):
    tag = f"_{a.tag}" if a.tag else ""
    out = ROOT / "benchmarks" / "results" / f"verticalization{tag}.json"
    cmd = " ".join([f"--seeds {' '.join(map(str, a.seeds))}", f"--cells {a.cells}", f"--device {a.device}"]
                   + [f"--set '{s}'" for s in a.set] + ([f"--tag {a.tag}"] if a.tag else []))
    out.write_text(json.dumps({"device": a.device, "overrides": a.set, "sample_s": a.sample, "date": time.strftime("%Y-%m-%d"),
                               "command": "python benchmarks/verticalization.py " + cmd,
                               "binned_vertical": binned(results, "vertical"),
                               "binned_on_glass": binned(results, "on_glass"), "runs": results}, indent=1))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--cells", type=int, default=1000)
    ap.add_argument("--sample", type=float, default=300.0, help="s of simulated time between samples")
    ap.add_argument("--recent", type=float, default=900.0, help="s: an event 'follows a division' within this")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", action="append", default=[],
                    help="scene override, as for warpfilm run; '@name=value' sets a Model attribute (diagnostics, "
                         "e.g. @updaters_first=false)")
    ap.add_argument("--tag", default="", help="suffix of the result files")
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--from-json", type=Path, help="print and plot the results of an earlier run (e.g. a GPU one)")
    a = ap.parse_args()
    if a.from_json:
        old = json.loads(a.from_json.read_text())
        results, a.device, a.set = old["runs"], old["device"], old["overrides"]
        a.seeds = [r["seed"] for r in results]
        a.tag = a.tag or a.from_json.stem.removeprefix("verticalization").lstrip("_")
        out = a.from_json
    else:
        results = []
        for sd in a.seeds:  # the file is rewritten after each seed: a stopped run keeps what it has
            results.append(grow(sd, a.cells, a.sample, a.device, a.set, a.recent))
            out = save(a, results)
    print(f"colony on glass, {a.device}, overrides {a.set or 'none'}; seeds {a.seeds}")
    print(f"{'seed':>4} {'N first vert':>12} {'N 1% vert':>9} {'N 10% vert':>10} {'min on-glass N<=80':>18} "
          f"{'N<=100':>7} {'wall s':>7}")
    for r in results:
        print(f"{r['seed']:4d} {r['first_vertical_N']!s:>12} {r['N_1pct_vertical']!s:>9} {r['N_10pct_vertical']!s:>10} "
              f"{r['min_on_glass_N_le_80']:18.3f} {r['min_on_glass_N_le_100']:7.3f} {r['wall_s']:7.1f}")
    print("\nfirst verticalization events (bottom-layer in-plane pressure p_par before the event):")
    print(f"{'seed':>4} {'t [h]':>6} {'N':>5} {'age [min]':>9} {'newborn':>7} {'share nb':>8} {'nb near':>7} "
          f"{'p_par local [Pa]':>16} {'p_par layer [Pa]':>16}")
    ev = [e for r in results for e in r["events"]]
    for r in results:
        for e in r["events"]:
            print(f"{r['seed']:4d} {e['t_h']:6.2f} {e['N']:5d} {e.get('age_s', float('nan')) / 60:9.1f} "
                  f"{e.get('cell_newborn', '-')!s:>7} {e.get('share_newborn', float('nan')):8.2f} {e['after_division']!s:>7} "
                  f"{e['p_par_local_Pa']:16.1f} {e['p_par_layer_Pa']:16.1f}")
    if ev and "cell_newborn" in ev[0]:
        print(f"events by a cell born < {a.recent:.0f} s before: {np.mean([e['cell_newborn'] for e in ev]):.2f} "
              f"(chance: {np.mean([e['share_newborn'] for e in ev]):.2f}); local / layer p_par: "
              f"{np.mean([e['p_par_local_Pa'] / e['p_par_layer_Pa'] for e in ev]):.2f}")
    print("\nagainst N (mean over seeds, [min, max] of the seeds' bin means):")
    vb, gb = binned(results, "vertical"), binned(results, "on_glass")
    print(f"{'N':>11} {'vertical':>22} {'on glass':>22}")
    for (lo, hi, m, mn, mx, k), (_, _, gm, gmn, gmx, _) in zip(vb, gb):
        print(f"{lo:5d}-{hi - 1:<5d} {m:6.3f} [{mn:5.3f}, {mx:5.3f}] {gm:6.3f} [{gmn:5.3f}, {gmx:5.3f}]  ({k} seeds)")
    if not a.no_figure:
        tag = f"_{a.tag}" if a.tag else ""
        fig = ROOT / "docs" / "img" / f"verticalization{tag}.png"
        figure(results, fig, f"colony on glass, {a.device}, {len(results)} seeds" + (f", {' '.join(a.set)}" if a.set else ""))
        print(f"\nwrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out} and {fig.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
