"""HFI / back-EMF handover: the blend weight of the EMF angle, from the speed estimate and the
current with hysteresis; C twin ``fw_handover.c``.

r(w) ramps from 0 at w = w_lo to 32768 (Q15 one) at w_hi, w = |ŵ| − min(k_iw |i_q|, w_rise_max)
(floored at 0): the band rises with the load by the speed from which the back-EMF observer can
be trusted. That observer integrates v − R̂_s i; a model error ΔR_s puts the voltage ΔR_s i into
it, which turns its flux estimate by about ΔR_s |i| / (ω_e ψ_f) rad. Handing over only where
that stays below ε for the error ρ = ΔR_s / R̂_s the drive allows for (CtrlPars.emf_r_err;
copper's resistance rises 39 % per 100 K) needs ω_e ψ_f ≥ ρ R̂_s |i| / ε, so k_iw = ρ R̂_s /
(ε ψ_f) (ctrl_pars.EMF_ANGLE_TOL_DEG = ε). The rise stops where the carrier would no longer fit
in the voltage: the band's top w_hi + w_rise_max is a back-EMF of CtrlPars.emf_v_max (12 V,
0.43 V_dc/√3 at 48 V), above which the EMF angle steers at any current (without this cap Table
1 stayed in HFI under half load and reached 959 of 1,060 rpm; with it 1,069).
Measured on the campaign's first 128 cases per preset (seed 0, all error sources: R_s ±30 %,
L ±20 %, ψ_f ±10 %, noise, sag; the V_dc sensor on), cases with a true lock loss, emf_r_err
0 -> 0.3: table1 91 -> 41, lowR 50 -> 41, saturated 106 -> 54, ipm48 23 -> 20, hub48 40 -> 26;
runaways 59 -> 56, 16 -> 14, 64 -> 48, 17 -> 20, 1 -> 6. The price: a loaded drive stays in
HFI to higher speeds, where the speed loop is slower, so without model errors, noise and sag
table1's load-step runaways rise 27 -> 51 and saturated's 24 -> 38.
The weight follows r with a play
of w_hyst (a backlash): ``weight = clamp(weight, r(|ŵ|), r(|ŵ| + w_hyst))``, so it rises with
r on the way up and falls with r shifted down by w_hyst on the way down, and a speed that
dithers by less than w_hyst does not move it; it moves by at most ``slew`` per call (the
carrier fades over a time, not in one step, and a spike of the speed estimate cannot hand the
angle to an EMF observer that has only just been released). The controller scales the carrier
by (1 − weight), so V_h is 0 at weight one (the EMF region), and blends the errors,
e = e_HFI (1 − weight) + weight e_EMF (Q15 weight; fade_hfi 0: e = e_HFI + weight e_EMF).
The demodulator normalizes by the policy's V_h, so the smaller carrier already scales the
HF signal in e_HFI by (1 − weight), but not the demodulator's noise, which stays that of the
full carrier: without the second factor that noise steers the estimate with full weight while
the signal that holds it fades. Measured on the campaign (500 cases per preset: table1, lowR,
saturated, ipm48, hub48, all error sources; docs/results/campaign/), fade_hfi 0 -> 1:
undetected lock losses 119 -> 51, cases with a true lock loss 375 -> 322, runaways 521 -> 517.
The HFI term's loop gain is then (1 − weight)², the whole observer's (1 − weight)² + weight
(0.75 at weight 1/2). Disabled: weight 0.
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
        ("k_iw", np.int32),  # the band's rise per |i_q|: BAPT per Q10 A, Q16 (>= 0)
        ("w_rise_max", np.int32),  # the largest rise, BAPT (>= 0)
        ("fade_hfi", np.int32),  # 1: the blend's HFI term is e_HFI (1 - weight); 0: e_HFI
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(c) -> np.int64:
    """status.ERR_HANDOVER if an enabled cfg is out of range, else status.OK."""
    if c.enabled != 0 and (c.w_lo <= 0 or c.k_ramp <= 0 or c.w_hyst < 0 or c.slew <= 0):
        return np.int64(ERR_HANDOVER)
    if c.k_iw < 0 or c.w_rise_max < 0:
        return np.int64(ERR_HANDOVER)
    if c.enabled != 0 and c.enabled != 1:
        return np.int64(ERR_HANDOVER)
    if c.fade_hfi != 0 and c.fade_hfi != 1:
        return np.int64(ERR_HANDOVER)
    return np.int64(OK)


@_jit
def ramp(c, w_abs) -> np.int64:
    """r(w_abs) in [0, ONE] for a speed magnitude w_abs (BAPT)."""
    r = rshift_round((np.int64(w_abs) - np.int64(c.w_lo)) * np.int64(c.k_ramp), 16)
    return min(max(r, np.int64(0)), np.int64(ONE))


@_jit
def weight(c, w_old, w_hat, i_q) -> np.int64:
    """The new weight (Q15, 0..ONE) from the old one, the speed estimate w_hat (BAPT) and the
    q current i_q (Q10 A, the slow task's block mean)."""
    if c.enabled == 0:
        return np.int64(0)
    rise = min(rshift_round(abs(np.int64(i_q)) * np.int64(c.k_iw), 16), np.int64(c.w_rise_max))
    w_abs = max(abs(np.int64(w_hat)) - rise, np.int64(0))
    lo = ramp(c, w_abs)
    hi = ramp(c, w_abs + np.int64(c.w_hyst))
    w = min(max(np.int64(w_old), lo), hi)
    slew = np.int64(c.slew)
    return min(max(w, np.int64(w_old) - slew), np.int64(w_old) + slew)
