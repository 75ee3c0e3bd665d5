"""Back-EMF observer: the active flux by the voltage model with a magnitude correction, and its
own PLL; C twin ``fw_emf.c``.

Flux (stationary frame, Q30 Wb): x' = v − R_s i + (γ/2) η (λ² − |η|²), η = x − L_q i. η is
the *active flux* (I. Boldea, M. C. Paicu, G.-D. Andreescu, "Active flux concept for
motion-sensorless unified AC drives", IEEE Trans. Power Electron. 23(5), 2008): (ψ_f + (L_d −
L_q) i_d) e^{iθ}, aligned with the rotor's d axis for any saliency. Its magnitude target is
λ = ψ_f + (L_d − L_q) i_d with i_d the current along η (i·η / ψ_f to first order): a constant
ψ_f would be wrong wherever the estimate is off and the current loop makes an i_d, and on
Table 1 at half load that error turns the angle further away (measured: a 65° drift within
0.2 s at 400 rpm). The correction term is the gradient observer of R. Ortega, L. Praly, A.
Astolfi, J. Lee, K. Nam, "Estimation of rotor position and speed of permanent magnet
synchronous motors with guaranteed stability", IEEE Trans. Control Syst. Technol. 19(3), 2011
(the VESC "Ortega" observer), applied to η: it pulls |η| to λ at the rate γ ψ_f² = 2π gain_hz
and so removes the integrator's drift and offset. The angle θ_emf = atan2(η) (cordic), no π
ambiguity: the back-EMF carries the magnet's sign.

The loop-gain cap. λ is computed with the current along the *estimated* η, so an angle error
δ of η changes λ by (L_d − L_q) i_q δ, and the correction answers it. Linearized in the rotor
frame (ε = η̂ − η, ε' = −j ω_e ε + (γ/2) η̂ (λ² − |η̂|²)) the error's characteristic polynomial
is s² + γ ψ_f² s + ω_e (ω_e − γ ψ_f (L_q − L_d) i_q): the estimate is unstable when the loop
gain G = γ ψ_f |L_q − L_d| |i_q| / |ω_e| exceeds one (motoring; braking is the stable sign) --
a strong saliency, a weak magnet and a low speed under load. On the hub48 preset (ψ_f 12 mWb,
L_q − L_d 0.26 mH) at 400 rpm and 40 A, G = 1.5 with the default 80 Hz (γ ψ_f² = 503 rad/s):
the open observer settles 16° e off; at 290 rpm, 45 A, G = 2.3 and its error grows from 1 to
135° e within 40 ms. So the correction rate is capped in proportion to the speed, γ ψ_f² <=
ρ |ω_e| with ρ = G_max ψ_f / (|L_q − L_d| I_max) (G_max = ctrl_pars.EMF_LOOP_GAIN, I_max the
speed loop's current limit): G <= G_max at any current the controller commands. The cap uses
the PLL speed and holds while motoring, the torque's sign (that of η × i) the speed's:
``gain`` = min(k_g, |w| k_gw >> 16); braking keeps the full k_g, which also pulls a released
observer that starts from a wrong angle back fastest (the provoked lock loss on ipm48: the
estimate turned by π at 50 rpm, the speed thrown into the band running backwards).

The L_q it uses. An L_q above the motor's turns η the wrong way under load, and the saliency
makes that worse until the angle has no equilibrium. In the rotor frame, with ΔL = L̂_q − L_q
and the current i_q along the estimate, η̂ = η − ΔL i, so to first order the angle error is
δ = −ΔL i_q / λ. The current of the estimate's frame has i_d = −i_q δ in the rotor's, and
λ = ψ_f + (L_q − L_d) i_q δ. So δ solves (L_q − L_d) i_q δ² + ψ_f δ + ΔL i_q = 0, which has a
root only while ΔL ≤ ψ_f² / (4 (L_q − L_d) i_q²): at rated current 9 % of L_q on ipm48, 13 %
on hub48, 27 % on Table 1. (The magnitude correction, a push along η̂ against the frame's
rotation, adds to both errors: in tests/test_emf_lq.py, hub48 at 600 rpm and rated current,
closed through the estimate's frame, loses the angle at +10 % and holds +28° e at −20 %.)
An L̂_q below the motor's always has a root: the error makes λ larger. The observer
therefore takes ctrl_pars.emf_l_q (it builds k_lq): the model's L_q / (1 + CtrlPars.emf_l_err),
the motor's L_q if the model overestimates it by emf_l_err (10 %), plus EMF_L_MARGIN (half) of
the bound above at the speed loop's current limit, at most the model's L_q. With the model
10 % high it is above the motor's by half the bound at i_max; with the model right it is 0 %
(Table 1: the margin fills it), 6 % (ipm48) and 5 % (hub48) below, an angle error of about
|ΔL| i_q / λ under load. Measured on the fault campaign's first 256 cases per preset (seed 0,
every error source: R_s ±30 %, L ±20 %, ψ_f ±10 %), cases with a true lock loss, the model's
L_q -> emf_l_err 0.1 -> 0.2: table1 89 -> 87 -> 84, lowR 80 -> 70 -> 68, saturated 100 -> 98
-> 96, ipm48 37 -> 14 -> 3, hub48 54 -> 28 -> 17; without model errors ipm48 4 -> 0 -> 0 and
hub48 5 -> 0 -> 4. emf_l_err 0.2 costs the range set with an exact model (pirlhfi startup)
its lock on hub48's loaded ramp to 2,000 rpm (6 true lock losses, RMS 14.6° e, against 0 and
0.57° e) and 5.4-5.9° e on ipm48 above 400 rpm; with 0.1 they are 0 and 2.44° e, at most
2.9° e. So 0.1 is the default: the campaign's ±20 % L_q error is only half covered.
After the start-up pulses the controller scales that L_q by the motor's L_q over the model's as
the pulses measure it (s.k_lq = c.k_lq lq_gain: startup.py, L_q; CtrlPars.su_lq), so the
model's error is left only to the margin (fault campaign, 500 cases per preset: cases with a
true lock loss on ipm48 30 -> 5, hub48 49 -> 20; docs/results/campaign/README.md).

The ψ_f it uses. A model ψ_f off by a few % leaves the correction pulling |η| to a magnitude
the motor's flux does not have; at the low back-EMF of the handover band its push turns the
angle, and with a slowly drifting speed estimate the angle can slip (the fault campaign's
lowR:270, model ψ_f +5.6 %: in the blend at 290 rpm and 5 A the estimate slips a whole turn
every 0.21 s, unseen by the lock-loss detector, as θ_EMF and θ̂ slip together; with the
model's ψ_f right it holds). So λ's ψ_f is the state ``psi``, adapted while the observer runs
free (``free``: the controller's handover weight above 0) and the current is light (|i| <
``i_psi``): psi −= (γ/2) T_s 2^-psi_shift psi (λ² − |η|²), the correction's own term at
2^-psi_shift of its rate, clamped to [psi_lo, psi_hi]. (VESC's FOC_OBSERVER_ORTEGA_LAMBDA_COMP,
motor/foc_math.c, adapts its λ by the same term at 0.2 of the correction's rate, at every
current, clamped to 0.3-2.5 λ, after P. Bernard and L. Praly, IFAC 2017.) Only at light load: there
|η| = ψ_f up to the small current terms, while under load the R_s error (the flux error ΔR i / jω,
along the d axis for i along q), the L_q margin above and the saliency term of λ also change |η|,
and on hub48 (exact model) an adaptation at every current took psi 5.5 % above ψ_f in a loaded ramp
and lost the angle at the voltage limit. Measured on the fault campaign (CtrlPars.emf_psi_adapt;
ctrl_pars EMF_PSI_SHIFT, EMF_PSI_I_SHARE).

Per tick (``step``, with the currents measured at this tick): the voltage applied over the
last period (commanded ``delay`` + 1 ticks ago, ``command`` keeps two, corrected for the
inverter's dead time: each phase loses v_dt clip(i_x / i_dead, −1, 1) with the phase current
at the period's start, as the leg's diodes conduct; uncorrected this error, along the current,
turns the angle by 15° e at 500 rpm and half load on Table 1), minus R_s times the mean of the
last two currents, integrated (forward Euler); then the correction, η, θ_emf and
the PLL: θ_pll += w + kp e, w_acc += ki e with e = θ_emf − θ_pll (binary angle), w the EMF speed
estimate (BAPT). ``pin`` sets the flux to what an angle θ̂ and the currents imply (L_q i +
ψ_f e^{iθ̂}) and the PLL to (θ̂, ŵ): the controller pins it while the HF carrier alone steers
(below the handover speed), so it starts from the HFI angle when released.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref import cordic, transforms
from pirlhfi.sim.fw_ref.qmath import (
    angle_diff,
    clamp,
    cos_q15,
    rshift_round,
    sat32,
    sin_q15,
    wrap_u32,
)
from pirlhfi.sim.fw_ref.status import ERR_EMF, OK

emf_cfg_t = np.dtype(
    [
        ("k_ts", np.int32),  # T_s 2^36: rshift_round(v (Q10 V) k_ts, 16) = v T_s in Q30 Wb
        ("k_r", np.int32),  # R_s, Q16 Ω: rshift_round(i k_r, 16) = R_s i in Q10 V
        ("k_lq", np.int32),  # L_q 2^28: rshift_round(i (Q10 A) k_lq, 8) = L_q i in Q30 Wb
        ("k_g", np.int32),  # (γ/2) T_s, Q16 (γ in 1/(Wb² s)), at most 2^24
        ("psi_f", np.int32),  # ψ_f, Q30 Wb
        ("x_max", np.int32),  # |x| limit per axis, Q30 Wb
        ("pll_kp", np.int32),  # PLL angle gain 2 ζ ω_n T_s, Q16
        ("pll_ki", np.int32),  # PLL speed gain ω_n² T_s², Q16 (BAPT Q16 per binary angle)
        ("w_max", np.int32),  # |w| limit of the PLL, BAPT
        ("delay", np.int32),  # computation delay in ticks (0 or 1)
        ("v_dt", np.int32),  # dead-time voltage V_dc t_dead / T_s, Q10 V (0: no correction)
        ("k_idead", np.int32),  # rshift_round(i (Q10 A) k_idead, 16) = i / i_dead in Q15
        ("k_sal", np.int32),  # (L_d − L_q) / ψ_f, Q20 per A: λ − ψ_f = (i·η >> 10) k_sal >> 20
        ("k_gw", np.int32),  # k_g's speed cap per BAPT of |w|, Q16: k_g <= |w| k_gw >> 16
        ("psi_shift", np.int32),  # psi's rate, 2^-psi_shift of the correction's (1..15; 0: off)
        ("psi_lo", np.int32),  # lower clamp of psi, Q30 Wb (0 < psi_lo <= psi_f)
        ("psi_hi", np.int32),  # upper clamp of psi, Q30 Wb (psi_f <= psi_hi <= 2 psi_f)
        ("i_psi", np.int32),  # psi adapts while |i| < i_psi, Q10 A (>= 0)
    ],
    align=True,
)

emf_state_t = np.dtype(
    [
        ("x_al", np.int64),  # stator flux estimate, alpha, Q30 Wb
        ("x_be", np.int64),  # stator flux estimate, beta, Q30 Wb
        ("w_acc", np.int64),  # PLL speed, BAPT Q16
        ("v_al", np.int32, (2,)),  # commanded alpha voltage 1 and 2 ticks ago, Q10 V
        ("v_be", np.int32, (2,)),  # commanded beta voltage 1 and 2 ticks ago, Q10 V
        ("i_al", np.int32),  # alpha current of the last tick, Q10 A
        ("i_be", np.int32),  # beta current of the last tick, Q10 A
        ("eta_al", np.int32),  # active flux, alpha, Q20 Wb
        ("eta_be", np.int32),  # active flux, beta, Q20 Wb
        ("theta", np.uint32),  # angle of the active flux, binary angle
        ("pll_theta", np.uint32),  # PLL angle, binary angle
        ("w", np.int32),  # PLL speed, BAPT
        ("psi", np.int32),  # the ψ_f of λ, Q30 Wb: c.psi_f, adapted (module docstring)
        ("k_lq", np.int32),  # the L_q used, c.k_lq's format: c.k_lq, or scaled by the start-up
        # pulses' measurement (ctrl.py; startup.py, L_q)
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Zero the state; status.ERR_EMF if a gain or limit is out of range."""
    s.x_al = 0
    s.x_be = 0
    s.w_acc = 0
    for k in range(2):
        s.v_al[k] = 0
        s.v_be[k] = 0
    s.i_al = 0
    s.i_be = 0
    s.eta_al = 0
    s.eta_be = 0
    s.theta = 0
    s.pll_theta = 0
    s.w = 0
    s.psi = c.psi_f
    s.k_lq = c.k_lq
    if c.k_ts <= 0 or c.k_r < 0 or c.k_lq < 0 or not 0 <= c.k_g <= 1 << 24:
        return np.int64(ERR_EMF)
    if c.psi_f <= 0 or c.x_max <= c.psi_f or c.pll_kp < 0 or c.pll_ki < 0 or c.w_max <= 0:
        return np.int64(ERR_EMF)
    if c.delay < 0 or c.delay > 1 or c.v_dt < 0 or c.k_idead < 0 or c.k_gw < 0:
        return np.int64(ERR_EMF)
    if not 0 <= c.psi_shift <= 15 or c.i_psi < 0:
        return np.int64(ERR_EMF)
    if not 0 < c.psi_lo <= c.psi_f <= c.psi_hi <= 2 * np.int64(c.psi_f):
        return np.int64(ERR_EMF)
    return np.int64(OK)


