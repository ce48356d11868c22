"""The stepping code: a stateless transform ``step(state_in, state_out, control, dt)``.

Order of one step (a fixed sequence of launches on capacity-sized arrays, no host sync):
1. each declared control sets the step's inputs (the compression ramp: ``control.anchor_strain``);
2. each declared force term adds into the solver's accumulators (cell contact, substrate,
   noise, gel network, gel on glass, cell–gel), all reading ``state_in``;
3. ``integrate`` writes the cells of ``state_out`` (docs/model.md eq. 17 with implicit drag) and
   ``gel_integrate`` its gel particles; both clear the accumulators for the next step. In the
   globally implicit scheme (``numerics.scheme = "global"``) the coupled system of all cells is
   solved first, by block-Jacobi-preconditioned conjugate gradients over the contact walk's pair
   list: ``cg_init``, the pairs' part of the start residual, ``cg_precondition``, then
   L × (``cg_direction``, ``cg_pair_apply``, ``cg_update``), each returning at once on the device
   once converged, and ``cg_finish`` (statistics, clearing); L (``Solver.launched``, 16 at the
   start, ≤ ``numerics.cg_iterations``) is doubled at a host check after a step ran short;
   ``integrate`` takes its solution;
4. each declared updater changes ``state_out`` (growth, division). In the global scheme the
   updaters come first instead, on ``state_in`` before its forces: the step solves for the
   lengths at its end, so a state carries no unrelaxed growth increment (docs/numerics.md).
The caller swaps the two states. The sequence for a given (state_in, state_out, control, dt)
is recorded once and replayed, so ordinary steps pay no argument packing. The solver owns
its scratch: the accumulators ``acc`` and the terms' cell lists.
"""
from __future__ import annotations

import sys

import numpy as np
import warp as wp

from .kernels.gel_motion import gel_motion_kernels
from .terms.base import Accumulators, launch
from .terms.registry import build_terms


