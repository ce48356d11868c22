"""Segment–segment contact geometry (kernels.geometry.segment_contact)."""
import numpy as np
import pytest
import warp as wp

from warpfilm.kernels.geometry import geometry

G = geometry(wp.float64)


@wp.kernel
def _seg(p1: wp.array(dtype=wp.vec3d), d1: wp.array(dtype=wp.vec3d), h1: wp.array(dtype=wp.float64),
         p2: wp.array(dtype=wp.vec3d), d2: wp.array(dtype=wp.vec3d), h2: wp.array(dtype=wp.float64),
         tol: wp.float64, out: wp.array(dtype=wp.float64, ndim=2)):
    i = wp.tid()
    dist, e, s, t, rate = G.segment_contact(p1[i], d1[i], h1[i], p2[i], d2[i], h2[i], tol, wp.float64(1.0))
    out[i, 0] = dist
    out[i, 1] = e[0]
    out[i, 2] = e[1]
    out[i, 3] = e[2]
    out[i, 4] = s
    out[i, 5] = t


def seg(p1, d1, h1, p2, d2, h2, tol=1e-3):
    a = [np.atleast_2d(np.asarray(v, float)) for v in (p1, d1, p2, d2)]
    a[1] = a[1] / np.linalg.norm(a[1], axis=1, keepdims=True)
    a[3] = a[3] / np.linalg.norm(a[3], axis=1, keepdims=True)
    k = a[0].shape[0]
    hh1 = np.broadcast_to(np.asarray(h1, float), (k,)).copy()
    hh2 = np.broadcast_to(np.asarray(h2, float), (k,)).copy()
    out = wp.zeros((k, 6), dtype=wp.float64)
    v = lambda z: wp.array(z, dtype=wp.vec3d)  # noqa: E731
    s = lambda z: wp.array(z, dtype=wp.float64)  # noqa: E731
    wp.launch(_seg, dim=k, inputs=[v(a[0]), v(a[1]), s(hh1), v(a[2]), v(a[3]), s(hh2), tol, out])
    return out.numpy()


def brute_distance(p1, d1, h1, p2, d2, h2, m=801):
    s = np.linspace(-h1, h1, m)[:, None]
    t = np.linspace(-h2, h2, m)[:, None]
    a = p1 + s * d1
    b = p2 + t * d2
    return np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2))


def test_distance_matches_brute_force(rng):
    for _ in range(60):
        p1, p2 = rng.normal(size=3), rng.normal(size=3)
        d1, d2 = rng.normal(size=3), rng.normal(size=3)
        d1 /= np.linalg.norm(d1)
        d2 /= np.linalg.norm(d2)
        h1, h2 = rng.uniform(0, 2, size=2)
        r = seg(p1, d1, h1, p2, d2, h2)[0]
        ref = brute_distance(p1, d1, h1, p2, d2, h2)
        assert r[0] <= ref + 1e-9
        assert r[0] >= ref - 5e-3 * (h1 + h2 + 1)  # brute-force grid resolution
        # e is a unit vector from segment 1 to segment 2 along the shortest vector
        assert abs(np.linalg.norm(r[1:4]) - 1) < 1e-12
        if r[0] > 1e-6:
            np.testing.assert_allclose(p1 + r[4] * d1 + r[0] * r[1:4], p2 + r[5] * d2, atol=1e-9)


