"""A reproduce (or study) workspace packed small, to carry it back from a GPU machine in one
transfer, and merged into another workspace.

Each finished point travels with its status, observables, scene and log, and its run file cut
to what the claims' analyses read (``claims.PACK``): the cells of the frames they need (all, or
the first and the last), and where a claim needs the gel (the interface displacement) the gel
particles near the biofilm at the first and last stored gel frame — no network bonds, no
checkpoints. The cut file is a run file (``warpfilm.open_run`` reads it; ``/gel/particle_index``
names the particles kept). If the archive would exceed its budget (``part_mib`` a file,
``max_mib`` in all), the cut is made coarser level by level — the gel dropped, then every frame
but the first and the last, then the run files — and the summary says which level was used.
Points not done do not travel (an interrupted point's checkpoint lives only where it ran).

``unpack`` merges archives into a workspace: a point done here stays as it is; a point done in
the archive replaces one that is not done here; study folders missing here are added; the
study tables are written afresh.
"""
from __future__ import annotations

import io
import json
import math
import shutil
import tarfile
import tempfile
from pathlib import Path

import numpy as np

from .claims import PACK

MIB = 1024 * 1024
#: the coarsening levels, finest first: (what, frames override, gel kept, run files kept)
LEVELS = (("as declared", None, True, True), ("no gel", None, False, True),
          ("first and last frames, no gel", "last", False, True), ("tables only, no run files", None, False, False))
#: a tar member's header and padding, bytes (a file's share of an archive beyond its data)
_TAR_OVERHEAD = 1536


def _frames_wanted(n: int, frames: str) -> list:
    if n == 0:
        return []
    return list(range(n)) if frames == "all" else sorted({0, n - 1})


def cut_run(src: Path, dst: Path, frames: str = "last", gel: bool = False, margin_um: float = 10.0) -> dict:
    """``src``'s run file cut into ``dst`` (gzip-compressed): its attributes, the cells of the
    frames ``frames`` ("all", or "last": the first and the last), and with ``gel`` the gel
    particles within the biofilm's reach + ``margin_um`` of the seed at its first and last gel
    frame. Returns {frames, gel_frames, particles}."""
    import h5py

    comp = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
    with h5py.File(src, "r") as a, h5py.File(dst, "w", libver="latest") as b:
        for k, v in a.attrs.items():
            b.attrs[k] = v
        b.attrs["packed"] = json.dumps({"frames": frames, "gel": bool(gel)})
        fr = a["frames"]
        n = int(fr["committed"][0])
        t, step, count, offset = fr["time"][:n], fr["step"][:n], fr["count"][:n], fr["offset"][:n]
        gidx = fr["gel_index"][:n]
        capped = fr["capped"][:n] if "capped" in fr else np.full(n, -1, np.int64)
        keep = set(_frames_wanted(n, frames))
        gel_frames = []
        if gel and "gel" in a and "position" in a["gel"]:
            with_gel = [k for k in range(n) if gidx[k] >= 0]
            gel_frames = sorted({with_gel[0], with_gel[-1]}) if with_gel else []
            keep |= set(gel_frames)
        keep = sorted(keep)
        g = b.create_group("frames")
        new_count = count[keep]
        new_offset = np.concatenate([[0], np.cumsum(new_count)[:-1]]).astype(np.int64) if keep else np.zeros(0, np.int64)
        new_gidx = np.full(len(keep), -1, np.int64)
        for j, k in enumerate(keep):
            if k in gel_frames:
                new_gidx[j] = gel_frames.index(k)
        for name, arr in (("time", t[keep]), ("step", step[keep]), ("count", new_count), ("offset", new_offset),
                          ("gel_index", new_gidx), ("capped", capped[keep])):
            g.create_dataset(name, data=arr, maxshape=(None,), chunks=True)
        g.create_dataset("committed", data=np.array([len(keep)], np.int64), maxshape=(None,), chunks=True)
        rows = np.concatenate([np.arange(offset[k], offset[k] + count[k]) for k in keep]).astype(np.int64) \
            if keep else np.zeros(0, np.int64)
        c = b.create_group("cells")
        for name, ds in a["cells"].items():
            data = ds[: int(offset[-1] + count[-1])][rows] if n else ds[:0]
            d = c.create_dataset(name, data=data, maxshape=(None,) + data.shape[1:],
                                 chunks=(max(1, min(len(data), 4096)),) + data.shape[1:], **comp)
            for k, v in ds.attrs.items():
                d.attrs[k] = v
        particles = 0
        if "gel" in a:
            gg = b.create_group("gel")
            for k, v in a["gel"].attrs.items():
                gg.attrs[k] = v
            net = gg.create_group("network")
            for k, v in a["gel/network"].attrs.items():
                net.attrs[k] = v
            if gel_frames:
                pos0 = a["gel/position"][int(gidx[gel_frames[0]])]
                seed = np.asarray(json.loads(a.attrs["scene_data"]).get("seed", {}).get("position", [0, 0, 0]),
                                  float).reshape(-1, 3)[0]
                last = keep[-1]
                cp = a["cells/position"][int(offset[last]):int(offset[last] + count[last])]
                cl = a["cells/length"][int(offset[last]):int(offset[last] + count[last])]
                reach = float(np.max(np.linalg.norm(cp - seed, axis=1) + 0.5 * cl)) if len(cp) else 0.0
                void = float(json.loads(a.attrs["parameters"]).get("gel", {}).get("void_radius", 0.0))
                sel = np.flatnonzero(np.linalg.norm(pos0.astype(float) - seed, axis=1) <= max(reach, void) + margin_um)
                particles = len(sel)
                gg.create_dataset("particle_index", data=sel.astype(np.int64), **comp)
                net.attrs["cut"] = "x_ref, ymod and anchor of the particles of /gel/particle_index only; no bonds"
                for k in ("x_ref", "ymod", "anchor"):
                    if k in a["gel/network"]:
                        net.create_dataset(k, data=a["gel/network"][k][()][sel], **comp)
                for k in ("position", "stress"):
                    if k in a["gel"]:
                        arr = np.stack([a["gel"][k][int(gidx[f])][sel] for f in gel_frames])
                        gg.create_dataset(k, data=arr, maxshape=(None,) + arr.shape[1:],
                                          chunks=(1,) + arr.shape[1:], **comp)
        ck = b.create_group("checkpoint")  # no checkpoint travels: the point is done
        ck.create_dataset("step", data=np.array([-1, -1], np.int64))
        ck.create_dataset("frame", data=np.array([-1, -1], np.int64))
    return {"frames": len(keep), "gel_frames": len(gel_frames), "particles": particles}


