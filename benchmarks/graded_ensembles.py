"""Biofilms in the graded gel against the uniform one (issue 26): the graded-gel studies' table,
each observable at each frame time, the uniform ensemble's mean ± 95 % interval and each graded
variant's difference from it with its Welch 95 % interval ("inside" when the interval holds 0).
``--reference VARIANT`` compares against another variant (fast-preset-g2-small: "block 1.8 s").

    warpfilm study graded-gel-g2-small --out studies/graded-gel-g2-small --device cpu
    python benchmarks/graded_ensembles.py studies/graded-gel-g2-small [--times 6]

Writes benchmarks/results/graded_ensembles_<study><--tag>.json. Points not done are left out (and counted).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from warpfilm.study import open_workspace
from warpfilm.study.stats import diff_ci, mean_ci
from warpfilm.study.table import table_rows

HERE = Path(__file__).resolve().parent
SKIP = {"study", "point", "run_id", "replica", "seed", "variant", "status", "error", "time_h", "frame_time_h", "wall_s",
        "stepping_s", "steps", "device"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("workspace", type=Path)
    ap.add_argument("--times", type=float, nargs="*", default=None, help="frame times [h] (default: every one)")
    ap.add_argument("--reference", default="uniform", help="the variant the others are compared with (default uniform)")
    ap.add_argument("--tag", default="", help="suffix of the JSON's name (graded_ensembles_<study><tag>.json)")
    a = ap.parse_args(argv)
    ws, st = open_workspace(a.workspace)
    rows = [r for r in table_rows(a.workspace, st) if r["status"] == "done"]
    ref = a.reference
    variants = sorted({r["variant"] for r in rows}, key=lambda v: (v != ref, v))
    if ref not in variants:
        ap.error(f"--reference {ref!r}: no done point of that variant (variants: {variants})")
    done = {v: len({r["seed"] for r in rows if r["variant"] == v}) for v in variants}
    print(f"{st.name}: done seeds per variant {done} (of {len(st.seeds)})")
    cols = [c for c in rows[0] if c not in SKIP] if rows else []
    times = sorted({r["time_h"] for r in rows}) if a.times is None else a.times
    out = []
    for t in times:
        at = [r for r in rows if abs(r["time_h"] - t) < 1e-6]
        for c in cols:
            base = [r[c] for r in at if r["variant"] == ref]
            m, h, n = mean_ci(base)
            row = {"time_h": t, "observable": c, ref: [m, h, n]}
            line = f"t = {t:4.1f} h {c:24s} {ref} {m:10.4g} ± {h:<9.3g} (n={n})"
            for v in variants[1:]:
                other = [r[c] for r in at if r["variant"] == v]
                d, dh = diff_ci(other, base)
                inside = bool(np.isfinite(dh) and abs(d) <= dh)
                row[v] = {"difference": d, "half_width": dh, "n": len([x for x in other if np.isfinite(x)]),
                          "inside": inside}
                line += f"   {v}: {d:+10.4g} ± {dh:<9.3g} {'inside' if inside else ('OUTSIDE' if np.isfinite(dh) else '-')}"
            out.append(row)
            print(line)
    res = HERE / "results" / f"graded_ensembles_{st.name}{a.tag}.json"
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text(json.dumps({"study": st.name, "command": "python benchmarks/graded_ensembles.py " + " ".join(
        sys.argv[1:]), "date": time.strftime("%Y-%m-%d"), "done_seeds": done, "reference": ref, "rows": out}, indent=1, default=float))
    print(f"wrote {res.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
