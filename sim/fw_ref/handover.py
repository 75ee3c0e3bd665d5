"""HFI / back-EMF handover: the blend weight of the EMF angle, from the speed estimate with
hysteresis; C twin ``fw_handover.c``.

r(w) ramps from 0 at |ŵ| = w_lo to 32768 (Q15 one) at w_hi; the weight follows r with a play
of w_hyst (a backlash): ``weight = clamp(weight, r(|ŵ|), r(|ŵ| + w_hyst))``, so it rises with
r on the way up and falls with r shifted down by w_hyst on the way down, and a speed that
dithers by less than w_hyst does not move it; it moves by at most ``slew`` per call (the
carrier fades over a time, not in one step, and a spike of the speed estimate cannot hand the
angle to an EMF observer that has only just been released). The controller blends the errors,
e = e_HFI + weight e_EMF / 32768, and scales the carrier by (1 − weight): V_h is 0 at weight
one (the EMF region) and the HFI term, normalized by the policy's V_h, fades with the carrier
(the physics of the smaller carrier does the (1 − weight) of the blend). Disabled: weight 0.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round
from pirlhfi.sim.fw_ref.status import ERR_HANDOVER, OK

ONE = 1 << 15  # weight of the EMF angle alone

handover_cfg_t = np.dtype(
    [
        ("enabled", np.int32),  # 1: blend above w_lo; 0: HFI alone (weight 0)
        ("w_lo", np.int32),  # |w_hat| where the ramp starts, BAPT
        ("k_ramp", np.int32),  # 2^15 / (w_hi − w_lo), Q16 per BAPT
        ("w_hyst", np.int32),  # play of the weight, BAPT (>= 0)
        ("slew", np.int32),  # largest change of the weight per call (slow task), Q15 (> 0)
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(c) -> np.int64:
    """status.ERR_HANDOVER if an enabled cfg is out of range, else status.OK."""
    if c.enabled != 0 and (c.w_lo <= 0 or c.k_ramp <= 0 or c.w_hyst < 0 or c.slew <= 0):
        return np.int64(ERR_HANDOVER)
    if c.enabled != 0 and c.enabled != 1:
        return np.int64(ERR_HANDOVER)
    return np.int64(OK)


@_jit
def ramp(c, w_abs) -> np.int64:
    """r(w_abs) in [0, ONE] for a speed magnitude w_abs (BAPT)."""
    r = rshift_round((np.int64(w_abs) - np.int64(c.w_lo)) * np.int64(c.k_ramp), 16)
    return min(max(r, np.int64(0)), np.int64(ONE))


@_jit
def weight(c, w_old, w_hat) -> np.int64:
    """The new weight (Q15, 0..ONE) from the old one and the speed estimate w_hat (BAPT)."""
    if c.enabled == 0:
        return np.int64(0)
    w_abs = abs(np.int64(w_hat))
    lo = ramp(c, w_abs)
    hi = ramp(c, w_abs + np.int64(c.w_hyst))
    w = min(max(np.int64(w_old), lo), hi)
    slew = np.int64(c.slew)
    return min(max(w, np.int64(w_old) - slew), np.int64(w_old) + slew)
