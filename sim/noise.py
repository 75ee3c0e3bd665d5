"""Counter-based Gaussian noise: Philox4x32-10 and Box-Muller in numba, the same bits in scalar
and in vectorized (SIMD) code.

Sample j of motor k of a plant seeded with ``seed`` is a pure function of (seed, k, j):
``normals3(key_lo, key_hi, k, j)`` runs the Philox4x32-10 block cipher (Salmon, Moraes, Dror,
Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC'11; the generator of numpy's, JAX's and
cuRAND's Philox families) on the counter (j_lo, j_hi, k_lo, k_hi) with the key (seed_lo,
seed_hi): four independent 32-bit words, turned by Box-Muller into three standard normals. No
generator state exists besides the counter j, so a plant keeps one sample count per motor and
any motor, tick or batch size can be drawn in any order (tiles, threads) with the same result.

Box-Muller: u = (2 m + 1) 2^-33 in (0, 1) from a word m, an angle 2π m' 2^-32 from a word m';
``z0, z1 = r cos, r sin`` with r = sqrt(−2 ln u) from words 0, 1, ``z2 = r' cos`` from words
2, 3. ln and sin/cos are computed here from +, −, ×, ÷, sqrt and integer bit operations only
(|error| < 1e-15 against numpy's log/sin/cos, tests/test_noise.py): libm calls are neither
vectorized by numba without Intel SVML nor guaranteed to round as a vector library would, and a
motor's noise must not depend on whether its loop iteration ran in a SIMD lane. Largest |z|:
sqrt(−2 ln 2^-33) = 6.76 (a draw beyond 6.76 σ has probability 1.4e-11).

Statistics (tests/test_noise.py): moments, normality against the exact normal CDF
(Kolmogorov-Smirnov) and against numpy's normals (two-sample KS), independence of the three
draws, of neighbouring motors and of consecutive ticks (correlations), and the Random123
known-answer vectors of the cipher.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

_MASK32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_M0 = np.uint64(0xD2511F53)  # Philox4x32 multipliers and Weyl key increments (Random123)
_M1 = np.uint64(0xCD9E8D57)
_W0 = np.uint64(0x9E3779B9)
_W1 = np.uint64(0xBB67AE85)

_LN2 = math.log(2.0)
_SQRT2 = math.sqrt(2.0)
_HALF_PI_2_30 = 0.5 * math.pi / 2.0**30  # rad per unit of the 30 low angle bits
# Taylor coefficients (-1)^n / (2n+1)! of sin t / t and (-1)^n / (2n)! of cos t
_S1, _S2, _S3, _S4, _S5, _S6 = (-1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800,
                                1.0 / 6227020800)  # fmt: skip
_C1, _C2, _C3, _C4, _C5, _C6, _C7 = (-0.5, 1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800,
                                     1.0 / 479001600, -1.0 / 87178291200)  # fmt: skip


def key(seed: int) -> tuple[int, int]:
    """The Philox key (low, high 32-bit words) of a seed in [0, 2^64)."""
    seed = int(seed)
    if not 0 <= seed < 1 << 64:
        raise ValueError(f"noise seed must be in [0, 2^64), got {seed}")
    return seed & 0xFFFFFFFF, seed >> 32


@_jit
def _round(c0, c1, c2, c3, k0, k1):
    """One Philox4x32 round: two 32x32 -> 64-bit products, the halves mixed with the key."""
    p0 = _M0 * c0
    p1 = _M1 * c2
    return (p1 >> _S32) ^ c1 ^ k0, p1 & _MASK32, (p0 >> _S32) ^ c3 ^ k1, p0 & _MASK32


@_jit
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 of the counter words (c0..c3) under the key (k0, k1): four uint32 words
    (held in uint64, all < 2^32). The ten rounds are written out (so the caller's motor loop
    stays innermost and vectorizes); round r uses the key + r (W0, W1)."""
    c0, c1, c2, c3 = np.uint64(c0), np.uint64(c1), np.uint64(c2), np.uint64(c3)
    k0, k1 = np.uint64(k0), np.uint64(k1)
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    c0, c1, c2, c3 = _round(c0, c1, c2, c3, k0, k1)
    k0, k1 = (k0 + _W0) & _MASK32, (k1 + _W1) & _MASK32
    return _round(c0, c1, c2, c3, k0, k1)


@_jit
def _exponent(v):
    """floor(log2 v) of an integer 1 <= v < 2^33 (uint64), by a branch-free binary search."""
    one = np.uint64(1)
    e = np.uint64(32) if v >= (one << np.uint64(32)) else np.uint64(0)
    t = v >> e
    b = np.uint64(16) if t >= (one << np.uint64(16)) else np.uint64(0)
    t, e = t >> b, e + b
    b = np.uint64(8) if t >= (one << np.uint64(8)) else np.uint64(0)
    t, e = t >> b, e + b
    b = np.uint64(4) if t >= (one << np.uint64(4)) else np.uint64(0)
    t, e = t >> b, e + b
    b = np.uint64(2) if t >= (one << np.uint64(2)) else np.uint64(0)
    t, e = t >> b, e + b
    b = np.uint64(1) if t >= (one << np.uint64(1)) else np.uint64(0)
    return e + b


