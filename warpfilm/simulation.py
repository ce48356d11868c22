"""The run loop: integrator steps, host checks at a fixed cadence, frames, progress.

Host work happens only every ``numerics.check_interval`` steps (read count, guards,
overflow; grow capacity ×2 when more than half full) and at output frames. Between checks
the population can at most double (a cell divides at most once per newborn-to-division
time, far longer than a check interval), so capacity ≥ 2·count never overflows; if it did,
the mothers concerned simply wait a step (division kernel) and nothing is lost.
"""
from __future__ import annotations

import math
import sys
import time as _time

import numpy as np

from .gel import Gel
from .kernels.guards import (
    ERR_DISPLACEMENT,
    ERR_GEL_PAIR_OVERFLOW,
    ERR_NONFINITE_FORCE,
    ERR_NONFINITE_GEL,
    ERR_NONFINITE_STATE,
)
from .model import Model, State
from .solver import Solver

_ERR_TEXT = {ERR_NONFINITE_FORCE: "non-finite force or moment",
             ERR_NONFINITE_STATE: "non-finite velocity, position or director",
             ERR_DISPLACEMENT: "displacement per step above numerics.max_displacement",
             ERR_NONFINITE_GEL: "non-finite force on a gel particle",
             ERR_GEL_PAIR_OVERFLOW: "more unbonded neighbours within gel.exclusion_range + gel.exclusion_skin than "
                                    "the excluded volume's Verlet-list row holds (warpfilm.gel.pair_slots: twice the "
                                    "particles within that distance at the built density)"}


class SimulationError(RuntimeError):
    """The run stopped on a guard; the message names step, cell and cause."""


