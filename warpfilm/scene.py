"""Scenes: a TOML file that declares the box, seed cells, run length, output cadence,
parameters and the list of effects (only declared effects are built). Built-in scenes
live in the package ``warpfilm.scenarios`` (the repository's ``scenarios/`` folder), found
with ``importlib.resources``; ``load_scene(name_or_path, overrides)`` validates everything and
reports the first bad field with its value and what is allowed.
"""
from __future__ import annotations

import copy
import importlib.resources
import numbers
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np

from .params import SECTIONS, Box, ParameterError, Parameters
from .terms.base import flat_equilibrium_overlap
from .terms.registry import DEFAULT_EFFECTS, EFFECTS, check_effects, check_owned

_TOP = {"name", "description", "effects", "box", "seed", "run", *SECTIONS}
#: run fields: name → (type, unit, smallest allowed, default, meaning)
_RUN = {
    "duration": (float, "s", 0.0, 3600.0, "simulated time (> 0); --duration overrides it"),
    "frame_interval": (float, "s", 0.0, 0.0, "simulated time between frames; 0 = first and last frame only"),
    "stop_count": (int, "cells", 1, 0, "stop once this many cells exist (unset = no limit)"),
    "capacity": (int, "cells", 2, 64, "initial cell slots (grown x2 when half full)"),
    "checkpoint_every": (int, "frames", 0, 1, "checkpoint after every n-th frame (0 = never)"),
    "gel_every": (int, "frames", 0, 1, "gel positions with every n-th frame (0 = never)"),
}
#: seed fields: name → (type, default, meaning)
_SEED = {
    "position": (list, "[0.0, 0.0, 0.0]", "um, seed cell centres: [x, y, z] or a list of them"),
    "director": (list, "[1.0, 0.0, 0.0]", "unit axis of the seed cells (one for all, or one each)"),
    "length": (float, "cell.newborn_length", "um, cylinder length L of the seeds, in [0, cell.division_length]"),
    "on_substrate": (bool, "true", "with a substrate: put the seeds at the flat adhesive equilibrium height"),
}


@dataclass
class Scene:
    name: str
    description: str
    params: Parameters
    effects: tuple
    box: Box
    seeds: dict
    run: dict
    text: str
    data: dict

    def settings(self, duration: float | None = None) -> dict:
        """The run cadence as run: duration [s], frame_interval [s], stop_count, checkpoint_every."""
        r = {k: v[3] for k, v in _RUN.items() if k != "capacity"}
        r.update({k: v for k, v in self.run.items() if k != "capacity"})
        if duration is not None:
            if isinstance(duration, bool) or not isinstance(duration, numbers.Real) or not duration > 0:
                raise ParameterError(f"--duration = {duration!r} is not allowed: expected a simulated time > 0 s")
            r["duration"] = float(duration)
        if not r["duration"] > 0:
            raise ParameterError(f"run.duration = {r['duration']!r} is not allowed: expected a simulated time > 0 s")
        return r

    def warnings(self) -> list[str]:
        """Effects a scene probably meant to declare: a gel that never touches the cells or the glass."""
        out = []
        e = set(self.effects)
        if "gel" in e and "cell_gel" not in e:
            out.append(f"scene {self.name} declares 'gel' but not 'cell_gel': the cells and the gel do not interact "
                       "(cells pass through it); add 'cell_gel' to effects unless that is intended")
        if "gel" in e and "substrate" in e and "gel_substrate" not in e:
            out.append(f"scene {self.name} declares 'gel' and 'substrate' but not 'gel_substrate': the gel does not "
                       "touch the glass; add 'gel_substrate' to effects unless that is intended")
        return out