@_jit
def neg2_log_open(m):
    """−2 ln u of u = (2 m + 1) 2^-33 in (0, 1), for a word 0 <= m < 2^32: u = 2^(e − 33) x
    with the exponent e from the integer and x in [√½, √2), ln x = 2 atanh s,
    s = (x − 1)/(x + 1), |s| <= 0.172, to s^17 (truncation < 4e-16)."""
    v = np.uint64(m) * np.uint64(2) + np.uint64(1)  # odd, in [1, 2^33)
    e = _exponent(v)
    x = np.float64(v << (np.uint64(33) - e)) * 2.0**-33  # v / 2^e in [1, 2), exact
    big = x > _SQRT2
    x = 0.5 * x if big else x
    ef = np.float64(e) + (1.0 if big else 0.0)
    s = (x - 1.0) / (x + 1.0)
    s2 = s * s
    p = 1.0 / 17
    p = p * s2 + 1.0 / 15
    p = p * s2 + 1.0 / 13
    p = p * s2 + 1.0 / 11
    p = p * s2 + 1.0 / 9
    p = p * s2 + 1.0 / 7
    p = p * s2 + 1.0 / 5
    p = p * s2 + 1.0 / 3
    p = p * s2 + 1.0
    return -2.0 * ((ef - 33.0) * _LN2 + 2.0 * s * p)


@_jit
def sincos_turn(m):
    """(sin, cos) of the angle 2π m 2^-32 for a word 0 <= m < 2^32: the quadrant from the top
    two bits of m + 2^29, the remainder t in [−π/4, π/4) by Taylor series to t^13 / t^14
    (truncation < 2e-14)."""
    a = (np.uint64(m) + np.uint64(1 << 29)) & _MASK32
    q = a >> np.uint64(30)
    f = np.float64(np.int64(a & np.uint64((1 << 30) - 1)) - np.int64(1 << 29))
    t = f * _HALF_PI_2_30
    t2 = t * t
    sp = _S6
    sp = sp * t2 + _S5
    sp = sp * t2 + _S4
    sp = sp * t2 + _S3
    sp = sp * t2 + _S2
    sp = sp * t2 + _S1
    s = t + t * (sp * t2)
    c = _C7
    c = c * t2 + _C6
    c = c * t2 + _C5
    c = c * t2 + _C4
    c = c * t2 + _C3
    c = c * t2 + _C2
    c = c * t2 + _C1
    c = 1.0 + c * t2
    odd = (q & np.uint64(1)) == np.uint64(1)
    s1 = c if odd else s
    c1 = -s if odd else c
    neg = q >= np.uint64(2)
    return (-s1 if neg else s1), (-c1 if neg else c1)


@_jit
def normals4(k0, k1, motor, j):
    """Four independent standard normals: sample j (uint64) of motor index ``motor`` under the
    key (k0, k1) (see the module docstring): Box-Muller's two outputs of words 0, 1 and of
    words 2, 3."""
    j = np.uint64(j)
    mo = np.uint64(motor)
    w0, w1, w2, w3 = philox4x32(j & _MASK32, j >> _S32, mo & _MASK32, mo >> _S32, k0, k1)
    r = math.sqrt(neg2_log_open(w0))
    s, c = sincos_turn(w1)
    r2 = math.sqrt(neg2_log_open(w2))
    s2, c2 = sincos_turn(w3)
    return r * c, r * s, r2 * c2, r2 * s2


@_jit
def normals3(k0, k1, motor, j):
    """normals4's first three (the fourth unused): three independent standard normals."""
    z0, z1, z2, _z3 = normals4(k0, k1, motor, j)
    return z0, z1, z2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def draw(k0, k1, motors, samples, out):
    """out[:, i] = normals3(k0, k1, motors[i], samples[i]) for every i (float64 (3, m): rows,
    which vectorize, as in the plant)."""
    for i in range(motors.shape[0]):
        z0, z1, z2 = normals3(k0, k1, motors[i], samples[i])
        out[0, i] = z0
        out[1, i] = z1
        out[2, i] = z2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def words(c, k, out):
    """Philox4x32-10 of each counter row c[i] (uint64 (m, 4)) under key k (uint64 (2,)) into
    out[i] (uint64 (m, 4)): the raw cipher, for the known-answer tests."""
    for i in range(c.shape[0]):
        w = philox4x32(c[i, 0], c[i, 1], c[i, 2], c[i, 3], k[0], k[1])
        for j in range(4):
            out[i, j] = w[j]


def normals(seed: int, motors, samples) -> np.ndarray:
    """Standard normals (m, 3) of motor indices ``motors`` at sample counts ``samples`` (equal
    length integer arrays, or broadcastable) for a plant seeded with ``seed``."""
    mo, sa = np.broadcast_arrays(np.asarray(motors, np.uint64), np.asarray(samples, np.uint64))
    mo, sa = np.ascontiguousarray(mo.ravel()), np.ascontiguousarray(sa.ravel())
    out = np.empty((3, mo.size))
    k0, k1 = key(seed)
    draw(np.uint64(k0), np.uint64(k1), mo, sa, out)
    return out.T
