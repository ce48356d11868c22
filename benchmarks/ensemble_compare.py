"""Ensemble equivalence of two ways of running the same points (issue 36): per group (an axis
value), time and observable, the difference of the ensemble means with its Welch 95% interval,
and whether the difference lies inside it; with paired seeds (same seed in both), the mean
paired difference and its t interval too.

    # two variants in one study table (e.g. the active region against every particle stepping)
    python benchmarks/ensemble_compare.py WS/results.csv --by variant --ref full --name active-gel
    # the same study run at two commits (an old table against a re-run workspace's)
    python benchmarks/ensemble_compare.py NEW.csv --old OLD.csv --by gel.modulus --name dome-lens-medium

Prints a table (one line per group, time and quantity: ref mean ± sd, difference ± half-width,
inside or OUT) and a summary (how many comparisons, how many outside: at 95% one in twenty is
expected outside by chance), and writes benchmarks/results/ensemble_<name>.json.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
QUANTITIES = ("count", "radius_um", "height_um", "aspect_ratio", "S", "vertical_fraction", "on_glass_fraction",
              "mean_pressure_Pa", "mean_tau_eq_Pa", "gel_displacement_um", "contact_angle_deg", "S_b",
              "boundary_layer_um")
# Student t, two-sided 95%, by degrees of freedom
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042}


def t95(df: float) -> float:
    if not df >= 1:
        return float("nan")
    ks = sorted(_T95)
    for k in reversed(ks):
        if df >= k:
            return _T95[k]
    return _T95[1]


def welch(a, b):
    """(mean(a) − mean(b), Welch 95% half-width); NaN half-width below 2 values each."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = a.mean() - b.mean()
    if len(a) < 2 or len(b) < 2:
        return d, float("nan")
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    if va + vb == 0.0:
        return d, 0.0
    df = (va + vb) ** 2 / (va * va / (len(a) - 1) + vb * vb / (len(b) - 1))
    return d, t95(df) * math.sqrt(va + vb)


def read(path):
    with open(path) as f:
        return [r for r in csv.DictReader(f) if r.get("status", "done") == "done"]


def _f(r, q):
    try:
        return float(r[q])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def compare(groups_new, groups_ref, quantities, times):
    """{(group, time, q): row} over the times both have."""
    out = []
    for (g, t) in sorted(set(groups_new) & set(groups_ref)):
        if times and not any(abs(t - x) < 1e-6 for x in times):
            continue
        a_rows, b_rows = groups_new[(g, t)], groups_ref[(g, t)]
        for q in quantities:
            a = np.array([_f(r, q) for r in a_rows])
            b = np.array([_f(r, q) for r in b_rows])
            a, b = a[np.isfinite(a)], b[np.isfinite(b)]
            if len(a) < 2 or len(b) < 2:
                continue
            d, hw = welch(a, b)
            row = {"group": g, "time_h": t, "quantity": q, "n_new": len(a), "n_ref": len(b),
                   "mean_new": a.mean(), "mean_ref": b.mean(), "sd_ref": b.std(ddof=1), "diff": d, "half_width": hw,
                   "inside": bool(abs(d) <= hw) if math.isfinite(hw) else None}
            sa = {r["seed"]: _f(r, q) for r in a_rows}
            sb = {r["seed"]: _f(r, q) for r in b_rows}
            common = [s for s in sa if s in sb and math.isfinite(sa[s]) and math.isfinite(sb[s])]
            if len(common) >= 2:
                pd = np.array([sa[s] - sb[s] for s in common])
                row.update(paired_n=len(common), paired_diff=pd.mean(),
                           paired_half_width=t95(len(pd) - 1) * pd.std(ddof=1) / math.sqrt(len(pd)),
                           paired_max_abs=float(np.abs(pd).max()))
            out.append(row)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("table", help="the table to test (a study's results.csv)")
    ap.add_argument("--old", help="the reference table (the same study at another commit); else --ref")
    ap.add_argument("--by", required=True, help="the axis column that groups the points (e.g. variant, gel.modulus)")
    ap.add_argument("--ref", help="with one table: the --by value of the reference (e.g. full)")
    ap.add_argument("--times", type=float, nargs="*", default=[], help="times [h] (default: every common time > 0)")
    ap.add_argument("--quantities", nargs="*", default=list(QUANTITIES))
    ap.add_argument("--name", required=True, help="names the output file benchmarks/results/ensemble_NAME.json")
    a = ap.parse_args(argv)
    new = read(a.table)
    qs = [q for q in a.quantities if new and q in new[0]]

    def grouped(rows, key=None):
        g = defaultdict(list)
        for r in rows:
            t = round(_f(r, "time_h"), 6)
            if t > 0:
                g[(key if key is not None else r[a.by], t)].append(r)
        return g
    results = {}
    if a.old:
        old = read(a.old)
        qs = [q for q in qs if old and q in old[0]]
        results["new_vs_old"] = compare(grouped(new), grouped(old), qs, a.times)
    else:
        if a.ref is None:
            ap.error("one table: name the reference group with --ref")
        ref = grouped([r for r in new if r[a.by] == a.ref], key="*")
        for v in sorted({r[a.by] for r in new} - {a.ref}):
            results[f"{v}_vs_{a.ref}"] = compare(grouped([r for r in new if r[a.by] == v], key="*"), ref, qs, a.times)
    summary = {}
    for name, rows in results.items():
        print(f"\n{name}: difference of means (new − ref), Welch 95% half-width; paired by seed where both have it")
        print(f"{'group':>10s} {'t [h]':>6s} {'quantity':>22s} {'ref mean':>10s} {'ref sd':>9s} {'diff':>10s} "
              f"{'±95%':>9s}  {'':4s} {'paired diff':>12s} {'±95%':>9s}")
        for r in rows:
            mark = {True: "in", False: "OUT", None: "n/a"}[r["inside"]]
            pair = (f"{r['paired_diff']:12.4g} {r['paired_half_width']:9.3g}" if "paired_diff" in r else "")
            print(f"{str(r['group']):>10s} {r['time_h']:6.2f} {r['quantity']:>22s} {r['mean_ref']:10.4g} "
                  f"{r['sd_ref']:9.3g} {r['diff']:10.4g} {r['half_width']:9.3g}  {mark:4s} {pair}")
        judged = [r for r in rows if r["inside"] is not None]
        outside = [f"{r['group']} {r['time_h']:g} h {r['quantity']}" for r in judged if not r["inside"]]
        summary[name] = {"comparisons": len(judged), "outside": len(outside), "outside_list": outside,
                         "expected_outside_by_chance": 0.05 * len(judged)}
        print(f"{name}: {len(judged)} comparisons, {len(outside)} outside the 95% interval "
              f"(≈ {0.05 * len(judged):.1f} expected by chance){': ' + '; '.join(outside) if outside else ''}")
    out = HERE / "results" / f"ensemble_{a.name}.json"
    out.write_text(json.dumps({"command": "python benchmarks/ensemble_compare.py " + " ".join(sys.argv[1:] if argv is None else argv),
                               "machine": f"{platform.machine()}, {os.cpu_count()} cores", "date": time.strftime("%Y-%m-%d"),
                               "summary": summary, "results": results}, indent=1, default=float))
    print(f"wrote {out.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
