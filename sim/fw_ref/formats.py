"""Every fixed-point format and base value of the golden controller (the C gets one header).

Names ``Q_*`` are numbers of fractional bits: a value x in format Qn is stored as the integer
x * 2^n. Angles and speeds are binary (no fractional bits to speak of):

- angle: uint32, 2^32 = one electrical turn (``ANGLE_ONE``).
- speed: int32 "binary angle per tick" (BAPT): the electrical angle advanced in one control
  period T_s, so the observer integrates theta += w each tick; rad/s = w * 2 pi / (2^32 T_s).
"""

from __future__ import annotations

import math

Q_I = 10  # current, A (int32): 1 LSB = 1/1024 A
Q_V = 10  # voltage, V (int32): 1 LSB = 1/1024 V (v_d, v_q, v_alpha, v_beta, V_h, the PI outputs)
Q_T = 10  # torque, N·m (int32): T_e_hat, T_L_hat
Q_TRIG = 15  # sin/cos table values, dimensionless (|x| <= 32767)
Q_ERR = 15  # demodulated angle error, rad (int32, saturated to int16): ~ theta - theta_hat
Q_DUTY = 15  # duty, unsigned, 0..32768 (1.0 = 32768 = DUTY_ONE)
DUTY_ONE = 1 << Q_DUTY
ANGLE_ONE = 1 << 32  # one electrical turn in binary-angle units

# The actor observation obs[6] (int16), eq. (6) plus V_h: one LSB of each entry in SI units.
OBS_NAMES = ("i_d", "i_q", "w_e", "T_e", "T_L", "V_h")
Q_OBS = (8, 8, 6, 10, 10, 12)  # A, A, rad/s (electrical), N·m, N·m, V
OBS_LSB = tuple(2.0**-q for q in Q_OBS)
# V per LSB of the embedded actor's output dV_h: the controller's V_h format, so the slow task
# adds it unshifted (the export's default; other LSBs 2^-(Q_V + k) are shifted, CtrlPars).
ACTOR_OUT_LSB = 2.0**-Q_V


def speed_lsb(T_s: float) -> float:
    """rad/s (electrical) of one BAPT speed unit at control period T_s (s)."""
    return 2.0 * math.pi / (ANGLE_ONE * T_s)
