"""Angle of a vector by CORDIC (vectoring mode), integers only; C twin ``fw_cordic.c``.

``atan2(y, x)`` returns the binary angle (uint32, 2^32 = one turn) of the vector (x, y): the
inputs (saturated to int32) are moved to the right half-plane (adding half a turn when x < 0),
scaled by 2^24 into int64 and rotated towards the x axis by ± atan(2^-i), i = 0 .. ITERATIONS-1,
each step's angle taken from ``ATAN_TABLE`` (the same literal integers in the C). Error against
the exact angle below 2^-24 of a turn (3.7e-7 rad) for inputs of magnitude 2^10 and more.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import sat32, wrap_u32

ITERATIONS = 24
PRESCALE = 24  # bits the int32 inputs are shifted up (|x| < 2^55: no int64 overflow)


def atan_table() -> np.ndarray:
    """ATAN_TABLE: floor(atan(2^-i) 2^32 / (2 pi) + 0.5) for i < ITERATIONS, int64."""
    return np.array(
        [
            math.floor(math.atan(2.0**-i) * 2.0**32 / (2.0 * math.pi) + 0.5)
            for i in range(ITERATIONS)
        ],
        dtype=np.int64,
    )


ATAN_TABLE = atan_table()

_jit = numba.njit(cache=True, nogil=True)


@_jit
def atan2(y, x) -> np.int64:
    """Binary angle of (x, y) (any integers, saturated to int32); 0 for (0, 0)."""
    x = sat32(x)
    y = sat32(y)
    if x == 0 and y == 0:
        return np.int64(0)
    z = np.int64(0)
    if x < 0:
        x, y = -x, -y
        z = np.int64(1) << np.int64(31)
    x = x << np.int64(PRESCALE)
    y = y << np.int64(PRESCALE)
    for i in range(ITERATIONS):
        sh = np.int64(i)
        # the rotation's direction d = +1 if y > 0 else -1, branch-free (|y| < 2^56: -y fits)
        d = -(((-y) >> np.int64(63)) | np.int64(1))
        x, y = x + d * (y >> sh), y - d * (x >> sh)
        z += d * ATAN_TABLE[i]
    return wrap_u32(z)
