"""Controller tuning in SI units and its conversion to the integer cfg of the golden model.

``CtrlPars`` holds what an engineer tunes (bandwidths, limits, the amplitude policy);
``build_cfg(ctrl_pars, sim_pars, n)`` turns it, with the NOMINAL motor of ``sim_pars``, into
``n`` records of ``fw_ref.ctrl.ctrl_cfg_t`` (the bytes the C gets). The plant may deviate from
the nominal parameters (R_s +15 %, ...): the controller never sees the plant's true values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from pirlhfi.sim import sensors
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import bpf, carrier, ctrl, handover, vh_law
from pirlhfi.sim.fw_ref.formats import ACTOR_OUT_LSB, Q_I, Q_V, speed_lsb
from pirlhfi.sim.params import SimPars


@dataclass(frozen=True)
class CtrlPars:
    """Tuning of the sensorless FOC + HFI controller (SI units)."""

    policy: str = "fixed"  # amplitude policy: fixed | heuristic | vesc | external | actor
    vh_fixed: float = 2.0  # V, the fixed amplitude and the initial V_h of every policy
    vh_min: float = 0.5  # V, lower clip of V_h (paper: exploration range 0.5-4 V)
    vh_max: float = 4.0  # V, upper clip of V_h
    vh_command: str = "target"  # what the external / actor command is: "target" (V_h's
    # target as an offset from the range's centre, approached at most vh_slew per slow task:
    # fw_ref/vh_law.py command_dvh; the learner does better with it, README "Learned
    # amplitude"), "delta" (the paper's ΔV_h per slow task, eq. 9; the paper preset) or
    # "schedule" (a correction to the heuristic's target from heur_va/vi/vw, approached like
    # "target": a zero command is the schedule)
    vh_slew: float = 0.25  # V per slow task, the rate limit of a target command
    vh_floor_v0: float = 0.0  # V, the floor V_h >= vh_floor_v0 + vh_floor_vi min(|i_q|/I_n, 1)
    vh_floor_vi: float = 0.0  # V added to the floor at rated |i_q|: a margin from the lock-loss
    # cliff enforced after every policy (fw_ref/vh_law.py: its derivation and the measured
    # values, table1 1.44 and 0.24 V, ipm48 0.48 and 0 V); 0 and 0: no floor but vh_min
    heur_va: float = 1.5  # V, heuristic: amplitude at zero current and zero speed
    heur_vi: float = 1.5  # V, heuristic: added at rated |i_q| (negative: removed)
    heur_vw: float = 0.5  # V, heuristic: removed at w_rated_rpm (negative: added)
    vesc_v_run: float = 1.5  # V, VESC-style: amplitude at zero current
    vesc_v_max: float = 3.0  # V, VESC-style: amplitude at rated current
    w_rated_rpm: float = 500.0  # rpm (mechanical), speed normalization of the heuristic
    cur_bw_hz: float = 200.0  # Hz, current-loop bandwidth (PI zero cancels the R-L pole)
    speed_bw_hz: float = 10.0  # Hz, speed-loop bandwidth (PI, plus T_L_hat feed-forward)
    obs_bw_hz: float = 30.0  # Hz, observer: triple pole at 2 pi obs_bw_hz
    bpf_q: float = 1.0  # quality factor of the notch's band-pass at f_h (f_h / bandwidth)
    bpf_h_q: float = 3.0  # quality factor of the demodulator's band-pass at f_h
    demod_lpf_shift: int = 2  # demodulator low-pass coefficient 2^-shift per tick (~460 Hz)
    i_max_pu: float = 1.2  # |i_q*| limit, per unit of the rated current T_n / (1.5 n_p psi_f)
    w_max_rpm: float = 3000.0  # rpm, |w_hat| clamp of the observer
    tl_max_pu: float = 3.0  # |T_L_hat| clamp, per unit of T_n
    iq_filt_shift: int = 4  # i_q* smoothing per tick, 2^-shift (tau ~ 1.5 ms at 4): a step in
    # i_q* would put 1.2 kHz content into i_q that the demodulator takes for an angle error
    hfi_v_pred: bool = True  # the sine demodulator's input less the q current's step its q
    # voltage explains (fw_ref/ctrl.py q_step_predicted, the model's R_s and L_q): the rest of a
    # fast i_q* change no longer reads as angle error. Off in the paper's setup
    tl_ff: bool = False  # add T_L_hat / K_t, low-passed, to i_q* (the speed integrator's gain
    # then TL_FF_KI_SHARE of its own, no start-up load hold): an overhauling load step gets its
    # torque from the load observer (measured on table1 at 500 rpm, 0 -> -0.8 T_n: overshoot
    # 593 -> 485 rpm; +0.8 -> -0.8 T_n: held at 1,431 rpm, a runaway without). Off by default:
    # it feeds the observer noise into the torque (i_q noise at 100 rpm half load 1.4 -> 2.3 A
    # RMS) and after the range set's provoked lock loss the speed rises to 123-183 rpm on the
    # four presets against 53-63 rpm without (the reference is 50 rpm)
    tl_ff_shift: int = 2  # that low-pass per slow task, 2^-shift (0..15; time constant 3.5 ms at
    # 2, about 2^shift ms above; 0: T_L_hat as it is). 2: the i_q noise at 100 rpm half load
    # 2.2-2.5 A RMS against 3.3 A unfiltered; 3 lets 1.9 A through but keeps only a 1.18x
    # smaller overshoot (2: 1.22-1.24x) (fw_ref/ctrl.py tl_feedforward)
    speed_gain_emf: float = 4.0  # the speed PI's gain (kp and ki) on an overspeed in the
    # back-EMF mode, a factor of its gain in HFI, blended with the handover weight (1..16;
    # fw_ref/ctrl.py speed_error), on the speed feedback that turns to the EMF PLL's speed with
    # the same weight (ctrl.speed_feedback). Measured with that feedback on the campaign's first
    # 128 cases per preset (seed 0; table1, lowR, saturated, ipm48, hub48), runaways, gain 1 ->
    # 4: without model, noise, sag errors 51 -> 26, 23 -> 12, 42 -> 23, 35 -> 14, 3 -> 0; with
    # all errors 67 -> 64, 27 -> 15, 68 -> 59, 33 -> 16, 4 -> 0; cases with a true lock loss
    # (all errors) 86 -> 86, 50 -> 40, 94 -> 98, 7 -> 7, 11 -> 15. Gain 8 adds lock losses
    # (table1 95, ipm48 29 cases with all errors) for 3 fewer runaways on table1
    speed_gain_db_rpm: float = 0.0  # rpm (mechanical) of overspeed that speed_gain_emf spares:
    # only the error beyond it gets the extra gain (0: all of it)
    actor_out_lsb: float = ACTOR_OUT_LSB  # V per LSB of the embedded actor's output (the export's
    # out_lsb): 2^-(Q_V + k), k = 0..20, so the controller converts it by a right shift of k
    # -- start-up, lock loss, back-EMF handover (fw_ref/startup.py, lockloss.py, emf.py,
    # handover.py); the pipeline presets pin all three off (the paper's setup)
    startup: bool = True  # start with the angle and polarity from voltage pulses; False: at
    # theta_hat = 0 (the rotor must then start within ±90° e, or HFI locks at theta + pi)
    su_pulse_v: float = 20.0  # V, start-up pulse voltage (V_dc/√3 = 27.7 V at 48 V)
    su_pulse_pu: float = 0.25  # the pulse's current rise per unit of I_n: sets its length from
    # the nominal L_d (4 ticks on Table 1: 13 A; big enough for the saturation asymmetry)
    su_sweeps: int = 1  # passes over the six pulse directions (6.6 ms each on Table 1)
    su_thr: float = 0.002  # polarity decided when |Re B_1 e^{-i θ}| >= su_thr Σ a_j, else kept
    # (measured, 24 angles: at rest ≤ 0.004 without d-axis saturation, ≥ 0.010 with the
    # DSaturationPars default on table1, lowR, saturated, ipm48; a hanging half load moves the
    # rotor during the pulses: ≤ 0.011 without, ≥ 0.003 with, every sign right)
    su_hold_ms: float = 100.0  # ms of load-torque feed-forward after the pulses (load hold)
    su_gain: bool = True  # scale the demodulator's normalization by the saliency the pulses
    # measure against the model's (fw_ref/startup.py, HF loop gain); False: the model's alone
    su_lq: bool = True  # take the L_q the pulses measure (fw_ref/startup.py, L_q) for the
    # back-EMF observer; False: the model's
    lock_recovery: bool = True  # detect lock losses and re-acquire (fw_ref/lockloss.py)
    lock_v_pol: float = 1.5  # V of back-EMF ŵ ψ_f from which its sign is checked (polarity)
    lock_tl_pu: float = 1.5  # |T_L_hat| beyond this (per unit T_n) means a lock at theta + pi
    lock_err_rad: float = 0.25  # block mean |e_HFI| beyond this (rad) means HFI lost track
    lock_emf_deg: float = 60.0  # °e of EMF/estimate disagreement that counts in the blend
    lock_ms: float = 5.0  # ms a condition must hold before the detector acts
    lock_holdoff_ms: float = 50.0  # ms without detection after an action
    handover: bool = True  # blend in the back-EMF angle above emf_v_lo, carrier off above emf_v_hi
    emf_v_lo: float = 2.5  # V of back-EMF ψ_f ω_e where the blend starts (≈ 200 rpm on Table 1)
    emf_v_hi: float = 4.0  # V of back-EMF from where the EMF angle alone steers (≈ 320 rpm)
    emf_hyst_v: float = 0.5  # V of back-EMF the way down is shifted lower (hysteresis)
    emf_r_err: float = 0.3  # the relative error of the model's R_s the handover allows for:
    # the band rises with |i_q| by the speed at which that error turns the back-EMF observer's
    # angle by EMF_ANGLE_TOL_DEG (fw_ref/handover.py; 0: the band of the speed alone)
    emf_v_max: float = 12.0  # V of back-EMF ψ_f ω_e up to which the band may rise: above it the
    # EMF angle steers at any current (the carrier needs the voltage there); at or below
    # emf_v_hi the band does not rise
    emf_fade_ms: float = 20.0  # ms the handover weight needs at least from 0 to 1 (and back)
    emf_fade_hfi: bool = True  # in the blend, weigh e_HFI by (1 - weight) like its signal: the
    # carrier's fade scales the HF signal but not the demodulator's noise (fw_ref/handover.py).
    # Measured on the campaign (500 cases per preset, all errors), false -> true: undetected
    # lock losses 119 -> 51, cases with a true lock loss 375 -> 322, runaways 521 -> 517
    emf_gain_hz: float = 80.0  # Hz, rate γ ψ_f² / 2π of the flux-magnitude correction (capped
    # in proportion to the speed while motoring: fw_ref/emf.py, the loop-gain cap)
    emf_pll_hz: float = 100.0  # Hz, natural frequency of the EMF observer's PLL (ζ = 0.707)
    emf_l_err: float = 0.1  # the relative error of the model's L_q the back-EMF observer allows
    # for: it uses L_q / (1 + emf_l_err) plus a margin below the L_q error at which its angle has
    # no equilibrium under load (emf_l_q; fw_ref/emf.py, the L_q it uses; 0: the model's; 0.2
    # lost the range set's loaded hub48 ramp)
    emf_psi_adapt: bool = True  # the back-EMF observer adapts the ψ_f of its magnitude target
    # while it runs free at light load (fw_ref/emf.py, the ψ_f it uses; EMF_PSI_SHIFT,
    # EMF_PSI_I_SHARE); False: the model's ψ_f
    emf_psi_err: float = 0.2  # the relative ψ_f error that adaptation may take out: the ψ_f it
    # takes stays in [ψ_f / (1 + err), ψ_f (1 + err)] (0 < err <= 1)
    injection: str = "sine"  # "sine" (the paper's V_h sin ω_h t at f_h) or "square" (±V_h on
    # alternate ticks, f_s / 2: fw_ref/sqdemod.py)
    # -- fault reaction (fw_ref/fault.py): trips to the latched safe state (the zero voltage
    # vector); speeds per unit of w_base = V_dc / (√3 ψ_f), the electrical speed whose no-load
    # back-EMF fills the linear voltage limit (2,206 rpm on Table 1), so each motor gets its own
    fault: bool = True  # supervise; False: never trip (the controller as without it)
    fault_w_max_pu: float = 1.1  # |ŵ| above this (per unit w_base) is OVERSPEED
    fault_excess_pu: float = 0.2  # |ŵ| above |ω*| + this (per unit w_base) is OVERSPEED too
    fault_over_ms: float = 50.0  # ms OVERSPEED must hold. Not shorter: a T_n load step at
    # standstill (tests/test_loop.py), which the drive rides out, holds |ŵ| above |ω*| + excess
    # for 43 ms on Table 1 (a runaway gains ~70 rpm per ms: test_fault's peaks at 2,013 rpm; at
    # 20 ms 1,385)
    fault_lock_n: int = 3  # lock-loss actions, each within fault_lock_gap_ms of the one before,
    # that trip LOCK_UNRECOVERED
    fault_lock_gap_ms: float = 500.0  # ms
    fault_dis_deg: float = 30.0  # °e of HFI/EMF disagreement, scaled by the carrier weight
    # (fault.py), that counts as DISAGREE while both are meaningful (0 < blend < 1)
    fault_dis_ms: float = 50.0  # ms DISAGREE must hold; with lock_recovery on, the detector's
    # re-alignment comes first (20 ms would cut short its recovery of a loaded lock loss on the
    # range set); without it, a shorter count catches the disagreement before the angle is lost
    fault_wrong_pu: float = 0.2  # ŵ beyond this (per unit w_base, 441 rpm on Table 1) on the
    # side of zero opposite ω*, held fault_over_ms, is WRONG_WAY (fault.py: the drive runs
    # against its reference). Not lower: a rated load step at 20-100 rpm, which the drive rides
    # out, holds ŵ up to 313 rpm on the wrong side over 50 ms (the evaluation suite on table1)
    fault_rest_pu: float = 0.02  # speed (per unit w_base) below which the rotor counts as at
    # rest in the safe state: the short-circuit current |i| of that speed is the threshold
    fault_rest_ms: float = 100.0  # ms at rest before a restart is allowed
    # -- DC-link measurement (fw_ref/ctrl.py vdc_sample, vdc_update): the duties, the voltage
    # limit and the EMF observer's dead-time voltage follow the measured V_dc (low-passed over
    # 2^VDC_SHIFT ticks, 0.8 ms), as VESC, MESC and InstaSPIN do; below VDC_MIN_PU of nominal
    # the supervisor trips VDC_LOW (fault on), the reading is clamped to [VDC_MIN_PU,
    # VDC_MAX_PU]. False: the nominal V_dc (the controller as without it; the paper's setup).
    # On table1's campaign (128 cases, links at 85-100 %, the controller's model exact) the
    # link sag alone made 43 cases with a true lock loss against 2 without it
    vdc_sensor: bool = True

    def __post_init__(self) -> None:
        if self.vh_command not in vh_law.COMMAND_NAMES:
            raise ParameterError(
                f"ctrl.vh_command: {self.vh_command!r} unknown; allowed "
                f"{sorted(vh_law.COMMAND_NAMES)}"
            )
        if not 0.0 < self.vh_slew <= 16.0:
            raise ParameterError(f"ctrl.vh_slew: must be in (0, 16] V, got {self.vh_slew}")
        if self.policy not in vh_law.POLICY_NAMES:
            raise ParameterError(
                f"ctrl.policy: {self.policy!r} unknown; allowed {sorted(vh_law.POLICY_NAMES)}"
            )
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ParameterError(f"ctrl.{f.name}: must be finite, got {v!r}")
        if not 0.0 < self.vh_min <= self.vh_max <= 16.0:
            raise ParameterError(
                f"ctrl.vh_min/vh_max: need 0 < vh_min <= vh_max <= 16 V, got "
                f"{self.vh_min}, {self.vh_max}"
            )
        for name in ("vh_floor_v0", "vh_floor_vi"):
            if not getattr(self, name) >= 0.0:
                raise ParameterError(f"ctrl.{name}: must be >= 0 V, got {getattr(self, name)}")
        if not self.vh_floor_v0 + self.vh_floor_vi <= self.vh_max:
            raise ParameterError(
                f"ctrl.vh_floor_v0/vh_floor_vi: the floor at rated current, vh_floor_v0 + "
                f"vh_floor_vi = {self.vh_floor_v0 + self.vh_floor_vi} V, must not exceed vh_max "
                f"= {self.vh_max} V"
            )
        if not self.vh_min <= self.vh_fixed <= self.vh_max:
            raise ParameterError(
                f"ctrl.vh_fixed: must be within [vh_min, vh_max] = [{self.vh_min}, "
                f"{self.vh_max}] V, got {self.vh_fixed}"
            )
        for name in ("heur_va", "vesc_v_run", "vesc_v_max"):
            if not 0.0 <= getattr(self, name) <= 16.0:
                raise ParameterError(
                    f"ctrl.{name}: must be in [0, 16] V, got {getattr(self, name)}"
                )
        for name in ("heur_vi", "heur_vw"):  # either sign: a schedule may fall with load
            if not -16.0 <= getattr(self, name) <= 16.0:
                raise ParameterError(
                    f"ctrl.{name}: must be in [-16, 16] V, got {getattr(self, name)}"
                )
        positive = ("w_rated_rpm", "cur_bw_hz", "speed_bw_hz", "obs_bw_hz", "bpf_q", "bpf_h_q")
        positive += ("i_max_pu", "w_max_rpm", "tl_max_pu")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ParameterError(f"ctrl.{name}: must be > 0, got {getattr(self, name)}")
        if not 0 <= self.iq_filt_shift <= 15:
            raise ParameterError(f"ctrl.iq_filt_shift: must be in 0..15, got {self.iq_filt_shift}")
        if not (isinstance(self.tl_ff, bool) and isinstance(self.tl_ff_shift, int)):
            raise ParameterError("ctrl.tl_ff/tl_ff_shift: need true or false and an integer")
        if not 0 <= self.tl_ff_shift <= 15:
            raise ParameterError(
                f"ctrl.tl_ff_shift: must be in 0..15 (the load feed-forward's low-pass, 2^-shift"
                f" per slow task), got {self.tl_ff_shift}"
            )
        if not 1.0 <= self.speed_gain_emf <= 16.0:
            raise ParameterError(
                f"ctrl.speed_gain_emf: must be in [1, 16] (the speed PI's gain in the back-EMF"
                f" mode per unit of its HFI gain), got {self.speed_gain_emf}"
            )
        if not 0.0 <= self.speed_gain_db_rpm <= 1000.0:
            raise ParameterError(
                f"ctrl.speed_gain_db_rpm: must be in [0, 1000] rpm (the speed error without the"
                f" back-EMF mode's extra gain), got {self.speed_gain_db_rpm}"
            )
        actor_shift(self.actor_out_lsb)
        flags = ("startup", "lock_recovery", "handover", "emf_fade_hfi", "emf_psi_adapt", "su_lq")
        for name in flags:
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"ctrl.{name}: must be true or false")
        if not 0.0 < self.su_pulse_v <= 100.0:
            raise ParameterError(f"ctrl.su_pulse_v: must be in (0, 100] V, got {self.su_pulse_v}")
        if not 0.0 < self.su_pulse_pu <= 1.0:
            raise ParameterError(f"ctrl.su_pulse_pu: must be in (0, 1], got {self.su_pulse_pu}")
        if not (isinstance(self.su_sweeps, int) and 1 <= self.su_sweeps <= 8):
            raise ParameterError(f"ctrl.su_sweeps: an integer in 1..8, got {self.su_sweeps!r}")
        if not 0.0 <= self.su_thr < 1.0:
            raise ParameterError(f"ctrl.su_thr: must be in [0, 1), got {self.su_thr}")
        if not 0.0 < self.lock_err_rad < 0.5:
            raise ParameterError(f"ctrl.lock_err_rad: must be in (0, 0.5), got {self.lock_err_rad}")
        if not 0.0 < self.lock_emf_deg < 180.0:
            raise ParameterError(f"ctrl.lock_emf_deg: must be in (0, 180), got {self.lock_emf_deg}")
        for name in ("lock_tl_pu", "lock_v_pol", "lock_ms", "emf_v_lo", "emf_gain_hz"):
            if not getattr(self, name) > 0.0:
                raise ParameterError(f"ctrl.{name}: must be > 0, got {getattr(self, name)}")
        for name in ("emf_fade_ms",):
            if not getattr(self, name) > 0.0:
                raise ParameterError(f"ctrl.{name}: must be > 0, got {getattr(self, name)}")
        if not self.emf_pll_hz > 0.0:
            raise ParameterError(f"ctrl.emf_pll_hz: must be > 0, got {self.emf_pll_hz}")
        if not self.emf_v_max > 0.0:
            raise ParameterError(f"ctrl.emf_v_max: must be > 0 V, got {self.emf_v_max}")
        if not 0.0 <= self.emf_r_err <= 1.0:
            raise ParameterError(
                f"ctrl.emf_r_err: must be in [0, 1] (the relative R_s error the handover allows"
                f" for), got {self.emf_r_err}"
            )
        if not 0.0 <= self.emf_l_err < 1.0:
            raise ParameterError(
                f"ctrl.emf_l_err: must be in [0, 1) (the relative L_q error the back-EMF "
                f"observer allows for), got {self.emf_l_err}"
            )
        if not 0.0 < self.emf_psi_err <= 1.0:
            raise ParameterError(
                f"ctrl.emf_psi_err: must be in (0, 1] (the relative ψ_f error the back-EMF "
                f"observer's adaptation may take out), got {self.emf_psi_err}"
            )
        if not self.su_hold_ms >= 0.0:
            raise ParameterError(f"ctrl.su_hold_ms: must be >= 0, got {self.su_hold_ms}")
        if not self.lock_holdoff_ms >= 0.0:
            raise ParameterError(f"ctrl.lock_holdoff_ms: must be >= 0, got {self.lock_holdoff_ms}")
        if not self.emf_v_lo < self.emf_v_hi:
            raise ParameterError(
                f"ctrl.emf_v_lo/emf_v_hi: need emf_v_lo < emf_v_hi, got {self.emf_v_lo}, "
                f"{self.emf_v_hi}"
            )
        if not 0.0 <= self.emf_hyst_v < self.emf_v_lo:
            raise ParameterError(
                f"ctrl.emf_hyst_v: must be in [0, emf_v_lo = {self.emf_v_lo}) V, got "
                f"{self.emf_hyst_v}"
            )
        if self.injection not in ctrl.INJECTION_NAMES:
            raise ParameterError(
                f"ctrl.injection: {self.injection!r} unknown; allowed {sorted(ctrl.INJECTION_NAMES)}"
            )
        self._check_fault()
        if not isinstance(self.vdc_sensor, bool):
            raise ParameterError("ctrl.vdc_sensor: must be true or false")
        if not 1 <= self.demod_lpf_shift <= 15:
            raise ParameterError(
                f"ctrl.demod_lpf_shift: must be in 1..15, got {self.demod_lpf_shift}"
            )

    def _check_fault(self) -> None:
        """The fault reaction's fields: ParameterError naming the first invalid one."""
        if not isinstance(self.fault, bool):
            raise ParameterError("ctrl.fault: must be true or false")
        if not 0.0 < self.fault_excess_pu < self.fault_w_max_pu <= 4.0:
            raise ParameterError(
                f"ctrl.fault_excess_pu/fault_w_max_pu: need 0 < fault_excess_pu < fault_w_max_pu"
                f" <= 4, got {self.fault_excess_pu}, {self.fault_w_max_pu}"
            )
        if not (isinstance(self.fault_lock_n, int) and 1 <= self.fault_lock_n <= 100):
            raise ParameterError(
                f"ctrl.fault_lock_n: an integer in 1..100, got {self.fault_lock_n!r}"
            )
        if not 0.0 < self.fault_dis_deg < 180.0:
            raise ParameterError(
                f"ctrl.fault_dis_deg: must be in (0, 180), got {self.fault_dis_deg}"
            )
        if not 0.0 < self.fault_wrong_pu < self.fault_w_max_pu:
            raise ParameterError(
                f"ctrl.fault_wrong_pu: must be in (0, fault_w_max_pu = {self.fault_w_max_pu}),"
                f" got {self.fault_wrong_pu}"
            )
        if not 0.0 < self.fault_rest_pu < self.fault_excess_pu:
            raise ParameterError(
                f"ctrl.fault_rest_pu: must be in (0, fault_excess_pu = {self.fault_excess_pu}),"
                f" got {self.fault_rest_pu}"
            )
        for name in ("fault_over_ms", "fault_dis_ms", "fault_rest_ms"):
            if not 0.0 < getattr(self, name) <= 60_000.0:
                raise ParameterError(
                    f"ctrl.{name}: must be in (0, 60000] ms, got {getattr(self, name)}"
                )
        if not 0.0 <= self.fault_lock_gap_ms <= 60_000.0:
            raise ParameterError(
                f"ctrl.fault_lock_gap_ms: must be in [0, 60000] ms, got {self.fault_lock_gap_ms}"
            )

    def with_changes(self, **kw) -> CtrlPars:
        """Copy with some fields replaced (validated again)."""
        from dataclasses import replace

        return replace(self, **kw)