def builtin_scenes() -> dict:
    """Built-in scene name → its TOML file (a resource of ``warpfilm.scenarios``)."""
    root = importlib.resources.files("warpfilm.scenarios")
    return {Path(p.name).stem: p for p in sorted(root.iterdir(), key=lambda p: p.name) if p.name.endswith(".toml")}


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides) -> dict:
    """``["gel.modulus=1e3", ...]`` applied to the scene dict (values parsed as TOML)."""
    data = copy.deepcopy(data)
    for item in overrides or ():
        if "=" not in item:
            raise ParameterError(f"--set {item!r} is not allowed: expected KEY=VALUE, e.g. cell.shell_modulus=500")
        key, val = item.split("=", 1)
        parts = key.strip().split(".")
        d = data
        for p in parts[:-1]:
            d = d.setdefault(p, {})
            if not isinstance(d, dict):
                raise ParameterError(f"--set {key}: {p} is not a section")
        d[parts[-1]] = _parse_value(val.strip())
    return data


def load_scene(name_or_path: str, overrides=None) -> Scene:
    scenes = builtin_scenes()
    path = scenes.get(name_or_path)
    if path is None:
        path = Path(name_or_path)
        if not path.exists():
            raise ParameterError(f"scene {name_or_path!r} is neither a built-in scene ({', '.join(scenes)}) nor a file")
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"scene file {path}: {e}") from None
    data = apply_overrides(data, overrides)
    scene = scene_from_dict(data, text)
    for w in scene.warnings():
        warnings.warn(w, SceneWarning, stacklevel=2)
    return scene


class SceneWarning(UserWarning):
    """A valid scene that probably lacks an effect (the CLI prints it as one ``warpfilm: warning:`` line)."""


def scene_text(name_or_path: str) -> str:
    """The TOML text of a built-in scene (or a scene file), to copy and edit."""
    scenes = builtin_scenes()
    path = scenes.get(name_or_path)
    if path is None:
        path = Path(name_or_path)
        if not path.is_file():
            raise ParameterError(f"scene {name_or_path!r} is neither a built-in scene ({', '.join(scenes)}) nor a file")
    return path.read_text()


def describe_fields() -> list[tuple[str, str, str, str, str]]:
    """(name, default, unit, allowed, meaning) of every scene field outside the parameter
    sections: top level, run, seed, box and effects."""
    rows = [("name", '"scene"', "", "text", "scene name (shown by warpfilm and stored in run files)"),
            ("description", '""', "", "text", "one line shown by warpfilm scenes")]
    for k, (typ, unit, lo, default, doc) in _RUN.items():
        dflt = "unset" if k == "stop_count" else repr(typ(default))
        rows.append((f"run.{k}", dflt, unit, f"{typ.__name__} {'>' if k == 'duration' else '>='} {lo}", doc))
    for k, (typ, default, doc) in _SEED.items():
        unit, _, doc = doc.partition(", ") if doc.startswith("um") else ("", "", doc)
        rows.append((f"seed.{k}", default, unit, typ.__name__, doc))
    rows.append(("box.lo", repr(list(Box.lo)), "um", "[x, y, z]", "lower corner of the simulation box"))
    rows.append(("box.hi", repr(list(Box.hi)), "um", "[x, y, z] > lo", "upper corner of the simulation box"))
    rows.append(("effects", repr(list(DEFAULT_EFFECTS)), "", "list of names",
                 "the physics built; only these are allocated and launched"))
    for e in EFFECTS.values():
        rows.append((f"effects: {e.name}", "", "", ("needs " + ", ".join(e.requires)) if e.requires else "", e.doc))
    return rows


