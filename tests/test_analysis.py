"""Analysis with known answers (docs/model.md §10–11)."""
import math

import numpy as np
import pytest

from warpfilm.analysis import BipolarOrder, Fields, Interface, Nematic, Shape, StressInvariants, as_frame


def _sphere(n, radius, rng=None):
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    th = math.pi * (1 + 5**0.5) * k
    u = np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]
    return radius * u, phi, th


def test_perfect_nematic_and_isotropic_order():
    rng = np.random.default_rng(0)
    x = rng.uniform(-10, 10, (2000, 3))
    d = np.tile([0.0, 1.0, 0.0], (2000, 1))
    nm = Nematic(on_substrate=False).compute(as_frame({"position": x, "director": d}))
    assert nm.order == pytest.approx(1.0)
    assert abs(abs(nm.director[1]) - 1.0) < 1e-12
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    nm = Nematic(on_substrate=False).compute(as_frame({"position": x, "director": d}))
    assert nm.order < 4 / math.sqrt(2000)  # S ≥ 0 by construction; ~1/√N for random directors
    with pytest.raises(ValueError):
        nm.q[0, 0, 0] = 1.0  # results are read-only


def test_radial_bins_see_radial_order():
    """Directors along r̂ everywhere: the projected bin order is 1, mean director (1, 0, 0) in (r, θ, z)."""
    rng = np.random.default_rng(1)
    r = rng.uniform(0.5, 10, 3000)
    th = rng.uniform(-math.pi, math.pi, 3000)
    x = np.c_[r * np.cos(th), r * np.sin(th), rng.uniform(0, 5, 3000)]
    d = np.c_[np.cos(th), np.sin(th), np.zeros(3000)]
    nm = Nematic().compute(as_frame({"position": x, "director": d}))
    S = nm.order_rz[np.isfinite(nm.order_rz)]
    np.testing.assert_allclose(S, 1.0, atol=0.02)
    assert nm.order_projected == pytest.approx(1.0, abs=0.02)
    assert nm.order < 0.3  # unprojected: radial directors average out in x–y
    dr = nm.director_rz[nm.count_rz > 5]
    np.testing.assert_allclose(np.abs(dr[:, 0]), 1.0, atol=0.02)


def test_bipolar_order_on_a_sphere():
    x, phi, th = _sphere(1500, 15.0)
    x = x + [0, 0, 30.0]
    meridian = np.c_[np.cos(th) * np.cos(phi), np.sin(th) * np.cos(phi), -np.sin(phi)]
    azimuth = np.c_[-np.sin(th), np.cos(th), np.zeros(len(th))]
    it = Interface(on_substrate=False)
    b = BipolarOrder(it).compute(as_frame({"position": x, "director": meridian}))
    np.testing.assert_allclose(it.axes, 15.0, rtol=0.02)
    assert b.order == pytest.approx(1.0, abs=1e-6)
    b = BipolarOrder(Interface(on_substrate=False)).compute(as_frame({"position": x, "director": azimuth}))
    assert b.order == pytest.approx(-0.5, abs=1e-6)  # ½(3·0 − 1)


