"""The cells' noise and growth: ``Noise`` (the symmetry-breaking white random forces and
moments, per-step amplitude ∝ √(Δt_ref/Δt), docs/model.md §8; kernels: ``kernels.integrator``)
and ``Growth`` (growth and division by prefix-scan compaction, §2; kernels: ``kernels.population``).
"""
from __future__ import annotations

import warp as wp

from ..kernels.integrator import integrator_kernels
from ..kernels.population import population_kernels
from ..params import Parameters
from .base import launch, named

#: Δt_ref [s]: the step at which ``dynamics.noise`` is the per-step amplitude (the default step,
#: t_double / steps_per_doubling = 3600 s / 10⁴; docs/model.md §8 Decision)
DT_REF = 0.36


def noise_step_factor(dt: float) -> float:
    """√(Δt_ref/Δt): the per-step amplitude of a white random force at step ``dt`` [s]
    relative to the one at ``DT_REF``, so runs at any step sample the same process (docs/model.md
    §8 Decision). Exactly 1.0 at ``DT_REF`` (no arithmetic: runs at the default step are bit for
    bit those of a fixed per-step amplitude)."""
    if dt == DT_REF:
        return 1.0
    if not dt > 0.0:
        raise ValueError(f"noise: time step {dt!r} s is not allowed: expected > 0")
    return (DT_REF / dt) ** 0.5


class Noise:
    """Symmetry-breaking white random force and moment (docs/model.md §8): per step of Δt, a
    force of 10⁻⁷E₀R² and a moment of 10⁻⁷E₀R³ (``dynamics.noise``) times √(Δt_ref/Δt)."""

    name = "noise"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=(), *, dt: float):
        """``kernels.integrator.NoiseParams`` of ``p`` at the step ``dt`` [s] (the model's,
        ``Model.dt``): seed, per-step force amplitude [pN] and moment amplitude [pN·µm], each
        ``dynamics.noise`` × E₀R² (R³) × ``noise_step_factor(dt)``."""
        c, d = p.cell, p.dynamics
        b = integrator_kernels(real).NoiseParams()
        b.seed = d.seed
        force = d.noise * c.shell_modulus * c.radius**2
        moment = d.noise * c.shell_modulus * c.radius**3
        if dt != DT_REF:  # at the default step the amplitudes are left as they were, bit for bit
            k = noise_step_factor(dt)
            force, moment = force * k, moment * k
        b.force = force
        b.moment = moment
        return b

    def __init__(self, model, capacity: int):
        #: one ``NoiseParams`` per world (device array), at the model's step
        self.p = model.bind_worlds(self.bind, model.real, dt=model.dt)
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