# what the paper's controller has not
PAPER_OFF = ("startup", "lock_recovery", "handover", "fault", "vdc_sensor", "hfi_v_pred")
VDC_SHIFT = 3  # the DC-link low-pass per tick, 2^-3: time constant 8 T_s (0.8 ms at 10 kHz)
VDC_MIN_PU = 0.5  # measured V_dc below this per unit of nominal: VDC_LOW (a broken sensor)
VDC_MAX_PU = 1.5  # upper clamp of the measured V_dc, per unit of nominal


def paper_setup(cp: CtrlPars) -> CtrlPars:
    """cp with the paper's controller setup (3.4): no start-up pulses (a known start angle),
    no lock-loss recovery, no back-EMF handover (the HF carrier steers at every speed), no
    fault reaction, no DC-link measurement (the nominal V_dc: the paper's plant has it, and
    the paper's numbers stay bit for bit with the link sensor's noise), no voltage prediction
    in the demodulator's input (hfi_v_pred, added after the learned results). The pipeline
    presets (pirlhfi/presets/) pin the same six fields off."""
    return cp.with_changes(**dict.fromkeys(PAPER_OFF, False))


def actor_shift(out_lsb: float) -> int:
    """k with out_lsb = 2^-(Q_V + k) V, 0 <= k <= vh_law.ACTOR_SHIFT_MAX: the right shift that
    turns the actor's output into Q10 V exactly; ParameterError for any other out_lsb."""
    k = -math.log2(out_lsb) - Q_V if out_lsb > 0 and math.isfinite(out_lsb) else -1.0
    if k != math.floor(k) or not 0 <= k <= vh_law.ACTOR_SHIFT_MAX:
        raise ParameterError(
            f"ctrl.actor_out_lsb: {out_lsb!r} V is not 2^-(10 + k) V with k in 0.."
            f"{vh_law.ACTOR_SHIFT_MAX} (the controller converts the actor output to Q10 V by "
            "a right shift)"
        )
    return int(k)


