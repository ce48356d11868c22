"""Pictures and VTK files of run frames (pyvista, off-screen).

Cells are drawn as capsules (a sphere of radius R stretched by ±L/2 along the director), gel
particles of a thin slab through the biofilm axis as points coloured by their displacement.
``render_frame`` writes a PNG, ``render_movie`` an animated GIF over frames, ``export_vtk``
one ``.vtp`` per frame and kind plus a ParaView ``.pvd`` collection with the frame times.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .params import ParameterError

#: fields ``--color`` accepts beyond the stored per-cell arrays: name → (label, unit)
DERIVED = {
    "director_z": ("|n_z|", "1"),      # verticality of the director
    "height": ("z", "um"),             # centre height
    "speed": ("|u|", "um/s"),
    "order": ("local S", "1"),         # nematic order of neighbours within 3 um
    "generation": ("cell id", "1"),    # age order
}


def capsule_mesh(position, director, length, radius, resolution: int = 12):
    """One PolyData of capsules: (n,3) centres [µm], (n,3) unit directors, (n,) L [µm],
    (n,) R [µm]. Returns (points (n·v, 3), faces (n·f, 4) VTK triangle cells, cell index per point)."""
    import pyvista as pv

    sph = pv.Sphere(radius=1.0, theta_resolution=resolution, phi_resolution=resolution | 1)
    p0 = np.asarray(sph.points, dtype=np.float64)
    f0 = np.asarray(sph.faces).reshape(-1, 4)
    n = position.shape[0]
    z = np.array([0.0, 0.0, 1.0])
    d = director / np.linalg.norm(director, axis=1, keepdims=True)
    # rotation taking z to d (Rodrigues), per cell
    v = np.cross(np.broadcast_to(z, d.shape), d)
    c = d[:, 2]
    vx = np.zeros((n, 3, 3))
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx[:, 1, 0], vx[:, 2, 0], vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    k = np.where(np.abs(1.0 + c) > 1e-9, 1.0 / (1.0 + c + 1e-300), 0.0)
    rot = np.eye(3)[None] + vx + np.einsum("nij,njk->nik", vx, vx) * k[:, None, None]
    flip = c < -1.0 + 1e-9
    rot[flip] = np.diag([1.0, -1.0, -1.0])
    local = np.broadcast_to(p0, (n,) + p0.shape) * radius[:, None, None]
    local = local.copy()
    local[:, :, 2] += np.sign(p0[:, 2] + 1e-12)[None, :] * 0.5 * length[:, None]
    pts = np.einsum("nij,nvj->nvi", rot, local) + position[:, None, :]
    faces = np.tile(f0, (n, 1))
    faces[:, 1:] += (np.repeat(np.arange(n), f0.shape[0]) * p0.shape[0])[:, None]
    owner = np.repeat(np.arange(n), p0.shape[0])
    return pts.reshape(-1, 3), faces, owner


def local_order(position, director, radius: float = 3.0) -> np.ndarray:
    """S of the Q-tensor of each cell's neighbours within ``radius`` [µm] (itself included)."""
    n = position.shape[0]
    q = 1.5 * np.einsum("ni,nj->nij", director, director) - 0.5 * np.eye(3)[None]
    out = np.empty(n)
    for a in range(0, n, 2048):
        d2 = ((position[a:a + 2048, None, :] - position[None, :, :]) ** 2).sum(-1)
        w = (d2 < radius * radius).astype(np.float64)
        qm = np.einsum("mn,nij->mij", w, q) / w.sum(1)[:, None, None]
        out[a:a + 2048] = np.linalg.eigvalsh(qm)[:, -1]
    return out


def cell_field(cells: dict, name: str) -> tuple[np.ndarray, str]:
    """Per-cell values of a stored or derived field, and its colour-bar label with unit."""
    if name == "director_z":
        v = np.abs(cells["director"][:, 2])
    elif name == "height":
        v = cells["position"][:, 2]
    elif name == "speed":
        v = np.linalg.norm(cells["velocity"], axis=1)
    elif name == "order":
        v = local_order(cells["position"], cells["director"])
    elif name == "generation":
        v = cells["id"].astype(np.float64)
    elif name in cells and cells[name].ndim == 1:
        from .io import CELL_FIELDS

        unit = CELL_FIELDS.get(name, (None, None, ""))[2]
        return cells[name].astype(np.float64), f"{name} [{unit}]"
    else:
        allowed = sorted(set(DERIVED) | {k for k, a in cells.items() if a.ndim == 1})
        raise ParameterError(f"--color {name!r} is not a field of this frame: expected one of {', '.join(allowed)}")
    label, unit = DERIVED[name]
    return v, f"{label} [{unit}]"


def _frame(run, index):
    frames = run.frames
    if not frames:
        raise ParameterError(f"{run.path}: holds no complete frame yet")
    if not -len(frames) <= index < len(frames):
        raise ParameterError(f"--frame {index} is out of range: the run has frames 0..{len(frames) - 1} (or -1 for the last)")
    return frames, frames[index]


