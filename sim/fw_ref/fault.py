"""Fault supervisor: four trips to a latched safe state; C twin ``fw_fault.c``. Run once per
slow task (1 ms) by the controller (ctrl.slow_step, outside DETECT: the start-up pulses hold the
estimate). A fifth code, VDC_LOW, is latched by the controller itself (ctrl.vdc_update, in
every mode, ``latch``): the measured DC-link voltage below cfg vdc_min (a broken sensor or a
collapsed link: the modulator cannot apply the commanded voltage).

Trips, each on ``n_*`` consecutive slow tasks (the first to reach its count wins, in this order):
- OVERSPEED: the block mean |ŵ| above w_max (an absolute limit), or above |ω*| + w_excess
  (the speed well above the reference's magnitude: a drive pushed by a torque of the wrong
  sign, e.g. a lock at θ + π under load, runs away from its reference).
- LOCK_UNRECOVERED: the lock-loss detector (lockloss.py, read through its ``events`` counter)
  acted n_lock times, each within lock_gap slow tasks of the one before: its re-alignments do
  not hold. (The detector acts at most once per slow task.)
- DISAGREE: the HFI and the EMF angle disagree: d = |e_HFI − (1 − b) e_EMF| > dis_trip while
  both are meaningful, i.e. the handover weight b is strictly between 0 and ONE (the EMF
  observer is released, the carrier is on). e_HFI is the demodulator's error (Q15 rad, ≈ θ_HFI
  − θ̂ times (1 − b): the carrier fades, its normalization does not), e_EMF = θ_EMF − θ̂ (Q15
  rad, saturated to ±1 rad), so d ≈ (1 − b) |θ_HFI − θ_EMF|.
- WRONG_WAY: the block mean ŵ beyond w_wrong on the side of zero opposite the reference's
  (ω* > 0 and ŵ < −w_wrong, or ω* < 0 and ŵ > w_wrong) on n_over slow tasks, counted while
  ŵ stays on that side of zero: beyond w_wrong +1, between 0 and w_wrong the count holds, on
  the reference's side of zero (or ω* = 0) it restarts. (A count that restarted at w_wrong
  missed a drive wandering about −w_wrong: the campaign's saturated:0, whose ŵ crossed −441 rpm
  back and forth while it ran backwards.) The drive runs against its reference. OVERSPEED compares
  magnitudes and misses it: measured on Table 1 with the controller's R_s 20-30 % above the plant's
  (700-900 rpm, 3-5 N·m), the back-EMF observer's angle ends 34-46° e off, the torque falls to the
  load's and the rotor turns at −520 to −780 rpm against the reference (|ŵ| below |ω*| + w_excess;
  9 of 18 such runs without any trip, the others LOCK_UNRECOVERED), with ŵ, the back-EMF and the
  load estimate all consistent with that rotation, so the lock-loss detector sees nothing wrong:
  POLARITY compares the estimate with its own back-EMF (same sign here), TORQUE sees T_L_hat 11.5
  N·m < 1.5 T_n. The one signal that contradicts is the reference: the speed PI at its current
  limit toward ω* while ŵ stays on the other side of zero. (With w_wrong = w_excess, the default,
  both trips ask the same: ŵ more than w_excess outside the interval between 0 and ω*. Legitimate
  excursions to the wrong side: a rated load step at 20-100 rpm holds ŵ up to 313 rpm there over 50
  ms on Table 1, the range set at most 139 rpm (its provoked lock loss, on the four presets).)

Safe state (ctrl.py, mode FAULT): the zero voltage vector, latched (all three duties at 50 %;
a port may hold the three low-side switches on instead: the same zero vector without
switching). The choice, for a drive without a position sensor whose estimate has just been
found wrong:
- it needs no angle: the zero vector is zero in every frame, so no command can turn into torque
  of the wrong sign (any current command in a frame that is off by up to π could drive the rotor
  either way);
- it always brakes: with v = 0 the machine takes no electrical power, so in steady state the
  shaft power T_e ω_m = −R_s |i|² <= 0 (an active short circuit); the steady current is below
  the short-circuit current ψ_f / L_d at every speed (50 A on Table 1, I_n = 55.6 A); a load
  that pulls the rotor on is held at the speed where the drag balances it, as long as it is
  below the drag's peak (4.7 N·m at 1,570 rpm on Table 1: the half load 5 N·m is above it):
  a larger overhauling (hanging) load needs a holding brake, engaged on the fault code, since
  no torque can be applied the right way without the angle;
- "coast" (all six switches off) is currents to zero only while the line-to-line back-EMF peak
  √3 ψ_f ω_e stays below V_dc: above ω_e = V_dc / (√3 ψ_f) (2,200 rpm on Table 1, the no-load
  speed of the linear voltage limit) the diodes rectify the back-EMF into the DC link, an
  uncontrolled braking current that pumps the link up; the zero vector stays a controlled
  short at any speed. (A motor whose ψ_f / L_d exceeds its thermal current should coast
  instead; the plant model has no gates-off state.)

Restart (ctrl.restart): only from the safe state and only once the rotor is at rest: the
short-circuit current grows with the speed (ψ_f ω_e / |R_s + j ω_e L|), so |i| below i_rest on
n_rest consecutive slow tasks means the rotor turns slower than the speed i_rest stands for
(ctrl_pars: CtrlPars.fault_rest_pu, short_circuit_current); then a full re-initialization
(ctrl.init), which starts with the start-up pulses (DETECT) and needs the rotor at rest.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round
from pirlhfi.sim.fw_ref.status import ERR_FAULT, OK

NONE = 0  # fault code: no fault
OVERSPEED = 1
LOCK_UNRECOVERED = 2
DISAGREE = 3
WRONG_WAY = 4
VDC_LOW = 5  # the measured DC-link voltage below the controller's vdc_min (ctrl.vdc_update)
NAMES = {NONE: "none", OVERSPEED: "overspeed", LOCK_UNRECOVERED: "lock unrecovered"}
NAMES |= {DISAGREE: "estimator disagreement", WRONG_WAY: "wrong way", VDC_LOW: "dc link low"}
ONE = 1 << 15  # handover weight of the EMF angle alone (handover.ONE)

fault_cfg_t = np.dtype(
    [
        ("enabled", np.int32),  # 1: supervise; 0: never trip (the controller as without it)
        ("w_max", np.int32),  # |w_hat| trip, BAPT (> 0)
        ("w_excess", np.int32),  # |w_hat| - |w_ref| trip, BAPT (> 0)
        ("n_over", np.int32),  # consecutive slow tasks of OVERSPEED, >= 1
        ("n_lock", np.int32),  # lock-loss actions in a run that trips LOCK_UNRECOVERED, >= 1
        ("lock_gap", np.int32),  # slow tasks within which an action continues the run, >= 0
        ("dis_trip", np.int32),  # |e_HFI - (1 - b) e_EMF| trip, Q15 rad (> 0)
        ("n_dis", np.int32),  # consecutive slow tasks of DISAGREE, >= 1
        ("i_rest", np.int32),  # |i| below which the rotor counts as at rest (safe state), Q10 A
        ("n_rest", np.int32),  # consecutive slow tasks at rest before a restart, >= 1
        ("w_wrong", np.int32),  # ŵ beyond this against the reference's sign trips, BAPT (> 0)
    ],
    align=True,
)

fault_state_t = np.dtype(
    [
        ("code", np.int32),  # NONE, or the latched trip (the outputs' fault code)
        ("n_over", np.int32),  # slow tasks the OVERSPEED condition has held
        ("n_dis", np.int32),  # slow tasks the DISAGREE condition has held
        ("n_lock", np.int32),  # lock-loss actions in the current run
        ("since", np.int32),  # slow tasks since the last action (counted up to lock_gap + 1)
        ("events", np.int32),  # the lock-loss event counter as last seen
        ("n_rest", np.int32),  # slow tasks at rest in the safe state
        ("n_wrong", np.int32),  # slow tasks beyond w_wrong since ŵ left the reference's side
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Clear the fault and the counters; status.ERR_FAULT if an enabled cfg is out of range."""
    s.code = NONE
    s.n_over = 0
    s.n_dis = 0
    s.n_lock = 0
    s.since = 0
    s.events = 0
    s.n_rest = 0
    s.n_wrong = 0
    if c.enabled != 0 and c.enabled != 1:
        return np.int64(ERR_FAULT)
    bad = c.w_max <= 0 or c.w_excess <= 0 or c.n_over < 1 or c.n_lock < 1
    bad = bad or c.lock_gap < 0 or c.lock_gap >= (1 << 30) or c.dis_trip <= 0 or c.n_dis < 1
    bad = bad or c.i_rest <= 0 or c.i_rest > (1 << 20) or c.n_rest < 1 or c.w_wrong <= 0
    if c.enabled == 1 and bad:
        return np.int64(ERR_FAULT)
    return np.int64(OK)