def _q(x: float, where: str, lo: int = -(1 << 31), hi: int = (1 << 31) - 1) -> int:
    """floor(x + 0.5) as int, checked against the field's integer range."""
    v = math.floor(x + 0.5)
    if not lo <= v <= hi:
        raise ParameterError(f"ctrl cfg {where}: {x!r} does not fit the integer range [{lo}, {hi}]")
    return v


def carrier_transfer(pars: SimPars) -> complex:
    """Complex gain (A/V) from the commanded d-axis carrier to the demodulator input (the
    tick-to-tick difference of the measured q current) per unit of sin(2 theta_err)/2 at the
    carrier frequency: (1 - z^-1) z^-delay (H_d - H_q) H_iir, where H_x is the exact
    zero-order-hold response of 1/(R_s + s L_x) and H_iir the sensors' first-order IIR (the
    band-pass has unity gain, zero phase there). Nominal parameters; linear magnetics."""
    m, t, s = pars.motor, pars.timing, pars.sensors
    z = np.exp(1j * 2.0 * math.pi * t.f_h * t.T_s)

    def h(L: float) -> complex:
        a = math.exp(-m.R_s * t.T_s / L)
        return (1.0 - a) / m.R_s / (z - a)

    a_iir = 1.0 - math.exp(-2.0 * math.pi * s.f_iir * t.T_s)
    h_iir = a_iir * z / (z - (1.0 - a_iir))
    delay = z ** (-pars.inverter.delay_periods)
    return complex((1.0 - 1.0 / z) * delay * (h(m.L_d) - h(m.L_q)) * h_iir)


