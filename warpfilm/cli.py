"""Command line: ``warpfilm run SCENE --out RUN.h5``, ``resume RUN.h5``, ``render RUN.h5 -o PIC.png``,
``export-vtk RUN.h5 DIR``, ``scenes``, ``params``. Bad input gives one line naming the field and
what is allowed (exit status 2), never a traceback.

Exit status: 0 finished; 2 bad input (arguments, scene, run file, device, a file another
process writes); 3 a run stopped by a guard; 75 (``runner.EXIT_WALL_LIMIT``) stopped at
``--wall-limit`` with a checkpoint; 128 + N stopped by signal N with a checkpoint (SIGTERM
143, Ctrl-C 130); 1 an unexpected internal error (one line; ``WARPFILM_TRACEBACK=1`` shows the
traceback)."""
from __future__ import annotations

import argparse
import os
import sys

from .params import ParameterError

_CUDA_DRIVER_MISSING = "Could not find or load the NVIDIA CUDA driver"
_warp_notes = {}


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one ``warpfilm:`` line (exit status 2)."""

    def error(self, message):
        sub = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f"{sub}: " if sub else ""
        self.exit(2, f"warpfilm: {where}{message} (see warpfilm {sub + ' ' if sub else ''}--help)\n")


def _init_warp():
    """Initialise Warp with the native library's "no CUDA driver" warning filtered out of
    stderr (a CPU-only machine is no error; ``--device cuda:0`` there is reported by
    ``_device``); any other native output is passed on."""
    import tempfile

    import warp as wp

    if _warp_notes.get("done"):
        return wp
    sys.stderr.flush()
    with tempfile.TemporaryFile() as tmp:
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    for line in text.splitlines():
        if _CUDA_DRIVER_MISSING in line:
            _warp_notes["no_driver"] = True
        elif line.strip():
            print(line, file=sys.stderr)
    _warp_notes["done"] = True
    return wp


def _device(name):
    """``--device`` checked against the devices present (None: the default)."""
    wp = _init_warp()
    if name is None:
        return None
    present = [d.alias for d in wp.get_devices()]
    ok = set(present) | ({"cuda"} if wp.is_cuda_available() else set())
    if name in ok:
        return name
    why = ""
    if not wp.is_cuda_available():
        why = (" (no CUDA GPU: the NVIDIA driver could not be loaded)" if _warp_notes.get("no_driver")
               else " (no CUDA GPU found)")
    raise ParameterError(f"--device {name!r} is not a device of this machine{why}: devices present: "
                         f"{', '.join(present)}")


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warpfilm: warning: {message}", file=sys.stderr)


def _cmd_scenes(args):
    from .scene import builtin_scenes, load_scene, scene_text

    if args.show:
        text = scene_text(args.show)
        print(f"# scene {args.show!r} as a template: save it (warpfilm scenes --show {args.show} > my.toml), edit,\n"
              f"# then: warpfilm run my.toml --out my.h5   (every field: warpfilm params; format: docs/scenes.md)")
        print(text, end="" if text.endswith("\n") else "\n")
        return 0
    for name in builtin_scenes():
        print(f"{name:26s} {load_scene(name).description}")
    return 0


def _cmd_params(args):
    from .params import CellParams, CompressionParams, DynamicsParams, GelParams, NumericsParams, SubstrateParams
    from .scene import describe_fields

    print(f"{'field':36s} {'default':>10} {'unit':12s} {'allowed':24s} meaning")
    print("# scene fields (top level, [run], [seed], [box], effects)")
    for name, default, unit, rng, doc in describe_fields():
        print(f"{name:36s} {default:>10} {unit:12s} {rng:24s} {doc}")
    print("# parameters ([cell], [substrate], [gel], [compression], [dynamics], [numerics]; --set section.key=value)")
    for cls in (CellParams, SubstrateParams, GelParams, CompressionParams, DynamicsParams, NumericsParams):
        for name, default, unit, rng, doc in cls.describe():
            print(f"{name:36s} {default!r:>10} {unit:12s} {rng:24s} {doc}")
    return 0


def _cmd_run(args):
    from .runner import exit_status, start
    from .scene import load_scene
    from .simulation import SimulationError

    device = _device(args.device)
    scene = load_scene(args.scene, args.set)
    settings = scene.settings(args.duration)
    if args.calibrate and not args.check:
        raise ParameterError("--calibrate goes with --check (warpfilm run SCENE --check --calibrate)")
    if args.check:
        if args.calibrate:
            from .measure import calibrate

            calibrate(device or "cpu")
        return _check_scene(scene, device, settings)
    try:
        stats = start(scene, args.out, device=device, duration=args.duration, overwrite=args.overwrite,
                      progress=not args.quiet, wall_limit=_wall_limit(args), progress_interval=_interval(args))
    except SimulationError as e:
        print(f"\nwarpfilm: {e}\n(frames and the checkpoint written before the stop are kept in {args.out})",
              file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"\nwarpfilm: interrupted; continue with: {_resume_command(args.out, args.device)}", file=sys.stderr)
        return 130
    return exit_status(stats)


def _resume_command(path, device):
    return f"warpfilm resume {path}" + (f" --device {device}" if device else "")


def _wall_limit(args):
    w = args.wall_limit
    if w is not None and not w > 0:
        raise ParameterError(f"--wall-limit = {w}: must be > 0 seconds of stepping")
    return w


def _interval(args):
    v = getattr(args, "progress_every", None)
    if v is not None and not v > 0:
        raise ParameterError(f"--progress-every = {v}: must be > 0 seconds")
    return v


def _check_scene(scene, device, settings):
    """Validate and size a scene without running it (full-size scenes on a small machine),
    with its estimated wall time per device from the measured rates."""
    import warp as wp

    from .gel import estimate_particles
    from .model import Model
    from .params import NUMERICS_PRESETS
    from .runner import RATES_SOURCE, estimate_wall, format_duration, scene_region

    model = Model(scene.params, scene.effects, scene.box, device=device or "cpu")
    print(f"scene {scene.name}: valid. {model.describe()}")
    print(f"preset in force: {scene.params.numerics.preset!r}; presets (--set numerics.preset=...; docs/numerics.md "
          "§Presets): " + "; ".join(f"{k} = {v['what']}" for k, v in NUMERICS_PRESETS.items()))
    if model.has("gel"):
        region = scene_region(scene)
        m = estimate_particles(model, region)
        bpp = 572 if region is None else 576
        print(f"gel: about {m:.3g} particles, about {m * bpp / 1e9:.2f} GB of device memory ({bpp} B/particle in float32)")
        if region is not None:
            uniform = estimate_particles(model)
            shape = (f"of radius {region.radius:.1f} um" if region.height <= 0 else
                     f"a lens (gel.fine_shape = 'lens') {region.radius:.1f} um wide and {region.height:.1f} um high")
            print(f"gel: graded (gel.grading = 'on'): fine region {shape} about "
                  f"({', '.join(f'{c:g}' for c in region.centre)}) at spacing {region.a0:.3f} um, spacing growing by "
                  f"{region.ratio:g} per layer up to {region.max_factor * region.a0:.2f} um; a uniform gel would hold "
                  f"{uniform:.3g} particles ({uniform / max(m, 1):.1f}x)")
    est = estimate_wall(scene, settings)
    if model.has("gel") and est["particles_stepped_mean"] < 0.999 * est["particles"]:
        print(f"gel: active region (gel.active_region = 'on'): a step works on about {est['particles_stepped_mean']:.3g} "
              f"particles on average over the run (R_act = {scene.params.gel.active_factor:g} x the biofilm's extent "
              "from the growth law; docs/model.md §5)")
    print(f"estimated wall time for {est['steps']} steps of {est['dt']:.3g} s ({est['steps'] * est['dt'] / 3600:.3g} h "
          f"simulated, about {est['cells_end']:.0f} cells at the end):")
    for kind in ("cpu", "cuda"):
        e = est[kind]
        print(f"  {kind:5s} {format_duration(e['total_s']):>10s}   ({e['what']}: build/start-up "
              f"{format_duration(e['build_s'])}, {e['step_s'] * 1e3:.3g} ms per step)")
    here = [d.alias for d in wp.get_devices()]
    if any(est[k]["source"] == "reference" for k in ("cpu", "cuda")):
        print(f"  reference rates (another machine's): {RATES_SOURCE}")
    print(f"  devices here: {', '.join(here)}")
    return 0


def _cmd_resume(args):
    from .runner import exit_status, resume
    from .simulation import SimulationError

    device = _device(args.device)
    try:
        stats = resume(args.run, device=device, duration=args.duration, progress=not args.quiet,
                       wall_limit=_wall_limit(args), progress_interval=_interval(args))
    except SimulationError as e:
        print(f"\nwarpfilm: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"\nwarpfilm: interrupted; continue with: {_resume_command(args.run, args.device)}", file=sys.stderr)
        return 130
    return exit_status(stats)


def _open(path):
    from .io import open_run

    return open_run(path)


def _output_folder(path, what):
    """Create an output folder, or fail in one line naming it."""
    from pathlib import Path

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ParameterError(f"{what} {path} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError(f"{what} {path}: cannot create the folder ({e.strerror or e})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ParameterError(f"{what} {path}: the folder is not writable")


def _cmd_render(args):
    from .render import render_frame, render_movie
    from .runner import check_output_path

    check_output_path(args.output, "-o")
    with _open(args.run) as run:
        if args.movie:
            out = render_movie(run, args.output, args.color, args.view, not args.no_gel)
        else:
            out = render_frame(run, args.output, args.frame, args.color, args.view, not args.no_gel)
    print(f"wrote {out}")
    return 0


def _cmd_export_vtk(args):
    from .render import export_vtk

    _output_folder(args.dir, "export-vtk: DIR")
    with _open(args.run) as run:
        files = export_vtk(run, args.dir)
    print(f"wrote {len(files)} files to {args.dir} (open {args.dir}/run.pvd in ParaView)")
    return 0


def _cmd_analyze(args):
    from .report import analyze

    _output_folder(args.output, "-o")
    if args.profile == "shells":
        return _analyze_shells(args)
    with _open(args.run) as run:
        files = analyze(run, args.output)
    print(f"wrote {len(files)} files to {args.output}: " + ", ".join(f.name for f in files))
    return 0


def _analyze_shells(args):
    """``analyze RUN --profile shells``: every shell of one frame (docs/analysis.md, "Shells")
    to DIR/shells_<frame>.json and the per-cell table DIR/cells_<frame>.csv; --json prints the JSON."""
    import csv
    import json
    from pathlib import Path

    from .profiles import shell_report

    with _open(args.run) as run:
        frames = run.frames
        if not frames:
            raise SystemExit(f"warpfilm: error: {args.run}: holds no complete frame yet")
        if not -len(frames) <= args.frame < len(frames):
            raise SystemExit(f"warpfilm: error: --frame {args.frame}: the run has frames 0..{len(frames) - 1}")
        fr = frames[args.frame]
        k = args.frame % len(frames)
        rep, cells = shell_report(fr, on_substrate="substrate" in run.effects)
    rep["run"], rep["frame"] = str(args.run), k
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"shells_{k}.json").write_text(json.dumps(rep, indent=1))
    if cells:
        with open(out / f"cells_{k}.csv", "w", newline="") as f:
            w = csv.writer(f)
            names = list(cells)
            w.writerow(names)
            for i in range(len(cells["index"])):
                w.writerow([f"{cells[n][i]:.6g}" if isinstance(cells[n][i], float) else cells[n][i] for n in names])
    if args.json:
        print(json.dumps(rep))
    else:
        print(f"wrote {out / f'shells_{k}.json'}" + (f" and {out / f'cells_{k}.csv'}" if cells else ""))
    return 0


def _worlds_arg(v: str):
    if v == "auto":
        return v
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        import argparse

        raise argparse.ArgumentTypeError(f"--worlds {v!r}: expected auto or an integer >= 1")
    return n


def _cmd_study(args):
    from .study import format_status, open_workspace, run_study

    if args.status:
        print(format_status(*open_workspace(args.out or args.study)))
        return 0
    res = run_study(args.study, args.out, workers=args.workers, scheduler=args.scheduler, device=args.device,
                    runs_per_gpu=args.runs_per_gpu, retry_failed=args.retry_failed, worlds=args.worlds,
                    in_process=args.in_process, only=args.only)
    return 0 if res.failed == 0 and (res.left == 0 or args.only) else 1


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


def _cmd_reproduce(args):
    from .reproduce.cli import cmd

    return cmd(args, check_device=_device)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: every subcommand with its options (tests walk its subparsers)."""
    from . import __version__

    ap = _Parser(prog="warpfilm", description="Biofilms growing in hydrogels, on Warp kernels.",
                 epilog="exit status: 0 finished, 2 bad input, 3 stopped by a guard, 75 stopped at --wall-limit, "
                        "128+N stopped by signal N (143 SIGTERM, 130 Ctrl-C); docs/output.md")
    ap.add_argument("--version", action="version", version=f"warpfilm {__version__}")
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
    r.add_argument("--calibrate", action="store_true",
                   help="with --check: first measure this machine's stepping rates for the wall-time estimate "
                        "(a few small runs, ~30 s on a 2-core CPU; cached per machine and commit)")
    r.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="stop after this much stepping wall time at a checkpoint (continue with resume; exit 75)")
    r.add_argument("--progress-every", type=float, default=None, metavar="SECONDS",
                   help="progress as one line every SECONDS (default: a redrawn bar on a terminal, else every 30 s)")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("resume", help="continue a run file from its last checkpoint")
    c.add_argument("run", help="run file (HDF5)")
    c.add_argument("--device", default=None, help="cpu or cuda:0 (default: cuda:0 if present)")
    c.add_argument("--duration", type=float, default=None, help="new total simulated time [s] from t = 0")
    c.add_argument("--quiet", action="store_true", help="no progress line")
    c.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="stop after this much stepping wall time at a checkpoint (resume again; exit 75)")
    c.add_argument("--progress-every", type=float, default=None, metavar="SECONDS",
                   help="progress as one line every SECONDS (default: a redrawn bar on a terminal, else every 30 s)")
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
    a.add_argument("--profile", choices=["shells"], default=None,
                   help="shells: every shell's stress (tensor and per-cell invariants, tau_vm = sqrt(3 J2), tau_J2 = "
                        "sqrt(J2), with/without glass cells), S_b and the boundary layer of one frame, to "
                        "DIR/shells_K.json and the per-cell table DIR/cells_K.csv (docs/analysis.md)")
    a.add_argument("--frame", type=int, default=-1, help="with --profile: the frame index (default -1, the last)")
    a.add_argument("--json", action="store_true", help="with --profile: print the JSON to stdout")
    a.set_defaults(func=_cmd_analyze)
    s = sub.add_parser("scenes", help="list built-in scenes (--show NAME prints one as a template)")
    s.add_argument("--show", metavar="NAME", default=None, help="print scene NAME (built-in or file) as TOML")
    s.set_defaults(func=_cmd_scenes)
    p = sub.add_parser("params", help="list every scene field and parameter with unit, default and range")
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
    st.add_argument("--worlds", default="auto", type=_worlds_arg, metavar="N|auto",
                    help="small points (<= 50 000 cells + gel particles) run as the worlds of one batch: up to N per "
                         "batch (1 = never); auto: up to 64 on a GPU, none on the CPU (docs/worlds.md)")
    st.add_argument("--in-process", action="store_true",
                    help="run the points here, one after another, without Dask (one GPU; no Dask installed)")
    st.add_argument("--only", action="append", default=None, metavar="FIELD=V1,V2",
                    help="run only the points with these axis values now (repeatable; the rest stay left)")
    st.set_defaults(func=_cmd_study)
    sl = sub.add_parser("studies", help="list built-in studies")
    sl.set_defaults(func=_cmd_studies)
    sr = sub.add_parser("study-report", help="figures of each observable against each axis (mean, 95%% CI)")
    sr.add_argument("workspace", help="study workspace directory")
    sr.add_argument("-o", "--output", default=None, help="output directory (default WORKSPACE/report)")
    sr.set_defaults(func=_cmd_study_report)
    rp = sub.add_parser("reproduce", help="the source's claims: their studies into one resumable workspace, packed "
                        "small, reported per claim (docs/reproduction.md)")
    from .reproduce.cli import add_arguments

    add_arguments(rp)
    rp.set_defaults(func=_cmd_reproduce)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import warnings

    warnings.showwarning = _show_warning
    from .io import RunFileError

    try:
        return args.func(args)
    except (ParameterError, RunFileError, FileExistsError) as e:
        print(f"warpfilm: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # a file or folder that cannot be read or written
        what = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"warpfilm: {what}{e.strerror or _one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nwarpfilm: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug: one line, the traceback on request
        if os.environ.get("WARPFILM_TRACEBACK"):
            raise
        print(f"warpfilm: internal error: {type(e).__name__}: {_one_line(e)} (WARPFILM_TRACEBACK=1 shows the "
              "traceback; please report it)", file=sys.stderr)
        return 1


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


if __name__ == "__main__":
    sys.exit(main())
