"""A run file cut to what ``warpfilm resume`` needs: everything but the gel frames, of which only
the last is kept (the frames' gel_index remapped to it). For carrying a paper-size run's late state
from a GPU machine (a 12 h G-II's gel frames are ~100 MB; its checkpoint and network ~40 MB), so the
CPU can time a late colony's steps from it (benchmarks/gel_active.py --late).

    python benchmarks/checkpoint_only.py RUN.h5 OUT.h5
"""
from __future__ import annotations

import argparse

import h5py
import numpy as np


def cut(src: str, dst: str) -> None:
    with h5py.File(src, "r") as a, h5py.File(dst, "w", libver="latest") as b:
        for k, v in a.attrs.items():
            b.attrs[k] = v
        for name in a:
            if name != "gel":
                a.copy(name, b)
        if "gel" not in a:
            return
        ga, gb = a["gel"], b.create_group("gel")
        for k, v in ga.attrs.items():
            gb.attrs[k] = v
        gi = b["frames/gel_index"][...]
        has = np.flatnonzero(gi >= 0)
        last = int(gi[has[-1]]) if len(has) else -1
        for name in ga:
            ds = ga[name]
            if name == "network" or not isinstance(ds, h5py.Dataset) or ds.ndim != 3:
                ga.copy(name, gb)
                continue
            keep = ds[last:last + 1] if last >= 0 else ds[0:0]
            out = gb.create_dataset(name, data=keep, maxshape=(None, *ds.shape[1:]), chunks=ds.chunks)
            for k, v in ds.attrs.items():
                out.attrs[k] = v
        new = np.full_like(gi, -1)
        if len(has):
            new[has[-1]] = 0
        b["frames/gel_index"][...] = new


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    a = ap.parse_args(argv)
    cut(a.src, a.dst)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
