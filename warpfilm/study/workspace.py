"""The workspace of a study: its files, the points' states, ``--status``, stale points.

A point's directory is named by the hash of its resolved scene (``spec.point_id``) and holds
``resolved.json`` (that scene, its id and ``data_id``). A directory under ``points/`` that no
point of the study maps to is *stale*: its scene resolves differently now (a default changed,
or the study's axes did) — it is kept, marked with ``stale.json``, and the study runs the
point again under its new id. Older workspaces named points by the hash of the scene as
written (``spec.data_id``) and have no ``resolved.json``: such a directory is matched once,
by recomputing its resolved scene from its run file (the parameters, effects and cadence it
ran with), and renamed to its id (``migrate``); one that does not match is stale.
"""
from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

from ..params import ParameterError
from .spec import Study, builtin_studies, canonical_json, content_id, load_study, resolved_scene
from .status import _write_json, effective_state, read_status


def _workspace_study(ws: Path) -> Study:
    meta = json.loads((ws / "study.json").read_text())
    return load_study(ws / "study.toml", base_dir=meta.get("base_dir"))


def open_workspace(path) -> tuple[Path, Study]:
    ws = Path(path)
    if not (ws / "study.toml").is_file():
        raise ParameterError(f"{path}: not a study workspace (no study.toml); start one with warpfilm study STUDY.toml "
                             f"--out {path}")
    return ws, _workspace_study(ws)


def prepare_workspace(study_src, out) -> tuple[Path, Study]:
    """Validate the study and write DIR/study.toml (the study as given) and DIR/study.json."""
    st = load_study(study_src)
    ws = Path(out)
    ws.mkdir(parents=True, exist_ok=True)
    (ws / "points").mkdir(exist_ok=True)
    src = str(study_src)
    base_dir = None if src in builtin_studies() else str(Path(src).resolve().parent)
    prev = ws / "study.toml"
    old = prev.read_text() if prev.exists() else None
    if old is not None and old != st.text:
        sys.stderr.write(f"warpfilm study: {ws}/study.toml is replaced by {src}; points with the same scene are kept\n")
    if old != st.text:  # replaced whole: another process reading the workspace never sees half of it
        tmp = prev.with_name(f"study.toml.tmp{os.getpid()}.{threading.get_ident()}")
        tmp.write_text(st.text)
        os.replace(tmp, prev)
    _write_json(ws / "study.json", {"source": src, "base_dir": base_dir, "name": st.name,
                                    "created": time.strftime("%Y-%m-%d %H:%M:%S")})
    return ws, st


RESOLVED = "resolved.json"
STALE = "stale.json"


def write_resolved(pdir: Path, data: dict) -> None:
    """``pdir/resolved.json``: the point's resolved scene, its id (the directory's name) and
    ``data_id`` (written when the point runs; an invalid scene writes nothing)."""
    from ..params import ParameterError
    from .spec import data_id

    try:
        res = resolved_scene(data)
    except ParameterError:
        return
    _write_json(Path(pdir) / RESOLVED, {"id": content_id(res), "data_id": data_id(data), "scene": res})


def resolved_from_run(path) -> dict | None:
    """The resolved scene (``spec.resolved_scene``) a run file ran: its stored parameters,
    effects and run settings, with the box and seed cells of its stored scene; None when the
    file cannot be read or its scene is no longer valid."""
    from ..io import open_run
    from ..params import ParameterError, identity_parameters

    try:
        with open_run(path) as run:
            a = run.attrs
            data = json.loads(a["scene_data"])
            params, effects = json.loads(a["parameters"]), json.loads(a["effects"])
            settings = json.loads(a["run_settings"])
        res = resolved_scene(data)
    except (OSError, ValueError, KeyError, ParameterError):
        return None
    res.update(parameters=identity_parameters(params), effects=sorted(effects), run=settings)
    return json.loads(canonical_json(res))


def dir_content(pdir: Path) -> dict | None:
    """{"id", "data_id", "scene"} of a point directory: its ``resolved.json``, else (a point of an
    older workspace) recomputed from its run file, named by the directory; None if neither."""
    pdir = Path(pdir)
    try:
        return json.loads((pdir / RESOLVED).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        pass
    if not (pdir / "run.h5").is_file():
        return None
    res = resolved_from_run(pdir / "run.h5")
    if res is None:
        return None
    return {"id": content_id(res), "data_id": pdir.name, "scene": res, "recomputed": True}


def locate(ws: Path, st: Study) -> dict:
    """Each point's directory (by id): ``points/<id>``, or the directory of an older workspace
    named by its ``data_id`` whose run file resolves to this id (read only; ``migrate`` renames)."""
    out = {}
    for p in st.points:
        d = ws / "points" / p.id
        if not d.exists() and p.data_id and p.data_id != p.id:
            old = ws / "points" / p.data_id
            if old.is_dir() and not (old / RESOLVED).exists():
                c = dir_content(old)
                if c is not None and c["id"] == p.id:
                    d = old
        out[p.id] = d
    return out


def _flat(d, pre=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{pre}{k}."))
        else:
            out[f"{pre}{k}"] = v
    return out


def _differences(old: dict, new: dict, most: int = 6) -> str:
    """The fields of two resolved scenes that differ, as "field: old -> new" (at most ``most``)."""
    a, b = _flat(old), _flat(new)
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k, "(absent)") != b.get(k, "(absent)")]
    txt = [f"{k}: {a.get(k, '(absent)')!r} -> {b.get(k, '(absent)')!r}" for k in keys[:most]]
    return "; ".join(txt) + (f"; and {len(keys) - most} more" if len(keys) > most else "")


