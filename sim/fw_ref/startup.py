"""Start-up: the rotor angle at standstill, with its N/S polarity, from voltage pulses; C twin
``fw_startup.c``.

Method (saliency for the axis, magnetic saturation for the polarity, from the same pulses): S.
Nakashima, Y. Inagaki, I. Miki, "Sensorless initial rotor position estimation of surface
permanent-magnet synchronous motor", IEEE Trans. Ind. Appl. 36(6), 2000, pp. 1598-1603, and P.
B. Schmidt, M. L. Gasperi, G. Ray, A. H. Wijenayake, "Initial rotor angle detection of a
non-salient pole permanent magnet synchronous machine", IEEE IAS Annual Meeting 1997, pp.
459-463: voltage pulses in several stationary-frame directions; the current a pulse draws is
larger where the incremental inductance is smaller. The response a(γ) over the direction γ is
A0 + A1 cos(γ − θ) + A2 cos 2(γ − θ): the second harmonic (saliency, L_d < L_q) gives the
axis θ mod π, the first (the magnet's saturation: a d current adding to the magnet's flux
sees a smaller L_d, sim/machine.py d_magnetization) tells θ from θ + π. This is the VESC
"six vector" scheme with the polarity decided per direction pair, not by a vote.

Sequence (``step`` once per tick, ``N_DIR`` = 6 directions γ_j = j 60° in the αβ frame, each
``n_sweeps`` times): per direction ``n_on`` ticks of +v_pulse along γ_j, ``n_on`` ticks of
−v_pulse (the current returns to about zero), then ``n_gap`` ticks in which a proportional
current controller v = −k_gap i (k_gap about L_d / (2 T_s): stable with the one-tick delay)
drives what the pair left behind (−(V/R)(1 − e^{−n_on T_s R/L})², 20 % of the peak on Table 1)
towards zero, so it hardly decays into the next pulse's rise. Opposite directions follow each
other (``ORDER``: 0°, 180°, 60°, 240°, 120°, 300°), so a rotor that moves under load has
hardly moved between the two pulses whose difference carries the polarity (B_1 below depends
only on a_j − a_{j+3}); odd sweeps swap each pair (180° first), so what is left of the residue
shortens the first and the second of a pair alike and cancels from the polarity bin. With the
computation delay of ``delay`` ticks the current before the pulse is sampled at tick ``delay``
of the direction, the peak at tick ``n_on + delay``; the pulse's current rise projected on γ_j
(i_peak − i_start) · (cos γ_j, sin γ_j) adds to ``a[j]`` (Q10 A, kept for the log).

Estimate (``estimate``, after the last tick): bins B_k = Σ_j a_j e^{i k γ_j} (Q25 A);
θ_axis = (arg B_2 + axis_off) / 2 (axis_off = half a turn for a machine with L_d > L_q);
p = Re(B_1 e^{−i θ_axis}) (Q25 A). If |p| >= thr Σ_j a_j (thr Q15): θ = θ_axis for p > 0, else
θ_axis + π, and ``result`` = FROM_SATURATION. Otherwise (a machine without measurable
saturation) the candidate nearer the prior estimate is kept, result = INCONCLUSIVE. No
current response at all (Σ a_j <= 0): θ = prior, result = NO_RESPONSE.

HF loop gain (``hfi_gain``, Q16): the same |B_2| measures the motor's saliency. At standstill
a pulse of V for t = n_on T_s along γ raises the current by cos²(γ−θ) g_d + sin²(γ−θ) g_q,
g_x = (V / R_s)(1 − e^{−t R_s / L_x}) ≈ V t / L_x, so |B_2| = 1.5 n_sweeps |g_d − g_q|: the
difference of the two inverse inductances, the quantity the carrier's angle signal is
proportional to (ctrl_pars.carrier_transfer: h(L_d) − h(L_q)). ``a2_ref`` (cfg, Q10 A) is the
|B_2| the model's L_d, L_q predict; the ratio a2_ref / |B_2| is the factor by which the
demodulator's model normalization over-states the motor's carrier signal. hfi_gain is that
ratio outside a dead band of ±2^-GAIN_TOL_SHIFT (1/8), moved towards 1 by the band's width
(continuous at its edges), clamped to [GAIN_MIN, GAIN_MAX]: the pulses' own uncertainty is of
that size (a half load hanging on the shaft moves the rotor during them: ratios 0.91-1.14 with
an exact model on Table 1 with d-axis saturation, 0.98-1.03 at no load), and taking it made
the half-load starts' angle error worse (2 of 48 above 20° e, none without); ctrl.py multiplies the
demodulator's normalization by it after the pulses (demod.py, sqdemod.py ``scale``). Without it the
HF loop gain is the model's error of 1/L_d − 1/L_q: on Table 1 (L_q / L_d = 1.5) L_d 20 % high and
L_q exact halve the signal the model expects and double the observer's loop gain (the campaign's
standstill oscillations). a2_ref 0, no response, or |B_2| 0: hfi_gain 1 (Q16 2^16).

L_q (``lq_gain``, Q16): the same pulses measure the motor's q inductance. Their responses are
a_j = n_sweeps (g_d cos²(γ_j − θ) + g_q sin²(γ_j − θ)) (plus the saturation's first
harmonic), so Σ_j a_j = 3 n_sweeps (g_d + g_q) and |B_2| = 1.5 n_sweeps |g_d − g_q|: for
L_d < L_q, Σ_j a_j − 2 |B_2| = 6 n_sweeps g_q, whatever the rotor's angle. ``aq_ref`` (cfg,
Q10 A) is what the model's L_q predicts for it, the current rise as the controller measures
it (ctrl_pars.startup_aq_ref: the RL response to the pulse voltage less the dead time's,
through the sensors' first-order IIR); lq_gain = aq_ref / (Σ_j a_j − 2 |B_2|) is the motor's
L_q over the model's to first order (g ≈ V t / L), outside a dead band of ±2^-LQ_TOL_SHIFT
(1/32) moved towards 1 by the band's width as hfi_gain, clamped to [LQ_MIN, LQ_MAX]. ctrl.py
scales the back-EMF observer's L_q by it after the pulses.
Measured (scratch) on the fault campaign's first 64 cases per preset (the model's L_q ±20 %,
median error 8-12 %), before the band: lq_gain within 0.4-1.6 % (median) and 4.8 % (largest)
of the motor's ratio; with the model exact, from 12 start angles per preset, within 2.3 % at
rest and 7.4 % with a half load hanging on the shaft. tests/test_startup_lq.py bounds it against
the motor's ratio moved by the band: 4 % at rest and 8 % at half load (measured there, 6 start
angles per preset, at most 3.1 % and 7.0 %). Without the IIR and the dead time in aq_ref the
ratio came out 3-6 % high (a one-tick pulse on hub48 loses 4.3 % of its rise to the IIR alone).
The band keeps an exact model's L_q: without it the measurement's own error of a few % put the
observer's L_q above the motor's where ctrl_pars.emf_l_q leaves no margin (table1, lowR,
saturated: the model's L_q itself), and with the model exact the fault campaign lost lock in 1
case of 2,500 without any error (none before), lowR in 13 instead of 9 with noise and sag
(scratch); with it both are as without the measurement, and with every error 143 cases lose
lock against 148 without the band (band 1/16: 151, ipm48 13 against 5 with 1/32;
docs/results/campaign/README.md, item 10). aq_ref 0 (L_d >= L_q, or CtrlPars.su_lq off), no
response, or no q response left: lq_gain 1.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref import cordic
from pirlhfi.sim.fw_ref.qmath import (
    angle_diff,
    clamp,
    cos_q15,
    div_trunc,
    isqrt,
    rshift_round,
    sin_q15,
    wrap_u32,
)
from pirlhfi.sim.fw_ref.status import ERR_STARTUP, OK

N_DIR = 6
DIRECTIONS = np.array([(j * (1 << 32) + N_DIR // 2) // N_DIR for j in range(N_DIR)], np.int64)
ORDER = np.array([[0, 3, 1, 4, 2, 5], [3, 0, 4, 1, 5, 2]], np.int64)  # even, odd sweeps
# cos_q15(g), sin_q15(g), cos_q15(2 g), sin_q15(2 g) of each direction g (Q15): the per-tick
# and the estimate's trigonometry as constants (tests/test_startup_blocks.py checks them)
DIR_CS = np.array(
    [
        [32767, 0, 32767, 0],
        [16383, 28377, -16383, 28377],
        [-16383, 28377, -16383, -28377],
        [-32767, 0, 32767, 0],
        [-16383, -28377, -16383, 28377],
        [16383, -28377, -16383, -28377],
    ],
    np.int64,
)
FROM_SATURATION = 1  # result: the polarity was measured
INCONCLUSIVE = 0  # result: the axis was measured, the polarity is the prior's side
NO_RESPONSE = -1  # result: no current answered the pulses; theta is the prior
GAIN_ONE = 1 << 16  # hfi_gain 1.0 (Q16)
GAIN_MIN = 1 << 10  # hfi_gain clamp: 1/64 (a model of almost no saliency) ...
GAIN_MAX = 1 << 18  # ... 4.0
GAIN_TOL_SHIFT = 3  # hfi_gain dead band: ratios within [8/9, 9/8] (2^-3) of 1 are 1
LQ_MIN = 1 << 15  # lq_gain clamp: 1/2 ...
LQ_MAX = 1 << 17  # ... 2.0
LQ_TOL_SHIFT = 5  # lq_gain dead band: ratios within [32/33, 33/32] (2^-5) of 1 are 1

startup_cfg_t = np.dtype(
    [
        ("v_pulse", np.int32),  # pulse voltage, Q10 V (> 0)
        ("n_on", np.int32),  # ticks of +v_pulse (and of −v_pulse) per direction, >= 1
        ("n_gap", np.int32),  # ticks of current control to zero after each pulse pair, >= 1
        ("k_gap", np.int32),  # gain of that control, Q16 V/A (Q10 V per Q10 A)
        ("n_sweeps", np.int32),  # passes over the six directions, >= 1
        ("delay", np.int32),  # computation delay in ticks (0 or 1)
        ("thr", np.int32),  # polarity threshold |p| / Σ a_j, Q15
        ("axis_off", np.uint32),  # added to arg B_2: 0 (L_d < L_q) or 2^31 (L_d > L_q)
        ("a2_ref", np.int32),  # |B_2| the model predicts, Q10 A (>= 0; 0: hfi_gain stays 1)
        ("aq_ref", np.int32),  # Σ a_j − 2 |B_2| the model predicts, Q10 A (>= 0; 0: lq_gain 1)
    ],
    align=True,
)

startup_state_t = np.dtype(
    [
        ("re1", np.int64),  # Re B_1, Q25 A
        ("im1", np.int64),  # Im B_1, Q25 A
        ("re2", np.int64),  # Re B_2, Q25 A
        ("im2", np.int64),  # Im B_2, Q25 A
        ("p", np.int64),  # polarity metric Re(B_1 e^{-i theta_axis}), Q25 A
        ("a", np.int32, (N_DIR,)),  # summed current rise per direction, Q10 A
        ("v", np.int32, (2,)),  # alpha, beta voltage to command this tick, Q10 V
        ("i0_al", np.int32),  # alpha current before the running pulse, Q10 A
        ("i0_be", np.int32),  # beta current before the running pulse, Q10 A
        ("tick", np.int32),  # ticks of the sequence done
        ("result", np.int32),  # FROM_SATURATION, INCONCLUSIVE or NO_RESPONSE
        ("prior", np.uint32),  # estimate before the sequence (breaks an inconclusive tie)
        ("theta", np.uint32),  # the estimated electrical angle, binary angle
        ("hfi_gain", np.int32),  # a2_ref / |B_2|: the demodulator's normalization factor, Q16
        ("lq_gain", np.int32),  # the motor's L_q over the model's, Q16
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Reset the state (start(s, 0)); status.ERR_STARTUP if a cfg field is out of range."""
    start(s, 0)
    if c.v_pulse <= 0 or c.n_on < 1 or c.n_gap < 1 or c.n_sweeps < 1:
        return np.int64(ERR_STARTUP)
    if c.delay < 0 or c.delay > 1 or c.thr < 0 or c.k_gap < 0 or c.a2_ref < 0 or c.aq_ref < 0:
        return np.int64(ERR_STARTUP)
    return np.int64(OK)


