"""Shell profiles, boundary layer, stress anisotropy, alignment series and bleb height on
constructed frames with known answers (warpfilm/profiles.py; docs/analysis.md, "Profiles")."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from warpfilm.analysis import Interface, as_frame
from warpfilm.profiles import ShellProfile, StressAnisotropy, alignment_series, bleb_height, boundary_layer_thickness


def _fib(n, upper=False):
    """n near-uniform unit vectors (Fibonacci lattice); ``upper``: on the hemisphere z > 0."""
    k = np.arange(n) + 0.5
    cz = 1 - k / n if upper else 1 - 2 * k / n
    phi = np.arccos(cz)
    th = math.pi * (1 + 5**0.5) * k
    return np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], phi, th


def _shells(R, depths, n_per_area=3.0, upper=False):
    """Cells on concentric spheres of radius R − δ (δ in ``depths``), ~``n_per_area`` per µm²;
    returns positions, depths, and the meridional and azimuthal directions about ẑ."""
    xs, ds, mer, azi = [], [], [], []
    for dep in depths:
        r = R - dep
        n = max(20, int(n_per_area * (2 if upper else 4) * math.pi * r * r))
        u, phi, th = _fib(n, upper)
        xs.append(r * u)
        ds.append(np.full(n, dep))
        mer.append(np.c_[np.cos(th) * np.cos(phi), np.sin(th) * np.cos(phi), -np.sin(phi)])
        azi.append(np.c_[-np.sin(th), np.cos(th), np.zeros(n)])
    return np.concatenate(xs), np.concatenate(ds), np.concatenate(mer), np.concatenate(azi)


def test_sphere_meridional_outer_shells_random_interior():
    """A ball (G-I) of radius 15 µm: the surface at exactly 15 µm, cells at depths 0.1, 0.3, …
    (one per 0.2 µm shell). Meridional (bipolar) directors down to 3 µm → s_b = 1 and S = 1 in
    those shells; random directors below → S ≈ 0 (~1/√N) and S_b ≈ ½(6/π − 1) = 0.455, the
    random value of the projected definition. Distance d = R − r exactly on a sphere."""
    R = 15.0
    depths = [0.0] + [0.1 + 0.2 * k for k in range(30)]
    x, dep, mer, _ = _shells(R, depths)
    rng = np.random.default_rng(3)
    rnd = rng.normal(size=x.shape)
    rnd /= np.linalg.norm(rnd, axis=1, keepdims=True)
    d = np.where((dep < 3.0)[:, None], mer, rnd)
    x = x + [5.0, -2.0, 40.0]
    prof = ShellProfile(Interface(on_substrate=False), quantities=("S_b", "S")).compute(
        as_frame({"position": x, "director": d}))
    assert prof.radius == pytest.approx(R, rel=1e-6)
    np.testing.assert_allclose(prof.distance, dep, atol=1e-6)
    sb, S, cnt = prof.mean["S_b"], prof.mean["S"], prof.count["S_b"]
    assert len(sb) == 30 and np.all(cnt > 0)
    np.testing.assert_allclose(prof.edges["S_b"], 0.2 * np.arange(31))
    np.testing.assert_allclose(sb[:15], 1.0, atol=1e-6)
    np.testing.assert_allclose(S[:15], 1.0, atol=1e-6)
    assert abs(np.average(sb[15:], weights=cnt[15:]) - 0.5 * (6 / math.pi - 1)) < 0.03
    assert np.all(S[15:] < 4 / np.sqrt(cnt[15:]))
    bl = boundary_layer_thickness(prof)
    # the random interior stays above 0.4: the layer runs through the whole ball
    assert bl.thickness == pytest.approx(6.0)
    with pytest.raises(ValueError):
        prof.mean["S_b"][0] = 0.0
    with pytest.raises(RuntimeError):
        ShellProfile().mean


def test_boundary_layer_of_a_meridional_shell_over_an_azimuthal_core():
    """Meridional directors at depths < 3 µm (s_b = 1), azimuthal below (s_b = −½): the
    first shell below 0.4 is the 16th (3.0–3.2 µm) → d = 3.0 µm, d/R = 0.2."""
    R = 15.0
    x, dep, mer, azi = _shells(R, [0.0] + [0.1 + 0.2 * k for k in range(30)])
    d = np.where((dep < 3.0)[:, None], mer, azi)
    prof = ShellProfile(Interface(on_substrate=False)).compute(as_frame({"position": x, "director": d}))
    assert prof.quantities_computed == ("S_b", "S")  # no stress in the frame
    np.testing.assert_allclose(prof.mean["S_b"][15:], -0.5, atol=1e-6)
    np.testing.assert_allclose(prof.mean["S"], 1.0, atol=1e-6)  # ordered relative to the surface everywhere
    bl = boundary_layer_thickness(prof)
    assert bl.thickness == pytest.approx(3.0)
    assert bl.relative == pytest.approx(0.2, rel=1e-6)
    assert bl.radius == pytest.approx(R, rel=1e-6)
    # all azimuthal: the outermost shell is already below → 0
    prof = ShellProfile(Interface(on_substrate=False)).compute(as_frame({"position": x, "director": azi}))
    assert boundary_layer_thickness(prof).thickness == 0.0


def test_hemisphere_on_glass_profiles_pressure_and_tau_eq():
    """G-II: a hemisphere of radius 12 µm on z = 0 (centre on the glass, upper half only).
    Stress per cell σ = −p I + c diag(1, −1, 0) with p = 100 + 10·(depth in µm) and c = 2·depth,
    so in 1 µm shells (cells at depths 0.5, 1.5, …) p = 100 + 10 δ and τ_eq = √3·2δ exactly."""
    R = 12.0
    depths = [0.0] + [0.5 + k for k in range(8)]
    x, dep, mer, _ = _shells(R, depths, upper=True)
    p = 100.0 + 10.0 * dep
    cdev = 2.0 * dep
    sig = -p[:, None, None] * np.eye(3) + cdev[:, None, None] * np.diag([1.0, -1.0, 0.0])
    fr = as_frame({"position": x, "director": mer, "stress": sig})
    prof = ShellProfile(Interface(on_substrate=True), dl=None).compute(fr)
    assert prof.quantities_computed == ("pressure", "tau_eq", "S_b", "S")
    assert prof.radius == pytest.approx(R, rel=1e-6)
    np.testing.assert_allclose(prof.distance, dep, atol=1e-6)
    np.testing.assert_allclose(prof.edges["pressure"], np.arange(9.0))
    mid = np.array(depths[1:])
    shell0 = dep < 1.0  # the surface (δ = 0) and δ = 0.5 share the first shell
    np.testing.assert_allclose(prof.mean["pressure"][0], p[shell0].mean())
    np.testing.assert_allclose(prof.mean["pressure"][1:], 100.0 + 10.0 * mid[1:])
    np.testing.assert_allclose(prof.mean["tau_eq"][1:], math.sqrt(3) * 2.0 * mid[1:], rtol=1e-9)
    assert prof.count["pressure"].sum() == len(x)
    assert len(prof.edges["S_b"]) - 1 == 38  # 0.2 µm shells to 7.5 µm
    np.testing.assert_allclose(prof.mean["S_b"][prof.count["S_b"] > 0], 1.0, atol=1e-6)


def test_ellipsoid_distance_is_the_difference_of_long_axes():
    """A prolate spheroid (20, 10, 10 µm) filled with cells on self-similar ellipsoids λ·E:
    d = (1 − λ)·20 µm, the source's distance, and R_biofilm = 20 µm."""
    ax = np.array([20.0, 10.0, 10.0])
    lam = np.r_[1.0, 1.0 - (0.5 + np.arange(10)) / 20.0]
    u, _, _ = _fib(3000)
    x = np.concatenate([l * u * ax for l in lam])
    want = np.repeat((1 - lam) * 20.0, len(u))
    fr = as_frame({"position": x, "director": np.tile([1.0, 0.0, 0.0], (len(x), 1))})
    prof = ShellProfile(Interface(on_substrate=False, n_polar=12, n_azimuth=24), dl=1.0, quantities=("S",)).compute(fr)
    assert prof.radius == pytest.approx(20.0, rel=1e-6)
    np.testing.assert_allclose(prof.distance, want, atol=1e-6)
    np.testing.assert_array_equal(prof.count["S"][1:], len(u))
    with pytest.raises(ValueError):
        ShellProfile(quantities=("density",)).compute(fr)
    with pytest.raises(KeyError):
        boundary_layer_thickness(prof)  # no S_b


