"""The gel particles' motion and what acts on them from outside the network: the glass under
them (docs/model.md §6, last paragraph), their integrator and the lateral compression control
(docs/model.md §12).

``gel_substrate`` (binding ``GelSubstrateParams``): Hertz E₁ and adhesion Σ₁ of a particle on
the plane z = 0. ``gel_integrate``: the implicit step of every particle, anchored components
set to their prescribed motion, free components carried by the control's strain increment
``strain_step`` (zero unless a compression carries the interior), with the non-finite force
guard. ``compression_ramp`` (binding ``CompressionParams``): the anchors' biaxial strain at the
end of each step and its increment over the step. A particle's world
is ``gel_network``'s ``particle_world``.
"""
import functools
import math

import warp as wp

from .gel_network import gel_network_kernels
from .geometry import geometry
from .guards import ERR_NONFINITE_GEL


@functools.cache
def gel_motion_kernels(real):
    g = geometry(real)
    vec, mat = g.vec, g.mat
    particle_world = gel_network_kernels(real).particle_world

    @wp.struct
    class GelSubstrateParams:
        """The binding of the gel–glass term (``warpfilm.terms.gel.GelSubstrate.bind``):
        ``particle_radius`` R_gel [µm], ``substrate_modulus`` E₁ [Pa], ``substrate_adhesion``
        Σ₁ [pN/µm]."""

        particle_radius: real
        substrate_modulus: real
        substrate_adhesion: real

    @wp.struct
    class CompressionParams:
        """The binding of the compression control (``warpfilm.terms.gel.LateralCompression.bind``):
        ``start`` t₀ [s], ``ramp`` [s], ``strain`` [1], ``interior`` 1 when the free particles are
        carried by the strain increment (``compression.interior`` = "affine"), else 0."""

        start: wp.float64
        ramp: wp.float64
        strain: real
        interior: wp.int32

    @wp.kernel
    def gel_substrate(
        # Model:
        p: GelSubstrateParams,
        stiff_dt: real,
        hscale: wp.array(dtype=real),
        active: wp.array(dtype=wp.int32),
        # State in:
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        # Out:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        energy: wp.array(dtype=real),
    ):
        """Gel particle on the plane z = 0: E = E₁R_gel^½δ^{5/2} − Σ₁πR_gel δ for δ = R_gel − z > 0
        (docs/model.md §6, last paragraph); in a graded network (``hscale`` not empty) × s², the
        particle's area over a fine one's; a retired world (``live`` = 0) is skipped; a held
        particle of the active region (``active``, ``GelNetwork.active``) adds only its energy
        (halo particles, when asked for)."""
        i = wp.tid()
        if live[particle_world(i, x.shape[0], live.shape[0])] == 0:
            return
        held = i >= active[0]
        if held:
            if energy.shape[0] == 0 or i >= active[1]:
                return
        r_gel = p.particle_radius
        e1 = p.substrate_modulus
        sigma1 = p.substrate_adhesion
        d = r_gel - x[i][2]
        if d > real(0.0):
            sq = wp.sqrt(r_gel)
            sd = wp.sqrt(d)
            fz = real(2.5) * e1 * sq * d * sd - sigma1 * real(math.pi) * r_gel
            kz = real(3.75) * e1 * sq * sd
            area = real(1.0)
            if hscale.shape[0] > 0:
                area = hscale[i] * hscale[i]
                fz = fz * area
                kz = kz * area
            if not held:
                f[i] = f[i] + vec(real(0.0), real(0.0), fz)
                ez = vec(real(0.0), real(0.0), real(1.0))
                jac[i] = jac[i] + wp.outer(ez, ez) * (kz * stiff_dt)
            if energy.shape[0] > 0:
                energy[i] = energy[i] + area * (e1 * sq * d * d * sd - sigma1 * real(math.pi) * r_gel * d)

    @wp.kernel
    def gel_integrate(
        # Model (one per world):
        mass: wp.array(dtype=real),
        drag: wp.array(dtype=real),
        # Model:
        hscale: wp.array(dtype=real),
        dt: real,
        anchor: wp.array(dtype=wp.int32),
        x_ref: wp.array(dtype=vec),
        centre: vec,
        active: wp.array(dtype=wp.int32),
        # Control:
        anchor_disp: wp.array(dtype=vec),
        anchor_strain: wp.array(dtype=vec),
        strain_step: wp.array(dtype=vec),
        # State in:
        live: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        v: wp.array(dtype=vec),
        # In, and cleared for the next step:
        f: wp.array(dtype=vec),
        jac: wp.array(dtype=mat),
        # State out:
        x_out: wp.array(dtype=vec),
        v_out: wp.array(dtype=vec),
        error: wp.array(dtype=wp.int32),
    ):
        """(m/Δt + η + Δt D) v⁺ = m/Δt v + F, x⁺ = x + Δt v⁺ per particle; anchored components
        (bit 0/1/2 of ``anchor`` for x/y/z) are set instead to x_ref + anchor_disp[0] +
        anchor_strain[0] ⊙ (x_ref − centre) (a uniform displacement [µm] plus a diagonal
        affine strain about ``centre``, e.g. lateral compression); free components are moved in
        addition by ``strain_step[0]`` ⊙ (x_ref − centre), the increment of that strain over the
        step when the compression carries the interior (docs/model.md §12). ``mass`` [pN·s²/µm] and
        ``drag`` [pN·s/µm]: one per world (particle i in world i // (m/B)), in a graded network
        (``hscale`` not empty) × s³, the particle's volume over a fine one's. Clears f, jac. A halted
        run or a retired world (``live`` = 0) carries its particles over unchanged. Only the active
        region's particles (i < ``active[0]``, ``GelNetwork.active``) step; the held ones keep
        their (built) positions and zero velocity in both buffers, untouched, their accumulators
        cleared in the halo (i < ``active[1]``). Multi-rate (``gel.step_every`` = n > 1, ``active[3]``):
        the gel steps only at every n-th step, one sweep of nΔt with mass × n², drag and own
        stiffness × n (the n = 1 iteration in the displacement per sweep); between, the region's
        particles (i < ``active[4]``) are carried over; the near zone (i < ``active[6]``,
        ``gel.near_factor``) steps every step as n = 1."""
        i = wp.tid()
        if i >= active[0]:
            if i < active[4]:  # between the gel steps of gel.step_every > 1: carried over
                x_out[i] = x[i]
                v_out[i] = v[i]
            if i < active[1]:
                f[i] = vec(real(0.0), real(0.0), real(0.0))
                jac[i] = mat()
            return
        if error[0] > 0 or live[particle_world(i, x.shape[0], live.shape[0])] == 0:
            x_out[i] = x[i]
            v_out[i] = v[i]
            f[i] = vec(real(0.0), real(0.0), real(0.0))
            jac[i] = mat()
            return
        wld = particle_world(i, x.shape[0], mass.shape[0])
        mass_w = mass[wld]
        drag_w = drag[wld]
        if hscale.shape[0] > 0:  # a graded network: mass and drag ∝ the particle's volume
            si = hscale[i]
            vol = si * si * si
            mass_w = mass_w * vol
            drag_w = drag_w * vol
        a = wp.identity(n=3, dtype=real) * (mass_w / dt + drag_w) + jac[i]
        fi = f[i]
        # a sweep of n = active[3] steps (gel.step_every): mass n², drag n, own stiffness n, step nΔt
        # — the same iteration in the displacement per sweep; n = 1 is the plain step, bit for bit
        kn = real(active[3])
        if i < active[6]:  # the near zone (gel.near_factor) steps every step: one time step
            kn = real(1.0)
        vn = wp.inverse(a) * (v[i] * (mass_w / dt) + fi / kn)
        xn = x[i] + vn * (dt * kn)
        fl = anchor[i]
        xr = x_ref[i]
        de = strain_step[0]
        if de[0] != real(0.0) or de[1] != real(0.0) or de[2] != real(0.0):
            carried = wp.cw_mul(de, xr - centre)
            for c in range(3):
                if ((fl >> c) & 1) == 0:
                    xn[c] = xn[c] + carried[c]
        if fl != 0:
            target = xr + anchor_disp[0] + wp.cw_mul(anchor_strain[0], xr - centre)
            for c in range(3):
                if ((fl >> c) & 1) != 0:
                    xn[c] = target[c]
                    vn[c] = real(0.0)
        if not wp.isfinite(fi):
            if wp.atomic_add(error, 0, 1) == 0:
                error[1] = ERR_NONFINITE_GEL
                error[2] = i
            xn = x[i]
            vn = v[i]
        x_out[i] = xn
        v_out[i] = vn
        f[i] = vec(real(0.0), real(0.0), real(0.0))
        jac[i] = mat()

    @wp.func
    def ramp_fraction(p: CompressionParams, t: wp.float64):
        """s(t) = clamp((t − start)/ramp, 0, 1), a step at ``start`` when ramp = 0."""
        s = wp.float64(0.0)
        if t >= p.start:
            s = wp.float64(1.0)
            if p.ramp > wp.float64(0.0):
                s = wp.min((t - p.start) / p.ramp, wp.float64(1.0))
        return s

    @wp.kernel
    def compression_ramp(
        # Model:
        p: CompressionParams,
        dt: wp.float64,
        # State in:
        clock: wp.array(dtype=wp.float64),
        # Control out:
        anchor_strain: wp.array(dtype=vec),
        strain_step: wp.array(dtype=vec),
    ):
        """Biaxial lateral compression (docs/model.md §12): anchor strain −strain·s(t) in x and y,
        s = clamp((t − start)/ramp, 0, 1) (a step when ramp = 0), at the end t = clock + Δt of
        the step being taken; t, start, ramp, Δt in s. ``strain_step``: −strain·(s(t) − s(clock)),
        its increment over the step, when ``interior`` is 1 (else zero)."""
        strain = p.strain
        t = clock[0] + dt
        s = ramp_fraction(p, t)
        e = -strain * real(s)
        anchor_strain[0] = vec(e, e, real(0.0))
        de = real(0.0)
        if p.interior != 0:
            de = e - (-strain * real(ramp_fraction(p, clock[0])))
        strain_step[0] = vec(de, de, real(0.0))

    class K:
        pass

    k = K()
    for name in (
        "GelSubstrateParams", "CompressionParams", "gel_substrate", "gel_integrate", "compression_ramp",
    ):
        setattr(k, name, locals()[name])
    return k
