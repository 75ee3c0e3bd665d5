"""Band-pass biquad at the carrier frequency; C twin ``fw_bpf.c``.

RBJ constant-peak band-pass: unity gain and zero phase at f_h, zero gain at DC and Nyquist.
y[k] = (b0 x[k] + b2 x[k-2] - a1 y[k-1] - a2 y[k-2]), with b1 = 0 and b2 = -b0.
Its complement x - y is a notch at f_h: that is how the carrier is kept out of the current PI.
x in Q10 A; y kept in Q16 A (6 guard bits against requantization noise); coefficients Q28.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round, sat32
from pirlhfi.sim.fw_ref.status import ERR_BPF, OK

Q_COEF = 28  # biquad coefficients
Y_GUARD = 6  # extra fractional bits of the output state

bpf_cfg_t = np.dtype(
    [
        ("b0", np.int32),  # Q28
        ("a1", np.int32),  # Q28 (negative for f_h < f_s/4)
        ("a2", np.int32),  # Q28
    ],
    align=True,
)

bpf_state_t = np.dtype(
    [
        ("x1", np.int32),  # x[k-1], Q10 A
        ("x2", np.int32),  # x[k-2], Q10 A
        ("y1", np.int32),  # y[k-1], Q16 A
        ("y2", np.int32),  # y[k-2], Q16 A
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


def coefficients(f0: float, q: float, T_s: float) -> tuple[int, int, int]:
    """(b0, a1, a2) in Q28 for centre f0 (Hz), quality factor q = f0 / bandwidth, period T_s."""
    w0 = 2.0 * np.pi * f0 * T_s
    alpha = np.sin(w0) / (2.0 * q)
    a0 = 1.0 + alpha
    one = float(1 << Q_COEF)
    return (
        int(np.floor(alpha / a0 * one + 0.5)),
        int(np.floor(-2.0 * np.cos(w0) / a0 * one + 0.5)),
        int(np.floor((1.0 - alpha) / a0 * one + 0.5)),
    )


@_jit
def init(s, c) -> np.int64:
    """Zero the delay line; return status.OK, or status.ERR_BPF if the poles are not inside
    the unit circle."""
    s.x1 = 0
    s.x2 = 0
    s.y1 = 0
    s.y2 = 0
    one = np.int64(1) << np.int64(Q_COEF)
    a2 = np.int64(c.a2)
    if a2 >= one or a2 <= -one or abs(np.int64(c.a1)) >= one + a2:
        return np.int64(ERR_BPF)
    return np.int64(OK)


@_jit
def step(s, c, x) -> np.int64:
    """Filter one sample x (Q10 A); returns the band-passed sample in Q10 A."""
    xg = np.int64(x) << np.int64(Y_GUARD)
    x2g = np.int64(s.x2) << np.int64(Y_GUARD)
    acc = np.int64(c.b0) * (xg - x2g)
    acc -= np.int64(c.a1) * np.int64(s.y1)
    acc -= np.int64(c.a2) * np.int64(s.y2)
    y = sat32(rshift_round(acc, Q_COEF))
    s.x2 = s.x1
    s.x1 = sat32(x)
    s.y2 = s.y1
    s.y1 = y
    return rshift_round(y, Y_GUARD)
