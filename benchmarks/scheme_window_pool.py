"""Pool the JSON files of benchmarks/scheme_window.py: per variant (and ambient-drag override),
over every seed that ran it, the mean ± standard error of its difference to the reference.

    python benchmarks/scheme_window_pool.py benchmarks/results/scheme_window_*.json
"""
from __future__ import annotations

import json
import sys

import numpy as np

METRICS = ("d_vertical", "d_nz2", "d_nz2_glass", "d_nz2_upper", "wall_s")


def pool(files):
    data = {}
    for f in sorted(files):
        d = json.loads(open(f).read())
        for r in d["rows"]:
            common = tuple(x for x in r["sets"] if "ambient_viscosity" in x)
            for k, seed in enumerate(d["seeds"]):  # a (variant, seed) run twice is the same deterministic run
                data.setdefault((r["variant"], common), {}).setdefault(seed, {}).update(
                    {m: r[m][k] for m in METRICS if m in r})
    return data


def mean_se(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not len(x):
        return "        -        "
    se = np.std(x, ddof=1) / np.sqrt(len(x)) if len(x) > 1 else float("nan")
    return f"{x.mean():+.4f} ± {se:.4f}"


def main():
    data = pool(sys.argv[1:])
    print(f"{'variant':>26} {'seeds':>10} {'Δ vertical':>17} {'Δ<n_z^2>':>17} {'on glass':>17} {'upper layer':>17} "
          f"{'wall [s]':>8}")
    for (v, common), seeds in sorted(data.items()):
        ss = sorted(seeds)
        col = [[seeds[s].get(m, np.nan) for s in ss] for m in METRICS]
        label = v + (f" [{common[0].split('=')[1]}]" if common else "")
        print(f"{label:>26} {','.join(map(str, ss)):>10} " + " ".join(mean_se(c) for c in col[:4])
              + f" {np.nanmean(col[4]):8.1f}")


if __name__ == "__main__":
    main()
