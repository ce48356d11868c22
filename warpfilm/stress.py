"""Per-cell virial stress, MODEL.md §10 eqs. (18)–(19), computed by kernels on the device.

σ_i = (W_i^int + W_i^vis) / V_i [Pa = pN/µm²], V_i = 4/3 πR³ + πR²L. W^int sums r ⊗ F over the
cell's contacts with the forces at their points of action (cell–cell, cell–gel, substrate
elastic + adhesion); W^vis over the viscous forces (ambient drag of the rod, substrate
friction). Only the terms the scene declares contribute. A scene that declares the ``stress``
effect gets ``stress`` and ``stress_viscous`` (n, 3, 3) in every frame; the kernels run only
at frames, so ordinary steps cost nothing extra. Gel particles: the network's virial per
particle (springs and angles), ``gel/stress`` as 6 components.
"""
from __future__ import annotations

import numpy as np
import warp as wp


def _term(sim, name):
    for t in sim.solver.terms:
        if t.name == name:
            return t
    return None


def cell_virials(sim) -> tuple[np.ndarray, np.ndarray]:
    """(W_int, W_vis) of the live cells, each (n, 3, 3) float64 [pN·µm]."""
    m, st = sim.model, sim.state
    p, dev = m.params, m.device
    c = p.cell
    w_int = wp.zeros(st.capacity, dtype=m.mat, device=dev)
    w_vis = wp.zeros(st.capacity, dtype=m.mat, device=dev)
    t = _term(sim, "cell_contact")
    if t is not None:
        t.cells.build(m, st.x)
        wp.launch(t.k.cell_virial, dim=st.capacity,
                  inputs=t.cells.args() + [m.search_radius, c.radius, c.shell_modulus, c.core_modulus,
                          c.radius - c.core_radius, p.numerics.parallel_tolerance, m.line_contact, st.count, st.x, st.n, st.length,
                          st.cell_id], outputs=[w_int], device=dev)
    t = _term(sim, "substrate")
    if t is not None:
        s = p.substrate
        wp.launch(t.k.substrate_virial, dim=st.capacity,
                  inputs=[c.radius, c.shell_modulus, c.core_modulus, c.radius - c.core_radius, s.adhesion, s.friction,
                          s.adhesion_regularization, t.nodes,
                          t.weights, st.count, st.x, st.n, st.length, st.u, st.omega], outputs=[w_int, w_vis],
                  device=dev)
    t = _term(sim, "cell_gel")
    if t is not None:
        gl, gp = sim.gel, p.gel
        gamma = gp.cell_adhesion if m.has("cell_gel_adhesion") else 0.0
        t.cells.build(m, gl.x)
        wp.launch(gl.k.cell_gel_virial, dim=st.capacity,
                  inputs=t.cells.args() + [t.search, c.radius, gp.particle_radius, c.shell_modulus, c.core_modulus,
                          c.radius - c.core_radius, gamma, st.count, st.x, st.n, st.length, gl.x],
                  outputs=[w_int], device=dev)
    if p.dynamics.ambient_viscosity > 0:
        wp.launch(m.kernels.drag_virial, dim=st.capacity,
                  inputs=[c.radius, p.dynamics.ambient_viscosity, st.count, st.n, st.length, st.omega],
                  outputs=[w_vis], device=dev)
    n = st.live_count()
    return w_int.numpy()[:n].astype(np.float64), w_vis.numpy()[:n].astype(np.float64)


def cell_stress(sim) -> tuple[np.ndarray, np.ndarray]:
    """(σ, σ_vis) of the live cells, (n, 3, 3) [Pa]; σ includes σ_vis."""
    w_int, w_vis = cell_virials(sim)
    r = sim.model.params.cell.radius
    length = sim.state.length.numpy()[: w_int.shape[0]].astype(np.float64)
    vol = 4.0 / 3.0 * np.pi * r**3 + np.pi * r * r * length
    return (w_int + w_vis) / vol[:, None, None], w_vis / vol[:, None, None]


def gel_particle_stress(gel) -> np.ndarray:
    """Network virial per gel particle as (m, 6) float32 [Pa]: xx, yy, zz, xy, xz, yz; the
    volume per particle is 1/ρ (ρ = 2/a³)."""
    w = wp.zeros(gel.count, dtype=gel.model.mat, device=gel.model.device)
    wp.launch(gel.k.gel_virial, dim=gel.count,
              inputs=[gel.k_unit, gel.k_angle, gel.bond_j, gel.bond_l0, gel.bond_n, gel.ang_ab, gel.ang_c0,
                      gel.ang_n, gel.ymod, gel.x], outputs=[w], device=gel.model.device)
    s = w.numpy().astype(np.float64) * (2.0 / gel.model.params.gel.lattice_constant**3)
    return np.stack([s[:, 0, 0], s[:, 1, 1], s[:, 2, 2], s[:, 0, 1], s[:, 0, 2], s[:, 1, 2]], axis=1).astype(np.float32)
