"""The noise key (docs/model.md §8): draws of different seeds, steps and cells are statistically
independent — in particular seed s + k does not repeat seed s's draws shifted in steps, as the old
key did (it added the step to ~64·seed before hashing: seed 2 repeated seed 1 61–67 steps later).

For independent sequences the sample cross-correlation r at one lag, over n pairs, is ≈ N(0, 1/n),
so z = r·√n is a standard normal. The issue asks for |r| < 4/√n: that is a 6·10⁻⁵ tail per lag, so
over all 10⁴ lags of 8 seed offsets ~5 lags of a perfect generator would exceed it by chance.
The tests therefore ask, per offset k: |z| < 4 at every lag ≤ 300 (where a step shift of a
seed offset would sit: 64·k for k ≤ 4), and over all lags 0…10⁴ a maximum |z| below the
family-wise bound 5.3 (Bonferroni over 2·10⁴ lags at 10⁻³) and at most 5 lags beyond 4 (chance: 0.63
expected; P(> 5) ≈ 10⁻⁴). The old key fails all three at its shift (|r| ≈ 1 there).
"""
import numpy as np
import pytest
import warp as wp

from warpfilm.kernels.integrator import STREAM_GROWTH, STREAM_NOISE, rng_for

N_STEPS = 30_000
MAX_LAG = 10_000
SEEDS = [1, 2, 3, 4, 5, 6, 7, 8, 9]  # seed 1 and 1 + k, k = 1…8


@wp.kernel
def _noise_draws(seeds: wp.array(dtype=wp.int32), cells: wp.array(dtype=wp.int32), stream: int,
                 step0: wp.int64, out: wp.array3d(dtype=wp.float32)):
    """out[a, c, t]: the first normal draw of (seed a, cell c, step step0 + t), as the noise uses it."""
    a, c, t = wp.tid()
    st = rng_for(seeds[a], stream, step0 + wp.int64(t), cells[c])
    out[a, c, t] = wp.randn(st)


def _draws(seeds, cells, n_steps, stream=STREAM_NOISE, step0=0):
    out = wp.zeros((len(seeds), len(cells), n_steps), dtype=wp.float32, device="cpu")
    wp.launch(_noise_draws, dim=out.shape, inputs=[wp.array(seeds, dtype=wp.int32, device="cpu"),
                                                   wp.array(cells, dtype=wp.int32, device="cpu"), stream,
                                                   wp.int64(step0)], outputs=[out], device="cpu")
    return out.numpy().astype(np.float64)


def _xcorr_z(a, b, max_lag):
    """z = r·√n of corr(a[t + lag], b[t]) for lags −max_lag…max_lag (both directions of shift)."""
    n = len(a)
    a = (a - a.mean()) / a.std()
    b = (b - b.mean()) / b.std()
    m = 1 << int(np.ceil(np.log2(2 * n)))
    cc = np.fft.irfft(np.fft.rfft(a, m) * np.conj(np.fft.rfft(b, m)), m)
    lags = np.arange(-max_lag, max_lag + 1)
    overlap = n - np.abs(lags)
    s = cc[lags % m] / overlap  # mean product over the overlap: r at this lag
    return lags, s * np.sqrt(overlap)


def _check_independent(x, y, what):
    lags, z = _xcorr_z(x, y, MAX_LAG)
    near = np.abs(lags) <= 300
    assert np.all(np.abs(z[near]) < 4.0), f"{what}: |r|·√n ≥ 4 at lag(s) {lags[near][np.abs(z[near]) >= 4]}"
    assert np.abs(z).max() < 5.3, f"{what}: max |r|·√n = {np.abs(z).max():.2f} at lag {lags[np.abs(z).argmax()]}"
    assert np.sum(np.abs(z) >= 4.0) <= 5, f"{what}: {np.sum(np.abs(z) >= 4.0)} lags beyond 4/√n"


@pytest.fixture(scope="module")
def seed_draws():
    return _draws(SEEDS, [0, 1], N_STEPS)


def test_draws_are_standard_normal(seed_draws):
    x = seed_draws.ravel()
    n = x.size
    assert abs(x.mean()) < 4 / np.sqrt(n) and abs(x.var() - 1) < 4 * np.sqrt(2 / n)


@pytest.mark.parametrize("k", range(1, 9))
def test_seed_offsets_share_no_noise_history(seed_draws, k):
    """Seed 1 and seed 1 + k, cell 0, steps 0…3·10⁴, at every lag up to 10⁴ steps either way."""
    _check_independent(seed_draws[0, 0], seed_draws[k, 0], f"seed 1 vs {1 + k}")


@pytest.mark.parametrize("k", [1, 2, 3, 8])
def test_neighbouring_cell_ids_share_no_noise_history(k):
    """Cells c and c + k of one seed, over steps and lags, as above."""
    d = _draws([17], [5, 5 + k], N_STEPS)
    _check_independent(d[0, 0], d[0, 1], f"cell 5 vs {5 + k}")


def test_growth_rate_stream_independent_of_seed_and_noise():
    """The growth-rate draws (stream STREAM_GROWTH, step 0) of cells 0…3·10⁴: seed 1 against seed 2
    and against the noise stream's step-0 draws, at id lags up to 10⁴."""
    cells = list(range(N_STEPS))
    g = _draws([1, 2], cells, 1, stream=STREAM_GROWTH)[:, :, 0]
    noise0 = _draws([1], cells, 1, stream=STREAM_NOISE)[0, :, 0]
    _check_independent(g[0], g[1], "growth draws, seed 1 vs 2")
    _check_independent(g[0], noise0, "growth vs noise draws, seed 1")


def test_steps_beyond_32_bits_are_keyed():
    """The step enters whole: step t and t + 2³² differ (the old key took it modulo 2³¹ − 1)."""
    a = _draws([1], [0], 4000, step0=0)[0, 0]
    b = _draws([1], [0], 4000, step0=1 << 32)[0, 0]
    r = np.corrcoef(a, b)[0, 1]
    assert abs(r) < 4 / np.sqrt(len(a)), r
