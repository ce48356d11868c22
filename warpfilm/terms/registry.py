"""The effect registry: ``Effect`` (an effect's name, what it needs, the object it builds, its
parameter section, the scene entries it owns), ``EFFECTS`` (force terms are evaluated in its
order), ``DEFAULT_EFFECTS`` (the colony on glass), the checks of a scene's effects and entries
(``check_effects``, ``check_owned``) and ``build_terms``, which builds the declared effects'
objects for the solver.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..params import ParameterError
from .contact import CellContact
from .dynamics import Growth, Noise
from .gel import CellGel, GelNetwork, GelSubstrate, LateralCompression
from .substrate import Substrate


@dataclass(frozen=True)
class Effect:
    """One entry of the effect registry: ``name`` as scenes declare it, ``doc`` what it builds,
    ``requires`` the effects it needs, ``term`` the object it builds (a force term, an updater
    or a control; None: a switch read by another term or by the writer), ``kind`` of that
    object, ``section`` its parameter section, ``owns`` the scene entries (a section or
    ``section.field``) that may only be set when it is declared."""

    name: str
    doc: str
    requires: tuple = ()
    term: type | None = None
    kind: str | None = None
    section: str | None = None
    owns: tuple = ()


#: the effect registry; force terms are evaluated in this order
EFFECTS = {e.name: e for e in (
    Effect("cell_contact", "Hertz hard-core/soft-shell contacts between cells", term=CellContact, kind="force",
           section="cell"),
    Effect("growth", "cells grow at rate γ and divide at cell.division_length", term=Growth, kind="update",
           section="cell"),
    Effect("substrate", "the glass at z = 0: contact, adhesion and friction along each cell's axis", term=Substrate,
           kind="force", section="substrate"),
    Effect("noise", "random forces and moments (dynamics section)", term=Noise, kind="force", section="dynamics"),
    Effect("gel", "the elastic particle network filling the box (gel section)", term=GelNetwork, kind="force",
           section="gel", owns=("gel",)),
    Effect("gel_substrate", "gel particles rest and adhere on the glass", requires=("gel", "substrate"),
           term=GelSubstrate, kind="force", section="gel"),
    Effect("cell_gel", "contact forces between cells and gel particles", requires=("gel",), term=CellGel,
           kind="force", section="gel"),
    Effect("cell_gel_adhesion", "JKR-type cell-gel adhesion", requires=("cell_gel",), section="gel"),
    Effect("lateral_compression", "the gel's lateral boundaries move in (compression section)", requires=("gel",),
           term=LateralCompression, kind="control", section="compression", owns=("compression",)),
    Effect("patterned_stiffness", "a softer vertical cylinder in the gel (gel.soft_cylinder_radius, gel.soft_factor)",
           requires=("gel",), section="gel", owns=("gel.soft_cylinder_radius", "gel.soft_factor")),
    Effect("stress", "per-cell and per-gel-particle virial stress in every frame (what analyze reports)"),
)}
#: effects of a model built without a list: the colony on glass
DEFAULT_EFFECTS = ("cell_contact", "growth", "substrate", "noise")


def check_effects(effects) -> tuple:
    """Validate a list of effect names: known, and what each needs declared."""
    effects = tuple(effects)
    for e in effects:
        if e not in EFFECTS:
            raise ParameterError(f"effects: {e!r} is not an effect: expected any of {', '.join(EFFECTS)}")
        for need in EFFECTS[e].requires:
            if need not in effects:
                raise ParameterError(f"effects: {e!r} needs {need!r}, which is not declared")
    return effects


def check_owned(effects, data: dict):
    """Every section or field of a scene's ``data`` that an effect owns is set only with that
    effect declared."""
    for eff in EFFECTS.values():
        if eff.name in effects:
            continue
        for own in eff.owns:
            sec, _, fld = own.partition(".")
            if sec in data and (not fld or (isinstance(data[sec], dict) and fld in data[sec])):
                what, where = (f"{sec} parameters", f"[{sec}]") if not fld else (own, own)
                raise ParameterError(f"{own}: the scene sets {what} but does not declare the {eff.name!r} effect; "
                                     f"add it to effects or remove {where}")


def build_terms(model, capacity: int, kind: str) -> list:
    """The objects of the declared effects of ``kind`` ("force", "update" or "control"), in
    registry order."""
    return [e.term(model, capacity) for e in EFFECTS.values() if e.kind == kind and model.has(e.name)]
