"""Angle/speed/load tracking observer (type-2 PLL with torque feed-forward); C twin
``fw_observer.c``.

Continuous form (electrical angle theta, speed w, load torque T_L; e ~ theta - theta_hat):
    theta_hat' = w_hat + k_theta e
    w_hat'     = (n_p / J) (T_e_hat - T_L_hat) + k_w e
    T_L_hat'   = -k_tl e
Error poles at (s + alpha)^3 with k_theta = 3 alpha, k_w = 3 alpha^2, k_tl = J alpha^3 / n_p.
The load-torque state is the load observer a sensorless drive needs (no load sensor); with
J -> the acceleration feed-forward from T_e_hat keeps the angle error small during speed
changes. Discretized with forward Euler at T_s; gains precomputed in cfg:
- theta (uint32 binary angle) += w + rshift_round(k_theta * e, 15)
- w_acc (int64, BAPT Q16) += k_w * e + k_acc * (T_e_hat - T_L_hat);  w = w_acc >> 16 (rounded)
- tl_acc (int64, Q26 N·m) -= k_tl * e;  T_L_hat = tl_acc >> 16 (rounded, Q10 N·m)
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import clamp, rshift_round, sat32, wrap_u32
from pirlhfi.sim.fw_ref.status import ERR_OBSERVER, OK

observer_cfg_t = np.dtype(
    [
        ("k_theta", np.int32),  # k_theta T_s in binary angle per rad of error, applied >> 15
        ("k_w", np.int32),  # k_w T_s^2 2^32/(2 pi) 2^16 / 2^15: BAPT Q16 per Q15 rad
        ("k_acc", np.int32),  # (n_p/J) T_s^2 2^32/(2 pi) 2^16 / 2^10: BAPT Q16 per Q10 N·m
        ("k_tl", np.int32),  # k_tl T_s 2^26 / 2^15: Q26 N·m per Q15 rad
        ("w_max", np.int32),  # |w_hat| limit, BAPT
        ("tl_max", np.int32),  # |T_L_hat| limit, Q10 N·m
    ],
    align=True,
)

observer_state_t = np.dtype(
    [
        ("w_acc", np.int64),  # speed estimate, BAPT Q16
        ("tl_acc", np.int64),  # load torque estimate, Q26 N·m
        ("theta", np.uint32),  # estimated electrical angle, binary angle
        ("w", np.int32),  # estimated electrical speed, BAPT
        ("tl", np.int32),  # estimated load torque, Q10 N·m
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """theta_hat = 0, w_hat = 0, T_L_hat = 0; return status.ERR_OBSERVER if a gain is
    negative or a limit <= 0, else status.OK."""
    s.w_acc = 0
    s.tl_acc = 0
    s.theta = 0
    s.w = 0
    s.tl = 0
    if c.k_theta < 0 or c.k_w < 0 or c.k_acc < 0 or c.k_tl < 0:
        return np.int64(ERR_OBSERVER)
    if c.w_max <= 0 or c.tl_max <= 0:
        return np.int64(ERR_OBSERVER)
    return np.int64(OK)


@_jit
def step(s, c, e, te_hat) -> None:
    """Advance one tick with angle error e (Q15 rad) and torque estimate te_hat (Q10 N·m)."""
    e = np.int64(e)
    s.theta = wrap_u32(
        np.int64(s.theta) + np.int64(s.w) + rshift_round(np.int64(c.k_theta) * e, 15)
    )
    acc = np.int64(c.k_acc) * (np.int64(te_hat) - np.int64(s.tl))
    w_lim = np.int64(c.w_max) << np.int64(16)
    s.w_acc = clamp(s.w_acc + np.int64(c.k_w) * e + acc, w_lim)
    s.w = sat32(rshift_round(s.w_acc, 16))
    tl_lim = np.int64(c.tl_max) << np.int64(16)
    s.tl_acc = clamp(s.tl_acc - np.int64(c.k_tl) * e, tl_lim)
    s.tl = sat32(rshift_round(s.tl_acc, 16))
