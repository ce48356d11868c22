"""The run loop: integrator steps, host checks at a fixed cadence, frames, progress.

Host work happens only every ``numerics.check_interval`` steps (read count, guards,
overflow; grow capacity ×2 when more than half full) and at output frames. Between checks
the population can at most double (a cell divides at most once per newborn-to-division
time, far longer than a check interval), so capacity ≥ 2·count never overflows; if it did,
the mothers concerned simply wait a step (division kernel) and nothing is lost.
"""
from __future__ import annotations

import sys

import numpy as np

from . import stress
from .driver import drive, end_step
from .kernels.guards import (
    ERR_DISPLACEMENT,
    ERR_GEL_PAIR_OVERFLOW,
    ERR_NONFINITE_FORCE,
    ERR_NONFINITE_GEL,
    ERR_NONFINITE_STATE,
)
from .model import _KINEMATIC, CHECKPOINT_CELLS, CHECKPOINT_INTS, PER_WORLD_INTS, Model, State
from .solver import Solver

_ERR_TEXT = {ERR_NONFINITE_FORCE: "non-finite force or moment",
             ERR_NONFINITE_STATE: "non-finite velocity, position or director",
             ERR_DISPLACEMENT: "displacement per step above numerics.max_displacement",
             ERR_NONFINITE_GEL: "non-finite force on a gel particle",
             ERR_GEL_PAIR_OVERFLOW: "more unbonded neighbours within gel.exclusion_range + gel.exclusion_skin than "
                                    "the excluded volume's Verlet-list row holds (warpfilm.terms.gel.pair_slots: twice the "
                                    "particles within that distance at the built density)"}


class SimulationError(RuntimeError):
    """The run stopped on a guard; the message names step, cell and cause."""


