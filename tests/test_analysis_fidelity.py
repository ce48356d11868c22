"""Issue 37, analysis fidelity, on constructed colonies with known answers (numpy, CPU): shell
stress by the tensor vs the mean of per-cell invariants, the local interface's normal depth
and symmetry axis, S_b of random directors and the boundary-layer criterion, the first
principal direction and the two τ conventions, the contact angle of spherical caps, and
``warpfilm analyze RUN --profile shells --json``."""
import math

import numpy as np
import pytest

from warpfilm.analysis import SB_RANDOM, BipolarOrder, Interface, Shape, StressInvariants, as_frame
from warpfilm.interface import LocalInterface
from warpfilm.profiles import StressAnisotropy, StressShells, over_seeds

R = 0.8


def _fib(n):
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    th = math.pi * (1 + 5**0.5) * k
    return np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]


def _lattice(lo, hi, rng, a=1.6, jit=0.2):
    g = [np.arange(l, h, a) for l, h in zip(lo, hi)]
    x = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
    x = x + rng.uniform(-jit, jit, x.shape)
    x[:, 2] = np.maximum(x[:, 2], lo[2])
    return x


def cap_colony(b, theta_deg, seed=0, spacing=1.4):
    """Cells (spheres of R = 0.8 µm) whose bodies fill a spherical cap of base radius ``b`` [µm]
    and contact angle ``theta_deg`` on the glass z = 0: a surface layer on the cap's sphere moved
    in by R (and a ring at z = R on the rim), a jittered 1.6 µm lattice inside from z = R.
    Returns positions and each centre's true normal depth below the cap (the distance to its
    spherical part, or to the contact circle where the nearest sphere point is below the glass)."""
    rng = np.random.default_rng(seed)
    th = math.radians(theta_deg)
    rs = b / math.sin(th)
    zc = -rs * math.cos(th)
    rsurf = rs - R
    s = _fib(int(4 * math.pi * rsurf**2 / spacing**2)) * rsurf + [0, 0, zc]
    s = s[s[:, 2] >= R]
    rr = math.sqrt(rsurf**2 - (R - zc) ** 2)
    m = int(2 * math.pi * rr / spacing)
    a = 2 * math.pi * np.arange(m) / m
    s = np.concatenate([s, np.c_[rr * np.cos(a), rr * np.sin(a), np.full(m, R)]])
    lat = _lattice([-b - 1, -b - 1, R], [b + 1, b + 1, rs + zc], rng)
    lat = lat[np.linalg.norm(lat - [0, 0, zc], axis=1) < rsurf - 1.3]
    x = np.concatenate([s, lat])
    v = x - [0, 0, zc]
    dist = np.linalg.norm(v, axis=1)
    foot_z = zc + rs * v[:, 2] / dist
    rim = np.hypot(np.hypot(x[:, 0], x[:, 1]) - b, x[:, 2])
    return x, np.where(foot_z >= 0, rs - dist, rim)


def ball_colony(Rs, seed=0, spacing=1.4):
    """Cells whose bodies fill a ball of radius ``Rs`` about (0, 0, 50) (G-I), true depth Rs − r."""
    rng = np.random.default_rng(seed)
    s = _fib(int(4 * math.pi * (Rs - R) ** 2 / spacing**2)) * (Rs - R)
    lat = _lattice([-Rs] * 3, [Rs] * 3, rng)
    lat = lat[np.linalg.norm(lat, axis=1) < Rs - R - 1.3]
    x = np.concatenate([s, lat])
    return x + [0, 0, 50.0], Rs - np.linalg.norm(x, axis=1)


def _frame(x, director=None, **kw):
    n = len(x)
    d = np.tile([1.0, 0, 0], (n, 1)) if director is None else director
    return as_frame({"position": x, "director": d, "length": np.zeros(n), "radius": np.full(n, R), **kw})


