"""Clarke, Park and inverse Park in fixed point; C twin ``fw_transforms.c``.

Amplitude-invariant Clarke (as the plant). Inputs and outputs share one format (Q10 A or
Q10 V); angles are uint32 binary angles; sin/cos from qmath (Q15). All results rounded with
rshift_round and saturated to int32.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import cos_q15, rshift_round, sat32, sin_q15

K_THIRD = 10923  # 1/3 in Q15
K_INV_SQRT3 = 18919  # 1/sqrt(3) in Q15
K_SQRT3_2 = 28378  # sqrt(3)/2 in Q15

_jit = numba.njit(cache=True, nogil=True)


@_jit
def clarke(a, b, c):
    """Phase quantities (a, b, c) -> (alpha, beta): alpha = (2a - b - c)/3, beta = (b - c)/sqrt3."""
    al = rshift_round((np.int64(2) * a - b - c) * np.int64(K_THIRD), 15)
    be = rshift_round((np.int64(b) - c) * np.int64(K_INV_SQRT3), 15)
    return sat32(al), sat32(be)


@_jit
def park(al, be, angle):
    """Stationary (alpha, beta) -> rotating (d, q) at the binary angle: d = al c + be s,
    q = -al s + be c."""
    s = sin_q15(angle)
    c = cos_q15(angle)
    d = rshift_round(np.int64(al) * c + np.int64(be) * s, 15)
    q = rshift_round(np.int64(be) * c - np.int64(al) * s, 15)
    return sat32(d), sat32(q)


@_jit
def inv_park(d, q, angle):
    """Rotating (d, q) -> stationary (alpha, beta) at the binary angle."""
    s = sin_q15(angle)
    c = cos_q15(angle)
    al = rshift_round(np.int64(d) * c - np.int64(q) * s, 15)
    be = rshift_round(np.int64(d) * s + np.int64(q) * c, 15)
    return sat32(al), sat32(be)
