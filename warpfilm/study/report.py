"""``warpfilm study-report``: each observable against each axis, mean and 95% CI."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..params import ParameterError
from .stats import mean_ci
from .table import read_table


def report(ws, out=None) -> list:
    """Figures of each observable against each axis (replica mean, 95% t interval) and
    summary.csv (mean, CI half-width, n per setting and time) into ``out`` (DIR/report)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ws = Path(ws)
    if not (ws / "results.parquet").exists():
        raise ParameterError(f"{ws}: no results.parquet; run warpfilm study {ws} first")
    tab, meta = read_table(ws)
    out = Path(out) if out else ws / "report"
    out.mkdir(parents=True, exist_ok=True)
    axes = meta["axes"]
    ok = tab["status"] == "done"
    times = sorted({round(float(t), 6) for t in tab["time_h"][ok] if np.isfinite(float(t))})
    if len(times) > 4:
        times = [times[round(k)] for k in np.linspace(0, len(times) - 1, 4)]
    tkey = np.array([round(float(t), 6) if np.isfinite(float(t)) else np.nan for t in tab["time_h"]])
    summary = []
    files = []
    xs_all = axes or ["point"]
    for col in meta["columns"]:
        fig, axs = plt.subplots(1, len(xs_all), figsize=(4.6 * len(xs_all), 3.6), squeeze=False)
        for ax, xa in zip(axs[0], xs_all):
            others = [a for a in axes if a != xa]
            groups = {}
            for i in np.flatnonzero(ok):
                if tkey[i] not in times:
                    continue
                key = (tuple(tab[a][i] for a in others), tkey[i])
                groups.setdefault(key, {}).setdefault(tab[xa][i], []).append(float(tab[col][i]))
            for (oth, t), byx in sorted(groups.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
                xs = _sorted_x(byx)
                stats = [mean_ci(byx[x]) for x in xs]
                for x, (m, h, n) in zip(xs, stats):
                    if xa == xs_all[0]:
                        summary.append({**dict(zip(others, oth)), xa: x, "time_h": t, "observable": col, "mean": m,
                                        "ci95": h, "n": n})
                lab = ", ".join(f"{a}={v:g}" if isinstance(v, float) else f"{a}={v}" for a, v in zip(others, oth))
                lab = (lab + ", " if lab else "") + f"t={t:g} h"
                xp = _xplot(xs)
                m = np.array([s[0] for s in stats])
                h = np.array([s[1] for s in stats])
                ax.errorbar(xp, m, yerr=np.where(np.isfinite(h), h, 0.0), marker="o", ms=4, capsize=3, label=lab)
                if not all(isinstance(x, (int, float)) for x in xs):
                    ax.set_xticks(xp, [str(x) for x in xs])
            if xa in meta.get("log_axes", []):
                ax.set_xscale("log")
            unit = meta["units"].get(col, "")
            ax.set(xlabel=xa, ylabel=f"{col}" + (f" [{unit}]" if unit not in ("", "1") else ""))
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        fig.suptitle(f"{meta['study']}: {col}, replica mean ± 95% CI (t)", fontsize=9)
        fig.tight_layout()
        f = out / f"{col}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        files.append(f)
    import csv

    with open(out / "summary.csv", "w", newline="") as fh:
        keys = list(dict.fromkeys(k for r in summary for k in r))
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(summary)
    files.append(out / "summary.csv")
    return files


def _sorted_x(byx):
    xs = list(byx)
    try:
        return sorted(xs)
    except TypeError:
        return sorted(xs, key=str)


def _xplot(xs):
    if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs):
        return np.asarray(xs, dtype=float)
    return np.arange(len(xs), dtype=float)