def _random_dirs(n, rng):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_tensor_average_recovers_the_imposed_tau_and_the_cell_mean_does_not():
    """A ball of cells with σ_i = σ₀ + N_i: σ₀ = −100 I + 20 diag(1, −1, 0) Pa (τ_vm = 20√3 =
    34.6 Pa, τ_J2 = 20 Pa) and N_i a random symmetric traceless noise of rms τ_vm ≈ 100 Pa per
    cell. Per 2 µm shell (≥ 150 cells) the invariants of the shell's mean tensor recover σ₀
    (within 15 %; the bias is ~100/√n Pa in quadrature), the mean of per-cell τ_vm is ~110 Pa
    (three times too large)."""
    x, _ = ball_colony(12.0)
    n = len(x)
    rng = np.random.default_rng(5)
    s0 = -100.0 * np.eye(3) + 20.0 * np.diag([1.0, -1.0, 0.0])
    g = rng.normal(size=(n, 3, 3)) * 35.0
    g = 0.5 * (g + np.swapaxes(g, 1, 2))
    g -= (np.trace(g, axis1=1, axis2=2) / 3.0)[:, None, None] * np.eye(3)
    ss = StressShells(LocalInterface(on_substrate=False), dl=2.0, n_boot=300).compute(_frame(x, stress=s0 + g))
    assert set(ss.series) == {"all"}  # no glass in G-I
    sh = ss.series["all"]
    full = sh["count"] >= 150
    assert full.sum() >= 3
    tv, lo, hi = sh["tensor_tau_vm_Pa"][full], sh["tensor_tau_vm_Pa_lo"][full], sh["tensor_tau_vm_Pa_hi"][full]
    np.testing.assert_allclose(tv, 20 * math.sqrt(3), rtol=0.15)
    assert np.all((lo < 20 * math.sqrt(3) + 3.0) & (20 * math.sqrt(3) < hi + 3.0))
    np.testing.assert_allclose(sh["tensor_pressure_Pa"][full], 100.0, atol=8.0)
    np.testing.assert_allclose(sh["tensor_tau_J2_Pa"][full], sh["tensor_tau_vm_Pa"][full] / math.sqrt(3), rtol=1e-12)
    assert np.all(sh["cell_tau_vm_Pa"][full] > 2.5 * 20 * math.sqrt(3))  # the per-cell mean: the noise, not σ₀
    # the table recomputes a shell: volume-weighted mean tensor of its cells
    c = ss.cells
    k = int(np.flatnonzero(full)[0])
    m = c["shell"] == k
    sig = np.stack([np.c_[c["sxx_Pa"], c["sxy_Pa"], c["sxz_Pa"]], np.c_[c["sxy_Pa"], c["syy_Pa"], c["syz_Pa"]],
                    np.c_[c["sxz_Pa"], c["syz_Pa"], c["szz_Pa"]]], axis=1)[m]
    sb = np.einsum("m,mij->ij", c["volume_um3"][m], sig) / c["volume_um3"][m].sum()
    dev = sb - np.trace(sb) / 3 * np.eye(3)
    assert math.sqrt(1.5 * np.sum(dev * dev)) == pytest.approx(sh["tensor_tau_vm_Pa"][k], rel=1e-9)
    # over seeds: two identical profiles give a zero-width t interval at the shell's value
    cen, mean, lo2, hi2, nr = over_seeds([ss, ss])
    assert nr[k] == 2 and mean[k] == pytest.approx(sh["tensor_tau_vm_Pa"][k]) and hi2[k] - lo2[k] < 1e-9


def test_glass_cells_are_their_own_series():
    """A hemisphere on glass: cells touching the glass (centre at z = R) carry an extra in-plane
    compression of −500 Pa in xx and yy; ``above_glass`` has none of it, ``glass`` all of it."""
    x, _ = cap_colony(12.0, 90.0)
    n = len(x)
    s = np.broadcast_to(-50.0 * np.eye(3), (n, 3, 3)).copy()
    on = x[:, 2] <= R + 0.1  # OnGlass: lowest point within 0.1 µm of the glass
    s[on] += np.diag([-500.0, -500.0, 0.0])
    ss = StressShells(dl=1.0, n_boot=50).compute(_frame(x, stress=s))
    a, gl, al = ss.series["above_glass"], ss.series["glass"], ss.series["all"]
    np.testing.assert_array_equal(a["count"] + gl["count"], al["count"])
    assert gl["count"].sum() == on.sum()
    ok = a["count"] > 0
    np.testing.assert_allclose(a["tensor_tau_vm_Pa"][ok], 0.0, atol=1e-9)
    okg = gl["count"] > 0
    np.testing.assert_allclose(gl["tensor_tau_vm_Pa"][okg], 500.0, rtol=1e-9)  # √(3J₂) of diag(-500, -500, 0)
    assert np.all(np.isin(ss.cells["glass"], (0, 1))) and ss.cells["glass"].sum() == on.sum()


