"""The cell population: growth, division and the growth rates (docs/model.md §2), and the sort
keys and ranges of warpfilm's cell lists.

``draw_growth_rate`` draws γ from the keyed RNG (``integrator.rng_for``, stream ``STREAM_GROWTH``, step 0);
``init_growth_rates`` gives the seed cells theirs; ``grow`` lengthens every live cell and flags
those at the division length; ``divide`` (per world, by prefix-scan compaction) and
``finish_division`` (one thread per world) make the daughters. ``cell_list_keys`` and
``cell_list_ranges`` build a cell list (``warpfilm.terms.base.CellList``, the query
``geometry.CellGrid``) of the cells or of the gel particles.
"""

import functools

import warp as wp

from .geometry import geometry
from .integrator import STREAM_GROWTH, rng_for


@functools.cache
def population_kernels(real):
    g = geometry(real)
    vec = g.vec
    four_thirds = 4.0 / 3.0

    @wp.func
    def draw_growth_rate(seed: int, cell_id: int, gamma0: real, cv: real) -> real:
        """γ ~ N(γ₀, cv·γ₀) truncated below at 0.05 γ₀ by rejection (docs/model.md §2)."""
        st = rng_for(seed, STREAM_GROWTH, wp.int64(0), cell_id)
        gam = gamma0
        if cv > real(0.0):
            gam = real(-1.0)
            tries = int(0)
            while gam < real(0.05) * gamma0 and tries < 64:
                gam = gamma0 * (real(1.0) + cv * real(wp.randn(st)))
                tries += 1
            gam = wp.max(gam, real(0.05) * gamma0)
        return gam

    @wp.kernel
    def grow(
        # Model:
        radius: real,
        l_max: real,
        dt: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        gamma: wp.array(dtype=real),
        error: wp.array(dtype=wp.int32),
        # Out:
        length: wp.array(dtype=real),
        div_flag: wp.array(dtype=wp.int32),
    ):
        """ΔL = γ(4/3 R + L)Δt (docs/model.md §2), capped at L_max; flags L ≥ L_max. Nothing grows
        once a guard has fired."""
        i = wp.tid()
        flag = int(0)
        w, base, live = g.world_slot(i, length.shape[0], count)
        if live and error[0] == 0:
            li = length[i]
            li = wp.min(li + gamma[i] * (real(four_thirds) * radius + li) * dt, l_max)
            length[i] = li
            if li >= l_max:
                flag = 1
        div_flag[i] = flag

    @wp.kernel
    def divide(
        # Model:
        radius: real,
        l_max: real,
        seed: wp.array(dtype=int),
        gamma0: real,
        cv: real,
        # State in:
        count: wp.array(dtype=wp.int32),
        next_id: wp.array(dtype=wp.int32),
        div_flag: wp.array(dtype=wp.int32),
        div_offset: wp.array(dtype=wp.int32),
        # Out (in place):
        x: wp.array(dtype=vec),
        n: wp.array(dtype=vec),
        length: wp.array(dtype=real),
        u: wp.array(dtype=vec),
        omega: wp.array(dtype=vec),
        gamma: wp.array(dtype=real),
        cell_id: wp.array(dtype=wp.int32),
        parent_id: wp.array(dtype=wp.int32),
    ):
        """Division by prefix-scan compaction, per world: mother i (flagged) keeps slot i as
        daughter 1, daughter 2 goes to the world's slot count + scan[i] (the scan of the whole
        array less its value at the world's first slot). Daughters have L₀ = L_max/2 − R,
        centres x ± (L₀/2 + R) n̂ (head-to-tail length kept), rigid-body velocities, new ids
        next_id + 2·scan[i] + {0, 1}, parent = mother's id, new γ each (the world's seed). A
        mother whose daughter slot would pass the world's capacity waits (the host grows the
        arrays)."""
        i = wp.tid()
        w, base, live = g.world_slot(i, x.shape[0], count)
        if not live or div_flag[i] == 0:
            return
        cap = x.shape[0] // count.shape[0]
        k = div_offset[i] - div_offset[base]
        j = base + count[w] + k
        if j >= base + cap:
            return
        l0 = real(0.5) * l_max - radius
        ni = n[i]
        off = ni * (real(0.5) * l0 + radius)
        xi = x[i]
        ui = u[i]
        wi = omega[i]
        nid = next_id[w] + 2 * k
        mother = cell_id[i]
        x[i] = xi - off
        x[j] = xi + off
        n[j] = ni
        length[i] = l0
        length[j] = l0
        u[i] = ui - wp.cross(wi, off)
        u[j] = ui + wp.cross(wi, off)
        omega[j] = wi
        cell_id[i] = nid
        cell_id[j] = nid + 1
        parent_id[i] = mother
        parent_id[j] = mother
        gamma[i] = draw_growth_rate(seed[w], nid, gamma0, cv)
        gamma[j] = draw_growth_rate(seed[w], nid + 1, gamma0, cv)

    @wp.kernel
    def finish_division(
        capacity: int,
        div_flag: wp.array(dtype=wp.int32),
        div_offset: wp.array(dtype=wp.int32),
        count: wp.array(dtype=wp.int32),
        next_id: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """One thread per world: count += daughters appended, next_id += 2·divisions
        (``capacity``: slots per world)."""
        w = wp.tid()
        cnt = count[w]
        if cnt == 0:
            return
        base = w * capacity
        ndiv = div_offset[base + cnt - 1] + div_flag[base + cnt - 1] - div_offset[base]
        room = capacity - cnt
        app = wp.min(ndiv, room)
        count[w] = cnt + app
        next_id[w] = next_id[w] + 2 * app
        if ndiv > room:
            overflow[0] = 1

    @wp.kernel
    def init_growth_rates(
        seed: wp.array(dtype=int),
        gamma0: real,
        cv: real,
        count: wp.array(dtype=wp.int32),
        cell_id: wp.array(dtype=wp.int32),
        gamma: wp.array(dtype=real),
    ):
        i = wp.tid()
        w, base, live = g.world_slot(i, gamma.shape[0], count)
        if live:
            gamma[i] = draw_growth_rate(seed[w], cell_id[i], gamma0, cv)

    @wp.kernel
    def cell_list_keys(
        # Model:
        inv_width: real,
        dims: wp.vec3i,
        worlds: int,
        # State in:
        x: wp.array(dtype=vec),
        # Out:
        keys: wp.array(dtype=wp.int32),
        order: wp.array(dtype=wp.int32),
    ):
        """keys[i] = linear cell index of point i within its world, offset by the world's
        first key (point i is in world i // (points / ``worlds``)); order[i] = i (then sorted
        by key: the sort is stable, so each cell's entries stay in slot order)."""
        i = wp.tid()
        w = i // (x.shape[0] // worlds)
        keys[i] = g.cl_world_offset(w, dims) + g.cl_point(x[i], inv_width, dims)
        order[i] = i

    @wp.kernel
    def cell_list_ranges(
        m: int,
        keys: wp.array(dtype=wp.int32),
        # Out:
        start: wp.array(dtype=wp.int32),
        end: wp.array(dtype=wp.int32),
    ):
        """[start[c], end[c]) = the sorted entries of cell c (binary searches, no clearing)."""
        c = wp.tid()
        lo = int(0)
        hi = m
        while lo < hi:
            mid = (lo + hi) // 2
            if keys[mid] < c:
                lo = mid + 1
            else:
                hi = mid
        start[c] = lo
        hi = m
        while lo < hi:
            mid = (lo + hi) // 2
            if keys[mid] <= c:
                lo = mid + 1
            else:
                hi = mid
        end[c] = lo

    class K:
        pass

    k = K()
    for name in (
        "draw_growth_rate", "grow", "divide", "finish_division", "init_growth_rates", "cell_list_keys",
        "cell_list_ranges",
    ):
        setattr(k, name, locals()[name])
    return k
