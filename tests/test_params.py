"""Bad input gives one clear message naming field, value and allowed range."""
import pytest

import warpfilm as wf
from warpfilm.scene import load_scene


@pytest.mark.parametrize(
    "section,kw,words",
    [
        (wf.CellParams, {"radius": -1.0}, ["cell.radius", "-1.0", "(0, 10] um"]),
        (wf.CellParams, {"core_radius": 0.9}, ["cell.core_radius", "0.9", "cell.radius"]),
        (wf.CellParams, {"division_length": 1.0}, ["cell.division_length", "2*cell.radius"]),
        (wf.CellParams, {"shell_modulus": "hard"}, ["cell.shell_modulus", "'hard'", "number"]),
        (wf.SubstrateParams, {"quadrature_points": 0}, ["substrate.quadrature_points", "[1, 64]"]),
        (wf.SubstrateParams, {"quadrature_points": 2.5}, ["substrate.quadrature_points", "integer"]),
        (wf.NumericsParams, {"precision": "half"}, ["numerics.precision", "'float32'"]),
        (wf.NumericsParams, {"safety": 0.0}, ["numerics.safety", "(0, 1]"]),
        (wf.DynamicsParams, {"noise": float("nan")}, ["dynamics.noise", "finite"]),
    ],
)
def test_parameter_errors(section, kw, words):
    with pytest.raises(wf.ParameterError) as e:
        section(**kw)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


@pytest.mark.parametrize(
    "sets,words",
    [
        (["cell.radius=-2"], ["cell.radius", "-2"]),
        (["cell.colour=3"], ["cell.colour", "not a parameter"]),
        (["plasma.density=1e3"], ["plasma", "not a scene field"]),
        (["gel.modulus=-1"], ["gel.modulus", "-1"]),
        (["effects=['gel_substrate']"], ["gel_substrate", "needs"]),
        (["effects=['magic']"], ["magic", "not an effect"]),
        (["run.duration=-5"], ["run.duration", "-5"]),
        (["seed.length=99.0"], ["seed.length", "99.0"]),
        (["box.lo=[0,0,0]", "box.hi=[0,1,1]"], ["box", "hi[0]"]),
        (["cell.radius"], ["KEY=VALUE"]),
    ],
)
def test_scene_errors(sets, words):
    with pytest.raises(wf.ParameterError) as e:
        load_scene("colony", sets)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_overrides_reach_the_model():
    s = load_scene("colony", ["cell.shell_modulus=500", "numerics.precision='float64'"])
    assert s.params.cell.shell_modulus == 500.0 and s.params.numerics.precision == "float64"


def test_stability_report_is_consistent():
    p = wf.Parameters(numerics=wf.NumericsParams(integrator="explicit"))
    est = wf.stability_estimate(p, {"cell_contact", "substrate"})
    assert est.dt == pytest.approx(0.5 * est.dt_crit) and est.margin == pytest.approx(2.0)
    imp = wf.stability_estimate(wf.Parameters(), {"cell_contact", "substrate"})
    assert imp.dt == pytest.approx(3600 / 1e4) and imp.relaxation_ratio < 1e-3
