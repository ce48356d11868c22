"""Sum a chain of ``warpfilm run --wall-limit`` / ``warpfilm resume --wall-limit`` calls from their
logs (gpu_session.sh speedg2): stepping seconds, steps, ms per step, simulated time and cells
at the end, finished or not.

    python benchmarks/g2_chain.py LOG [LOG ...]     (in the order of the calls)
"""
import json
import re
import sys

STOP = re.compile(r"stopped at t = ([0-9.]+) h \(step (\d+), (\d+) cells\) after ([0-9.]+) s stepping")
DONE = re.compile(r"done: (\d+) cells at t = ([0-9.]+) h after (\d+) steps; ([0-9.]+) s stepping")


def summarize(texts):
    calls, step_abs = [], 0
    for text in texts:
        m = DONE.search(text)
        if m:
            step_abs += int(m.group(3))
            calls.append({"t_h": float(m.group(2)), "cells": int(m.group(1)), "stepping_s": float(m.group(4)),
                          "step": step_abs, "finished": True})
            continue
        m = STOP.search(text)
        if m:
            step_abs = int(m.group(2))
            calls.append({"t_h": float(m.group(1)), "cells": int(m.group(3)), "stepping_s": float(m.group(4)),
                          "step": step_abs, "finished": False})
    if not calls:
        return {"calls": 0}
    tot = sum(c["stepping_s"] for c in calls)
    last = calls[-1]
    return {"calls": len(calls), "stepping_s": tot, "steps": last["step"], "ms_per_step": 1e3 * tot / max(last["step"], 1),
            "t_h": last["t_h"], "cells": last["cells"], "finished": last["finished"], "per_call": calls}


if __name__ == "__main__":
    s = summarize([open(p, errors="replace").read() for p in sys.argv[1:]])
    if not s["calls"]:
        print("chain: no stepping line found")
    else:
        print(f"chain: {s['calls']} call(s), {s['stepping_s']:.1f} s stepping in all, {s['steps']} steps, "
              f"{s['ms_per_step']:.2f} ms per step; t = {s['t_h']:.3f} h, {s['cells']} cells, "
              f"{'finished' if s['finished'] else 'not finished'}")
    print(json.dumps(s))
