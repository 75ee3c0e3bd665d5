"""Carrier amplitude law V_h = clip(V_h + dV_h, max(V_h_min, V_floor(|i_q|)), V_h_max), run
every 1 ms; C twin ``fw_vh_law.c``.

dV_h comes from the selected policy (cfg.policy):
- FIXED: dV_h = V_fixed - V_h (V_h stays at V_fixed).
- HEURISTIC: the schedule's target (``schedule_target``) V_a + V_i min(|i_q|/I_n, 1) - V_w
  min(|w|/w_n, 1) clipped to [V_h_min, V_h_max], and dV_h = target - V_h. More
  amplitude under load (the q-axis saturates and the current loop's disturbance on the HF
  signal grows with current, so the same angle SNR needs a larger signal, and the added
  copper loss is small against the load loss), less at speed (the carrier eats voltage
  headroom and the inertia filters more of the angle noise into small speed ripple).
- VESC: target = V_run + (V_max_vesc - V_run) min(|i_q|/I_n, 1), the open-loop linear load
  schedule of the VESC firmware (utils_map(|iq|, 0, I_max, voltage_run, voltage_max)).
- EXTERNAL: the command vh_cmd of the controller input (the RL agent during training).
- ACTOR: the command of the embedded actor (sim/fw_ref/mlp.py) on the controller's own
  observation, run by ctrl's slow task; its int32 output y is in LSBs of 2^-(Q_V + actor_shift)
  V (the export's out_lsb) and ``actor_cmd`` converts it exactly: rshift_round(y, actor_shift)
  (actor_shift = 0, the export default out_lsb = 2^-10 V: the output is already Q10 V).
The command of EXTERNAL and ACTOR (``command_dvh``), per cfg.cmd_mode: DELTA, dV_h = cmd (the
paper's action); TARGET, the target V_h = cmd_center + cmd, approached at most cmd_slew per slow
task: dV_h = clamp(cmd_center + cmd − V_h, −cmd_slew, cmd_slew). A target action cannot drift
to a bound by integrating a small bias; its rate limit is the controller's. SCHEDULE, the
command is a correction to the heuristic's schedule: the target V_h = schedule_target(|i_q|,
|w|) + corr, where the correction corr (state) approaches cmd at most cmd_slew per slow task and
the schedule part follows the operating point at once, as HEURISTIC does. A zero command is
then the heuristic on every slow task, so an actor that starts at zero starts as the tuned
schedule (train/headroom.py fit_schedule). (Slewing the whole target instead made the zero
command lag the schedule on load steps: on ipm48, V_i −0.62 V, it cost 0.65 % more than
HEURISTIC on the full suite, docs/results/deployed-18us at 7fdec2e.)
ctrl.step selects the source, ``step(s, c, dvh, i_q)`` only clips.

The floor (``floor_vh``), a margin from the lock-loss cliff, for every policy:
V_floor = floor_v0 + floor_vi min(|i_q| / I_n, 1), |i_q| the slow task's block mean (CtrlPars
vh_floor_v0, vh_floor_vi; both 0, the default, leave vh_min alone: the law as without a floor).
Why this form: the demodulator's signal is the q current the carrier draws along the wrong
axis, V_h (L_q - L_d) / (2 w_h L_d L_q) sin(2 theta_err) (0.037 A/V on table1); as the
demodulator sees it (the tick-to-tick difference, the hold and the sensor filter included:
ctrl_pars.carrier_transfer) |H| = 0.055 A/V on table1, 0.263 A/V on ipm48. Against it two
disturbances: the current-sensor noise and ADC quantization (sigma_i = 0.02 A, LSB 0.049 A;
independent of the operating point) and what the load current puts into the carrier band (the
current loop's and the speed loop's response to the angle noise, the i_q ripple through the
notch: in proportion to |i_q|). For a fixed
signal-to-disturbance ratio the carrier needs V_h >= (a sigma + b |i_q|) / |H|: a constant plus
a term linear in |i_q|. Speed adds nothing measurable below the handover (the cliff at 500 rpm
is within one grid step of the one at 20-100 rpm), so there is no speed term.
Measured (fixed policy, paper setup: no lock recovery or handover; 0.85 s steady points, scored
from 0.35 s; speeds 0, 20, 50, 100, 250, 500 rpm x loads 0, 25, 50, 75, 100 % T_n capped by the
voltage limit; noise seeds 0, 1, 2; lock lost: |theta_err| > 45 deg e at any sample): the
smallest constant V_h at which no seed of any speed loses lock (and none above it does), per
load, worst speed first:

| load (% T_n)  | 0    | 25   | 50   | 75   | 100  |
|---------------|------|------|------|------|------|
| table1 (V)    | 1.2  | 1.1  | 1.1  | 1.3  | 1.4  |
| ipm48 (V)     | 0.35 | 0.35 | 0.4  | 0.35 | 0.4  |

(grids 0.1 V on table1, 0.05 V on ipm48). The no-load points lose lock by noise spikes (RMS
error 9-12 deg e at 1.0-1.1 V on table1), the loaded ones by running away (RMS ~100 deg e).
Upper envelopes: table1 1.2 + 0.2 |i_q|/I_n V; ipm48 0.4 V flat. Times a margin of 1.2, the
recommended floors: table1 vh_floor_v0 = 1.44 V, vh_floor_vi = 0.24 V; ipm48 0.48 V, 0 V. In
signal terms (times |H|): the load term is 0.011 A of carrier signal at rated current on
table1, which on ipm48 (|H| 4.8 times larger, I_n 1.2 times) would be 0.05 V, within one grid
step: consistent with its flat cliff. The constant term is 0.065 A of signal on table1 and
0.09-0.11 A on ipm48 (3-5 sigma_i): the same order but not one number, so each drive takes
its own measured V_0.
The floor is the last limit before vh_max, after every policy (a schedule's parameters can reach
below the cliff as well as an actor can: heur_vi < 0, a fixed V_h under it; one clip for all
keeps it one rule). It bounds V_h, the HFI amplitude; the handover still fades the applied
carrier above the back-EMF band (ctrl.py vh_app), where the angle no longer comes from it.
Whatever an actor (float, the integer export, or the C one, which differs from the float actor
by at most the export's fixed_vs_float.bound_V) or an external agent commands, V_h >= V_floor
holds on every slow task (and V_floor <= vh_max: init refuses floor_v0 + floor_vi > vh_max, as
CtrlPars does). The actor's C-vs-float bound therefore needs no room in the floor: it moves V_h
only above it. An actor is trained under the clip, so the floor travels in its contract
(sim/actor_contract.py).
All voltages Q10 V; |i_q| in Q10 A; |w| in BAPT.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round
from pirlhfi.sim.fw_ref.status import ERR_VH, OK

FIXED = 0
HEURISTIC = 1
VESC = 2
EXTERNAL = 3
ACTOR = 4
POLICY_NAMES = {"fixed": FIXED, "heuristic": HEURISTIC, "vesc": VESC, "external": EXTERNAL}
POLICY_NAMES["actor"] = ACTOR
ACTOR_SHIFT_MAX = 20  # finest actor output LSB: 2^-(Q_V + 20) V
CMD_DELTA = 0  # the command is dV_h
CMD_TARGET = 1  # the command is the target V_h minus cmd_center
CMD_SCHEDULE = 2  # the command is the target V_h minus the schedule's (schedule_target)
COMMAND_NAMES = {"delta": CMD_DELTA, "target": CMD_TARGET, "schedule": CMD_SCHEDULE}

vh_cfg_t = np.dtype(
    [
        ("policy", np.int32),  # FIXED, HEURISTIC, VESC, EXTERNAL or ACTOR
        ("vh_min", np.int32),  # Q10 V, > 0
        ("vh_max", np.int32),  # Q10 V, >= vh_min
        ("vh_fixed", np.int32),  # Q10 V: FIXED amplitude and the initial V_h of every policy
        ("va", np.int32),  # Q10 V: schedule (heuristic) / VESC base amplitude (V_a, V_run)
        ("vi", np.int32),  # Q10 V: schedule / VESC amplitude added at rated |i_q|
        ("vw", np.int32),  # Q10 V: schedule amplitude removed at rated speed
        ("k_i", np.int32),  # 1 / I_n, Q30 per Q10 A: |i_q| -> fraction of rated current, Q20
        ("k_w", np.int32),  # 1 / w_n, Q20 per BAPT: speed -> fraction of rated speed, Q20
        ("actor_shift", np.int32),  # ACTOR output LSB 2^-(Q_V + actor_shift) V, 0..20
        ("cmd_mode", np.int32),  # CMD_DELTA, _TARGET or _SCHEDULE (EXTERNAL, ACTOR commands)
        ("cmd_center", np.int32),  # Q10 V: target V_h of a zero command (mode TARGET)
        ("cmd_slew", np.int32),  # Q10 V per slow task: largest |dV_h| to the target, > 0
        ("floor_v0", np.int32),  # Q10 V: the floor at zero current, >= 0
        ("floor_vi", np.int32),  # Q10 V: the floor's rise at rated |i_q|, >= 0, v0 + vi <= vh_max
    ],
    align=True,
)

vh_state_t = np.dtype(
    [
        ("vh", np.int32),  # carrier amplitude in use, Q10 V
        ("corr", np.int32),  # mode SCHEDULE: the slewed correction to the schedule, Q10 V
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """V_h = clip(vh_fixed, floor_vh(c, 0), vh_max), corr = 0; return status.ERR_VH if the policy
    or the
    limits are invalid, else status.OK."""
    s.vh = min(max(np.int64(c.vh_fixed), floor_vh(c, 0)), np.int64(c.vh_max))
    s.corr = 0
    if c.policy < FIXED or c.policy > ACTOR:
        return np.int64(ERR_VH)
    if c.actor_shift < 0 or c.actor_shift > ACTOR_SHIFT_MAX:
        return np.int64(ERR_VH)
    if c.vh_min <= 0 or c.vh_max < c.vh_min:
        return np.int64(ERR_VH)
    if c.k_i < 0 or c.k_w < 0:
        return np.int64(ERR_VH)
    if c.floor_v0 < 0 or c.floor_vi < 0:
        return np.int64(ERR_VH)
    if np.int64(c.floor_v0) + np.int64(c.floor_vi) > np.int64(c.vh_max):
        return np.int64(ERR_VH)
    if c.cmd_mode < CMD_DELTA or c.cmd_mode > CMD_SCHEDULE:
        return np.int64(ERR_VH)
    if c.cmd_mode != CMD_DELTA and c.cmd_slew <= 0:
        return np.int64(ERR_VH)
    return np.int64(OK)


@_jit
def command_dvh(s, c, cmd, i_q, w) -> np.int64:
    """dV_h (Q10 V) of an EXTERNAL or ACTOR command cmd (Q10 V) in the cfg's command mode;
    i_q (Q10 A) and w (BAPT), the slow task's block means, feed the schedule (mode SCHEDULE).
    Mode SCHEDULE moves s.corr toward cmd by at most cmd_slew (corr stays between 0 and the
    commands it has had, so within int32) and returns schedule_target + corr − V_h."""
    if c.cmd_mode == CMD_DELTA:
        return np.int64(cmd)
    slew = np.int64(c.cmd_slew)
    if c.cmd_mode == CMD_SCHEDULE:
        s.corr = np.int64(s.corr) + min(max(np.int64(cmd) - np.int64(s.corr), -slew), slew)
        return schedule_target(c, i_q, w) + np.int64(s.corr) - np.int64(s.vh)
    target = np.int64(c.cmd_center) + np.int64(cmd)
    return min(max(target - np.int64(s.vh), -slew), slew)


@_jit
def current_fraction(c, i_q) -> np.int64:
    """min(|i_q| / I_n, 1) in Q20 from i_q (Q10 A): (|i_q| k_i) >> 20, k_i = 2^30 / I_n."""
    one = np.int64(1) << np.int64(20)
    return min(rshift_round(abs(np.int64(i_q)) * np.int64(c.k_i), 20), one)


@_jit
def floor_vh(c, i_q) -> np.int64:
    """The lowest V_h allowed (Q10 V) at i_q (Q10 A): max(vh_min, floor_v0 + (floor_vi fi) >> 20),
    fi = current_fraction(c, i_q) (Q20)."""
    f = np.int64(c.floor_v0) + rshift_round(np.int64(c.floor_vi) * current_fraction(c, i_q), 20)
    return max(np.int64(c.vh_min), f)


@_jit
def schedule_target(c, i_q, w) -> np.int64:
    """The schedule's target V_h (Q10 V) at i_q (Q10 A) and w (BAPT): va + (vi fi) >> 20 −
    (vw fw) >> 20 clipped to [vh_min, vh_max], fi = current_fraction(c, i_q),
    fw = min(|w| k_w >> 20, 2^20) (both Q20). The clip makes a fitted schedule that leaves the
    range at a corner of its domain the schedule V_h actually follows, so a correction (mode
    SCHEDULE) acts from there, never inside a dead zone of the final clip."""
    one = np.int64(1) << np.int64(20)
    fw = min(rshift_round(abs(np.int64(w)) * np.int64(c.k_w), 20), one)
    target = np.int64(c.va) + rshift_round(np.int64(c.vi) * current_fraction(c, i_q), 20)
    target -= rshift_round(np.int64(c.vw) * fw, 20)
    return min(max(target, np.int64(c.vh_min)), np.int64(c.vh_max))


@_jit
def target_dvh(s, c, i_q, w, vh_cmd) -> np.int64:
    """dV_h (Q10 V) of the configured policy from |i_q| (Q10 A) and |w| (BAPT) or the
    external command vh_cmd (Q10 V, through command_dvh)."""
    if c.policy == EXTERNAL:
        return command_dvh(s, c, vh_cmd, i_q, w)
    if c.policy == FIXED:
        return np.int64(c.vh_fixed) - np.int64(s.vh)
    if c.policy == HEURISTIC:
        return schedule_target(c, i_q, w) - np.int64(s.vh)
    target = np.int64(c.va) + rshift_round(np.int64(c.vi) * current_fraction(c, i_q), 20)
    return target - np.int64(s.vh)


@_jit
def actor_cmd(c, y) -> np.int64:
    """The actor's output y (int32, LSBs of 2^-(Q_V + actor_shift) V) as a command in Q10 V."""
    return rshift_round(np.int64(y), c.actor_shift)


@_jit
def step(s, c, dvh, i_q) -> np.int64:
    """V_h = clip(V_h + dvh, floor_vh(c, i_q), vh_max) (dvh Q10 V, i_q the block-mean q current,
    Q10 A); returns the new V_h (Q10 V)."""
    v = np.int64(s.vh) + np.int64(dvh)
    v = min(max(v, floor_vh(c, i_q)), np.int64(c.vh_max))
    s.vh = v
    return v
