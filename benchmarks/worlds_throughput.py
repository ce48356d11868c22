"""Aggregate throughput of B worlds in one batch against B separate processes (issue 15).

Colony worlds: one colony is grown on the device to ``--cells`` (256) cells, and every world of a
batch starts from that state (its own seed: the noise and the daughters' growth rates differ, so
the worlds diverge); the batch then steps ``--steps`` steps (after a warm-up that compiles and
captures the graphs) and the aggregate cell-steps/s is B × mean cells × steps / wall time. The
baseline: B separate processes, each stepping one such world the same way: each builds, compiles
and warms up, then waits; when all are ready they start their timed steps together, and their
aggregate rate is Σ cell-steps / (last end − first start) (processes beyond ``--max-procs`` are
not run and their rows say so). ``--scene g2-small``: gel worlds
(``g2-small`` as it starts: one cell in its void, the gel network), B = 1, 4, 16.

Memory per world: the device bytes of the batch's arrays (states, accumulators, cell lists,
gel) over B, counted from the Warp arrays the simulation holds.

    python benchmarks/worlds_throughput.py [--device cpu] [--worlds 1 4 16] [--steps 200]
    python benchmarks/worlds_throughput.py --scene g2-small --worlds 1 4 16 --device cuda:0

Prints a table and writes benchmarks/results/worlds_throughput_<scene>_<device>.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
import warp as wp

HERE = Path(__file__).resolve().parent


def _scene(name, seed):
    from warpfilm.scene import load_scene

    return load_scene(name, overrides=[f"dynamics.seed={seed}"])


def grown_colony(device, cells):
    """(positions, directors, lengths, ids) of the default colony grown to ``cells`` cells."""
    from warpfilm.runner import build_scene

    sc = _scene("colony", 1)
    _, sim = build_scene(sc, device=device)
    while sim.count < cells:
        sim.step(sim.model.params.numerics.check_interval)
    d = sim.state.to_numpy()
    return d["position"], d["director"], d["length"], d["id"]


def _intervals(obj, out, seen, depth=0):
    """(address, bytes) of every Warp array reachable from ``obj`` (attributes, lists, dicts, structs)."""
    if depth > 6 or id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, wp.array):
        if obj.ptr is not None and obj.capacity:
            out.append((int(obj.ptr), int(obj.capacity)))
        return
    if isinstance(obj, (list, tuple)):
        items = obj
    elif isinstance(obj, dict):
        items = obj.values()
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith(("warpfilm", "warp")):
        items = vars(obj).values()
    else:
        return
    for v in items:
        _intervals(v, out, seen, depth + 1)


def array_bytes(obj) -> int:
    """Device bytes held by the Warp arrays reachable from ``obj``, each byte once (views of a
    larger array, e.g. a world's part of the batch's gel, are not counted again)."""
    iv = []
    _intervals(obj, iv, set())
    tot, end = 0, -1
    for a, n in sorted(iv):
        if a + n <= end:
            continue
        tot += a + n - max(a, end)
        end = a + n
    return tot


def run_batch_bench(scene, nworlds, device, steps, start_state, barrier=None):
    """Step ``nworlds`` worlds; returns the row of the batch."""
    from warpfilm.model import Model
    from warpfilm.runner import build
    from warpfilm.simulation import Simulation

    scenes = [_scene(scene, 1 + w) for w in range(nworlds)]
    t0 = time.perf_counter()
    if start_state is None:
        model, sim = build(scenes, device=device)
    else:
        s0 = scenes[0]
        model = Model(s0.params, s0.effects, s0.box, device=device, worlds=[s.params for s in scenes])
        x, d, ln, ids = start_state
        sim = Simulation(model, capacity=4 * len(ln))  # no capacity growth in the timed steps
        for w in range(nworlds):
            sim.add_cells(x, d, ln, ids=ids, world=w)
    build = time.perf_counter() - t0
    ci = model.params.numerics.check_interval
    sim.step(2 * ci)  # compile, capture, warm
    wp.synchronize_device(model.device)
    c0 = sim.state.live_count()
    if barrier is not None:
        barrier()
    t_start = time.time()
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    t_end = time.time()
    c1 = sim.state.live_count()
    gel = model.gel.count if model.gel is not None else 0
    mem = array_bytes(sim)
    return {"worlds": nworlds, "steps": steps, "wall_s": wall, "step_ms": 1e3 * wall / steps,
            "cells_start": c0, "cells_end": c1, "gel_particles": gel, "build_s": build,
            "cell_steps_per_s": 0.5 * (c0 + c1) * steps / wall, "agent_steps_per_s": (0.5 * (c0 + c1) + gel) * steps / wall,
            "bytes_per_world": mem / nworlds, "t_start": t_start, "t_end": t_end}


def one_world(args):
    """The baseline's child: one world, one process; prints its row as JSON."""
    state = None
    if args.scene == "colony":
        state = tuple(np.load(args.state)[k] for k in ("x", "d", "ln", "ids"))
    def barrier():  # ready; wait for the parent's go
        print("READY", flush=True)
        sys.stdin.readline()

    r = run_batch_bench(args.scene, 1, args.device, args.steps, state, barrier)
    print("ROW " + json.dumps(r), flush=True)


