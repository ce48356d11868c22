"""Command line: ``warpfilm run SCENE --out RUN.h5``, ``warpfilm scenes``, ``warpfilm params``."""
from __future__ import annotations

import argparse
import sys
import time

from .params import ParameterError


def _cmd_scenes(args):
    from .scene import builtin_scenes, load_scene

    for name in builtin_scenes():
        print(f"{name:24s} {load_scene(name).description}")
    return 0


def _cmd_params(args):
    from .params import CellParams, DynamicsParams, NumericsParams, SubstrateParams

    for cls in (CellParams, SubstrateParams, DynamicsParams, NumericsParams):
        for name, default, unit, rng, doc in cls.describe():
            print(f"{name:36s} {default!r:>10} {unit:12s} {rng:24s} {doc}")
    return 0


def _cmd_run(args):
    import warp as wp

    from .io import RunWriter
    from .scene import load_scene
    from .simulation import SimulationError

    scene = load_scene(args.scene, args.set)
    device = args.device
    if device is None:
        device = "cuda:0" if wp.is_cuda_available() else "cpu"
    t0 = time.perf_counter()
    model, sim = scene.build(device=device)
    duration = args.duration if args.duration is not None else scene.run.get("duration", 3600.0)
    print(f"warpfilm run {scene.name}: {model.describe()}", file=sys.stderr)
    if sim.gel is not None:
        print(sim.gel.describe(), file=sys.stderr)
    try:
        writer = RunWriter(args.out, model, scene.text, overwrite=args.overwrite)
    except FileExistsError as e:
        print(f"warpfilm: {e}", file=sys.stderr)
        return 2
    with writer:
        try:
            stats = sim.run(duration, writer=writer, frame_interval=scene.run.get("frame_interval"),
                            progress=not args.quiet, stop_count=scene.run.get("stop_count"))
        except SimulationError as e:
            print(f"\nwarpfilm: {e}\n(frames written before the stop are kept in {args.out})", file=sys.stderr)
            return 3
    total = time.perf_counter() - t0
    print(f"done: {stats['cells']} cells at t = {sim.state.time / 3600:.3f} h after {stats['steps']} steps; "
          f"{stats['wall_s']:.1f} s stepping ({stats['cell_steps_per_s']:.3g} cell-steps/s), {total:.1f} s in all; "
          f"{writer.nframes} frames in {args.out}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="warpfilm", description="Biofilms growing in hydrogels, on Warp kernels.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene and write an HDF5 run file")
    r.add_argument("scene", nargs="?", default="colony", help="built-in scene name or TOML file (default: colony)")
    r.add_argument("--out", default="run.h5", help="output HDF5 file (default run.h5)")
    r.add_argument("--device", default=None, help="cpu or cuda:0 (default: cuda:0 if present)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene field")
    r.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scene's)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scenes", help="list built-in scenes")
    s.set_defaults(func=_cmd_scenes)
    p = sub.add_parser("params", help="list parameters with units, defaults and ranges")
    p.set_defaults(func=_cmd_params)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as e:
        print(f"warpfilm: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
