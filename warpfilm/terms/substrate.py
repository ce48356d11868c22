"""The glass under the cells (``Substrate``): elastic, adhesion and friction by quadrature along
each cell's axis, docs/model.md eqs. (7)–(12) and (15)–(16); its virial and its evaluation API
(kernels: ``kernels.substrate``).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels.substrate import substrate_kernels
from ..params import Parameters
from .base import gauss_legendre_unit, launch


class Substrate:
    """Rigid plane z = 0: elastic (7–9), adhesion (10–12), friction (15–16) by quadrature."""

    name = "substrate"
    #: the parts of the evaluation API
    PARTS = {"elastic": 0, "adhesion": 1, "friction": 2}

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.substrate.SubstrateParams`` of ``p`` (its quadrature rule on ``device``)."""
        c, s = p.cell, p.substrate
        npr = np.float64 if real == wp.float64 else np.float32
        u, w = gauss_legendre_unit(s.quadrature_points)
        b = substrate_kernels(real).SubstrateParams()
        b.radius = c.radius
        b.shell_modulus = c.shell_modulus
        b.core_modulus = c.core_modulus
        b.core_overlap = c.core_overlap
        b.adhesion = s.adhesion
        b.friction = s.friction
        b.adhesion_regularization = s.adhesion_regularization
        b.nodes = wp.array(u.astype(npr), dtype=real, device=device)
        b.weights = wp.array(w.astype(npr), dtype=real, device=device)
        return b

    def __init__(self, model, capacity: int):
        self.k = substrate_kernels(model.real)
        #: one ``SubstrateParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real, model.device)

    def resize(self, model, capacity: int):
        pass

    def ops(self, model, state, acc, dt: float = 0.0):
        return [launch(model, self.k.substrate_forces, state.slots,
                       [self.p, model.cell_stiff_factor * dt, state.count, state.x, state.n, state.length],
                       [acc.f, acc.m, acc.energy, acc.jac_uu, acc.jac_uw, acc.jac_ww])]

    def virial(self, model, state, w_int, w_vis):
        wp.launch(self.k.substrate_virial, dim=state.slots,
                  inputs=[self.p, state.count, state.x, state.n, state.length, state.u, state.omega],
                  outputs=[w_int, w_vis], device=model.device)

    @classmethod
    def evaluate(cls, p: Parameters, real, device, part: str, x, n, length, u, omega, energy, f, m):
        """One part (``PARTS``) of the substrate term for each cell independently (evaluation API)."""
        wp.launch(substrate_kernels(real).substrate_batch, dim=x.shape[0],
                  inputs=[cls.PARTS[part], cls.bind(p, real, device), x, n, length, u, omega],
                  outputs=[energy, f, m], device=device)