@_jit
def _angle(s, i_al, i_be) -> None:
    """η from the flux and the currents, its angle, and the PLL update."""
    s.eta_al = sat32(rshift_round(s.x_al - rshift_round(np.int64(i_al) * s.k_lq, 8), 10))
    s.eta_be = sat32(rshift_round(s.x_be - rshift_round(np.int64(i_be) * s.k_lq, 8), 10))
    s.theta = cordic.atan2(s.eta_be, s.eta_al)


@_jit
def _dead_time(c, v_dt, i) -> np.int64:
    """The voltage a leg loses to the dead time v_dt (Q10 V) at phase current i (Q10 A), Q10 V."""
    x = clamp(rshift_round(np.int64(i) * np.int64(c.k_idead), 16), np.int64(1) << np.int64(15))
    return -rshift_round(np.int64(v_dt) * x, 15)


@_jit
def gain(c, w, p) -> np.int64:
    """The correction gain (γ/2) T_s (Q16) at the PLL speed w (BAPT) and p = η × i (any
    positive scale; its sign is the torque's): k_g, motoring (p w > 0) at most |w| k_gw >> 16
    (the loop-gain cap of the module docstring)."""
    if (p > 0 and w > 0) or (p < 0 and w < 0):
        return min(np.int64(c.k_g), rshift_round(abs(np.int64(w)) * np.int64(c.k_gw), 16))
    return np.int64(c.k_g)


