"""OPTIONAL benchmark: a colony grown from one cell to N cells by CellModeller and by warpfilm,
on this CPU, in the same run (issue 20). CellModeller is not a dependency of warpfilm.

CellModeller is not on PyPI. Install it from its source into a separate environment, with
PyOpenCL and PoCL (the portable OpenCL CPU driver) from the registry:

    python3 -m venv /tmp/cmvenv
    /tmp/cmvenv/bin/pip install numpy scipy mako pyopencl pocl-binary-distribution
    git clone https://github.com/cellmodeller/CellModeller /tmp/cellmodeller
    /tmp/cmvenv/bin/pip install --no-deps /tmp/cellmodeller      # its GUI deps (PyQt5, PyOpenGL) not needed

then

    python benchmarks/cellmodeller_baseline.py --cellmodeller-python /tmp/cmvenv/bin/python \\
        [--cells 5000] [--scheme block|global] [--time-step 0.36] [--presets default fast accurate]

CellModeller side: its ``CLBacterium`` (constraint-based contacts solved by conjugate gradients on
OpenCL, ``jitter_z=True``: a 3-D colony), the Tutorial_1a model (target volume 3.5–4 µm³ then
divide, growth rate 1), Simulator dt = 0.025 as in its ``Scripts/batch.py``, stepped until it has
N cells; timed from the first to the last step, in a subprocess of the CellModeller environment
(a second run in the same process reuses the OpenCL kernel cache: the first is reported as
``cold``, the second as ``warm``). warpfilm side: the ``colony`` scene (on glass, float32, CPU) with
``run.stop_count = N``, the given scheme and Δt; stepping wall time as ``Simulation.run`` reports
it (kernels loaded before). The two models differ (CellModeller's cells have no substrate, no
Hertz law and its own growth law): this compares the cost of growing a colony of a given size,
not the physics. Prints a table, writes benchmarks/results/cellmodeller_baseline.json.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CM_MODEL = '''
import random
from CellModeller.Regulation.ModuleRegulator import ModuleRegulator
from CellModeller.Biophysics.BacterialModels.CLBacterium import CLBacterium

def setup(sim):
    biophys = CLBacterium(sim, jitter_z=True, max_cells={cap}, printing=False)
    regul = ModuleRegulator(sim, sim.moduleName)
    sim.init(biophys, regul, None, None)
    sim.addCell(cellType=0, pos=(0, 0, 0), dir=(1, 0, 0))
    sim.pickleSteps = 10 ** 9

def init(cell):
    cell.targetVol = 3.5 + random.uniform(0.0, 0.5)
    cell.growthRate = 1.0

def update(cells):
    for (cid, cell) in cells.items():
        if cell.volume > cell.targetVol:
            cell.divideFlag = True

def divide(parent, d1, d2):
    d1.targetVol = 3.5 + random.uniform(0.0, 0.5)
    d2.targetVol = 3.5 + random.uniform(0.0, 0.5)
'''

CM_DRIVER = '''
import json, os, random, sys, time
sys.path.insert(0, sys.argv[1])
import numpy
from CellModeller.Simulator import Simulator
out = []
for rep in range(int(sys.argv[3])):
    random.seed(rep + 1); numpy.random.seed(rep + 1)
    sim = Simulator("cm_colony", 0.025, clPlatformNum=0, clDeviceNum=0, saveOutput=False)
    steps = 0
    t0 = time.perf_counter()
    while len(sim.cellStates) < int(sys.argv[2]):
        sim.step()
        steps += 1
    out.append({{"wall_s": time.perf_counter() - t0, "steps": steps, "cells": len(sim.cellStates)}})
print("RESULT " + json.dumps(out))
'''


def run_cellmodeller(python: str, cells: int, reps: int) -> list[dict]:
    d = tempfile.mkdtemp(prefix="cm-")
    Path(d, "cm_colony.py").write_text(CM_MODEL.format(cap=max(2 * cells, 10000)))
    drv = Path(d, "drive.py")
    drv.write_text(CM_DRIVER.format())
    env = dict(os.environ, PYOPENCL_CTX="0")
    p = subprocess.run([python, str(drv), d, str(cells), str(reps)], capture_output=True, text=True, env=env, cwd=d)
    line = next((ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if p.returncode != 0 or line is None:
        raise RuntimeError(f"CellModeller run failed (exit {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}")
    return json.loads(line[len("RESULT "):])


def pocl_device(python: str) -> str:
    """The OpenCL platform and device CellModeller runs on (its clPlatformNum/clDeviceNum 0)."""
    code = ("import pyopencl as cl; p = cl.get_platforms()[0]; d = p.get_devices()[0]; "
            "print(p.name, '/', p.version, '/', d.name, '/', d.max_compute_units, 'compute units')")
    r = subprocess.run([python, "-c", code], capture_output=True, text=True)
    return r.stdout.strip() or f"unknown ({r.stderr.strip()[-200:]})"


def run_warpfilm(cells: int, sets: list, reps: int) -> list[dict]:
    import warpfilm as wf  # noqa: F401
    from warpfilm.runner import build_scene
    from warpfilm.scene import load_scene

    out = []
    for rep in range(reps + 1):  # the first run loads the kernels and is not reported
        sc = load_scene("colony", [f"run.stop_count={cells}", *sets, f"dynamics.seed={rep}"])
        model, sim = build_scene(sc, device="cpu")
        st = sim.run(100 * 3600.0, stop_count=cells if rep else 2)
        row = {"wall_s": st["wall_s"], "steps": st["steps"], "cells": st["cells"], "dt_s": model.dt,
               "scheme": sc.params.numerics.scheme, "simulated_h": st["steps"] * model.dt / 3600.0}
        if sc.params.numerics.scheme == "global":
            row["solve"] = sim.solver.solve_stats()
        if rep:
            out.append(row)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cellmodeller-python", default=None, help="python of the CellModeller environment")
    ap.add_argument("--cells", type=int, default=5000)
    ap.add_argument("--scheme", default="block", choices=("block", "global"))
    ap.add_argument("--time-step", type=float, default=0.36)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--cm-reps", type=int, default=None, help="CellModeller's runs (default --reps; the first is cold)")
    ap.add_argument("--presets", nargs="+", default=None, choices=("default", "accurate", "fast"),
                    help="run warpfilm once per numerics.preset (instead of --scheme/--time-step)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/cellmodeller_baseline.json"))
    a = ap.parse_args()
    load = os.getloadavg()
    res = {"date": time.strftime("%Y-%m-%d %H:%M"), "device": "cpu", "cells": a.cells, "load_before": load,
           "command": " ".join(["python benchmarks/cellmodeller_baseline.py", *sys.argv[1:]])}
    if a.cellmodeller_python:
        res["opencl_device"] = pocl_device(a.cellmodeller_python)
        res["cellmodeller"] = run_cellmodeller(a.cellmodeller_python, a.cells, a.cm_reps or a.reps)
    else:
        print("no --cellmodeller-python: CellModeller not run (see this file's docstring to install it)")
    if a.presets:
        res["warpfilm_presets"] = {p: run_warpfilm(a.cells, [f'numerics.preset="{p}"'], a.reps) for p in a.presets}
    else:
        res["warpfilm"] = {"scheme": a.scheme, "time_step_s": a.time_step,
                           "runs": run_warpfilm(a.cells, [f'numerics.scheme="{a.scheme}"',
                                                          f"numerics.time_step={a.time_step}"], a.reps)}
    res["load_after"] = os.getloadavg()
    print(f"colony 1 -> {a.cells} cells on this CPU ({res['date']}, load {load[0]:.1f} before, "
          f"{res['load_after'][0]:.1f} after)")
    print(f"{'code':>34} {'run':>4} {'wall s':>8} {'steps':>8} {'cells':>6}")
    for i, r in enumerate(res.get("cellmodeller", [])):
        print(f"{'CellModeller (PoCL, dt 0.025)':>34} {('cold' if i == 0 else 'warm'):>4} {r['wall_s']:8.1f} "
              f"{r['steps']:8d} {r['cells']:6d}")
    runs = ({f"warpfilm preset {p}": rs for p, rs in res["warpfilm_presets"].items()} if a.presets
            else {f"warpfilm {a.scheme} dt {a.time_step:g} s": res["warpfilm"]["runs"]})
    for label, rs in runs.items():
        for i, r in enumerate(rs):
            name = f"{label} ({r['scheme']} {r['dt_s']:g} s)" if a.presets else label
            print(f"{name:>34} {i + 1:>4} {r['wall_s']:8.1f} {r['steps']:8d} {r['cells']:6d}"
                  + (f"  solve {r['solve']}" if "solve" in r else ""))
    if "opencl_device" in res:
        print(f"CellModeller's OpenCL device: {res['opencl_device']}")
    out = Path(a.out)
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
