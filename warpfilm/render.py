"""Pictures and VTK files of run frames (pyvista, off-screen).

Cells are drawn as capsules (a sphere of radius R stretched by ±L/2 along the director), gel
particles of a thin slab through the biofilm axis as points coloured by their displacement
from the network's reference positions; scenes on glass show the glass plane, and every
picture a scale bar. ``render_frame`` writes a PNG, ``render_movie`` an animated GIF over
frames with one camera and one colour range, ``export_vtk`` one ``.vtp`` per frame and kind
(the gel with displacement, stress and modulus factor) plus a ParaView ``.pvd`` collection
with the frame times.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .params import ParameterError

#: fields ``--color`` accepts beyond the stored per-cell arrays: name → (label, unit)
DERIVED = {
    "director_z": ("|n_z|", "1"),      # verticality of the director
    "height": ("z", "um"),             # centre height
    "speed": ("|u|", "um/s"),
    "order": ("local S", "1"),         # nematic order of neighbours within 3 um
    "generation": ("generation", "1"), # lineage depth: seeds 0, daughters their mother's + 1
}
GLASS_RGB = (196, 214, 228)  # the glass plane's colour
GLASS_COLOR = "#{:02x}{:02x}{:02x}".format(*GLASS_RGB)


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


def lineage_generations(ids, parents, seeds: int):
    """Generation of every cell id from (id, parent id) pairs (all rows of a run): seeds (ids
    below ``seeds``, parent −1) are 0, daughters their mother's + 1. A mother that was born and
    divided between two stored frames is missing from the pairs; daughters get ids in pairs
    (``seeds`` + 2k, ``seeds`` + 2k + 1, kernels/population.py), so her parent is found through her
    sister when the sister was stored. Returns ({id: generation}, ids whose lineage could not
    be followed to a seed: their generation is a lower bound)."""
    parent = dict(zip((int(i) for i in ids), (int(p) for p in parents)))
    gen, unknown = {}, set()
    for start in parent:
        chain, i, g, lost = [], start, None, False
        while g is None:
            if i in gen:
                g = gen[i]
                lost = lost or i in unknown
                break
            p = parent.get(i, None)
            if p is None and i >= seeds:  # not stored: through the sister
                sister = i + 1 if (i - seeds) % 2 == 0 else i - 1
                p = parent.get(sister, None)
            if p is None or p < 0 or i < seeds:
                if i < seeds or p is not None:
                    g = 0
                else:
                    g, lost = 1, True  # not a seed, ancestry unknown: at least generation 1
                gen[i] = g
                if lost:
                    unknown.add(i)
                break
            chain.append(i)
            i = p
        for k, c in enumerate(reversed(chain)):
            gen[c] = g + k + 1
            if lost:
                unknown.add(c)
    return gen, unknown


def run_generations(run, cells: dict) -> tuple[np.ndarray, int]:
    """Generations of the cells of one frame (a stored ``generation`` field if the file has one,
    otherwise from the parent ids of every stored frame); and how many are lower bounds."""
    if "generation" in cells:
        return np.asarray(cells["generation"], dtype=np.float64), 0
    ids, parents = run.lineage()
    seeds = int(np.asarray(run.scene.seeds["position"]).reshape(-1, 3).shape[0])
    gen, unknown = lineage_generations(ids, parents, seeds)
    cid = cells["id"].astype(np.int64)
    return np.array([gen.get(int(i), 0) for i in cid], dtype=np.float64), sum(int(i) in unknown for i in cid)


def cell_field(cells: dict, name: str, generation=None) -> tuple[np.ndarray, str]:
    """Per-cell values of a stored or derived field, and its colour-bar label with unit
    (``generation``: the per-cell generations, see ``run_generations``)."""
    if name == "director_z":
        v = np.abs(cells["director"][:, 2])
    elif name == "height":
        v = cells["position"][:, 2]
    elif name == "speed":
        v = np.linalg.norm(cells["velocity"], axis=1)
    elif name == "order":
        v = local_order(cells["position"], cells["director"])
    elif name == "generation":
        if generation is None and "generation" not in cells:
            raise ParameterError("--color generation needs the run's lineage: use run_generations(run, cells)")
        v = np.asarray(cells["generation"] if generation is None else generation, dtype=np.float64)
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


def gel_of(run, frame):
    """The gel shown with ``frame``: its own stored positions, else those of the latest frame
    before it that has them (``run.gel_every`` > 1). Returns (gel dict or None, its time [s])."""
    if frame.gel is not None:
        return frame.gel, frame.time
    for f in reversed(run.frames[:frame.index]):
        if f.gel is not None:
            return f.gel, f.time
    return None, None


def _gel_reference(run):
    ref = run.gel_reference()
    return None if ref is None else ref["x_ref"].astype(np.float64)


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 × 10^k µm) near a quarter of ``span`` [µm]."""
    target = max(span, 1e-3) * 0.25
    k = math.floor(math.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**k <= target:
            return m * 10.0**k
    return 10.0**k


def scene_extent(run, frame, gel: bool) -> np.ndarray:
    """(2, 3) lower and upper corners [µm] of what a picture of ``frame`` shows: the cells'
    tips and, with the gel, its slab."""
    c = frame.cells
    boxes = []
    if frame.count:
        half = 0.5 * c["length"][:, None] * np.abs(c["director"]) + c["radius"][:, None]
        boxes += [(c["position"] - half).min(0), (c["position"] + half).max(0)]
    g = gel_of(run, frame)[0] if gel else None
    if g is not None:
        x = g["position"].astype(np.float64)
        boxes += [x.min(0), x.max(0)]
    if not boxes:
        return np.array([[-5.0, -5.0, 0.0], [5.0, 5.0, 5.0]])
    b = np.array(boxes)
    return np.array([b.min(0), b.max(0)])


def _scene_meshes(run, frame, color: str, gel: bool, extent=None, generation=None, view: str = "iso"):
    """(kind, mesh, label) to draw: cells, gel slab, glass plane (scenes on glass), scale bar."""
    import pyvista as pv

    cells = frame.cells
    meshes = []
    if frame.count:
        pts, faces, owner = capsule_mesh(cells["position"], cells["director"], cells["length"], cells["radius"])
        mesh = pv.PolyData(pts, faces)
        if color == "generation" and generation is None:
            generation, _ = run_generations(run, cells)
        vals, label = cell_field(cells, color, generation)
        mesh.point_data[label] = vals[owner]
        meshes.append(("cells", mesh, label))
    g = gel_of(run, frame)[0] if gel else None
    if g is not None:
        x = g["position"].astype(np.float64)
        x0 = _gel_reference(run)
        axis = cells["position"][:, :2].mean(0) if frame.count else x[:, :2].mean(0)
        slab = (x0[:, 1] - axis[1] > 0.0) & (x0[:, 1] - axis[1] < 1.5)  # a slab just behind the axis
        pm = pv.PolyData(x[slab])
        pm.point_data["gel |dx| [um]"] = np.linalg.norm(x - x0, axis=1)[slab]
        meshes.append(("gel", pm, "gel |dx| [um]"))
    ext = scene_extent(run, frame, gel) if extent is None else np.asarray(extent)
    span = float(max(ext[1, 0] - ext[0, 0], ext[1, 1] - ext[0, 1], 1.0))
    margin = 0.15 * span
    if "substrate" in run.effects:
        (x0, y0), (x1, y1) = ext[0, :2] - margin, ext[1, :2] + margin
        plane = pv.Plane(center=(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0), direction=(0, 0, 1), i_size=x1 - x0,
                         j_size=y1 - y0, i_resolution=1, j_resolution=1)
        meshes.append(("glass", plane, "glass"))
    bar = nice_length(span)
    z = 0.0 if "substrate" in run.effects else ext[0, 2]
    if view == "iso" and not (gel and "gel" in run.effects):  # the corner nearest the isometric camera
        x0, y0 = ext[1, 0] - bar, ext[1, 1] + 0.6 * margin
    else:  # the front edge of the side and gel views (camera at -y), the bottom of the top view
        x0, y0 = ext[0, 0], ext[0, 1] - 0.6 * margin
    w = max(0.012 * span, 0.05)
    meshes.append(("scale bar", pv.Box(bounds=(x0, x0 + bar, y0 - w, y0 + w, z, z + w)), f"{bar:g} um"))
    return meshes


def _colour_range(meshes, color):
    """Colour ranges of the cell field and the gel displacement in these meshes."""
    out = {}
    for kind, mesh, label in meshes:
        if kind in ("cells", "gel") and mesh.n_points:
            v = np.asarray(mesh.point_data[label])
            out[kind] = [float(v.min()), float(v.max())]
    if color in ("director_z", "order") and "cells" in out:
        out["cells"] = [0.0, 1.0]
    return out


def _plotter(size):
    """An off-screen plotter; VTK's log is limited to errors (off-screen rendering on a machine
    without a display logs a harmless "bad X server connection" warning otherwise)."""
    import pyvista as pv

    try:
        from vtkmodules.vtkCommonCore import vtkLogger

        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    except ImportError:  # pragma: no cover - VTK without its logger
        pass
    return pv.Plotter(off_screen=True, window_size=list(size))


def render_frame(run, out, index: int = -1, color: str = "director_z", view: str = "iso", gel: bool = True,
                 size=(1200, 900), plotter=None, clim: dict | None = None, extent=None, camera=None,
                 generation=None) -> Path:
    """Off-screen picture of frame ``index`` coloured by ``color``, with colour bars, the glass
    plane (scenes on glass), a scale bar and a title giving the time and cell count. ``clim``
    ({"cells": [lo, hi], "gel": [lo, hi]}), ``extent`` (of the glass and the scale bar) and
    ``camera`` (a pyvista camera position) fix what ``render_movie`` keeps the same over frames.
    Returns the written path."""
    if view not in ("iso", "top", "side"):
        raise ParameterError(f"--view {view!r} is not allowed: expected iso, top or side")
    _, frame = _frame(run, index)
    own = plotter is None
    p = plotter or _plotter(size)
    p.clear()
    p.set_background("white")
    meshes = _scene_meshes(run, frame, color, gel, extent, generation, view)
    rng = _colour_range(meshes, color)
    rng.update(clim or {})
    bar_args = {"color": "black", "vertical": True, "width": 0.06, "title_font_size": 18, "label_font_size": 14}
    for kind, mesh, label in meshes:
        if kind == "cells":
            p.add_mesh(mesh, scalars=label, cmap="viridis", smooth_shading=True, clim=rng.get("cells"),
                       scalar_bar_args={"title": label, "position_x": 0.86, **bar_args})
        elif kind == "gel":
            p.add_mesh(mesh, scalars=label, cmap="Blues", point_size=7.0, render_points_as_spheres=True,
                       clim=rng.get("gel"), scalar_bar_args={"title": label, "position_x": 0.04, **bar_args})
        elif kind == "glass":
            p.add_mesh(mesh, color=GLASS_COLOR, ambient=1.0, diffuse=0.0, specular=0.0, lighting=False)
        else:  # scale bar with its length
            p.add_mesh(mesh, color="black", lighting=False)
            b = mesh.bounds
            p.add_point_labels([[b[1] + 0.25 * (b[1] - b[0]), 0.5 * (b[2] + b[3]), b[5]]], [label.replace("um", "µm")],
                               font_size=16, text_color="black", show_points=False, shape=None, always_visible=True,
                               justification_horizontal="left")
    title = f"{run.scene.name}   t = {frame.time / 3600:.2f} h   {frame.count} cells"
    if gel and frame.gel is None and gel_of(run, frame)[0] is not None:
        title += f"   (gel as stored at t = {gel_of(run, frame)[1] / 3600:.2f} h)"
    p.add_text(title, color="black", font_size=12)
    if camera is not None:
        p.camera_position = camera
    else:
        if view == "top":
            p.view_xy()
        elif view == "side":
            p.view_xz()
        else:
            p.view_isometric()
            if gel and "gel" in run.effects:
                p.view_xz()  # look through the biofilm at the gel slab behind it
                p.camera.elevation = 25.0
        p.reset_camera()
        p.camera.zoom(1.3)
    out = Path(out)
    p.screenshot(str(out))
    if own:
        p.close()
    return out


def movie_settings(run, color: str, gel: bool) -> dict:
    """What every frame of a movie shares: the colour ranges over all frames, and the extent of
    the last (largest) frame, which sets the camera, the glass plane and the scale bar."""
    frames = run.frames
    clim = {}
    gen = None
    if color == "generation":
        ids, parents = run.lineage()
        seeds = int(np.asarray(run.scene.seeds["position"]).reshape(-1, 3).shape[0])
        gen, _ = lineage_generations(ids, parents, seeds)
    x0 = _gel_reference(run) if gel else None
    for fr in frames:
        c = fr.cells
        if fr.count:
            g = np.array([gen.get(int(i), 0) for i in c["id"]], dtype=np.float64) if gen is not None else None
            v, _ = cell_field(c, color, g)
            lo, hi = clim.get("cells", [np.inf, -np.inf])
            clim["cells"] = [min(lo, float(v.min())), max(hi, float(v.max()))]
        gg = fr.gel if gel else None
        if gg is not None and x0 is not None:
            d = float(np.linalg.norm(gg["position"].astype(np.float64) - x0, axis=1).max())
            clim["gel"] = [0.0, max(clim.get("gel", [0.0, 0.0])[1], d)]
    if color in ("director_z", "order") and "cells" in clim:
        clim["cells"] = [0.0, 1.0]
    return {"clim": clim, "extent": scene_extent(run, frames[-1], gel) if frames else None, "generations": gen}


def render_movie(run, out, color: str = "director_z", view: str = "iso", gel: bool = True, size=(800, 600),
                 duration_ms: int = 300, plotter=None) -> Path:
    """An animated GIF over all frames with one camera (fitted to the last frame) and one
    colour range per field (over all frames)."""
    from PIL import Image

    frames = run.frames
    if not frames:
        raise ParameterError(f"{run.path}: holds no complete frame yet")
    ms = movie_settings(run, color, gel)
    own = plotter is None
    p = plotter or _plotter(size)
    out = Path(out)

    def gen_of(fr):
        if ms["generations"] is None:
            return None
        return np.array([ms["generations"].get(int(i), 0) for i in fr.cells["id"]], dtype=np.float64)

    # the last frame fixes the camera
    tmp = out.with_suffix(".camera.png")
    render_frame(run, tmp, len(frames) - 1, color, view, gel, size, plotter=p, clim=ms["clim"], extent=ms["extent"],
                 generation=gen_of(frames[-1]))
    camera = p.camera_position
    tmp.unlink()
    images = []
    for k, fr in enumerate(frames):
        tmp = out.with_suffix(f".{k:04d}.png")
        render_frame(run, tmp, k, color, view, gel, size, plotter=p, clim=ms["clim"], extent=ms["extent"],
                     camera=camera, generation=gen_of(fr))
        images.append(Image.open(tmp).convert("P", palette=Image.ADAPTIVE))
        tmp.unlink()
    if own:
        p.close()
    images[0].save(out, save_all=True, append_images=images[1:], duration=duration_ms, loop=0)
    return out


def export_vtk(run, outdir) -> list[Path]:
    """Per frame: ``cells_NNNNNN.vtp`` (capsule surfaces with every per-cell field as point
    data, and the generation), ``gel_NNNNNN.vtp`` (gel particles with ``displacement`` (m, 3)
    and ``|displacement|`` [µm] from the reference network, ``modulus_factor`` (local modulus /
    Y), ``anchor`` (bit mask) and, with the stress effect, ``stress`` (m, 6) [Pa, xx yy zz xy xz
    yz] and ``pressure`` [Pa]). ``run.pvd`` lists them with their times [s] for ParaView: every
    time step has both parts (a frame without stored gel positions repeats the last stored gel
    file, ``gel_every``), so the series opens with all steps; ``cells.pvd`` and ``gel.pvd`` hold
    each part alone."""
    import pyvista as pv

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written, entries = [], []
    ref = run.gel_reference()
    ids, parents = run.lineage()
    seeds = int(np.asarray(run.scene.seeds["position"]).reshape(-1, 3).shape[0])
    gens, _ = lineage_generations(ids, parents, seeds)
    last_gel = None
    for fr in run.frames:
        c = fr.cells
        if fr.count:
            pts, faces, owner = capsule_mesh(c["position"], c["director"], c["length"], c["radius"], resolution=10)
            mesh = pv.PolyData(pts, faces)
            for k, v in c.items():
                mesh.point_data[k] = v[owner]
            if "generation" not in c:
                mesh.point_data["generation"] = np.array([gens.get(int(i), 0) for i in c["id"]], np.int32)[owner]
        else:
            mesh = pv.PolyData()
        name = f"cells_{fr.index:06d}.vtp"
        mesh.save(outdir / name)
        written.append(outdir / name)
        entries.append((fr.time, 0, name))
        g = fr.gel
        if g is not None:
            x = g["position"].astype(np.float64)
            gm = pv.PolyData(x)
            if ref is not None:
                d = x - ref["x_ref"].astype(np.float64)
                gm.point_data["displacement"] = d
                gm.point_data["|displacement|"] = np.linalg.norm(d, axis=1)
                gm.point_data["modulus_factor"] = ref["ymod"].astype(np.float64)
                gm.point_data["anchor"] = ref["anchor"].astype(np.int32)
            if "stress" in g:
                st = g["stress"].astype(np.float64)
                gm.point_data["stress"] = st
                gm.point_data["pressure"] = -st[:, :3].mean(axis=1)
            last_gel = f"gel_{fr.index:06d}.vtp"
            gm.save(outdir / last_gel)
            written.append(outdir / last_gel)
        if last_gel is not None:
            entries.append((fr.time, 1, last_gel))

    def pvd(rows, renumber=False):
        lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
        lines += [f'    <DataSet timestep="{round(t, 3):.10g}" part="{0 if renumber else part}" name="{("cells", "gel")[part]}" '
                  f'file="{name}"/>' for t, part, name in rows]
        lines += ["  </Collection>", "</VTKFile>", ""]
        return "\n".join(lines)

    for fname, rows in (("run.pvd", entries), ("cells.pvd", [e for e in entries if e[1] == 0]),
                        ("gel.pvd", [e for e in entries if e[1] == 1])):
        if fname == "gel.pvd" and not rows:
            continue
        (outdir / fname).write_text(pvd(rows, renumber=fname != "run.pvd"))
        written.append(outdir / fname)
    return written
