"""Compile every kernel module the scenes use for a CUDA GPU, on a machine without one.

Runs each shipped CPU-size scene for a few steps on the CPU — as a batch of two worlds and, for
the colony, also with the global scheme and in float64 — so that every kernel module (and every
closure variant the scenes declare) is created, then compiles each module with NVRTC for the
given architecture (default sm_90, the H100/H200) without a driver: a kernel that the CUDA code
path cannot compile is found here, not on a scarce GPU machine. It does not run anything on a
GPU (numbers on a GPU: benchmarks/gpu_session.sh).

    python benchmarks/cuda_compile_check.py [--arch 90] [--scenes colony g2-small …]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import traceback
from pathlib import Path

import warp as wp

SCENES = ("colony", "g2-small", "g1-small", "lateral-compression-small", "patterned-gel-small")


def exercise(name, tmp, sets=(), worlds=2):
    """Run scene ``name`` for a few steps as ``worlds`` worlds (seeds 1, 2, …) into ``tmp``."""
    from warpfilm.runner import start
    from warpfilm.scene import load_scene

    scenes = []
    for seed in range(1, worlds + 1):
        probe = load_scene(name, [f"dynamics.seed={seed}", *sets])
        dt = probe.params.numerics.time_step or None
        if dt is None:
            from warpfilm.model import stability_estimate
            dt = stability_estimate(probe.params, probe.effects).dt
        steps = 2 * probe.params.numerics.check_interval
        scenes.append(load_scene(name, [f"dynamics.seed={seed}", f"run.duration={steps * dt}",
                                        f"run.frame_interval={steps * dt}", *sets]))
    outs = [Path(tmp) / f"{name}_{k}.h5" for k in range(worlds)]
    with open("/dev/null", "w") as quiet:
        start(scenes if worlds > 1 else scenes[0], outs if worlds > 1 else outs[0], device="cpu", overwrite=True,
              progress=False, stream=quiet)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    a = ap.parse_args()
    wp.config.quiet = True
    wp.init()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.scenes:
            exercise(name, tmp)
            print(f"ran {name} (2 worlds) on the CPU", flush=True)
        if "colony" in a.scenes:
            exercise("colony", tmp, ['numerics.scheme="global"'], worlds=1)  # one world only (refused in batches)
            exercise("colony", tmp)  # and a single run (B = 1)
            exercise("colony", tmp, ['numerics.precision="float64"'])
            print("ran colony with the global scheme and in float64", flush=True)
        from warp._src.context import user_modules

        mods = [m for m in list(user_modules.values()) if m.name.startswith("warpfilm") or "kernels" in m.name]
        ok, bad = 0, []
        with tempfile.TemporaryDirectory() as out:
            for m in sorted(mods, key=lambda m: m.name):
                t = time.perf_counter()
                try:
                    wp.compile_aot_module(m, arch=a.arch, module_dir=out, use_ptx=False)
                    ok += 1
                    print(f"  sm_{a.arch} {m.name}: compiled in {time.perf_counter() - t:.1f} s", flush=True)
                except RuntimeError as e:
                    if "No compilable kernels" not in str(e):
                        bad.append((m.name, f"RuntimeError: {e}"))
                        print(f"  sm_{a.arch} {m.name}: FAILED {str(e)[:300]}", flush=True)
                    else:
                        print(f"  sm_{a.arch} {m.name}: functions only (compiled into the modules that use them)")
                except Exception as e:  # noqa: BLE001 (report every module)
                    bad.append((m.name, f"{type(e).__name__}: {e}"))
                    print(f"  sm_{a.arch} {m.name}: FAILED {type(e).__name__}: {str(e)[:300]}", flush=True)
                    traceback.print_exc(limit=2)
    print(f"\n{ok} modules compiled for sm_{a.arch}, {len(bad)} failed; {time.perf_counter() - t0:.0f} s in all")
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
