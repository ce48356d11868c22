"""Wall time of every CPU-size scene as shipped (`warpfilm run NAME`), with cells, gel size and
steps, and the CPU time (user + system) of the run's process, which a machine shared with other
jobs inflates much less than the wall time. Prints a table and writes
benchmarks/results/scene_times.json.

    python benchmarks/scene_times.py [--device cpu] [--scenes colony g2-small ...]
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import warpfilm as wf

ROOT = Path(__file__).resolve().parent.parent

SMALL = ["colony", "g1-small", "g2-small", "lateral-compression-small", "patterned-gel-small"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--scenes", nargs="+", default=SMALL)
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.scenes:
            out = Path(tmp) / f"{name}.h5"
            t0 = time.perf_counter()
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            r = subprocess.run([sys.executable, "-m", "warpfilm", "run", name, "--out", str(out), "--device", a.device,
                                "--quiet"], capture_output=True, text=True)
            wall = time.perf_counter() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
            if r.returncode != 0:
                raise SystemExit(r.stderr)
            with wf.open_run(out) as run:
                fr = run.frames
                g = next((f.gel for f in fr if f.gel is not None), None)
                rows.append({"scene": name, "wall_s": wall, "cpu_s": cpu, "simulated_h": fr[-1].time / 3600, "cells": fr[-1].count,
                             "steps": fr[-1].step, "gel_particles": 0 if g is None else int(g["position"].shape[0]),
                             "frames": len(fr)})
            print(f"{name:28s} {wall:7.1f} s wall {cpu:7.1f} s cpu  {rows[-1]['simulated_h']:5.2f} h  {rows[-1]['cells']:5d} cells  "
                  f"{rows[-1]['gel_particles']:7d} gel particles  {rows[-1]['steps']} steps", flush=True)
    out = ROOT / "benchmarks/results/scene_times.json"
    out.write_text(json.dumps({"device": a.device, "device_name": platform.processor() or platform.machine(),
                               "date": str(date.today()), "load_average_1min": os.getloadavg()[0],
                               "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
