"""Validated parameter objects (docs/model.md §13). Internal units: µm, s, pN (see ``units``).

Each field carries its unit and allowed range; a bad value raises ``ParameterError`` naming
the parameter, the value and what is allowed. Values are physical inputs except in
``NumericsParams``, whose fields are numerical knobs (docs/numerics.md gives their cost).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

#: unit labels of the internal system (``warpfilm.units``: µm, s, pN) in parameter docs
LENGTH = "um"
TIME = "s"
MODULUS = "Pa"


class ParameterError(ValueError):
    """A parameter value is not allowed; the message names field, value and range."""


def _p(default, unit: str, lo=None, hi=None, *, lo_open=False, choices=None, doc="", added=None):
    """A parameter field. ``added``: the date a field was added whose default keeps the behaviour
    from before it existed — at that default it is left out of a point's identity
    (``identity_parameters``), so the points that ran before it keep their ids."""
    return field(
        default=default,
        metadata={"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc,
                  "added": added},
    )


def _range_text(md) -> str:
    if md["choices"] is not None:
        return "one of " + ", ".join(repr(c) for c in md["choices"])
    lo, hi = md["lo"], md["hi"]
    lb = "(" if md["lo_open"] else "["
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{lb}{lo_s}, {hi_s}]" + (f" {md['unit']}" if md["unit"] else "")


class _Validated:
    _section = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            md = f.metadata
            v = getattr(self, f.name)
            name = f"{self._section}.{f.name}"
            if md.get("choices") is not None:
                if v not in md["choices"]:
                    raise ParameterError(f"{name} = {v!r} is not allowed: expected {_range_text(md)}")
                continue
            kind = type(f.default)
            if kind is bool:
                if not isinstance(v, bool):
                    raise ParameterError(f"{name} = {v!r} is not allowed: expected true or false")
                continue
            if kind is int:
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ParameterError(f"{name} = {v!r} is not allowed: expected an integer in {_range_text(md)}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(f"{name} = {v!r} is not allowed: expected a number in {_range_text(md)}")
            else:
                object.__setattr__(self, f.name, float(v))
                v = float(v)
                if not math.isfinite(v):
                    raise ParameterError(f"{name} = {v!r} is not allowed: expected a finite number in {_range_text(md)}")
            lo, hi = md["lo"], md["hi"]
            bad = (lo is not None and (v < lo or (md["lo_open"] and v == lo))) or (hi is not None and v > hi)
            if bad:
                raise ParameterError(f"{name} = {v!r} is out of range: allowed {_range_text(md)}")
        self._check()

    def _check(self):
        pass

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    @classmethod
    def describe(cls) -> list[tuple[str, object, str, str, str]]:
        """(name, default, unit, allowed range, doc) for every field."""
        return [
            (f"{cls._section}.{f.name}", f.default, f.metadata["unit"], _range_text(f.metadata), f.metadata["doc"])
            for f in dataclasses.fields(cls)
        ]


@dataclass(frozen=True)
class CellParams(_Validated):
    """Cell geometry, mechanics and growth (docs/model.md §2–3)."""

    _section = "cell"
    radius: float = _p(0.8, LENGTH, 0.0, 10.0, lo_open=True, doc="R, cell + matrix radius")
    core_radius: float = _p(0.5, LENGTH, 0.0, 10.0, lo_open=True, doc="R_c, hard-core radius (< R)")
    division_length: float = _p(3.6, LENGTH, 0.0, 100.0, lo_open=True, doc="L_max, cylinder length at division (> 2R)")
    shell_modulus: float = _p(300.0, MODULUS, 0.0, 1e7, lo_open=True, doc="E_0, soft-shell contact stiffness")
    core_modulus: float = _p(30e3, MODULUS, 0.0, 1e9, lo_open=True, doc="E_c, hard-core contact stiffness")
    doubling_time: float = _p(3600.0, TIME, 1.0, 1e7, doc="t_double, sets γ₀ (docs/model.md §13 Decision)")
    growth_rate_cv: float = _p(0.2, "", 0.0, 1.0, doc="coefficient of variation of γ (0.2 in the model; 0 = identical cells)")

    def _check(self):
        if self.core_radius >= self.radius:
            raise ParameterError(
                f"cell.core_radius = {self.core_radius!r} is not allowed: must be below cell.radius = {self.radius!r} um"
            )
        if self.division_length <= 2.0 * self.radius:
            raise ParameterError(
                f"cell.division_length = {self.division_length!r} is not allowed: must exceed 2*cell.radius = "
                f"{2 * self.radius!r} um so that daughters have L0 = L_max/2 - R > 0"
            )

    @property
    def core_overlap(self) -> float:
        """δ_c = R − R_c [µm]: the overlap at which the contact law continues with the hard core."""
        return self.radius - self.core_radius

    @property
    def contact_range(self) -> float:
        """L_max + 2R [µm]: the largest centre distance of two touching cells."""
        return self.division_length + 2.0 * self.radius

    @property
    def newborn_length(self) -> float:
        """L₀ = L_max/2 − R [µm]."""
        return 0.5 * self.division_length - self.radius

    @property
    def growth_rate(self) -> float:
        """γ₀ [1/s] from t_double = (1/γ) ln((10R + 6L₀)/(4R + 3L₀)) (docs/model.md §2)."""
        r, l0 = self.radius, self.newborn_length
        return math.log((10 * r + 6 * l0) / (4 * r + 3 * l0)) / self.doubling_time


@dataclass(frozen=True)
class SubstrateParams(_Validated):
    """Rigid substrate z = 0 (docs/model.md §6–7)."""

    _section = "substrate"
    adhesion: float = _p(150.0, "pN/um", 0.0, 1e7, doc="Σ₀, cell–substrate adhesion energy (150 pN/µm = 1.5e-4 J/m²; see docs/model.md)")
    friction: float = _p(2e5, "Pa*s", 0.0, 1e12, doc="η₁, substrate friction viscosity")
    quadrature_points: int = _p(8, "", 1, 64, doc="Gauss–Legendre points on the contact interval")
    adhesion_regularization: float = _p(0.01, LENGTH, 0.0, 1.0, doc="δ_reg: √δ replaced by a quadratic below it (0 = off)")


@dataclass(frozen=True)
class GelParams(_Validated):
    """The hydrogel network and its contacts (docs/model.md §4–5, §6 last paragraph, §9)."""

    _section = "gel"
    modulus: float = _p(1e3, MODULUS, 0.0, 1e8, lo_open=True, doc="Y, Young's modulus the network is calibrated to")
    lattice_constant: float = _p(1.15, LENGTH, 0.1, 20.0, doc="BCC lattice constant a: number density 2/a³ (resolution knob)")
    particle_radius: float = _p(1.0, LENGTH, 0.0, 20.0, lo_open=True, doc="R_gel, contact radius of a gel particle")
    bond_cutoff: float = _p(1.5, "", 1.0, 3.0, doc="R^c_gel,2 as a multiple of the mean spacing ρ^(-1/3)")
    angle_cutoff: float = _p(1.15, "", 0.0, 3.0, doc="R^c_gel,3 as a multiple of the mean spacing (0 = no angles)")
    angle_stiffness: float = _p(0.01, "", 0.0, 1.0, doc="k_ζ / (k_r ξ₀²), k_ζ ≪ k_r")
    max_rest_angle: float = _p(160.0, "deg", 90.0, 179.0, doc="angles with larger rest angle are not springs (keeps clear of 180°)")
    drag: float = _p(0.02, "pN*s/um", 0.0, 1e9, doc="η_gel, Stokes drag per particle (2e-8 Pa·s·m normalized)")
    substrate_modulus: float = _p(5e3, MODULUS, 0.0, 1e9, doc="E₁, gel–substrate contact stiffness")
    substrate_adhesion: float = _p(50.0, "pN/um", 0.0, 1e9, doc="Σ₁, gel–substrate adhesion (5e-5 J/m²; see docs)")
    cell_adhesion: float = _p(50.0, "pN/um", 0.0, 1e9, doc="γ_cg = Γ, cell–gel adhesion energy per area (5e-5 J/m²)")
    void_radius: float = _p(3.0, LENGTH, 0.0, 1e4, doc="radius of the empty void around the seed cell")
    anchor_width: float = _p(1.5, LENGTH, 0.0, 1e4, doc="particles this close to the x–y boundaries are anchors")
    soft_cylinder_radius: float = _p(20.0, LENGTH, 0.0, 1e4,
                                     doc="patterned_stiffness: radius of the vertical softer cylinder through the seed")
    soft_factor: float = _p(0.1, "", 0.0, 1.0, lo_open=True, doc="patterned_stiffness: modulus inside the cylinder / modulus")
    packing_iterations: int = _p(60, "", 0, 10000, doc="soft-sphere relaxation sweeps of the random packing")
    mass_factor: float = _p(1.0, "", 0.0, 1e6, doc="numerical particle mass / (Δt² × its stiffness); 0 = overdamped")
    damping: float = _p(1.0, "", 0.0, 100.0, doc="numerical drag as a fraction of critical for the box-scale mode")
    exclusion_stiffness: float = _p(1.0, "", 0.0, 1e3,
                                    doc="k_ex / k_r: excluded volume, a repulsion between unbonded particles (0 = off)")
    exclusion_range: float = _p(1.4, "", 0.0, 3.0, lo_open=True,
                                doc="r_ex, reach of that repulsion, as a multiple of the mean spacing (≤ gel.bond_cutoff)")
    exclusion_skin: float = _p(0.3, "", 0.0, 1.0, lo_open=True,
                               doc="Verlet skin of that repulsion's pair list, as a multiple of the mean spacing "
                                   "(rebuilt when a particle has moved half of it; a speed knob, not physics)")
    grading: str = _p("off", "", choices=("off", "on"),
                      doc="on: a graded network (docs/model.md §5 Decision): the spacing of gel.lattice_constant inside "
                          "the fine region around the seed, growing outward by gel.grading_ratio per particle layer up "
                          "to gel.max_spacing times it; off: that spacing everywhere")
    fine_radius: float = _p(0.0, LENGTH, 0.0, 1e4,
                            doc="grading: radius of the fine region about the seed (a hemisphere on glass, a ball "
                                "without); 0 = sized from the scene (its duration, growth law and stop count)")
    fine_shape: str = _p("ball", "", choices=("ball", "lens"),
                         doc="grading: the fine region's shape: a ball of gel.fine_radius (a hemisphere on glass), or "
                             "on glass a lens, the half of an oblate spheroid gel.fine_radius wide and gel.fine_height "
                             "high (a biofilm on glass spreads flat; docs/model.md §5 Decision)",
                         added="2026-12-25")
    fine_height: float = _p(0.0, LENGTH, 0.0, 1e4,
                            doc="fine_shape = 'lens': the fine region's height above its centre (at most "
                                "gel.fine_radius); 0 = sized from the scene (0.8 x the radius of the hemisphere of the "
                                "expected biofilm's volume, plus gel.fine_radius's margin)",
                            added="2026-12-25")
    grading_ratio: float = _p(1.2, "", 1.0, 2.0, lo_open=True,
                              doc="grading: spacing ratio of neighbouring particle layers outside the fine region "
                                  "(dh/dr = ratio - 1)")
    max_spacing: float = _p(8.0, "", 1.0, 32.0, doc="grading: largest spacing, as a multiple of the fine spacing")
    active_region: str = _p("off", "", choices=("off", "on"),
                            doc="on (needs gel.grading = 'on'): only the gel particles within R_act of the fine "
                                "region's centre are integrated, R_act = gel.active_factor x the biofilm's extent, "
                                "growing with it (never shrinking); the rest is held at its built positions, a rigid "
                                "outer wall (docs/model.md §5 Decision); off: every particle every step")
    active_factor: float = _p(4.0, "", 1.0, 100.0,
                              doc="active_region: R_act / the biofilm's extent (its farthest cell tip + the cell-gel "
                                  "reach + 2 spacings, at least gel.void_radius); 4 holds a pressurised cavity's "
                                  "displacement to -2.9 % of the unbounded gel's")
    step_every: int = _p(1, "", 1, 1000,
                         doc="active_region: the gel takes one relaxation sweep every n-th step, of n time steps "
                             "(the same sweep as n = 1, the cells meeting the held gel in between; docs/model.md §5 "
                             "Decision); 1 = every step")
    near_factor: float = _p(0.0, "", 0.0, 100.0,
                            doc="step_every > 1: a near zone of R_near = near_factor x the biofilm's extent (as "
                                "gel.active_factor's; never shrinking) steps every step and only the rest of the active "
                                "region every n-th (docs/model.md §5 Decision); 0 = no near zone (the whole region "
                                "every n-th step)",
                            added="2026-12-25")
    sweeps: int = _p(1, "", 1, 64,
                     doc="relaxation sweeps of the gel per time step, the cells held at the step's start between "
                         "them (each the step's own sweep again: the gel relaxes n times as far per step; "
                         "docs/model.md §5 Decision); 1 = one sweep, as the gel has always stepped",
                     added="2026-12-25")

    def _check(self):
        if self.grading != "on":  # the uniform network: every field of the graded one's, named at once
            need = [f"gel.{k} = {v!r} (now {getattr(self, k)!r})"
                    for k, v in (("active_region", "off"), ("fine_shape", "ball")) if getattr(self, k) != v]
            if need:
                raise ParameterError(
                    f"gel.grading = {self.grading!r} (the uniform network) also needs {' and '.join(need)}: the "
                    f"active region grows about the graded network's fine region, and the shape is that region's "
                    f"(e.g. --set gel.grading='\"off\"' --set gel.active_region='\"off\"' "
                    f"--set gel.fine_shape='\"ball\"')"
                )
        if self.fine_height > 0 and self.fine_shape != "lens":
            raise ParameterError(
                f"gel.fine_height = {self.fine_height!r} is not allowed with gel.fine_shape = {self.fine_shape!r}: "
                f"expected 0, or gel.fine_shape = 'lens' (a ball has no height of its own)"
            )
        if self.fine_height > 0 and self.fine_radius > 0 and self.fine_height > self.fine_radius:
            raise ParameterError(
                f"gel.fine_height = {self.fine_height!r} um is out of range: expected at most gel.fine_radius = "
                f"{self.fine_radius!r} um (the lens is oblate; equal is the ball)"
            )
        if self.near_factor > 0 and self.step_every <= 1:
            raise ParameterError(
                f"gel.near_factor = {self.near_factor!r} is not allowed with gel.step_every = {self.step_every!r}: "
                f"expected 0, or gel.step_every > 1 (with every particle stepping every step there is no near zone)"
            )
        if self.near_factor > 0 and not 1.0 <= self.near_factor <= self.active_factor:
            raise ParameterError(
                f"gel.near_factor = {self.near_factor!r} is out of range: expected 0, or 1 to gel.active_factor = "
                f"{self.active_factor!r} (the near zone holds the cells' gel and lies inside the active region)"
            )
        if self.step_every > 1 and self.active_region != "on":
            raise ParameterError(
                f"gel.step_every = {self.step_every!r} is not allowed with gel.active_region = "
                f"{self.active_region!r}: expected 1, or gel.active_region = 'on'"
            )
        if self.sweeps > 1 and self.step_every > 1:
            raise ParameterError(
                f"gel.sweeps = {self.sweeps!r} is not allowed with gel.step_every = {self.step_every!r}: "
                "expected one of them to be 1 (more sweeps per step, or one sweep every n-th step)"
            )
        if self.exclusion_range > self.bond_cutoff:
            raise ParameterError(
                f"gel.exclusion_range = {self.exclusion_range!r} is not allowed: must not exceed gel.bond_cutoff = "
                f"{self.bond_cutoff!r}, or unbonded particles of the built network would repel (not stress-free)"
            )


    @property
    def number_density(self) -> float:
        """ρ = 2/a³ [1/µm³], the number density of the packing (a BCC lattice's)."""
        return 2.0 / self.lattice_constant**3

    @property
    def spacing(self) -> float:
        """Mean particle spacing ρ^(-1/3) [µm]."""
        return self.number_density ** (-1.0 / 3.0)


@dataclass(frozen=True)
class CompressionParams(_Validated):
    """Biaxial lateral compression of the gel (docs/model.md §12, effect ``lateral_compression``):
    from ``start`` the anchors at the x–y boundaries move affinely towards the box axis,
    reaching ΔL/L = ``strain`` in x and y after ``ramp`` (linear ramp)."""

    _section = "compression"
    start: float = _p(36000.0, TIME, 0.0, 1e8, doc="t₀, time the compression begins")
    strain: float = _p(0.2, "", 0.0, 0.9, doc="ΔL_x/L_x = ΔL_y/L_y at the end of the ramp")
    ramp: float = _p(1800.0, TIME, 0.0, 1e8,
                     doc="duration of the linear ramp (0 = a step; with the gel's excluded volume a step no longer folds it, docs/model.md)")
    interior: str = _p("affine", "", choices=("affine", "anchors"),
                       doc="affine: each step every free gel particle is carried by the strain's increment and the "
                           "network relaxes from there (the gel is quasi-static on the ramp's scale, docs/model.md §12); "
                           "anchors: only the anchors move and the interior follows by the gel's numerical relaxation "
                           "(~n² steps across n spacings: at Δt = 12 s a 60 µm box's centre sees no strain in 30 min); with "
                           "cells in the gel an affine ramp must take >= 10 steps (the cells are not carried)")


@dataclass(frozen=True)
class DynamicsParams(_Validated):
    """Drag and noise (docs/model.md §7–8)."""

    _section = "dynamics"
    ambient_viscosity: float = _p(2.0, "pN*s/um", 0.0, 1e9, doc="η₀ (2e-6 Pa·s·m normalized, docs/model.md §13); 0 needs a mass")
    noise: float = _p(1e-7, "", 0.0, 1.0, doc="noise force / (E₀R²) and moment / (E₀R³) per step (0 = off)")
    seed: int = _p(1, "", 0, 2**31 - 1, doc="seed of growth-rate draws and noise")


#: the fields a ``numerics.preset`` sets, unless given explicitly (``numerics.time_step`` > 0,
#: an explicit step, always wins over the automatic one the preset chooses)
PRESET_FIELDS = ("scheme", "steps_per_doubling")

#: ``numerics.preset`` (docs/numerics.md §Presets): the scheme and the automatic step together,
#: with the price measured for them, quoted from docs/numerics.md (§Accuracy and cost and
#: §Globally implicit step); "default" is today's defaults, field for field
NUMERICS_PRESETS = {
    "default": {
        "scheme": "block", "steps_per_doubling": 1e4,
        "what": "block scheme, dt = t_double/1e4 (0.36 s at t_double = 1 h)",
        "price": "the model's default, with which docs/model.md §9a was measured; agrees with the fine step "
                 "(block 0.09 s) in every growth-phase bin of the colony to 2000 cells (|d vertical fraction| "
                 "<= 0.011, 8 seeds) and in every observable of the 7 h colony (8 seeds); the 7 h colony takes "
                 "~10 s of stepping on a 2-core CPU",
    },
    "accurate": {
        "scheme": "block", "steps_per_doubling": 4e4,
        "what": "block scheme, dt = t_double/4e4 (0.09 s at t_double = 1 h)",
        "price": "the fine reference of the accuracy-cost study; 4x the default's steps (7 h colony 61 vs 22 s "
                 "wall in the study; 320-359 vs 93-239 s stepping per seed to 2000 cells); the default agrees "
                 "with it within the 8-seed intervals, so it buys no detected accuracy on the colony",
    },
    "fast": {
        "scheme": "global", "steps_per_doubling": 300.0,
        "what": "globally implicit scheme, dt = t_double/300 (12 s at t_double = 1 h)",
        "price": "7 h colony on glass (~89 cells, 8 seeds): no observable biased against block 0.09 s "
                 "(pressure +7.8 +- 13.9%), 2.1x less stepping there and 13.5x to 5000 cells (accuracy at "
                 "5000 cells not measured); growth phases to 2000 cells differ from block 0.09 s by -0.024 to "
                 "-0.032 in vertical fraction at 80-299 cells (4 seeds); 1 -> 5000 cells 4.5x faster than "
                 "CellModeller on the same 2-core CPU; on a gel scene (g2-small, graded gel, 6 h, 4 seeds, against "
                 "the fine block 0.36 s): 3.3x less stepping than block 1.8 s, shape, contact angle, S and vertical "
                 "fraction inside the intervals, but mean pressure +138 +- 24%, tau_eq +121 +- 34% and on-glass "
                 "fraction -0.11 +- 0.11 at 6 h: not for stresses in gel; 20% lateral compression of a "
                 "60 x 60 x 30 um gel ramps through with the interior carried (compression.interior = affine, "
                 "the default; with anchors only its corner crowds past the excluded volume's list at ~13%)",
    },
}


@dataclass(frozen=True)
class NumericsParams(_Validated):
    """Numerical knobs (docs/numerics.md): none of them is physics.

    ``preset`` sets ``PRESET_FIELDS`` (the scheme and the automatic step) from
    ``NUMERICS_PRESETS``, except those given explicitly (as keywords, in a scene file or by
    ``--set``): an explicit ``scheme``, ``steps_per_doubling`` or ``time_step`` wins. The fields
    hold the resolved values; ``preset_summary`` says which preset is in force."""

    _section = "numerics"
    preset: str = _p("default", "", choices=tuple(NUMERICS_PRESETS),
                     doc="scheme and step together (docs/numerics.md §Presets): default = block at t_double/1e4 "
                         "(0.36 s); accurate = block at t_double/4e4 (0.09 s, the fine reference); fast = global at "
                         "t_double/300 (12 s; on gel scenes it doubles the stresses); explicit numerics.scheme, "
                         "steps_per_doubling or time_step win over it")
    precision: str = _p("float32", "", choices=("float32", "float64"), doc="floating-point type of all kernels")
    integrator: str = _p("implicit", "", choices=("implicit", "explicit"),
                         doc="implicit: drag and each cell's own contact stiffness implicit; explicit: drag only")
    scheme: str = _p("block", "", choices=("block", "global"),
                     doc="implicit: block = each cell's own stiffness (neighbours lagged); global = all cells' contact "
                         "stiffness coupled, solved by conjugate gradients — larger steps, but the growth phases differ "
                         "from block by ~0.02 in vertical fraction at any step (docs/numerics.md)")
    cg_tolerance: float = _p(1e-3, "", 0.0, 0.1, lo_open=True,
                             doc="global: converged when |r| <= tol |b| (block-Jacobi-preconditioned norm)")
    cg_iterations: int = _p(60, "", 1, 1000, doc="global: iteration cap per step (a step at the cap is counted)")
    pair_capacity: int = _p(4, "", 1, 256, doc="global: contact pairs stored per cell slot (overflow counted, grown)")
    time_step: float = _p(0.0, TIME, 0.0, 1e4, doc="Δt; 0 = automatic (see docs/numerics.md)")
    implicit_factor: float = _p(2.0, "", 0.5, 100.0,
                                doc="implicit: own stiffness enters as factor × Δt × K_ii (2 = no overshoot of pair modes)")
    steps_per_doubling: float = _p(1e4, "", 10.0, 1e9, doc="implicit: automatic Δt = t_double / this")
    safety: float = _p(0.5, "", 0.0, 1.0, lo_open=True, doc="explicit: automatic Δt = safety × Δt_crit")
    density: float = _p(0.0, "pN*s^2/um^4", 0.0, 1e9, doc="numerical mass density ρ (mass scaling); 0 = overdamped")
    design_overlap: float = _p(0.3, LENGTH, 0.0, 10.0, lo_open=True, doc="cell–cell overlap δ at which the stiffness for Δt_crit is taken")
    contact_law: str = _p("point", "", choices=("point", "line"),
                          doc="cell–cell law of near-parallel pairs: point (Hertz, docs/model.md §3) or line (π/4 E₀ m δ)")
    parallel_tolerance: float = _p(0.02, "", 0.0, 0.5, lo_open=True,
                                   doc="|n_i×n_j| below which the pair's contact energy blends from the closest points' "
                                       "to the overlap midpoints' (smoothstep from tol/2 to tol; forces and moments "
                                       "are its exact gradient, docs/model.md §3)")
    displacement_cap: float = _p(0.05, LENGTH, 0.0, 100.0,
                                 doc="implicit: trust region, no centre-line point moves further per step (0 = off)")
    max_displacement: float = _p(0.2, LENGTH, 0.0, 100.0, lo_open=True, doc="guard: a step moving a cell further stops the run")
    check_interval: int = _p(50, "", 1, 100000, doc="steps between host checks (count, capacity, guards)")
    graph: str = _p("auto", "", choices=("auto", "on", "off"),
                    doc="replay the steps between checks as one captured graph (auto: on, falling back to launches if capture fails)")

    def _check(self):
        explicit = self.explicit_fields()
        preset = NUMERICS_PRESETS[self.preset]
        for name in PRESET_FIELDS:
            if name not in explicit:
                object.__setattr__(self, name, preset[name])
        if self.scheme == "global" and self.integrator != "implicit":
            by = "" if "scheme" in explicit else f" (set by numerics.preset = {self.preset!r})"
            raise ParameterError(f"numerics.scheme = 'global'{by} is not allowed with numerics.integrator = "
                                 f"{self.integrator!r}: the coupled step is linearly implicit; use integrator = "
                                 "'implicit' or scheme = 'block'")

    def explicit_fields(self) -> frozenset:
        """The fields given explicitly at construction (all of them for an object made otherwise)."""
        given = self.__dict__.get("_explicit")
        return frozenset(f.name for f in dataclasses.fields(self)) if given is None else given

    def replace(self, **changes):
        """A copy with ``changes``; the fields the preset set (not given explicitly) follow the
        copy's preset."""
        kw = {name: getattr(self, name) for name in self.explicit_fields()}
        kw.update(changes)
        return type(self)(**kw)

    def preset_overrides(self) -> list[str]:
        """The explicit settings that replace the preset's scheme or step (empty: it is in force)."""
        preset = NUMERICS_PRESETS[self.preset]
        out = [f"numerics.{k} = {getattr(self, k)!r}" for k in PRESET_FIELDS if getattr(self, k) != preset[k]]
        if self.time_step > 0:
            out.append(f"numerics.time_step = {self.time_step:g} s")
        if self.integrator != "implicit":
            out.append(f"numerics.integrator = {self.integrator!r}")
        return out

    def preset_summary(self) -> str:
        """One line: the preset, what it sets, its measured price (docs/numerics.md) and any
        explicit setting that overrides it."""
        preset = NUMERICS_PRESETS[self.preset]
        text = f"numerics.preset = {self.preset!r}: {preset['what']}; measured: {preset['price']}"
        over = self.preset_overrides()
        if over:
            text += f" -- overridden by {', '.join(over)}, so that price does not apply"
        return text


def _recording_init(init):
    """Wrap a dataclass ``__init__`` to record which fields were given (``_explicit``)."""
    names = [f.name for f in dataclasses.fields(NumericsParams)]

    def __init__(self, *args, **kw):
        object.__setattr__(self, "_explicit", frozenset(names[:len(args)]) | frozenset(kw))
        init(self, *args, **kw)

    __init__.__doc__, __init__.__wrapped__ = init.__doc__, init
    return __init__


NumericsParams.__init__ = _recording_init(NumericsParams.__init__)


@dataclass(frozen=True)
class Box:
    """Simulation domain [µm]: cells may leave it (results stay correct), it sizes the grid."""

    lo: tuple[float, float, float] = (-100.0, -100.0, 0.0)
    hi: tuple[float, float, float] = (100.0, 100.0, 40.0)

    def __post_init__(self):
        for a in range(3):
            if not self.hi[a] > self.lo[a]:
                raise ParameterError(f"box: hi[{a}] = {self.hi[a]!r} must exceed lo[{a}] = {self.lo[a]!r} um")


@dataclass(frozen=True)
class Parameters:
    """All parameters of a run."""

    cell: CellParams = field(default_factory=CellParams)
    substrate: SubstrateParams = field(default_factory=SubstrateParams)
    gel: GelParams = field(default_factory=GelParams)
    compression: CompressionParams = field(default_factory=CompressionParams)
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    numerics: NumericsParams = field(default_factory=NumericsParams)

    def replace(self, **sections):
        return dataclasses.replace(self, **sections)

    def to_dict(self) -> dict:
        return {k: {f.name: getattr(getattr(self, k), f.name) for f in dataclasses.fields(getattr(self, k))}
                for k in SECTIONS}

    @classmethod
    def from_dict(cls, d: dict) -> "Parameters":
        sections = {"cell": CellParams, "substrate": SubstrateParams, "gel": GelParams,
                    "compression": CompressionParams, "dynamics": DynamicsParams, "numerics": NumericsParams}
        kw = {}
        for key, val in d.items():
            if key not in sections:
                raise ParameterError(f"{key} is not a parameter section: expected one of {', '.join(sections)}")
            known = {f.name for f in dataclasses.fields(sections[key])}
            for k in val:
                if k not in known:
                    raise ParameterError(f"{key}.{k} is not a parameter: expected one of {', '.join(sorted(known))}")
            kw[key] = sections[key](**val)
        return cls(**kw)


#: parameter sections in scene files and run files, in order
SECTIONS = ("cell", "substrate", "gel", "compression", "dynamics", "numerics")


def identity_parameters(d: dict) -> dict:
    """``Parameters.to_dict``-shaped ``d`` without the fields that were added with a default
    keeping the old behaviour (``_p(added=...)``) while they hold that default: what names a
    point (``study.spec.resolved_scene``). A new field at its default leaves every point's id
    as it was; set to anything else, it makes a new point."""
    sections = {"cell": CellParams, "substrate": SubstrateParams, "gel": GelParams,
                "compression": CompressionParams, "dynamics": DynamicsParams, "numerics": NumericsParams}
    out = {}
    for key, val in d.items():
        fields = {f.name: f for f in dataclasses.fields(sections[key])} if key in sections else {}
        out[key] = {k: v for k, v in val.items()
                    if not (k in fields and fields[k].metadata.get("added") and v == fields[k].default)}
    return out
