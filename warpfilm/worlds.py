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

``run_batch(scenes, outs)`` runs a batch into new files; ``resume_batch(outs)`` continues the
unfinished worlds of a batch from their newest checkpoints (one checkpoint step for all).
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from .model import WORLD_FIELDS, Model
from .params import ParameterError

__all__ = ["WorldView", "build_batch", "check_batch", "resume_batch", "run_batch"]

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


def build_batch(scenes, device=None, gel_networks=None, progress=None):
    """The model and simulation of a batch of scenes (``check_batch``), each world's seed cells
    placed: ``model, sim = build_batch([scene_a, scene_b], device="cpu")``. With a gel each
    world builds its own network (``gel_networks``: their stored networks, for a resume)."""
    from .simulation import Simulation

    check_batch(scenes)
    s0 = scenes[0]
    model = Model(s0.params, s0.effects, s0.box, device=device, worlds=[s.params for s in scenes])
    if model.has("gel"):
        from .gel import Gel

        if not hasattr(Gel, "build_worlds"):
            raise ParameterError("worlds: scenes with the gel effect cannot be batched by this version")
        Gel.build_worlds(model, [s.seeds["position"] for s in scenes], progress=progress, networks=gel_networks)
    sim = Simulation(model, capacity=s0.run.get("capacity", 64))
    for w, s in enumerate(scenes):
        sim.add_cells(s.seeds["position"], s.seeds["director"], s.seeds["length"], world=w)
    return model, sim


class _Part:
    """World w's part of a batch array, read on the host (``.numpy()`` as a Warp array)."""

    def __init__(self, get, sl):
        self._get, self._sl = get, sl

    def numpy(self):
        return self._get().numpy()[self._sl]


class _WorldState:
    """The state of one world as the run-file writer reads a single-world ``State``."""

    _CELLS = ("x", "n", "length", "u", "omega", "gamma", "cell_id", "parent_id")
    _SHARED = ("clock", "step", "overflow", "error")

    def __init__(self, view):
        self._v = view

    @property
    def _st(self):
        return self._v.batch.state

    @property
    def capacity(self) -> int:
        return self._st.capacity

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        w = self._v.world
        if name in self._CELLS:
            return _Part(lambda: getattr(self._v.batch.state, name), self._st.world_range(w))
        if name in ("count", "next_id", "capped"):
            return _Part(lambda: getattr(self._v.batch.state, name), slice(w, w + 1))
        if name in ("gel_x", "gel_v"):  # the world's particles (its network may be padded)
            return _Part(lambda: getattr(self._v.batch.state, name), self._v.batch.model.gel.world_slice(w))
        if name in self._SHARED:
            return getattr(self._st, name)
        raise AttributeError(name)

    def live_count(self) -> int:
        return self._st.live_count(self._v.world)

    def to_numpy(self) -> dict:
        return self._st.to_numpy(self._v.world)

    @property
    def time(self) -> float:
        return self._st.time

    @property
    def steps(self) -> int:
        return self._st.steps


class WorldView:
    """World ``world`` of a batch simulation seen as a single-world ``Simulation`` by the
    run-file writer and the analysis of a frame: ``model`` (a single-world model of the world's
    parameters, with its own gel network), ``state`` (the world's slots), ``gel``, ``control``.
    The per-cell stress of a frame is the batch's, computed once per step and sliced."""

    def __init__(self, batch, world: int):
        self.batch, self.world = batch, int(world)
        bm = batch.model
        self.model = Model(bm.world_params[world], bm.effects, bm.box, device=bm.device)
        if bm.gel is not None:
            self.model.gel = bm.world_gels[world]
        self.state = _WorldState(self)
        self.control = batch.control

    @property
    def gel(self):
        return self.model.gel

    @property
    def count(self) -> int:
        return int(self.batch.counts[self.world])


