"""The stepping code: a stateless transform ``step(state_in, state_out, control, dt)``.

Order of one step (a fixed sequence of launches on capacity-sized arrays, no host sync):
1. each declared control sets the step's inputs (the compression ramp: ``control.anchor_strain``);
2. each declared force term adds into the solver's accumulators (cell contact, substrate,
   noise, gel network, gel on glass, cell–gel), all reading ``state_in``;
3. ``integrate`` writes the cells of ``state_out`` (docs/model.md eq. 17 with implicit drag) and
   ``gel_integrate`` its gel particles; both clear the accumulators for the next step;
4. each declared updater changes ``state_out`` (growth, division).
The caller swaps the two states. The sequence for a given (state_in, state_out, control, dt)
is recorded once and replayed, so ordinary steps pay no argument packing. The solver owns
its scratch: the accumulators ``acc`` and the terms' cell lists.
"""
from __future__ import annotations

from .terms import Accumulators, build_terms, launch


class Solver:
    @staticmethod
    def bind(model):
        """``kernels.dynamics.IntegratorParams`` of the model: the integrator's binding (the
        trust region only for the implicit scheme: ``model.displacement_cap``)."""
        p = model.params
        b = model.kernels.IntegratorParams()
        b.radius = p.cell.radius
        b.density = p.numerics.density
        b.ambient_viscosity = p.dynamics.ambient_viscosity
        b.max_displacement = p.numerics.max_displacement
        b.displacement_cap = model.displacement_cap
        return b

    def __init__(self, model, capacity: int, energy: bool = False):
        self.model = model
        self.p = self.bind(model)
        if model.gel is None and model.has("gel"):
            raise ValueError("a model with the gel effect needs its gel network (warpfilm.gel.Gel.build)")
        self._energy = energy
        self.acc = Accumulators(model, capacity, energy=energy)
        self.controls = build_terms(model, capacity, "control")
        self.terms = build_terms(model, capacity, "force")
        self.updaters = build_terms(model, capacity, "update")
        self._programs = {}

    def resize(self, capacity: int):
        self.acc = Accumulators(self.model, capacity, energy=self._energy)
        for t in self.controls + self.terms + self.updaters:
            t.resize(self.model, capacity)
        self._programs.clear()

    def eval_forces(self, state):
        """Forces and moments of all declared terms on ``state`` into ``acc`` (cleared first)."""
        self.acc.clear()
        for t in self.terms:
            for op in t.ops(self.model, state, self.acc):
                op()

    def program(self, state_in, state_out, control, dt: float) -> list:
        """The recorded operations of one step (cached per buffers and dt)."""
        acc = self.acc
        key = (id(state_in), id(state_out), id(control), id(acc), dt)
        prog = self._programs.get(key)
        if prog is None:
            m = self.model
            prog = []
            for c in self.controls:
                prog += c.ops(m, state_in, control, dt)
            for t in self.terms:
                prog += t.ops(m, state_in, acc, dt)
            prog.append(launch(
                m, m.kernels.integrate, state_in.capacity,
                [self.p, dt, state_in.count, state_in.x, state_in.n, state_in.length, state_in.u, state_in.omega],
                [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, state_out.x, state_out.n, state_out.length, state_out.u, state_out.omega,
                 state_in.clock, state_in.step, state_in.error, state_in.capped]))
            gl = m.gel
            if gl is not None:
                prog.append(launch(m, gl.k.gel_integrate, gl.count,
                                   [gl.mass, gl.drag, dt, gl.anchor, gl.x_ref, gl.centre, control.anchor_disp,
                                    control.anchor_strain, state_in.gel_x, state_in.gel_v],
                                   [acc.gel_f, acc.gel_jac, state_out.gel_x, state_out.gel_v, state_in.error]))
            for u in self.updaters:
                prog += u.ops(m, state_out, acc, dt)
            if len(self._programs) > 8:
                self._programs.clear()
            self._programs[key] = prog
        return prog

    def step(self, state_in, state_out, control, dt: float):
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (population arrays shared)."""
        for op in self.program(state_in, state_out, control, dt):
            op()
