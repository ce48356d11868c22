"""Per-cell virial stress, docs/model.md §10 eqs. (18)–(19), computed by kernels on the device.

σ_i = (W_i^int + W_i^vis) / V_i [Pa = pN/µm²], V_i = 4/3 πR³ + πR²L. W^int sums r ⊗ F over the
cell's contacts with the forces at their points of action (cell–cell, cell–gel, substrate
elastic + adhesion); W^vis over the viscous forces (ambient drag of the rod, substrate
friction). Each declared term adds its own part (``virial`` of the objects in
``warpfilm.terms``, launched from the same pair routine as its forces). A scene that declares
the ``stress`` effect gets ``stress`` and ``stress_viscous`` (n, 3, 3) in every frame; the
kernels run only at frames, so ordinary steps cost nothing extra. Gel particles: each term's
virial per particle (springs and angles, and the particle ends of the cell–gel contacts),
``gel/stress`` as 6 components.
"""
from __future__ import annotations

import numpy as np
import warp as wp


def cell_virials(sim, all_slots: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(W_int, W_vis) of the live cells, each (n, 3, 3) float64 [pN·µm] (``all_slots``: of
    every slot of every world, dead ones 0). ``sim`` may be one world of a batch
    (``warpfilm.worlds.WorldView``): the batch's virials, computed once per step, sliced."""
    if hasattr(sim, "batch"):
        from .worlds import batch_cell_virials

        return batch_cell_virials(sim)
    m, st = sim.model, sim.state
    if st.nworlds > 1 and not all_slots:
        raise ValueError("cell_virials of a batch of worlds: pass all_slots=True (every world's slots) or one "
                         "world's view (warpfilm.worlds.WorldView)")
    p, dev = m.params, m.device
    w_int = wp.zeros(st.slots, dtype=m.mat, device=dev)
    w_vis = wp.zeros(st.slots, dtype=m.mat, device=dev)
    for t in sim.solver.terms:
        if hasattr(t, "virial"):
            t.virial(m, st, w_int, w_vis)
    if p.dynamics.ambient_viscosity > 0:  # the ambient drag is the integrator's, not a term's
        wp.launch(m.kernels.drag_virial, dim=st.slots, inputs=[sim.solver.p, st.count, st.n, st.length, st.omega],
                  outputs=[w_vis], device=dev)
    n = st.slots if all_slots else st.live_count()
    return w_int.numpy()[:n].astype(np.float64), w_vis.numpy()[:n].astype(np.float64)


def cell_stress(sim) -> tuple[np.ndarray, np.ndarray]:
    """(σ, σ_vis) of the live cells, (n, 3, 3) [Pa]; σ includes σ_vis."""
    w_int, w_vis = cell_virials(sim)
    r = sim.model.params.cell.radius
    length = sim.state.length.numpy()[: w_int.shape[0]].astype(np.float64)
    vol = 4.0 / 3.0 * np.pi * r**3 + np.pi * r * r * length
    return (w_int + w_vis) / vol[:, None, None], w_vis / vol[:, None, None]


def gel_virials(sim) -> np.ndarray:
    """Virial per gel particle (m, 3, 3) float64 [pN·µm]: every declared term's part (the
    network's springs and angles, the cell–gel contacts' particle ends; ``gel_virial`` of the
    objects in ``warpfilm.terms``). With the cells' ``cell_virials`` it sums to the global
    virial Σ (x_j − x_i) ⊗ F_ij of all pair forces. ``sim`` may be one world of a batch."""
    if hasattr(sim, "batch"):
        from .worlds import batch_gel_virials

        return batch_gel_virials(sim)
    m, st = sim.model, sim.state
    w = wp.zeros(m.gel.count, dtype=m.mat, device=m.device)
    for t in sim.solver.terms:
        if hasattr(t, "gel_virial"):
            t.gel_virial(m, st, w)
    return w.numpy().astype(np.float64)


def gel_stress(sim) -> np.ndarray:
    """Stress per gel particle (m, 3, 3) float64 [Pa]: its virial (``gel_virials``) over the
    volume per particle 1/ρ (ρ = ``gel.number_density``). The mean over a region is the stress
    there (tension positive); next to cells it includes their contact forces, so the two sides
    of the interface balance."""
    return gel_virials(sim) * sim.model.params.gel.number_density


def gel_particle_stress(sim) -> np.ndarray:
    """``gel_stress`` of the current state as (m, 6) float32 [Pa]: xx, yy, zz, xy, xz, yz."""
    s = gel_stress(sim)
    return np.stack([s[:, 0, 0], s[:, 1, 1], s[:, 2, 2], s[:, 0, 1], s[:, 0, 2], s[:, 1, 2]], axis=1).astype(np.float32)