def batch_cell_virials(view) -> tuple[np.ndarray, np.ndarray]:
    """(W_int, W_vis) of world ``view.world``'s live cells: the batch's virials of the current
    step (computed once per step for all worlds), sliced."""
    from .stress import cell_virials

    b = view.batch
    key = (b.state.steps, id(b.state))
    cache = getattr(b, "_virial_cache", None)
    if cache is None or cache[0] != key:
        w_int, w_vis = cell_virials(b, all_slots=True)
        cache = (key, w_int, w_vis)
        b._virial_cache = cache
    sl = b.state.world_range(view.world)
    n = b.state.live_count(view.world)
    return cache[1][sl][:n], cache[2][sl][:n]


def batch_gel_virials(view) -> np.ndarray:
    """Virial per gel particle of world ``view.world`` (the batch's, once per step, sliced)."""
    from .stress import gel_virials

    b = view.batch
    key = (b.state.steps, id(b.state))
    cache = getattr(b, "_gel_virial_cache", None)
    if cache is None or cache[0] != key:
        cache = (key, gel_virials(b))
        b._gel_virial_cache = cache
    return cache[1][b.model.gel.world_slice(view.world)]


def _end_step(settings: dict, dt: float) -> int:
    return int(math.ceil(settings["duration"] / dt - 1e-9))


def _drive(sim, writers, settings, progress, stream, wall_limit, should_stop):
    """Step the batch until every world has stopped (or the wall limit / a signal): frames at
    the shared frame steps, each world's last frame at its own end or stop_count, with the
    host checks at exactly the steps a world's run alone would have them."""
    m = sim.model
    dt = m.dt
    ci = m.params.numerics.check_interval
    nw = m.nworlds
    fi = settings[0].get("frame_interval") or None
    end = [_end_step(s, dt) for s in settings]
    stop = [s.get("stop_count") or None for s in settings]
    views = [w.sim for w in writers]
    active = [True] * nw
    start = sim.state.steps
    per_frame = max(1, int(round(fi / dt))) if fi else None
    t0 = time.perf_counter()
    sim.check()
    stats = [None] * nw
    cell_steps = 0.0
    last_print = 0.0
    t_world = [0.0] * nw

    def retire(w, why):
        active[w] = False
        c = sim.state.count.numpy()
        stats[w] = {"steps": sim.state.steps - start, "wall_s": time.perf_counter() - t0, "cells": int(c[w]),
                    "stopped": why == "stop_count", "wall_limited": False}
        writers[w].close()
        c[w] = 0  # every later launch skips this world's slots at once
        sim.state.count.assign(c)
        sim.counts[w] = 0

    for w in range(nw):
        if writers[w].nframes == 0:
            writers[w].write_frame(views[w])
        if stop[w] is not None and sim.counts[w] >= stop[w]:
            retire(w, "stop_count")
        elif sim.state.steps >= end[w]:
            retire(w, "duration")
    wall_limited = False
    while any(active) and not wall_limited:
        step = sim.state.steps
        chunk = min(ci - sim._since_check, *(end[w] - step for w in range(nw) if active[w]))
        if per_frame:
            chunk = min(chunk, per_frame - step % per_frame)
        before = sim.counts.sum()
        sim.step(chunk)
        step += chunk
        at_frame = per_frame is not None and step % per_frame == 0
        if at_frame and sim._since_check != 0:
            sim.check()
        checked = sim._since_check == 0
        cell_steps += chunk * 0.5 * (before + sim.counts.sum())
        for w in range(nw):
            if not active[w]:
                continue
            done = step >= end[w]
            stopped = checked and stop[w] is not None and sim.counts[w] >= stop[w]
            if done and not checked:  # its last frame; the guards read without a host check
                err = sim.state.error.numpy()
                if err[0] > 0:
                    sim.check()  # raises, naming the step, the world and the cell
            if at_frame or done or stopped:
                writers[w].write_frame(views[w])
            if done or stopped:
                t_world[w] = time.perf_counter() - t0
                retire(w, "stop_count" if stopped else "duration")
        now = time.perf_counter()
        if any(active) and ((wall_limit is not None and now - t0 >= wall_limit) or (should_stop and should_stop())):
            wall_limited = True
            if sim._since_check != 0:
                sim.check()
            for w in range(nw):
                if active[w]:
                    writers[w].write_checkpoint(views[w])
        if progress and (now - last_print > 0.5 or not any(active)):
            last_print = now
            el = now - t0
            left = max((end[w] - step for w in range(nw) if active[w]), default=0)
            rate = (step - start) / el if el > 0 else 0.0
            eta = left / rate if rate > 0 else float("inf")
            stream.write(f"\r  worlds {sum(active):4d}/{nw} running  t = {sim.state.time / 3600:7.3f} h  "
                         f"cells {int(sim.counts.sum()):8d}  {rate:7.0f} steps/s  ETA {eta:6.0f} s ")
            stream.flush()
    if progress:
        stream.write("\n")
    wall = time.perf_counter() - t0
    for w in range(nw):
        if stats[w] is None:  # still running at the wall limit
            c = int(sim.state.count.numpy()[w])
            stats[w] = {"steps": sim.state.steps - start, "wall_s": wall, "cells": c, "stopped": False,
                        "wall_limited": True}
        stats[w]["batch_wall_s"] = wall
        stats[w]["batch_cell_steps_per_s"] = cell_steps / wall if wall > 0 else float("nan")
    return stats