def scene_from_dict(data: dict, text: str = "") -> Scene:
    for k in data:
        if k not in _TOP:
            raise ParameterError(f"{k} is not a scene field: expected one of {', '.join(sorted(_TOP))}")
    effects = data.get("effects", list(DEFAULT_EFFECTS))
    if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
        raise ParameterError(f"effects = {effects!r} is not allowed: expected a list of names from {', '.join(EFFECTS)}")
    check_effects(effects)
    for k in SECTIONS:
        if k in data and not isinstance(data[k], dict):
            raise ParameterError(f"{k} = {data[k]!r} is not allowed: expected a section [{k}] of parameters")
    params = Parameters.from_dict({k: data[k] for k in SECTIONS if k in data})
    b = data.get("box", {})
    for k in b:
        if k not in ("lo", "hi"):
            raise ParameterError(f"box.{k} is not a box field: expected lo, hi")
    try:
        lo, hi = (tuple(float(v) for v in b.get(k, getattr(Box, k))) for k in ("lo", "hi"))
        if len(lo) != 3 or len(hi) != 3:
            raise ValueError
    except (TypeError, ValueError):
        raise ParameterError(f"box = {b!r} is not allowed: expected lo = [x, y, z], hi = [x, y, z] in um") from None
    box = Box(lo, hi)
    run = {}
    for k, v in data.get("run", {}).items():
        if k not in _RUN:
            raise ParameterError(f"run.{k} is not a run field: expected one of {', '.join(_RUN)}")
        typ, unit, lo = _RUN[k][:3]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (typ is int and not isinstance(v, int)):
            raise ParameterError(f"run.{k} = {v!r} is not allowed: expected a {typ.__name__} >= {lo} {unit}")
        if v < lo:
            raise ParameterError(f"run.{k} = {v!r} is out of range: allowed >= {lo} {unit}")
        run[k] = typ(v)
    check_owned(effects, data)
    seeds = _seed_cells(data.get("seed", {}), params, "substrate" in effects)
    _check_geometry(box, seeds, params, effects)
    return Scene(data.get("name", "scene"), data.get("description", ""), params, tuple(effects), box, seeds, run, text,
                 copy.deepcopy(data))


def _check_geometry(box: Box, seeds: dict, params: Parameters, effects):
    """Seeds inside the box; with a gel, the seed void inside the box and holding the seed cell."""
    c = params.cell
    half = 0.5 * seeds["length"] + c.radius
    for p in seeds["position"]:
        for a, ax in enumerate("xyz"):
            if not box.lo[a] <= p[a] <= box.hi[a]:
                raise ParameterError(f"seed.position = {[float(v) for v in p]} is not allowed: the seed centre must lie "
                                     f"inside the box, {ax} in [{box.lo[a]}, {box.hi[a]}] um")
    if "gel" not in effects:
        return
    g = params.gel
    if g.fine_shape == "lens" and "substrate" not in effects:
        raise ParameterError("gel.fine_shape = 'lens' is not allowed without the 'substrate' effect: expected 'ball' "
                             "(the lens is the flat shape of a biofilm spreading on glass; embedded it grows round)")
    if g.void_radius < half:
        raise ParameterError(f"gel.void_radius = {g.void_radius!r} is not allowed: the void must hold the seed cell, "
                             f">= {half:g} um (half its length plus its radius)")
    for p in seeds["position"]:
        for a, ax in enumerate("xyz"):
            lo = box.lo[a] if not (a == 2 and "substrate" in effects) else -np.inf
            if p[a] - g.void_radius < lo or p[a] + g.void_radius > box.hi[a]:
                raise ParameterError(f"box = {list(box.lo)} .. {list(box.hi)} um is too small for the seed void: "
                                     f"gel.void_radius = {g.void_radius} um around the seed at {ax} = {p[a]:g} um "
                                     f"leaves the box; enlarge the box or shrink gel.void_radius")


def _seed_cells(seed: dict, params: Parameters, substrate: bool) -> dict:
    for k in seed:
        if k not in _SEED:
            raise ParameterError(f"seed.{k} is not a seed field: expected one of {', '.join(_SEED)}")
    c = params.cell
    pos = np.asarray(seed.get("position", [0.0, 0.0, 0.0]), dtype=np.float64).reshape(-1, 3)
    dirs = np.asarray(seed.get("director", [1.0, 0.0, 0.0]), dtype=np.float64).reshape(-1, 3)
    if dirs.shape[0] == 1:
        dirs = np.repeat(dirs, pos.shape[0], axis=0)
    if np.any(np.linalg.norm(dirs, axis=1) == 0):
        raise ParameterError("seed.director = [0, 0, 0] is not allowed: expected a non-zero vector")
    length = float(seed.get("length", c.newborn_length))
    if not 0.0 <= length <= c.division_length:
        raise ParameterError(f"seed.length = {length!r} is out of range: allowed [0, {c.division_length}] um (cell.division_length)")
    if substrate and seed.get("on_substrate", True):
        pos[:, 2] = c.radius - flat_equilibrium_overlap(params)
    return {"position": pos, "director": dirs, "length": length}