@pytest.mark.parametrize(
    "case",
    [
        ("parallel", [0, 0, 0], [1, 0, 0], [0.3, 1.2, 0], [1, 0, 0], 1.2),
        ("anti-parallel", [0, 0, 0], [1, 0, 0], [0.3, 1.2, 0], [-1, 0, 0], 1.2),
        ("collinear-overlapping", [0, 0, 0], [1, 0, 0], [0.5, 0, 0], [1, 0, 0], 0.0),
        ("crossing", [0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], 0.0),
        ("identical", [0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0], 0.0),
        ("zero-length", [0, 0, 0], [1, 0, 0], [0.2, 0.9, 0], [0, 0, 1], 0.9),
        ("tip-to-tip", [0, 0, 0], [1, 0, 0], [2.6, 0, 0], [1, 0, 0], 0.6),
    ],
)
def test_degenerate_cases_are_finite_and_deterministic(case):
    name, p1, d1, p2, d2, dist = case
    h2 = 0.0 if name == "zero-length" else 1.0
    r1 = seg(p1, d1, 1.0, p2, d2, h2)[0]
    r2 = seg(p1, d1, 1.0, p2, d2, h2)[0]
    assert np.all(np.isfinite(r1))
    np.testing.assert_array_equal(r1, r2)
    assert abs(r1[0] - dist) < 1e-12
    assert abs(np.linalg.norm(r1[1:4]) - 1) < 1e-12
    if name == "parallel":
        # overlap of the projections is [-0.7, 1]: contact point at its midpoint
        assert abs(r1[4] - 0.15) < 1e-12
    if name == "crossing":
        np.testing.assert_allclose(np.abs(r1[1:4]), [0, 0, 1], atol=1e-12)
    if name in ("identical", "collinear-overlapping"):
        assert abs(np.dot(r1[1:4], d1)) < 1e-12  # a normal perpendicular to the rods


@pytest.mark.parametrize("tol", [1e-3, 0.02])
@pytest.mark.parametrize("tilt", [1e-6, 1e-3, 2e-2])
def test_nearly_parallel_contact_point_continuous(tilt, tol):
    """Sweeping the tilt through zero moves the contact point continuously (no rod-length jump)."""
    # sample the sweep finely against the blend band (tol/100 per sample)
    angs = np.linspace(-3 * tilt, 3 * tilt, max(601, int(6 * tilt / (tol / 100)) + 1))
    d2 = np.stack([np.cos(angs), np.sin(angs), 0 * angs], axis=1)
    p1 = np.zeros((len(angs), 3))
    p2 = np.tile([0.2, 1.3, 0.0], (len(angs), 1))
    d1 = np.tile([1.0, 0, 0], (len(angs), 1))
    r = seg(p1, d1, 1.5, p2, d2, 1.5, tol=tol)
    jumps = np.abs(np.diff(r[:, 4]))
    assert np.all(np.isfinite(r))
    # largest step of the contact point over the sweep is a small fraction of the rod
    assert jumps.max() < 0.05, jumps.max()
    dist_jump = np.abs(np.diff(r[:, 0])).max()
    assert dist_jump < 1e-3


def test_far_from_origin_float64_matches_near_origin():
    off = np.array([1e3, -2e3, 5e2])
    a = seg([0, 0, 0], [1, 0.2, 0], 1.0, [0.1, 1.1, 0.2], [0.3, 1, 0], 0.8)[0]
    b = seg(off, [1, 0.2, 0], 1.0, off + [0.1, 1.1, 0.2], [0.3, 1, 0], 0.8)[0]
    np.testing.assert_allclose(a, b, atol=1e-9)


def _exact_distance(p1, d1, h1, p2, d2, h2):
    """The exact minimum of |p1 + s d1 − p2 − t d2| over |s| ≤ h1, |t| ≤ h2 for these float
    inputs, in rational arithmetic (``fractions``), rounded once at the end: the convex
    quadratic's minimum is its interior critical point, if inside, or one on an edge of the box
    (the other parameter then minimises a 1-D quadratic, clamped)."""
    from fractions import Fraction as Fr

    p1, d1, p2, d2 = ([Fr(float(c)) for c in v] for v in (p1, d1, p2, d2))
    h1, h2 = Fr(float(h1)), Fr(float(h2))
    dot = lambda a, b: sum(x * y for x, y in zip(a, b))  # noqa: E731
    r = [a - b for a, b in zip(p1, p2)]
    aa, bb, cc, dd, ee = dot(d1, d1), dot(d1, d2), dot(d2, d2), dot(d1, r), dot(d2, r)

    def d2_of(s, t):
        v = [ri + s * a - t * b for ri, a, b in zip(r, d1, d2)]
        return dot(v, v)

    clamp = lambda x, h: max(-h, min(h, x))  # noqa: E731
    cands = []
    for s in (-h1, h1):  # t minimises |r + s d1 − t d2|²
        cands.append(d2_of(s, clamp((ee + s * bb) / cc, h2)))
    for t in (-h2, h2):
        cands.append(d2_of(clamp((t * bb - dd) / aa, h1), t))
    det = aa * cc - bb * bb
    if det > 0:  # interior critical point: aa s − bb t = −dd, −bb s + cc t = ee
        s = (bb * ee - cc * dd) / det
        t = (aa * ee - bb * dd) / det
        if abs(s) <= h1 and abs(t) <= h2:
            cands.append(d2_of(s, t))
    return float(min(cands)) ** 0.5


