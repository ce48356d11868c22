"""Command line: ``warpfilm run SCENE --out RUN.h5``, ``resume RUN.h5``, ``render RUN.h5 -o PIC.png``,
``export-vtk RUN.h5 DIR``, ``scenes``, ``params``. Bad input gives one line naming the field and
what is allowed (exit status 2), never a traceback."""
from __future__ import annotations

import argparse
import sys

from .params import ParameterError


def _cmd_scenes(args):
    from .scene import builtin_scenes, load_scene

    for name in builtin_scenes():
        print(f"{name:26s} {load_scene(name).description}")
    return 0


def _cmd_params(args):
    from .params import CellParams, CompressionParams, DynamicsParams, GelParams, NumericsParams, SubstrateParams

    for cls in (CellParams, SubstrateParams, GelParams, CompressionParams, DynamicsParams, NumericsParams):
        for name, default, unit, rng, doc in cls.describe():
            print(f"{name:36s} {default!r:>10} {unit:12s} {rng:24s} {doc}")
    return 0


def _cmd_run(args):
    from .runner import start
    from .scene import load_scene
    from .simulation import SimulationError

    scene = load_scene(args.scene, args.set)
    if args.check:
        return _check_scene(scene, args.device)
    try:
        stats = start(scene, args.out, device=args.device, duration=args.duration, overwrite=args.overwrite,
                      progress=not args.quiet, wall_limit=_wall_limit(args))
    except FileExistsError as e:
        print(f"warpfilm: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"\nwarpfilm: {e}\n(frames and the checkpoint written before the stop are kept in {args.out})",
              file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"\nwarpfilm: interrupted; continue with: warpfilm resume {args.out}", file=sys.stderr)
        return 130
    return 128 + stats["signal"] if stats.get("signal") else 0


def _wall_limit(args):
    w = args.wall_limit
    if w is not None and not w > 0:
        raise ParameterError(f"--wall-limit = {w}: must be > 0 seconds of stepping")
    return w


def _check_scene(scene, device):
    """Validate and size a scene without running it (full-size scenes on a small machine)."""
    from .gel import estimate_particles
    from .model import Model

    model = Model(scene.params, scene.effects, scene.box, device=device or "cpu")
    print(f"scene {scene.name}: valid. {model.describe()}")
    if model.has("gel"):
        m = estimate_particles(model)
        print(f"gel: about {m:.3g} particles, about {m * 548 / 1e9:.2f} GB of device memory (548 B/particle)")
    return 0


def _cmd_resume(args):
    from .runner import resume
    from .simulation import SimulationError

    try:
        stats = resume(args.run, device=args.device, duration=args.duration, progress=not args.quiet,
                       wall_limit=_wall_limit(args))
    except (ValueError, FileNotFoundError) as e:
        print(f"warpfilm: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"\nwarpfilm: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"\nwarpfilm: interrupted; continue with: warpfilm resume {args.run}", file=sys.stderr)
        return 130
    return 128 + stats["signal"] if stats.get("signal") else 0


def _open(path):
    from pathlib import Path

    from .io import open_run

    if not Path(path).exists():
        raise ParameterError(f"{path}: no such run file")
    try:
        return open_run(path)
    except ValueError as e:
        raise ParameterError(str(e)) from None


def _cmd_render(args):
    from .render import render_frame, render_movie

    with _open(args.run) as run:
        if args.movie:
            out = render_movie(run, args.output, args.color, args.view, not args.no_gel)
        else:
            out = render_frame(run, args.output, args.frame, args.color, args.view, not args.no_gel)
    print(f"wrote {out}")
    return 0


def _cmd_export_vtk(args):
    from .render import export_vtk

    with _open(args.run) as run:
        files = export_vtk(run, args.dir)
    print(f"wrote {len(files)} files to {args.dir} (open {args.dir}/run.pvd in ParaView)")
    return 0


def _cmd_analyze(args):
    from .report import analyze

    with _open(args.run) as run:
        files = analyze(run, args.output)
    print(f"wrote {len(files)} files to {args.output}: " + ", ".join(f.name for f in files))
    return 0


