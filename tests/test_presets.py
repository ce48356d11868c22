"""``numerics.preset`` (docs/numerics.md §Presets): the scheme and the automatic step together —
default (block, t_double/10⁴ = 0.36 s), accurate (block, t_double/4·10⁴ = 0.09 s), fast (global,
t_double/300 = 12 s) — an explicit scheme or step wins over it, and the default changes nothing."""
import pickle
import subprocess
import sys

import numpy as np
import pytest

import warpfilm as wf
from warpfilm.params import NUMERICS_PRESETS, PRESET_FIELDS
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def _dt(n: wf.NumericsParams) -> float:
    return wf.Model(wf.Parameters(numerics=n), device="cpu").dt


@pytest.mark.parametrize("preset, scheme, dt", [("default", "block", 0.36), ("accurate", "block", 0.09),
                                                ("fast", "global", 12.0)])
def test_preset_sets_scheme_and_step(preset, scheme, dt):
    n = wf.NumericsParams(preset=preset)
    assert n.scheme == scheme and _dt(n) == dt
    m = wf.Model(wf.Parameters(numerics=n), device="cpu")
    assert m.global_solve == (scheme == "global")
    assert f"numerics.preset = {preset!r}" in m.describe() and NUMERICS_PRESETS[preset]["price"] in m.describe()
    assert "overridden" not in m.describe()


def test_default_preset_is_todays_defaults():
    """The default preset sets every field to its default: parameters equal field for field, and a
    colony run through its first divisions is the same bit for bit."""
    a, b = wf.NumericsParams(), wf.NumericsParams(preset="default")
    assert a == b and wf.Parameters(numerics=a).to_dict() == wf.Parameters(numerics=b).to_dict()
    for f in PRESET_FIELDS:
        assert getattr(a, f) == getattr(b, f) == wf.NumericsParams.__dataclass_fields__[f].default
    assert a.scheme == "block" and a.steps_per_doubling == 1e4 and _dt(a) == 0.36
    runs = []
    for sets in ([], ['numerics.preset="default"']):
        _, sim = build_scene(load_scene("colony", ["run.stop_count=100000", *sets]), device="cpu")
        sim.run(1.5 * 3600)
        runs.append(sim.state.to_numpy())
    assert len(runs[0]["id"]) >= 2
    for k in runs[0]:
        assert np.array_equal(runs[0][k], runs[1][k]), k


def test_explicit_scheme_and_step_win_over_the_preset():
    n = wf.NumericsParams(preset="fast", scheme="block")  # explicit, even at the field's default
    assert n.scheme == "block" and _dt(n) == 12.0
    assert n.preset_overrides() == ["numerics.scheme = 'block'"] and "overridden" in n.preset_summary()
    n = wf.NumericsParams(preset="fast", time_step=1.0)
    assert n.scheme == "global" and _dt(n) == 1.0 and "numerics.time_step = 1 s" in n.preset_summary()
    n = wf.NumericsParams(preset="accurate", steps_per_doubling=1e4)
    assert _dt(n) == 0.36
    n = wf.NumericsParams(preset="accurate", scheme="global")
    assert n.scheme == "global" and _dt(n) == 0.09
    # the same through a scene's --set overrides
    s = load_scene("colony", ['numerics.preset="fast"', 'numerics.scheme="block"'])
    assert s.params.numerics.scheme == "block" and s.params.numerics.steps_per_doubling == 300.0
    s = load_scene("colony", ['numerics.preset="fast"', "numerics.time_step=3.6"])
    assert s.params.numerics.scheme == "global" and wf.Model(s.params, s.effects, s.box, device="cpu").dt == 3.6


def test_replace_and_copies_keep_what_was_explicit():
    n = wf.NumericsParams(preset="fast")
    back = n.replace(preset="default")
    assert back.scheme == "block" and back.steps_per_doubling == 1e4
    kept = wf.NumericsParams(preset="fast", scheme="global").replace(preset="default")
    assert kept.scheme == "global" and kept.steps_per_doubling == 1e4
    assert n.replace(precision="float64").scheme == "global"
    c = pickle.loads(pickle.dumps(n))
    assert c == n and c.replace(preset="accurate").steps_per_doubling == 4e4
    # a run file's parameters (every field explicit) rebuild the same numerics
    d = wf.Parameters(numerics=n).to_dict()
    assert wf.Parameters.from_dict(d).numerics == n


def test_preset_validation_names_the_preset():
    with pytest.raises(wf.ParameterError, match=r"numerics.preset = 'quick' is not allowed: expected one of"):
        wf.NumericsParams(preset="quick")
    with pytest.raises(wf.ParameterError, match=r"'global' \(set by numerics.preset = 'fast'\) is not allowed with "
                                                r"numerics.integrator"):
        wf.NumericsParams(preset="fast", integrator="explicit")
    assert wf.NumericsParams(preset="fast", integrator="explicit", scheme="block").scheme == "block"
    p = wf.Parameters(numerics=wf.NumericsParams(preset="fast"))
    with pytest.raises(wf.ParameterError, match=r"set by numerics.preset = 'fast'.*more than one world"):
        wf.Model(p, device="cpu", worlds=[p, p])


def test_fast_preset_price_names_its_measured_bias_in_gel():
    """The price printed at every run states the g2-small measurement against the fine reference
    (fast-preset-g2-small, block 0.36 s; benchmarks/RESULTS.md): stresses in gel more than doubled."""
    text = NUMERICS_PRESETS["fast"]["price"]
    assert "g2-small" in text and "block 0.36 s" in text and "pressure +138" in text
    assert "not for stresses in gel" in text and "CellModeller" in text
    assert "20% lateral compression" in text and "compression.interior" in text  # benchmarks/compression_lag.py
    assert "12 s" in NUMERICS_PRESETS["fast"]["what"]


@pytest.mark.parametrize("preset", ["fast", None])
def test_check_names_the_preset_and_its_price(preset):
    sets = ["--set", f'numerics.preset="{preset}"'] if preset else []
    r = subprocess.run([sys.executable, "-m", "warpfilm", "run", "colony", "--check", *sets], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    name = preset or "default"
    assert f"numerics.preset = {name!r}" in first and NUMERICS_PRESETS[name]["price"] in first
    assert f"preset in force: {name!r}" in r.stdout
    assert ("dt = 12 s" if preset else "dt = 0.36 s") in first
