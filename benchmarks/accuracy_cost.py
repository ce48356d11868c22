"""Accuracy–cost study with ensembles, on the study layer (warpfilm/study.py, docs/studies.md).

Cells: the default colony on glass (with stress output) grown ``--hours`` (7 h, about 100
cells), a frame every 15 min. Knobs: time step (numerics.steps_per_doubling), mass scaling
(numerics.density, reported with its quasi-static ratio relaxation/doubling time), substrate
quadrature points, float32 vs float64, adhesion regularisation δ_reg, point vs line contact
for near-parallel cells. Gel: a 16 × 16 × 8 µm³ G-II block grown ``--gel-hours`` (4 h), knob the
gel spacing (gel.lattice_constant). Every setting is an ensemble of ``--seeds`` (8) seeds:
one study per scene, a *variant* axis holding the settings, the seeds as replicas.

Observables at the end: count, radius and height [µm], S, mean pressure [Pa], vertical
fraction; the verticalisation onset (first frame with ≥ 5% vertical cells; runs that do not
reach it are left out of that mean, their number is reported) [h]; for the gel
count, radius, height and the mean displacement of the gel next to the void [µm].

Statistics: each setting's *error* is the difference of its ensemble mean from the
reference's, with the 95% Welch t interval of that difference (relative to the reference
mean for count, radius, height, pressure and gel displacement; absolute for S, the vertical
fraction and the onset). The *chaos floor* is the reference ensemble's spread (one standard
deviation across seeds, same units). A setting is "biased" in an observable only when the
interval excludes zero. Cost: mean stepping wall time per run [s] (runs share the machine
with the other worker, so compare settings with each other, not with single-run timings).

    python benchmarks/accuracy_cost.py [--hours 7] [--gel-hours 4] [--seeds 8] [--workers 2] [--quick]

Writes benchmarks/results/accuracy_cost.json and docs/img/accuracy_cost.png, prints a table
(``--quick``: 3 seeds, 2 h, a few settings, its JSON and figure written into the workspace
only). ``--workspace DIR`` keeps the study workspaces there (re-running
the same command then only runs what is missing); by default a fresh temporary one.
"""
import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from warpfilm.study import diff_ci, read_table, run_study

ROOT = Path(__file__).resolve().parent.parent

OBS = ("count", "radius_um", "height_um", "S", "mean_pressure_Pa", "vertical_fraction", "onset_h")
GEL_OBS = ("count", "radius_um", "height_um", "gel_displacement_um")
ONSET = 0.05  # verticalisation onset: first frame with this fraction of vertical cells
RELATIVE = {"count", "radius_um", "height_um", "mean_pressure_Pa", "gel_displacement_um"}
SHORT = {"count": "count", "radius_um": "radius", "height_um": "height", "S": "S", "mean_pressure_Pa": "pressure",
         "vertical_fraction": "vertical", "onset_h": "onset", "gel_displacement_um": "gel disp"}

# knob: [(variant label, overrides, is_default)], reference label
COLONY_KNOBS = {
    "time step": ([("dt 3.6 s", ["numerics.steps_per_doubling=1000.0"], False),
                   ("dt 1.2 s", ["numerics.steps_per_doubling=3000.0"], False),
                   ("dt 0.36 s", [], True)],
                  ("dt 0.09 s", ["numerics.steps_per_doubling=40000.0"])),
    "mass density": ([("rho 1e2", ["numerics.density=100.0"], False),
                      ("rho 1e4", ["numerics.density=10000.0"], False)],
                     ("rho 0", [])),
    "quadrature points": ([("2 points", ["substrate.quadrature_points=2"], False),
                           ("4 points", ["substrate.quadrature_points=4"], False),
                           ("8 points", [], True)],
                          ("32 points", ["substrate.quadrature_points=32"])),
    "precision": ([("float32", [], True)], ("float64", ['numerics.precision="float64"'])),
    "contact law": ([("line", ['numerics.contact_law="line"'], False)], ("point", [])),
    "adhesion regularisation": ([("reg 0.05 um", ["substrate.adhesion_regularization=0.05"], False),
                                 ("reg 0.01 um", [], True)],
                                ("reg 0.001 um", ["substrate.adhesion_regularization=0.001"])),
}
#: the Δt diagnosis (docs/numerics.md §Where the Δt error comes from): at the default Δt, the
#: noise at the diffusive intensity of the 0.09 s reference (kicks of fixed size per step: the
#: intensity amp²/Δt is 4x higher at 0.09 s, so amp x 2 at 0.36 s matches it) and the block
#: scheme's own-stiffness factor 1 instead of 2 (half the spurious drag on coherent motion)
DIAGNOSIS = ([("noise x2", ["dynamics.noise=2e-07"], False),
              ("factor 1", ["numerics.implicit_factor=1.0"], False),
              ("dt 0.36 s", [], True)],
             ("dt 0.09 s", ["numerics.steps_per_doubling=40000.0"]))