@pytest.mark.parametrize("b, theta", [(15.0, 90.0), (20.0, 40.0)])
def test_local_depth_is_the_normal_depth(b, theta):
    """A hemisphere (15 µm) and a flat lens (base 20 µm, 40°) on glass: the local depth of every
    cell is its true normal depth within a cell radius; the symmetry axis is z; the old
    self-similar long-axis distance of the lens is off by several µm (that is why)."""
    x, true = cap_colony(b, theta)
    it = LocalInterface().compute(_frame(x))
    assert np.max(np.abs(it.depth - true)) < R
    assert abs(it.symmetry_axis[2]) == pytest.approx(1.0, abs=1e-3)
    if theta < 90:
        assert it.shape_kind == "oblate"
        e = Interface(on_substrate=True).compute(_frame(x))
        assert np.max(np.abs((1 - e.level) * e.axes[0] - true)) > 2.0
    sel = true < 3 * R  # outer cells' normals are the cap's
    nrm_true = x[sel] - [0, 0, -b / math.tan(math.radians(theta))]
    nrm_true /= np.linalg.norm(nrm_true, axis=1, keepdims=True)
    inner = x[sel][:, 2] > 2.0  # away from the rim's corner
    assert np.min(np.einsum("ni,ni->n", it.normal[sel][inner], nrm_true[inner])) > math.cos(math.radians(15))


def test_random_directors_give_the_random_baseline_and_no_layer():
    """Random directors in a ball: S_b over three layers ≈ ½(6/π − 1) = 0.455 by the source's
    formula; the criterion (S_b ≥ 0.455 + 0.1) finds no layer (thickness 0, it ends at the
    surface), while the running S_b of the whole ball stays above the source's 0.4 (where it
    ends by 0.4 is chance: a shell's S_b has s.d. 0.46/√n about 0.455)."""
    x, _ = ball_colony(14.0, seed=1)
    rng = np.random.default_rng(7)
    b = BipolarOrder(LocalInterface(on_substrate=False)).compute(_frame(x, _random_dirs(len(x), rng)))
    assert SB_RANDOM == pytest.approx(0.4549, abs=1e-4)
    assert b.order == pytest.approx(SB_RANDOM, abs=0.04)
    assert b.boundary_layer == 0.0 and b.boundary_layer_ends
    run = b.running_mean[np.isfinite(b.running_mean)]
    assert run[-1] == pytest.approx(SB_RANDOM, abs=0.03) and run[-1] > 0.4  # 0.4 cannot tell the core from a layer


def test_bipolar_boundary_over_a_random_core_has_the_constructed_thickness():
    """Meridional directors (about z) in the cells less than T = 3 µm deep, random below: the
    layer thickness is T within one ΔL = 0.2 µm, and it ends."""
    x, true = ball_colony(14.0, seed=2)
    v = x - [0, 0, 50.0]
    rxy = np.hypot(v[:, 0], v[:, 1])
    mer = np.c_[v[:, 0] * v[:, 2], v[:, 1] * v[:, 2], -rxy**2] / np.maximum(rxy * np.linalg.norm(v, axis=1), 1e-9)[:, None]
    rng = np.random.default_rng(3)
    T = 3.0
    d = np.where((true < T)[:, None], mer, _random_dirs(len(x), rng))
    b = BipolarOrder(LocalInterface(on_substrate=False)).compute(_frame(x, d))
    assert b.boundary_layer_ends
    assert abs(b.boundary_layer - T) <= 0.2 + 1e-9
    it = b.interface
    f = np.mean(true[it.outer] < T)  # the three outer layers (< 4.8 µm) reach into the random core
    assert b.order == pytest.approx(f + (1 - f) * SB_RANDOM, abs=0.05)


