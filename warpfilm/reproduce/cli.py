"""The ``warpfilm reproduce`` subcommand's options and its action (``warpfilm.cli`` adds it)."""
from __future__ import annotations

import sys
from pathlib import Path

from ..params import ParameterError

DEFAULT_WS = "repro"


def add_arguments(p) -> None:
    p.add_argument("--claims", default="all", metavar="N,N,...",
                   help="the claims whose studies to run, e.g. 2 or 3,4,6 (default: all), run in the issue's "
                        "priority order: 2; 3,4,6; 5; 8; 1,10; 7; 9")
    p.add_argument("--size", default="paper", choices=("paper", "medium"),
                   help="paper: the repro-claim*-paper studies (GPU); medium: the CPU-size *-medium studies "
                        "(default: paper)")
    p.add_argument("--out", default=DEFAULT_WS, metavar="WS",
                   help=f"the reproduce workspace (default ./{DEFAULT_WS}); a later call continues it")
    p.add_argument("--device", default=None,
                   help="cpu, cuda:N (one process), or cuda (one process per GPU); default: cuda:0 if present")
    p.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="wall-clock budget: no point is started that the estimate says cannot finish in the "
                        "time left, and at the limit the running one stops at a checkpoint (exit 75)")
    p.add_argument("--start-late", action="store_true",
                   help="with --wall-limit: start the next point even when its estimate exceeds the time left")
    p.add_argument("--plan", action="store_true",
                   help="print what would run, in order, with the estimate per run (warpfilm run --check's), "
                        "and run nothing")
    p.add_argument("--pack", metavar="OUT.tgz", default=None,
                   help="pack the workspace's finished runs small (cells and the frames the claims need, gel "
                        "near the biofilm where they need it) into OUT.tgz (and OUT.2.tgz ... if needed)")
    p.add_argument("--part-mib", type=float, default=15.0, help="--pack: at most this many MiB a file (default 15)")
    p.add_argument("--max-mib", type=float, default=60.0, help="--pack: at most this many MiB in all (default 60)")
    p.add_argument("--skeleton", action="store_true",
                   help="--pack: no run files, only the finished points' records (to carry a workspace to a GPU "
                        "machine so that it skips them)")
    p.add_argument("--unpack", nargs="+", metavar="ARCHIVE", default=None,
                   help="merge packed archives into the workspace (--out): points done here stay")
    p.add_argument("--report", nargs="?", const="", default=None, metavar="DIR",
                   help="write report.md (tables per claim and size, missing points marked) and img/ into DIR "
                        "(default WS/report) from the workspace --out and any --from / --root / --tables")
    p.add_argument("--from", dest="sources", action="append", default=[], metavar="WS",
                   help="--report: another reproduce or study workspace to read (repeatable)")
    p.add_argument("--root", default=None, metavar="DIR",
                   help="--report: a folder of study workspaces named by their study (warpfilm study --out DIR/NAME)")
    p.add_argument("--tables", default=None, metavar="DIR",
                   help="--report: a folder of study_<name>.csv tables read for a study without a workspace "
                        "(e.g. benchmarks/results: the CPU-size tables; no run files)")
    p.add_argument("--shard", default=None, help=argparse_suppress())


def argparse_suppress():
    import argparse

    return argparse.SUPPRESS


def _shard(text):
    if text is None:
        return None
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        i, n = -1, 0
    if not (n >= 1 and 0 <= i < n):
        raise ParameterError(f"--shard {text!r}: expected I/N with 0 <= I < N")
    return i, n


def cmd(args, check_device=None) -> int:
    """Run ``warpfilm reproduce`` (``check_device``: validates --device before anything runs)."""
    from .claims import parse_claims
    from .run import EXIT_WALL_LIMIT, check_wall_limit, format_plan, make_plan, run_plan, run_sharded

    ws = Path(args.out)
    claims = parse_claims(args.claims)
    if args.pack is not None:
        from .pack import pack

        if not ws.is_dir():
            raise ParameterError(f"--pack: no workspace {ws} (give it with --out)")
        pack(ws, args.pack, part_mib=args.part_mib, max_mib=args.max_mib, skeleton=args.skeleton, stream=sys.stdout)
        return 0
    if args.unpack is not None:
        from .pack import unpack

        for a in args.unpack:
            if not Path(a).is_file():
                raise ParameterError(f"--unpack: no archive {a}")
        unpack(args.unpack, ws, stream=sys.stdout)
        return 0
    if args.report is not None:
        from .report import sources_from, write_report

        srcs = sources_from([ws, *args.sources], root=args.root)
        tables = None
        if args.tables:
            from .figures import CLAIMS as FIG

            tables = {n: Path(args.tables) / f"study_{n}.csv" for c in FIG.values() for n in c[1]}
        write_report(srcs, Path(args.report) if args.report else ws / "report", claims, tables=tables)
        return 0
    check_wall_limit(args.wall_limit)
    if args.plan:
        plan = make_plan(ws if ws.is_dir() else None, claims, args.size, args.device)
        print(format_plan(plan, args.wall_limit))
        return 0
    if check_device is not None and args.device not in (None, "auto"):
        check_device(args.device)
    if args.device == "cuda" and args.shard is None:
        from ..study import gpu_count

        n = gpu_count()
        if n > 1:
            rest = ["--claims", args.claims, "--size", args.size, "--out", str(ws)]
            if args.wall_limit is not None:
                rest += ["--wall-limit", str(args.wall_limit)]
            if args.start_late:
                rest += ["--start-late"]
            from .claims import ordered_studies
            from .run import _write_tables, init_workspace

            init_workspace(ws, [s for s, _ in ordered_studies(claims, args.size)])
            code = run_sharded(rest, n)
            _write_tables(ws, ordered_studies(claims, args.size), sys.stderr)
            return code
        args.device = "cuda:0" if n == 1 else args.device
    res = run_plan(ws, claims, args.size, device=args.device, wall_limit=args.wall_limit, start_late=args.start_late,
                   shard=_shard(args.shard), write_tables=args.shard is None)
    if res.failed:
        return 1
    return EXIT_WALL_LIMIT if res.left and res.stopped else 0