def _with_signals(fn, stream):
    """``fn(should_stop)`` with a clean stop on SIGTERM/SIGINT (``runner.clean_stop``); the
    signal goes into every world's counters."""
    from .runner import clean_stop

    stats, sig = clean_stop(fn, stream, "checkpoints")
    for st in stats:
        st["signal"] = sig
    return stats


def run_batch(scenes, outs, device=None, *, overwrite=False, progress=False, stream=sys.stderr, wall_limit=None):
    """Run ``scenes`` (one per world, ``check_batch``) as one batch on ``device``, world w into
    its own run file ``outs[w]``. Returns one dict of counters per world (steps, cells, stopped,
    wall_limited; ``batch_wall_s`` and ``batch_cell_steps_per_s`` of the whole batch)."""
    from .io import RunWriter, WriterLock
    from .runner import check_output_path

    outs = [Path(o) for o in outs]
    if len(outs) != len(scenes):
        raise ParameterError(f"a batch of {len(scenes)} worlds needs {len(scenes)} run files, got {len(outs)}")
    if len(set(map(str, outs))) != len(outs):
        raise ParameterError("the run files of a batch must be distinct")
    for o in outs:
        check_output_path(o)
        if o.exists() and not overwrite:
            raise FileExistsError(f"{o} exists: choose another name or pass overwrite=True")
    settings = [s.settings() for s in scenes]
    locks = [WriterLock(o) for o in outs]
    writers = []
    try:
        for lk in locks:
            lk.__enter__()
        model, sim = build_batch(scenes, device=device)
        stream.write(f"warpfilm batch of {len(scenes)} worlds ({scenes[0].name}): {model.describe()}\n")
        for w, (s, o) in enumerate(zip(scenes, outs)):
            writers.append(RunWriter(o, WorldView(sim, w), s, settings[w], overwrite=overwrite))
        return _with_signals(lambda ss: _drive(sim, writers, settings, progress, stream, wall_limit, ss), stream)
    finally:
        for wr in writers:
            wr.close()
        for lk in locks:
            lk.__exit__(None, None, None)