class Solver:
    @staticmethod
    def bind(model):
        """``kernels.integrator.IntegratorParams`` of the model: the integrator's binding (the
        trust region only for the implicit scheme: ``model.displacement_cap``)."""
        p = model.params
        b = model.kernels.IntegratorParams()
        b.radius = p.cell.radius
        b.density = p.numerics.density
        b.ambient_viscosity = p.dynamics.ambient_viscosity
        b.max_displacement = p.numerics.max_displacement
        b.displacement_cap = model.displacement_cap
        b.cap_change = int(model.cap_change)
        return b

    @staticmethod
    def bind_global(model):
        """``kernels.implicit.GlobalSolveParams`` of the model (the coupled solve's binding)."""
        n = model.params.numerics
        b = model.kernels.GlobalSolveParams()
        b.cg_tolerance = n.cg_tolerance
        b.cg_iterations = n.cg_iterations
        return b

    def __init__(self, model, capacity: int, energy: bool = False):
        self.model = model
        self.p = self.bind(model)
        self.gp = self.bind_global(model)
        if model.gel is None and model.has("gel"):
            raise ValueError("a model with the gel effect needs its gel network (warpfilm.gel.Gel.build)")
        self._energy = energy
        slots = capacity * model.nworlds  # the accumulators and cell lists hold every world's slots
        self.acc = Accumulators(model, slots, energy=energy)
        self.controls = build_terms(model, slots, "control")
        self.terms = build_terms(model, slots, "force")
        self.updaters = build_terms(model, slots, "update")
        self._programs = {}
        self._stats = np.zeros(8, dtype=np.int64)
        #: CG iterations launched per step (≤ numerics.cg_iterations); raised at host checks
        self.launched = min(model.params.numerics.cg_iterations, self.START_ITERATIONS)
        self._short_seen = 0

    def resize(self, capacity: int, pair_capacity: int | None = None):
        """New accumulators for ``capacity`` cells per world (the pair list: ``pair_capacity``
        pairs, by default ``numerics.pair_capacity`` per cell, never fewer than before); the
        solve's statistics carry over."""
        self._stats = self.solve_stats(raw=True)
        capacity = capacity * self.model.nworlds
        if pair_capacity is None:
            pair_capacity = max(capacity * self.model.params.numerics.pair_capacity, self.acc.pair_capacity)
        self.acc = Accumulators(self.model, capacity, energy=self._energy, pair_capacity=pair_capacity)
        for t in self.controls + self.terms + self.updaters:
            t.resize(self.model, capacity)
        self._programs.clear()

    #: CG iterations launched per step at the start of a run (then doubled as needed)
    START_ITERATIONS = 16

    def set_iterations(self, n: int):
        """Launch ``n`` CG iterations per step (≤ ``numerics.cg_iterations``); drops the programs."""
        n = max(1, min(int(n), self.model.params.numerics.cg_iterations))
        if n != self.launched:
            self.launched = n
            self._programs.clear()

    def check(self, capacity: int) -> bool:
        """Host check of the global scheme (no-op for the block scheme): (1) the iterations: a
        step that ran all the launched iterations unconverged while fewer than the cap were
        launched (``cg_stats[6]``) doubles the launched count (up to ``numerics.cg_iterations``;
        never lowered, so graphs are recaptured at most log₂(cap) times); (2) the pair list: if
        a step found more pairs than it holds (those pairs were coupled block-Jacobi,
        ``cg_stats[3]``), report it on stderr and double it (or fit the most pairs seen, ×1.5).
        True when the step programs changed (the caller drops its graphs)."""
        if not self.model.global_solve:
            return False
        changed = False
        st = self.acc.cg_stats.numpy()
        short = int(self._stats[6] + st[6])
        if short > self._short_seen:
            self._short_seen = short
            before = self.launched
            self.set_iterations(2 * self.launched)
            changed = self.launched != before
        if st[3] == 0 and st[5] <= self.acc.pair_capacity:
            return changed
        new = max(2 * self.acc.pair_capacity, int(1.5 * st[5]))
        sys.stderr.write(f"warpfilm: contact pair list full ({int(st[5])} pairs in a step, capacity "
                         f"{self.acc.pair_capacity}; {int(st[3])} pair-steps coupled block-Jacobi since the last "
                         f"check): growing it to {new} (numerics.pair_capacity sets the start)\n")
        self._overflow_reported = getattr(self, "_overflow_reported", 0) + int(st[3])
        self.resize(capacity, pair_capacity=new)
        return True

    def solve_stats(self, raw: bool = False):
        """The coupled solve's counters since the solver was built: ``steps``, ``iterations``
        (total), ``at_cap`` (steps that reached ``numerics.cg_iterations`` unconverged; they go
        on with the last iterate), ``pair_overflow`` (pair-steps beyond the pair list, coupled
        block-Jacobi), ``max_iterations``, ``max_pairs`` (of one step), ``short`` (steps that ran
        the launched iterations, fewer than the cap, unconverged: they too go on with the last
        iterate, and the next host check launches more), ``launched`` (iterations launched per
        step now). None for the block scheme."""
        if not self.model.global_solve:
            return None
        cur = self.acc.cg_stats.numpy().astype(np.int64)
        tot = self._stats.copy()
        tot[:4] += cur[:4]
        tot[4:6] = np.maximum(tot[4:6], cur[4:6])
        tot[6:] += cur[6:]
        if raw:
            return tot
        keys = ("steps", "iterations", "at_cap", "pair_overflow", "max_iterations", "max_pairs", "short")
        out = dict(zip(keys, (int(v) for v in tot)))
        out["launched"] = self.launched
        return out

    def eval_forces(self, state):
        """Forces and moments of all declared terms on ``state`` into ``acc`` (cleared first)."""
        self.acc.clear()
        for t in self.terms:
            for op in t.ops(self.model, state, self.acc):
                op()

    def program(self, state_in, state_out, control, dt: float) -> list:
        """The recorded operations of one step (cached per buffers and dt)."""
        acc = self.acc
        key = (id(state_in), id(state_out), id(control), id(acc), dt, self.launched)
        prog = self._programs.get(key)
        if prog is None:
            m = self.model
            prog = []
            for c in self.controls:
                prog += c.ops(m, state_in, control, dt)
            if m.updaters_first:  # global: the drive at the end of the step, growth and division first
                for u in self.updaters:
                    prog += u.ops(m, state_in, acc, dt)
            for t in self.terms:
                prog += t.ops(m, state_in, acc, dt)
            if m.global_solve:
                prog += self.global_ops(state_in, dt)
            prog.append(launch(
                m, m.kernels.integrate, state_in.slots,
                [self.p, dt, state_in.count, state_in.x, state_in.n, state_in.length, state_in.u, state_in.omega],
                [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.xu, acc.xw, state_out.x, state_out.n,
                 state_out.length, state_out.u, state_out.omega,
                 state_in.clock, state_in.step, state_in.error, state_in.capped]))
            gl = m.gel
            if gl is not None:
                prog.append(self._gel_step(acc, state_in, state_out, control, control.strain_step, dt))
                prog += self.sweep_ops(state_in, state_out, control, dt)
            if not m.updaters_first:
                for u in self.updaters:
                    prog += u.ops(m, state_out, acc, dt)
            if len(self._programs) > 8:
                self._programs.clear()
            self._programs[key] = prog
        return prog

    def sweep_ops(self, state_in, state_out, control, dt: float) -> list:
        """The extra relaxation sweeps of the gel (``gel.sweeps`` = n > 1; none for n = 1): n − 1
        times the gel-only operations of the gel terms (``sweep_ops``: springs, excluded volume,
        glass, the particles' side of the cell–gel contact) on the swept gel ``state_out.gel_x``
        against the cells of ``state_in`` (the cells do not move between sweeps), then the gel's
        step in place, with the anchors' targets of the step and no affine carry (that is the
        step's own); no energies (those of the step are the first sweep's)."""
        m, gl, n = self.model, self.model.gel, self.model.params.gel.sweeps
        if gl is None or n <= 1:
            return []
        if getattr(self, "_sweep_scratch", None) is None or self._sweep_scratch[0] is not self.acc:
            zero = wp.zeros(1, dtype=m.vec, device=m.device)
            acc = _SweepAccumulators(self.acc.gel_f, self.acc.gel_jac, wp.zeros(0, dtype=m.real, device=m.device))
            self._sweep_scratch = (self.acc, zero, acc)
        _, zero, acc = self._sweep_scratch
        view = _SweepState(state_in, state_out)
        integrate = self._gel_step(acc, state_in, state_out, control, zero, dt, x_in=state_out)
        ops = []
        for _ in range(n - 1):
            for t in self.terms:
                if hasattr(t, "sweep_ops"):
                    ops += t.sweep_ops(m, view, acc, dt)
            ops.append(integrate)
        return ops

    def _gel_step(self, acc, state_in, state_out, control, strain_step, dt: float, x_in=None):
        """The gel's implicit step (``kernels.gel_motion.gel_integrate``) from ``x_in``'s gel (the
        step's input state; an extra sweep: the output, in place) into ``state_out``'s, the affine
        carry ``strain_step``, clearing ``acc``'s gel accumulators."""
        m, gl = self.model, self.model.gel
        src = state_in if x_in is None else x_in
        return launch(m, gel_motion_kernels(m.real).gel_integrate, gl.count,
                      [gl.world_mass, gl.world_drag, gl.hscale, dt, gl.anchor, gl.x_ref, gl.centre, gl.active,
                       control.anchor_disp, control.anchor_strain, strain_step, state_in.live, src.gel_x, src.gel_v],
                      [acc.gel_f, acc.gel_jac, state_out.gel_x, state_out.gel_v, state_in.error])

    def global_ops(self, state, dt: float) -> list:
        """The recorded launches of the coupled solve (A q⁺ = b, kernels.implicit ``cg_*``)."""
        m, k, a, gp, cap = self.model, self.model.kernels, self.acc, self.gp, self.launched
        nc = state.slots
        f64 = wp.empty(0, dtype=wp.float64, device=m.device)
        ops = [
            launch(m, k.cg_init, nc, [self.p, dt, state.count, state.length, state.u, state.omega, a.f, a.m],
                   [a.jac_uu, a.jac_uw, a.jac_ww, a.inv_uu, a.inv_s, a.xu, a.xw, a.ru, a.rw, a.cg_bz]),
            launch(m, k.cg_pair_apply, nc, [gp, -1, -1.0, nc, a.pairs, state.n, a.xu, a.xw, a.cg_rz, a.cg_bz],
                   [a.ru, a.rw, f64]),
            launch(m, k.cg_precondition, nc, [state.count, a.jac_uw, a.inv_uu, a.inv_s, a.ru, a.rw],
                   [a.zu, a.zw, a.cg_rz]),
        ]
        for it in range(cap):
            ops += [
                launch(m, k.cg_direction, nc,
                       [gp, it, state.count, a.jac_uu, a.jac_uw, a.jac_ww, a.zu, a.zw, a.cg_rz, a.cg_bz],
                       [a.pu, a.pw, a.apu, a.apw, a.cg_pap]),
                launch(m, k.cg_pair_apply, nc, [gp, it, 1.0, nc, a.pairs, state.n, a.pu, a.pw, a.cg_rz, a.cg_bz],
                       [a.apu, a.apw, a.cg_pap]),
                launch(m, k.cg_update, nc,
                       [gp, it, state.count, a.jac_uw, a.inv_uu, a.inv_s, a.pu, a.pw, a.apu, a.apw, a.cg_pap,
                        a.cg_bz],
                       [a.xu, a.xw, a.ru, a.rw, a.zu, a.zw, a.cg_rz]),
            ]
        ops.append(launch(m, k.cg_finish, 1, [gp, cap], [a.cg_rz, a.cg_pap, a.cg_bz, a.pairs, a.cg_stats]))
        return ops

    def step(self, state_in, state_out, control, dt: float):
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (population arrays shared)."""
        for op in self.program(state_in, state_out, control, dt):
            op()


class _SweepState:
    """What an extra gel sweep reads (``Solver.sweep_ops``): the cells of the step's input state
    (``count``, ``x``, ``n``, ``length``, ``live``, ``error``) and the gel of its output
    (``gel_x``, ``gel_v``), swept in place."""

    def __init__(self, cells, gel):
        for name in ("count", "x", "n", "length", "live", "error", "slots"):
            setattr(self, name, getattr(cells, name))
        self.gel_x, self.gel_v = gel.gel_x, gel.gel_v


class _SweepAccumulators:
    """The gel's accumulators of an extra sweep: the step's ``gel_f``/``gel_jac`` (cleared by each
    gel step) and no energy."""

    def __init__(self, gel_f, gel_jac, gel_energy):
        self.gel_f, self.gel_jac, self.gel_energy = gel_f, gel_jac, gel_energy
