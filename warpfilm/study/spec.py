"""Study files: validation and expansion into points (one complete scene each, named by the
hash of its resolved scene, defaults filled in: ``point_id``); the scene of a point written
back as a scene file."""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np

from ..params import SECTIONS, ParameterError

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
    data_id: str = ""  # the hash of ``data`` as written (the id of older workspaces, ``data_id``)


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
    from ..params import CellParams, CompressionParams, DynamicsParams, GelParams, NumericsParams, SubstrateParams
    from ..scene import _RUN, _SEED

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
            raise ParameterError(f"{_where(src)}: axis field {key!r} is not a run field: expected "
                                 f"run.{', run.'.join(_RUN)}")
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


def data_id(data: dict) -> str:
    """Hash (12 hex digits) of a scene *as written* (the dict a scene file holds, without its
    defaults): the name a point's directory had before issue 39 (``point_id``), kept to find
    and migrate the points of older workspaces."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (tuple, set, frozenset)):
        return list(v)
    return float(v)


def canonical_json(obj) -> str:
    """``obj`` as canonical JSON: sorted keys, no spaces, arrays as lists, floats as ``repr``
    (shortest round trip), so equal content always gives the same text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)


def resolved_scene(data: dict) -> dict:
    """Every field of a scene that reaches the simulation, its defaults filled in: the
    parameters (``Parameters.to_dict``: every field of every section), the effects (sorted),
    the box, the seed cells (positions, directors, lengths, …) and the run's cadence
    (``Scene.settings``: duration, frame_interval, stop_count, checkpoint_every, gel_every).
    Left out: the scene's name and description, ``run.capacity`` (a first allocation,
    grown as needed) and the parameters added later that hold their old-behaviour default
    (``params.identity_parameters``). Raises ``ParameterError`` for an invalid scene."""
    from ..params import identity_parameters
    from ..scene import scene_from_dict

    sc = scene_from_dict(copy.deepcopy(data))
    return json.loads(canonical_json({
        "parameters": identity_parameters(sc.params.to_dict()), "effects": sorted(sc.effects),
        "box": {"lo": list(sc.box.lo), "hi": list(sc.box.hi)},
        "seeds": {k: np.asarray(v).tolist() for k, v in sorted(sc.seeds.items())},
        "run": sc.settings()}))


def content_id(resolved: dict) -> str:
    """Hash (12 hex digits) of a resolved scene (``resolved_scene``), as canonical JSON."""
    return hashlib.sha256(canonical_json(resolved).encode()).hexdigest()[:12]


def point_id(data: dict) -> str:
    """A point's id, the name of its workspace directory: the hash of its *resolved* scene
    (``content_id(resolved_scene(data))``), so a scene whose defaults changed is a new point.
    An invalid scene (it fails when run, recording its error) is named by ``data_id``."""
    try:
        return content_id(resolved_scene(data))
    except ParameterError:
        return data_id(data)


def load_study(name_or_path, base_dir=None) -> Study:
    """Read and validate a study file (a built-in name or a path) and expand its points.
    Errors are ``ParameterError`` naming the field and what is allowed."""
    from ..scene import apply_overrides, builtin_scenes, scene_from_dict

    name_or_path = str(name_or_path)
    builtin = builtin_studies()
    if name_or_path in builtin:
        text = builtin[name_or_path].read_text()
        src, here = name_or_path, None
    else:
        p = Path(name_or_path)
        if not p.is_file():
            raise ParameterError(f"study {name_or_path!r} is neither a built-in study ({', '.join(builtin)}) "
                                 f"nor a file")
        text, src, here = p.read_text(), str(p), p.resolve().parent
    if base_dir is not None:
        here = Path(base_dir)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{_where(src)}: {e}") from None
    for k in d:
        if k not in _STUDY_TOP:
            raise ParameterError(f"{_where(src)}: {k} is not a study field: expected one of "
                                 f"{', '.join(sorted(_STUDY_TOP))}")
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
                raise ParameterError(f"{where}.{k} is not an axis field: expected one of "
                                     f"{', '.join(sorted(_AXIS_KEYS))}")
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
    from ..terms.registry import DEFAULT_EFFECTS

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
                raise ParameterError(f"{_where(src)}: points {seen[pid]} and {(k, r)} are the same scene once "
                                     f"its defaults are filled in (repeated axis values, or a value equal to "
                                     f"the default?)")
            seen[pid] = (k, r)
            st.points.append(Point(pid, k, r, seed, values, data, data_id(data)))
    return st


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
