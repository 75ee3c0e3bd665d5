"""Fixed-point kit, the Python twin of firmware_c/include/fw_qmath.h (same names, no ``fw_``).

Every function is a numba ``njit`` on scalars, so the golden controller can call it per motor
exactly as the C does. Integers are int64 inside (the C uses int64_t intermediates); results
are saturated to the stated width. The one rounding rule of the project is ``rshift_round``:
``(x + (1 << (n - 1))) >> n`` with an arithmetic shift, i.e. round half up (towards +inf).
"""

from __future__ import annotations

import numba
import numpy as np

INT16_MIN = -(1 << 15)
INT16_MAX = (1 << 15) - 1
INT32_MIN = -(1 << 31)
INT32_MAX = (1 << 31) - 1
UINT32_MASK = (1 << 32) - 1

_jit = numba.njit(cache=True, nogil=True)


@_jit
def sat16(x: int) -> np.int64:
    """Saturate an integer to int16 [-32768, 32767]."""
    x = np.int64(x)
    if x > INT16_MAX:
        return np.int64(INT16_MAX)
    if x < INT16_MIN:
        return np.int64(INT16_MIN)
    return x


@_jit
def sat32(x: int) -> np.int64:
    """Saturate an integer to int32 [-2^31, 2^31 - 1]."""
    x = np.int64(x)
    if x > INT32_MAX:
        return np.int64(INT32_MAX)
    if x < INT32_MIN:
        return np.int64(INT32_MIN)
    return x


@_jit
def rshift_round(x: int, n: int) -> np.int64:
    """Shift right by n >= 1 bits, rounding half up: ``(x + 2^(n-1)) >> n``.

    Exact for |x| < 2^62 (no overflow of the int64 sum). n == 0 returns x unchanged.
    """
    x = np.int64(x)
    if n <= 0:
        return x
    return (x + (np.int64(1) << np.int64(n - 1))) >> np.int64(n)


@_jit
def clamp(x: int, lim: int) -> np.int64:
    """Clamp an integer to [-lim, lim] (lim >= 0)."""
    x = np.int64(x)
    lim = np.int64(lim)
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@_jit
def wrap_u32(x: int) -> np.int64:
    """Reduce an integer modulo 2^32 (the uint32 binary angle: 2^32 = one electrical turn)."""
    return np.int64(x) & np.int64(UINT32_MASK)


@_jit
def angle_diff(a: int, b: int) -> np.int64:
    """Signed difference a - b of two uint32 binary angles, as int32 in [-2^31, 2^31)."""
    d = (np.int64(a) - np.int64(b)) & np.int64(UINT32_MASK)
    if d >= np.int64(1) << np.int64(31):
        d -= np.int64(1) << np.int64(32)
    return d


@_jit
def div_trunc(a: int, b: int) -> np.int64:
    """Integer division a / b truncated toward zero, as C99 ``/`` on int64_t (b != 0).

    Python's ``//`` floors; this is the C rule, so both sides agree for negative operands.
    """
    a = np.int64(a)
    b = np.int64(b)
    q = abs(a) // abs(b)
    if (a < 0) != (b < 0):
        return -q
    return q


@_jit
def mul_div_trunc(a: int, b: int, c: int) -> np.int64:
    """trunc(a * b / c) for c > 0: div_trunc of the exact product (C fw_mul_div_trunc, which
    takes one 32-bit division when the product fits int32: the same quotient)."""
    return div_trunc(np.int64(a) * np.int64(b), c)


SIN_TABLE_BITS = 10  # 1024 entries per electrical turn
SIN_TABLE_LEN = 1 << SIN_TABLE_BITS


def sin_table() -> np.ndarray:
    """The sine table, int32 Q15, ``SIN_TABLE_LEN + 1`` entries (the last repeats the first).

    Entry k = floor(32767 * sin(2 pi k / SIN_TABLE_LEN) + 0.5) in float64 arithmetic (the C
    gets these exact integers through a generated header, never recomputes them).
    """
    k = np.arange(SIN_TABLE_LEN + 1, dtype=np.float64)
    vals = np.floor(32767.0 * np.sin(2.0 * np.pi * k / SIN_TABLE_LEN) + 0.5)
    vals[-1] = vals[0]
    return vals.astype(np.int32)


_SIN_TABLE = sin_table()
_FRAC_SHIFT = 32 - SIN_TABLE_BITS  # low angle bits used for interpolation (22)
_FRAC_USE = 16  # interpolation weight resolution: the top 16 of those 22 bits


@_jit
def sin_q15(angle: int) -> np.int64:
    """sin of a uint32 binary angle (2^32 = one turn) in Q15, range [-32767, 32767].

    Table index = angle >> 22; linear interpolation with the next 16 bits as weight w (Q16):
    s = t[i] + rshift_round((t[i+1] - t[i]) * w, 16). Max error vs the exact sine: 2 LSB.
    """
    a = np.int64(angle) & np.int64(UINT32_MASK)
    i = a >> np.int64(_FRAC_SHIFT)
    w = (a >> np.int64(_FRAC_SHIFT - _FRAC_USE)) & np.int64((1 << _FRAC_USE) - 1)
    t0 = np.int64(_SIN_TABLE[i])
    t1 = np.int64(_SIN_TABLE[i + 1])
    return t0 + rshift_round((t1 - t0) * w, _FRAC_USE)


@_jit
def cos_q15(angle: int) -> np.int64:
    """cos of a uint32 binary angle in Q15: sin_q15(angle + 2^30)."""
    return sin_q15(np.int64(angle) + (np.int64(1) << np.int64(30)))


@_jit
def isqrt(x: int) -> np.int64:
    """floor(sqrt(x)) for 0 <= x < 2^62 (0 for x <= 0), bit by bit (31 iterations at most).
    The C runs the same digit loop in 32 bits when x < 2^32 (fw_isqrt32): the same floor."""
    x = np.int64(x)
    if x <= 0:
        return np.int64(0)
    res = np.int64(0)
    bit = np.int64(1) << np.int64(60)
    while bit > x:
        bit >>= np.int64(2)
    while bit != 0:
        if x >= res + bit:
            x -= res + bit
            res = (res >> np.int64(1)) + bit
        else:
            res >>= np.int64(1)
        bit >>= np.int64(2)
    return res
