"""The run loop, one for a single world and for a batch of B worlds: host checks at a fixed
cadence, frames, per-world stop conditions, the wall limit, a clean stop on a signal, progress.

``drive(sim, writers, settings, end_steps)`` steps ``sim`` (a ``warpfilm.simulation.Simulation``
of ``model.nworlds`` = B ≥ 1 worlds) until every world has stopped: world w at its own
``end_steps[w]`` (its duration) or once it holds ``settings[w]["stop_count"]`` cells. Frames go
to ``writers[w]`` (anything with ``write_frame(frame, checkpoint)``, ``write_checkpoint(ck)``,
``nframes``, ``gel_wanted(final)`` and ``close()``, e.g. ``warpfilm.io.RunWriter``; None writes
nothing) every ``frame_interval`` of simulated time counted from t = 0, at a fresh run's first
step, and at each world's last step (which always carries the gel when ``gel_every`` > 0). The steps between host checks are the simulation's
(``numerics.check_interval``; ``Simulation.step`` replays them as one captured graph); a frame
step and a world's last step are host-checked too, so a world stops at the step its run alone
would. A world that has stopped while others run is *retired*: its file is closed and its live
count is set to 0 on the device, so every later launch skips its cells and gel particles (its
count is put back when the loop ends). The writers of the worlds still running at the end are
the caller's to close. The wall limit (``wall_limit`` [s] of stepping) and
``should_stop()`` (a signal handler's flag) stop every running world at the next host check
with a checkpoint, to be resumed.

Step order within the loop: step (updaters and integrator, ``Solver.step``), host check,
frames, stop conditions, wall limit, progress.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

__all__ = ["drive", "end_step"]


def end_step(duration: float, dt: float, start: int = 0) -> int:
    """The step at which a run of ``duration`` [s] from step ``start`` ends."""
    return start + int(math.ceil(duration / dt - 1e-9))


def _bar(frac: float) -> str:
    return "#" * int(20 * frac) + "-" * (20 - int(20 * frac))


def drive(sim, writers, settings, end_steps, *, progress: bool = False, stream=sys.stderr,
          wall_limit: float | None = None, should_stop=None) -> list[dict]:
    """Run the loop (module docstring). ``settings``: one dict per world (``Scene.settings``:
    ``frame_interval`` [s] shared by the worlds, ``stop_count``); ``end_steps``: the absolute
    step each world ends at. Returns one dict of counters per world: ``steps`` (stepped in this
    call), ``step`` and ``time`` [s] where it stopped, ``wall_s`` (until then), ``cells``, ``stopped`` (by stop_count),
    ``wall_limited``, ``capped`` (its trust-region count since the run's start, resumes included),
    ``capped_here`` (that count's increase in this call), ``cell_steps`` (its cell-steps in this call,
    the trapezoid of its live count over each stretch between host checks), and the loop's
    ``batch_wall_s`` and ``cell_steps_per_s`` (all worlds' cell-steps over the loop's wall time).
    The trust-region counter (``State.capped``, counted on the device by the integrator) is read
    once at the start and once at the end: no host sync per step."""
    nw = sim.model.nworlds
    if not (len(writers) == len(settings) == len(end_steps) == nw):
        raise ValueError(f"drive: {nw} worlds need {nw} writers, settings and end steps "
                         f"(got {len(writers)}, {len(settings)}, {len(end_steps)})")
    dt = sim.model.dt
    ci = sim.model.params.numerics.check_interval
    fi = settings[0].get("frame_interval") or None
    per_frame = max(1, int(round(fi / dt))) if fi else None
    stop = [s.get("stop_count") or None for s in settings]
    start = sim.state.steps
    end = [int(e) for e in end_steps]
    active = [True] * nw
    stats: list = [None] * nw
    retired_counts: dict = {}
    t0 = time.perf_counter()
    sim.check()
    capped0 = sim.state.capped.numpy().astype(np.int64)

    def frame(w, final=False):
        wr = writers[w]
        if wr is not None:
            wr.write_frame(sim.frame(w, gel=wr.gel_wanted(final)), checkpoint=lambda: sim.checkpoint(w))

    def finish(w, why):
        active[w] = False
        stats[w] = {"steps": sim.state.steps - start, "step": sim.state.steps, "time": sim.state.time,
                    "wall_s": time.perf_counter() - t0,
                    "cells": int(sim.counts[w]), "stopped": why == "stop_count", "wall_limited": why == "wall"}
        if any(active):  # retire: its file is complete, and later launches skip its slots
            if writers[w] is not None:
                writers[w].close()
            retired_counts[w] = sim.retire(w)

    for w in range(nw):
        if writers[w] is not None and writers[w].nframes == 0:
            frame(w)
    for w in range(nw):
        if stop[w] is not None and sim.counts[w] >= stop[w]:
            finish(w, "stop_count")
        elif sim.state.steps >= end[w]:
            finish(w, "duration")
    cell_steps = 0.0
    world_cell_steps = np.zeros(nw)
    last_print = 0.0
    while any(active):
        step = sim.state.steps
        chunk = min(ci - sim.since_check, *(end[w] - step for w in range(nw) if active[w]))
        if per_frame:
            chunk = min(chunk, per_frame - step % per_frame)
        before = sim.counts.astype(np.float64)
        sim.step(chunk)
        step += chunk
        at_frame = per_frame is not None and step % per_frame == 0
        ending = any(active[w] and step >= end[w] for w in range(nw))
        if (at_frame or ending) and sim.since_check != 0:
            sim.check()
        checked = sim.since_check == 0
        world_cell_steps += chunk * 0.5 * (before + sim.counts)
        cell_steps += chunk * 0.5 * float(before.sum() + sim.counts.sum())
        done = []
        for w in range(nw):
            if not active[w]:
                continue
            ended = step >= end[w]
            stopped = checked and stop[w] is not None and sim.counts[w] >= stop[w]
            if at_frame or ended or stopped:
                frame(w, final=ended or stopped)
            if ended or stopped:
                done.append((w, "stop_count" if stopped else "duration"))
        for w, why in done:
            finish(w, why)
        now = time.perf_counter()
        if any(active) and ((wall_limit is not None and now - t0 >= wall_limit) or (should_stop and should_stop())):
            if sim.since_check != 0:
                sim.check()
            for w in range(nw):
                if active[w]:
                    if writers[w] is not None:
                        writers[w].write_checkpoint(sim.checkpoint(w))
                    finish(w, "wall")
        if progress and (now - last_print > 0.5 or not any(active)):
            last_print = now
            el = now - t0
            total = max(max(end) - start, 1)
            left = max((end[w] - step for w in range(nw) if stats[w] is None), default=0)
            rate = (step - start) / el if el > 0 else 0.0
            eta = left / rate if rate > 0 else float("inf")
            frac = min(1.0, (step - start) / total)
            worlds = f"worlds {sum(active):4d}/{nw}  " if nw > 1 else ""
            stream.write(f"\r  [{_bar(frac)}] {100 * frac:5.1f}%  {worlds}t = {sim.state.time / 3600:7.3f} h  "
                         f"cells {int(sim.counts.sum()):7d}  {rate:7.0f} steps/s  ETA {eta:6.0f} s ")
            stream.flush()
    if progress:
        stream.write("\n")
    wall = time.perf_counter() - t0
    if retired_counts:
        sim.unretire(retired_counts)
    capped = sim.state.capped.numpy()
    for w in range(nw):
        stats[w]["capped"] = int(capped[w])
        stats[w]["capped_here"] = int(capped[w]) - int(capped0[w])
        stats[w]["cell_steps"] = float(world_cell_steps[w])
        stats[w]["batch_wall_s"] = wall
        stats[w]["cell_steps_per_s"] = cell_steps / wall if wall > 0 else float("nan")
    return stats