@_jit
def start(s, prior) -> None:
    """Begin a new sequence; prior (binary angle) is the estimate an inconclusive polarity
    keeps to."""
    s.re1 = 0
    s.im1 = 0
    s.re2 = 0
    s.im2 = 0
    s.p = 0
    for j in range(N_DIR):
        s.a[j] = 0
    s.v[0] = 0
    s.v[1] = 0
    s.i0_al = 0
    s.i0_be = 0
    s.tick = 0
    s.result = 0
    s.prior = wrap_u32(prior)
    s.theta = wrap_u32(prior)
    s.hfi_gain = GAIN_ONE
    s.lq_gain = GAIN_ONE


@_jit
def length(c) -> np.int64:
    """Ticks of the whole sequence: n_sweeps 6 (2 n_on + n_gap)."""
    return np.int64(c.n_sweeps) * N_DIR * (2 * np.int64(c.n_on) + np.int64(c.n_gap))


@_jit
def step(s, c, i_al, i_be) -> np.int64:
    """One tick of the sequence: the measured alpha, beta currents (Q10 A) of this tick in,
    the alpha, beta voltage to command (Q10 V) into v[0], v[1]; returns 1 on the tick that
    completes the sequence (then theta and result hold the estimate), else 0."""
    per = 2 * np.int64(c.n_on) + np.int64(c.n_gap)
    t = np.int64(s.tick)
    j = ORDER[(t // (per * N_DIR)) % 2, (t // per) % N_DIR]
    u = t % per
    cg = DIR_CS[j, 0]
    sg = DIR_CS[j, 1]
    if u == c.delay:
        s.i0_al = i_al
        s.i0_be = i_be
    if u == c.n_on + c.delay:
        rise = (np.int64(i_al) - s.i0_al) * cg + (np.int64(i_be) - s.i0_be) * sg
        s.a[j] = s.a[j] + rshift_round(rise, 15)
    if u < 2 * c.n_on:
        v = np.int64(c.v_pulse) if u < c.n_on else -np.int64(c.v_pulse)
        s.v[0] = rshift_round(v * cg, 15)
        s.v[1] = rshift_round(v * sg, 15)
    else:
        lim = np.int64(c.v_pulse)
        s.v[0] = clamp(-rshift_round(np.int64(i_al) * c.k_gap, 16), lim)
        s.v[1] = clamp(-rshift_round(np.int64(i_be) * c.k_gap, 16), lim)
    s.tick = s.tick + 1
    if np.int64(s.tick) < length(c):
        return np.int64(0)
    estimate(s, c)
    return np.int64(1)


@_jit
def estimate(s, c) -> None:
    """theta and result from the summed responses a[] (see the module docstring)."""
    re1 = np.int64(0)
    im1 = np.int64(0)
    re2 = np.int64(0)
    im2 = np.int64(0)
    m0 = np.int64(0)
    for j in range(N_DIR):
        a = np.int64(s.a[j])
        re1 += a * DIR_CS[j, 0]
        im1 += a * DIR_CS[j, 1]
        re2 += a * DIR_CS[j, 2]
        im2 += a * DIR_CS[j, 3]
        m0 += a
    s.re1 = re1
    s.im1 = im1
    s.re2 = re2
    s.im2 = im2
    if m0 <= 0:
        s.p = 0
        s.theta = s.prior
        s.result = NO_RESPONSE
        return
    b_re, b_im = rshift_round(re2, 15), rshift_round(im2, 15)
    mag = isqrt(b_re * b_re + b_im * b_im)
    s.hfi_gain = hfi_gain(c, mag)
    s.lq_gain = lq_gain(c, m0, mag)
    th2 = cordic.atan2(b_im, b_re)
    th_a = wrap_u32(th2 + np.int64(c.axis_off)) >> np.int64(1)
    p = rshift_round(re1 * cos_q15(th_a) + im1 * sin_q15(th_a), 15)
    s.p = p
    if abs(p) >= np.int64(c.thr) * m0:
        s.result = FROM_SATURATION
        s.theta = th_a if p > 0 else wrap_u32(th_a + (np.int64(1) << np.int64(31)))
        return
    s.result = INCONCLUSIVE
    near = abs(angle_diff(th_a, s.prior)) <= np.int64(1) << np.int64(30)
    s.theta = th_a if near else wrap_u32(th_a + (np.int64(1) << np.int64(31)))


@_jit
def hfi_gain(c, mag) -> np.int64:
    """r = a2_ref / |B_2| in Q16 from mag = |B_2| in Q10 A (< 2^31), moved towards 1 by
    the dead band t = 2^-GAIN_TOL_SHIFT (r / (1 + t) above 1 + t, r (1 + t) below 1 / (1 + t),
    else 1) and clamped to [GAIN_MIN, GAIN_MAX]; GAIN_ONE when a2_ref is 0 or |B_2| is 0
    (module docstring, HF loop gain)."""
    if c.a2_ref == 0 or mag == 0:
        return np.int64(GAIN_ONE)
    r = div_trunc(np.int64(c.a2_ref) << np.int64(16), np.int64(mag))
    g = _dead_band(r, GAIN_TOL_SHIFT)
    return min(max(g, np.int64(GAIN_MIN)), np.int64(GAIN_MAX))


@_jit
def _dead_band(r, shift) -> np.int64:
    """A ratio r (Q16) moved towards 1 by the band t = 2^-shift: r / (1 + t) above 1 + t,
    r (1 + t) below 1 / (1 + t), else exactly 1 (GAIN_ONE); continuous at the band's edges."""
    n = np.int64(1) << np.int64(shift)
    if r * n > (n + 1) * GAIN_ONE:
        return div_trunc(r * n, n + 1)
    if r * (n + 1) < n * GAIN_ONE:
        return div_trunc(r * (n + 1), n)
    return np.int64(GAIN_ONE)


@_jit
def lq_gain(c, m0, mag) -> np.int64:
    """r = aq_ref / (m0 − 2 |B_2|) in Q16 from m0 = Σ_j a_j and mag = |B_2| in Q10 A, moved
    towards 1 by the dead band 2^-LQ_TOL_SHIFT (_dead_band), clamped to [LQ_MIN, LQ_MAX];
    GAIN_ONE when aq_ref is 0 or m0 − 2 |B_2| <= 0 (module docstring, L_q)."""
    aq = np.int64(m0) - 2 * np.int64(mag)
    if c.aq_ref == 0 or aq <= 0:
        return np.int64(GAIN_ONE)
    g = _dead_band(div_trunc(np.int64(c.aq_ref) << np.int64(16), aq), LQ_TOL_SHIFT)
    return min(max(g, np.int64(LQ_MIN)), np.int64(LQ_MAX))
