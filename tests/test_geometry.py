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
