"""What a fine region that follows the biofilm would save (issue 36's unbuilt lever), measured on
paper-size G-II colonies: how many gel particles a graded network needs when its fine region is
only the gel the cells can touch, frame by frame, against the fine ball sized for the 12 h colony
that the shipped network holds from the first step.

    python benchmarks/fine_shell_potential.py RUN.h5 [RUN.h5 ...] [--late g2late.h5] [--margin 7]
                                              [--voxel 1.0] [--out benchmarks/results/fine_shell_potential.json]

1. ``--late``: a 12 h state with its gel (a checkpoint: cells, gel positions, reference positions).
   The gel within 3 µm of a cell's axis is the gel the cells touch; the largest distance of its
   *reference* positions from the cells' current axes is how far the fine region must reach in the
   reference state beyond the cells (the gel is carried with the colony, so it is ≤ a few µm).
2. For each run file and frame: the fine set F = every point within ``--margin`` µm of a cell's axis
   (the measured reach of 1. plus a look-ahead for the growth between re-meshings), and outside it
   the shipped grading, h = a₀·min(h_max/a₀, 1 + (q − 1)·d/a₀) with d the distance to F (the
   Euclidean distance transform on a voxel grid of the box). The particle count is Σ ρ₀/s³ over
   the voxels. The same sum with the shipped fine ball calibrates the count against the built
   network's particles.
3. The run's mean over time, against the shipped network's stepping particles (the whole network,
   or the active region's mean).

This is a projection of particle counts from measured colonies, not a measured run: the re-meshing
it assumes is not built (docs/model.md §5).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

import warpfilm as wf

TOUCH = 3.0  # µm from a cell's axis: the gel a cell can touch (radius 0.5 + the cell–gel reach)


def axis_points(x, n, length, step=0.5):
    """Points along each cell's axis every ≤ ``step`` µm (both tips included)."""
    k = max(3, int(np.ceil(float(np.max(length, initial=1.0)) / step)) + 1)
    t = np.linspace(-0.5, 0.5, k)
    return (x[:, None, :] + (length[:, None] * t[None, :])[:, :, None] * n[:, None, :]).reshape(-1, 3)


def late_reach(path):
    """Largest and 99th-percentile distance [µm] of the touched gel's reference positions from the
    cells' current axes, and the number of touched particles, in a state with its gel."""
    with h5py.File(path, "r") as f:
        ck = f["checkpoint"]
        sl = ck[f"slot{int(np.argmax(ck['step'][:]))}"]
        xg, xr = sl["gel_x"][:].astype(float), f["gel/network/x_ref"][:].astype(float)
        xc, length, n = sl["x"][:].astype(float), sl["length"][:].astype(float), sl["n"][:].astype(float)
    live = length > 0
    tree = cKDTree(axis_points(xc[live], n[live], length[live]))
    d, _ = tree.query(xg, distance_upper_bound=TOUCH)
    touched = d < TOUCH
    dref, _ = tree.query(xr[touched])
    return {"cells": int(live.sum()), "touched": int(touched.sum()), "reach_max_um": float(dref.max()),
            "reach_p99_um": float(np.percentile(dref, 99))}


