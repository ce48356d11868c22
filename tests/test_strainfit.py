"""The one central-strain fit (warpfilm.strainfit), used by tests/test_gel.py and
benchmarks/compression_lag.py."""
import numpy as np
import pytest

from warpfilm.strainfit import central_strain


def _block(rng, m=4000, half=20.0):
    xr = rng.uniform(-half, half, size=(m, 3))
    xr[:, 2] = np.abs(xr[:, 2])
    return xr


def test_an_affine_field_gives_its_strain_in_the_window_only(rng):
    """u = ε (x − c) inside |x − c|, |y − c| ≤ w, something else outside: the fit gives ε for
    either axis and ignores the outside and the anchored particles."""
    xr = _block(rng)
    c = np.array([2.0, -1.0, 0.0])
    eps = -0.137
    x = xr.copy()
    x[:, :2] += eps * (xr[:, :2] - c[:2]) + 0.3  # a rigid shift does not change the slope
    outside = np.any(np.abs(xr[:, :2] - c[:2]) > 10.0, axis=1)
    x[outside, :2] = xr[outside, :2] + 0.5 * (xr[outside, :2] - c[:2]) + rng.normal(size=(int(outside.sum()), 2))
    free = rng.random(len(xr)) < 0.9
    x[~free, :2] = 50.0  # anchored: not in the fit
    assert central_strain(xr, x, free, c, half_width=10.0) == pytest.approx(eps, abs=1e-9)
    assert central_strain(xr, x, free, c, half_width=10.0, axis=1) == pytest.approx(eps, abs=1e-9)
    # a window that reaches the outside (strained +0.5, with noise) no longer gives ε
    assert central_strain(xr, x, free, c, half_width=20.0) > eps + 0.1


def test_float32_positions_and_clear_errors(rng):
    xr = _block(rng).astype(np.float32)
    x = xr * np.float32(0.9)
    assert central_strain(xr, x, np.ones(len(xr)), half_width=6.0) == pytest.approx(-0.1, abs=1e-5)
    with pytest.raises(ValueError, match="half_width"):
        central_strain(xr, x, np.ones(len(xr)), half_width=0.0)
    with pytest.raises(ValueError, match="free particles within"):
        central_strain(xr, x, np.zeros(len(xr)), half_width=6.0)
    with pytest.raises(ValueError, match="axis"):
        central_strain(xr, x, np.ones(len(xr)), axis=2)
