"""The counter-based noise (sim/noise.py): the cipher against the published Random123 known
answers, ln and sin/cos against numpy's, and the normals' statistics: moments, the exact normal
CDF (Kolmogorov-Smirnov), numpy's normals (two-sample KS), independence of the three draws, of
neighbouring motors and of consecutive samples, and of seeds."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from scipy import stats

from pirlhfi.sim import noise

# Random123 kat_vectors, philox4x32_10: counter, key -> output
KAT = [
    ([0, 0, 0, 0], [0, 0], [0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8]),
    ([0xFFFFFFFF] * 4, [0xFFFFFFFF] * 2, [0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD]),
    (
        [0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344],
        [0xA4093822, 0x299F31D0],
        [0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1],
    ),
]


@pytest.mark.parametrize(("counter", "key", "want"), KAT)
def test_philox_known_answers(counter, key, want):
    out = np.zeros((1, 4), dtype=np.uint64)
    noise.words(np.array([counter], np.uint64), np.array(key, np.uint64), out)
    assert out[0].tolist() == want


@numba.njit
def _log_and_sincos(m, lg, s, c):
    for i in range(m.shape[0]):
        lg[i] = noise.neg2_log_open(m[i])
        s[i], c[i] = noise.sincos_turn(m[i])


def test_log_and_sincos_match_numpy():
    """−2 ln u within 2e-15 relative and sin/cos within 5e-14 of numpy's, over words spread
    through [0, 2^32) and the ends of the range."""
    m = np.concatenate(
        [
            np.arange(0, 2**32, 1009, dtype=np.uint64),
            np.array([0, 1, 2, 2**31 - 1, 2**31, 2**32 - 2, 2**32 - 1], dtype=np.uint64),
        ]
    )
    lg, s, c = np.empty(m.size), np.empty(m.size), np.empty(m.size)
    _log_and_sincos(m, lg, s, c)
    u = (2.0 * m.astype(np.float64) + 1.0) * 2.0**-33
    assert np.max(np.abs(lg / (-2.0 * np.log(u)) - 1.0)) < 2e-15
    th = 2.0 * np.pi * m.astype(np.float64) * 2.0**-32
    assert np.max(np.abs(s - np.sin(th))) < 5e-14
    assert np.max(np.abs(c - np.cos(th))) < 5e-14


def test_normals_are_box_muller_of_the_cipher_words():
    """normals4 (the plant's four per sample) and normals3 (its first three) against Box-Muller
    computed in numpy from the Philox words of counter (j, motor): r = sqrt(-2 ln u), u = (2 w0
    + 1) 2^-33, angle 2 pi w1 2^-32 (cos, sin), the same for words 2, 3; within 1e-13."""
    k0, k1 = (np.uint64(x) for x in noise.key(5))
    for motor, j in ((0, 0), (3, 1), (7, 77), (2**33 + 5, 2**40 + 9)):
        c = np.array([[j & 0xFFFFFFFF, j >> 32, motor & 0xFFFFFFFF, motor >> 32]], np.uint64)
        w = np.zeros((1, 4), np.uint64)
        noise.words(c, np.array([k0, k1], np.uint64), w)
        u = (2.0 * w[0].astype(np.float64) + 1.0) * 2.0**-33
        th = 2.0 * np.pi * w[0].astype(np.float64) * 2.0**-32
        r0, r2 = np.sqrt(-2.0 * np.log(u[0])), np.sqrt(-2.0 * np.log(u[2]))
        want = [r0 * np.cos(th[1]), r0 * np.sin(th[1]), r2 * np.cos(th[3]), r2 * np.sin(th[3])]
        got4 = noise.normals4(k0, k1, motor, j)
        np.testing.assert_allclose(got4, want, rtol=0, atol=1e-13)
        np.testing.assert_allclose(noise.normals3(k0, k1, motor, j), want[:3], rtol=0, atol=1e-13)


# 2^20 samples of 3 normals: 64 motors x 16384 consecutive samples, seed 12345
N_MOTORS, N_SAMPLES, SEED = 64, 16384, 12345


@pytest.fixture(scope="module")
def z():
    """(N_SAMPLES, N_MOTORS, 3) normals of the plant seeded SEED."""
    motors, samples = np.meshgrid(np.arange(N_MOTORS), np.arange(N_SAMPLES))
    return noise.normals(SEED, motors, samples).reshape(N_SAMPLES, N_MOTORS, 3)


def test_moments(z):
    """Each of the three draws: mean, variance, skewness and excess kurtosis within 4.5
    standard errors of 0, 1, 0, 0 (se = 1/√n, √2/√n, √6/√n, √24/√n)."""
    for d in range(3):
        x = z[:, :, d].ravel()
        n = x.size
        assert abs(x.mean()) < 4.5 / math.sqrt(n)
        assert abs(x.var() - 1.0) < 4.5 * math.sqrt(2.0 / n)
        assert abs(stats.skew(x)) < 4.5 * math.sqrt(6.0 / n)
        assert abs(stats.kurtosis(x)) < 4.5 * math.sqrt(24.0 / n)


def test_normal_cdf_kolmogorov_smirnov(z):
    """Each draw against the exact N(0, 1) CDF (KS, p > 0.001), the tails to 5 σ: the fraction
    beyond ±4 σ within 5 standard errors of 2 Φ(−4)."""
    for d in range(3):
        x = z[:, :, d].ravel()
        assert stats.kstest(x, "norm").pvalue > 1e-3
        p4 = 2 * stats.norm.sf(4.0)
        se = math.sqrt(p4 * (1 - p4) / x.size)
        assert abs(np.mean(np.abs(x) > 4.0) - p4) < 5 * se
    assert np.max(np.abs(z)) < math.sqrt(-2 * math.log(2.0**-33))  # the largest |z| possible


def test_against_numpy_normals_two_sample_ks(z):
    """The same distribution as numpy's standard_normal (two-sample KS on 2^20 draws each,
    p > 0.001)."""
    ref = np.random.default_rng(7).standard_normal(z[:, :, 0].size)
    for d in range(3):
        assert stats.ks_2samp(z[:, :, d].ravel(), ref).pvalue > 1e-3


def _corr_bound(n: int) -> float:
    return 5.0 / math.sqrt(n)  # 5 standard errors of a correlation of independent samples


def test_independence(z):
    """Correlations of the draws and of their squares (the Box-Muller pair shares a radius)
    within 5 standard errors of 0: between the three draws of a sample, between neighbouring
    motors (k, k + 1) and between consecutive samples (j, j + 1) of a motor."""
    pairs = []
    for a in range(3):
        for b in range(a + 1, 3):
            pairs.append((z[:, :, a], z[:, :, b]))
    for d in range(3):
        pairs.append((z[:, :-1, d], z[:, 1:, d]))  # neighbouring motors
        pairs.append((z[:-1, :, d], z[1:, :, d]))  # consecutive samples
    for x, y in pairs:
        for f in (lambda v: v, np.square):
            r = np.corrcoef(f(x).ravel(), f(y).ravel())[0, 1]
            assert abs(r) < _corr_bound(x.size)


def test_seeds_give_independent_streams():
    """Seeds 0, 1 and 2^32 (the key's high word) give uncorrelated streams; each stream is
    reproducible."""
    motors, samples = np.meshgrid(np.arange(16), np.arange(4096))
    a, b, c = (noise.normals(s, motors, samples).ravel() for s in (0, 1, 2**32))
    for x, y in ((a, b), (a, c), (b, c)):
        assert abs(np.corrcoef(x, y)[0, 1]) < _corr_bound(x.size)
    assert np.array_equal(a, noise.normals(0, motors, samples).ravel())


def test_bad_seed():
    with pytest.raises(ValueError, match="2\\^64"):
        noise.key(-1)
    with pytest.raises(ValueError, match="2\\^64"):
        noise.key(2**64)
