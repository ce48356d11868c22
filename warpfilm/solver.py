"""The stepping code: a stateless transform ``step(state_in, state_out, acc, dt)``.

Order of one step (a fixed sequence of launches on capacity-sized arrays, no host sync):
1. each declared force term adds into the accumulators (cell contact, substrate, noise);
2. ``integrate`` writes state_out (MODEL.md eq. 17 with implicit drag) and clears the
   accumulators for the next step; 3. each declared updater changes state_out
   (growth, division). The sequence for a given (state_in, state_out, acc, dt) is recorded
   once and replayed, so ordinary steps pay no argument packing.
"""
from __future__ import annotations

from .terms import FORCE_TERMS, UPDATERS, Accumulators, launch


class Solver:
    def __init__(self, model, capacity: int, gel=None):
        self.model = model
        self.gel = gel
        if gel is None and model.has("gel"):
            raise ValueError("a model with the gel effect needs its Gel (warpfilm.gel.Gel.build)")
        self.terms = [cls(model, capacity, gel=gel) for name, cls in FORCE_TERMS.items() if model.has(name)]
        self.updaters = [cls(model, capacity, gel=gel) for name, cls in UPDATERS.items() if model.has(name)]
        self._programs = {}

    def resize(self, capacity: int):
        for t in self.terms + self.updaters:
            t.resize(self.model, capacity)
        self._programs.clear()

    def eval_forces(self, state, acc: Accumulators):
        """Forces and moments of all declared terms on ``state`` into ``acc`` (cleared first)."""
        acc.clear()
        if self.gel is not None:
            self.gel.f.zero_()
            self.gel.jac.zero_()
        for t in self.terms:
            for op in t.ops(self.model, state, acc):
                op()

    def program(self, state_in, state_out, acc: Accumulators, dt: float) -> list:
        """The recorded operations of one step (cached per buffers and dt)."""
        key = (id(state_in), id(state_out), id(acc), dt)
        prog = self._programs.get(key)
        if prog is None:
            m, p = self.model, self.model.params
            prog = []
            for t in self.terms:
                prog += t.ops(m, state_in, acc, dt)
            prog.append(launch(
                m, m.kernels.integrate, state_in.capacity,
                [p.cell.radius, p.numerics.density, p.dynamics.ambient_viscosity, dt, p.numerics.max_displacement,
                 m.displacement_cap, state_in.count, state_in.x, state_in.n, state_in.length, state_in.u, state_in.omega],
                [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, state_out.x, state_out.n, state_out.length, state_out.u, state_out.omega,
                 state_in.clock, state_in.step, state_in.error, state_in.capped]))
            gl = self.gel
            if gl is not None:
                prog.append(launch(m, gl.k.gel_integrate, gl.count,
                                   [gl.mass, gl.drag, dt, gl.anchor, gl.x_ref, gl.centre, gl.anchor_disp, gl.anchor_strain],
                                   [gl.x, gl.v, gl.f, gl.jac, state_in.error]))
            for u in self.updaters:
                prog += u.ops(m, state_out, acc, dt)
            if len(self._programs) > 8:
                self._programs.clear()
            self._programs[key] = prog
        return prog

    def step(self, state_in, state_out, acc: Accumulators, dt: float):
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (population arrays shared)."""
        for op in self.program(state_in, state_out, acc, dt):
            op()
