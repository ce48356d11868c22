"""Run-constant ``Model``, capacity-sized ``State`` and the ``Control`` inputs (see STYLE:
Model/State/Control/Solver).

The model holds everything that does not change during a run: parameters, declared
effects, box, device, float type, time step and its stability estimate, and the gel network
(``model.gel``, filled by the builder ``warpfilm.gel.Gel.build``). The state holds what
moves: per-cell arrays sized by *capacity* with the live count on the device, and the gel
particles' positions and velocities. The control holds what drives: the anchors' prescribed
displacement and strain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels.dynamics import dynamics_kernels
from .kernels.geometry import mat_type, vec_type
from .params import Box, ParameterError, Parameters
from .terms.base import flat_equilibrium_overlap, hertz_stiffness
from .terms.registry import DEFAULT_EFFECTS, check_effects

__all__ = ["Box", "Control", "DEFAULT_EFFECTS", "Model", "State", "StabilityEstimate", "WORLD_FIELDS", "check_worlds",
           "flat_equilibrium_overlap", "hertz_stiffness", "stability_estimate"]


def _real(precision: str):
    return wp.float64 if precision == "float64" else wp.float32


@dataclass(frozen=True)
class StabilityEstimate:
    """Stability of the per-cell linearly implicit scheme (docs/numerics.md).

    Explicit stiffness: for m ẍ + c ẋ + k x = 0 stepped as v⁺ = (m v + Δt F)/(m + cΔt),
    x⁺ = x + Δt v⁺, the step is stable for k Δt² < 4m + 2cΔt, i.e.
    Δt < Δt_crit = (c + √(c² + 4km))/k. Implicit own stiffness (the default): each cell
    adds Δt·K_ii to its matrix; since any sum of pair springs obeys K ≤ 2·blockdiag(K), the
    linearised step is stable for every Δt (``dt_crit`` = inf) and Δt is an accuracy knob.
    """

    stiffness: float  #: k used [pN/µm], referred to the newborn mass (pair and rotation factors)
    mass: float  #: smallest cell mass [pN·s²/µm]
    drag: float  #: c = η₀ [pN·s/µm]
    dt_crit: float  #: [s] (inf for the implicit scheme)
    dt_crit_explicit: float  #: what an explicit-stiffness step would need [s]
    dt: float  #: the step used [s]
    relaxation_time: float  #: slowest single-contact relaxation time [s]
    doubling_time: float  #: [s]

    @property
    def margin(self) -> float:
        """Δt_crit / Δt (> 1 means stable by the estimate)."""
        return self.dt_crit / self.dt

    @property
    def relaxation_ratio(self) -> float:
        """relaxation time / doubling time: ≪ 1 for quasi-static growth."""
        return self.relaxation_time / self.doubling_time

    def summary(self) -> str:
        crit = (f"critical {self.dt_crit:.4g} s, margin {self.margin:.2f}" if math.isfinite(self.dt_crit) else
                f"implicit stiffness: unconditionally stable when linearised; explicit would need < {self.dt_crit_explicit:.3g} s")
        return (
            f"dt = {self.dt:.4g} s ({crit}); "
            f"relaxation time {self.relaxation_time:.3g} s = {self.relaxation_ratio:.2e} x doubling time"
        )


def cell_volume(radius: float, length: float) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 + math.pi * radius**2 * length


#: stiff contacts per cell assumed by the explicit estimate (measured: docs/numerics.md)
COORDINATION = 4


def stability_estimate(p: Parameters, effects) -> StabilityEstimate:
    """Δt_crit from the stiffest expected contact, the ambient drag and the cell masses.

    Each stiffness is taken per unit of the mass it moves and referred to the newborn mass
    m₀ = ρV(L₀): cell–cell, 2·z·k_cc(δ_design) for a newborn with z = COORDINATION stiff
    contacts (Gershgorin bound of its row of the stiffness matrix), times the rotation factor max(1, max_L (L/2)²/(ℓ²/12 + R²/4) · V(L₀)/V(L)) for a contact at a
    rod end; substrate, the normal stiffness of a flat cell of length L_max at its adhesive
    rest overlap (elastic (8) plus the curvature of adhesion (10)) times V(L₀)/V(L_max), and,
    when the rest overlap plus half the design overlap passes δ_c, a rod end in the hard core
    over a length R/2 (2E_cR·R/2, with the rotation factor).
    """
    c, n = p.cell, p.numerics
    r, l0, lm = c.radius, c.newborn_length, c.division_length
    v0, vm = cell_volume(r, l0), cell_volume(r, lm)
    rot = max(1.0, max((ll / 2) ** 2 / ((ll + 2 * r) ** 2 / 12 + r * r / 4) * v0 / cell_volume(r, ll) for ll in (l0, lm)))
    k = 0.0
    if "cell_contact" in effects:
        k = max(k, 2.0 * COORDINATION * rot * hertz_stiffness(p, n.design_overlap))
    if "substrate" in effects:
        de = max(flat_equilibrium_overlap(p), p.substrate.adhesion_regularization, 1e-6)
        ksub = 2.0 * c.shell_modulus * r * lm
        ksub += 0.25 * p.substrate.adhesion * math.sqrt(r) * lm * de**-1.5
        k = max(k, ksub * v0 / vm)
        if de + 0.5 * n.design_overlap > r - c.core_radius:
            # a tilted rod end pressed into the hard core over a length R/2 (measured: the
            # stiffest substrate contact of a grown colony, tests/test_stability.py)
            k = max(k, rot * 2.0 * c.core_modulus * r * 0.5 * r)
    k = max(k, 1e-12)
    m_min = n.density * v0
    m_max = n.density * vm
    eta = p.dynamics.ambient_viscosity
    dt_explicit = (eta + math.sqrt(eta * eta + 4.0 * k * m_min)) / k
    eta = max(eta, 1e-30)
    if n.integrator == "explicit":
        dt_crit = dt_explicit
        dt = n.time_step if n.time_step > 0 else n.safety * dt_crit
        # slowest decay of one contact: ring-down 2m/c when under-damped, c/k when over-damped
        tau = 2.0 * m_max / eta if eta * eta < 4.0 * k * m_max else eta / k
    else:
        dt_crit = math.inf
        dt = n.time_step if n.time_step > 0 else c.doubling_time / n.steps_per_doubling
        # one contact mode decays per step by (m/Δt + c)/(m/Δt + c + Δt k): time ≈ (c + m/Δt)/k + Δt
        mk = 4.0 * k * m_max
        tau = 2.0 * m_max / (eta + dt * k) if (eta + dt * k) ** 2 < mk else (eta + m_max / dt) / k + dt
    return StabilityEstimate(k, m_min, eta, dt_crit, dt_explicit, dt, tau, c.doubling_time)


#: the parameters each world of a batch may set for itself (docs/worlds.md); worlds share the
#: rest (effects, box, time step, the cell geometry, the numerics)
WORLD_FIELDS = ("dynamics.seed", "dynamics.noise", "cell.shell_modulus", "cell.core_modulus", "substrate.adhesion",
                "substrate.friction", "gel.cell_adhesion", "gel.modulus")


def check_worlds(params: Parameters, worlds) -> tuple:
    """The per-world parameters of a batch, validated: each may differ from ``params`` (world
    0's) only in ``WORLD_FIELDS``. Returns the tuple of them (``(params,)`` for None)."""
    if worlds is None:
        return (params,)
    worlds = tuple(worlds)
    if not worlds:
        raise ParameterError("worlds: an empty list; give one Parameters per world (or None for one world)")
    ref = params.to_dict()
    for k, w in enumerate(worlds):
        if not isinstance(w, Parameters):
            raise ParameterError(f"worlds[{k}]: expected warpfilm.Parameters, got {type(w).__name__}")
        d = w.to_dict()
        for sec, fields in ref.items():
            for name, v in fields.items():
                if d[sec][name] != v and f"{sec}.{name}" not in WORLD_FIELDS:
                    raise ParameterError(
                        f"worlds[{k}]: {sec}.{name} = {d[sec][name]!r} differs from world 0's {v!r}; the worlds of one "
                        f"batch may differ only in {', '.join(WORLD_FIELDS)}")
    return worlds


class Model:
    """What does not change during a run. Build with ``Model(params, effects, box, device)``.

    ``worlds``: a batch of independent systems stepped in the same launches (docs/worlds.md):
    one ``Parameters`` per world, differing from ``params`` only in ``WORLD_FIELDS`` (world 0
    is normally ``params`` itself). ``nworlds`` is their number (1 without ``worlds``), and
    ``world_params`` the tuple of them; each term binds one parameter struct per world."""

    def __init__(self, params: Parameters, effects=DEFAULT_EFFECTS, box: Box = Box(), device=None, worlds=None):
        effects = check_effects(effects)
        self.world_params = check_worlds(params, worlds)
        self.nworlds = len(self.world_params)
        if self.nworlds > 1 and params.numerics.scheme == "global":
            by = ("" if "scheme" in params.numerics.explicit_fields()
                  else f" (set by numerics.preset = {params.numerics.preset!r})")
            raise ParameterError(f"numerics.scheme = 'global'{by} is not allowed with more than one world: the coupled "
                                 "solve's reductions are over the whole batch; use 'block' or run the points apart")
        if params.dynamics.ambient_viscosity == 0.0 and params.numerics.density == 0.0:
            raise ParameterError("dynamics.ambient_viscosity = 0.0 is not allowed with numerics.density = 0.0: "
                                 "an overdamped cell needs drag; give a mass density > 0 or a viscosity > 0")
        self.params = params
        self.effects = frozenset(effects)
        self.box = box
        self.device = wp.get_device(device)
        self.precision = params.numerics.precision
        c = params.cell
        self.real = _real(self.precision)
        self.vec = vec_type(self.real)
        self.mat = mat_type(self.real)
        self.np_real = np.float64 if self.real == wp.float64 else np.float32
        self.stability = stability_estimate(params, self.effects)
        self.dt = self.stability.dt
        for k, wp_ in enumerate(self.world_params[1:], 1):
            dtk = stability_estimate(wp_, self.effects).dt
            if dtk != self.dt:
                raise ParameterError(f"worlds[{k}]: its time step {dtk:.6g} s differs from world 0's {self.dt:.6g} s "
                                     "(explicit integrator): give numerics.time_step, or use the implicit integrator")
        #: centre-distance radius that holds every possible contact [µm]
        self.search_radius = c.contact_range
        self.implicit_stiffness = params.numerics.integrator == "implicit"
        #: factor × Δt multiplies the own-stiffness blocks (0 for the explicit scheme)
        self.stiff_factor = params.numerics.implicit_factor if self.implicit_stiffness else 0.0
        #: the globally implicit step (``numerics.scheme = "global"``): cell contacts coupled
        self.global_solve = self.implicit_stiffness and params.numerics.scheme == "global"
        #: growth and division before the forces (on ``state_in``) instead of after the
        #: integration: the global scheme's order (docs/numerics.md); a diagnostic may flip it
        self.updaters_first = self.global_solve
        #: the factor of the cells' contact and substrate stiffness: 1 in the global scheme
        #: (the coupled matrix holds every pair), else ``stiff_factor`` (gel terms: always that)
        self.cell_stiff_factor = 1.0 if self.global_solve else self.stiff_factor
        #: trust-region radius of the implicit scheme [µm] (0 = off; never for explicit)
        self.displacement_cap = params.numerics.displacement_cap if self.implicit_stiffness else 0.0
        #: global scheme: the trust region bounds the change of the velocities (else the displacement)
        self.cap_change = self.global_solve
        self.kernels = dynamics_kernels(self.real)
        #: the gel network (``warpfilm.gel.Gel``), filled by its builder; None without a gel
        self.gel = None
        self._grid_layout()

    def has(self, effect: str) -> bool:
        return effect in self.effects

    def _grid_layout(self):
        """Hash-grid dims covering the box, plus one spare z-cell where dead slots park."""
        w = self.search_radius
        dims, i_hi = [], []
        for a in range(3):
            lo, hi = math.floor(self.box.lo[a] / w), math.floor(self.box.hi[a] / w)
            dims.append(hi - lo + 1)
            i_hi.append(hi)
        dims[2] += 1
        self.grid_dims = tuple(int(d) for d in dims)
        #: parking position of unused slots: a hash cell no point of the box maps to
        self.sentinel = (0.0, 0.0, (i_hi[2] + 1.5) * w)

    def control(self) -> "Control":
        """Fresh control inputs for this model."""
        return Control(self)

    def describe(self) -> str:
        """One line: device, precision, effects, the step and its stability statement, and the
        numerics preset in force with its measured price (``NumericsParams.preset_summary``)."""
        w = f"{self.nworlds} worlds, " if self.nworlds > 1 else ""
        return (f"device {self.device}, {self.precision}, {w}effects {sorted(self.effects)}; "
                + self.stability.summary() + "; " + self.params.numerics.preset_summary())

    def bind_worlds(self, bind, *args, **kw):
        """``wp.array`` of ``bind(params_w, *args, **kw)`` over the worlds (a term's per-world
        parameter structs), with the host structs kept alive alongside (``.structs``)."""
        structs = [bind(p, *args, **kw) for p in self.world_params]
        arr = wp.array(structs, dtype=structs[0]._cls, device=self.device)
        arr.structs = structs
        return arr

    def world_seeds(self):
        """(nworlds,) int32 device array of the worlds' ``dynamics.seed``."""
        return wp.array([p.dynamics.seed for p in self.world_params], dtype=wp.int32, device=self.device)


_KINEMATIC = ("x", "n", "length", "u", "omega")
_PER_CELL_SHARED = ("gamma", "cell_id", "parent_id")
_SHARED = ("gamma", "cell_id", "parent_id", "count", "next_id", "clock", "step", "error", "overflow", "capped",
           "live")
#: a world's checkpoint (``Simulation.checkpoint``, ``warpfilm.io``): per-cell State arrays at full
#: capacity (name → trailing shape; model precision, ids int32) and the counters, of which
#: ``PER_WORLD_INTS`` are the world's own and the rest the batch's
CHECKPOINT_CELLS = {"x": (3,), "n": (3,), "length": (), "u": (3,), "omega": (3,), "gamma": (), "cell_id": (),
                    "parent_id": ()}
CHECKPOINT_INTS = ("count", "next_id", "step", "overflow", "capped")
PER_WORLD_INTS = ("count", "next_id", "capped")


class Control:
    """Time-varying inputs of a step: ``anchor_disp`` (1,) vec3, a uniform prescribed
    displacement of the gel's anchors [µm], and ``anchor_strain`` (1,) vec3, their diagonal
    affine strain about the box centre [1] (set on the device by the ``lateral_compression``
    control, or by the caller), and ``strain_step`` (1,) vec3, the increment of that strain over
    the step being taken by which the free gel particles are carried (the control sets it each
    step from the clock when ``compression.interior`` = "affine"; zero otherwise, and not
    checkpointed: no step reads it before the control writes it)."""

    def __init__(self, model: Model):
        self.anchor_disp = wp.zeros(1, dtype=model.vec, device=model.device)
        self.anchor_strain = wp.zeros(1, dtype=model.vec, device=model.device)
        self.strain_step = wp.zeros(1, dtype=model.vec, device=model.device)


class State:
    """Time-varying per-cell arrays, sized by ``capacity`` per world; ``count[0]`` live cells.

    Worlds (``model.nworlds`` = B > 1): every per-cell array holds ``slots`` = B × capacity
    entries, world w the slots [w·capacity, (w+1)·capacity); ``count``, ``next_id`` are (B,)
    (world w's live cells are its first ``count[w]`` slots); ``clock``, ``step``, ``error``,
    ``overflow`` are shared by the batch (its worlds step together); ``capped`` is (B,). The gel
    particles are the worlds' networks one after the other (``model.gel``).

    Kinematic arrays (double-buffered by the simulation): ``x`` centres [µm] (capacity,)
    vec3; ``n`` unit directors (capacity,) vec3; ``length`` cylinder length L [µm]
    (capacity,); ``u`` velocity [µm/s]; ``omega`` angular velocity [1/s]. Population arrays
    (shared between the two buffers, changed only by division): ``gamma`` growth rate
    [1/s], ``cell_id`` and ``parent_id`` (persistent ids, −1 = none), ``count`` (1,) int32,
    ``next_id`` (1,) int32, ``clock`` (1,) float64 time [s], ``step`` (1,) int64,
    ``error`` (4,) int32 guard record [count, code, slot, step] (codes: ``kernels.guards``),
    ``overflow`` (1,) int32, ``capped`` (B,) int32 count of cell-steps limited by the trust region, per world,
    ``live`` (B,) int32: 1 while the world steps, 0 once it is retired (``warpfilm.driver``): every
    gel kernel skips a retired world's particles (its cells are skipped through ``count``).
    Gel particles (double-buffered; m = ``model.gel.count``, 0 without a gel): ``gel_x`` (m,)
    vec3 positions [µm], starting at the network's reference positions, ``gel_v`` (m,) vec3
    velocities [µm/s].
    """

    def __init__(self, model: Model, capacity: int, shared: "State | None" = None):
        self.model = model
        self.capacity = int(capacity)
        self.nworlds = nw = model.nworlds
        #: entries of every per-cell array: nworlds × capacity
        self.slots = nw * self.capacity
        dev, vec, real = model.device, model.vec, model.real
        sent = np.tile(np.array(model.sentinel, dtype=model.np_real), (self.slots, 1))
        self.x = wp.array(sent, dtype=vec, device=dev)
        nn = np.zeros((self.slots, 3), dtype=model.np_real)
        nn[:, 0] = 1.0
        self.n = wp.array(nn, dtype=vec, device=dev)
        self.length = wp.zeros(self.slots, dtype=real, device=dev)
        self.u = wp.zeros(self.slots, dtype=vec, device=dev)
        self.omega = wp.zeros(self.slots, dtype=vec, device=dev)
        gel = model.gel
        self.gel_x = wp.clone(gel.x_ref) if gel is not None else wp.zeros(0, dtype=vec, device=dev)
        self.gel_v = wp.zeros(gel.count if gel is not None else 0, dtype=vec, device=dev)
        if shared is None:
            self.gamma = wp.zeros(self.slots, dtype=real, device=dev)
            self.cell_id = wp.full(self.slots, -1, dtype=wp.int32, device=dev)
            self.parent_id = wp.full(self.slots, -1, dtype=wp.int32, device=dev)
            self.count = wp.zeros(nw, dtype=wp.int32, device=dev)
            self.next_id = wp.zeros(nw, dtype=wp.int32, device=dev)
            self.clock = wp.zeros(1, dtype=wp.float64, device=dev)
            self.step = wp.zeros(1, dtype=wp.int64, device=dev)
            self.error = wp.zeros(4, dtype=wp.int32, device=dev)
            self.overflow = wp.zeros(1, dtype=wp.int32, device=dev)
            self.capped = wp.zeros(nw, dtype=wp.int32, device=dev)
            self.live = wp.ones(nw, dtype=wp.int32, device=dev)
        else:
            for k in _SHARED:
                setattr(self, k, getattr(shared, k))

    # -- host access (not used on ordinary steps)
    def live_count(self, world: int | None = None) -> int:
        """Live cells of ``world`` (of the only world, or of all worlds together, for None)."""
        c = self.count.numpy()
        return int(c.sum()) if world is None else int(c[world])

    def counts(self) -> np.ndarray:
        """(nworlds,) live cells per world."""
        return self.count.numpy().astype(np.int64)

    def world_range(self, world: int = 0) -> slice:
        """The slots of ``world``: ``slice(world·capacity, (world+1)·capacity)``."""
        if not 0 <= world < self.nworlds:
            raise IndexError(f"world {world} is not in 0..{self.nworlds - 1}")
        return slice(world * self.capacity, (world + 1) * self.capacity)

    def to_numpy(self, world: int = 0) -> dict:
        """Live cells of ``world`` as numpy arrays (copies): position, director, length, velocity, ..."""
        b = world * self.capacity
        sl = slice(b, b + self.live_count(world))
        return {
            "position": self.x.numpy()[sl].astype(np.float64),
            "director": self.n.numpy()[sl].astype(np.float64),
            "length": self.length.numpy()[sl].astype(np.float64),
            "velocity": self.u.numpy()[sl].astype(np.float64),
            "angular_velocity": self.omega.numpy()[sl].astype(np.float64),
            "growth_rate": self.gamma.numpy()[sl].astype(np.float64),
            "id": self.cell_id.numpy()[sl].copy(),
            "parent_id": self.parent_id.numpy()[sl].copy(),
        }

    @property
    def time(self) -> float:
        return float(self.clock.numpy()[0])

    @property
    def steps(self) -> int:
        return int(self.step.numpy()[0])

    def grown(self, capacity: int, shared: "State | None" = None) -> "State":
        """A copy with a larger capacity per world (every live cell kept, each world's slots
        moved to the start of its new range)."""
        new = State(self.model, capacity, shared=shared)
        new.gel_x, new.gel_v = self.gel_x, self.gel_v  # not sized by capacity: handed over
        names = _KINEMATIC + (_SHARED if shared is None else ())
        for k in names:
            old = getattr(self, k)
            dst = getattr(new, k)
            if k in _KINEMATIC or k in _PER_CELL_SHARED:
                for w in range(self.nworlds):
                    wp.copy(dst, old, dest_offset=w * new.capacity, src_offset=w * self.capacity, count=self.capacity)
            else:
                wp.copy(dst, old)
        return new

    def set_cells(self, position, director, length, velocity=None, angular_velocity=None, ids=None, world: int = 0):
        """Place the cells of ``world`` on the host (set-up only). Directors are normalised."""
        m = self.model
        sl = self.world_range(world)
        position = np.atleast_2d(np.asarray(position, dtype=np.float64))
        k = position.shape[0]
        if k > self.capacity:
            raise ParameterError(f"seed cells: {k} cells do not fit the capacity {self.capacity}")
        director = np.atleast_2d(np.asarray(director, dtype=np.float64))
        director = director / np.linalg.norm(director, axis=1, keepdims=True)
        length = np.broadcast_to(np.asarray(length, dtype=np.float64), (k,))
        vel = np.zeros((k, 3)) if velocity is None else np.asarray(velocity, dtype=np.float64)
        om = np.zeros((k, 3)) if angular_velocity is None else np.asarray(angular_velocity, dtype=np.float64)
        ids = np.arange(k, dtype=np.int32) if ids is None else np.asarray(ids, dtype=np.int32)
        b = sl.start
        for name, arr in (("x", position), ("n", director), ("u", vel), ("omega", om)):
            host = getattr(self, name).numpy()
            host[b:b + k] = arr
            getattr(self, name).assign(host)
        host = self.length.numpy()
        host[b:b + k] = length
        self.length.assign(host)
        host = self.cell_id.numpy()
        host[b:b + k] = ids
        self.cell_id.assign(host)
        for name, v in (("count", k), ("next_id", int(ids.max()) + 1 if k else 0)):
            host = getattr(self, name).numpy()
            host[world] = v
            getattr(self, name).assign(host)
        c = m.params.cell
        wp.launch(m.kernels.init_growth_rates, dim=self.slots,
                  inputs=[m.world_seeds(), c.growth_rate, c.growth_rate_cv, self.count, self.cell_id, self.gamma],
                  device=m.device)