def test_exact_reference_distance_on_known_cases():
    assert _exact_distance([0, 0, 0], [1, 0, 0], 2, [1.5, 1.45, 0], [1, 0, 0], 2) == 1.45
    assert _exact_distance([0, 0, 0], [1, 0, 0], 1, [0, 0, 0.5], [0, 1, 0], 1) == 0.5
    assert abs(_exact_distance([0, 0, 0], [1, 0, 0], 1, [3, 4, 0], [1, 0, 0], 1) - np.hypot(1, 4)) < 1e-15


@pytest.mark.parametrize("sin_tilt", [9.9e-7, 5e-7, 1e-7, 1e-9, 1e-12, 1.2e-6])
def test_near_parallel_distance_is_the_exact_minimum(sin_tilt, rng):
    """Issue 27: for 0 < |n̂₁×n̂₂|² ≤ 10⁻¹² the distance was the one-sided overlap midpoint's
    (1.4499992575 instead of 1.4499980200 µm for the issue's pair at asin(9.9·10⁻⁷)), not the
    exact minimum docs/model.md §3 promises. Against the exact rational minimum, in float64: the
    issue's pair (L = 4 µm each, cell 2 at (1.5, 1.45, 0) tilted about z), the same tilted out of
    the plane, and random overlapping near-parallel pairs."""
    th = np.arcsin(sin_tilt)
    cases = [([1.5, 1.45, 0.0], [np.cos(th), np.sin(th), 0.0], 2.0, 2.0),
             ([1.5, 1.45, 0.0], [np.cos(th), -np.sin(th), 0.0], 2.0, 2.0),
             ([0.7, 0.3, 1.2], [np.cos(th), 0.6 * np.sin(th), 0.8 * np.sin(th)], 2.0, 1.3)]
    for _ in range(8):
        ax = rng.normal(size=3)
        ax[0] = 0.0
        ax /= np.linalg.norm(ax)
        cases.append((list(rng.uniform([-2, 0.5, -1], [2, 1.6, 1])), list(np.cos(th) * np.array([1, 0, 0])
                      + np.sin(th) * ax), rng.uniform(0.2, 2.0), rng.uniform(0.2, 2.0)))
    for p2, d2, h1, h2 in cases:
        d1n = np.array([[1.0, 0, 0]]) / np.linalg.norm([[1.0, 0, 0]], axis=1, keepdims=True)
        d2n = np.array([d2]) / np.linalg.norm([d2], axis=1, keepdims=True)
        got = seg([0, 0, 0], [1, 0, 0], h1, p2, d2, h2, tol=1e-14)[0]  # arms unblended: the closest points
        ref = _exact_distance([0, 0, 0], d1n[0], h1, p2, d2n[0], h2)
        assert abs(got[0] - ref) < 1e-13 * (1 + ref), (sin_tilt, p2, got[0], ref)
        # the returned closest points realise the returned distance
        q = np.asarray(p2) + got[5] * d2n[0] - got[4] * d1n[0]
        assert abs(np.linalg.norm(q) - got[0]) < 1e-12
