"""Scenes: declared effects only (cost test), every built-in scene valid, small variants run,
lateral compression and patterned stiffness do what they say, bad input is one clear line."""
import subprocess
import sys

import numpy as np
import pytest

import warpfilm as wf
from warpfilm.params import ParameterError
from warpfilm.runner import build_scene
from warpfilm.scene import builtin_scenes, load_scene

SMALL = ["colony", "g1-small", "g2-small", "lateral-compression-small", "patterned-gel-small"]
FULL = ["g1", "g2", "lateral-compression", "patterned-gel"]


def _launches(name, overrides=()):
    model, sim = build_scene(load_scene(name, list(overrides)), device="cpu")
    return sim.launches_per_step(), sim


def test_an_undeclared_effect_launches_nothing():
    """Two scenes that differ by one effect differ by exactly that effect's launches."""
    with_noise, _ = _launches("colony")
    without, _ = _launches("colony", ['effects=["cell_contact", "growth", "substrate"]'])
    assert sorted(set(with_noise) - set(without)) == ["noise_forces"]
    assert len(with_noise) == len(without) + 1
    g2, _ = _launches("g2-small", ["box.hi=[8.0, 8.0, 6.0]", "box.lo=[-8.0, -8.0, 0.0]"])
    lc, _ = _launches("lateral-compression-small", ["box.hi=[8.0, 8.0, 6.0]", "box.lo=[-8.0, -8.0, 0.0]"])
    assert len(lc) == len(g2) + 1 and sorted(set(lc) - set(g2)) == ["compression_ramp"]
    assert {"bond_forces", "angle_forces", "gel_substrate", "cell_gel", "gel_integrate"} <= set(g2)
    assert not {"bond_forces", "cell_gel", "gel_integrate", "gel_substrate"} & set(with_noise)