def separate(args, nproc):
    """``nproc`` processes, one world each, timed together after all have warmed up."""
    import tempfile

    env = dict(os.environ)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--scene", args.scene, "--device", args.device,
           "--steps", str(args.steps), "--state", args.state or ""]
    t0 = time.perf_counter()
    errs = [tempfile.TemporaryFile(mode="w+") for _ in range(nproc)]
    procs = [subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=e, text=True, env=env)
             for e in errs]
    for p, e in zip(procs, errs):  # every process built, compiled and warm
        line = p.stdout.readline()
        while line and not line.startswith("READY"):
            line = p.stdout.readline()
        if not line:
            e.seek(0)
            raise RuntimeError(f"baseline process failed before its timed steps: {e.read()[-2000:]}")
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    rows = []
    for p, e in zip(procs, errs):
        out, _ = p.communicate()
        line = [ln for ln in out.splitlines() if ln.startswith("ROW ")]
        if p.returncode or not line:
            e.seek(0)
            raise RuntimeError(f"baseline process failed ({p.returncode}): {e.read()[-2000:]}")
        rows.append(json.loads(line[-1][4:]))
    total = time.perf_counter() - t0
    cs = sum(r["cell_steps_per_s"] * r["wall_s"] for r in rows)
    ag = sum(r["agent_steps_per_s"] * r["wall_s"] for r in rows)
    span = max(r["t_end"] for r in rows) - min(r["t_start"] for r in rows)
    return {"procs": nproc, "cell_steps_per_s": cs / span, "agent_steps_per_s": ag / span, "span_s": span,
            "wall_total_s": total,
            "per_process_step_ms": float(np.mean([r["step_ms"] for r in rows]))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="colony", choices=("colony", "g2-small"))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, nargs="+", default=None)
    ap.add_argument("--cells", type=int, default=256, help="colony worlds start from a colony of this many cells")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--max-procs", type=int, default=16, help="the baseline runs at most this many processes")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--state", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    wp.config.quiet = True
    if a.child:
        return one_world(a)
    worlds = a.worlds or ([1, 4, 16, 64, 256] if a.scene == "colony" else [1, 4, 16])
    state = None
    if a.scene == "colony":
        state = grown_colony(a.device, a.cells)
        a.state = str(Path("/tmp") / f"worlds_state_{os.getpid()}.npz")
        np.savez(a.state, x=state[0], d=state[1], ln=state[2], ids=state[3])
    dev = wp.get_device(a.device)
    name = dev.name if dev.is_cuda else (platform.processor() or platform.machine())
    out = Path(a.out or HERE / "results" / f"worlds_throughput_{a.scene}_{a.device.replace(':', '')}.json")
    out.parent.mkdir(parents=True, exist_ok=True)

    def write(rows, complete):  # after every B: a run cut short by a time limit keeps what it measured
        out.write_text(json.dumps({"scene": a.scene, "device": a.device, "device_name": name, "date": str(date.today()),
                                   "steps": a.steps, "cells": a.cells, "command": " ".join(sys.argv),
                                   "complete": complete, "rows": rows}, indent=1))

    key = "cell_steps_per_s" if a.scene == "colony" else "agent_steps_per_s"  # agents: cells + gel particles
    rows = []
    for b in worlds:
        r = run_batch_bench(a.scene, b, a.device, a.steps, state)
        print(f"  B = {b}: {r['step_ms']:.3f} ms/step", flush=True)
        rows.append(r)
        write(rows, False)
        if not a.no_baseline and b <= a.max_procs:
            r["separate"] = separate(a, b)
            print(f"  B = {b} separate processes: {r['separate'][key]:.3g} {key.replace('_per_s', '')}/s", flush=True)
            write(rows, False)
    what = "cell" if a.scene == "colony" else "agent"
    base = rows[0][key] if rows[0]["worlds"] == 1 else float("nan")
    print(f"\n{a.scene} worlds on {a.device} ({name}), {date.today()}, {a.steps} timed steps; "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"{'B':>5} {'step [ms]':>10} {'cells':>8} {'gel':>9} {what + '-steps/s':>14} {'x one world':>12} "
          f"{'B procs [/s]':>13} {'batch/procs':>12} {'MB/world':>9}")
    for r in rows:
        sep = r.get("separate")
        sp = f"{sep[key]:13.3g} {r[key] / sep[key]:12.2f}" if sep else f"{'not run':>13} {'':>12}"
        print(f"{r['worlds']:5d} {r['step_ms']:10.3f} {r['cells_end']:8d} {r['gel_particles']:9d} {r[key]:14.3g} "
              f"{r[key] / base:12.1f} {sp} {r['bytes_per_world'] / 1e6:9.2f}")
    write(rows, True)
    print(f"wrote {out}")
    if a.state and not a.child:
        Path(a.state).unlink(missing_ok=True)


if __name__ == "__main__":
    main()
