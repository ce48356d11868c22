"""Cell–cell contact (``CellContact``): the Hertz hard-core/soft-shell law of docs/model.md
eqs. (1)–(2) over a cell list of the centres, its virial and its evaluation API
(kernels: ``kernels.contact``).
"""
from __future__ import annotations

import warp as wp

from ..kernels.contact import contact_kernels
from ..params import Parameters
from .base import CellList, hertz_stiffness, launch


class CellContact:
    """Cell–cell Hertz contact, docs/model.md eqs. (1)–(2), over a cell list of the centres.

    The list is rebuilt from the current centres at every evaluation (a key per slot, a radix
    sort over the key bits, per-cell ranges: ``CellList``), with cell width and query radius
    ``cell.contact_range`` = L_max + 2R, the largest centre distance of any touching pair, so
    no contact can be missed.
    """

    name = "cell_contact"

    @staticmethod
    def bind(p: Parameters, real, device=None, effects=()):
        """``kernels.contact.CellContactParams`` of ``p``."""
        c, n = p.cell, p.numerics
        b = contact_kernels(real).CellContactParams()
        b.radius = c.radius
        b.shell_modulus = c.shell_modulus
        b.core_modulus = c.core_modulus
        b.core_overlap = c.core_overlap
        b.parallel_tolerance = n.parallel_tolerance
        b.line_contact = 1.0 if n.contact_law == "line" else 0.0
        b.search_radius = c.contact_range
        b.k_floor = hertz_stiffness(p, n.design_overlap)
        return b

    def __init__(self, model, capacity: int):
        self.k = contact_kernels(model.real)
        #: one ``CellContactParams`` per world (device array)
        self.p = model.bind_worlds(self.bind, model.real)
        self.resize(model, capacity)

    def resize(self, model, capacity: int):
        self.cells = CellList(model, capacity, model.search_radius, model.grid_dims)

    def _walk(self, model, kernel, state, stiff_dt, outputs):
        return launch(model, kernel, state.slots,
                      [self.p, self.cells.grid, stiff_dt, state.count, state.x, state.n, state.length, state.cell_id],
                      outputs)

    def ops(self, model, state, acc, dt: float = 0.0):
        """The list rebuild and the pair walk: forces, own blocks (× ``model.cell_stiff_factor``
        Δt) and, in the global scheme, the pair list ``acc.pairs``."""
        none = wp.empty(0, dtype=model.mat, device=model.device)
        return self.cells.ops(model, state.x, "cells") + [
            self._walk(model, self.k.cell_contact, state, model.cell_stiff_factor * dt,
                       [acc.f, acc.m, acc.jac_uu, acc.jac_uw, acc.jac_ww, acc.energy, acc.max_overlap, acc.pairs,
                        none])]

    def no_pairs(self, model):
        """An empty ``PairList`` (the virial walk)."""
        pl = self.k.PairList()
        dev, real, vec = model.device, model.real, model.vec
        pl.ij = wp.empty(0, dtype=wp.vec2i, device=dev)
        pl.k = pl.kr = wp.empty(0, dtype=real, device=dev)
        pl.e = pl.ai = pl.aj = wp.empty(0, dtype=vec, device=dev)
        pl.count = wp.zeros(1, dtype=wp.int32, device=dev)
        return pl

    def virial(self, model, state, w_int, w_vis):
        self.cells.build(model, state.x)
        vec, real, dev = model.vec, model.real, model.device
        e3, e33 = wp.empty(0, dtype=vec, device=dev), wp.empty(0, dtype=model.mat, device=dev)
        self._walk(model, self.k.cell_virial, state, 0.0,
                   [e3, e3, e33, e33, e33, wp.empty(0, dtype=real, device=dev), wp.empty(0, dtype=real, device=dev),
                    self.no_pairs(model), w_int])()

    @classmethod
    def evaluate(cls, p: Parameters, real, device, x, n, length, energy, f, m):
        """Every pair of each configuration (b, n) by brute force (evaluation API)."""
        wp.launch(contact_kernels(real).cell_contact_batch, dim=x.shape, inputs=[cls.bind(p, real), x, n, length],
                  outputs=[energy, f, m], device=device)
