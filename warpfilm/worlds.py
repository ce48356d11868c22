"""Batches of worlds: independent systems stepped in the same kernel launches (docs/worlds.md).

A small scene cannot fill a GPU (a colony of a few hundred cells sits at the per-launch floor
whatever its size), so replicas and small sweep points are stepped together: B *worlds* share
every launch and every captured graph. Each world has its own cells (slots
[w·capacity, (w+1)·capacity) of every per-cell array, ``count[w]`` live), its own gel network
(the batch's gel is the worlds' networks in turn), and its own values of the parameters in
``warpfilm.model.WORLD_FIELDS`` (seed, E₀, E_c, Σ₀, η₁, Γ, the gel modulus, the noise); the cell
lists are keyed by world, so no force ever crosses worlds even where worlds overlap in space.

Output: **each world writes its own run file in the ordinary format** (``open_run``,
``analyze``, ``warpfilm resume`` work on it unchanged: the file holds that world's scene,
parameters, network, frames and checkpoints). On the CPU, world w's frames are bit for bit
those of the same scene run alone (tests/test_worlds.py).

Stop conditions are per world: a world stops at its own duration or ``stop_count`` — at the
same step as its run alone would — writes its last frame, closes its file and *retires*: its
count is set to 0 on the device, so every later launch skips its cells at once (its gel
particles, if any, are still stepped until the batch ends; they touch no other world).

This module holds only what is particular to packing several scenes into one batch: the
compatibility check (``check_batch``), the batch's gel (``build_gels``: each world's network
built as its run alone builds it, then concatenated) and each world's own single-world model
for its run file (``world_model``). A run of one scene is a batch of one: building
(``warpfilm.runner.build``), stepping (``warpfilm.driver.drive``), frames and checkpoints
(``Simulation.frame``/``checkpoint``/``restore``) and ``warpfilm.runner.start``/``resume`` are
the same code for B = 1 and B > 1.
"""
from __future__ import annotations

import numpy as np

from .gel import Gel
from .grading import FineRegion
from .model import WORLD_FIELDS, Model
from .params import ParameterError

__all__ = ["WORLD_FIELDS", "build_gels", "check_batch", "world_model"]

#: run settings every world of a batch must share (frames are written at the same steps)
_SHARED_SETTINGS = ("frame_interval", "checkpoint_every", "gel_every")


def check_batch(scenes) -> None:
    """Scenes that can run as the worlds of one batch: the same effects, box, seed section and
    run cadence (duration and stop_count may differ), parameters equal but for ``WORLD_FIELDS``."""
    if not scenes:
        raise ParameterError("a batch needs at least one scene")
    s0 = scenes[0]
    for k, s in enumerate(scenes[1:], 1):
        if tuple(sorted(s.effects)) != tuple(sorted(s0.effects)):
            raise ParameterError(f"worlds[{k}]: effects {sorted(s.effects)} differ from world 0's {sorted(s0.effects)}")
        if (tuple(s.box.lo), tuple(s.box.hi)) != (tuple(s0.box.lo), tuple(s0.box.hi)):
            raise ParameterError(f"worlds[{k}]: box {s.box} differs from world 0's {s0.box}")
        if s.data.get("seed", {}) != s0.data.get("seed", {}):
            raise ParameterError(f"worlds[{k}]: the seed section differs from world 0's (the seed cells are shared)")
        a, b = s.settings(), s0.settings()
        for name in _SHARED_SETTINGS:
            if a.get(name) != b.get(name):
                raise ParameterError(f"worlds[{k}]: run.{name} = {a.get(name)!r} differs from world 0's "
                                     f"{b.get(name)!r}; the worlds of a batch write frames at the same steps")
        if s.run.get("capacity", 64) != s0.run.get("capacity", 64):
            raise ParameterError(f"worlds[{k}]: run.capacity differs from world 0's")


def build_gels(model, void_centres=(), progress=None, networks=None, fine_radius: float | None = None,
               fine_height: float = 0.0) -> Gel:
    """The gel of ``model``'s worlds: world w's network built exactly as its separate run
    builds it (``Gel.build`` on a model of ``model.world_params[w]``: its seed, its modulus; or,
    where ``networks[w]`` is given, the stored network of a run file: a dict of ``x_ref``,
    ``anchor``, ``ymod`` and ``NETWORK_ARRAYS``), then their concatenation installed as
    ``model.gel`` (``Gel.concatenate``); also ``model.world_gels``. For one world: the plain
    build. ``void_centres``: the seed cells' centres (k, 3) of every world, or one such array
    per world (a list of 2-D arrays). ``fine_radius`` [µm]: a graded network's fine region
    (``warpfilm.grading.fine_radius`` of the scene; ``gel.grading = "on"`` only) and ``fine_height``
    [µm] a lens-shaped region's height (``warpfilm.grading.fine_height``; 0: the ball)."""
    if networks is not None and len(networks) != model.nworlds:
        raise ValueError(f"build_gels: {len(networks)} stored networks for {model.nworlds} worlds")
    per_world = (isinstance(void_centres, (list, tuple)) and len(void_centres) > 0
                 and all(np.ndim(v) == 2 for v in void_centres))
    if per_world and len(void_centres) != model.nworlds:
        raise ValueError(f"build_gels: void centres of {len(void_centres)} worlds for {model.nworlds} worlds")
    gels = []
    for w, p in enumerate(model.world_params):
        mw = model if model.nworlds == 1 else Model(p, model.effects, model.box, device=model.device)
        net = None if networks is None else networks[w]
        if net is None:
            gels.append(Gel.build(mw, void_centres=void_centres[w] if per_world else void_centres,
                                  progress=progress, fine_radius=fine_radius, fine_height=fine_height))
        else:
            net = dict(net)
            region = net.pop("region", None)
            gels.append(Gel(mw, np.asarray(net.pop("x_ref")), np.asarray(net.pop("anchor")),
                            np.asarray(net.pop("ymod")), network=net,
                            region=None if region is None else FineRegion(**region)))
    if model.nworlds == 1:
        return gels[0]
    return Gel.concatenate(gels, model)


def world_model(model, world: int) -> Model:
    """World ``world``'s own single-world model (its parameters, the batch's effects, box and
    device; its own gel network ``model.world_gels[world]``): what its run file records. For a
    single world, ``model`` itself."""
    if model.nworlds == 1:
        return model
    mw = Model(model.world_params[world], model.effects, model.box, device=model.device)
    if model.gel is not None:
        mw.gel = model.world_gels[world]
    return mw