def test_bipolar_order_on_a_spheroid_uses_the_surface_projection():
    """A prolate spheroid (long axis x): directors along the meridians → S_b = 1, and a full
    ball of such cells has a boundary layer as deep as the ball."""
    rng = np.random.default_rng(4)
    u = rng.normal(size=(6000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    lam = rng.uniform(0.3, 1.0, 6000) ** (1 / 3)
    ax = np.array([20.0, 10.0, 10.0])
    x = u * lam[:, None] * ax
    # meridian direction about x at each point: tangent of the ellipsoid through it, in the plane of x̂ and x
    nrm = x / ax**2
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    t = np.array([1.0, 0, 0]) - nrm[:, :1] * nrm
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = BipolarOrder(Interface(on_substrate=False, n_polar=12, n_azimuth=24)).compute(
        as_frame({"position": x, "director": t}))
    assert b.order > 0.9
    assert b.boundary_layer > 10.0


def test_contact_angle_of_hemisphere_and_flat_cap():
    rng = np.random.default_rng(2)

    def cap(rb, h, n=20000):
        rho = (rb * rb + h * h) / (2 * h)
        p = rng.uniform([-rb, -rb, 0], [rb, rb, h], (n, 3))
        inside = np.linalg.norm(p - [0, 0, h - rho], axis=1) <= rho
        p = p[inside]
        p[:, 2] += 0.8
        return as_frame({"position": p, "director": np.tile([1.0, 0, 0], (len(p), 1)), "length": np.zeros(len(p))})

    assert Shape().compute(cap(20.0, 20.0)).contact_angle_cap == pytest.approx(90.0, abs=3.0)
    expect = math.degrees(2 * math.atan(8.0 / 20.0))  # 43.6°
    assert Shape().compute(cap(20.0, 8.0)).contact_angle_cap == pytest.approx(expect, abs=3.0)
    sh = Shape().compute(cap(20.0, 8.0))
    assert sh.radius == pytest.approx(20.8, abs=0.5) and sh.height == pytest.approx(9.6, abs=0.3)


def test_stress_invariants_of_known_tensors():
    s = np.zeros((3, 3, 3))
    s[0] = -np.eye(3) * 50.0  # hydrostatic compression
    s[1] = np.diag([10.0, 0.0, 0.0])  # uniaxial tension along x
    s[2] = np.diag([0.0, 0.0, -30.0])  # uniaxial compression along z
    d = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 0, 1.0]])
    si = StressInvariants().compute(as_frame({"position": np.zeros((3, 3)), "director": d, "stress": s}))
    np.testing.assert_allclose(si.pressure, [50.0, -10 / 3, 10.0])
    np.testing.assert_allclose(si.tau_eq, [0.0, 10.0, 30.0], atol=1e-12)
    np.testing.assert_allclose(si.principal[1], [10.0, 0.0, 0.0])
    np.testing.assert_allclose(si.anisotropy[1:], [1.0, 1.0])
    assert si.alignment[1] == pytest.approx(1.0)  # tension along the director
    assert abs(si.n3[2][2]) == pytest.approx(1.0) and si.alignment[2] < 1e-12  # n̂₃ along z, n̂₁ ⊥ director


def test_density_field_counts_cells_per_volume():
    rng = np.random.default_rng(3)
    n = 20000
    r = 10 * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(-math.pi, math.pi, n)
    x = np.c_[r * np.cos(th), r * np.sin(th), rng.uniform(0, 4, n)]
    f = Fields().compute(as_frame({"position": x, "director": np.tile([1.0, 0, 0], (n, 1))}))
    inner = f.density[1:9, :4]
    np.testing.assert_allclose(inner, n / (math.pi * 100 * 4), rtol=0.15)


def test_analyze_command_writes_every_figure(tmp_path):
    import subprocess
    import sys

    import warpfilm as wf
    from warpfilm.runner import start
    from warpfilm.scene import load_scene

    out = tmp_path / "c.h5"
    start(load_scene("colony", ["run.stop_count=40"]), out, device="cpu", progress=False)
    with wf.open_run(out) as run:
        assert run.frames[-1].cells["stress"].shape == (run.frames[-1].count, 3, 3)  # the default scene declares stress
    r = subprocess.run([sys.executable, "-m", "warpfilm", "analyze", str(out), "-o", str(tmp_path / "a")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    names = {"timeseries.csv", "profiles.csv", "maps.h5", "count_order.png", "radial_stress.png", "rz_maps.png",
             "bipolar.png", "contact_angle.png"}
    assert names <= {p.name for p in (tmp_path / "a").iterdir()}
    rows = (tmp_path / "a" / "timeseries.csv").read_text().splitlines()
    assert rows[0].startswith("time_h,count,S,S_b") and len(rows) >= 4
    last = dict(zip(rows[0].split(","), rows[-1].split(",")))
    assert int(float(last["count"])) >= 40 and 0 <= float(last["S"]) <= 1 and float(last["mean_pressure_Pa"]) > 0


def test_analyze_of_a_compression_run_plots_stress_against_scaled_time(tmp_path):
    import subprocess
    import sys

    from warpfilm.runner import start
    from warpfilm.scene import load_scene

    out = tmp_path / "lc.h5"
    ov = ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]", "compression.start=1800.0", "compression.ramp=600.0",
          "run.frame_interval=600.0", "run.duration=3600.0"]
    scene = load_scene("lateral-compression-small", ov)
    assert "stress" in scene.effects  # the scenario records tau_eq and alignment (docs/model.md §12)
    start(scene, out, device="cpu", progress=False)
    r = subprocess.run([sys.executable, "-m", "warpfilm", "analyze", str(out), "-o", str(tmp_path / "a")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "compression.png").stat().st_size > 10_000