def _cmd_study(args):
    from .study import format_status, open_workspace, run_study

    if args.status:
        print(format_status(*open_workspace(args.out or args.study)))
        return 0
    res = run_study(args.study, args.out, workers=args.workers, scheduler=args.scheduler, device=args.device,
                    runs_per_gpu=args.runs_per_gpu, retry_failed=args.retry_failed)
    return 0 if res.left == 0 and res.failed == 0 else 1


def _cmd_studies(args):
    from .study import builtin_studies, load_study

    for name in builtin_studies():
        st = load_study(name)
        print(f"{name:26s} {len(st.points):3d} runs  {st.description}")
    return 0


def _cmd_study_report(args):
    from .study import report

    files = report(args.workspace, args.output)
    print(f"wrote {len(files)} files to {files[0].parent}: " + ", ".join(f.name for f in files))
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
    r.add_argument("--check", action="store_true", help="validate the scene and print its size, run nothing")
    r.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="stop after this much stepping wall time at a checkpoint (continue with resume)")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("resume", help="continue a run file from its last checkpoint")
    c.add_argument("run", help="run file (HDF5)")
    c.add_argument("--device", default=None, help="cpu or cuda:0 (default: cuda:0 if present)")
    c.add_argument("--duration", type=float, default=None, help="new total simulated time [s] from t = 0")
    c.add_argument("--quiet", action="store_true", help="no progress line")
    c.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="stop after this much stepping wall time at a checkpoint (resume again)")
    c.set_defaults(func=_cmd_resume)
    d = sub.add_parser("render", help="picture (PNG) or movie (GIF) of a run")
    d.add_argument("run", help="run file (HDF5)")
    d.add_argument("-o", "--output", default="frame.png", help="output file (PNG, or GIF with --movie)")
    d.add_argument("--frame", type=int, default=-1, help="frame index (default -1: the last)")
    d.add_argument("--color", default="director_z",
                   help="per-cell field: director_z, height, speed, order, generation, length, growth_rate, ...")
    d.add_argument("--view", default="iso", help="iso, top or side")
    d.add_argument("--no-gel", action="store_true", help="leave out the gel cut")
    d.add_argument("--movie", action="store_true", help="all frames into an animated GIF")
    d.set_defaults(func=_cmd_render)
    e = sub.add_parser("export-vtk", help="VTK files per frame for ParaView")
    e.add_argument("run", help="run file (HDF5)")
    e.add_argument("dir", help="output directory")
    e.set_defaults(func=_cmd_export_vtk)
    a = sub.add_parser("analyze", help="time series, profiles, r-z maps and figures of a run")
    a.add_argument("run", help="run file (HDF5)")
    a.add_argument("-o", "--output", default="analysis", help="output directory (default ./analysis)")
    a.set_defaults(func=_cmd_analyze)
    s = sub.add_parser("scenes", help="list built-in scenes")
    s.set_defaults(func=_cmd_scenes)
    p = sub.add_parser("params", help="list parameters with units, defaults and ranges")
    p.set_defaults(func=_cmd_params)
    st = sub.add_parser("study", help="run a parameter study / ensemble on Dask (docs/studies.md)")
    st.add_argument("study", help="study file (TOML), built-in study name, or a study workspace DIR")
    st.add_argument("--out", default=None, help="workspace directory (needed for a study file)")
    st.add_argument("--status", action="store_true", help="list the workspace's points: done/running/failed/left")
    st.add_argument("--workers", type=int, default=None, help="LocalCluster: CPU workers (default: one per core)")
    st.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running Dask scheduler (shared workspace)")
    st.add_argument("--device", default=None, help="cpu, or cuda (each worker's own GPU); default: cuda if present")
    st.add_argument("--runs-per-gpu", type=int, default=1, help="runs sharing one GPU (default 1)")
    st.add_argument("--retry-failed", action="store_true", help="run failed points again")
    st.set_defaults(func=_cmd_study)
    sl = sub.add_parser("studies", help="list built-in studies")
    sl.set_defaults(func=_cmd_studies)
    sr = sub.add_parser("study-report", help="figures of each observable against each axis (mean, 95% CI)")
    sr.add_argument("workspace", help="study workspace directory")
    sr.add_argument("-o", "--output", default=None, help="output directory (default WORKSPACE/report)")
    sr.set_defaults(func=_cmd_study_report)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as e:
        print(f"warpfilm: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