class FineRegionExceeded(SimulationError):
    """A cell came within reach of a graded gel's coarse particles (docs/model.md §5)."""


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
        self.since_check = 0
        self.count = 0
        self.counts = np.zeros(model.nworlds, dtype=np.int64)
        g = model.params.numerics.graph
        #: replay the steps between host checks as one captured graph (CUDA graph on a GPU)
        #: ("auto": not for the global scheme on the CPU, where capturing its ~3L launches per
        #: step costs about a second per 50-step graph and replaying them saves nothing)
        self.use_graphs = g == "on" or (g == "auto" and not (model.global_solve and model.device.is_cpu))
        self._graphs = {}
        self._virial_cache = None

    @property
    def state(self) -> State:
        return self.states[self._cur]

    @property
    def gel(self):
        """The model's gel network (``warpfilm.gel.Gel``), or None."""
        return self.model.gel

    @property
    def acc(self):
        """The solver's accumulators (``terms.base.Accumulators``)."""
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
        if self.gel is not None and self.gel.graded:
            self._check_fine_region(st, counts)
            if self.gel.active_region is not None:  # cells only ever meet active gel (gel.active_region)
                k = int(counts[0])
                msg = self.gel.check_active(st.x.numpy()[:k], st.n.numpy()[:k], st.length.numpy()[:k])
                if msg is not None:
                    raise FineRegionExceeded(f"run stopped at step {st.steps} (t ~ {st.time:.6g} s): {msg}")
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
        self.since_check = 0
        return count

    def _check_fine_region(self, st, counts):
        """Cells only ever meet fine gel (docs/model.md §5 Decision "A graded network"): stop the
        run (``FineRegionExceeded``, exit 3) when a cell tip comes within the cell–gel reach
        (R + R_gel) and two fine spacings of the fine region's edge. Under ``lateral_compression``
        the fine particles have moved with the anchors' strain ε (the carried interior), so the cells
        are mapped back by it (x_ref = c + (x − c)/(1 + ε), c the box centre) before the test: the
        region is the reference state's."""
        region = self.gel.region
        p = self.model.params
        reach = p.cell.radius + p.gel.particle_radius + 2.0 * region.a0
        x, n, length = st.x.numpy(), st.n.numpy(), st.length.numpy()
        if self.model.has("lateral_compression"):
            stretch = 1.0 + self.control.anchor_strain.numpy()[0].astype(np.float64)
            c = np.array([self.gel.centre[a] for a in range(3)], dtype=np.float64)
            x, n = c + (x - c) / stretch, n / stretch
            reach /= float(stretch.min())
        for w in range(self.model.nworlds):
            sl = st.world_range(w)
            k = int(counts[w])
            d, i = region.check(x[sl][:k], n[sl][:k], length[sl][:k], reach)
            if d > region.radius:
                who = f"world {w}: " if self.model.nworlds > 1 else ""
                need = region.radius + (d - region.radius) * 1.5 + 5.0
                if region.height > 0:  # the lens: widen both semi-axes by the ball's rule
                    grow = need / region.radius
                    where = (f"{d - region.radius:.2f} um beyond the edge of the graded gel's lens-shaped fine region "
                             f"({region.radius:.2f} um wide, {region.height:.2f} um high")
                    advice = (f"--set gel.fine_radius={need:.0f} --set gel.fine_height={region.height * grow:.0f}, or "
                              f"--set gel.fine_shape='\"ball\"'")
                else:
                    where = (f"{d:.2f} um from the centre of the graded gel's fine region (radius "
                             f"{region.radius:.2f} um")
                    advice = f"--set gel.fine_radius={need:.0f}"
                raise FineRegionExceeded(
                    f"run stopped at step {st.steps} (t ~ {st.time:.6g} s): {who}cell id "
                    f"{int(st.cell_id.numpy()[sl][i])} reaches {where}, reach of the cell–gel contact and two "
                    f"spacings included): it would meet coarse gel. Run the scene again with a wider region, e.g. "
                    f"{advice} (the network is built for its region, so this run cannot be resumed with another); "
                    f"its frames up to here are kept")

    def _diagnose(self, err) -> str:
        """Name the step, the agent and the term of a fired guard (the device halted the state)."""
        st, code, slot = self.state, int(err[1]), int(err[2])
        gel_code = code in (ERR_NONFINITE_GEL, ERR_GEL_PAIR_OVERFLOW)
        # the gel's guards do not record the step: the list build runs before the cells' integrator
        # (which then leaves the counter at that step), the gel's integrator after it (one on)
        step = (st.steps - (code == ERR_NONFINITE_GEL)) if gel_code else int(err[3])
        where = f"step {step} (t ~ {st.time:.6g} s)"
        if gel_code:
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
            k = min(left, ci - self.since_check)
            if self.use_graphs and k > 1 and dt == self.model.dt:
                self._replay(k, dt)
            else:
                self._launch(k, dt)
            self.since_check += k
            left -= k
            if self.since_check >= ci:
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
            wall_limit: float | None = None, should_stop=None) -> dict:
        """Advance a single world by ``duration`` [s] (or up to the absolute step ``end_step``:
        a resumed run) through the run loop (``warpfilm.driver.drive``): a frame every
        ``frame_interval`` [s] of simulated time counted from t = 0, one at the start of a fresh
        run and one at the end, through ``writer`` (a ``warpfilm.io.RunWriter`` of this model,
        which also checkpoints); stop early once ``stop_count`` cells exist; ``wall_limit`` [s]
        or ``should_stop()`` stop at the next host check with a checkpoint. Returns the counters
        (steps, wall time, cells, cell-steps/s, ``stopped``, ``wall_limited``)."""
        if self.model.nworlds != 1:
            raise ValueError("Simulation.run steps one world; a batch runs through warpfilm.driver.drive "
                             "(or warpfilm.runner.start with several scenes)")
        end = _end_step_of(self, duration, end_step)
        return drive(self, [writer], [{"frame_interval": frame_interval, "stop_count": stop_count}], [end],
                     progress=progress, stream=stream, wall_limit=wall_limit, should_stop=should_stop)[0]

    # -- a world's data for run files (warpfilm.io.RunWriter)
    def _virials(self):
        """The batch's all-slot cell virials and gel virials of the current step, computed once
        per step for every world's frame."""
        key = (self.state.steps, self._cur, id(self.state))
        if self._virial_cache is None or self._virial_cache[0] != key:
            cells = stress.cell_virials(self, all_slots=True)
            gel = stress.gel_virials(self, all_worlds=True) if self.gel is not None else None
            self._virial_cache = (key, cells, gel)
        return self._virial_cache[1], self._virial_cache[2]

    def frame(self, world: int = 0, gel: bool = True) -> dict:
        """World ``world``'s frame as host arrays (``warpfilm.io.RunWriter.write_frame``):
        ``time`` [s], ``step``, ``capped`` (its trust-region count so far), ``cells`` (its live
        cells: ``State.to_numpy``, ``radius``, and with
        the ``stress`` effect ``stress``/``stress_viscous`` [Pa]) and, with ``gel`` and a gel,
        ``gel_position`` (m, 3) float32 [µm] (its particles) and with stress ``gel_stress``."""
        st = self.state
        d = st.to_numpy(world)
        d["radius"] = np.full(d["length"].shape[0], self.model.params.cell.radius)
        has_stress = self.model.has("stress")
        if has_stress:
            cv, gv = self._virials()
            d["stress"], d["stress_viscous"] = stress.cell_stress(self, world, virials=cv)
        out = {"time": st.time, "step": st.steps, "cells": d, "capped": int(st.capped.numpy()[world])}
        if gel and self.gel is not None:
            out["gel_position"] = st.gel_x.numpy()[self.gel.world_slice(world)].astype(np.float32)
            if has_stress:
                out["gel_stress"] = stress.gel_particle_stress(self, world, virials=gv)
        return out

    def checkpoint(self, world: int = 0) -> dict:
        """World ``world``'s checkpoint (``warpfilm.io.RunWriter.write_checkpoint``): its slots of
        every per-cell array at full capacity (``CHECKPOINT_CELLS``), ``ints`` (its count, next id and
        trust-region count; the batch's step and overflow flag; the capacity), the clock, its
        gel particles' positions and velocities and the control's anchor arrays."""
        st = self.state
        sl = st.world_range(world)
        ck = {name: getattr(st, name).numpy()[sl] for name in CHECKPOINT_CELLS}
        ints = {name: int(getattr(st, name).numpy()[world if name in PER_WORLD_INTS else 0]) for name in CHECKPOINT_INTS}
        ints["capacity"] = st.capacity
        ck["ints"] = ints
        ck["clock"] = st.clock.numpy()
        if self.gel is not None:
            gs = self.gel.world_slice(world)
            ck["gel_x"] = st.gel_x.numpy()[gs]
            ck["gel_v"] = st.gel_v.numpy()[gs]
            for name in ("anchor_disp", "anchor_strain"):
                ck["gel_" + name] = getattr(self.control, name).numpy()
            ck["gel_active_radius"] = self.gel.active_radius.numpy()  # the active region's R_act
        return ck

    def restore(self, cks) -> None:
        """Put one checkpoint per world (``Run.checkpoint()``, a list; or one dict for a single
        world) into this freshly built simulation: every world's slots, the shared step and
        clock (world 0's: a batch resumes from checkpoints at one step), the gel."""
        import warp as wp

        cks = [cks] if isinstance(cks, dict) else list(cks)
        if len(cks) != self.model.nworlds:
            raise ValueError(f"restore: {len(cks)} checkpoints for {self.model.nworlds} worlds")
        cap = max(int(ck["ints"]["capacity"]) for ck in cks)
        self.reallocate(cap)
        st0 = self.state
        host = {name: getattr(st0, name).numpy() for name in CHECKPOINT_CELLS}
        ints = {name: getattr(st0, name).numpy() for name in PER_WORLD_INTS}
        for w, ck in enumerate(cks):
            b = w * cap
            c = int(ck["ints"]["capacity"])
            for name, a in host.items():
                a[b:b + c] = ck[name]
            for name, a in ints.items():
                a[w] = ck["ints"][name]
        for st in self.states:
            for name in _KINEMATIC:
                getattr(st, name).assign(host[name])
        for name in CHECKPOINT_CELLS:
            if name not in _KINEMATIC:
                getattr(st0, name).assign(host[name])
        for name, a in ints.items():
            getattr(st0, name).assign(a)
        ck = cks[0]
        st0.step.assign(np.array([ck["ints"]["step"]], dtype=np.int64))
        st0.overflow.assign(np.array([max(int(c["ints"]["overflow"]) for c in cks)], dtype=np.int32))
        st0.clock.assign(ck["clock"])
        st0.error.zero_()
        if self.gel is not None:
            for st in self.states:
                for name in ("x", "v"):
                    a = getattr(st, "gel_" + name).numpy()
                    for w, c in enumerate(cks):
                        a[self.gel.world_slice(w)] = c["gel_" + name]
                    getattr(st, "gel_" + name).assign(a)
            for name in ("anchor_disp", "anchor_strain"):
                getattr(self.control, name).assign(ck["gel_" + name])
            if "gel_active_radius" in ck:  # older run files: none (no active region)
                self.gel.active_radius.assign(ck["gel_active_radius"])
        wp.synchronize_device(self.model.device)
        self.check()

    # -- retired worlds of a batch (warpfilm.driver)
    def retire(self, world: int) -> int:
        """Set ``world``'s live count to 0 and its ``live`` flag to 0 on the device, so every
        later launch skips its cells and its gel particles; returns the count it had
        (``unretire`` puts it back)."""
        c = self.state.count.numpy()
        was = int(c[world])
        c[world] = 0
        self.state.count.assign(c)
        live = self.state.live.numpy()
        live[world] = 0
        self.state.live.assign(live)
        self.counts[world] = 0
        return was

    def unretire(self, counts: dict) -> None:
        """Put back the live counts and flags of retired worlds (``{world: count}``)."""
        c = self.state.count.numpy()
        live = self.state.live.numpy()
        for w, n in counts.items():
            c[w] = n
            live[w] = 1
            self.counts[w] = n
        self.state.count.assign(c)
        self.state.live.assign(live)
        self.count = int(self.counts.sum())


def _end_step_of(sim, duration, end):
    return end_step(duration, sim.model.dt, sim.state.steps) if end is None else int(end)
