"""Are seed replicas independent? The colony on glass, seeds 1…N, under the old noise key (which
added the step to ~64·seed before hashing: seed s + 1 drew seed s's noise ~64 steps later) and the
new one (docs/model.md §8), with the growth rates drawn (γ's cv 0.2, the model) and with identical
cells (cv 0: the noise alone makes replicas differ, so a shared noise history shows undiluted).

Per (key, cv): the seeds' spread (sample std) of the count, S, vertical fraction, radius and the
colony's in-plane orientation at the end, and the mean over consecutive seed pairs of the
difference of those orientations (0 for copies, ~45° for independent axes).

    python benchmarks/seed_independence.py --old BASE [--seeds 8] [--duration 21600]

BASE is a folder laid out as the package (warpfilm/ with kernels/ and scenarios/ inside, as
benchmarks/gpu_session.sh's ``pkg`` makes) of the code with the old key, e.g. from
``git worktree add /tmp/oldkey 1a86f27``. Prints a table, writes
benchmarks/results/seed_independence.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_one(pythonpath: str | None, seed: int, cv: float, duration: float, out: Path) -> float:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    cmd = [sys.executable, "-m", "warpfilm", "run", "colony", "--device", "cpu", "--quiet", "--overwrite",
           "--out", str(out), "--duration", str(duration), "--set", f"dynamics.seed={seed}",
           "--set", f"cell.growth_rate_cv={cv}", "--set", "run.stop_count=100000"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=tempfile.gettempdir(), env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"run failed ({' '.join(cmd)}):\n{r.stderr}")
    return time.perf_counter() - t0


def observe(path: Path) -> dict:
    import warpfilm as wf
    from warpfilm.analysis import Nematic, Shape

    run = wf.open_run(path)
    fr = run.frames[-1]
    c = fr.cells
    n = c["director"]
    q = np.einsum("ni,nj->ij", n[:, :2], n[:, :2]) / len(n) - 0.5 * np.eye(2)
    w, v = np.linalg.eigh(q)
    axis = v[:, -1]
    theta = float(np.degrees(np.arctan2(axis[1], axis[0])) % 180.0)
    sh = Shape(on_substrate=True).compute(fr)
    row = {"time_h": fr.time / 3600.0, "count": len(c["length"]), "S": float(Nematic(on_substrate=True).compute(fr).order),
           "vertical_fraction": float(sh.vertical_fraction), "radius_um": float(sh.radius), "orientation_deg": theta}
    run.close()
    return row


def axis_diff(a, b):
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="package-layout folder of the code with the old key")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--duration", type=float, default=21600.0, help="simulated time [s] (default 6 h)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/seed_independence.json"))
    a = ap.parse_args(argv)
    keys = {"old": str(Path(a.old).resolve()), "new": None}
    res = {"machine": platform.processor() or platform.machine(), "node": platform.node(),
           "date": time.strftime("%Y-%m-%d"), "duration_s": a.duration, "seeds": list(range(1, a.seeds + 1)),
           "command": "python benchmarks/seed_independence.py " + " ".join(argv or sys.argv[1:]), "rows": []}
    tmp = Path(tempfile.mkdtemp(prefix="seedind_"))
    for cv in (0.2, 0.0):
        for seed in res["seeds"]:
            for key, pp in keys.items():  # old and new alternate
                f = tmp / f"{key}_{cv}_{seed}.h5"
                wall = run_one(pp, seed, cv, a.duration, f)
                row = {"key": key, "cv": cv, "seed": seed, "wall_s": wall, **observe(f)}
                res["rows"].append(row)
                print(f"  {key} cv={cv} seed={seed}: {row['count']} cells, S={row['S']:.3f}, "
                      f"orientation {row['orientation_deg']:.1f} deg ({wall:.1f} s)", flush=True)
    summary = []
    for cv in (0.2, 0.0):
        for key in keys:
            rows = [r for r in res["rows"] if r["key"] == key and r["cv"] == cv]
            rows.sort(key=lambda r: r["seed"])
            s = {"key": key, "cv": cv}
            for obs in ("count", "S", "vertical_fraction", "radius_um"):
                s[f"std_{obs}"] = float(np.std([r[obs] for r in rows], ddof=1))
            s["pair_orientation_diff_deg"] = float(np.mean([axis_diff(r1["orientation_deg"], r2["orientation_deg"])
                                                            for r1, r2 in zip(rows, rows[1:])]))
            summary.append(s)
    res["summary"] = summary
    Path(a.out).write_text(json.dumps(res, indent=1))
    hdr = f"{'key':>4} {'cv':>4} {'sd count':>9} {'sd S':>7} {'sd vert':>8} {'sd radius':>10} {'pair d(orient)':>15}"
    print(hdr)
    for s in summary:
        print(f"{s['key']:>4} {s['cv']:>4} {s['std_count']:9.2f} {s['std_S']:7.3f} {s['std_vertical_fraction']:8.3f} "
              f"{s['std_radius_um']:10.2f} {s['pair_orientation_diff_deg']:13.1f} deg")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