class Grid:
    """Voxels of the box; the graded count of a fine set given as a boolean mask."""

    def __init__(self, params, lo, hi, voxel):
        self.lo, self.voxel = np.asarray(lo, float), voxel
        self.shape = tuple(int(np.ceil((h - l) / voxel)) for l, h in zip(lo, hi))
        axes = [self.lo[a] + voxel * (np.arange(self.shape[a]) + 0.5) for a in range(3)]
        self.axes = axes
        gp = params.gel
        self.a0, self.q, self.smax = gp.spacing, gp.grading_ratio, gp.max_spacing
        self.rho0 = 1.0 / gp.spacing**3

    def count(self, fine):
        d = ndimage.distance_transform_edt(~fine, sampling=self.voxel)
        s = np.minimum(self.smax, 1.0 + (self.q - 1.0) * d / self.a0)
        return float(np.sum(self.rho0 * self.voxel**3 / s**3)), float(np.sum(fine) * self.voxel**3 * self.rho0)

    def ball(self, centre, radius):
        x, y, z = np.meshgrid(*self.axes, indexing="ij")
        return (x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2 <= radius**2

    def near(self, pts, margin):
        """Voxels whose centre lies within ``margin`` of any of ``pts`` (k-d tree over the points,
        queried at the voxels of the points' bounding box grown by the margin)."""
        mask = np.zeros(self.shape, dtype=bool)
        if len(pts) == 0:
            return mask
        tree = cKDTree(pts)
        lo = np.maximum(0, np.floor((pts.min(0) - margin - self.lo) / self.voxel).astype(int))
        hi = np.minimum(self.shape, np.ceil((pts.max(0) + margin - self.lo) / self.voxel).astype(int) + 1)
        sub = np.meshgrid(*[self.axes[a][lo[a]:hi[a]] for a in range(3)], indexing="ij")
        q = np.stack([g.ravel() for g in sub], axis=1)
        d, _ = tree.query(q, distance_upper_bound=margin)
        mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = (d <= margin).reshape(sub[0].shape)
        return mask


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--late", default=None, help="a 12 h state with its gel (checkpoint) for the reach")
    ap.add_argument("--margin", type=float, default=7.0, help="fine within this distance of a cell's axis [µm]")
    ap.add_argument("--voxel", type=float, default=1.0)
    ap.add_argument("--every", type=int, default=3, help="every k-th frame")
    ap.add_argument("--out", default="benchmarks/results/fine_shell_potential.json")
    a = ap.parse_args()
    out = {"margin_um": a.margin, "voxel_um": a.voxel, "runs": []}
    if a.late:
        out["late"] = lr = late_reach(a.late)
        print(f"late state {a.late}: {lr['cells']} cells, {lr['touched']} gel particles within {TOUCH} um of an axis; "
              f"their reference positions lie <= {lr['reach_max_um']:.2f} um (99 %: {lr['reach_p99_um']:.2f}) "
              "from the cells' current axes")
    grid = None
    for path in a.runs:
        with h5py.File(path, "r") as f:
            ball = json.loads(f["gel/network"].attrs["fine_region"])
        rows = []
        with wf.open_run(path) as r:
            sc = r.scene
            params = sc.params
            if grid is None:
                grid = Grid(params, sc.box.lo, sc.box.hi, a.voxel)
            shipped, shipped_fine = grid.count(grid.ball(ball["centre"], ball["radius"]))
            frames = r.frames
            for i in sorted(set(range(0, len(frames), a.every)) | {len(frames) - 1}):
                fr = frames[i]
                c = fr.cells
                total, fine = grid.count(grid.near(axis_points(c["position"], c["director"], c["length"]), a.margin))
                rows.append({"t_h": fr.time / 3600.0, "cells": int(len(c["length"])), "particles": total,
                             "fine": fine})
        mean = float(np.mean([rw["particles"] for rw in rows]))
        rec = {"run": str(path), "modulus_Pa": params.gel.modulus, "seed": params.dynamics.seed,
               "shipped_particles": shipped, "shipped_fine": shipped_fine, "fine_radius_um": ball["radius"],
               "frames": rows, "mean_particles": mean}
        out["runs"].append(rec)
        last = rows[-1]
        print(f"{Path(path).parent.name}: Y = {rec['modulus_Pa']:g} Pa, seed {rec['seed']}: shipped ball "
              f"{shipped:.0f} ({shipped_fine:.0f} fine); following the cells at {last['t_h']:.1f} h "
              f"({last['cells']} cells) {last['particles']:.0f} ({last['fine']:.0f} fine); mean over "
              f"{len(rows)} frames {mean:.0f} ({shipped / mean:.1f}x fewer than the shipped network)")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
