"""The gel's active region (docs/model.md §5 Decision "An active region"): only the gel
particles within R_act of the fine region's centre step; the rest are held at their built
positions, a rigid outer wall that grows with the biofilm.

The particles are ordered at build by radial shells about the centre (``warpfilm.gel``), so the
active particles are a prefix of the arrays, and a particle once active stays active. Each step
two launches bring the counts up to date on the device (no host read, capturable in a graph):
``active_extent``, one thread per cell slot, takes the largest distance of a cell tip from the
centre (an atomic max, which does not depend on the order); ``active_update``, one thread, sets
R_act = max(R_act, factor × max(void radius, that distance + reach)) and from it the counts
``GelNetwork.active`` that every gel kernel reads: ``active[0]`` the particles of the shells up to
the one holding R_act, ``active[1]`` the halo (the particles sharing a bond, an angle or an
excluded-volume pair with an active one: a table made at build), ``active[2]`` the shell,
``active[3]`` n = ``gel.step_every``, ``active[4]``, ``[5]`` the region's two counts, ``active[6]`` the
near zone's particles (``gel.near_factor``: those step every step, the rest of the region every n-th;
0 without); when the halo
grows it raises the excluded volume's rebuild flag (the new halo particles need their rows).
With n > 1 (multi-rate) the gel steps only at steps ≡ 0 mod n, a sweep of n time steps, and
``active[0]`` = ``active[1]`` = 0 between them. R_act is ``Gel.active_radius[0][0]``
(checkpointed: a resumed run continues with it bit for bit; the phase is the step counter's).
"""
import functools

import warp as wp

from .geometry import geometry


@functools.cache
def gel_active_kernels(real):
    g = geometry(real)
    vec = g.vec

    @wp.struct
    class ActiveRegion:
        """The binding of the active region (``warpfilm.gel.Gel``): ``centre`` [µm], ``factor``
        R_act / extent, ``near_factor`` R_near / extent (0: no near zone; ``gel.near_factor``),
        ``reach`` [µm] added to a cell tip's distance (the cell–gel reach and two
        spacings), ``floor`` [µm] the least extent (the seed void's radius), ``shell_width`` [µm],
        ``shell_start`` (S + 1,) the first particle of each shell (and the count), ``halo_end``
        (S,) the halo's end when shells 0..s are active, ``counts`` (8,) the device counts
        (``GelNetwork.active``), ``extent`` (1,) the step's largest tip distance (scratch)."""

        centre: vec
        factor: real
        near_factor: real
        reach: real
        floor: real
        shell_width: real
        shell_start: wp.array(dtype=wp.int32)
        halo_end: wp.array(dtype=wp.int32)
        counts: wp.array(dtype=wp.int32)
        extent: wp.array(dtype=real)

    @wp.kernel
    def active_extent(
        a: ActiveRegion,
        count: wp.array(dtype=wp.int32),
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
    ):
        """Largest distance of a live cell's tips from the centre into ``extent[0]`` (atomic max)."""
        i = wp.tid()
        if i >= count[0]:
            return
        half = n[i] * (real(0.5) * length[i])
        d = wp.max(wp.length(x[i] + half - a.centre), wp.length(x[i] - half - a.centre))
        wp.atomic_max(a.extent, 0, d)

    @wp.kernel
    def active_update(
        a: ActiveRegion,
        # State in: the step being taken
        step: wp.array(dtype=wp.int64),
        # R_act in component 0 (in and out; ``Gel.active_radius``):
        gel_active: wp.array(dtype=vec),
        # The excluded volume's rebuild flag (may be empty):
        rebuild: wp.array(dtype=wp.int32),
    ):
        """On a gel step (step ≡ 0 mod n = ``counts[3]``, ``gel.step_every``): R_act = max(R_act, factor ×
        max(floor, extent + reach)), the region's counts (``counts[4]``, ``[5]``: the shells up to
        the one holding R_act and their halo) and the step's (``counts[0]``, ``[1]``: the same);
        between gel steps the step's counts are 0 (no gel kernel works; ``gel_integrate`` carries
        the region over). With a near zone (``near_factor`` > 0): every step R_act and R_near =
        max(R_near, near_factor × the same extent) (component 1 of ``gel_active``), the region's
        counts, ``counts[6]`` the near zone's particles (the shells up to the one holding R_near:
        they step every step, with n = 1); the step's counts are the region's on a gel step and the
        near zone's (and its halo) between. Clears ``extent``. One thread."""
        ext = wp.max(a.floor, a.extent[0] + a.reach)
        a.extent[0] = real(0.0)
        nshell = a.halo_end.shape[0]
        gel_step = step[0] % wp.int64(a.counts[3]) == wp.int64(0)
        if a.near_factor > real(0.0):  # a near zone (gel.near_factor): it steps every step, the rest every n-th
            r = wp.max(gel_active[0][0], a.factor * ext)
            rn = wp.max(gel_active[0][1], a.near_factor * ext)
            gel_active[0] = vec(r, rn, real(0.0))
            s = wp.min(int(r / a.shell_width), nshell - 1)
            halo = a.halo_end[s]
            if rebuild.shape[0] > 0 and halo != a.counts[5]:
                rebuild[0] = 1
            a.counts[2] = s
            a.counts[4] = a.shell_start[s + 1]
            a.counts[5] = halo
            sn = wp.min(int(rn / a.shell_width), nshell - 1)
            a.counts[6] = a.shell_start[sn + 1]
            if gel_step:
                a.counts[0] = a.counts[4]
                a.counts[1] = halo
            else:
                a.counts[0] = a.counts[6]
                a.counts[1] = a.halo_end[sn]
            return
        if not gel_step:
            a.counts[0] = 0
            a.counts[1] = 0
            return
        r = wp.max(gel_active[0][0], a.factor * ext)
        gel_active[0] = vec(r, real(0.0), real(0.0))
        s = wp.min(int(r / a.shell_width), nshell - 1)
        halo = a.halo_end[s]
        if rebuild.shape[0] > 0 and halo != a.counts[5]:
            rebuild[0] = 1
        n = a.shell_start[s + 1]
        a.counts[0] = n
        a.counts[1] = halo
        a.counts[2] = s
        a.counts[4] = n
        a.counts[5] = halo

    class K:
        pass

    k = K()
    for name in ("ActiveRegion", "active_extent", "active_update"):
        setattr(k, name, locals()[name])
    return k
