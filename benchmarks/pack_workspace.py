"""A study workspace (``warpfilm study --out WS``) or a reproduce workspace as small tarballs: a
thin wrapper over ``warpfilm.reproduce.pack`` (``warpfilm reproduce --pack``): each finished
point's status, observables, scene and log, its run file cut to the cells of the frames the
claims read (and the gel near the biofilm where they need it), in files of at most 15 MiB.

    python benchmarks/pack_workspace.py WORKSPACE OUT.tgz [--part-mib 15] [--max-mib 60]

Merge it where the study lives with ``warpfilm reproduce --unpack OUT.tgz --out WORKSPACE``
(points done there stay; a point not done does not travel)."""
from __future__ import annotations

import argparse
from pathlib import Path

from warpfilm.reproduce.pack import cut_run, pack  # noqa: F401  (cut_run: one run file cut)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workspace", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--part-mib", type=float, default=15.0, help="at most this many MiB a file (default 15)")
    ap.add_argument("--max-mib", type=float, default=60.0, help="at most this many MiB in all (default 60)")
    a = ap.parse_args(argv)
    import sys

    pack(a.workspace, a.out, part_mib=a.part_mib, max_mib=a.max_mib, stream=sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