def build_cfg(cp: CtrlPars, pars: SimPars, n: int = 1) -> np.ndarray:
    """n records of ctrl_cfg_t for tuning cp and the nominal drive pars."""
    m, t, inv, sen = pars.motor, pars.timing, pars.inverter, pars.sensors
    T_s = t.T_s
    bapt = 1.0 / speed_lsb(T_s)  # BAPT per rad/s (electrical)
    i_n = m.i_n
    k_torque = 1.5 * m.n_p * m.psi_f  # N·m/A at i_d = 0
    v_lim = inv.V_dc / math.sqrt(3.0)

    c = np.zeros(n, dtype=ctrl.ctrl_cfg_t)
    # current PIs: kp = w_c L, ki = w_c R_s (the zero cancels the R-L pole)
    w_c = 2.0 * math.pi * cp.cur_bw_hz
    for name, L in (("id_pi", m.L_d), ("iq_pi", m.L_q)):
        c[name]["kp"] = _q(w_c * L * 4096.0, f"{name}.kp")
        c[name]["ki"] = _q(w_c * m.R_s * T_s * 2.0**20, f"{name}.ki")
        c[name]["kp_shift"] = 12
        c[name]["ki_shift"] = 20
        c[name]["out_min"] = -_q(v_lim * 2**Q_V, "v_lim")
        c[name]["out_max"] = _q(v_lim * 2**Q_V, "v_lim")
    # speed PI on the electrical speed: plant gain n_p K_t / J (rad/s^2 per A)
    w_s = 2.0 * math.pi * cp.speed_bw_hz
    kp_w = w_s * m.J / (m.n_p * k_torque)  # A per rad/s
    ki_w = kp_w * w_s / 4.0  # A per rad/s per s
    if cp.tl_ff:  # the load estimate carries the load: the integrator only its model error
        ki_w *= TL_FF_KI_SHARE
    T_slow = t.n_slow * T_s
    i_max = cp.i_max_pu * i_n
    c["w_pi"]["kp"] = _q(kp_w * 2**Q_I / bapt * 2.0**24, "w_pi.kp")
    c["w_pi"]["ki"] = _q(ki_w * T_slow * 2**Q_I / bapt * 2.0**30, "w_pi.ki")
    c["w_pi"]["kp_shift"] = 24
    c["w_pi"]["ki_shift"] = 30
    c["w_pi"]["out_min"] = -_q(i_max * 2**Q_I, "i_max")
    c["w_pi"]["out_max"] = _q(i_max * 2**Q_I, "i_max")
    # band-pass and carrier
    b0, a1, a2 = bpf.coefficients(t.f_h, cp.bpf_q, T_s)
    c["bpf"]["b0"], c["bpf"]["a1"], c["bpf"]["a2"] = b0, a1, a2
    b0, a1, a2 = bpf.coefficients(t.f_h, cp.bpf_h_q, T_s)
    c["bpf_h"]["b0"], c["bpf_h"]["a1"], c["bpf_h"]["a2"] = b0, a1, a2
    c["carrier"]["inc"] = carrier.increment(t.f_h, T_s)
    # demodulator: reference phase and 1/|H| normalization
    h = carrier_transfer(pars)
    c["demod"]["k_norm"] = _q(2.0**17 / abs(h), "demod.k_norm", 1, (1 << 62))
    c["demod"]["phase_off"] = math.floor(np.angle(h) / (2 * math.pi) * 2.0**32 + 0.5) % (1 << 32)
    c["demod"]["lpf_shift"] = cp.demod_lpf_shift
    # observer, triple pole at -alpha
    al = 2.0 * math.pi * cp.obs_bw_hz
    c["obs"]["k_theta"] = _q(3.0 * al * T_s * 2.0**32 / (2.0 * math.pi), "obs.k_theta")
    c["obs"]["k_w"] = _q(3.0 * al**2 * T_s * bapt * 2.0, "obs.k_w")
    c["obs"]["k_acc"] = _q(m.n_p / m.J * T_s * bapt * 2.0**6, "obs.k_acc")
    c["obs"]["k_tl"] = _q(m.J / m.n_p * al**3 * T_s * 2.0**11, "obs.k_tl")
    c["obs"]["w_max"] = _q(cp.w_max_rpm * 2 * math.pi / 60 * m.n_p * bapt, "obs.w_max")
    c["obs"]["tl_max"] = _q(cp.tl_max_pu * m.T_n * 2**10, "obs.tl_max")
    # SVPWM
    c["svpwm"]["v_dc"] = _q(inv.V_dc * 2**Q_V, "svpwm.v_dc")
    c["svpwm"]["k_duty"] = _q(2.0**21 / inv.V_dc, "svpwm.k_duty")
    # amplitude law
    vq = 2.0**Q_V
    pol = vh_law.POLICY_NAMES[cp.policy]
    c["vh"]["policy"] = pol
    c["vh"]["vh_min"] = _q(cp.vh_min * vq, "vh_min")
    c["vh"]["vh_max"] = _q(cp.vh_max * vq, "vh_max")
    c["vh"]["vh_fixed"] = _q(cp.vh_fixed * vq, "vh_fixed")
    if pol == vh_law.VESC:
        c["vh"]["va"] = _q(cp.vesc_v_run * vq, "vesc_v_run")
        c["vh"]["vi"] = _q((cp.vesc_v_max - cp.vesc_v_run) * vq, "vesc_v_max")
    else:
        c["vh"]["va"] = _q(cp.heur_va * vq, "heur_va")
        c["vh"]["vi"] = _q(cp.heur_vi * vq, "heur_vi")
        c["vh"]["vw"] = _q(cp.heur_vw * vq, "heur_vw")
    c["vh"]["k_i"] = _q(2.0**30 / i_n, "vh.k_i")
    w_rated = cp.w_rated_rpm * 2 * math.pi / 60 * m.n_p * bapt
    c["vh"]["k_w"] = _q(2.0**40 / w_rated, "vh.k_w")
    c["vh"]["actor_shift"] = actor_shift(cp.actor_out_lsb)
    c["vh"]["cmd_mode"] = vh_law.COMMAND_NAMES[cp.vh_command]
    c["vh"]["cmd_center"] = _q(0.5 * (cp.vh_min + cp.vh_max) * vq, "vh command centre")
    c["vh"]["cmd_slew"] = _q(cp.vh_slew * vq, "vh_slew")
    c["vh"]["floor_v0"] = _q(cp.vh_floor_v0 * vq, "vh_floor_v0")
    c["vh"]["floor_vi"] = _q(cp.vh_floor_vi * vq, "vh_floor_vi")
    # ADC, timing, feed-forward constants
    lsb = 2.0 * sen.adc_range / 2**sen.adc_bits
    c["adc_offset"] = 1 << (sen.adc_bits - 1)
    c["adc_gain"] = _q(lsb * 2**Q_I * 2.0**16, "adc_gain")
    c["n_slow"] = t.n_slow
    c["k_avg"] = _q(2.0**16 / t.n_slow, "k_avg")
    c["v_lim"] = _q(v_lim * vq, "v_lim")
    c["k_ld"] = _q(m.L_d / bapt * 2.0**40, "k_ld")
    c["k_lq"] = _q(m.L_q / bapt * 2.0**40, "k_lq")
    c["k_psi"] = _q(m.psi_f / bapt * 2.0**34, "k_psi")
    c["k_t"] = _q(k_torque * 2.0**16, "k_t")
    c["k_rel"] = _q(1.5 * m.n_p * (m.L_d - m.L_q) * 2.0**24, "k_rel")
    c["k_tl_iq"] = _q(2.0**16 / k_torque, "k_tl_iq") if cp.tl_ff else 0
    c["tl_ff_shift"] = cp.tl_ff_shift
    c["k_w_emf"] = _q(256.0 * cp.speed_gain_emf, "speed_gain_emf")
    c["k_w_db"] = _q(cp.speed_gain_db_rpm * 2 * math.pi / 60 * m.n_p * bapt, "speed_gain_db_rpm")
    c["iq_filt_shift"] = cp.iq_filt_shift
    vpred = cp.hfi_v_pred and cp.injection == "sine"
    c["k_vpred"] = _q(T_s / m.L_q * 2.0**16, "k_vpred") if vpred else 0
    c["k_adv"] = _q((inv.delay_periods + 0.5) * 256.0, "k_adv")
    c["k_obs_w"] = _q(speed_lsb(T_s) * 2.0**6 * 2.0**30, "k_obs_w")
    _startup_cfg(c, cp, pars, bapt)
    c["injection"] = ctrl.INJECTION_NAMES[cp.injection]
    _fault_cfg(c, cp, pars, bapt)
    _vdc_cfg(c, cp, pars)
    c["sq"]["k_norm"] = _q(2.0**29 / square_transfer(pars), "sq k_norm", 1, 1 << 62)
    # the sign of the signal: the delay (one tick: the step seen now is this tick's sign's) and
    # the saliency (L_d < L_q: the current is larger along d)
    c["sq"]["pol"] = (1 if inv.delay_periods == 1 else -1) * (1 if m.L_d < m.L_q else -1)
    c["sq"]["lpf_shift"] = cp.demod_lpf_shift
    return c


