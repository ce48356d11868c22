import os

# tests run on Warp's CPU device; a per-process kernel cache keeps parallel runs apart
os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.expanduser("~"), ".cache", "warpfilm-tests-warp"))
# the wall-time calibration cache (warpfilm.calibration) of the user is not the tests': a calibration
# made on this machine would change what the estimate tests see
import tempfile  # noqa: E402

os.environ["WARPFILM_CACHE_DIR"] = tempfile.mkdtemp(prefix="warpfilm-tests-cache-")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import warp as wp  # noqa: E402

wp.config.quiet = True
wp.init()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def rot(v, axis, ang):
    """Rotate vector v about unit axis by ang (Rodrigues)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    v = np.asarray(v, float)
    return v * np.cos(ang) + np.cross(axis, v) * np.sin(ang) + axis * np.dot(axis, v) * (1 - np.cos(ang))


def fd_force_moment(energy_fn, x, n, h=1e-6, ha=1e-6):
    """Central-difference force −∂E/∂x and moment −∂E/∂θ of energy_fn(x, n) (one body)."""
    f = np.zeros(3)
    m = np.zeros(3)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        f[a] = -(energy_fn(x + e, n) - energy_fn(x - e, n)) / (2 * h)
        ax = np.zeros(3)
        ax[a] = 1.0
        m[a] = -(energy_fn(x, rot(n, ax, ha)) - energy_fn(x, rot(n, ax, -ha))) / (2 * ha)
    return f, m