def stale_points(ws: Path, st: Study, located: dict | None = None) -> list:
    """The directories under ``points/`` that no point of the study maps to, one dict each:
    ``dir``, ``state`` (of its status), ``now`` (the id of the point with the same scene as
    written whose resolved scene differs, or None), ``why`` (the fields that differ, or why it
    cannot be matched)."""
    located = located if located is not None else locate(ws, st)
    used = {Path(d).name for d in located.values()}
    by_data = {p.data_id: p for p in st.points}
    out = []
    root = ws / "points"
    for d in sorted(root.iterdir()) if root.is_dir() else []:
        if not d.is_dir() or d.name in used:
            continue
        c = dir_content(d)
        p = by_data.get(c["data_id"] if c else d.name)
        if c is None:
            why = "no record of its resolved scene (no resolved.json, no readable run file)"
        elif p is not None:
            why = "its scene resolves differently now: " + _differences(c["scene"], resolved_scene(p.data))
        else:
            why = "no point of this study has its scene now (the study's axes, seeds or set changed)"
        out.append({"dir": d, "state": read_status(d).get("state", "left"), "now": p.id if p else None,
                    "why": why})
    return out


def migrate(ws: Path, st: Study, stream=None) -> list:
    """Bring an opened workspace up to date before its points run: rename the directories of an
    older workspace that match a point (``locate``) to its id and record their ``resolved.json``;
    mark every stale directory with ``stale.json`` (kept, never deleted) and say which on
    ``stream``. Returns ``stale_points``."""
    located = locate(ws, st)
    for pid, d in located.items():
        if d.name != pid and read_status(d).get("state") != "running":
            c = dir_content(d)
            d.rename(ws / "points" / pid)
            _write_json(ws / "points" / pid / RESOLVED, {k: c[k] for k in ("id", "data_id", "scene")})
            located[pid] = ws / "points" / pid
    if any(d.name != pid for pid, d in located.items()):
        located = locate(ws, st)
    stale = stale_points(ws, st, located)
    for s in stale:
        f = s["dir"] / STALE
        if not f.exists():
            _write_json(f, {"since": time.strftime("%Y-%m-%d %H:%M:%S"), "replaced_by": s["now"], "why": s["why"]})
    if stale and stream is not None:
        stream.write(f"  {len(stale)} old points no longer match this study's resolved scenes (stale: kept under "
                     f"points/, marked with {STALE}; their points run again under new ids):\n")
        for s in stale[:20]:
            now = f" -> {s['now']}" if s["now"] else ""
            stream.write(f"    {s['dir'].name} ({s['state']}){now}: {s['why']}\n")
        if len(stale) > 20:
            stream.write(f"    and {len(stale) - 20} more\n")
    return stale


def status_table(ws: Path, st: Study) -> list:
    now = time.time()
    out = []
    where = locate(ws, st)
    for p in st.points:
        s = read_status(where[p.id])
        out.append({"point": p, "status": s, "state": effective_state(s, now), "dir": where[p.id]})
    return out


def format_status(ws: Path, st: Study) -> str:
    rows = status_table(ws, st)
    stale = stale_points(ws, st, {r["point"].id: r["dir"] for r in rows})
    counts = {k: sum(r["state"] == k for r in rows) for k in ("done", "running", "failed", "interrupted", "left")}
    lines = [f"study {st.name}: {len(rows)} points ({len(rows) // max(len(st.seeds), 1)} settings x "
             f"{len(st.seeds)} replicas) in {ws}",
             f"  done {counts['done']}, running {counts['running']}, failed {counts['failed']}, left "
             f"{counts['left'] + counts['interrupted']} ({counts['interrupted']} interrupted, resume from checkpoints)"]
    for r in rows:
        p, s = r["point"], r["status"]
        vals = " ".join(f"{k}={v!r}" for k, v in p.values.items())
        extra = ""
        if r["state"] == "done":
            extra = f"{s.get('wall_s', float('nan')):.1f} s on {s.get('host', '?')}/{s.get('device', '?')}"
        elif r["state"] == "failed":
            extra = s.get("error", "")
        elif r["state"] == "running":
            since = time.strftime("%H:%M:%S", time.localtime(s["started"]))
            extra = f"on {s.get('worker') or s.get('host')} since {since}"
        lines.append(f"  {p.id}  {r['state']:11s} {vals} seed={p.seed}  {extra}")
    if stale:
        lines.append(f"  {len(stale)} stale (old points that no longer match the study's resolved scenes; kept):")
        for s in stale:
            now = f" -> {s['now']}" if s["now"] else ""
            lines.append(f"  {s['dir'].name}  stale ({s['state']}){now}: {s['why']}")
    return "\n".join(lines)