def square_transfer(pars: SimPars) -> float:
    """A/V: the amplitude of the alternating estimated-q current the square wave (±1 V on
    alternate ticks along d) draws per unit of sin(2 theta_err), as the ADC sees it: g (h_d −
    h_q) / 1, h_x = (1 − α_x) / (R_s (1 + α_x)) the zero-order-hold response at f_s / 2 of
    1/(R_s + s L_x) (α_x = exp(−R_s T_s / L_x)), g = a / (2 − a) the sensors' IIR there. Nominal
    parameters; linear magnetics (sqdemod.py's k_norm = 2^29 / it)."""
    m, t, s = pars.motor, pars.timing, pars.sensors

    def h(L: float) -> float:
        a = math.exp(-m.R_s * t.T_s / L)
        return (1.0 - a) / (m.R_s * (1.0 + a))

    a_iir = 1.0 - math.exp(-2.0 * math.pi * s.f_iir * t.T_s)
    return a_iir / (2.0 - a_iir) * abs(h(m.L_d) - h(m.L_q))


TL_FF_KI_SHARE = 0.25  # the speed integrator's gain with the load feed-forward on (CtrlPars.tl_ff),
# a share of its gain without: the integrator then only takes out the load estimate's model
# error (K_t, friction, saturation), and during the estimate's lag after a load step it builds
# 4x less torque that it must give back once the estimate arrives (the overshoot of the other
# sign: 336 against 297 rpm after a 0 -> 0.5 T_n step at 259 rpm on table1)
SU_GAP_TICKS = 3  # ticks of current control to zero after each start-up pulse pair
LOCK_R_MARGIN = 0.2  # share of R_s the polarity check allows as R_s error (fw_ref/lockloss.py)
ZETA_EMF_PLL = 1.0 / math.sqrt(2.0)  # damping of the EMF observer's PLL
EMF_ANGLE_TOL_DEG = 20.0  # the back-EMF angle error from R_s's model error the handover allows
EMF_LOOP_GAIN = 0.5  # largest loop gain of the EMF observer's magnitude correction (fw_ref/emf.py)
EMF_PSI_SHIFT = 4  # the EMF observer's ψ_f adapts at 2^-4 of its correction's rate (fw_ref/emf.py)
EMF_PSI_I_SHARE = 0.25  # ... while |i| is below this share of the speed loop's current limit
EMF_L_MARGIN = 0.5  # share of the no-equilibrium L_q error at i_max the EMF observer may be above