def test_a_scene_without_gel_builds_no_gel_kernels():
    """Run the colony in a fresh interpreter: the gel kernel family is never even defined
    (nothing compiled, nothing allocated)."""
    code = ("import warpfilm, warpfilm.kernels.gel_network as g; from warpfilm.scene import load_scene;"
            "from warpfilm.runner import build_scene;"
            "m, s = build_scene(load_scene('colony'), device='cpu'); s.step(20); s.check();"
            "print(g.gel_network_kernels.cache_info().currsize, s.gel is None)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["0", "True"]


@pytest.mark.parametrize("name", FULL)
def test_full_size_scenes_are_valid_and_sized(name):
    scene = load_scene(name)
    assert scene.box.hi[0] - scene.box.lo[0] == 200.0
    r = subprocess.run([sys.executable, "-m", "warpfilm", "run", name, "--check"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "valid" in r.stdout and "particles" in r.stdout


def test_scenes_command_lists_every_builtin():
    r = subprocess.run([sys.executable, "-m", "warpfilm", "scenes"], capture_output=True, text=True, timeout=120)
    lines = r.stdout.strip().splitlines()
    assert {ln.split()[0] for ln in lines} == set(builtin_scenes()) >= set(SMALL + FULL)
    assert all(len(ln.split()) > 3 for ln in lines)


def test_g1_small_grows_inside_the_gel():
    scene = load_scene("g1-small", ["run.stop_count=8", "box.lo=[-8.0, -8.0, -8.0]", "box.hi=[8.0, 8.0, 8.0]"])
    model, sim = build_scene(scene, device="cpu")
    x0 = sim.state.gel_x.numpy().astype(np.float64)
    sim.run(4 * 3600, stop_count=8)
    s = sim.state.to_numpy()
    x = sim.state.gel_x.numpy().astype(np.float64)
    assert s["id"].shape[0] >= 8 and np.all(np.isfinite(s["position"])) and np.all(np.isfinite(x))
    assert np.abs(s["position"]).max() < 6.0  # embedded: no substrate, held by the gel
    d = np.linalg.norm(x - x0, axis=1)
    r0 = np.linalg.norm(x0, axis=1)
    assert d[r0 < 5].max() > 0.1 and np.median(d[r0 > 6]) < 0.5 * d[r0 < 5].max()


def test_lateral_compression_moves_the_anchors_by_the_ramp():
    ov = ["compression.start=360.0", "compression.ramp=1200.0", "run.stop_count=4",
          "box.lo=[-12.0, -12.0, 0.0]", "box.hi=[12.0, 12.0, 10.0]"]
    model, sim = build_scene(load_scene("lateral-compression-small", ov), device="cpu")
    g = sim.gel
    xr = g.x_ref.numpy().astype(np.float64)
    anch = g.anchor.numpy() != 0
    sim.run(960.0)  # half way up the ramp
    x = sim.state.gel_x.numpy().astype(np.float64)
    f = 1.0 - 0.2 * (sim.state.time - 360.0) / 1200.0  # about 0.9, centre (0, 0)
    np.testing.assert_allclose(x[anch, :2], f * xr[anch, :2], atol=2e-4)
    np.testing.assert_allclose(x[anch, 2], xr[anch, 2], atol=1e-5)
    sim.run(1200.0)
    x = sim.state.gel_x.numpy().astype(np.float64)
    np.testing.assert_allclose(x[anch, :2], 0.8 * xr[anch, :2], atol=2e-4)
    inner = ~anch & (np.abs(xr[:, 0]) > 5) & (np.abs(xr[:, 0]) < 9)
    ratio = x[inner, 0] / xr[inner, 0]
    assert 0.75 < np.median(ratio) < 0.92  # the interior follows the boundaries (docs/model.md: ramp speed)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(sim.state.to_numpy()["position"]))


def test_a_carried_step_compression_into_cells_is_refused():
    """With cells in the gel an affine (carried) ramp must take >= 10 steps: a step would move the
    gel into the biofilm by strain × distance at once; the error names the field and the range,
    and the anchors-only motion is still allowed."""
    ov = ["compression.ramp=0.0", "box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]"]
    with pytest.raises(ParameterError) as e:
        build_scene(load_scene("lateral-compression-small", ov), device="cpu")
    assert "compression.ramp = 0 s is not allowed" in str(e.value) and ">= 10 time steps (18 s" in str(e.value)
    model, _ = build_scene(load_scene("lateral-compression-small", ov + ['compression.interior="anchors"']),
                           device="cpu")
    assert model.params.compression.interior == "anchors"
    # a gel scene without the compression effect is not held to it (10 steps of 360 s > the default ramp)
    model, _ = build_scene(load_scene("g2-small", ov[1:] + ["numerics.steps_per_doubling=10.0"]), device="cpu")
    assert not model.has("lateral_compression") and model.dt == 360.0


def test_patterned_stiffness_softens_only_the_cylinder():
    ov = ["box.lo=[-12.0, -12.0, 0.0]", "box.hi=[12.0, 12.0, 10.0]", "run.stop_count=4"]
    _, sim = build_scene(load_scene("patterned-gel-small", ov), device="cpu")
    x = sim.state.gel_x.numpy().astype(np.float64)
    y = sim.gel.ymod.numpy()
    r = np.hypot(x[:, 0], x[:, 1])
    assert np.all(y[r < 6.0] == np.float32(0.1)) and np.all(y[r >= 6.0] == 1.0)
    _, plain = build_scene(load_scene("g2-small", ov + ["gel.modulus=20000.0"]), device="cpu")
    assert np.all(plain.gel.ymod.numpy() == 1.0)
    sim.run(1800.0)
    assert np.all(np.isfinite(sim.state.gel_x.numpy()))


BAD = [
    (["colour=1"], "colour is not a scene field"),
    (["cell.radiuss=1.0"], "cell.radiuss is not a parameter"),
    (["cell.radius=\"big\""], "cell.radius = 'big' is not allowed: expected a number"),
    (["gel.modulus=-5.0"], "gel.modulus = -5.0 is out of range"),
    (["run.duration=-1.0"], "run.duration = -1.0 is out of range"),
    (["run.stop_count=2.5"], "run.stop_count = 2.5 is not allowed: expected a int"),
    (["gel.void_radius=30.0"], "too small for the seed void"),
    (["gel.void_radius=0.5"], "gel.void_radius = 0.5 is not allowed: the void must hold the seed cell"),
    (['effects=["cell_contact", "cell_gel"]'], "'cell_gel' needs 'gel'"),
    (['effects=["cell_contact", "gravity"]'], "'gravity' is not an effect"),
    (["seed.position=[50.0, 0.0, 0.0]"], "the seed centre must lie inside the box"),
    (["box.hi=[1.0, 2.0]"], "box = "),
    (["compression.strain=0.5"], "does not declare the 'lateral_compression' effect"),
    (["numerics.precision=\"float16\""], "numerics.precision = 'float16' is not allowed: expected one of"),
    (["gel.modulus"], "expected KEY=VALUE"),
]


@pytest.mark.parametrize("overrides,message", BAD)
def test_bad_input_names_the_field(overrides, message):
    with pytest.raises(ParameterError, match=None) as e:
        load_scene("g2-small", overrides)
    assert message in str(e.value), str(e.value)


def test_bad_input_on_the_command_line_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\neffects = ["cell_contact"\n')
    for args in (["run", str(bad)], ["run", "no-such-scene"], ["run", "g2-small", "--set", "gel.void_radius=30"],
                 ["render", str(tmp_path / "none.h5")]):
        r = subprocess.run([sys.executable, "-m", "warpfilm", *args, "--device", "cpu"] if args[0] == "run" else
                           [sys.executable, "-m", "warpfilm", *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (args, r.stderr)
        msg = [ln for ln in r.stderr.splitlines() if ln.startswith("warpfilm:")]
        assert len(msg) == 1 and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("name", SMALL)
def test_small_scenes_run_from_the_command_line(name, tmp_path):
    """Each CPU-size scene as shipped (no overrides) starts, writes frames and stops cleanly."""
    out = tmp_path / f"{name}.h5"
    r = subprocess.run([sys.executable, "-m", "warpfilm", "run", name, "--out", str(out), "--device", "cpu",
                        "--duration", "900", "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with wf.open_run(out) as run:
        fr = run.frames
        assert fr[-1].time == pytest.approx(900.0, abs=2.0) and fr[-1].count >= 1
        assert (fr[0].gel is not None) == ("gel" in run.effects)  # gel positions from frame 0 every gel_every
        assert run.scene.name == name


@pytest.mark.parametrize("name", FULL)
def test_paper_scenes_declare_stress(name):
    """What a user analyses of the headline scenes (pressure, τ_eq) needs the stress effect."""
    assert "stress" in load_scene(name).effects


def test_durations_must_be_positive():
    scene = load_scene("colony")
    for bad in (0.0, -5.0):
        with pytest.raises(ParameterError, match="--duration .* expected a simulated time > 0 s"):
            scene.settings(bad)
    with pytest.raises(ParameterError, match=r"run.duration = 0.0 is not allowed"):
        load_scene("colony", ["run.duration=0.0"]).settings()
    assert scene.settings(10.0)["duration"] == 10.0


def test_gel_scene_without_cell_gel_or_gel_substrate_warns():
    from warpfilm.scene import SceneWarning

    with pytest.warns(SceneWarning, match="'cell_gel'"):
        load_scene("g2-small", ['effects=["cell_contact", "growth", "substrate", "gel", "gel_substrate"]'])
    with pytest.warns(SceneWarning, match="'gel_substrate'"):
        load_scene("g2-small", ['effects=["cell_contact", "growth", "substrate", "gel", "cell_gel"]'])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in SMALL + FULL:
            load_scene(name)