def _scene_meshes(run, frame, color: str, gel: bool):
    import pyvista as pv

    cells = frame.cells
    meshes = []
    if frame.count:
        pts, faces, owner = capsule_mesh(cells["position"], cells["director"], cells["length"], cells["radius"])
        mesh = pv.PolyData(pts, faces)
        vals, label = cell_field(cells, color)
        mesh.point_data[label] = vals[owner]
        meshes.append(("cells", mesh, label))
    g = frame.gel if gel else None
    if g is not None:
        x = g["position"].astype(np.float64)
        x0 = next(f.gel for f in run.frames if f.gel is not None)["position"].astype(np.float64)
        axis = cells["position"][:, :2].mean(0) if frame.count else x[:, :2].mean(0)
        slab = (x0[:, 1] - axis[1] > 0.0) & (x0[:, 1] - axis[1] < 1.5)  # a slab just behind the axis
        pm = pv.PolyData(x[slab])
        pm.point_data["gel |dx| [um]"] = np.linalg.norm(x - x0, axis=1)[slab]
        meshes.append(("gel", pm, "gel |dx| [um]"))
    return meshes


def render_frame(run, out, index: int = -1, color: str = "director_z", view: str = "iso", gel: bool = True,
                 size=(1200, 900), plotter=None) -> Path:
    """Off-screen picture of frame ``index`` coloured by ``color``, with colour bars and a
    title giving the time and cell count. Returns the written path."""
    import pyvista as pv

    if view not in ("iso", "top", "side"):
        raise ParameterError(f"--view {view!r} is not allowed: expected iso, top or side")
    frames, frame = _frame(run, index)
    own = plotter is None
    p = plotter or pv.Plotter(off_screen=True, window_size=list(size))
    p.clear()
    p.set_background("white")
    for kind, mesh, label in _scene_meshes(run, frame, color, gel):
        if kind == "cells":
            clim = [0.0, 1.0] if color in ("director_z", "order") else None
            p.add_mesh(mesh, scalars=label, cmap="viridis", smooth_shading=True, clim=clim,
                       scalar_bar_args={"title": label, "color": "black", "vertical": True, "position_x": 0.86,
                                        "width": 0.06, "title_font_size": 18, "label_font_size": 14})
        else:
            p.add_mesh(mesh, scalars=label, cmap="Blues", point_size=7.0, render_points_as_spheres=True,
                       scalar_bar_args={"title": label, "color": "black", "position_x": 0.04, "vertical": True,
                                        "width": 0.06, "title_font_size": 18, "label_font_size": 14})
    p.add_text(f"{run.scene.name}   t = {frame.time / 3600:.2f} h   {frame.count} cells", color="black", font_size=12)
    if view == "top":
        p.view_xy()
    elif view == "side":
        p.view_xz()
    else:
        p.view_isometric()
        if gel and frame.gel is not None:
            p.view_xz()  # look through the biofilm at the gel slab behind it
            p.camera.elevation = 25.0
    p.reset_camera()
    p.camera.zoom(1.3)
    out = Path(out)
    p.screenshot(str(out))
    if own:
        p.close()
    return out


def render_movie(run, out, color: str = "director_z", view: str = "iso", gel: bool = True, size=(800, 600),
                 duration_ms: int = 300) -> Path:
    """An animated GIF over all frames (camera fitted to the last frame)."""
    import pyvista as pv
    from PIL import Image

    frames = run.frames
    if not frames:
        raise ParameterError(f"{run.path}: holds no complete frame yet")
    p = pv.Plotter(off_screen=True, window_size=list(size))
    images = []
    for k in range(len(frames)):
        tmp = Path(out).with_suffix(f".{k:04d}.png")
        render_frame(run, tmp, k, color, view, gel, size, plotter=p)
        images.append(Image.open(tmp).convert("P", palette=Image.ADAPTIVE))
        tmp.unlink()
    p.close()
    out = Path(out)
    images[0].save(out, save_all=True, append_images=images[1:], duration=duration_ms, loop=0)
    return out


def export_vtk(run, outdir) -> list[Path]:
    """Per frame: ``cells_NNNNNN.vtp`` (capsule surfaces with every per-cell field as point
    data, and the centres' directors), ``gel_NNNNNN.vtp`` (gel particles); ``run.pvd`` lists
    them with their times [s] for ParaView."""
    import pyvista as pv

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written, entries = [], []
    for fr in run.frames:
        c = fr.cells
        if fr.count:
            pts, faces, owner = capsule_mesh(c["position"], c["director"], c["length"], c["radius"], resolution=10)
            mesh = pv.PolyData(pts, faces)
            for k, v in c.items():
                mesh.point_data[k] = v[owner]
        else:
            mesh = pv.PolyData()
        name = f"cells_{fr.index:06d}.vtp"
        mesh.save(outdir / name)
        written.append(outdir / name)
        entries.append((fr.time, 0, name))
        g = fr.gel
        if g is not None:
            gm = pv.PolyData(g["position"].astype(np.float64))
            gname = f"gel_{fr.index:06d}.vtp"
            gm.save(outdir / gname)
            written.append(outdir / gname)
            entries.append((fr.time, 1, gname))
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{t:.6g}" part="{part}" file="{name}"/>' for t, part, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    (outdir / "run.pvd").write_text("\n".join(lines))
    written.append(outdir / "run.pvd")
    return written