@_jit
def step(s, c, w_hat, w_ref, events, e_hfi, e_emf, weight) -> np.int64:
    """One slow task: w_hat the block mean of the speed estimate and w_ref the reference (BAPT),
    events the lock-loss detector's action counter, e_hfi the demodulator's error and e_emf =
    θ_EMF − θ̂ (Q15 rad), weight the handover weight (Q15); returns the trip (NONE, OVERSPEED,
    LOCK_UNRECOVERED, DISAGREE, WRONG_WAY), latched in s.code when not NONE."""
    w = abs(np.int64(w_hat))
    over = w > c.w_max or w > abs(np.int64(w_ref)) + np.int64(c.w_excess)
    s.n_over = s.n_over + 1 if over else 0
    wr = np.int64(w_ref)
    wrong = (wr > 0 and w_hat < -c.w_wrong) or (wr < 0 and w_hat > c.w_wrong)
    right_side = wr == 0 or (wr > 0 and w_hat >= 0) or (wr < 0 and w_hat <= 0)
    s.n_wrong = s.n_wrong + 1 if wrong else (0 if right_side else s.n_wrong)
    if events != s.events:
        s.n_lock = s.n_lock + 1 if s.n_lock > 0 and s.since <= c.lock_gap else 1
        s.since = 0
        s.events = events
    elif s.since <= c.lock_gap:
        s.since = s.since + 1
    dis = False
    if weight > 0 and weight < ONE:
        d = np.int64(e_hfi) - rshift_round(np.int64(e_emf) * (ONE - np.int64(weight)), 15)
        dis = abs(d) > c.dis_trip
    s.n_dis = s.n_dis + 1 if dis else 0
    code = NONE
    if s.n_over >= c.n_over:
        code = OVERSPEED
    elif s.n_lock >= c.n_lock:
        code = LOCK_UNRECOVERED
    elif s.n_dis >= c.n_dis:
        code = DISAGREE
    elif s.n_wrong >= c.n_over:
        code = WRONG_WAY
    if code != NONE:
        latch(s, code)
    return np.int64(code)


@_jit
def latch(s, code) -> None:
    """Latch the trip code (not NONE) and restart the count at rest."""
    s.code = code
    s.n_rest = 0


@_jit
def rest(s, c, i_al, i_be) -> None:
    """One slow task in the safe state: count it at rest when |i| of the measured current
    (i_al, i_be, Q10 A) is below i_rest, else restart the count."""
    i2 = np.int64(i_al) * np.int64(i_al) + np.int64(i_be) * np.int64(i_be)
    lim = np.int64(c.i_rest)
    s.n_rest = min(s.n_rest + 1, c.n_rest) if i2 < lim * lim else 0


@_jit
def restart_ok(s, c) -> bool:
    """True if a fault is latched and the rotor has been at rest for n_rest slow tasks."""
    return s.code != NONE and s.n_rest >= c.n_rest