#: the globally implicit scheme (numerics.scheme = "global") against the same fine reference
GLOBAL = ([(f"global dt {dt:g} s", ['numerics.scheme="global"', f"numerics.steps_per_doubling={3600.0 / dt!r}"],
            False) for dt in (36.0, 12.0, 3.6, 1.2, 0.36)]
          + [("block dt 36 s", ["numerics.steps_per_doubling=100.0"], False),
             ("block dt 12 s", ["numerics.steps_per_doubling=300.0"], False), ("dt 0.36 s", [], True)],
          ("dt 0.09 s", ["numerics.steps_per_doubling=40000.0"]))
#: the linearisation: the contact stiffness floor k(δ_design) of the implicit blocks (default
#: δ_design = 0.3 µm, above most overlaps of a colony on glass) lowered to k(0.01 µm)
FLOOR = ([("block dt 36 s floor 0.01", ["numerics.steps_per_doubling=100.0", "numerics.design_overlap=0.01"], False),
          ("block dt 12 s floor 0.01", ["numerics.steps_per_doubling=300.0", "numerics.design_overlap=0.01"], False),
          ("global dt 36 s floor 0.01", ['numerics.scheme="global"', "numerics.steps_per_doubling=100.0",
                                          "numerics.design_overlap=0.01"], False),
          ("global dt 12 s floor 0.01", ['numerics.scheme="global"', "numerics.steps_per_doubling=300.0",
                                          "numerics.design_overlap=0.01"], False),
          ("dt 0.36 s", [], True)],
         ("dt 0.09 s", ["numerics.steps_per_doubling=40000.0"]))
EXTRA_KNOBS = {"dt diagnosis": DIAGNOSIS, "global scheme": GLOBAL, "stiffness floor": FLOOR}
GEL_KNOB = ([("a 1.4 um", ["gel.lattice_constant=1.4"], False), ("a 1.15 um", [], True)],
            ("a 0.95 um", ["gel.lattice_constant=0.95"]))
QUICK_COLONY = {"time step": ([("dt 1.2 s", ["numerics.steps_per_doubling=3000.0"], False),
                               ("dt 0.36 s", [], True)], ("dt 0.09 s", ["numerics.steps_per_doubling=40000.0"])),
                "precision": ([("float32", [], True)], ("float64", ['numerics.precision="float64"']))}
QUICK_GEL = ([("a 1.4 um", ["gel.lattice_constant=1.4"], False)], ("a 1.15 um", []))


#: the settings that are a ``numerics.preset`` (warpfilm/params.py NUMERICS_PRESETS): the table names them
PRESET_OF = {"dt 0.36 s": "default", "dt 0.09 s": "accurate", "global dt 12 s": "fast"}


def _named(label: str) -> str:
    return f"{label} (preset {PRESET_OF[label]})" if label in PRESET_OF else label


def _toml_str(s):
    return json.dumps(s)


def study_text(name, scene, sets, variants, seeds, quantities, times):
    """A study file: one variant axis over the settings, the seeds as replicas."""
    lines = [f'name = "{name}"', f'scene = "{scene}"', "set = [" + ", ".join(_toml_str(x) for x in sets) + "]",
             f"replicas = {seeds}", "", "[[axis]]", 'field = "variant"', "values = ["]
    for label, ov in variants.items():
        lines.append(f"  {{ label = {_toml_str(label)}, set = [" + ", ".join(_toml_str(x) for x in ov) + "] },")
    lines += ["]", "", "[observe]", "quantities = [" + ", ".join(f'"{q}"' for q in quantities) + "]",
              f'times = "{times}"', ""]
    return "\n".join(lines)


