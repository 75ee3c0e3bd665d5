"""Two-level three-phase inverter: duty clamp, dead time, phase voltages, Clarke (SI units).

Model, per control period T_s (one PWM period):
- Duties d_x in [0, 1] per phase (clamped; SVPWM zero sequence already included by the
  controller). Pole voltage v_x = d_x V_dc against the negative rail.
- Dead time: while both switches of a leg are off, the diode that conducts is set by the sign
  of the phase current, so the pole voltage loses ``(t_dead / T_s) V_dc`` for i_x > 0 and gains
  it for i_x < 0. Near zero current the diode conducts only part of the dead time; we smooth the
  sign linearly: ``Δd_x = −(t_dead / T_s) s(i_x)`` with ``s(i) = clip(i / i_dead, −1, 1)``, using
  the phase current at the start of the period. The effective duty is clamped to [0, 1] again:
  a leg held at a rail does not switch and has no dead time.
- Phase voltages are the pole voltages minus their common mode; amplitude-invariant Clarke:
  ``v_alpha = (2 v_a − v_b − v_c) / 3``, ``v_beta = (v_b − v_c) / √3``. Since every duty is in
  [0, 1], (v_alpha, v_beta) always lies in the hexagon of circumradius 2 V_dc / 3.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

SQRT3 = math.sqrt(3.0)


@_jit
def clamp01(x):
    """Clamp to [0, 1] (NaN stays NaN; the plant rejects NaN duties before this)."""
    return min(max(x, 0.0), 1.0)


@_jit
def dead_time_duty(d, i, dt_ratio, i_dead):
    """Effective duty of one leg after the clamp and dead time; dt_ratio = t_dead / T_s, i in A.
    (i times 1/i_dead: in a motor loop the compiler computes the reciprocal once.)"""
    s = min(max(i * (1.0 / i_dead), -1.0), 1.0)
    return clamp01(clamp01(d) - dt_ratio * s)


@_jit
def duties_to_alphabeta(d_a, d_b, d_c, V_dc):
    """Stationary-frame phase voltage (v_alpha, v_beta) in V of three pole duties."""
    v_a, v_b, v_c = d_a * V_dc, d_b * V_dc, d_c * V_dc
    return (2.0 * v_a - v_b - v_c) * (1.0 / 3.0), (v_b - v_c) * (1.0 / SQRT3)


def svpwm_duties(v_alpha, v_beta, V_dc: float) -> np.ndarray:
    """Float SVPWM: duties (..., 3) in [0, 1] for a stationary-frame voltage in V.

    Min-max zero-sequence injection centres the phase voltages in the bus; a voltage outside
    the hexagon is scaled back onto it along its own direction (angle kept, magnitude clipped).
    """
    v_alpha, v_beta = np.broadcast_arrays(np.asarray(v_alpha, float), np.asarray(v_beta, float))
    v = np.stack(
        [v_alpha, -0.5 * v_alpha + 0.5 * SQRT3 * v_beta, -0.5 * v_alpha - 0.5 * SQRT3 * v_beta],
        axis=-1,
    )
    span = v.max(axis=-1, keepdims=True) - v.min(axis=-1, keepdims=True)
    scale = np.where(span > V_dc, V_dc / np.maximum(span, 1e-300), 1.0)
    v = v * scale
    zero_seq = -0.5 * (v.max(axis=-1, keepdims=True) + v.min(axis=-1, keepdims=True))
    return np.clip((v + zero_seq) / V_dc + 0.5, 0.0, 1.0)