def _point_policy(ws: Path) -> dict:
    """point id → (frames, gel): the finest wanted by any study of the workspace holding it."""
    from ..study import open_workspace

    out = {}
    tomls = sorted((ws / "studies").glob("*/study.toml")) if (ws / "studies").is_dir() else []
    if (ws / "study.toml").is_file():  # one study's workspace (warpfilm study --out WS)
        tomls.append(ws / "study.toml")
    for d in tomls:
        try:
            _, st = open_workspace(d.parent)
        except Exception:  # noqa: BLE001 (a study file this code does not load: its points get the default)
            continue
        frames, gel = PACK.get(st.name, ("last", False))
        for p in st.points:
            f0, g0 = out.get(p.id, ("last", False))
            out[p.id] = ("all" if "all" in (f0, frames) else "last", g0 or gel)
    return out


def _layout(ws: Path):
    """(study-level files, point folders, points root) of a reproduce workspace or of one study
    workspace (``warpfilm study``)."""
    ws = Path(ws)
    if (ws / "studies").is_dir():
        studies = [f for f in sorted((ws / "studies").rglob("*")) if f.is_file() and f.parent.parent == ws / "studies"]
        links = [d / "points" for d in sorted((ws / "studies").iterdir()) if (d / "points").is_symlink()]
        top = [f for f in (ws / "reproduce.json",) if f.is_file()]
        return top + studies, links, ws / "points"
    top = [f for f in sorted(ws.iterdir()) if f.is_file() and f.suffix != ".lock"]
    return top, [], ws / "points"


