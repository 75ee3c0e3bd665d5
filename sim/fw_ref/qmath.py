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
def mul_q(a: int, b: int, n: int) -> np.int64:
    """Product of two int32 values in Qa and Qb, rounded to Q(a+b-n) and saturated to int32."""
    return sat32(rshift_round(np.int64(a) * np.int64(b), n))


@_jit
def add_sat32(a: int, b: int) -> np.int64:
    """Saturating int32 addition."""
    return sat32(np.int64(a) + np.int64(b))


@_jit
def sub_sat32(a: int, b: int) -> np.int64:
    """Saturating int32 subtraction."""
    return sat32(np.int64(a) - np.int64(b))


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
