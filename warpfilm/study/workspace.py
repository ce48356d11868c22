"""The workspace of a study: its files, the points' states, ``--status``."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..params import ParameterError
from .spec import Study, builtin_studies, load_study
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
    if prev.exists() and prev.read_text() != st.text:
        sys.stderr.write(f"warpfilm study: {ws}/study.toml is replaced by {src}; points with the same scene are kept\n")
    prev.write_text(st.text)
    _write_json(ws / "study.json", {"source": src, "base_dir": base_dir, "name": st.name,
                                    "created": time.strftime("%Y-%m-%d %H:%M:%S")})
    return ws, st


def status_table(ws: Path, st: Study) -> list:
    now = time.time()
    out = []
    for p in st.points:
        s = read_status(ws / "points" / p.id)
        out.append({"point": p, "status": s, "state": effective_state(s, now)})
    return out


def format_status(ws: Path, st: Study) -> str:
    rows = status_table(ws, st)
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
    return "\n".join(lines)
