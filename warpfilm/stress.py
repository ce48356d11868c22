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


def _world(sim, world):
    """``world`` checked, or the only world's index for None."""
    nw = sim.model.nworlds
    if world is None:
        if nw > 1:
            raise ValueError(f"a batch of {nw} worlds: name the world (world=w) or pass all_slots=True")
        return 0
    if not 0 <= world < nw:
        raise IndexError(f"world {world} is not in 0..{nw - 1}")
    return int(world)


def cell_virials(sim, world: int | None = None, *, all_slots: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(W_int, W_vis) of ``world``'s live cells (the only world's for None), each (n, 3, 3)
    float64 [pN·µm]; ``all_slots``: of every slot of every world (dead ones 0), in the batch's
    slot order. The kernels always run over the whole batch (one launch per term), so a frame
    of several worlds computes them once (``all_slots``) and slices (``world_part``)."""
    m, st = sim.model, sim.state
    w = None if all_slots else _world(sim, world)
    p, dev = m.params, m.device
    w_int = wp.zeros(st.slots, dtype=m.mat, device=dev)
    w_vis = wp.zeros(st.slots, dtype=m.mat, device=dev)
    for t in sim.solver.terms:
        if hasattr(t, "virial"):
            t.virial(m, st, w_int, w_vis)
    if p.dynamics.ambient_viscosity > 0:  # the ambient drag is the integrator's, not a term's
        wp.launch(m.kernels.drag_virial, dim=st.slots, inputs=[sim.solver.p, st.count, st.n, st.length, st.omega],
                  outputs=[w_vis], device=dev)
    w_int, w_vis = w_int.numpy().astype(np.float64), w_vis.numpy().astype(np.float64)
    if all_slots:
        return w_int, w_vis
    return world_part(sim, w, w_int), world_part(sim, w, w_vis)


def world_part(sim, world: int, per_slot: np.ndarray) -> np.ndarray:
    """The rows of ``world``'s live cells in an all-slots per-cell array."""
    st = sim.state
    return per_slot[st.world_range(world)][: st.live_count(world)]


def cell_stress(sim, world: int | None = None, virials=None) -> tuple[np.ndarray, np.ndarray]:
    """(σ, σ_vis) of ``world``'s live cells, (n, 3, 3) [Pa]; σ includes σ_vis. ``virials``:
    the batch's all-slots (W_int, W_vis) of this step, if already computed."""
    w = _world(sim, world)
    if virials is None:
        w_int, w_vis = cell_virials(sim, w)
    else:
        w_int, w_vis = (world_part(sim, w, v) for v in virials)
    r = sim.model.params.cell.radius
    st = sim.state
    length = st.length.numpy()[st.world_range(w)][: w_int.shape[0]].astype(np.float64)
    vol = 4.0 / 3.0 * np.pi * r**3 + np.pi * r * r * length
    return (w_int + w_vis) / vol[:, None, None], w_vis / vol[:, None, None]


def gel_virials(sim, world: int | None = None, *, all_worlds: bool = False) -> np.ndarray:
    """Virial per gel particle (m, 3, 3) float64 [pN·µm] of ``world`` (the only world's for
    None; ``all_worlds``: every particle of the batch): every declared term's part (the
    network's springs and angles, the cell–gel contacts' particle ends; ``gel_virial`` of the
    objects in ``warpfilm.terms``). With the cells' ``cell_virials`` it sums to the global
    virial Σ (x_j − x_i) ⊗ F_ij of all pair forces."""
    m, st = sim.model, sim.state
    w = None if all_worlds else _world(sim, world)
    out = wp.zeros(m.gel.count, dtype=m.mat, device=m.device)
    for t in sim.solver.terms:
        if hasattr(t, "gel_virial"):
            t.gel_virial(m, st, out)
    out = out.numpy().astype(np.float64)
    return out if all_worlds else out[m.gel.world_slice(w)]


def gel_stress(sim, world: int | None = None, virials=None) -> np.ndarray:
    """Stress per gel particle (m, 3, 3) float64 [Pa] of ``world``: its virial (``gel_virials``;
    ``virials``: the batch's, if already computed) over the volume per particle 1/ρ (ρ =
    ``gel.number_density``; in a graded network s³/ρ). The mean over a region is the stress there (tension positive);
    next to cells it includes their contact forces, so the two sides of the interface balance."""
    w = _world(sim, world)
    gel = sim.model.gel
    v = gel_virials(sim, w) if virials is None else virials[gel.world_slice(w)]
    rho = sim.model.world_params[w].gel.number_density
    if gel.graded:  # a particle's volume is s³/ρ₀ (docs/model.md §5, a graded network)
        s = gel.hscale.numpy()[gel.world_slice(w)].astype(np.float64)
        return v * (rho / s**3)[:, None, None]
    return v * rho


def gel_particle_stress(sim, world: int | None = None, virials=None) -> np.ndarray:
    """``gel_stress`` of the current state as (m, 6) float32 [Pa]: xx, yy, zz, xy, xz, yz."""
    s = gel_stress(sim, world, virials)
    return np.stack([s[:, 0, 0], s[:, 1, 1], s[:, 2, 2], s[:, 0, 1], s[:, 0, 2], s[:, 1, 2]], axis=1).astype(np.float32)
