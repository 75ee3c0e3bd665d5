"""SVPWM duties with the hexagon limit; C twin ``fw_svpwm.c``.

(v_alpha, v_beta) in Q10 V -> phase voltages -> min-max zero-sequence injection ->
duties in Q15 (0..32768). If the phase-voltage span max - min exceeds V_dc (outside the
hexagon) all three are scaled by V_dc / span (truncating division, rare path), which keeps
the voltage angle and puts the vector on the hexagon.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.formats import DUTY_ONE
from pirlhfi.sim.fw_ref.qmath import mul_div_trunc, rshift_round
from pirlhfi.sim.fw_ref.transforms import K_SQRT3_2

svpwm_cfg_t = np.dtype(
    [
        ("v_dc", np.int32),  # DC-bus voltage, Q10 V
        ("k_duty", np.int32),  # duty per volt: 2^15 / V_dc in Q16 per Q10 V, i.e. 2^21 / V_dc[V]
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _duty(v, k_duty) -> np.int64:
    d = np.int64(DUTY_ONE >> 1) + rshift_round(np.int64(v) * np.int64(k_duty), 16)
    if d < 0:
        return np.int64(0)
    if d > DUTY_ONE:
        return np.int64(DUTY_ONE)
    return d


@_jit
def step(c, v_al, v_be, duty) -> None:
    """Write duties (Q15, 0..32768) of phases a, b, c into duty[0:3]."""
    va = np.int64(v_al)
    hb = rshift_round(np.int64(v_be) * np.int64(K_SQRT3_2), 15)
    ha = rshift_round(va, 1)
    vb = -ha + hb
    vc = -ha - hb
    vmax = max(va, max(vb, vc))
    vmin = min(va, min(vb, vc))
    v0 = -rshift_round(vmax + vmin, 1)
    va += v0
    vb += v0
    vc += v0
    span = vmax - vmin
    vdc = np.int64(c.v_dc)
    if span > vdc:
        va = mul_div_trunc(va, vdc, span)
        vb = mul_div_trunc(vb, vdc, span)
        vc = mul_div_trunc(vc, vdc, span)
    duty[0] = _duty(va, c.k_duty)
    duty[1] = _duty(vb, c.k_duty)
    duty[2] = _duty(vc, c.k_duty)