def test_first_principal_direction_and_the_two_tau_conventions():
    """σ = Q diag(30, −10, −50) Qᵀ with Q a rotation: n̂₁ = Q[:, 0] is recovered, α = |n̂₁·n̂_c| = 1
    for a director along it and |cos 60°| for one 60° away (the default alignment: first
    principal); τ_vm = √(3J₂) and τ_J2 = √J₂ differ by √3."""
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    sig = q @ np.diag([30.0, -10.0, -50.0]) @ q.T
    n1 = q[:, 0]
    other = math.cos(math.radians(60)) * n1 + math.sin(math.radians(60)) * q[:, 1]
    fr = as_frame({"position": np.zeros((2, 3)), "director": np.array([n1, other]), "stress": np.array([sig, sig])})
    si = StressInvariants().compute(fr)
    assert abs(abs(si.n1[0] @ n1) - 1.0) < 1e-12
    np.testing.assert_allclose(si.alignment, [1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(StressAnisotropy().compute(fr).alignment, [1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(si.tau_vm / si.tau_J2, math.sqrt(3), rtol=1e-12)
    np.testing.assert_allclose(si.tau_eq, si.tau_vm)
    s = np.array([30.0, -10.0, -50.0]) + 10.0  # deviator
    assert si.tau_J2[0] == pytest.approx(math.sqrt(0.5 * np.sum(s * s)))


@pytest.mark.parametrize("theta", [30.0, 60.0, 90.0, 120.0])
def test_contact_angle_of_spherical_caps(theta):
    """Caps of 30°, 60°, 90° and 120° (base radius 20, 20, 15, 12 µm): the default estimator (the
    cross-section's tangent at the contact line) within 5°; the other two are reported beside it."""
    b = {30.0: 20.0, 60.0: 20.0, 90.0: 15.0, 120.0: 12.0}[theta]
    x, _ = cap_colony(b, theta)
    sh = Shape().compute(_frame(x))
    assert sh.contact_angle == pytest.approx(theta, abs=5.0)
    assert sh.contact_angle == sh.contact_angle_tangent
    assert np.isfinite(sh.contact_angle_cap) and np.isfinite(sh.contact_angle_tips)


def test_analyze_profile_shells_json(tmp_path):
    """``warpfilm analyze RUN --profile shells --json`` prints every shell and writes the per-cell
    table with shell index, local depth and glass flag, from which a shell's value recomputes."""
    import csv
    import json
    import subprocess
    import sys

    from warpfilm.runner import start
    from warpfilm.scene import load_scene

    out = tmp_path / "c.h5"
    start(load_scene("colony", ["run.stop_count=30", "run.frame_interval=36000.0"]), out, device="cpu", progress=False)
    r = subprocess.run([sys.executable, "-m", "warpfilm", "analyze", str(out), "-o", str(tmp_path / "a"), "--profile",
                        "shells", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["conventions"]["tau_vm_Pa"].startswith("sqrt(3 J2)") and rep["frame"] == 1
    sh = rep["shells"]
    assert set(sh) == {"all", "above_glass", "glass"}
    assert sum(sh["all"]["count"]) == rep["cells"] >= 30
    assert rep["bipolar"]["random_baseline"] == pytest.approx(SB_RANDOM)
    assert set(rep["contact_angle_deg"]) == {"tangent", "cap_centres", "cap_tips"}
    with open(tmp_path / "a" / "cells_1.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"shell", "depth_um", "distance_ellipsoid_um", "glass", "tau_vm_Pa", "tau_J2_Pa"} <= set(rows[0])
    k = int(rows[0]["shell"])
    mine = [r for r in rows if int(r["shell"]) == k]
    assert len(mine) == sh["all"]["count"][k]
    p = np.mean([float(r["pressure_Pa"]) for r in mine])
    assert p == pytest.approx(sh["all"]["cell_pressure_Pa"][k], rel=1e-4)
    bad = subprocess.run([sys.executable, "-m", "warpfilm", "analyze", str(out), "-o", str(tmp_path / "b"), "--profile",
                          "shells", "--frame", "7"], capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "--frame 7" in bad.stderr
