"""Carrier amplitude law V_h = clip(V_h + dV_h, V_h_min, V_h_max), run every 1 ms; C twin
``fw_vh_law.c``.

dV_h comes from the selected policy (cfg.policy):
- FIXED: dV_h = V_fixed - V_h (V_h stays at V_fixed).
- HEURISTIC: a target V_a + V_i |i_q|/I_n - V_w |w|/w_n, and dV_h = target - V_h. More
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
to a bound by integrating a small bias; its rate limit is the controller's.
ctrl.step selects the source, ``step(s, c, dvh)`` only clips.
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
COMMAND_NAMES = {"delta": CMD_DELTA, "target": CMD_TARGET}

vh_cfg_t = np.dtype(
    [
        ("policy", np.int32),  # FIXED, HEURISTIC, VESC, EXTERNAL or ACTOR
        ("vh_min", np.int32),  # Q10 V, > 0
        ("vh_max", np.int32),  # Q10 V, >= vh_min
        ("vh_fixed", np.int32),  # Q10 V: FIXED amplitude and the initial V_h of every policy
        ("va", np.int32),  # Q10 V: heuristic / VESC base amplitude (V_a, V_run)
        ("vi", np.int32),  # Q10 V: heuristic / VESC amplitude added at rated |i_q|
        ("vw", np.int32),  # Q10 V: heuristic amplitude removed at rated speed
        ("k_i", np.int32),  # 1 / I_n, Q30 per Q10 A: |i_q| -> fraction of rated current, Q20
        ("k_w", np.int32),  # 1 / w_n, Q20 per BAPT: speed -> fraction of rated speed, Q20
        ("actor_shift", np.int32),  # ACTOR output LSB 2^-(Q_V + actor_shift) V, 0..20
        ("cmd_mode", np.int32),  # CMD_DELTA or CMD_TARGET (EXTERNAL and ACTOR commands)
        ("cmd_center", np.int32),  # Q10 V: target V_h of a zero command (mode TARGET)
        ("cmd_slew", np.int32),  # Q10 V per slow task: largest |dV_h| to the target, > 0
    ],
    align=True,
)

vh_state_t = np.dtype(
    [
        ("vh", np.int32),  # carrier amplitude in use, Q10 V
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def init(s, c) -> np.int64:
    """V_h = clip(vh_fixed); return status.ERR_VH if the policy or the limits are invalid,
    else status.OK."""
    s.vh = min(max(c.vh_fixed, c.vh_min), c.vh_max)
    if c.policy < FIXED or c.policy > ACTOR:
        return np.int64(ERR_VH)
    if c.actor_shift < 0 or c.actor_shift > ACTOR_SHIFT_MAX:
        return np.int64(ERR_VH)
    if c.vh_min <= 0 or c.vh_max < c.vh_min:
        return np.int64(ERR_VH)
    if c.k_i < 0 or c.k_w < 0:
        return np.int64(ERR_VH)
    if c.cmd_mode != CMD_DELTA and (c.cmd_mode != CMD_TARGET or c.cmd_slew <= 0):
        return np.int64(ERR_VH)
    return np.int64(OK)


@_jit
def command_dvh(s, c, cmd) -> np.int64:
    """dV_h (Q10 V) of an EXTERNAL or ACTOR command cmd (Q10 V) in the cfg's command mode."""
    if c.cmd_mode == CMD_DELTA:
        return np.int64(cmd)
    slew = np.int64(c.cmd_slew)
    return min(max(np.int64(c.cmd_center) + np.int64(cmd) - np.int64(s.vh), -slew), slew)


@_jit
def target_dvh(s, c, i_q, w, vh_cmd) -> np.int64:
    """dV_h (Q10 V) of the configured policy from |i_q| (Q10 A) and |w| (BAPT) or the
    external command vh_cmd (Q10 V, through command_dvh)."""
    if c.policy == EXTERNAL:
        return command_dvh(s, c, vh_cmd)
    if c.policy == FIXED:
        return np.int64(c.vh_fixed) - np.int64(s.vh)
    one = np.int64(1) << np.int64(20)
    fi = min(rshift_round(abs(np.int64(i_q)) * np.int64(c.k_i), 20), one)
    target = np.int64(c.va) + rshift_round(np.int64(c.vi) * fi, 20)
    if c.policy == HEURISTIC:
        fw = min(rshift_round(abs(np.int64(w)) * np.int64(c.k_w), 20), one)
        target -= rshift_round(np.int64(c.vw) * fw, 20)
    return target - np.int64(s.vh)


@_jit
def actor_cmd(c, y) -> np.int64:
    """The actor's output y (int32, LSBs of 2^-(Q_V + actor_shift) V) as a command in Q10 V."""
    return rshift_round(np.int64(y), c.actor_shift)


@_jit
def step(s, c, dvh) -> np.int64:
    """V_h = clip(V_h + dvh, vh_min, vh_max); returns the new V_h (Q10 V)."""
    v = np.int64(s.vh) + np.int64(dvh)
    v = min(max(v, np.int64(c.vh_min)), np.int64(c.vh_max))
    s.vh = v
    return v