def pack(ws, out, part_mib: float = 15.0, max_mib: float = 60.0, skeleton: bool = False, stream=None) -> list:
    """Pack the workspace ``ws`` into ``out`` (.tgz) and, where one file cannot hold it, the
    parts ``out`` with .2, .3 ... before .tgz, each ≤ ``part_mib`` MiB, all ≤ ``max_mib`` MiB.
    ``skeleton``: no run files at all (the done points' records, to carry a workspace *to* a
    machine so it skips them). Returns the archive paths."""
    import sys

    from ..study import effective_state, read_status

    stream = stream or sys.stderr
    ws, out = Path(ws).resolve(), Path(out)
    top, links, proot = _layout(ws)
    policy = _point_policy(ws)
    done, other = [], 0
    for d in sorted(proot.iterdir()) if proot.is_dir() else []:
        if not d.is_dir():
            continue
        if effective_state(read_status(d)) == "done":
            done.append(d)
        else:
            other += 1
    base = ws.name
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        records = []  # (arcname, path) of the small files
        for f in top:
            records.append((f"{base}/{f.relative_to(ws)}", f))
        for d in done:
            for name in ("status.json", "observables.json", "scene.toml", "log.txt"):
                if (d / name).is_file():
                    records.append((f"{base}/{(d / name).relative_to(ws)}", d / name))
        small = sum(f.stat().st_size for _, f in records) + _TAR_OVERHEAD * (len(records) + len(links))
        levels = LEVELS[-1:] if skeleton else LEVELS
        chosen = None
        for what, frames_over, keep_gel, runs in levels:
            cuts, notes = [], {"frames": 0, "particles": 0}
            if runs:
                lvl = tmp / f"level{levels.index((what, frames_over, keep_gel, runs))}"
                lvl.mkdir()
                for d in done:
                    if not (d / "run.h5").is_file():
                        continue
                    frames, gel = policy.get(d.name, ("last", False))
                    dst = lvl / f"{d.name}.h5"
                    try:
                        info = cut_run(d / "run.h5", dst, frames_over or frames, gel and keep_gel)
                    except (OSError, KeyError, ValueError) as e:
                        stream.write(f"  {d / 'run.h5'}: not packed ({' '.join(str(e).split())})\n")
                        continue
                    notes["frames"] += info["frames"]
                    notes["particles"] += info["particles"]
                    cuts.append((f"{base}/{(d / 'run.h5').relative_to(ws)}", dst))
            sizes = [f.stat().st_size + _TAR_OVERHEAD for _, f in cuts]
            if (not sizes or max(sizes) <= part_mib * MIB - small) and sum(sizes) + small <= max_mib * MIB:
                chosen = (what, cuts, notes)
                break
        if chosen is None:
            raise OSError(f"{ws}: even its tables ({small / MIB:.1f} MiB) exceed --pack's budget of {max_mib:g} MiB")
        what, cuts, notes = chosen
        # parts: the small files and links in the first, the run files by first fit, largest first
        parts = [[(a, f) for a, f in records]]
        room = [part_mib * MIB - small]
        for a, f in sorted(cuts, key=lambda x: -x[1].stat().st_size):
            s = f.stat().st_size + _TAR_OVERHEAD
            for k in range(len(parts)):
                if s <= room[k]:
                    parts[k].append((a, f))
                    room[k] -= s
                    break
            else:
                parts.append([(a, f)])
                room.append(part_mib * MIB - s)
        paths = []
        stem = out.name[:-4] if out.name.endswith(".tgz") else out.name
        for k, members in enumerate(parts):
            p = out if k == 0 else out.with_name(f"{stem}.{k + 1}.tgz")
            with tarfile.open(p, "w:gz", compresslevel=6) as tar:
                if k == 0:
                    for link in links:
                        ti = tarfile.TarInfo(f"{base}/{link.relative_to(ws)}")
                        ti.type, ti.linkname = tarfile.SYMTYPE, str(link.readlink())
                        tar.addfile(ti)
                for a, f in members:
                    tar.add(f, arcname=a)
                if k == 0:
                    manifest = {"workspace": base, "parts": len(parts), "level": what, "done_points": len(done),
                                "not_done_points_left_behind": other, "run_files": len(cuts),
                                "frames": notes["frames"], "gel_particles": notes["particles"]}
                    data = json.dumps(manifest, indent=1).encode()
                    ti = tarfile.TarInfo(f"{base}/pack.json")
                    ti.size = len(data)
                    tar.addfile(ti, io.BytesIO(data))
            paths.append(p)
    total = sum(p.stat().st_size for p in paths)
    stream.write(f"packed {ws}: {len(done)} done points ({other} not done left behind), {len(cuts)} run files cut "
                 f"({what}), {len(paths)} file(s), {total / MIB:.1f} MiB: {', '.join(str(p) for p in paths)}\n")
    return paths


