"""The tidy table of a study: one row per point x time (Parquet and CSV)."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .spec import OBSERVABLES, Study
from .status import effective_state, read_status


def table_rows(ws: Path, st: Study) -> list:
    """One row per point × time (one row per failed or unfinished point, its observables NaN)."""
    from .workspace import locate

    rows = []
    where = locate(ws, st)  # an older workspace's directories too (named by the scene as written)
    for p in st.points:
        pdir = where[p.id]
        s = read_status(pdir)
        state = effective_state(s)
        head = {"study": st.name, "point": p.index, "run_id": p.id, "replica": p.replica, "seed": p.seed,
                **{a.field: p.values[a.field] for a in st.axes}, "status": state, "error": s.get("error", "")}
        tail = {"wall_s": s.get("wall_s", float("nan")) if state == "done" else float("nan"),
                "stepping_s": s.get("stepping_s", float("nan")) if state == "done" else float("nan"),
                "steps": s.get("steps", -1), "device": s.get("device", "")}
        obs = []
        if state == "done":
            try:
                obs = json.loads((pdir / "observables.json").read_text())
            except (FileNotFoundError, json.JSONDecodeError):
                obs = []
        if not obs:
            obs = [{"time_h": float("nan"), "frame_time_h": float("nan"), **{c: float("nan") for c in st.columns}}]
        for o in obs:
            rows.append({**head, "time_h": o["time_h"], "frame_time_h": o["frame_time_h"],
                         **{c: o.get(c, float("nan")) for c in st.columns}, **tail})
    return rows


def _arrow_table(rows: list):
    import pyarrow as pa

    cols = list(rows[0]) if rows else []
    arrays = []
    for c in cols:
        vals = [r.get(c) for r in rows]
        try:
            arrays.append(pa.array(vals))
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays.append(pa.array([json.dumps(v) if not isinstance(v, str) else v for v in vals]))
    return pa.table(dict(zip(cols, arrays)))


def write_table(ws: Path, st: Study) -> Path:
    """DIR/results.parquet and DIR/results.csv from the workspace (its files are the truth)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    t = _arrow_table(table_rows(ws, st))
    meta = {"study": st.name, "axes": [a.field for a in st.axes], "log_axes": [a.field for a in st.axes if a.log],
            "columns": st.columns, "units": {OBSERVABLES[q][0]: OBSERVABLES[q][1] for q in st.quantities},
            "written": time.strftime("%Y-%m-%d %H:%M:%S")}
    t = t.replace_schema_metadata({"warpfilm_study": json.dumps(meta)})
    pq.write_table(t, ws / "results.parquet")
    pcsv.write_csv(t, ws / "results.csv")
    return ws / "results.parquet"


def read_table(ws) -> tuple[dict, dict]:
    """The study table as {column: numpy array} and its metadata."""
    import pyarrow.parquet as pq

    t = pq.read_table(Path(ws) / "results.parquet")
    meta = json.loads(t.schema.metadata[b"warpfilm_study"])
    return {c: np.asarray(t.column(c).to_pylist(), dtype=object) for c in t.column_names}, meta
