"""Find the operation of a step that faults on a device: run a scene's recorded step program
operation by operation, synchronising and checking for a device error after each, and print
the first one that fails (CUDA errors are otherwise reported later, at some unrelated copy).

    python benchmarks/step_check.py [SCENE] [--device cuda:0] [--steps 3] [--debug] [--set k=v ...]

``--debug`` compiles the kernels in Warp's debug mode (array bounds checks, slow).
"""
import argparse
import sys

import warp as wp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", nargs="?", default="g2-small")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--debug", action="store_true")
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args()
    if a.debug:
        wp.config.mode = "debug"
    wp.config.verify_cuda = True
    from step_profile import name_of

    from warpfilm.runner import build_scene
    from warpfilm.scene import load_scene

    sc = load_scene(a.scene, a.set + ['numerics.graph="off"'])
    model, sim = build_scene(sc, device=a.device)
    wp.synchronize_device(model.device)
    print(f"scene {a.scene} on {a.device} ({model.params.numerics.precision}): built", flush=True)
    probe = wp.zeros(1, dtype=wp.int32, device=model.device)
    for s in range(a.steps):
        st = (sim.states[s % 2], sim.states[1 - s % 2])
        for op in sim.solver.program(st[0], st[1], sim.control, model.dt):
            try:
                op()
                wp.synchronize_device(model.device)
                probe.numpy()  # raises on a pending device error
            except Exception as e:  # the first faulting operation
                print(f"step {s}: {name_of(op)} FAILED: {e}", flush=True)
                return 1
        print(f"step {s}: all operations ok", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
