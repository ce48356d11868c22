"""Bindings, registry and the stateless step: each term's kernel parameters are named as the
parameters, every declared effect builds what the registry says, and a step leaves its input
state untouched."""
import dataclasses

import numpy as np
import warp as wp

import warpfilm as wf
from warpfilm.gel import Gel
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene
from warpfilm.terms.contact import CellContact
from warpfilm.terms.gel import CellGel, GelExclusion, GelSubstrate, LateralCompression
from warpfilm.terms.registry import EFFECTS
from warpfilm.terms.substrate import Substrate

#: binding fields that are derived from several parameters (documented on each struct)
DERIVED = {"search_radius", "k_floor", "line_contact", "nodes", "weights", "exclusion_distance", "bond_distance", "x_ref"}


def _parameter_names():
    p = wf.Parameters()
    names = set()
    for sec in dataclasses.fields(p):
        obj = getattr(p, sec.name)
        names |= {f.name for f in dataclasses.fields(obj)}
        names |= {k for k, v in vars(type(obj)).items() if isinstance(v, property)}
    return names


def test_binding_fields_are_parameter_names():
    names = _parameter_names()
    p = wf.Parameters()
    for term in (CellContact, Substrate, GelSubstrate, CellGel, GelExclusion, LateralCompression):
        b = term.bind(p, wp.float32, "cpu", ("cell_gel_adhesion",))
        fields = set(b._cls.vars)
        assert fields, term
        assert fields - DERIVED <= names, (term.name, fields - DERIVED - names)


def test_binding_values_come_from_the_parameters():
    p = wf.Parameters(cell=wf.CellParams(shell_modulus=450.0, core_radius=0.4))
    b = CellContact.bind(p, wp.float64)
    assert b.shell_modulus == 450.0 and b.core_overlap == p.cell.radius - 0.4 == p.cell.core_overlap
    assert CellGel.bind(p, wp.float64).cell_adhesion == 0.0  # adhesion only with its effect
    assert CellGel.bind(p, wp.float64, effects=("cell_gel_adhesion",)).cell_adhesion == p.gel.cell_adhesion


def test_registry_builds_each_declared_effect_and_nothing_else():
    ov = ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]"]
    model, sim = build_scene(load_scene("lateral-compression-small", ov), device="cpu")
    built = {t.name for t in sim.solver.controls + sim.solver.terms + sim.solver.updaters}
    want = {e.name for e in EFFECTS.values() if e.term is not None and model.has(e.name)}
    assert built == want and "lateral_compression" in built
    assert [t.name for t in sim.solver.controls] == ["lateral_compression"]
    for e in EFFECTS.values():
        for need in e.requires:
            assert need in EFFECTS, (e.name, need)


def test_step_is_a_stateless_transform():
    """solver.step(state_in, state_out, control, dt) writes only state_out (and the shared
    population arrays): the input's cells and gel particles are untouched."""
    p = wf.Parameters(gel=wf.GelParams(void_radius=2.0))
    m = wf.Model(p, ("cell_contact", "substrate", "gel", "gel_substrate", "cell_gel"), wf.Box((-5, -5, 0), (5, 5, 5)),
                 device="cpu")
    Gel.build(m, void_centres=[[0, 0, 0.75]])
    sim = wf.Simulation(m, capacity=4)
    sim.add_cells([[0, 0, 0.75]], [[1, 0, 0]], [2.4])  # the tips press on the gel
    a, b = sim.states
    before = {k: getattr(a, k).numpy().copy() for k in ("x", "n", "u", "omega", "gel_x", "gel_v")}
    sim.solver.step(a, b, sim.control, m.dt)
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(a, k).numpy(), v, err_msg=k)
    assert not np.array_equal(b.gel_x.numpy(), before["gel_x"])  # the gel moved, in state_out only
    assert not np.array_equal(b.x.numpy()[0], before["x"][0])
