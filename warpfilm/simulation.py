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

from .model import Model, State
from .solver import Solver
from .terms import Accumulators

_ERR_TEXT = {1: "non-finite force or moment", 2: "non-finite velocity, position or director", 3: "displacement per step above numerics.max_displacement",
             4: "non-finite force on a gel particle"}


class SimulationError(RuntimeError):
    """The run stopped on a guard; the message names step, cell and cause."""


class Simulation:
    """A model, a double-buffered state, the solver and the host-side cadence."""

    def __init__(self, model: Model, capacity: int = 64, energy: bool = False, gel=None):
        self.model = model
        self.gel = gel
        self._energy = energy
        self.capacity = max(int(capacity), 2)
        self.states = [State(model, self.capacity)]
        self.states.append(State(model, self.capacity, shared=self.states[0]))
        self.acc = Accumulators(model, self.capacity, energy=energy)
        self.solver = Solver(model, self.capacity, gel=gel)
        self._cur = 0
        self._since_check = 0
        self.last_checked_step = 0
        self.count = 0

    @property
    def state(self) -> State:
        return self.states[self._cur]

    def add_cells(self, position, director, length, **kw):
        position = np.atleast_2d(position)
        need = 2 * position.shape[0]
        if need > self.capacity:
            self._grow(need)
        self.state.set_cells(position, director, length, **kw)
        other = self.states[1 - self._cur]
        for name in ("x", "n", "length", "u", "omega"):
            getattr(other, name).assign(getattr(self.state, name))

    # -- capacity
    def _grow(self, capacity: int):
        cur = self.states[self._cur].grown(capacity)
        oth = self.states[1 - self._cur].grown(capacity, shared=cur)
        self.states = [cur, oth] if self._cur == 0 else [oth, cur]
        self.capacity = capacity
        self.acc = Accumulators(self.model, capacity, energy=self._energy)
        self.solver.resize(capacity)

    def check(self) -> int:
        """Host check: guards, overflow, capacity. Returns the live count."""
        st = self.state
        err = st.error.numpy()
        if err[0] > 0:
            slot = int(err[2])
            who = (f"gel particle {slot}" if int(err[1]) == 4 else
                   f"cell id {int(st.cell_id.numpy()[slot])} (slot {slot})")
            step_now = st.steps
            raise SimulationError(
                f"run stopped between steps {self.last_checked_step} and {step_now} (t <= {st.time:.6g} s): "
                f"{who}: {_ERR_TEXT.get(int(err[1]), 'unknown')} "
                f"[{int(err[0])} cell-step(s) flagged]; time step {self.model.dt:.4g} s, "
                f"critical estimate {self.model.stability.dt_crit:.4g} s"
            )
        count = st.live_count()
        overflow = int(st.overflow.numpy()[0])
        if overflow or 2 * count > self.capacity:
            self._grow(max(2 * self.capacity, 2 * count))
            st = self.state
            st.overflow.zero_()
        self.last_checked_step = st.steps
        self.count = count
        self._since_check = 0
        return count

    # -- stepping
    def step(self, nsteps: int = 1, dt: float | None = None):
        dt = self.model.dt if dt is None else dt
        ci = self.model.params.numerics.check_interval
        for _ in range(int(nsteps)):
            a, b = self.states[self._cur], self.states[1 - self._cur]
            self.solver.step(a, b, self.acc, dt)
            self._cur = 1 - self._cur
            self._since_check += 1
            if self._since_check >= ci:
                self.check()

    def run(self, duration: float, *, writer=None, frame_interval: float | None = None,
            progress: bool = False, stop_count: int | None = None, stream=sys.stderr):
        """Advance by ``duration`` [s]; write a frame every ``frame_interval`` [s] (and at the
        start and end) through ``writer.write_frame(sim)``; stop early once ``stop_count``
        cells exist. Returns a dict of counters (steps, wall time, cell-steps/s)."""
        dt = self.model.dt
        nsteps = int(math.ceil(duration / dt - 1e-9))
        per_frame = nsteps if not frame_interval else max(1, int(round(frame_interval / dt)))
        ci = self.model.params.numerics.check_interval
        t0 = _time.perf_counter()
        cell_steps = 0
        count = self.check()
        if writer is not None:
            writer.write_frame(self)
        done = 0
        last_print = 0.0
        while done < nsteps:
            chunk = min(ci - self._since_check, nsteps - done, per_frame - (done % per_frame))
            self.step(chunk)
            done += chunk
            count_before = count
            at_frame = done % per_frame == 0 or done == nsteps
            if self._since_check != 0 and at_frame:
                self.check()
            count = self.count
            cell_steps += chunk * 0.5 * (count_before + count)
            if writer is not None and (done % per_frame == 0 or done == nsteps):
                writer.write_frame(self)
            now = _time.perf_counter()
            if progress and (now - last_print > 0.5 or done == nsteps):
                last_print = now
                el = now - t0
                rate = done / el if el > 0 else 0.0
                eta = (nsteps - done) / rate if rate > 0 else float("inf")
                stream.write(
                    f"\r  t = {self.state.time / 3600:7.3f} h  cells {count:7d}  step {done}/{nsteps}  "
                    f"{rate:8.0f} steps/s  ETA {eta:6.0f} s "
                )
                stream.flush()
            if stop_count is not None and count >= stop_count:
                if writer is not None and not (done % per_frame == 0 or done == nsteps):
                    writer.write_frame(self)
                break
        if progress:
            stream.write("\n")
        wall = _time.perf_counter() - t0
        return {"steps": done, "wall_s": wall, "cells": count,
                "cell_steps_per_s": cell_steps / wall if wall > 0 else float("nan")}
