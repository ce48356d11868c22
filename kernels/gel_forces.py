"""The springs of the gel network, docs/model.md §5: pair springs and angle springs, and their
virial (eq. 18).

Pair springs are gathered per particle from its bond row (``bond_forces``, ``bond_row``);
angle springs in the cosine measure (``angle_term``) scatter from each vertex by atomics
(``angle_forces``) or, in the gathered layout, are summed by every particle over the angles
it is vertex or end of (``network_forces``, with the excluded volume ``network_forces_excl``:
one kernel per step, no atomics; the excluded volume itself, its Verlet list and its
reference walk are ``gel_exclusion``'s). ``gel_virial`` is the springs' per-particle virial.
The network's structs are ``gel_network``'s.
"""
import functools

import warp as wp

from .gel_exclusion import gel_exclusion_kernels
from .gel_network import ANG_PACK, gel_network_kernels
from .geometry import geometry


@functools.cache
def gel_force_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    nk = gel_network_kernels(real)
    GelNetwork, AngleIncidence = nk.GelNetwork, nk.AngleIncidence
    net_world, harmonic_mean = nk.net_world, nk.harmonic_mean
    ex = gel_exclusion_kernels(real)  # the fused network kernel sums the excluded volume too
    GelExclusionParams, GelPairList, exclusion_list_sum = ex.GelExclusionParams, ex.GelPairList, ex.exclusion_list_sum

    @wp.func
    def pair_spring(xi: vec, xj: vec, l0: real, k: real):
        """Spring of stiffness k [pN/µm] and rest length l0: returns (r = xj − xi, force on i,
        unit vector e along r, stretch |r| − l0)."""
        r = xj - xi
        dist = wp.length(r)
        e = r / dist
        stretch = dist - l0
        return r, e * (k * stretch), e, stretch

    @wp.func
    def bond_row(net: GelNetwork, stiff_dt: real, x: wp.array(dtype=vec), i: int):
        """The pair springs of particle i's bond row (docs/model.md §5): force on i [pN], its own
        stiffness Δt·k êêᵀ [pN·s/µm] and half of each bond's energy [pN·µm], k = k_unit·harmonic
        mean of the two particles' modulus factors, in a graded network (``hscale`` not empty)
        also × (sᵢ + sⱼ)/2, the bond's local scale (Young's modulus independent of the spacing).
        One loop for ``bond_forces`` and the fused ``network`` kernel (same summation order)."""
        xi = x[i]
        ymod = net.ymod
        bond_j = net.bond_j
        yi = ymod[i]
        k_unit = net.k_unit[net_world(net, i)]
        graded = net.hscale.shape[0] > 0
        fi = vec(real(0.0), real(0.0), real(0.0))
        ji = mat()
        ei = real(0.0)
        for b in range(net.bond_n[i]):
            j = bond_j[i, b]
            k = k_unit * harmonic_mean(yi, ymod[j])
            if graded:
                k = k * real(0.5) * (net.hscale[i] + net.hscale[j])
            r, fb, e, stretch = pair_spring(xi, x[j], net.bond_l0[i, b], k)
            fi += fb
            ji += wp.outer(e, e) * (k * stiff_dt)
            ei += real(0.25) * k * stretch * stretch
        return fi, ji, ei

    @wp.func
    def angle_scale(net: GelNetwork, v: int) -> real:
        """The angle stiffness factor of vertex v: y_v, in a graded network y_v·s_v³ (k_ζ ∝ the
        particle's volume keeps the modulus independent of the spacing)."""
        y = net.ymod[v]
        if net.hscale.shape[0] > 0:
            sv = net.hscale[v]
            y = y * sv * sv * sv
        return y

    @wp.kernel
    def bond_forces(
        # Model:
        net: GelNetwork,
        stiff_dt: real,
        # State in:
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """Pair springs E₂ = Σ k/2 (ξ − ξ₀)² (docs/model.md §5), k = k_unit·harmonic mean of the two
        particles' modulus factors [pN/µm]. Gather: each particle sums its own bonds (adds to
        ``f``; own stiffness Δt·k êêᵀ added to ``jac``); energy (may be empty) gets half. A
        retired world (``live`` = 0) is skipped; so is a held particle of the active region
        (i ≥ ``net.active[0]``), which adds only its energy halves when it shares a bond with an
        active one (i < ``active[1]``) and the energy is asked for."""
        i = wp.tid()
        if live[net_world(net, i)] == 0:
            return
        held = i >= net.active[0]
        if held:
            if energy.shape[0] == 0 or i >= net.active[1]:
                return
        fi, ji, ei = bond_row(net, stiff_dt, x, i)
        if not held:
            f[i] = f[i] + fi
            jac[i] = jac[i] + ji
        if energy.shape[0] > 0:
            energy[i] = energy[i] + ei

    @wp.func
    def angle_term(rj: vec, rk: vec, c0: real, ka: real):
        """Angle spring in the cosine measure: E = k_ζ/(2 sin²ζ₀)(cos ζ − cos ζ₀)², which equals
        k_ζ/2 (ζ − ζ₀)² to second order about ζ₀ and, unlike it, is smooth for every ζ
        including 0 and π (no 1/sin ζ, docs/model.md §5). Returns (E, F_j, F_k); F_i = −(F_j + F_k)."""
        lj = wp.length(rj)
        lk = wp.length(rk)
        uj = rj / lj
        uk = rk / lk
        c = wp.dot(uj, uk)
        kc = ka / wp.max(real(1.0) - c0 * c0, real(1.0e-3))
        dc = c - c0
        # ∂cos/∂r_j = (û_k − cos û_j)/|r_j|, ∂cos/∂r_k = (û_j − cos û_k)/|r_k|
        fj = (uk - uj * c) * (-kc * dc / lj)
        fk = (uj - uk * c) * (-kc * dc / lk)
        return real(0.5) * kc * dc * dc, fj, fk

    @wp.kernel
    def angle_forces(
        # Model:
        net: GelNetwork,
        # State in:
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        energy: wp.array(dtype=real),
    ):
        """Angle springs at each vertex i (docs/model.md §5, ``angle_term``), k_ζ = k_angle·y_i
        [pN·µm/rad²], rest cosines ``ang_c0``. Atomics on the end particles. Their own
        stiffness is not put in the implicit blocks: k_ζ/ℓ² is ~1% of the pair springs',
        covered by the particles' numerical mass (docs/numerics.md §Gel). A retired world is skipped.
        Active region (``net.active``): forces go only to active particles (index < ``active[0]``);
        a held vertex runs when it is bonded to an active particle (i < ``active[1]``: its
        angles' forces on their active ends, and their energy)."""
        i = wp.tid()
        if live[net_world(net, i)] == 0:
            return
        na = net.active[0]
        if i >= net.active[1]:
            return
        bond_j = net.bond_j
        if i >= na and energy.shape[0] == 0:  # a held vertex: only for the angles' active ends
            near = int(0)
            for b in range(net.bond_n[i]):
                if bond_j[i, b] < na:
                    near = 1
            if near == 0:
                return
        xi = x[i]
        ka = net.k_angle[net_world(net, i)] * angle_scale(net, i)
        ei = real(0.0)
        fi_sum = vec(real(0.0), real(0.0), real(0.0))
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            j = bond_j[i, code // ANG_PACK]
            k = bond_j[i, code % ANG_PACK]
            e, fj, fk = angle_term(x[j] - xi, x[k] - xi, net.ang_c0[i, a], ka)
            ei += e
            if j < na:
                wp.atomic_add(f, j, fj)
            if k < na:
                wp.atomic_add(f, k, fk)
            fi_sum -= fj + fk
        if i < na:
            wp.atomic_add(f, i, fi_sum)
        if energy.shape[0] > 0:
            wp.atomic_add(energy, i, ei)

    def network_kernel(exclusion: bool):
        """Pair springs, angle springs and (``exclusion``) the excluded volume of particle i in
        one pass, all gathered: the bonds of its row (``bond_forces``' law), the angles at
        vertex i (−(F_j + F_k) of ``angle_term``), the angles it is an end of (its
        ``AngleIncidence`` row: F_j of the same ``angle_term``, the angle recomputed there) and
        its Verlet-list pairs (``exclusion_list_sum``). One read-modify-write of ``f``, ``jac``
        and ``energy`` per particle and no atomics: the same forces as the scattered
        ``angle_forces`` to round-off, in one summation order on every device and launch.
        Energy: the bonds' and pairs' halves and the angles at vertex i. A retired world
        (``live`` = 0) is skipped; a held particle of the active region (i ≥ ``net.active[0]``)
        adds only its energy, when asked for and it shares a term with an active one
        (i < ``active[1]``)."""

        def network(
            # Model:
            net: GelNetwork,
            inc: AngleIncidence,
            p: GelExclusionParams,
            pl: GelPairList,
            stiff_dt: real,
            # State in:
            live: wp.array(dtype=wp.int32),
            x: wp.array(dtype=vec),
            # Out:
            f: wp.array(dtype=vec),
            jac: wp.array(dtype=mat),
            energy: wp.array(dtype=real),
        ):
            i = wp.tid()
            if live[net_world(net, i)] == 0:  # a retired world
                return
            held = i >= net.active[0]
            if held:  # a held particle of the active region: its energy only
                if energy.shape[0] == 0 or i >= net.active[1]:
                    return
            xi = x[i]
            bond_j = net.bond_j
            fi, ji, ei = bond_row(net, stiff_dt, x, i)
            k_angle = net.k_angle[net_world(net, i)]  # an angle's three particles share a world
            ka = k_angle * angle_scale(net, i)
            for a in range(net.ang_n[i]):
                code = net.ang_ab[i, a]
                ea, fj, fk = angle_term(x[bond_j[i, code // ANG_PACK]] - xi, x[bond_j[i, code % ANG_PACK]] - xi,
                                        net.ang_c0[i, a], ka)
                ei += ea
                fi -= fj + fk
            for s in range(inc.inc_n[i]):
                v = inc.inc_i[i, s]
                xv = x[v]
                ea, fj, fk = angle_term(xi - xv, x[inc.inc_o[i, s]] - xv, inc.inc_c0[i, s], k_angle * angle_scale(net, v))
                fi += fj
            if wp.static(exclusion):
                fx, jx, ex, wx = exclusion_list_sum(net, p, pl, i, xi, x, stiff_dt)
                fi += fx
                ji += jx
                ei += ex
            if not held:
                f[i] = f[i] + fi
                jac[i] = jac[i] + ji
            if energy.shape[0] > 0:
                energy[i] = energy[i] + ei

        network.__name__ = network.__qualname__ = "network_forces_excl" if exclusion else "network_forces"
        return wp.kernel(network)

    network_forces = network_kernel(False)
    network_forces_excl = network_kernel(True)

    @wp.kernel
    def gel_virial(
        # Model:
        net: GelNetwork,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        w: wp.array(dtype=mat),
    ):
        """Per-particle virial W_i = −Σ x_a ⊗ f_a of its share of the network forces [pN·µm],
        added into ``w``: half of each pair spring, and every angle spring at vertex i.
        σ = (1/V) Σ_i W_i is the stress of the springs in a region of volume V (tension
        positive), docs/model.md eq. (18)."""
        i = wp.tid()
        xi = x[i]
        ymod = net.ymod
        bond_j = net.bond_j
        wld = net_world(net, i)
        k_unit = net.k_unit[wld]
        acc = mat()
        for b in range(net.bond_n[i]):
            j = bond_j[i, b]
            k = k_unit * harmonic_mean(ymod[i], ymod[j])
            if net.hscale.shape[0] > 0:
                k = k * real(0.5) * (net.hscale[i] + net.hscale[j])
            r, fij, eb, stretch = pair_spring(xi, x[j], net.bond_l0[i, b], k)
            acc += wp.outer(r, fij) * real(0.5)
        ka = net.k_angle[wld] * angle_scale(net, i)
        for a in range(net.ang_n[i]):
            code = net.ang_ab[i, a]
            rj = x[bond_j[i, code // ANG_PACK]] - xi
            rk = x[bond_j[i, code % ANG_PACK]] - xi
            e, fj, fk = angle_term(rj, rk, net.ang_c0[i, a], ka)
            acc -= wp.outer(rj, fj) + wp.outer(rk, fk)
        w[i] = w[i] + acc

    class K:
        pass

    k = K()
    for name in (
        "bond_forces", "angle_term", "angle_forces", "network_forces", "network_forces_excl", "gel_virial",
    ):
        setattr(k, name, locals()[name])
    return k
