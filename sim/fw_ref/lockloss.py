"""Lock-loss detection: which re-acquisition the controller needs, from signals it has; C twin
``fw_lockloss.c``. Run once per slow task (1 ms).

Four conditions, each must hold on n_trip consecutive slow tasks:
- POLARITY: the back-EMF seen in the estimated frame, e_q = v_q − R_s i_q (block means, Q10
  V), has the wrong sign: e_q sign(ŵ) < −(|ŵ ψ_f| / 2 + r_marg |i_q|) while |ŵ ψ_f| > v_pol.
  Locked at θ + π (the HF signal is periodic in 2θ, so the demodulator sees no error there)
  the estimated frame is turned by π and e_q = −ŵ ψ_f; r_marg (a share of R_s) keeps an R_s
  error under braking current from tripping it. Action FLIP (θ̂ += π) while the HF carrier
  steers (weight < ONE); RESEED in the EMF region.
- TORQUE: |T_L_hat| > tl_trip. Locked at θ + π the torque acts against its command; the load
  observer explains the wrong acceleration by a load of about 2 T_e_hat + T_L, beyond any
  real load (the slower backstop of POLARITY). Action as POLARITY.
- TRACKING: the block mean of |e_HFI| > e_trip while the carrier dominates (weight < ONE / 2):
  the observer no longer follows the HF signal. Action ROLLBACK when the controller holds a
  trusted state (``trusted``: the estimate at the start of the last block that passed every
  check, ctrl.py ``snap_ok``), else REACQUIRE (the start-up pulses) below w_slow, else RESEED.
  ROLLBACK: the observer restarts from that state, its angle carried forward at its speed, and
  the speed loop from its integrator and load estimate of then. Measured on the range set's
  provoked lock loss (table1): the estimate's jump saturates e_HFI for 4.5 ms, the observer's
  speed runs up to 1,240 rpm (the rotor at 50 rpm), the blend starts and the EMF observer is
  released with that speed, so RESEED put θ̂ 93° e off with ŵ at +360 rpm and the integrators
  at zero: the speed loop braked, the load ran the rotor back to −566 rpm. The angle carried
  forward over t is off the rotor's by at most ½ n_p α t², α = (T_max + |T_L|) / J: on Table 1
  with the torque limit and a rated load against the motion (22 N·m, 0.002 kg m²) 45° e at the
  6 ms the action comes after (measured: 1° e), 90° e, the HF signal's capture range, at 8.4
  ms, which sets roll_age (ctrl_pars.rollback_age_s); an older state is not used.
- EMF: |θ_EMF − θ̂| > emf_trip while the EMF angle is blended in (weight > 0). Action RESEED
  (θ̂, ŵ from the EMF observer) in the EMF region (weight ONE: the carrier is off, nothing
  contradicts the EMF angle); PIN while the carrier is on (weight < ONE): the EMF observer
  restarts from θ̂, ŵ (emf.pin) and θ̂ stays. There the EMF angle is the less trustworthy of
  the two: the HF signal locates the axis (TRACKING checks that), the side of it is checked
  by POLARITY from θ̂'s own back-EMF e_q (armed in the whole blend when v_pol < emf_v_lo −
  emf_hyst_v), and the EMF observer is at its weakest there, at the lowest back-EMF it is
  used at and under load. Measured on hub48 before the EMF observer's gain cap (emf.py): its
  error grew from 1 to 135° e in 40 ms, the blend pulled θ̂ 30° off, and RESEED put θ̂ at
  θ + 161°, a θ + π lock the speed loop drove backwards to −716 rpm.
After an action the detector waits n_holdoff slow tasks (the estimates settle) before it
counts again; ``events`` counts the actions (the outputs' lock-loss event counter).
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round
from pirlhfi.sim.fw_ref.status import ERR_LOCK, OK

NONE = 0
FLIP = 1
REACQUIRE = 2
RESEED = 3
PIN = 4  # the EMF observer restarts from θ̂, ŵ (θ̂ kept)
ROLLBACK = 5  # the estimate and the speed loop restart from the last trusted state
ONE = 1 << 15  # handover weight of the EMF angle alone (handover.ONE)

lockloss_cfg_t = np.dtype(
    [
        ("enabled", np.int32),  # 1: detect and recover; 0: never act
        ("tl_trip", np.int32),  # |T_L_hat| trip, Q10 N·m
        ("e_trip", np.int32),  # block mean |e_HFI| trip, Q15 rad
        ("emf_trip", np.int32),  # |θ_EMF − θ̂| trip, binary angle (< 2^31)
        ("w_slow", np.int32),  # |w_hat| below which REACQUIRE, not RESEED, BAPT
        ("n_trip", np.int32),  # consecutive slow tasks a condition must hold, >= 1
        ("n_holdoff", np.int32),  # slow tasks without detection after an action, >= 0
        ("v_pol", np.int32),  # |ŵ ψ_f| above which POLARITY is checked, Q10 V
        ("r_marg", np.int32),  # R_s share of the POLARITY margin, Q16 Ω
        ("roll_age", np.int32),  # slow tasks a trusted state stays usable by ROLLBACK (0..1000;
        # 0: never), ctrl_pars: the carried-forward angle within 90° e of the rotor's
    ],
    align=True,
)

lockloss_state_t = np.dtype(
    [
        ("n_pol", np.int32),  # slow tasks the POLARITY condition has held
        ("n_tl", np.int32),  # slow tasks the TORQUE condition has held
        ("n_e", np.int32),  # slow tasks the TRACKING condition has held
        ("n_emf", np.int32),  # slow tasks the EMF condition has held
        ("holdoff", np.int32),  # slow tasks left without detection
        ("events", np.int32),  # actions taken since init (lock losses detected)
        ("last", np.int32),  # the last action: NONE, FLIP, REACQUIRE, RESEED, PIN or ROLLBACK
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """Zero the counters; status.ERR_LOCK if an enabled cfg is out of range."""
    s.n_pol = 0
    s.n_tl = 0
    s.n_e = 0
    s.n_emf = 0
    s.holdoff = 0
    s.events = 0
    s.last = NONE
    if c.enabled != 0 and c.enabled != 1:
        return np.int64(ERR_LOCK)
    if c.enabled == 1 and (c.tl_trip <= 0 or c.e_trip <= 0 or c.n_trip < 1):
        return np.int64(ERR_LOCK)
    if c.enabled == 1 and (c.emf_trip <= 0 or c.w_slow < 0 or c.n_holdoff < 0):
        return np.int64(ERR_LOCK)
    if c.enabled == 1 and (c.v_pol <= 0 or c.r_marg < 0):
        return np.int64(ERR_LOCK)
    if c.enabled == 1 and (c.roll_age < 0 or c.roll_age > 1000):
        return np.int64(ERR_LOCK)
    return np.int64(OK)


@_jit
def emf_action(weight) -> np.int64:
    """The action of the EMF condition at the handover weight (Q15): RESEED in the EMF region
    (weight ONE), PIN while the carrier is on."""
    return np.int64(RESEED if weight >= ONE else PIN)


@_jit
def step(s, c, e_abs, tl, w_hat, emf_diff, weight, e_q, v_emf, i_q, trusted) -> np.int64:
    """One slow task: e_abs the block mean of |e_HFI| (Q15 rad), tl = T_L_hat (Q10 N·m), w_hat
    (BAPT), emf_diff = θ_EMF − θ̂ (binary angle, int32), weight the handover weight (Q15),
    e_q = v_q − R_s i_q and v_emf = ŵ ψ_f (Q10 V), i_q the block mean (Q10 A), trusted 1 when
    the controller holds a trusted state to roll back to (at most roll_age old; else 0);
    returns the action (NONE, FLIP, REACQUIRE, RESEED, PIN, ROLLBACK)."""
    if c.enabled == 0:
        return np.int64(NONE)
    if s.holdoff > 0:
        s.holdoff = s.holdoff - 1
        return np.int64(NONE)
    v = abs(np.int64(v_emf))
    marg = (v >> np.int64(1)) + rshift_round(abs(np.int64(i_q)) * np.int64(c.r_marg), 16)
    e_fwd = np.int64(e_q) if v_emf >= 0 else -np.int64(e_q)
    s.n_pol = s.n_pol + 1 if v > c.v_pol and e_fwd < -marg else 0
    s.n_tl = s.n_tl + 1 if abs(np.int64(tl)) > c.tl_trip else 0
    s.n_e = s.n_e + 1 if np.int64(e_abs) > c.e_trip and weight < ONE // 2 else 0
    s.n_emf = s.n_emf + 1 if weight > 0 and abs(np.int64(emf_diff)) > c.emf_trip else 0
    act = NONE
    if s.n_emf >= c.n_trip:
        act = emf_action(weight)
    elif s.n_pol >= c.n_trip or s.n_tl >= c.n_trip:
        act = FLIP if weight < ONE else RESEED
    elif s.n_e >= c.n_trip and trusted != 0:
        act = ROLLBACK
    elif s.n_e >= c.n_trip:
        act = REACQUIRE if abs(np.int64(w_hat)) < c.w_slow else RESEED
    if act != NONE:
        s.events = s.events + 1
        s.last = act
        s.holdoff = c.n_holdoff
        s.n_pol = 0
        s.n_tl = 0
        s.n_e = 0
        s.n_emf = 0
    return np.int64(act)