def emf_l_q(cp: CtrlPars, pars: SimPars) -> float:
    """The L_q (H) the back-EMF observer uses (fw_ref/emf.py, the L_q it uses): the model's
    L_q / (1 + emf_l_err), the lowest L_q of a motor the model overestimates by at most
    emf_l_err, plus EMF_L_MARGIN of the L_q error ψ_f² / (4 (L_q − L_d) i_max²) beyond which
    the angle has no equilibrium at the speed loop's current limit i_max; at most the model's
    L_q (a motor without L_q > L_d has no such limit: the model's)."""
    m = pars.motor
    if m.L_q <= m.L_d:
        return m.L_q
    i_max = cp.i_max_pu * m.i_n
    bound = m.psi_f**2 / (4.0 * (m.L_q - m.L_d) * i_max**2)
    return min(m.L_q, m.L_q / (1.0 + cp.emf_l_err) + EMF_L_MARGIN * bound)


def startup_a2_ref(cp: CtrlPars, pars: SimPars, n_on: int) -> int:
    """The start-up pulses' |B_2| (fw_ref/startup.py, HF loop gain) the model predicts, Q10 A:
    1.5 n_sweeps |g_d − g_q| with g_x = (V / R_s)(1 − e^{−n_on T_s R_s / L_x}), the current
    rise of a pulse of su_pulse_v along axis x at standstill."""
    m = pars.motor
    t = n_on * pars.timing.T_s

    def g(L: float) -> float:
        return cp.su_pulse_v / m.R_s * -math.expm1(-t * m.R_s / L)

    return _q(1.5 * cp.su_sweeps * abs(g(m.L_d) - g(m.L_q)) * 2**Q_I, "su a2_ref", 0)


