"""The source's claims, their studies at each size, the order in which they are run (issue 38),
and what of each run is packed to carry it back from a GPU machine."""
from __future__ import annotations

from dataclasses import dataclass

SIZES = ("paper", "medium")
#: what each size means, for the report's tables
SIZE_NOTE = {
    "paper": "paper size: the source's boxes (G-II 200 × 200 × 120 µm³, G-I 200³ µm³), 12 h, default step "
             "(Δt = 0.36 s), graded gel",
    "medium": "CPU size: the source's boxes grown 9 h with the fast preset (Δt = 12 s; claim 7 in 60 and 80 µm "
              "uniform gels, claims 9 and 10 in g2-small's 40 × 40 × 20 µm³ gel)",
}


@dataclass(frozen=True)
class Claim:
    number: int
    title: str
    paper: tuple  # studies at paper size (built-in names)
    medium: tuple  # their CPU-size counterparts
    columns: tuple  # the table's observables (table columns), at each run's last frame

    def studies(self, size: str) -> tuple:
        return self.paper if size == "paper" else self.medium


CLAIMS = {c.number: c for c in (
    Claim(1, "G-II growth: a 2D layer, verticalization at a pressure threshold, then 3D",
          ("repro-claim346-paper",), ("dome-lens-medium",),
          ("count", "vertical_fraction", "on_glass_fraction", "height_um", "mean_pressure_Pa")),
    Claim(2, "dome to lens against the gel modulus",
          ("repro-claim2-paper",), ("dome-lens-medium", "dome-lens-sigma-medium"),
          ("contact_angle*", "height_um", "radius_um", "aspect_ratio", "vertical_fraction", "on_glass_fraction",
           "count")),
    Claim(3, "stress profiles of G-I and G-II against the distance from the interface",
          ("repro-claim346-paper", "repro-claim5-gamma-paper"), ("dome-lens-medium", "adhesion-medium"),
          ("count", "mean_pressure_Pa", "mean_tau_eq_Pa", "radius_um")),
    Claim(4, "boundary shear stress with and without cell–gel adhesion",
          ("repro-claim346-paper",), ("adhesion-onoff-medium",),
          ("count", "mean_tau_eq_Pa", "mean_pressure_Pa", "gel_displacement_um")),
    Claim(5, "the bipolar boundary layer (G-I) against Γ and E₀",
          ("repro-claim5-gamma-paper", "repro-claim5-e0-paper"), ("adhesion-medium", "shell-modulus-medium"),
          ("count", "S_b", "boundary_layer_um", "radius_um")),
    Claim(6, "alignment, stress anisotropy and the first principal stress direction (G-II)",
          ("repro-claim346-paper",), ("adhesion-onoff-medium",),
          ("count", "mean_alignment", "S", "vertical_fraction")),
    Claim(7, "lateral compression: τ_eq at once, alignment over ~2 T_double",
          ("repro-claim7-paper",), ("lateral-compression-medium", "lateral-compression-late-medium"),
          ("count", "mean_tau_eq_Pa", "mean_alignment")),
    Claim(8, "patterned gel: bleb and vertical cells over the soft cylinder",
          ("repro-claim8-paper",), ("patterned-gel-medium",),
          ("count", "height_um", "vertical_fraction", "contact_angle*", "gel_displacement_um")),
    Claim(9, "stable and unstable configurations after a division",
          (), ("divisions-small",), ("count", "vertical_fraction")),
    Claim(10, "point vs line contact law: no difference",
          ("repro-claim10-paper",), ("divisions-small",),
          ("count", "vertical_fraction", "mean_alignment", "S", "contact_angle*")),
)}

#: the order of the runs (issue 38): each group's studies before the next group's
PRIORITY = ((2,), (3, 4, 6), (5,), (8,), (1, 10), (7,), (9,))

#: how a study's finished runs are packed: which frames ("all" or "last"; the first frame always
#: travels with the last) and whether the gel near the biofilm travels (its first and last stored
#: gel frames: the interface displacement). Studies not named: the last frame, no gel.
PACK = {
    "repro-claim2-paper": ("last", True), "dome-lens-medium": ("last", True), "dome-lens-sigma-medium": ("last", True),
    "repro-claim346-paper": ("all", True), "adhesion-onoff-medium": ("all", True),  # claim 1: the frames before
    "repro-claim5-gamma-paper": ("last", True), "repro-claim5-e0-paper": ("last", False),  # the first vertical cell
    "adhesion-medium": ("last", True), "shell-modulus-medium": ("last", False),
    "repro-claim8-paper": ("last", True), "patterned-gel-medium": ("last", True),      # the bleb into the gel
    "repro-claim10-paper": ("all", False), "divisions-small": ("all", False),          # claim 9: every frame
    "repro-claim7-paper": ("last", False), "lateral-compression-medium": ("last", False),
    "lateral-compression-late-medium": ("last", False),
    "adhesion-onoff": ("all", True), "contact-law": ("all", False),  # the older paper-size studies of claims 1, 10
}


def parse_claims(text: str | None) -> list:
    """``"2,3"`` → [2, 3] (``None`` or ``"all"``: every claim), checked against ``CLAIMS``."""
    from ..params import ParameterError

    if text in (None, "", "all"):
        return sorted(CLAIMS)
    out = []
    for part in str(text).replace(" ", ",").split(","):
        if not part:
            continue
        try:
            c = int(part)
        except ValueError:
            c = -1
        if c not in CLAIMS:
            raise ParameterError(f"--claims {text!r}: {part!r} is not a claim: expected numbers from "
                                 f"{', '.join(map(str, sorted(CLAIMS)))} separated by commas, or all")
        out.append(c)
    return out


def ordered_studies(claims, size: str) -> list:
    """The studies of ``claims`` at ``size`` in the order they are run (``PRIORITY``), each once,
    with the claims each serves: [(study, [claims])]."""
    from ..params import ParameterError

    if size not in SIZES:
        raise ParameterError(f"--size {size!r} is not allowed: expected one of {', '.join(SIZES)}")
    want = set(claims)
    out = {}
    for group in PRIORITY:
        for c in group:
            if c in want:
                for s in CLAIMS[c].studies(size):
                    out.setdefault(s, []).append(c)
    for c in sorted(want):  # a claim outside PRIORITY (none today) runs last
        for s in CLAIMS[c].studies(size):
            out.setdefault(s, [])
            if c not in out[s]:
                out[s].append(c)
    return list(out.items())
