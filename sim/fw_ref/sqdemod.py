"""Square-wave injection and its demodulator; C twin ``fw_sqdemod.c``.

The injection (CtrlPars.injection "square", as VESC's coupled V4/V5 and MESC do it: the
highest frequency the loop allows): +V_h and −V_h on the estimated d axis on alternate ticks
(f_s / 2 = 5 kHz at T_s = 100 µs), ``sign`` the one of this tick. Over one period the
estimated-frame q current steps by s a sin 2θ̃ + b (a = V_h T_s (L_q − L_d) / (2 L_d L_q) for a
small R_s; b the slow part): S. Yoon, S.-K. Sul, "Sensorless control of IPMSM with a simplified
high-frequency square-wave injection", IEEE Trans. Ind. Appl. 50(6), 2014 (squarewave on the
estimated d axis, the q current's difference as the position signal, no filters). The
demodulator takes the second difference of the measured q current (Q10 A), signed by the
voltage that produced the last step: with the computation delay of ``delay`` ticks that is
this tick's sign times ``pol`` (+1 for one tick of delay, −1 for none):

    x = pol sign (i_q[k] − 2 i_q[k−1] + i_q[k−2])       (the slow slope cancels)
    y += rshift_round(x 2^10 − y, lpf_shift)             (Q20 A, the sine path's low-pass)
    e = sat16(rshift_round(y gain, 26)),  gain = k_norm scale / V_h   (set every 1 ms;
    scale as demod.py's: the start-up pulses' correction of the model's saliency)

k_norm makes e = sin(2θ̃)/2 ≈ θ̃ in Q15 rad as the sine demodulator's (ctrl_pars.py computes it
from the zero-order-hold current response at f_s / 2 and the sensor IIR, nominal motor). The
current loop must not see the square wave: in square mode the controller feeds its PIs the
two-tap mean (i[k] + i[k−1]) / 2, which is zero at f_s / 2.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import div_trunc, rshift_round, sat16, sat32
from pirlhfi.sim.fw_ref.status import ERR_SQDEMOD, OK

sqdemod_cfg_t = np.dtype(
    [
        ("k_norm", np.int64),  # 2^29 / (g (h_d − h_q)), h in A/V: gain = k_norm / V_h[Q10 V]
        ("pol", np.int32),  # +1 (one tick of computation delay) or −1 (none)
        ("lpf_shift", np.int32),  # first-order low-pass: coefficient 2^-lpf_shift per tick
    ],
    align=True,
)

sqdemod_state_t = np.dtype(
    [
        ("y", np.int64),  # low-passed signed second difference, Q20 A
        ("scale", np.int32),  # factor on k_norm, Q16 (2^16 after init; start-up's hfi_gain)
        ("gain", np.int32),  # k_norm scale / V_h, Q16 (Q15 rad per Q20 A, >> 26 total)
        ("i1", np.int32),  # i_q of the last tick, Q10 A
        ("i2", np.int32),  # i_q two ticks ago, Q10 A
        ("sign", np.int32),  # +1 or −1: the injection of this tick
        ("e", np.int32),  # normalized angle error ~ theta − theta_hat, Q15 rad
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Zero the filter, sign +1; status.ERR_SQDEMOD if the cfg is out of range."""
    s.y = 0
    s.scale = 1 << 16
    s.gain = 0
    s.i1 = 0
    s.i2 = 0
    s.sign = 1
    s.e = 0
    if c.k_norm <= 0 or (c.pol != 1 and c.pol != -1):
        return np.int64(ERR_SQDEMOD)
    if c.lpf_shift < 1 or c.lpf_shift > 15:
        return np.int64(ERR_SQDEMOD)
    return np.int64(OK)


@_jit
def set_vh(s, c, v_h) -> None:
    """Update the normalization for the injection amplitude v_h (Q10 V, > 0): gain =
    (k_norm / v_h) scale / 2^16 (the quotient truncated and saturated to int32, the product
    rounded; scale 2^16: k_norm / v_h exactly)."""
    q = sat32(div_trunc(c.k_norm, max(np.int64(v_h), np.int64(1))))
    s.gain = sat32(rshift_round(q * np.int64(s.scale), 16))


@_jit
def step(s, c, i_q) -> np.int64:
    """Demodulate with the measured q current (Q10 A, estimated frame) of this tick; returns
    (and stores) the normalized error, Q15 rad. Then the sign flips for the next tick."""
    x = np.int64(c.pol) * np.int64(s.sign) * (np.int64(i_q) - 2 * np.int64(s.i1) + s.i2)
    s.y = s.y + rshift_round((x << np.int64(10)) - s.y, c.lpf_shift)
    e = sat16(rshift_round(s.y * np.int64(s.gain), 26))
    s.e = e
    s.i2 = s.i1
    s.i1 = i_q
    s.sign = -s.sign
    return e
