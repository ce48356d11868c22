"""Parameter studies and ensembles on Dask (``warpfilm study``), docs/studies.md.

A *study file* (TOML) names a base scene, overrides, axes (lists, linear or log ranges;
their product or a zip), replicas (seeds, written to ``dynamics.seed``), and which
observables to collect when. ``load_study`` validates it and expands it into *points*: one
complete scene (a dict, as a scene file would hold it) per axis combination × replica,
each named by a hash of that dict. ``run_study`` runs the points that are not done on a Dask
cluster (a ``LocalCluster`` by default, any scheduler with ``scheduler=``) into a workspace:

    DIR/study.toml            the study as given          DIR/study.json   where it came from
    DIR/points/<hash>/        one per point: scene.toml (the scene as run), run.h5,
                              status.json, observables.json, log.txt
    DIR/results.parquet       the tidy table (one row per point × time), also results.csv

Only small results travel: the run file stays where the worker wrote it. Re-running skips
done points and resumes interrupted ones from their checkpoints; a failing point records
its error and the others go on.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np

from .params import SECTIONS, ParameterError

_STUDY_TOP = {"name", "description", "scene", "set", "axis", "combine", "replicas", "seeds", "observe"}
_AXIS_KEYS = {"field", "values", "linear", "log", "label"}
_OBSERVE_KEYS = {"quantities", "times"}
HEARTBEAT_S = 10.0  # a running point rewrites its status this often
STALE_S = 60.0  # a "running" status older than this belongs to a dead worker

#: study observable → (table column, unit, what the scene needs: None, "stress" or "gel")
OBSERVABLES = {
    "count": ("count", "cells", None),
    "radius": ("radius_um", "um", None),
    "height": ("height_um", "um", None),
    "aspect_ratio": ("aspect_ratio", "1", None),
    "contact_angle": ("contact_angle_deg", "deg", "substrate"),
    "S": ("S", "1", None),
    "vertical_fraction": ("vertical_fraction", "1", None),
    "on_glass_fraction": ("on_glass_fraction", "1", "substrate"),
    "S_b": ("S_b", "1", None),
    "boundary_layer": ("boundary_layer_um", "um", None),
    "pressure": ("mean_pressure_Pa", "Pa", "stress"),
    "tau_eq": ("mean_tau_eq_Pa", "Pa", "stress"),
    "alignment": ("mean_alignment", "1", "stress"),
    "gel_displacement": ("gel_displacement_um", "um", "gel"),
}
#: S_b and the boundary layer need this many cells for a meaningful interface (as TimeSeries)
MIN_CELLS_BIPOLAR = 20


def studies_dir():
    from importlib.resources import files

    return files("warpfilm") / "studies"


def builtin_studies() -> dict:
    """Built-in study files (``warpfilm/studies/*.toml``) by name."""
    d = studies_dir()
    return {p.name[:-5]: p for p in sorted(d.iterdir(), key=lambda p: p.name) if p.name.endswith(".toml")}


# -------------------------------------------------------------------------------------------- study files
@dataclass
class Axis:
    field: str  # a scene field ("gel.modulus"), or "variant": named sets of overrides
    values: list  # the values; for a variant axis its labels
    label: str
    log: bool = False
    variants: dict | None = None  # variant label → ["section.key=value", ...]


@dataclass
class Point:
    """One run of a study: axis values, replica, seed and the complete scene data."""

    id: str
    index: int  # parameter combination (same for all replicas of it)
    replica: int
    seed: int
    values: dict  # axis field → value
    data: dict  # the complete scene, as a scene file would hold it


@dataclass
class Study:
    name: str
    description: str
    scene: str  # built-in scene name or absolute path
    overrides: list
    axes: list
    combine: str
    seeds: list
    quantities: list
    times: object  # "last", "every_frame" or a list of seconds
    text: str = ""
    points: list = field(default_factory=list)

    @property
    def columns(self) -> list:
        return [OBSERVABLES[q][0] for q in self.quantities]


def _where(src):
    return f"study {src}"


def _field_kind(key: str, src: str):
    """Python type of the scene field ``key`` (a dotted name) or a ParameterError naming it."""
    from .params import CellParams, CompressionParams, DynamicsParams, GelParams, NumericsParams, SubstrateParams
    from .scene import _RUN, _SEED

    classes = dict(zip(SECTIONS, (CellParams, SubstrateParams, GelParams, CompressionParams, DynamicsParams,
                                  NumericsParams)))
    parts = key.split(".")
    if len(parts) == 2 and parts[0] in classes:
        fields = {f.name: f for f in dataclasses.fields(classes[parts[0]])}
        if parts[1] not in fields:
            raise ParameterError(f"{_where(src)}: axis field {key!r} is not a parameter: {parts[0]} has "
                                 f"{', '.join(sorted(fields))}")
        return type(fields[parts[1]].default)
    if len(parts) == 2 and parts[0] == "run":
        if parts[1] not in _RUN:
            raise ParameterError(f"{_where(src)}: axis field {key!r} is not a run field: expected run.{', run.'.join(_RUN)}")
        return _RUN[parts[1]][0]
    if len(parts) == 2 and parts[0] == "box" and parts[1] in ("lo", "hi"):
        return list
    if len(parts) == 2 and parts[0] == "seed" and parts[1] in _SEED:
        return _SEED[parts[1]]
    if key == "effects":
        return list
    raise ParameterError(f"{_where(src)}: axis field {key!r} is not allowed: expected section.name of a parameter "
                         f"({', '.join(SECTIONS)}), run.<field>, seed.<field> or effects (see warpfilm params)")


def _variants(vals, where: str, src: str) -> dict:
    """A variant axis: tables {label = "...", set = ["section.key=value", ...]} (unique labels)."""
    out = {}
    for j, v in enumerate(vals):
        if not isinstance(v, dict) or set(v) - {"label", "set"} or not isinstance(v.get("label"), str):
            raise ParameterError(f"{where}.values[{j}] = {v!r} is not allowed: expected "
                                 f"{{label = \"...\", set = [\"section.key=value\", ...]}}")
        ov = v.get("set", [])
        if not isinstance(ov, list) or not all(isinstance(x, str) and "=" in x for x in ov):
            raise ParameterError(f"{where}.values[{j}].set = {ov!r} is not allowed: expected a list of "
                                 f"\"section.key=value\" strings")
        for x in ov:
            _field_kind(x.split("=", 1)[0].strip(), src)
        if v["label"] in out:
            raise ParameterError(f"{where}.values[{j}].label = {v['label']!r} is given twice")
        out[v["label"]] = list(ov)
    return out


def _range(spec, kind: str, where: str) -> list:
    if not isinstance(spec, dict) or set(spec) - {"start", "stop", "num"} or not {"start", "stop", "num"} <= set(spec):
        raise ParameterError(f"{where}.{kind} = {spec!r} is not allowed: expected {{start = ..., stop = ..., num = N}}")
    a, b, n = spec["start"], spec["stop"], spec["num"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"{where}.{kind}.num = {n!r} is not allowed: expected an integer >= 1")
    for k, v in (("start", a), ("stop", b)):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"{where}.{kind}.{k} = {v!r} is not allowed: expected a number")
        if kind == "log" and not v > 0:
            raise ParameterError(f"{where}.log.{k} = {v!r} is not allowed: a log range needs numbers > 0")
    vals = np.geomspace(a, b, n) if kind == "log" else np.linspace(a, b, n)
    return [float(f"{v:.12g}") for v in vals]  # 2e4, not 20000.000000000004


def _set_field(data: dict, key: str, value):
    d = data
    parts = key.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = copy.deepcopy(value)


def point_id(data: dict) -> str:
    """Hash (12 hex digits) of a complete scene: the name of its workspace directory."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_study(name_or_path, base_dir=None) -> Study:
    """Read and validate a study file (a built-in name or a path) and expand its points.
    Errors are ``ParameterError`` naming the field and what is allowed."""
    from .scene import apply_overrides, builtin_scenes, scene_from_dict

    name_or_path = str(name_or_path)
    builtin = builtin_studies()
    if name_or_path in builtin:
        text = builtin[name_or_path].read_text()
        src, here = name_or_path, None
    else:
        p = Path(name_or_path)
        if not p.is_file():
            raise ParameterError(f"study {name_or_path!r} is neither a built-in study ({', '.join(builtin)}) nor a file")
        text, src, here = p.read_text(), str(p), p.resolve().parent
    if base_dir is not None:
        here = Path(base_dir)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{_where(src)}: {e}") from None
    for k in d:
        if k not in _STUDY_TOP:
            raise ParameterError(f"{_where(src)}: {k} is not a study field: expected one of {', '.join(sorted(_STUDY_TOP))}")
    if "scene" not in d or not isinstance(d["scene"], str):
        raise ParameterError(f"{_where(src)}: scene = {d.get('scene')!r} is not allowed: expected a built-in scene "
                             f"name ({', '.join(builtin_scenes())}) or a path to a scene file")
    scene = d["scene"]
    if scene in builtin_scenes():
        scene_path = builtin_scenes()[scene]
    else:
        scene_path = Path(scene) if Path(scene).is_absolute() or here is None else here / scene
        if not scene_path.is_file():
            raise ParameterError(f"{_where(src)}: scene = {scene!r} is neither a built-in scene "
                                 f"({', '.join(builtin_scenes())}) nor a file")
        scene = str(scene_path.resolve())
    try:
        base = tomllib.loads(Path(scene_path).read_text())
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{_where(src)}: scene file {scene_path}: {e}") from None
    overrides = d.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(s, str) for s in overrides):
        raise ParameterError(f"{_where(src)}: set = {overrides!r} is not allowed: expected a list of "
                             f"\"section.key=value\" strings (as warpfilm run --set)")
    try:
        base = apply_overrides(base, overrides)
        scene_from_dict(copy.deepcopy(base))
    except ParameterError as e:
        raise ParameterError(f"{_where(src)}: the base scene with set = [...]: {e}") from None

    axes_in = d.get("axis", [])
    if isinstance(axes_in, dict):
        axes_in = [axes_in]
    if not isinstance(axes_in, list):
        raise ParameterError(f"{_where(src)}: axis = {axes_in!r} is not allowed: expected [[axis]] tables")
    axes = []
    for i, a in enumerate(axes_in):
        where = f"{_where(src)}: axis[{i}]"
        if not isinstance(a, dict):
            raise ParameterError(f"{where} = {a!r} is not allowed: expected a table with field and values/linear/log")
        for k in a:
            if k not in _AXIS_KEYS:
                raise ParameterError(f"{where}.{k} is not an axis field: expected one of {', '.join(sorted(_AXIS_KEYS))}")
        if not isinstance(a.get("field"), str):
            raise ParameterError(f"{where}.field = {a.get('field')!r} is not allowed: expected a scene field such as "
                                 f"\"gel.modulus\"")
        kind = None if a["field"] == "variant" else _field_kind(a["field"], src)
        given = [k for k in ("values", "linear", "log") if k in a]
        if len(given) != 1:
            raise ParameterError(f"{where} ({a['field']}): give exactly one of values = [...], linear = {{...}}, "
                                 f"log = {{...}}; got {', '.join(given) or 'none'}")
        if "values" in a:
            vals = a["values"]
            if not isinstance(vals, list) or not vals:
                raise ParameterError(f"{where}.values = {vals!r} is not allowed: expected a non-empty list")
            if a["field"] == "variant":
                variants = _variants(vals, where, src)
                vals = list(variants)
        elif a["field"] == "variant":
            raise ParameterError(f"{where}: a variant axis takes values = [{{label = ..., set = [...]}}, ...]")
        else:
            vals = _range(a[given[0]], given[0], where)
            if kind is int:
                vals = [round(v) for v in vals]
        if any(a2.field == a["field"] for a2 in axes):
            raise ParameterError(f"{where}.field = {a['field']!r} is given twice")
        if a["field"] == "dynamics.seed":
            raise ParameterError(f"{where}.field = 'dynamics.seed' is not allowed: use replicas or seeds")
        pos = [v for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)]
        is_log = "log" in a or (len(pos) == len(vals) and min(pos) > 0 and max(pos) / min(pos) >= 100)
        axes.append(Axis(a["field"], vals, str(a.get("label", a["field"])), is_log,
                         variants if a["field"] == "variant" else None))
    combine = d.get("combine", "product")
    if combine not in ("product", "zip"):
        raise ParameterError(f"{_where(src)}: combine = {combine!r} is not allowed: expected 'product' or 'zip'")
    if combine == "zip" and len({len(a.values) for a in axes}) > 1:
        raise ParameterError(f"{_where(src)}: combine = 'zip' needs axes of equal length; got "
                             + ", ".join(f"{a.field}: {len(a.values)}" for a in axes))
    if "seeds" in d and "replicas" in d:
        raise ParameterError(f"{_where(src)}: give replicas = N or seeds = [...], not both")
    if "seeds" in d:
        seeds = d["seeds"]
        if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and not isinstance(s, bool)
                                                                and 0 <= s < 2**31 for s in seeds):
            raise ParameterError(f"{_where(src)}: seeds = {seeds!r} is not allowed: expected a non-empty list of "
                                 f"integers in [0, 2^31)")
        if len(set(seeds)) != len(seeds):
            raise ParameterError(f"{_where(src)}: seeds = {seeds!r} repeats a seed")
    else:
        n = d.get("replicas", 1)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"{_where(src)}: replicas = {n!r} is not allowed: expected an integer >= 1")
        first = int(base.get("dynamics", {}).get("seed", 1))
        seeds = list(range(first, first + n))

    obs = d.get("observe", {})
    if not isinstance(obs, dict):
        raise ParameterError(f"{_where(src)}: observe = {obs!r} is not allowed: expected a table [observe]")
    for k in obs:
        if k not in _OBSERVE_KEYS:
            raise ParameterError(f"{_where(src)}: observe.{k} is not allowed: expected quantities, times")
    effects = base.get("effects") or []
    from .model import DEFAULT_EFFECTS

    effects = effects or list(DEFAULT_EFFECTS)
    has = {"stress": "stress" in effects, "gel": "gel" in effects, "substrate": "substrate" in effects, None: True}
    default_q = [q for q, (_, _, need) in OBSERVABLES.items() if has[need]]
    quantities = obs.get("quantities", default_q)
    if not isinstance(quantities, list) or not quantities:
        raise ParameterError(f"{_where(src)}: observe.quantities = {quantities!r} is not allowed: expected a list "
                             f"from {', '.join(OBSERVABLES)}")
    for q in quantities:
        if q not in OBSERVABLES:
            raise ParameterError(f"{_where(src)}: observe.quantities: {q!r} is not an observable: expected any of "
                                 f"{', '.join(OBSERVABLES)}")
        need = OBSERVABLES[q][2]
        if not has[need]:
            raise ParameterError(f"{_where(src)}: observe.quantities: {q!r} needs the scene to declare the {need!r} "
                                 f"effect (add it with set = [\"effects=[...]\"] or drop {q!r})")
    times = obs.get("times", "last")
    if isinstance(times, list):
        if not times or not all(isinstance(t, (int, float)) and not isinstance(t, bool) and t >= 0 for t in times):
            raise ParameterError(f"{_where(src)}: observe.times = {times!r} is not allowed: expected \"last\", "
                                 f"\"every_frame\" or a list of times >= 0 in s")
        times = sorted(float(t) for t in times)
    elif times not in ("last", "every_frame"):
        raise ParameterError(f"{_where(src)}: observe.times = {times!r} is not allowed: expected \"last\", "
                             f"\"every_frame\" or a list of times in s")

    st = Study(str(d.get("name", Path(src).stem)), str(d.get("description", "")), scene, list(overrides), axes,
               combine, seeds, list(quantities), times, text)
    combos = (zip(*[a.values for a in axes]) if combine == "zip" else itertools.product(*[a.values for a in axes])) \
        if axes else [()]
    seen = {}
    for k, combo in enumerate(combos):
        for r, seed in enumerate(seeds):
            data = copy.deepcopy(base)
            values = {}
            for a, v in zip(axes, combo):
                if a.variants is not None:
                    data = apply_overrides(data, a.variants[v])
                else:
                    _set_field(data, a.field, v)
                values[a.field] = v
            _set_field(data, "dynamics.seed", seed)
            pid = point_id(data)
            if pid in seen:
                raise ParameterError(f"{_where(src)}: points {seen[pid]} and {(k, r)} are the same scene "
                                     f"(repeated axis values?)")
            seen[pid] = (k, r)
            st.points.append(Point(pid, k, r, seed, values, data))
    return st


# -------------------------------------------------------------------------------------------- scene.toml
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def scene_toml(data: dict) -> str:
    """A scene dict as a scene file (``warpfilm run scene.toml`` runs it again)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------------------------------- one point
def _write_json(path: Path, obj):
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.{threading.get_ident()}")
    tmp.write_text(json.dumps(obj, indent=1, default=float))
    os.replace(tmp, path)


def read_status(pdir: Path) -> dict:
    try:
        return json.loads((Path(pdir) / "status.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {"state": "left"}


def effective_state(status: dict, now: float | None = None) -> str:
    """done, failed, running (heartbeat fresh), interrupted (a dead worker's run) or left."""
    s = status.get("state", "left")
    if s == "running" and (now or time.time()) - status.get("heartbeat", 0) > STALE_S:
        return "interrupted"
    return s


def _frames_at(frames, times, settings):
    """(requested time [s], frame or None) for each time the study asks for."""
    if not frames:
        return []
    if times == "last":
        return [(settings.get("duration", frames[-1].time), frames[-1])]
    if times == "every_frame":
        return [(f.time, f) for f in frames]
    tol = max(0.5 * (settings.get("frame_interval") or 0.0), 1.0)
    ft = np.array([f.time for f in frames])
    out = []
    for t in times:
        k = int(np.argmin(np.abs(ft - t)))
        out.append((t, frames[k] if abs(ft[k] - t) <= tol else None))
    return out


def observe_run(run, quantities, times) -> list:
    """Rows {time_h, frame_time_h, <columns>} of a run file's frames at the study's times."""
    from .analysis import BipolarOrder, Interface, Nematic, Shape, StressInvariants
    from .observables import GelDisplacement, OnGlass

    scene = run.scene
    on_sub = "substrate" in scene.effects
    frames = run.frames
    gd = None
    if "gel_displacement" in quantities and frames and frames[0].gel is not None:
        gd = GelDisplacement(frames[0].gel["position"], scene.seeds["position"][0],
                             scene.params.gel.void_radius + 2.0)
    rows = []
    for t, fr in _frames_at(frames, times, run.settings):
        row = {"time_h": t / 3600.0, "frame_time_h": fr.time / 3600.0 if fr is not None else float("nan")}
        row.update({OBSERVABLES[q][0]: float("nan") for q in quantities})
        if fr is not None:
            c = fr.cells
            n = len(c["length"])
            want = set(quantities)
            if "count" in want:
                row["count"] = n
            if n:
                if want & {"radius", "height", "aspect_ratio", "contact_angle", "vertical_fraction"}:
                    sh = Shape(on_substrate=on_sub).compute(fr)
                    vals = {"radius": sh.radius, "height": sh.height, "aspect_ratio": sh.aspect_ratio,
                            "contact_angle": sh.contact_angle, "vertical_fraction": sh.vertical_fraction}
                    for q in want & set(vals):
                        row[OBSERVABLES[q][0]] = float(vals[q])
                if "S" in want:
                    row["S"] = float(Nematic(on_substrate=on_sub).compute(fr).order)
                if "on_glass_fraction" in want:
                    row["on_glass_fraction"] = OnGlass().compute(fr).fraction
                if want & {"S_b", "boundary_layer"} and n >= MIN_CELLS_BIPOLAR:
                    b = BipolarOrder(Interface(on_substrate=on_sub)).compute(fr)
                    row["S_b"], row["boundary_layer_um"] = float(b.order), float(b.boundary_layer)
                if want & {"pressure", "tau_eq", "alignment"} and "stress" in c:
                    si = StressInvariants().compute(fr)
                    for q, v in (("pressure", si.pressure), ("tau_eq", si.tau_eq), ("alignment", si.alignment)):
                        row[OBSERVABLES[q][0]] = float(np.mean(v))
            if gd is not None and fr.gel is not None:
                row["gel_displacement_um"] = gd.compute(fr).mean
        keep = {"time_h", "frame_time_h", *(OBSERVABLES[q][0] for q in quantities)}
        rows.append({k: v for k, v in row.items() if k in keep})
    return rows


class _Heartbeat:
    def __init__(self, pdir: Path, status: dict):
        self.pdir, self.status = pdir, status
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self.stop.wait(HEARTBEAT_S):
            self.status["heartbeat"] = time.time()
            _write_json(self.pdir / "status.json", self.status)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()


def run_point(pdir, data: dict, quantities, times, device=None) -> dict:
    """Run (or resume) one point in its directory and write its observables; returns the
    small result {id, state, error, wall_s, rows}. Runs on a Dask worker; never raises for
    a failing point (its error is recorded in status.json)."""
    from .io import open_run
    from .runner import default_device, resume, start
    from .scene import scene_from_dict

    pdir = Path(pdir)
    pdir.mkdir(parents=True, exist_ok=True)
    old = read_status(pdir)
    if old.get("state") == "done":  # a task rescheduled after its worker died may find it done
        return {"id": pdir.name, "state": "done", "wall_s": old.get("wall_s"),
                "rows": json.loads((pdir / "observables.json").read_text())}
    dev = device if device not in (None, "auto", "cuda") else ("cuda:0" if device == "cuda" else default_device())
    status = {"state": "running", "id": pdir.name, "host": socket.gethostname(), "pid": os.getpid(),
              "device": dev, "started": time.time(), "heartbeat": time.time(),
              "attempt": int(old.get("attempt", 0)) + 1, "resumed": False, "software": _software()}
    worker = _worker_name()
    if worker is not None:
        status["worker"] = str(worker)
    _write_json(pdir / "status.json", status)
    out = pdir / "run.h5"
    t0 = time.perf_counter()
    try:
        (pdir / "scene.toml").write_text(scene_toml(data))
        with open(pdir / "log.txt", "a") as log, _Heartbeat(pdir, status):
            log.write(f"--- attempt {status['attempt']} on {status['host']} pid {status['pid']} device {dev} "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n")
            log.flush()
            scene = scene_from_dict(copy.deepcopy(data), scene_toml(data))
            has_ck = False
            if out.exists():
                try:
                    with open_run(out) as r:
                        has_ck = r.checkpoint() is not None
                except (ValueError, OSError, KeyError):
                    has_ck = False
            _break_foreign_lock(out, old, log)
            if has_ck:
                status["resumed"] = True
                stats = resume(out, device=dev, progress=False, stream=log)
            else:
                stats = start(scene, out, device=dev, overwrite=True, progress=False, stream=log)
        with open_run(out) as r:
            rows = observe_run(r, quantities, times)
        _write_json(pdir / "observables.json", rows)
        status.update(state="done", finished=time.time(), wall_s=time.perf_counter() - t0,
                      stepping_s=stats["wall_s"], steps=stats["steps"], cells=stats["cells"])
        status.pop("heartbeat", None)
        _write_json(pdir / "status.json", status)
        return {"id": pdir.name, "state": "done", "wall_s": status["wall_s"], "rows": rows}
    except Exception as e:  # a failing point records its error; the study goes on
        msg = f"{type(e).__name__}: {e}".strip()
        with open(pdir / "log.txt", "a") as log:
            log.write(traceback.format_exc())
        status.update(state="failed", error=msg, finished=time.time(), wall_s=time.perf_counter() - t0)
        status.pop("heartbeat", None)
        _write_json(pdir / "status.json", status)
        return {"id": pdir.name, "state": "failed", "error": msg, "wall_s": status["wall_s"], "rows": []}


def _break_foreign_lock(out: Path, old: dict, log):
    """The writer lock of this point's previous attempt on another host: Dask rescheduled the
    point because that worker died, but the lock (``warpfilm.io.WriterLock``) can only check
    writers on its own host. Once the previous attempt's heartbeat is older than STALE_S, its
    writer is gone: remove the lock (a lock of any other writer is left alone)."""
    from .io import lock_path

    lock = lock_path(out)
    try:
        other = json.loads(lock.read_text())
    except (OSError, ValueError):
        return
    if other.get("host") == socket.gethostname() or old.get("state") != "running":
        return  # the same host: WriterLock itself tells a dead writer from a live one
    if (other.get("host"), other.get("pid")) != (old.get("host"), old.get("pid")):
        return
    wait = STALE_S - (time.time() - float(old.get("heartbeat", 0.0)))
    if wait > 0:
        log.write(f"waiting {wait:.0f} s for the heartbeat of the previous attempt (pid {other.get('pid')} on "
                  f"{other.get('host')}) to go stale before taking over its run file\n")
        log.flush()
        time.sleep(wait)
    log.write(f"removed the writer lock of the previous attempt (pid {other.get('pid')} on {other.get('host')}, "
              f"no heartbeat for {STALE_S:.0f} s)\n")
    lock.unlink(missing_ok=True)


def _software() -> str:
    """warpfilm's version and, in a git checkout, its commit (+dirty): points are named by
    their scene, not by the code, so the status says which code ran them."""
    import subprocess

    from . import __version__

    try:
        here = Path(__file__).resolve().parent
        rev = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return f"warpfilm {__version__}" + (f" ({rev})" if rev else "")


def _worker_name():
    try:
        from distributed import get_worker

        return get_worker().name
    except (ImportError, ValueError):
        return None


# -------------------------------------------------------------------------------------------- workspace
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
            extra = f"on {s.get('worker') or s.get('host')} since {time.strftime('%H:%M:%S', time.localtime(s['started']))}"
        lines.append(f"  {p.id}  {r['state']:11s} {vals} seed={p.seed}  {extra}")
    return "\n".join(lines)


# -------------------------------------------------------------------------------------------- cluster
def gpu_count() -> int:
    try:
        import warp as wp

        wp.init()
        return wp.get_cuda_device_count()
    except Exception:  # noqa: BLE001 (no CUDA driver)
        return 0


def local_cluster(workers: int | None = None, device: str | None = None, runs_per_gpu: int = 1,
                  dashboard_address: str = ":8787"):
    """One worker per GPU, each pinned to its device (CUDA_VISIBLE_DEVICES) and holding the
    resource GPU=1; or ``workers`` single-thread CPU workers (default: one per core)."""
    import logging

    from distributed import LocalCluster, Nanny, Scheduler, SpecCluster

    ngpu = 0 if device == "cpu" else gpu_count()
    if ngpu:
        n = min(ngpu, workers or ngpu)
        specs = {f"gpu{i}": {"cls": Nanny, "options": {"nthreads": runs_per_gpu, "resources": {"GPU": 1},
                                                         "env": {"CUDA_VISIBLE_DEVICES": str(i)}, "memory_limit": 0,
                                                         "silence_logs": logging.WARNING}}
                 for i in range(n)}
        return SpecCluster(workers=specs, scheduler={"cls": Scheduler, "options": {
            "dashboard_address": dashboard_address}}, silence_logs=logging.WARNING), "cuda"
    n = workers or os.cpu_count() or 1
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=dashboard_address,
                        memory_limit=0, silence_logs=logging.WARNING), "cpu"


@dataclass
class StudyResult:
    workspace: Path
    submitted: int
    done: int
    failed: int
    left: int
    table: Path | None


def run_study(study_src, out=None, *, workers=None, scheduler=None, client=None, device=None, runs_per_gpu=1,
              retry_failed=False, stream=sys.stderr, progress_interval=30.0, dashboard_address=":8787") -> StudyResult:
    """Run every point of a study that is not done (see the module docstring) and write the
    table. ``study_src``: a study file / built-in name (with ``out``) or a workspace.
    ``client``: an existing ``distributed.Client``; ``scheduler``: an address; else a
    ``LocalCluster``. ``device``: cpu, cuda (each worker's own GPU) or None (auto)."""
    if out is None:
        if not Path(study_src).is_dir():
            raise ParameterError(f"warpfilm study {study_src}: give --out DIR, the workspace for its points")
        ws, st = open_workspace(study_src)
    else:
        ws, st = prepare_workspace(study_src, out)
    states = status_table(ws, st)
    todo = [r["point"] for r in states if r["state"] in ("left", "interrupted", "running")
            or (retry_failed and r["state"] == "failed")]
    running_elsewhere = [r["point"].id for r in states if r["state"] == "running"]
    ndone = sum(r["state"] == "done" for r in states)
    stream.write(f"warpfilm study {st.name}: {len(st.points)} points, {ndone} done, "
                 f"{sum(r['state'] == 'failed' for r in states)} failed, {len(todo)} to run in {ws}\n")
    if running_elsewhere:
        stream.write(f"  note: {len(running_elsewhere)} points look running (fresh heartbeat); if another "
                     f"warpfilm study works on this workspace, stop one of them\n")
    if todo:
        _submit(ws, st, todo, workers, scheduler, client, device, runs_per_gpu, stream, progress_interval,
                dashboard_address)
    table = write_table(ws, st)
    final = status_table(ws, st)
    res = StudyResult(ws, len(todo), sum(r["state"] == "done" for r in final),
                      sum(r["state"] == "failed" for r in final),
                      sum(r["state"] not in ("done", "failed") for r in final), table)
    stream.write(f"study {st.name}: {res.done} done, {res.failed} failed, {res.left} left; table {table} "
                 f"(and .csv); figures: warpfilm study-report {ws}\n")
    return res


def _submit(ws, st, todo, workers, scheduler, client, device, runs_per_gpu, stream, progress_interval,
            dashboard_address):
    from distributed import Client, wait

    own = []
    if client is None:
        if scheduler:
            client = Client(scheduler)
            dev_kind = device or "auto"
        else:
            cluster, dev_kind = local_cluster(workers, device, runs_per_gpu, dashboard_address)
            own.append(cluster)
            client = Client(cluster)
            if device is None:
                device = dev_kind
        own.insert(0, client)
    try:
        info = client.scheduler_info()
        wk = info.get("workers", {})
        gpu_workers = [w for w in wk.values() if w.get("resources", {}).get("GPU")]
        use_gpu_resource = device != "cpu" and bool(gpu_workers)
        if device not in (None, "cpu", "auto") and not gpu_workers and wk:
            stream.write("  note: no worker declares the GPU resource (start workers with --resources GPU=1); "
                         "runs are not kept from sharing a GPU\n")
        slots = len(gpu_workers) * runs_per_gpu if use_gpu_resource else sum(w.get("nthreads", 1) for w in wk.values())
        dash = client.dashboard_link
        import importlib.util

        dash_note = "" if importlib.util.find_spec("bokeh") else " (pip install bokeh to serve it)"
        stream.write(f"  scheduler {client.scheduler.address}, {len(wk)} workers, {slots} runs at a time; "
                     f"dashboard {dash}{dash_note}\n")
        resources = {"GPU": 1.0 / runs_per_gpu} if use_gpu_resource else None
        futs = {}
        for p in todo:
            f = client.submit(run_point, str(ws / "points" / p.id), p.data, st.quantities, st.times,
                              device if device not in ("auto",) else None, key=f"warpfilm-{st.name}-{p.id}",
                              resources=resources, pure=False, retries=0)
            futs[f] = p
        _progress(ws, st, futs, slots, stream, progress_interval, wait)
    finally:
        for o in own:
            o.close()


def _progress(ws, st, futs, slots, stream, interval, wait):
    t0 = time.time()
    pending = set(futs)
    walls = []
    nfail = 0
    total = len(futs)
    while pending:
        try:
            res = wait(list(pending), timeout=interval, return_when="FIRST_COMPLETED")
            finished, pending = set(res.done), set(res.not_done)
        except TimeoutError:
            finished = set()
        for f in finished:
            p = futs[f]
            try:
                r = f.result()
            except Exception as e:  # noqa: BLE001 (worker lost too often, cancelled...)
                r = {"state": "failed", "error": f"{type(e).__name__}: {e}"}
                pdir = ws / "points" / p.id
                s = read_status(pdir)
                s.update(state="failed", error=r["error"], finished=time.time())
                pdir.mkdir(parents=True, exist_ok=True)
                _write_json(pdir / "status.json", s)
            if r["state"] == "done":
                walls.append(r.get("wall_s") or 0.0)
            else:
                nfail += 1
                stream.write(f"  point {p.id} ({_label(p)}) failed: {r.get('error')}\n")
        ndone = len(walls)
        running = sum(effective_state(read_status(ws / "points" / futs[f].id)) == "running" for f in pending)
        left = total - ndone - nfail - running
        eta = ""
        if walls and left + running:
            eta = f", ETA {_hms(np.mean(walls) * (left + 0.5 * running) / max(slots, 1))}"
        stream.write(f"  [{_hms(time.time() - t0)}] done {ndone}/{total}, running {running}, failed {nfail}, "
                     f"left {left}{eta}\n")
        stream.flush()


def _label(p: Point) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in p.values.items()) + f", seed {p.seed}"


def _hms(s: float) -> str:
    s = round(float(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# -------------------------------------------------------------------------------------------- the table
def table_rows(ws: Path, st: Study) -> list:
    """One row per point × time (one row per failed or unfinished point, its observables NaN)."""
    rows = []
    for p in st.points:
        pdir = ws / "points" / p.id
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


# -------------------------------------------------------------------------------------------- statistics
def _betacf(a, b, x):
    """Continued fraction of the regularised incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-15:
            break
    return h


def _betai(a, b, x):
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log(1.0 - x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """CDF of Student's t distribution with ``df`` degrees of freedom."""
    x = df / (df + t * t)
    p = 0.5 * _betai(0.5 * df, 0.5, x)
    return 1.0 - p if t > 0 else p


def t_quantile(q: float, df: float) -> float:
    """Quantile of Student's t (bisection on ``t_cdf``; 1e-10 relative)."""
    if not 0.0 < q < 1.0 or not df > 0:
        return float("nan")
    if q < 0.5:
        return -t_quantile(1.0 - q, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < q:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < q:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def mean_ci(values, level: float = 0.95) -> tuple[float, float, int]:
    """Mean, half-width of its two-sided t confidence interval, and n of the finite values
    (half-width NaN for n < 2)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), 0
    if n == 1:
        return float(v[0]), float("nan"), 1
    half = t_quantile(0.5 + level / 2, n - 1) * v.std(ddof=1) / math.sqrt(n)
    return float(v.mean()), float(half), n


def diff_ci(a, b, level: float = 0.95) -> tuple[float, float]:
    """Difference of means mean(a) − mean(b) and the half-width of its Welch t interval."""
    a = np.asarray([x for x in a if np.isfinite(x)], dtype=np.float64)
    b = np.asarray([x for x in b if np.isfinite(x)], dtype=np.float64)
    if len(a) < 2 or len(b) < 2:
        return (float(a.mean() - b.mean()) if len(a) and len(b) else float("nan")), float("nan")
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se2 = va + vb
    if se2 == 0:
        return float(a.mean() - b.mean()), 0.0
    df = se2 ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    return float(a.mean() - b.mean()), float(t_quantile(0.5 + level / 2, df) * math.sqrt(se2))


# -------------------------------------------------------------------------------------------- report
def report(ws, out=None) -> list:
    """Figures of each observable against each axis (replica mean, 95% t interval) and
    summary.csv (mean, CI half-width, n per setting and time) into ``out`` (DIR/report)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ws = Path(ws)
    if not (ws / "results.parquet").exists():
        raise ParameterError(f"{ws}: no results.parquet; run warpfilm study {ws} first")
    tab, meta = read_table(ws)
    out = Path(out) if out else ws / "report"
    out.mkdir(parents=True, exist_ok=True)
    axes = meta["axes"]
    ok = tab["status"] == "done"
    times = sorted({round(float(t), 6) for t in tab["time_h"][ok] if np.isfinite(float(t))})
    if len(times) > 4:
        times = [times[round(k)] for k in np.linspace(0, len(times) - 1, 4)]
    tkey = np.array([round(float(t), 6) if np.isfinite(float(t)) else np.nan for t in tab["time_h"]])
    summary = []
    files = []
    xs_all = axes or ["point"]
    for col in meta["columns"]:
        fig, axs = plt.subplots(1, len(xs_all), figsize=(4.6 * len(xs_all), 3.6), squeeze=False)
        for ax, xa in zip(axs[0], xs_all):
            others = [a for a in axes if a != xa]
            groups = {}
            for i in np.flatnonzero(ok):
                if tkey[i] not in times:
                    continue
                key = (tuple(tab[a][i] for a in others), tkey[i])
                groups.setdefault(key, {}).setdefault(tab[xa][i], []).append(float(tab[col][i]))
            for (oth, t), byx in sorted(groups.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
                xs = _sorted_x(byx)
                stats = [mean_ci(byx[x]) for x in xs]
                for x, (m, h, n) in zip(xs, stats):
                    if xa == xs_all[0]:
                        summary.append({**dict(zip(others, oth)), xa: x, "time_h": t, "observable": col, "mean": m,
                                        "ci95": h, "n": n})
                lab = ", ".join(f"{a}={v:g}" if isinstance(v, float) else f"{a}={v}" for a, v in zip(others, oth))
                lab = (lab + ", " if lab else "") + f"t={t:g} h"
                xp = _xplot(xs)
                m = np.array([s[0] for s in stats])
                h = np.array([s[1] for s in stats])
                ax.errorbar(xp, m, yerr=np.where(np.isfinite(h), h, 0.0), marker="o", ms=4, capsize=3, label=lab)
                if not all(isinstance(x, (int, float)) for x in xs):
                    ax.set_xticks(xp, [str(x) for x in xs])
            if xa in meta.get("log_axes", []):
                ax.set_xscale("log")
            unit = meta["units"].get(col, "")
            ax.set(xlabel=xa, ylabel=f"{col}" + (f" [{unit}]" if unit not in ("", "1") else ""))
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        fig.suptitle(f"{meta['study']}: {col}, replica mean ± 95% CI (t)", fontsize=9)
        fig.tight_layout()
        f = out / f"{col}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        files.append(f)
    import csv

    with open(out / "summary.csv", "w", newline="") as fh:
        keys = list(dict.fromkeys(k for r in summary for k in r))
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(summary)
    files.append(out / "summary.csv")
    return files


def _sorted_x(byx):
    xs = list(byx)
    try:
        return sorted(xs)
    except TypeError:
        return sorted(xs, key=str)


def _xplot(xs):
    if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs):
        return np.asarray(xs, dtype=float)
    return np.arange(len(xs), dtype=float)