def variants_of(knobs):
    """The study's variants (label → overrides; every default setting is the one variant
    "default", run once and shared by the knobs) and each setting's variant label."""
    out, alias = {}, {}
    for settings, ref in knobs:
        for label, ov in [(lbl, o) for lbl, o, _ in settings] + [ref]:
            alias[label] = "default" if not ov else label
            out.setdefault(alias[label], ov)
    return out, alias


def _warm(prec=("float32", "float64"), gel=True, extra=()):
    """Load every kernel a setting uses in this worker, so no timing includes compilation."""
    import os
    import tempfile as tf

    from warpfilm.runner import start
    from warpfilm.scene import load_scene

    d = tf.mkdtemp()
    for p in prec:
        for scene, ov in (("colony", []), ("colony", ['numerics.contact_law="line"']), *extra,
                          *([("g2-small", ["box.lo=[-4.0, -4.0, 0.0]", "box.hi=[4.0, 4.0, 4.0]"])] if gel else [])):
            sc = load_scene(scene, [f'numerics.precision="{p}"', "run.frame_interval=60.0", *ov])
            start(sc, os.path.join(d, "w.h5"), device="cpu", duration=120.0, overwrite=True, progress=False,
                  stream=open(os.devnull, "w"))
    return True


def per_run(tab, variant_col="variant"):
    """{variant: {seed: {column: value at the end, onset_h}}} from a study table."""
    out = {}
    ok = tab["status"] == "done"
    for rid in sorted(set(tab["run_id"][ok])):
        sel = np.flatnonzero(tab["run_id"] == rid)
        t = np.array(tab["time_h"][sel], float)
        order = sel[np.argsort(t)]
        last = order[-1]
        row = {c: float(tab[c][last]) for c in tab if c not in ("study", "run_id", "status", "error", "device",
                                                                 variant_col) and _num(tab[c][last])}
        if "vertical_fraction" in tab:
            vf = np.array(tab["vertical_fraction"][order], float)
            tt = np.array(tab["time_h"][order], float)
            hit = np.flatnonzero(vf >= ONSET)
            row["onset_h"] = float(tt[hit[0]]) if len(hit) else float("nan")
        out.setdefault(tab[variant_col][last], {})[int(tab["seed"][last])] = row
    return out


