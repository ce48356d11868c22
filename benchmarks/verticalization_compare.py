"""Compare the growth phases of two settings over pooled seeds (benchmarks/verticalization.py JSONs).

    python benchmarks/verticalization_compare.py --a cpu2000 block_s5to8 --b global3p6 global3p6_s5to8
        [--label-a "block 0.36 s"] [--label-b "global 3.6 s"] [--out benchmarks/results/NAME.json]

Per seed, the mean vertical fraction (|n_z| > 0.8) and on-glass fraction of the samples in each
bin of N; per setting the mean and SD over seeds; the difference b − a with its 95% Welch
interval (t quantile from the Welch–Satterthwaite degrees of freedom). Also the N of the first
vertical cell. Prints a table and writes JSON.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BINS = [(50, 80), (80, 120), (120, 200), (200, 300), (300, 500), (500, 800), (800, 1200), (1200, 2000), (2000, 3000)]


def t95(df: float) -> float:
    """Two-sided 95% Student t quantile (table, linear in 1/df between entries)."""
    tab = [(1, 12.706), (2, 4.303), (3, 3.182), (4, 2.776), (5, 2.571), (6, 2.447), (7, 2.365), (8, 2.306),
           (10, 2.228), (12, 2.179), (15, 2.131), (20, 2.086), (30, 2.042), (60, 2.000), (1e9, 1.960)]
    df = max(float(df), 1.0)
    for (d0, t0), (d1, t1) in zip(tab, tab[1:]):
        if d0 <= df <= d1:
            w = (1 / df - 1 / d0) / (1 / d1 - 1 / d0)
            return t0 + w * (t1 - t0)
    return 1.96


def per_seed(tags):
    out = []
    for tag in tags:
        d = json.loads((ROOT / "benchmarks" / "results" / f"verticalization_{tag}.json").read_text())
        for run in d["runs"]:
            rows = run["rows"]
            n = np.array([r["N"] for r in rows])
            v = np.array([r["vertical"] for r in rows])
            g = np.array([r["on_glass"] for r in rows])
            bins = {}
            for lo, hi in BINS:
                sel = (n >= lo) & (n < hi)
                if sel.any():
                    bins[f"{lo}-{hi - 1}"] = (float(v[sel].mean()), float(g[sel].mean()))
            out.append({"tag": tag, "seed": run["seed"], "first_vertical_N": run["first_vertical_N"], "bins": bins})
    return out


def welch(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if se > 0 else 1e9
    return float(b.mean() - a.mean()), float(t95(df) * se)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", nargs="+", required=True, help="tags of setting A")
    ap.add_argument("--b", nargs="+", required=True, help="tags of setting B")
    ap.add_argument("--label-a", default="A")
    ap.add_argument("--label-b", default="B")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    sa, sb = per_seed(args.a), per_seed(args.b)
    res = {"a": {"label": args.label_a, "tags": args.a, "seeds": [s["seed"] for s in sa]},
           "b": {"label": args.label_b, "tags": args.b, "seeds": [s["seed"] for s in sb]}, "rows": []}
    fa = [s["first_vertical_N"] for s in sa if s["first_vertical_N"] is not None]
    fb = [s["first_vertical_N"] for s in sb if s["first_vertical_N"] is not None]
    dfv, ifv = welch(fa, fb)
    print(f"A = {args.label_a} ({len(sa)} seeds), B = {args.label_b} ({len(sb)} seeds); mean ± SD over seeds, B − A ± 95% Welch")
    print(f"first vertical cell at N: A {np.mean(fa):.1f} ± {np.std(fa, ddof=1):.1f}, B {np.mean(fb):.1f} ± "
          f"{np.std(fb, ddof=1):.1f}, B − A {dfv:+.1f} ± {ifv:.1f}")
    res["first_vertical_N"] = {"a": fa, "b": fb, "diff": dfv, "ci95": ifv}
    print(f"{'N':>10} {'vertical A':>16} {'vertical B':>16} {'B − A':>16} {'on glass A':>12} {'on glass B':>12} {'B − A':>16}")
    for lo, hi in BINS:
        k = f"{lo}-{hi - 1}"
        va = [s["bins"][k][0] for s in sa if k in s["bins"]]
        vb = [s["bins"][k][0] for s in sb if k in s["bins"]]
        ga = [s["bins"][k][1] for s in sa if k in s["bins"]]
        gb = [s["bins"][k][1] for s in sb if k in s["bins"]]
        if len(va) < 2 or len(vb) < 2:
            continue
        dv, iv = welch(va, vb)
        dg, ig = welch(ga, gb)
        flag = " *" if abs(dv) > iv else ""
        print(f"{k:>10} {np.mean(va):8.3f} ± {np.std(va, ddof=1):.3f} {np.mean(vb):8.3f} ± {np.std(vb, ddof=1):.3f} "
              f"{dv:+8.3f} ± {iv:.3f}{flag:2} {np.mean(ga):12.3f} {np.mean(gb):12.3f} {dg:+8.3f} ± {ig:.3f}")
        res["rows"].append({"N": k, "vertical_a": va, "vertical_b": vb, "vertical_diff": dv, "vertical_ci95": iv,
                            "on_glass_a": ga, "on_glass_b": gb, "on_glass_diff": dg, "on_glass_ci95": ig})
    print("* the 95% interval of B − A excludes 0")
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
