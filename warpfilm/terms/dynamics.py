"""The cells' noise and growth: ``Noise`` (the symmetry-breaking random forces and moments,
docs/model.md §8; kernels: ``kernels.integrator``) and ``Growth`` (growth and division by
prefix-scan compaction, §2; kernels: ``kernels.population``).
"""
from __future__ import annotations

import warp as wp

from ..kernels.integrator import integrator_kernels
from ..kernels.population import population_kernels
from ..params import Parameters
from .base import launch, named


class Noise:
    """Symmetry-breaking random force 10⁻⁷E₀R² and moment 10⁻⁷E₀R³ per step (docs/model.md §8)."""

    name = "noise"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.integrator.NoiseParams`` of ``p``: seed, force amplitude [pN], moment
        amplitude [pN·µm]."""
        c, d = p.cell, p.dynamics
        b = integrator_kernels(real).NoiseParams()
        b.seed = d.seed
        b.force = d.noise * c.shell_modulus * c.radius**2
        b.moment = d.noise * c.shell_modulus * c.radius**3
        return b

    def __init__(self, model, capacity: int):
        #: one ``NoiseParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real)
        self.off = all(s.force == 0.0 for s in self.p.structs)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        if self.off:
            return []
        return [launch(model, integrator_kernels(model.real).noise_forces, state.slots,
                       [self.p, state.count, state.step, state.n, state.cell_id],
                       [acc.f, acc.m])]


class Growth:
    """Growth ΔL = γ(4/3 R + L)Δt and division by prefix-scan compaction (docs/model.md §2)."""

    name = "growth"

    def __init__(self, model, capacity: int):
        c = model.params.cell
        self.radius, self.division_length = c.radius, c.division_length
        self.growth_rate, self.growth_rate_cv = c.growth_rate, c.growth_rate_cv
        #: (nworlds,) the worlds' seeds (the daughters' growth rates)
        self.seed = model.world_seeds()

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt):
        k = population_kernels(model.real)
        flag, offset = acc.div_flag, acc.div_offset
        return [
            launch(model, k.grow, state.slots,
                   [self.radius, self.division_length, dt, state.count, state.gamma, state.error], [state.length, flag]),
            named("array_scan(division)", lambda: wp.utils.array_scan(flag, offset, inclusive=False)),
            launch(model, k.divide, state.slots,
                   [self.radius, self.division_length, self.seed, self.growth_rate, self.growth_rate_cv,
                    state.count, state.next_id, flag, offset],
                   [state.x, state.n, state.length, state.u, state.omega, state.gamma, state.cell_id, state.parent_id]),
            launch(model, k.finish_division, state.nworlds,
                   [state.capacity, flag, offset, state.count, state.next_id, state.overflow]),
        ]