def _num(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def compare(runs, settings, ref_label, obs, alias):
    """Rows for each setting: ensemble means, Δ ± 95% CI (relative where RELATIVE), floor, verdict."""
    ref = runs.get(alias[ref_label], {})
    rows = []
    floor = {}
    for k in obs:
        r = np.array([v[k] for v in ref.values()], float)
        r = r[np.isfinite(r)]
        m = r.mean() if len(r) else float("nan")
        sd = r.std(ddof=1) if len(r) > 1 else float("nan")
        floor[k] = sd / abs(m) if k in RELATIVE and m else sd
    for label, _, default in settings:
        if alias[label] == alias[ref_label]:
            continue
        cur = runs.get(alias[label], {})
        err, ci, means, biased, nfin = {}, {}, {}, [], {}
        for k in obs:
            a = [v[k] for v in cur.values()]
            b = [v[k] for v in ref.values()]
            nfin[k] = [int(np.isfinite(a).sum()), int(np.isfinite(b).sum())]
            d, h = diff_ci(a, b)
            mb = np.nanmean(b) if b else float("nan")
            scale = abs(mb) if k in RELATIVE and mb else 1.0
            err[k], ci[k] = d / scale, h / scale
            means[k] = float(np.nanmean(a)) if a else float("nan")
            if np.isfinite(h) and abs(d) > h:
                biased.append(k)
        wall = [v["stepping_s"] for v in cur.values()]
        rows.append({"setting": label, "default": default, "n": len(cur), "n_reference": len(ref), "means": means,
                     "error": err, "ci95": ci, "biased": biased, "n_finite": nfin,
                     "wall_s": float(np.mean(wall)) if wall else float("nan"),
                     "wall_sd_s": float(np.std(wall, ddof=1)) if len(wall) > 1 else float("nan")})
    rwall = [v["stepping_s"] for v in ref.values()]
    reference = {"setting": ref_label, "n": len(ref), "wall_s": float(np.mean(rwall)) if rwall else float("nan"),
                 "means": {k: float(np.nanmean([v[k] for v in ref.values()])) for k in obs} if ref else {}}
    return rows, floor, reference


def fmt(k, v):
    if not np.isfinite(v):
        return "nan"
    if k in RELATIVE:
        return f"{100 * v:+.1f}%"
    return f"{v:+.3f}" if k != "onset_h" else f"{v:+.2f} h"


def verdict(row):
    if not row["biased"]:
        return "no bias detected (every 95% CI holds 0)"
    return "biased: " + ", ".join(f"{SHORT[k]} {fmt(k, row['error'][k])} ± {fmt(k, row['ci95'][k]).lstrip('+')}"
                                  for k in row["biased"])


def main():
    import warnings

    warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=7.0)
    ap.add_argument("--gel-hours", type=float, default=4.0)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--workspace", default=None)
    ap.add_argument("--quick", action="store_true", help="3 seeds, 2 h colony / 1 h gel, a few settings (smoke run)")
    ap.add_argument("--from-json", default=None, metavar="JSON", help="only print the table and redraw the figure")
    ap.add_argument("--knobs", nargs="+", default=None, metavar="KNOB",
                    help=f"only these colony knobs (of {', '.join([*COLONY_KNOBS, *EXTRA_KNOBS])}), no gel; "
                         "writes benchmarks/results/accuracy_cost_scheme.json and docs/img/accuracy_cost_scheme.png")
    ap.add_argument("--tag", default=None, help="suffix of the JSON and figure names (default: '_scheme' with "
                                                "--knobs, else none), e.g. _noise for a rerun beside the old numbers")
    a = ap.parse_args()
    if a.from_json:
        res = json.loads(Path(a.from_json).read_text())
        print(markdown(res))
        if not a.quick:
            plot(res, ROOT / "docs/img/accuracy_cost.png")
        return
    if a.quick:
        a.hours, a.gel_hours, a.seeds = min(a.hours, 2.0), min(a.gel_hours, 1.0), min(a.seeds, 3)
    colony_knobs = QUICK_COLONY if a.quick else COLONY_KNOBS
    gel_knob = QUICK_GEL if a.quick else GEL_KNOB
    if a.knobs:
        every = {**COLONY_KNOBS, **EXTRA_KNOBS}
        bad = [k for k in a.knobs if k not in every]
        if bad:
            ap.error(f"--knobs: {bad} not among {list(every)}")
        colony_knobs = {k: every[k] for k in a.knobs}
        gel_knob = None
    ws = Path(a.workspace) if a.workspace else Path(tempfile.mkdtemp(prefix="accuracy-cost-"))
    ws.mkdir(parents=True, exist_ok=True)
    cvar, calias = variants_of(colony_knobs.values())
    gvar, galias = variants_of([gel_knob]) if gel_knob else ({}, {})
    hours_s, gel_s = a.hours * 3600.0, a.gel_hours * 3600.0
    (ws / "colony.toml").write_text(study_text(
        "accuracy-colony", "colony", ["run.stop_count=100000", "run.frame_interval=900.0", f"run.duration={hours_s}"],
        cvar, a.seeds, ["count", "radius", "height", "S", "pressure", "vertical_fraction"], "every_frame"))
    (ws / "gel.toml").write_text(study_text(
        "accuracy-gel", "g2-small", ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 8.0]", "run.stop_count=100000",
                                     "run.frame_interval=3600.0", f"run.duration={gel_s}"],
        gvar, a.seeds, ["count", "radius", "height", "gel_displacement"], "last"))
    from distributed import Client

    from warpfilm.study import local_cluster

    t0 = time.time()
    if a.scheduler:
        client, cluster = Client(a.scheduler), None
    else:
        cluster, _ = local_cluster(workers=a.workers, device="cpu", dashboard_address=":0")
        client = Client(cluster)
    try:
        if a.knobs:
            glob = [("colony", ['numerics.scheme="global"'])] if "global scheme" in a.knobs else []
            client.run(_warm, ("float32",), False, glob)
        else:
            client.run(_warm)
        print(f"workspace {ws}; kernels loaded on {len(client.scheduler_info()['workers'])} workers "
              f"({time.time() - t0:.0f} s)", flush=True)
        for name in ("colony", "gel") if gel_knob else ("colony",):
            run_study(ws / f"{name}.toml", ws / name, client=client, device="cpu", progress_interval=60.0)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    total = time.time() - t0
    ctab, _ = read_table(ws / "colony")
    gtab = read_table(ws / "gel")[0] if gel_knob else {"run_id": [], "status": []}
    cruns, gruns = per_run(ctab), (per_run(gtab) if gel_knob else {})
    failed = [r for r, s in zip(ctab["run_id"], ctab["status"]) if s != "done"] + \
             [r for r, s in zip(gtab["run_id"], gtab["status"]) if s != "done"]
    res = {"date": time.strftime("%Y-%m-%d"), "device": "cpu", "hours": a.hours, "gel_hours": a.gel_hours,
           "seeds": a.seeds, "workers": a.workers, "wall_total_s": total, "failed_runs": sorted(set(failed)),
           "command": "python benchmarks/accuracy_cost.py" + (" --quick" if a.quick else "")
           + (" --knobs " + " ".join(repr(k) for k in a.knobs) if a.knobs else ""), "knobs": []}
    # the code of every point (a resumed study may have run its points on different commits)
    versions = set()
    for part, tab in (("colony", ctab), ("gel", gtab)):
        for rid in tab["run_id"]:
            st = ws / part / "points" / rid / "status.json"
            if st.exists():
                versions.add(json.loads(st.read_text()).get("software") or "?")
    software = ", ".join(sorted(versions)) or "?"
    res["software"] = sorted(versions)
    print(f"\ncolony {a.hours:g} h, gel block {a.gel_hours:g} h; {a.seeds} seeds per setting; {total:.0f} s in all "
          f"({software})")
    print("error = setting mean - reference mean ± 95% CI (relative for count/radius/height/pressure/gel disp); "
          "floor = reference ensemble SD")
    for knob, (settings, (rlabel, _)) in [*colony_knobs.items(), *([("gel spacing", gel_knob)] if gel_knob else [])]:
        gel = knob == "gel spacing"
        obs = GEL_OBS if gel else OBS
        alias = galias if gel else calias
        rows, floor, ref = compare(gruns if gel else cruns, settings, rlabel, obs, alias)
        if not gel:
            for r in rows + [ref]:
                r["quasi_static_ratio"] = _ratio(cvar[alias[r["setting"]]])
        else:
            for r in rows + [ref]:
                r["gel_particles"] = _particles(ws / "gel", gtab, alias[r["setting"]])
        res["knobs"].append({"knob": knob, "reference": ref, "floor": floor, "rows": rows})
        print(f"\n{knob}: reference {rlabel} (n = {ref['n']}, {ref['wall_s']:.1f} s per run); floor "
              + ", ".join(f"{SHORT[k]} {fmt(k, v).lstrip('+')}" for k, v in floor.items()))
        print(f"  {'setting':>14} {'wall s':>7} " + " ".join(f"{SHORT[k]:>16}" for k in obs))
        for r in rows:
            cells = " ".join(f"{fmt(k, r['error'][k]) + ' ±' + fmt(k, r['ci95'][k]).lstrip('+'):>16}" for k in obs)
            print(f" {'*' if r['default'] else ' '}{r['setting']:>14} {r['wall_s']:7.1f} {cells}")
            print(f"  {'':>14} -> {verdict(r)}")
    tag = a.tag if a.tag is not None else ("_scheme" if a.knobs else "")
    out = ws / "accuracy_cost_quick.json" if a.quick else ROOT / f"benchmarks/results/accuracy_cost{tag}.json"
    out.write_text(json.dumps(res, indent=1, default=float))
    fig = ws / "accuracy_cost_quick.png" if a.quick else ROOT / f"docs/img/accuracy_cost{tag}.png"
    plot(res, fig)
    print("\n" + markdown(res))
    print(f"wrote {out} and {fig}")