def startup_aq_ref(cp: CtrlPars, pars: SimPars, n_on: int) -> int:
    """Σ_j a_j − 2 |B_2| of the start-up pulses (fw_ref/startup.py, L_q) the model predicts,
    Q10 A: 6 n_sweeps times a pulse's current rise along q as the controller measures it, the
    RL response (R_s, L_q) to su_pulse_v less the dead time's 4/3 V_dc t_dead / T_s (every leg
    conducting, as at the six directions beyond i_dead), sampled each period through the
    sensors' first-order IIR (sim/sensors.py), after n_on periods."""
    m, T_s, inv = pars.motor, pars.timing.T_s, pars.inverter
    v = cp.su_pulse_v - 4.0 / 3.0 * inv.V_dc * inv.t_dead / T_s
    e = math.exp(-T_s * m.R_s / m.L_q)
    a = sensors.iir_coeff(pars)
    x = y = 0.0
    for _ in range(n_on):
        x = x * e + v / m.R_s * (1.0 - e)  # the current after each period (A)
        y += a * (x - y)  # as measured
    return _q(6 * cp.su_sweeps * y * 2**Q_I, "su aq_ref", 0)


def _startup_cfg(c: np.ndarray, cp: CtrlPars, pars: SimPars, bapt: float) -> None:
    """The cfg of start-up, back-EMF observer, handover and lock-loss detector (ctrl.py)."""
    m, t, inv = pars.motor, pars.timing, pars.inverter
    T_s, T_slow = t.T_s, t.n_slow * t.T_s
    c["startup_on"] = int(cp.startup)
    c["k_tl_hold"] = _q(2.0**16 / (1.5 * m.n_p * m.psi_f), "k_tl_hold")
    # the load feed-forward (tl_ff) holds a load on the shaft after the pulses by itself
    c["n_hold"] = 0 if cp.tl_ff else _q(cp.su_hold_ms * 1e-3 / T_slow, "su_hold_ms")
    su = c["su"]
    su["v_pulse"] = _q(cp.su_pulse_v * 2**Q_V, "su_pulse_v")
    su["n_on"] = max(1, _q(cp.su_pulse_pu * m.i_n * m.L_d / (cp.su_pulse_v * T_s), "su n_on"))
    su["n_gap"] = SU_GAP_TICKS
    su["k_gap"] = _q(0.5 * m.L_d / T_s * 2.0**16, "su k_gap")
    su["n_sweeps"] = cp.su_sweeps
    su["delay"] = inv.delay_periods
    su["thr"] = _q(cp.su_thr * 2**15, "su_thr")
    su["axis_off"] = 0 if m.L_d < m.L_q else 1 << 31
    # the pulses' predictions, 0 where no pulses run or their measurement is off
    gain_on = cp.startup and cp.su_gain
    su["a2_ref"] = startup_a2_ref(cp, pars, int(su["n_on"][0])) if gain_on else 0
    lq_on = cp.startup and cp.su_lq and m.L_d < m.L_q  # (Σ a_j − 2 |B_2|: the larger L)
    su["aq_ref"] = startup_aq_ref(cp, pars, int(su["n_on"][0])) if lq_on else 0
    e = c["emf"]
    e["k_ts"] = _q(T_s * 2.0**36, "emf k_ts")
    e["k_r"] = _q(m.R_s * 2.0**16, "emf k_r")
    e["k_lq"] = _q(emf_l_q(cp, pars) * 2.0**28, "emf k_lq")
    e["k_g"] = _q(math.pi * cp.emf_gain_hz * T_s / m.psi_f**2 * 2.0**16, "emf_gain_hz", 0, 1 << 24)
    e["psi_f"] = _q(m.psi_f * 2.0**30, "emf psi_f")
    e["x_max"] = min(_q(8.0 * m.psi_f * 2.0**30, "emf x_max", 0, 1 << 62), (1 << 31) - 1)
    w_n = 2.0 * math.pi * cp.emf_pll_hz
    e["pll_kp"] = _q(2.0 * ZETA_EMF_PLL * w_n * T_s * 2.0**16, "emf_pll_hz")
    e["pll_ki"] = _q((w_n * T_s) ** 2 * 2.0**16, "emf_pll_hz")
    e["w_max"] = c["obs"]["w_max"]
    e["delay"] = inv.delay_periods
    e["v_dt"] = _q(inv.V_dc * inv.t_dead / T_s * 2**Q_V, "emf v_dt")
    e["k_idead"] = _q(2.0**31 / (inv.i_dead * 2**Q_I), "emf k_idead")  # Q15 per Q10 A, Q16
    e["k_sal"] = _q((m.L_d - m.L_q) / m.psi_f * 2.0**20, "emf k_sal")
    # the loop-gain cap γ ψ_f² <= ρ |ω_e|, ρ = G_max ψ_f / (|L_q − L_d| I_max): (γ/2) T_s in
    # Q16 at most ρ / (2 ψ_f²) · |w| 2π / 2^32 · 2^16 = |w| (ρ π / ψ_f²) 2^-16 (ω_e T_s = w 2π / 2^32)
    rho = EMF_LOOP_GAIN * m.psi_f / (abs(m.L_q - m.L_d) * cp.i_max_pu * m.i_n)
    e["k_gw"] = _q(rho * math.pi / m.psi_f**2, "emf k_gw")
    e["psi_shift"] = EMF_PSI_SHIFT if cp.emf_psi_adapt else 0
    e["psi_lo"] = _q(m.psi_f / (1.0 + cp.emf_psi_err) * 2.0**30, "emf psi_lo")
    # at most 2 psi_f of the cfg (fw_emf_init's check; the rounding could pass it by 1 at err 1)
    e["psi_hi"] = min(_q(m.psi_f * (1.0 + cp.emf_psi_err) * 2.0**30, "emf psi_hi"),
                      2 * int(e["psi_f"][0]))  # fmt: skip
    e["i_psi"] = _q(EMF_PSI_I_SHARE * cp.i_max_pu * m.i_n * 2**Q_I, "emf i_psi")
    w_lo = cp.emf_v_lo / m.psi_f * bapt  # BAPT of the electrical speed with that back-EMF
    w_hi = cp.emf_v_hi / m.psi_f * bapt
    h = c["ho"]
    h["enabled"] = int(cp.handover)
    h["w_lo"] = _q(w_lo, "emf_v_lo")
    h["k_ramp"] = _q(handover.ONE / (w_hi - w_lo) * 2.0**16, "emf_v_hi")
    h["w_hyst"] = _q(cp.emf_hyst_v / m.psi_f * bapt, "emf_hyst_v")
    k_iw = cp.emf_r_err * m.R_s / (math.radians(EMF_ANGLE_TOL_DEG) * m.psi_f)  # rad/s per A
    h["k_iw"] = _q(k_iw * bapt / 2**Q_I * 2**16, "emf_r_err")
    h["w_rise_max"] = _q(max(cp.emf_v_max - cp.emf_v_hi, 0.0) / m.psi_f * bapt, "emf_v_max")
    h["slew"] = max(1, _q(handover.ONE * T_slow / (cp.emf_fade_ms * 1e-3), "emf_fade_ms"))
    h["fade_hfi"] = int(cp.emf_fade_hfi)
    lk = c["lock"]
    lk["enabled"] = int(cp.lock_recovery)
    lk["tl_trip"] = _q(cp.lock_tl_pu * m.T_n * 2**10, "lock_tl_pu")
    lk["e_trip"] = _q(cp.lock_err_rad * 2**15, "lock_err_rad")
    lk["emf_trip"] = _q(cp.lock_emf_deg / 360.0 * 2.0**32, "lock_emf_deg")
    lk["w_slow"] = _q(w_lo, "emf_v_lo")
    lk["n_trip"] = max(1, _q(cp.lock_ms * 1e-3 / T_slow, "lock_ms"))
    lk["n_holdoff"] = _q(cp.lock_holdoff_ms * 1e-3 / T_slow, "lock_holdoff_ms")
    lk["v_pol"] = _q(cp.lock_v_pol * 2**Q_V, "lock_v_pol")
    lk["r_marg"] = _q(LOCK_R_MARGIN * m.R_s * 2.0**16, "lock r_marg")
    lk["roll_age"] = min(1000, int(rollback_age_s(pars, cp) / T_slow))