def unpack(archives, ws, stream=None) -> dict:
    """Merge packed archives into the workspace ``ws`` (see the module docstring). Returns
    {added, kept, studies}."""
    import sys

    from ..study import effective_state, read_status

    stream = stream or sys.stderr
    ws = Path(ws)
    ws.mkdir(parents=True, exist_ok=True)
    added = kept = 0
    new_studies = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        roots = set()
        for a in archives:
            with tarfile.open(a, "r:gz") as tar:
                for m in tar.getmembers():
                    parts = Path(m.name).parts
                    if m.name.startswith("/") or ".." in parts or not (m.isfile() or m.issym() or m.isdir()):
                        raise OSError(f"{a}: member {m.name!r} is not a workspace file")
                    if m.issym() and (Path(m.linkname).is_absolute() or Path(m.linkname) != Path("..") / ".." / "points"):
                        raise OSError(f"{a}: link {m.name!r} → {m.linkname!r} is not a study's points link")
                tar.extractall(tmp)
                roots |= {Path(m.name).parts[0] for m in tar.getmembers()}
        for r in sorted(roots):
            src = tmp / r
            if (src / "studies").is_dir():
                sroot, proot = src / "studies", src / "points"
            else:  # one study workspace: it joins as a study folder
                sroot, proot = None, src / "points"
            if sroot is not None:
                for sd in sorted(sroot.iterdir()):
                    dd = ws / "studies" / sd.name
                    if not (dd / "study.toml").is_file():
                        dd.mkdir(parents=True, exist_ok=True)
                        for f in ("study.toml", "study.json"):
                            if (sd / f).is_file():
                                shutil.copy2(sd / f, dd / f)
                        new_studies.append(sd.name)
                    if not (dd / "points").exists():
                        (dd / "points").symlink_to(Path("..") / ".." / "points", target_is_directory=True)
                if (src / "reproduce.json").is_file() and not (ws / "reproduce.json").is_file():
                    shutil.copy2(src / "reproduce.json", ws / "reproduce.json")
            else:
                for f in ("study.toml", "study.json"):
                    if (src / f).is_file() and not (ws / f).is_file():
                        shutil.copy2(src / f, ws / f)
            (ws / "points").mkdir(exist_ok=True)
            for pd in sorted(proot.iterdir()) if proot.is_dir() else []:
                if effective_state(read_status(pd)) != "done":
                    continue
                dst = ws / "points" / pd.name
                if effective_state(read_status(dst)) == "done":
                    kept += 1
                    continue
                if dst.exists():
                    shutil.rmtree(dst)
                shutil.copytree(pd, dst)
                added += 1
    _rewrite_tables(ws, stream)
    stream.write(f"unpacked into {ws}: {added} points added, {kept} already done here kept"
                 + (f", studies added: {', '.join(new_studies)}" if new_studies else "") + "\n")
    return {"added": added, "kept": kept, "studies": new_studies}


def _rewrite_tables(ws: Path, stream):
    from ..study import open_workspace, write_table

    dirs = [d.parent for d in sorted((ws / "studies").glob("*/study.toml"))] if (ws / "studies").is_dir() else []
    if (ws / "study.toml").is_file():
        dirs.append(ws)
    for d in dirs:
        try:
            write_table(*open_workspace(d))
        except ImportError:
            stream.write("  note: pyarrow is not installed: the tables are not written\n")
            return
        except Exception as e:  # noqa: BLE001 (a study this code does not load keeps its old table)
            stream.write(f"  {d}: table not written ({' '.join(str(e).split())})\n")


def fits(paths, part_mib: float, max_mib: float) -> bool:
    sizes = [Path(p).stat().st_size for p in paths]
    return max(sizes, default=0) <= part_mib * MIB and sum(sizes) <= max_mib * MIB and math.isfinite(part_mib)