def markdown(res):
    """The result as the Markdown table of docs/numerics.md (Δ ± 95% CI; bold where the CI
    excludes zero)."""
    cols = list(OBS)
    head = ("| knob | setting | wall [s] | " + " | ".join(SHORT[k] for k in cols) + " | verdict |\n"
            "|---|---|---|" + "---|" * len(cols) + "---|\n")
    lines = []
    for kn in res["knobs"]:
        gel = kn["knob"] == "gel spacing"
        obs = GEL_OBS if gel else OBS
        ref = kn["reference"]
        f = kn["floor"]
        spread = " | ".join((fmt(k, f[k]).lstrip("+") if k in f else "") for k in cols) if not gel else \
            " | ".join(("" if k not in f else fmt(k, f[k]).lstrip("+"))
                       for k in ("count", "radius_um", "height_um")) + \
            " | gel disp " + fmt("gel_displacement_um", f["gel_displacement_um"]).lstrip("+") + " | | |"
        lines.append(f"| {kn['knob']} | ref. {_named(ref['setting'])} (spread = SD) | {ref['wall_s']:.1f} | {spread} | |")
        for r in kn["rows"]:
            cells = []
            gel_cols = ("count", "radius_um", "height_um", "gel_displacement_um", None, None, None)
            for k in (gel_cols if gel else cols):
                if k is None or k not in obs:
                    cells.append("")
                    continue
                c = f"{fmt(k, r['error'][k])} ± {fmt(k, r['ci95'][k]).lstrip('+')}"
                if gel and k == "gel_displacement_um":
                    c = "gel disp " + c
                cells.append(f"**{c}**" if k in r["biased"] else c)
            v = ("biased: " + ", ".join(SHORT[k] for k in r["biased"])) if r["biased"] else "no bias detected"
            lines.append(f"| | {_named(r['setting'])}{' *' if r['default'] else ''} | {r['wall_s']:.1f} | "
                         + " | ".join(cells) + f" | {v} |")
    return head + "\n".join(lines) + "\n"