def rollback_age_s(pars: SimPars, cp: CtrlPars) -> float:
    """s: the longest a trusted state stays usable by the detector's ROLLBACK (lockloss.py):
    its angle carried forward at its speed is off the rotor's by at most ½ n_p α t², α the
    largest acceleration, (i_max_pu T_n + T_n) / J (the torque limit and a rated load, the same
    way); within 90° e the HF signal pulls θ̂ back to θ (beyond it to θ + π, which POLARITY
    and TORQUE flip). Table 1: 8.4 ms."""
    m = pars.motor
    alpha = (cp.i_max_pu + 1.0) * m.T_n / m.J
    return math.sqrt(2.0 * (math.pi / 2.0) / (m.n_p * alpha))


def short_circuit_current(pars: SimPars, w_e: float) -> float:
    """A: |i| of the nominal machine shorted by the zero voltage vector, in steady state at the
    electrical speed w_e (rad/s): i_d = −ω² L_q ψ_f / D, i_q = −ω R_s ψ_f / D, D = R_s² + ω²
    L_d L_q (fault.py's safe state; linear magnetics)."""
    m = pars.motor
    d = m.R_s**2 + w_e**2 * m.L_d * m.L_q
    return m.psi_f * abs(w_e) * math.hypot(w_e * m.L_q, m.R_s) / d


def _fault_cfg(c: np.ndarray, cp: CtrlPars, pars: SimPars, bapt: float) -> None:
    """The cfg of the fault supervisor (fw_ref/fault.py), speeds from w_base = V_dc / (√3 ψ_f)."""
    m, t = pars.motor, pars.timing
    T_slow = t.n_slow * t.T_s
    w_base = pars.inverter.V_dc / (math.sqrt(3.0) * m.psi_f)  # rad/s electrical
    f = c["fault"]
    f["enabled"] = int(cp.fault)
    f["w_max"] = _q(cp.fault_w_max_pu * w_base * bapt, "fault_w_max_pu")
    f["w_excess"] = _q(cp.fault_excess_pu * w_base * bapt, "fault_excess_pu")
    f["n_over"] = max(1, _q(cp.fault_over_ms * 1e-3 / T_slow, "fault_over_ms"))
    f["n_lock"] = cp.fault_lock_n
    f["lock_gap"] = _q(cp.fault_lock_gap_ms * 1e-3 / T_slow, "fault_lock_gap_ms")
    f["dis_trip"] = _q(math.radians(cp.fault_dis_deg) * 2**15, "fault_dis_deg")
    f["n_dis"] = max(1, _q(cp.fault_dis_ms * 1e-3 / T_slow, "fault_dis_ms"))
    i_rest = short_circuit_current(pars, cp.fault_rest_pu * w_base)
    f["i_rest"] = max(1, _q(i_rest * 2**Q_I, "fault_rest_pu", 1, 1 << 20))
    f["n_rest"] = max(1, _q(cp.fault_rest_ms * 1e-3 / T_slow, "fault_rest_ms"))
    f["w_wrong"] = max(1, _q(cp.fault_wrong_pu * w_base * bapt, "fault_wrong_pu"))


def _vdc_cfg(c: np.ndarray, cp: CtrlPars, pars: SimPars) -> None:
    """The cfg of the DC-link measurement (fw_ref/ctrl.py vdc_*): the ADC of sim/sensors.py
    (vdc_lsb V per code: the nominal link is code 2^(bits-1), exact), the low-pass, the trip
    and clamp levels."""
    v_nom = pars.inverter.V_dc
    c["vdc_on"] = int(cp.vdc_sensor)
    c["vdc_gain"] = _q(sensors.vdc_lsb(pars) * 2**Q_V * 2.0**16, "vdc_gain", 1)
    c["vdc_shift"] = VDC_SHIFT
    c["vdc_min"] = _q(VDC_MIN_PU * v_nom * 2**Q_V, "vdc_min")
    c["vdc_max"] = _q(VDC_MAX_PU * v_nom * 2**Q_V, "vdc_max")


def build_cfgs(cp: CtrlPars | Sequence[CtrlPars], pars: SimPars, n: int) -> np.ndarray:
    """n records of ctrl_cfg_t: one CtrlPars for every motor, or a sequence of n (one each)."""
    if isinstance(cp, CtrlPars):
        return build_cfg(cp, pars, n)
    if len(cp) != n:
        raise ParameterError(f"ctrl cfg: {len(cp)} CtrlPars for {n} motors")
    return np.concatenate([build_cfg(c, pars, 1) for c in cp])
