"""PI controller with a clamped integrator (anti-windup); C twin ``fw_pi.c``.

out = sat(rshift_round(kp * err, kp_shift) + (integ >> ki_shift), out_min, out_max), then
integ += ki * err, clamped to [out_min, out_max] << ki_shift (the integrator alone can never
ask for more than the output range). Units: out in the output format (e.g. Q10 V), err in the
input format (e.g. Q10 A); kp and ki are integer gains with their shifts in cfg.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round, sat32
from pirlhfi.sim.fw_ref.status import ERR_PI, OK

pi_cfg_t = np.dtype(
    [
        ("kp", np.int32),  # proportional gain: output LSB per input LSB, Q(kp_shift)
        ("ki", np.int32),  # integral gain per call: output LSB per input LSB, Q(ki_shift)
        ("kp_shift", np.int32),  # fractional bits of kp (0..31)
        ("ki_shift", np.int32),  # fractional bits of ki and of the integrator (0..31)
        ("out_min", np.int32),  # output lower limit, output format
        ("out_max", np.int32),  # output upper limit, output format
    ],
    align=True,
)

pi_state_t = np.dtype(
    [
        ("integ", np.int64),  # integrator, output format Q(ki_shift)
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Zero the integrator; return status.OK, or status.ERR_PI if the cfg is invalid (shifts,
    limits)."""
    s.integ = 0
    if c.kp_shift < 0 or c.kp_shift > 31 or c.ki_shift < 0 or c.ki_shift > 31:
        return np.int64(ERR_PI)
    if c.out_min > c.out_max:
        return np.int64(ERR_PI)
    return np.int64(OK)


@_jit
def step(s, c, err) -> np.int64:
    """One PI update with input err (int32 range); returns the output saturated to
    [out_min, out_max] (int32)."""
    return step_lim(s, c, err, c.out_min, c.out_max)


@_jit
def step_lim(s, c, err, lo, hi) -> np.int64:
    """As step() with the limits [lo, hi] of this call (lo <= hi) instead of the cfg's: for a
    limit that moves, e.g. the voltage left after the decoupling terms."""
    e = sat32(err)
    p = rshift_round(e * np.int64(c.kp), c.kp_shift)
    out = p + (s.integ >> np.int64(c.ki_shift))
    lo = np.int64(lo)
    hi = np.int64(hi)
    if out > hi:
        out = hi
    if out < lo:
        out = lo
    integ = s.integ + e * np.int64(c.ki)
    ilo = lo << np.int64(c.ki_shift)
    ihi = hi << np.int64(c.ki_shift)
    if integ > ihi:
        integ = ihi
    if integ < ilo:
        integ = ilo
    s.integ = integ
    return out