def _stress_frame(sigmas, directors, z=None, radius=0.8):
    n = len(sigmas)
    z = np.full(n, 5.0) if z is None else np.asarray(z, float)
    return as_frame({"position": np.c_[np.arange(n, dtype=float), np.zeros(n), z],
                     "director": np.asarray(directors, float), "stress": np.asarray(sigmas, float),
                     "radius": np.full(n, radius)})


def test_stress_anisotropy_known_tensors():
    """σ = diag(−1, −1, −3): α_σ = (−1 + 3)/(1 + 3) = ½, n̂_σ = ẑ (largest |σ|, the most
    compressive); alignment 1 with a director along z, 0 along x. diag(−1, −2, −3) with
    which="first" gives n̂₁ = x̂ (the default n̂_σ = ẑ); diag(2, 0, −1) (mixed sign): α_σ = 1, n̂_σ = x̂ (|2| > |−1|);
    isotropic −5 I: α_σ = 0."""
    sig = [np.diag([-1.0, -1.0, -3.0]), np.diag([-1.0, -1.0, -3.0]), np.diag([-1.0, -2.0, -3.0]),
           np.diag([2.0, 0.0, -1.0]), -5.0 * np.eye(3)]
    dirs = [[0, 0, 1.0], [1.0, 0, 0], [1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]]
    sa = StressAnisotropy(which="magnitude").compute(_stress_frame(sig, dirs))
    np.testing.assert_allclose(sa.anisotropy, [0.5, 0.5, 0.5, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.abs(sa.direction[:4]), [[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(sa.alignment[:4], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sa.principal[0], [-1.0, -1.0, -3.0])
    first = StressAnisotropy().compute(_stress_frame(sig, dirs))  # the default since issue 37: n̂₁
    assert first.which == "first"
    np.testing.assert_allclose(np.abs(first.direction[2]), [1, 0, 0], atol=1e-12)
    assert first.alignment[2] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        StressAnisotropy(which="second")


def test_bottom_layer_vertical_fraction():
    """Four cells on the glass (z = 0.8 = R, and 0.9 < R + 0.2) and one above (z = 3): three
    bottom cells compressed most along z, one along x → fraction 3/4; the upper cell (along z)
    is not counted. Without a substrate there is no bottom layer (NaN)."""
    zc, xc = np.diag([-1.0, -1.0, -3.0]), np.diag([-3.0, -1.0, -1.0])
    fr = _stress_frame([zc, zc, zc, xc, zc], [[1.0, 0, 0]] * 5, z=[0.8, 0.8, 0.9, 0.8, 3.0])
    sa = StressAnisotropy(which="magnitude").compute(fr)
    np.testing.assert_array_equal(sa.bottom, [True, True, True, True, False])
    assert sa.bottom_count == 4
    assert sa.bottom_vertical_fraction == pytest.approx(0.75)
    assert math.isnan(StressAnisotropy(which="magnitude", on_substrate=False).compute(fr).bottom_vertical_fraction)


def test_alignment_series_directors_rotating_from_x_to_y():
    """σ = (k + 1)·diag(−3, −1, −1) (n̂_σ = x̂, τ_eq = 2(k + 1) Pa) and directors at angle
    θ_k = k·π/20 from x towards y in frame k (t = 360 k s): from t₀ = 720 s the series is
    t = 720, …, 3600 s, α = |cos θ_k| falling monotonically from cos(π/10) to 0, τ_eq = 2(k + 1)."""
    frames = []
    for k in range(11):
        th = k * math.pi / 20
        n = 6
        sig = np.broadcast_to((k + 1) * np.diag([-3.0, -1.0, -1.0]), (n, 3, 3))
        d = np.tile([math.cos(th), math.sin(th), 0.0], (n, 1))
        frames.append(as_frame({"position": np.c_[np.arange(n, dtype=float), np.zeros((n, 2))], "director": d,
                                "stress": sig}, time=360.0 * k))
    t, alpha, tau = alignment_series(SimpleNamespace(frames=frames), t0=720.0, which="magnitude")  # n̂₁ is degenerate here
    ks = np.arange(2, 11)
    np.testing.assert_allclose(t, 360.0 * ks)
    np.testing.assert_allclose(alpha, np.abs(np.cos(ks * math.pi / 20)), atol=1e-12)
    assert np.all(np.diff(alpha) < 0)
    np.testing.assert_allclose(tau, 2.0 * (ks + 1), rtol=1e-12)
    t2, a2, _ = alignment_series(frames, t0=0.0, which="magnitude")  # a plain sequence of frames works too
    assert len(t2) == 11 and a2[0] == pytest.approx(1.0)


def _layer(xy, z, vertical=False):
    n = len(xy)
    d = np.tile([0.0, 0.0, 1.0] if vertical else [1.0, 0.0, 0.0], (n, 1))
    return np.c_[xy, np.full(n, z)], d


def test_bleb_height_of_a_two_level_colony():
    """A monolayer of horizontal cells (R = 0.8 µm, centres z = 0.8, tops 1.6 µm) over
    |x|, |y| ≤ 14 µm around the axis (3, −2), with two more layers (z = 2.4, 4.0; tops 4.8 µm)
    inside ρ < r = 6 µm: bleb height 4.8 − 1.6 = 3.2 µm (95th percentile and max alike). Vertical
    cells of L = 2 µm as the top layer instead: tops 4.0 + 1 + 0.8 = 5.8 → 4.2 µm."""
    ax, r = np.array([3.0, -2.0]), 6.0
    g = np.arange(-14.0, 14.01, 1.0)
    xy = np.array(np.meshgrid(g, g)).reshape(2, -1).T
    inner = xy[np.hypot(xy[:, 0], xy[:, 1]) < r - 0.5]
    parts = [_layer(xy + ax, 0.8), _layer(inner + ax, 2.4), _layer(inner + ax, 4.0)]
    x, d = (np.concatenate(p) for p in zip(*parts))
    fr = as_frame({"position": x, "director": d, "length": np.full(len(x), 2.0)})
    assert bleb_height(fr, axis_xy=ax, radius=r) == pytest.approx(3.2)
    assert bleb_height(fr, axis_xy=ax, radius=r, quantile=1.0) == pytest.approx(3.2)
    parts[2] = _layer(inner + ax, 4.0, vertical=True)
    x, d = (np.concatenate(p) for p in zip(*parts))
    fr = as_frame({"position": x, "director": d, "length": np.full(len(x), 2.0)})
    assert bleb_height(fr, axis_xy=ax, radius=r) == pytest.approx(4.2)
    assert math.isnan(bleb_height(fr, axis_xy=(100.0, 0.0), radius=r))