@_jit
def adapt_psi(s, c, err, g, i_al, i_be, free) -> None:
    """psi's step (module docstring, the ψ_f it uses) from the magnitude error err = λ² − |η|²
    (Q40 Wb²) and the correction gain g (Q16), while free (nonzero) and |i| < i_psi (the
    currents Q10 A); clamped to [psi_lo, psi_hi]."""
    if c.psi_shift == 0 or free == 0:
        return
    i2 = np.int64(i_al) * np.int64(i_al) + np.int64(i_be) * np.int64(i_be)
    if i2 >= np.int64(c.i_psi) * np.int64(c.i_psi):
        return
    p = rshift_round(np.int64(s.psi), 10)  # Q20 Wb
    d = rshift_round(rshift_round(p * rshift_round(err, 10), 20) * g, 16 + np.int64(c.psi_shift))
    s.psi = min(max(np.int64(s.psi) - d, np.int64(c.psi_lo)), np.int64(c.psi_hi))


@_jit
def step(s, c, i_al, i_be, v_dt, free) -> None:
    """Advance over the last period with the currents measured now (Q10 A); v_dt the dead-time
    voltage of the link now (Q10 V, 0..2^24: c.v_dt at the nominal link, ctrl.step scales it
    by the measured V_dc); free: nonzero while the observer runs free of its pin (the
    controller's handover weight above 0), when psi may adapt."""
    d = c.delay
    i_b = rshift_round(np.int64(s.i_be) * transforms.K_SQRT3_2, 15) - (np.int64(s.i_al) >> 1)
    i_c = -rshift_round(np.int64(s.i_be) * transforms.K_SQRT3_2, 15) - (np.int64(s.i_al) >> 1)
    dt_a = _dead_time(c, v_dt, s.i_al)
    dt_al, dt_be = transforms.clarke(dt_a, _dead_time(c, v_dt, i_b), _dead_time(c, v_dt, i_c))
    v_al = np.int64(s.v_al[d]) + dt_al
    v_be = np.int64(s.v_be[d]) + dt_be
    r_al = rshift_round((np.int64(i_al) + s.i_al) * np.int64(c.k_r), 17)
    r_be = rshift_round((np.int64(i_be) + s.i_be) * np.int64(c.k_r), 17)
    x_al = s.x_al + rshift_round((v_al - r_al) * np.int64(c.k_ts), 16)
    x_be = s.x_be + rshift_round((v_be - r_be) * np.int64(c.k_ts), 16)
    # correction with the active flux of the new flux: (γ/2) T_s η (λ² − |η|²)
    e_al = rshift_round(x_al - rshift_round(np.int64(i_al) * s.k_lq, 8), 10)  # Q20 Wb
    e_be = rshift_round(x_be - rshift_round(np.int64(i_be) * s.k_lq, 8), 10)
    e_al = clamp(e_al, np.int64(1) << np.int64(22))  # (|x| <= x_max < 2^31 keeps it below)
    e_be = clamp(e_be, np.int64(1) << np.int64(22))
    # λ = ψ_f + (L_d − L_q) i·η / ψ_f in Q20 Wb (i Q10 A, η Q20 Wb)
    dot = np.int64(i_al) * e_al + np.int64(i_be) * e_be
    lam = rshift_round(s.psi, 10) + rshift_round(rshift_round(dot, 10) * np.int64(c.k_sal), 20)
    lam = min(max(lam, np.int64(0)), rshift_round(c.psi_f, 8))  # [0, 4 ψ_f]: int64 below
    err = lam * lam - (e_al * e_al + e_be * e_be)  # Q40 Wb²
    g = gain(c, s.w, e_al * np.int64(i_be) - e_be * np.int64(i_al))
    x_al += rshift_round(rshift_round(e_al * rshift_round(err, 10), 20) * g, 16)
    x_be += rshift_round(rshift_round(e_be * rshift_round(err, 10), 20) * g, 16)
    adapt_psi(s, c, err, g, i_al, i_be, free)
    lim = np.int64(c.x_max)
    s.x_al = clamp(x_al, lim)
    s.x_be = clamp(x_be, lim)
    s.i_al = i_al
    s.i_be = i_be
    _angle(s, i_al, i_be)
    e = angle_diff(s.theta, s.pll_theta)
    s.pll_theta = wrap_u32(
        np.int64(s.pll_theta) + np.int64(s.w) + rshift_round(np.int64(c.pll_kp) * e, 16)
    )
    s.w_acc = clamp(s.w_acc + np.int64(c.pll_ki) * e, np.int64(c.w_max) << np.int64(16))
    s.w = sat32(rshift_round(s.w_acc, 16))


@_jit
def command(s, v_al, v_be) -> None:
    """Keep this tick's commanded alpha, beta voltage (Q10 V) for the next steps."""
    s.v_al[1] = s.v_al[0]
    s.v_be[1] = s.v_be[0]
    s.v_al[0] = v_al
    s.v_be[0] = v_be


@_jit
def pin(s, i_al, i_be, theta, w) -> None:
    """Flux = L_q i + psi e^{i theta} for the currents i (Q10 A, measured now) and the angle
    theta (binary angle), PLL at (theta, w (BAPT)); L_q and psi the state's (s.k_lq, the
    adapted ψ_f)."""
    s.x_al = rshift_round(np.int64(i_al) * s.k_lq, 8) + rshift_round(
        np.int64(s.psi) * cos_q15(theta), 15
    )
    s.x_be = rshift_round(np.int64(i_be) * s.k_lq, 8) + rshift_round(
        np.int64(s.psi) * sin_q15(theta), 15
    )
    _angle(s, i_al, i_be)
    s.pll_theta = wrap_u32(theta)
    s.w_acc = np.int64(w) << np.int64(16)
    s.w = sat32(w)
