"""HFI demodulator: heterodyne, low-pass, normalize by V_h; C twin ``fw_demod.c``.

Input: the band-passed estimated-frame q current i_qh (Q10 A) and the carrier phase of the
tick. The reference sin(phase + phase_off) is in phase with the HF current the carrier
produces at the sampling instant (phase_off corrects the computation delay, the zero-order
hold, the R-L lag and the sensor IIR; ctrl_pars computes it). Then
    y += rshift_round(i_qh * sin_q15(phase + phase_off) - y, lpf_shift)    (Q25 A)
is the mean of i_qh * sin, which is V_h |H| sin(2 theta_err) / 4 for the carrier transfer |H|
(A/V), and the normalized error
    e = sat16(rshift_round(y * gain, 16)),  gain = k_norm scale / V_h   (set every 1 ms)
is sin(2 theta_err) / 2 ~ theta_err in Q15 rad, whatever V_h. k_norm is the model's (nominal
L_d, L_q); scale (Q16, 1 until the start-up pulses end) corrects it by the saliency the pulses
measured (startup.py, HF loop gain).
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import div_trunc, rshift_round, sat16, sat32, sin_q15
from pirlhfi.sim.fw_ref.status import ERR_DEMOD, OK

demod_cfg_t = np.dtype(
    [
        ("k_norm", np.int64),  # 2^17 / |H| with |H| in A/V (so gain = k_norm / V_h[Q10 V]), Q0
        ("phase_off", np.uint32),  # reference phase advance, binary angle of the carrier
        ("lpf_shift", np.int32),  # first-order low-pass: coefficient 2^-lpf_shift per tick
    ],
    align=True,
)

demod_state_t = np.dtype(
    [
        ("y", np.int64),  # low-passed i_qh * sin(ref), Q25 A
        ("scale", np.int32),  # factor on k_norm, Q16 (2^16 after init; start-up's hfi_gain)
        ("gain", np.int32),  # k_norm scale / V_h, Q16 (Q15 rad per Q25 A)
        ("e", np.int32),  # normalized angle error ~ theta - theta_hat, Q15 rad
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Zero the filter; return status.ERR_DEMOD if lpf_shift is outside 1..15 or k_norm <= 0,
    else status.OK."""
    s.y = 0
    s.scale = 1 << 16
    s.gain = 0
    s.e = 0
    if c.lpf_shift < 1 or c.lpf_shift > 15 or c.k_norm <= 0:
        return np.int64(ERR_DEMOD)
    return np.int64(OK)


@_jit
def set_vh(s, c, v_h) -> None:
    """Update the normalization for the carrier amplitude v_h (Q10 V, > 0): gain =
    (k_norm / v_h) scale / 2^16 (the quotient truncated and saturated to int32, the product
    rounded; scale 2^16: k_norm / v_h exactly)."""
    q = sat32(div_trunc(c.k_norm, max(np.int64(v_h), np.int64(1))))
    s.gain = sat32(rshift_round(q * np.int64(s.scale), 16))


@_jit
def step(s, c, i_qh, phase) -> np.int64:
    """Demodulate one sample; returns (and stores) the normalized error in Q15 rad."""
    ref = sin_q15(np.int64(phase) + np.int64(c.phase_off))
    x = np.int64(i_qh) * ref
    s.y = s.y + rshift_round(x - s.y, c.lpf_shift)
    e = sat16(rshift_round(s.y * np.int64(s.gain), 16))
    s.e = e
    return e