class Simulation:
    """A model, a double-buffered state, its control inputs, the solver and the host-side
    cadence. A model with a gel needs its network built first (``warpfilm.gel.Gel.build``).
    ``energy``: the solver's accumulators also collect energies (``acc.energy``, ``acc.gel_energy``)."""

    def __init__(self, model: Model, capacity: int = 64, energy: bool = False):
        self.model = model
        self.capacity = max(int(capacity), 2)
        self.solver = Solver(model, self.capacity, energy=energy)
        self.states = [State(model, self.capacity)]
        self.states.append(State(model, self.capacity, shared=self.states[0]))
        self.control = model.control()
        self._cur = 0
        self._since_check = 0
        self.count = 0
        self.counts = np.zeros(model.nworlds, dtype=np.int64)
        g = model.params.numerics.graph
        #: replay the steps between host checks as one captured graph (CUDA graph on a GPU)
        #: ("auto": not for the global scheme on the CPU, where capturing its ~3L launches per
        #: step costs about a second per 50-step graph and replaying them saves nothing)
        self.use_graphs = g == "on" or (g == "auto" and not (model.global_solve and model.device.is_cpu))
        self._graphs = {}

    @property
    def state(self) -> State:
        return self.states[self._cur]

    @property
    def gel(self):
        """The model's gel network (``warpfilm.gel.Gel``), or None."""
        return self.model.gel

    @property
    def acc(self):
        """The solver's accumulators (``terms.Accumulators``)."""
        return self.solver.acc

    def add_cells(self, position, director, length, world: int = 0, **kw):
        """Place the seed cells of ``world`` (set-up only; see ``State.set_cells``)."""
        position = np.atleast_2d(position)
        need = 2 * position.shape[0]
        if need > self.capacity:
            self._grow(need)
        self.state.set_cells(position, director, length, world=world, **kw)
        other = self.states[1 - self._cur]
        for name in ("x", "n", "length", "u", "omega"):
            getattr(other, name).assign(getattr(self.state, name))

    # -- capacity
    def reallocate(self, capacity: int):
        """Fresh, empty states of ``capacity`` (restoring a checkpoint)."""
        self.states = [State(self.model, capacity)]
        self.states.append(State(self.model, capacity, shared=self.states[0]))
        self._cur = 0
        self.capacity = capacity
        self.solver.resize(capacity)
        self._graphs.clear()

    def _grow(self, capacity: int):
        cur = self.states[self._cur].grown(capacity)
        oth = self.states[1 - self._cur].grown(capacity, shared=cur)
        self.states = [cur, oth] if self._cur == 0 else [oth, cur]
        self.capacity = capacity
        self.solver.resize(capacity)
        self._graphs.clear()

    def check(self) -> int:
        """Host check: guards, overflow, capacity. Returns the live count."""
        st = self.state
        err = st.error.numpy()
        if err[0] > 0:
            raise SimulationError(self._diagnose(err))
        counts = st.counts()
        count = int(counts.sum())
        most = int(counts.max())
        overflow = int(st.overflow.numpy()[0])
        if overflow or 2 * most > self.capacity:
            self._grow(max(2 * self.capacity, 2 * most))
            st = self.state
            st.overflow.zero_()
        if self.solver.check(self.capacity):  # global scheme: more CG iterations or a larger pair list
            self._graphs.clear()
        self.count = count
        #: live cells per world at the last check (host copy)
        self.counts = counts
        self._since_check = 0
        return count

    def _diagnose(self, err) -> str:
        """Name the step, the agent and the term of a fired guard (the device halted the state)."""
        st, code, slot = self.state, int(err[1]), int(err[2])
        where = f"step {int(err[3])} (t ~ {st.time:.6g} s)"
        if code in (ERR_NONFINITE_GEL, ERR_GEL_PAIR_OVERFLOW):
            who = f"gel particle {slot}"
            if self.model.nworlds > 1:  # its index in its world's own network
                ng = self.model.gel.world_size
                who = f"world {slot // ng}: gel particle {slot % ng}"
            term = "gel network (forces on gel particles)" if code == ERR_NONFINITE_GEL else "gel excluded volume"
            probe = None
        else:
            who = f"cell id {int(st.cell_id.numpy()[slot])} (slot {slot})"
            if self.model.nworlds > 1:
                who = f"world {slot // st.capacity}: {who}"
            probe = slot
            term = ("the cell's own state (every force term gave finite values)" if code == ERR_NONFINITE_STATE else
                    "the integrator (every force term gave finite values)")
        if probe is not None:
            for t in self.solver.terms:
                self.acc.clear()
                for op in t.ops(self.model, st, self.acc, self.model.dt):
                    op()
                fm = np.concatenate([self.acc.f.numpy()[probe], self.acc.m.numpy()[probe]])
                if not np.all(np.isfinite(fm)):
                    term = f"term '{t.name}'"
                    break
            self.acc.clear()
        return (f"run stopped at {where}: {who}: {_ERR_TEXT.get(code, 'unknown')}, from {term} "
                f"[{int(err[0])} cell-step(s) flagged]; time step {self.model.dt:.4g} s, "
                f"critical estimate {self.model.stability.dt_crit:.4g} s; the state is kept as it was before")

    # -- stepping
    def step(self, nsteps: int = 1, dt: float | None = None):
        """Advance ``nsteps`` steps of ``dt`` [s] (default: the model's), with a host check
        every ``numerics.check_interval`` steps. With graphs on, the steps between two checks
        are captured once (per buffer parity, length and capacity) and replayed as one graph."""
        dt = self.model.dt if dt is None else dt
        ci = self.model.params.numerics.check_interval
        left = int(nsteps)
        while left > 0:
            k = min(left, ci - self._since_check)
            if self.use_graphs and k > 1 and dt == self.model.dt:
                self._replay(k, dt)
            else:
                self._launch(k, dt)
            self._since_check += k
            left -= k
            if self._since_check >= ci:
                self.check()

    def _launch(self, k: int, dt: float):
        """``k`` steps launched one by one (swapping the double-buffered states)."""
        for _ in range(k):
            a, b = self.states[self._cur], self.states[1 - self._cur]
            self.solver.step(a, b, self.control, dt)
            self._cur = 1 - self._cur

    def _replay(self, k: int, dt: float):
        import warp as wp

        key = (self._cur, k)
        graph = self._graphs.get(key)
        if graph is None:
            st = (self.states[self._cur], self.states[1 - self._cur])
            progs = [self.solver.program(st[0], st[1], self.control, dt),
                     self.solver.program(st[1], st[0], self.control, dt)]
            try:
                with wp.ScopedCapture(device=self.model.device) as cap:
                    for s in range(k):
                        for op in progs[s % 2]:
                            op()
            except Exception as e:  # pragma: no cover - device without capture support
                if self.model.params.numerics.graph == "on":
                    raise
                sys.stderr.write(f"warpfilm: graph capture failed on {self.model.device} ({e}); stepping without graphs\n")
                self.use_graphs = False
                self._launch(k, dt)
                return
            graph = cap.graph
            if len(self._graphs) > 16:
                self._graphs.clear()
            self._graphs[key] = graph
        wp.capture_launch(graph)
        self._cur = (self._cur + k) % 2

    def launches_per_step(self) -> list[str]:
        """Names of the operations one step replays (kernel launches, grid builds, scans)."""
        a, b = self.states[self._cur], self.states[1 - self._cur]
        names = []
        for op in self.solver.program(a, b, self.control, self.model.dt):
            k = getattr(getattr(op, "__self__", None), "kernel", None)
            names.append(k.key.split("__")[-1] if k is not None else getattr(op, "op_name", "op"))
        return names

    def run(self, duration: float, *, writer=None, frame_interval: float | None = None,
            progress: bool = False, stop_count: int | None = None, stream=sys.stderr, end_step: int | None = None,
            wall_limit: float | None = None, should_stop=None):
        """Advance by ``duration`` [s] (or up to the absolute step ``end_step``: a resumed run);
        write a frame every ``frame_interval`` [s] of simulated time, counted from t = 0, plus
        one at the start of a fresh run and one at the end, through ``writer.write_frame(sim)``
        (which also checkpoints); stop early once ``stop_count`` cells exist. ``wall_limit`` [s]:
        stop at the first host check after that much wall time and write a checkpoint there
        (``writer.write_checkpoint``), so the run can be resumed (a batch queue's time limit);
        ``should_stop()`` (a callable, e.g. set by a SIGTERM handler) stops the same way.
        Progress: a bar with simulated time, cells, steps/s and ETA. Returns counters (steps,
        wall time, cell-steps/s, and ``wall_limited``)."""
        dt = self.model.dt
        start = self.state.steps
        if end_step is None:
            end_step = start + int(math.ceil(duration / dt - 1e-9))
        nsteps = max(0, end_step - start)
        per_frame = (nsteps + start + 1) if not frame_interval else max(1, int(round(frame_interval / dt)))
        ci = self.model.params.numerics.check_interval
        t0 = _time.perf_counter()
        cell_steps = 0
        count = self.check()
        if writer is not None and writer.nframes == 0:
            writer.write_frame(self)
        done = 0
        last_print = 0.0
        stopped = stop_count is not None and count >= stop_count
        wall_limited = False
        while done < nsteps and not stopped and not wall_limited:
            step = start + done
            chunk = min(ci - self._since_check, nsteps - done, per_frame - (step % per_frame))
            self.step(chunk)
            done += chunk
            count_before = count
            at_frame = (start + done) % per_frame == 0 or done == nsteps
            if self._since_check != 0 and at_frame:
                self.check()
            count = self.count
            cell_steps += chunk * 0.5 * (count_before + count)
            stopped = stop_count is not None and count >= stop_count
            if stopped and self._since_check != 0:
                self.check()
            if writer is not None and (at_frame or stopped):
                writer.write_frame(self)
            now = _time.perf_counter()
            if (done < nsteps and not stopped and ((wall_limit is not None and now - t0 >= wall_limit)
                                                   or (should_stop is not None and should_stop()))):
                wall_limited = True
                if self._since_check != 0:
                    self.check()
                if writer is not None:
                    writer.write_checkpoint(self)
            if progress and (now - last_print > 0.5 or done == nsteps or stopped):
                last_print = now
                el = now - t0
                rate = done / el if el > 0 else 0.0
                eta = (nsteps - done) / rate if rate > 0 else float("inf")
                frac = done / nsteps if nsteps else 1.0
                bar = "#" * int(20 * frac) + "-" * (20 - int(20 * frac))
                stream.write(
                    f"\r  [{bar}] {100 * frac:5.1f}%  t = {self.state.time / 3600:7.3f} h  cells {count:7d}  "
                    f"{rate:7.0f} steps/s  ETA {eta:6.0f} s "
                )
                stream.flush()
        if progress:
            stream.write("\n")
        wall = _time.perf_counter() - t0
        return {"steps": done, "wall_s": wall, "cells": count, "stopped": stopped, "wall_limited": wall_limited,
                "cell_steps_per_s": cell_steps / wall if wall > 0 else float("nan")}


def build_scene(scene, device=None, gel_network: dict | None = None, progress=None):
    """The model of a scene (``warpfilm.scene.Scene``) and a Simulation with its seed cells
    placed: ``model, sim = build_scene(load_scene("colony"), device="cpu")``. With a gel the
    builder fills ``model.gel`` first (``gel_network``: the stored network of a run file,
    used instead of building a new one; ``progress``: a stream for the builder's progress)."""
    model = Model(scene.params, scene.effects, scene.box, device=device)
    if model.has("gel"):
        if gel_network is None:
            Gel.build(model, void_centres=scene.seeds["position"], progress=progress)
        else:
            net = dict(gel_network)
            Gel(model, net.pop("x_ref"), net.pop("anchor"), net.pop("ymod"), network=net)
    sim = Simulation(model, capacity=scene.run.get("capacity", 64))
    sim.add_cells(scene.seeds["position"], scene.seeds["director"], scene.seeds["length"])
    return model, sim
