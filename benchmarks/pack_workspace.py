"""A study workspace as one small tarball: every point's status, observables, scene and log,
and its run file cut to the cells and frames (no gel network, gel frames or checkpoints — the
reproduction figures read only the cells of the frames). For bringing a study's results back
from a machine whose run files are too large to move (a GPU machine's paper-size gels).

    python benchmarks/pack_workspace.py WORKSPACE OUT.tgz

Unpack where the study lives (``tar xzf OUT.tgz -C PARENT``); ``warpfilm study WORKSPACE`` then
writes its table, and points done there stay done (an interrupted point restarts: its
checkpoint did not travel)."""
from __future__ import annotations

import argparse
import tarfile
import tempfile
from pathlib import Path

import h5py


def strip_run(src: Path, dst: Path) -> None:
    """``src``'s attributes, cells and frames into ``dst`` (the gel's attributes, not its arrays)."""
    with h5py.File(src, "r") as a, h5py.File(dst, "w") as b:
        for k, v in a.attrs.items():
            b.attrs[k] = v
        for g in ("cells", "frames"):
            if g in a:
                a.copy(g, b)
        if "gel" in a:
            gg = b.create_group("gel")
            for k, v in a["gel"].attrs.items():
                gg.attrs[k] = v
            if "network" in a["gel"]:
                n = gg.create_group("network")
                for k, v in a["gel/network"].attrs.items():
                    n.attrs[k] = v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workspace", type=Path)
    ap.add_argument("out", type=Path)
    a = ap.parse_args(argv)
    ws = a.workspace.resolve()
    n_runs = 0
    with tempfile.TemporaryDirectory() as tmp, tarfile.open(a.out, "w:gz") as tar:
        for f in sorted(ws.rglob("*")):
            if not f.is_file() or f.suffix == ".lock":
                continue
            arc = Path(ws.name) / f.relative_to(ws)
            if f.name == "run.h5":
                cut = Path(tmp) / f"{f.parent.name}.h5"
                try:
                    strip_run(f, cut)
                except (OSError, KeyError) as e:
                    print(f"  {f}: not packed ({e})")
                    continue
                tar.add(cut, arcname=str(arc))
                n_runs += 1
            else:
                tar.add(f, arcname=str(arc))
    print(f"{a.out}: {a.out.stat().st_size / 1e6:.1f} MB, {n_runs} run files cut to cells and frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
