"""Kernel compile cost and step time of two checkouts, alternated on the same machine (issue 25:
the rooms by concern must keep the kernel modules few enough to compile fast).

    python benchmarks/cold_cache.py NEW_PKG BASE_PKG [--repeat 2] [--steps 200]

Each PKG is a folder holding an importable ``warpfilm`` (with ``warpfilm/kernels``), e.g. the
``pkg`` copies of gpu_session.sh. For each checkout, in its own process with an empty Warp kernel
cache: build and step every shipped CPU-size scene twice a check interval (every kernel module a
run uses is compiled), timed, and the number of compiled modules; then, with the cache warm, the
time per step of the colony (256 cells) and of g2-small. The two checkouts alternate
``--repeat`` times. Writes benchmarks/results/cold_cache.json.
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

HERE = Path(__file__).resolve().parent
SCENES = ("colony", "g2-small", "g1-small", "lateral-compression-small", "patterned-gel-small")

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import warpfilm
from warpfilm.scene import load_scene
try:
    from warpfilm.runner import build_scene
except ImportError:
    from warpfilm.simulation import build_scene
mode, steps = sys.argv[1], int(sys.argv[2])
out = {"import_s": time.perf_counter() - t0}
if mode == "cold":
    for name in %r:
        t = time.perf_counter()
        m, s = build_scene(load_scene(name), device="cpu")
        s.step(2 * m.params.numerics.check_interval)
        out[name] = time.perf_counter() - t
else:
    for name, sets in (("colony", ["run.stop_count=256"]), ("g2-small", [])):
        m, s = build_scene(load_scene(name, sets), device="cpu")
        if name == "colony":  # grow to 256 cells first (untimed)
            while s.count < 256:
                s.step(m.params.numerics.check_interval)
        s.step(2 * m.params.numerics.check_interval)
        t = time.perf_counter()
        s.step(steps)
        s.check()
        out[name + "_ms_per_step"] = 1e3 * (time.perf_counter() - t) / steps
print(json.dumps(out))
""" % (SCENES,)


def run(pkg: Path, mode: str, steps: int, cache: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pkg), WARP_CACHE_PATH=cache)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _CHILD, mode, str(steps)], env=env, capture_output=True, text=True,
                       cwd=tempfile.gettempdir())
    if r.returncode:
        raise RuntimeError(r.stderr[-2000:])
    res = json.loads(r.stdout.strip().splitlines()[-1])
    res["process_s"] = time.perf_counter() - t
    if mode == "cold":
        res["modules"] = sum(1 for p in Path(cache).rglob("*") if p.is_dir() and p.name.startswith("wp_"))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("new", type=Path)
    ap.add_argument("base", type=Path)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--steps", type=int, default=200)
    a = ap.parse_args(argv)
    rows = []
    for k in range(a.repeat):
        for tag, pkg in (("new", a.new), ("base", a.base)):
            with tempfile.TemporaryDirectory() as cache:
                cold = run(pkg, "cold", a.steps, cache)
                warm = run(pkg, "warm", a.steps, cache)
            rows.append({"checkout": tag, "repeat": k, "cold": cold, "warm": warm})
            print(f"{tag:5s} #{k}: cold {cold['process_s']:6.1f} s ({cold['modules']} modules; "
                  + ", ".join(f"{n} {cold[n]:.1f}" for n in SCENES)
                  + f")  warm colony {warm['colony_ms_per_step']:.2f} ms/step, g2-small {warm['g2-small_ms_per_step']:.1f} ms/step",
                  flush=True)
    out = HERE / "results" / "cold_cache.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "python benchmarks/cold_cache.py " + " ".join(sys.argv[1:]),
                               "device": f"cpu ({platform.machine()}, {os.cpu_count()} cores), Warp's CPU device",
                               "date": time.strftime("%Y-%m-%d"), "rows": rows}, indent=1))
    print(f"wrote {out.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