def _ratio(overrides):
    """Quasi-static ratio (relaxation time / doubling time) of a colony setting."""
    import warpfilm as wf
    from warpfilm.scene import load_scene

    sc = load_scene("colony", overrides)
    return float(wf.Model(sc.params, sc.effects, sc.box, device="cpu").stability.relaxation_ratio)


def _particles(ws, tab, label):
    import h5py

    rid = next((r for r, v, s in zip(tab["run_id"], tab["variant"], tab["status"]) if v == label and s == "done"), None)
    if rid is None:
        return -1
    with h5py.File(ws / "points" / rid / "run.h5", "r", swmr=True) as f:
        return int(f["gel/network/x_ref"].shape[0])


def plot(res, path):
    """Per knob: each observable's error ± 95% CI in units of the chaos floor, against the
    mean wall time per run; the band |error| < floor is grey, the default is starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    knobs = res["knobs"]
    ncol = 4 if len(knobs) > 3 else len(knobs)
    nrow = math.ceil(len(knobs) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.3 * nrow), squeeze=False)
    for ax in axs.flat[len(knobs):]:
        ax.axis("off")
    for ax, kn in zip(axs.flat, knobs):
        rows = kn["rows"]
        keys = list(kn["floor"])
        w = np.array([r["wall_s"] for r in rows])
        lim = 6.0
        for j, k in enumerate(keys):
            f = kn["floor"][k]
            if not (f and np.isfinite(f)):
                continue
            x = w * (1.0 + 0.025 * (j - len(keys) / 2))
            y = np.array([r["error"][k] / f for r in rows])
            e = np.array([r["ci95"][k] / f for r in rows])
            e = np.where(np.isfinite(e), e, 0.0)
            lo, hi = np.clip(y - e, -lim, lim), np.clip(y + e, -lim, lim)
            yc = np.clip(y, -lim, lim)
            h = ax.errorbar(x, yc, yerr=[yc - lo, hi - yc], fmt="o", ms=3, capsize=2, label=SHORT[k])
            out = np.abs(y) > lim
            if out.any():
                ax.plot(x[out], yc[out], "^" if y[out][0] > 0 else "v", color=h[0].get_color(), ms=6)
        ax.axhspan(-1, 1, color="0.9", zorder=0)
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_ylim(-lim * 1.05, lim * 1.05)
        ax.set_xscale("log")
        ax.set_xlim(w.min() / 1.6, w.max() * 1.6)
        if kn["knob"] == "gel spacing":
            ax.legend(fontsize=6)
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.tick_params(axis="x", which="both", labelsize=6)
        for r in rows:
            ax.annotate(r["setting"] + (" *" if r["default"] else ""), (r["wall_s"], -lim),
                        textcoords="offset points", xytext=(2, 2), fontsize=6, rotation=90)
        ax.set(xlabel="wall time per run [s]", ylabel="error / chaos floor",
               title=f"{kn['knob']} (ref {kn['reference']['setting']})")
        ax.title.set_fontsize(8)
    axs.flat[0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"accuracy vs cost, {res['seeds']} seeds per setting (CPU, colony {res['hours']:g} h, gel "
                 f"{res['gel_hours']:g} h): difference of ensemble means ± 95% CI; grey = within one SD of the "
                 "reference; clipped at ±6",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