def resume_batch(outs, device=None, *, progress=False, stream=sys.stderr, wall_limit=None):
    """Continue the unfinished worlds of a batch (their run files ``outs``) from their newest
    checkpoints, which must be at one step; finished worlds are left as they are (their
    entries in the result are None). On the CPU the continuation is bit-identical."""
    from .io import RunWriter, WriterLock, open_run, prepare_resume

    outs = [Path(o) for o in outs]
    info = []
    for o in outs:
        with open_run(o) as r:
            ck = r.checkpoint()
            if ck is None:
                raise ParameterError(f"{o}: holds no checkpoint (killed before its first frame); start it again")
            info.append((r.scene, r.settings, ck, r.gel_network()))
    todo = []
    for k, (scene, st, ck, net) in enumerate(info):
        dt = Model(scene.params, scene.effects, scene.box, device="cpu").dt
        finished = int(ck["ints"]["step"]) >= _end_step(st, dt) or (
            st.get("stop_count") and int(ck["ints"]["count"]) >= st["stop_count"])
        if not finished:
            todo.append(k)
    if not todo:
        return [None] * len(outs)
    steps = {int(info[k][2]["ints"]["step"]) for k in todo}
    if len(steps) > 1:
        raise ParameterError(f"resume_batch: the unfinished worlds' checkpoints are at different steps {sorted(steps)}: "
                             "resume their files one by one (warpfilm resume FILE)")
    scenes = [info[k][0] for k in todo]
    nets = [info[k][3] for k in todo] if info[todo[0]][3] is not None else None
    locks = [WriterLock(outs[k]) for k in todo]
    writers = []
    try:
        for lk in locks:
            lk.__enter__()
        model, sim = build_batch(scenes, device=device, gel_networks=nets)
        _restore_batch(sim, [info[k][2] for k in todo])
        for w, k in enumerate(todo):
            f = prepare_resume(outs[k], info[k][2]["frame"])
            writers.append(RunWriter(outs[k], WorldView(sim, w), settings=info[k][1], _file=f))
        settings = [info[k][1] for k in todo]
        stream.write(f"warpfilm resume batch of {len(todo)} worlds from step {steps.pop()} on {model.device}\n")
        res = _with_signals(lambda ss: _drive(sim, writers, settings, progress, stream, wall_limit, ss), stream)
    finally:
        for wr in writers:
            wr.close()
        for lk in locks:
            lk.__exit__(None, None, None)
    out = [None] * len(outs)
    for w, k in enumerate(todo):
        out[k] = res[w]
    return out


def _restore_batch(sim, cks):
    """Put each world's checkpoint (``Run.checkpoint()``) into its slots of a fresh batch."""
    cap = max(int(ck["ints"]["capacity"]) for ck in cks)
    sim.reallocate(cap)
    st0 = sim.state
    host = {name: getattr(st0, name).numpy() for name in ("x", "n", "length", "u", "omega", "gamma", "cell_id",
                                                           "parent_id")}
    ints = {name: getattr(st0, name).numpy() for name in ("count", "next_id")}
    for w, ck in enumerate(cks):
        b = w * cap
        c = int(ck["ints"]["capacity"])
        for name, a in host.items():
            a[b:b + c] = ck[name]
        for name in ints:
            ints[name][w] = ck["ints"][name]
    for st in sim.states:
        for name in ("x", "n", "length", "u", "omega"):
            getattr(st, name).assign(host[name])
    for name in ("gamma", "cell_id", "parent_id"):
        getattr(st0, name).assign(host[name])
    for name, a in ints.items():
        getattr(st0, name).assign(a)
    ck = cks[0]
    st0.step.assign(np.array([ck["ints"]["step"]], dtype=np.int64))
    st0.overflow.assign(np.array([max(int(c["ints"]["overflow"]) for c in cks)], dtype=np.int32))
    st0.capped.assign(np.array([int(c["ints"]["capped"]) for c in cks], dtype=np.int32))
    st0.clock.assign(ck["clock"])
    st0.error.zero_()
    if sim.gel is not None:
        for st in sim.states:
            for name in ("x", "v"):
                a = getattr(st, "gel_" + name).numpy()
                for w, c in enumerate(cks):
                    a[sim.model.gel.world_slice(w)] = c["gel_" + name]
                getattr(st, "gel_" + name).assign(a)
        for name in ("anchor_disp", "anchor_strain"):
            getattr(sim.control, name).assign(ck["gel_" + name])
    wp.synchronize_device(sim.model.device)
    sim.check()


#: documented in docs/worlds.md; re-exported for the study runner
__all__ += ["WORLD_FIELDS"]
