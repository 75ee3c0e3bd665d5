"""The PMSM in the rotor (dq) frame, SI units: flux map, incremental inductances, torque,
state derivatives (numba scalar functions the plant kernel inlines) and the steady-state
voltage map.

Magnetics. Linear (Table 1): ``psi_d = psi_f + L_d i_d``, ``psi_q = L_q i_q``. Saturated
(``MotorPars.saturation``): the flux map is the gradient of the co-energy

    W'(i_d, i_q) = psi_f i_d + L_d i_d²/2 + L_q i_q² / (sqrt(S) + sqrt(S0)),
    S = 1 + (a_qq i_q)² + (a_qd i_d)²,   S0 = 1 + (a_qd i_d)²,

so ``psi_q = L_q i_q / sqrt(S)`` (q flux saturates with |i_q| and, cross-saturation, with
|i_d|) and ``psi_d = psi_f + L_d i_d − L_q a_qd² i_d i_q² / ((sqrt(S) + sqrt(S0)) sqrt(S S0))``.
Because psi is a gradient, the incremental inductance matrix ``L_inc = ∂psi/∂i`` is symmetric
(L_dq = L_qd) and the model conserves energy. With a_qq = a_qd = 0 both forms coincide.

d-axis saturation by the magnet (``MotorPars.d_saturation``, a separate term of the co-energy,
so symmetry and energy conservation hold as before): ``psi_f + L_d i_d`` is replaced by the
Fröhlich-Kennelly magnetization curve ``d_magnetization`` (psi_s i_m / (i_0 + |i_m|) of the
magnetizing current i_m = i_d + i_f), with the same value psi_f and slope L_d at i_d = 0;
its incremental inductance is L_d (i_t / (i_t + i_d))² for i_d > −i_f, smaller on the magnet's
side (i_d > 0) than on the other: the N/S asymmetry polarity detection needs. i_t <= 0: off.

Electrical ODE in flux form: ``dpsi_d/dt = v_d − R_s i_d + w_e psi_q``,
``dpsi_q/dt = v_q − R_s i_q − w_e psi_d``, ``di/dt = L_inc⁻¹ dpsi/dt``.
Torque ``T_e = 1.5 n_p (psi_d i_q − psi_q i_d)``; mechanics ``J dw_m/dt = T_e − T_L − B w_m``,
``dtheta_m/dt = w_m``, ``w_e = n_p w_m``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pirlhfi.sim.params import SimPars

_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def d_magnetization(i_d, psi_f, L_d, i_t):
    """(psi_dm in Wb, L_dm in H): the d flux of the magnet and i_d (A) and its slope, on the
    Fröhlich-Kennelly curve psi_s i_m / (i_0 + |i_m|), i_m = i_d + i_f, fitted so that
    psi_dm(0) = psi_f and L_dm(0) = L_d (psi_s = L_d i_t + psi_f, i_f = psi_f i_t / psi_s,
    i_0 = i_t − i_f); i_t <= 0: the linear psi_f + L_d i_d, L_d."""
    if i_t <= 0.0:
        return psi_f + L_d * i_d, L_d
    psi_s = L_d * i_t + psi_f
    i_f = psi_f * i_t / psi_s
    i_0 = i_t - i_f
    i_m = i_d + i_f
    den = i_0 + abs(i_m)
    return psi_s * i_m / den, psi_s * i_0 / (den * den)


@_jit
def flux_sat(i_d, i_q, psi_f, L_d, L_q, a_qq, a_qd, i_t=0.0):
    """Saturated flux map (psi_d, psi_q) in Wb from currents in A (see the module docstring);
    i_t (A) > 0 adds the d-axis saturation of d_magnetization."""
    s0 = 1.0 + (a_qd * i_d) ** 2
    s = s0 + (a_qq * i_q) ** 2
    rs, rs0 = math.sqrt(s), math.sqrt(s0)
    psi_dm = d_magnetization(i_d, psi_f, L_d, i_t)[0]
    psi_d = psi_dm - L_q * a_qd * a_qd * i_d * i_q * i_q / ((rs + rs0) * rs * rs0)
    psi_q = L_q * i_q / rs
    return psi_d, psi_q


@_jit
def inductance_sat(i_d, i_q, L_d, L_q, a_qq, a_qd, i_t=0.0, psi_f=0.0):
    """Incremental inductances (L_dd, L_dq, L_qq) in H of the saturated flux map, L_dq = L_qd;
    i_t (A) > 0 adds the d-axis saturation of d_magnetization (which needs psi_f, Wb)."""
    ad2 = a_qd * a_qd
    s0 = 1.0 + ad2 * i_d * i_d
    s = s0 + (a_qq * i_q) ** 2
    rs, rs0 = math.sqrt(s), math.sqrt(s0)
    q = i_q * i_q / (rs + rs0)  # (sqrt(S) − sqrt(S0)) / a_qq², without dividing by a_qq
    L_qq = L_q * s0 / (s * rs)
    L_dq = -L_q * ad2 * i_d * i_q / (s * rs)
    L_dm = d_magnetization(i_d, psi_f, L_d, i_t)[1]
    L_dd = L_dm + L_q * ad2 * (
        -q / (rs * rs0) + ad2 * i_d * i_d * q * (s0 + rs * rs0 + s) / (s * rs * s0 * rs0)
    )
    return L_dd, L_dq, L_qq


@_jit
def deriv_linear(i_d, i_q, w_m, v_d, v_q, T_L, R_s, L_d, L_q, psi_f, n_p, J, B):
    """(di_d/dt, di_q/dt in A/s, dw_m/dt in rad/s², T_e in N·m) of the linear machine."""
    w_e = n_p * w_m
    psi_d = psi_f + L_d * i_d
    # products with 1/L (not divisions): the compiler shares them between the RK4 stages
    did = (v_d - R_s * i_d + w_e * L_q * i_q) * (1.0 / L_d)
    diq = (v_q - R_s * i_q - w_e * psi_d) * (1.0 / L_q)
    T_e = 1.5 * n_p * (psi_d * i_q - L_q * i_q * i_d)
    return did, diq, (T_e - T_L - B * w_m) * (1.0 / J), T_e


@_jit
def deriv_sat(i_d, i_q, w_m, v_d, v_q, T_L, R_s, L_d, L_q, psi_f, n_p, J, B, a_qq, a_qd, i_t=0.0):
    """As deriv_linear, with the saturated flux map and its incremental inductances."""
    w_e = n_p * w_m
    psi_d, psi_q = flux_sat(i_d, i_q, psi_f, L_d, L_q, a_qq, a_qd, i_t)
    L_dd, L_dq, L_qq = inductance_sat(i_d, i_q, L_d, L_q, a_qq, a_qd, i_t, psi_f)
    dpd = v_d - R_s * i_d + w_e * psi_q
    dpq = v_q - R_s * i_q - w_e * psi_d
    det = L_dd * L_qq - L_dq * L_dq
    did = (L_qq * dpd - L_dq * dpq) / det
    diq = (L_dd * dpq - L_dq * dpd) / det
    T_e = 1.5 * n_p * (psi_d * i_q - psi_q * i_d)
    return did, diq, (T_e - T_L - B * w_m) / J, T_e


@_jit
def torque_linear(i_d, i_q, psi_f, L_d, L_q, n_p):
    """T_e in N·m of the linear machine: 1.5 n_p (psi_f i_q + (L_d − L_q) i_d i_q)."""
    return 1.5 * n_p * (psi_f * i_q + (L_d - L_q) * i_d * i_q)


@_jit
def torque_sat(i_d, i_q, psi_f, L_d, L_q, n_p, a_qq, a_qd, i_t=0.0):
    """T_e in N·m of the saturated flux map: 1.5 n_p (psi_d i_q − psi_q i_d)."""
    psi_d, psi_q = flux_sat(i_d, i_q, psi_f, L_d, L_q, a_qq, a_qd, i_t)
    return 1.5 * n_p * (psi_d * i_q - psi_q * i_d)


def _sat_coeffs(pars: SimPars) -> tuple[float, float]:
    sat = pars.motor.saturation
    return (0.0, 0.0) if sat is None else (sat.a_qq, sat.a_qd)


def d_sat_current(pars: SimPars) -> float:
    """i_t (A) of the d-axis saturation (d_magnetization), 0.0 when it is off."""
    m = pars.motor
    return 0.0 if m.d_saturation is None else m.d_saturation.i_t(m.i_n)


def flux(pars: SimPars, i_d, i_q) -> tuple[np.ndarray, np.ndarray]:
    """Flux linkages (psi_d, psi_q) in Wb for currents in A (arrays broadcast)."""
    m = pars.motor
    a_qq, a_qd = _sat_coeffs(pars)
    i_d, i_q = np.broadcast_arrays(np.asarray(i_d, float), np.asarray(i_q, float))
    s0 = 1.0 + (a_qd * i_d) ** 2
    s = s0 + (a_qq * i_q) ** 2
    rs, rs0 = np.sqrt(s), np.sqrt(s0)
    i_t = d_sat_current(pars)
    if i_t > 0.0:
        psi_s = m.L_d * i_t + m.psi_f
        i_f = m.psi_f * i_t / psi_s
        i_m = i_d + i_f
        psi_dm = psi_s * i_m / (i_t - i_f + np.abs(i_m))
    else:
        psi_dm = m.psi_f + m.L_d * i_d
    psi_d = psi_dm - m.L_q * a_qd**2 * i_d * i_q**2 / ((rs + rs0) * rs * rs0)
    return psi_d, m.L_q * i_q / rs


def torque(pars: SimPars, i_d, i_q) -> np.ndarray:
    """Electromagnetic torque T_e = 1.5 n_p (psi_d i_q − psi_q i_d) in N·m."""
    psi_d, psi_q = flux(pars, i_d, i_q)
    return 1.5 * pars.motor.n_p * (psi_d * i_q - psi_q * i_d)


def steady_state_voltage(pars: SimPars, rpm, T_L) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state (v_d, v_q) in V at i_d = 0 for a mechanical speed in rpm and load in N·m.

    At i_d = 0, T_e = 1.5 n_p psi_f i_q for both flux maps, and T_e balances T_L + B w_m.
    """
    m = pars.motor
    w_m = np.asarray(rpm, float) * (2.0 * np.pi / 60.0)
    i_q = (np.asarray(T_L, float) + m.B * w_m) / (1.5 * m.n_p * m.psi_f)
    psi_d, psi_q = flux(pars, 0.0, i_q)
    w_e = m.n_p * w_m
    return -w_e * psi_q, m.R_s * i_q + w_e * psi_d


def voltage_margin(pars: SimPars, rpm, T_L, V_h: float = 2.0) -> np.ndarray:
    """Headroom in V of the linear SVPWM limit V_dc/√3 over the steady-state voltage at i_d = 0
    with a d-axis carrier of amplitude V_h on top (peak |v_dq| = sqrt((|v_d| + V_h)² + v_q²)).
    Negative: the operating point needs more than the linear modulation range."""
    v_d, v_q = steady_state_voltage(pars, rpm, T_L)
    peak = np.hypot(np.abs(v_d) + V_h, v_q)
    return pars.inverter.V_dc / np.sqrt(3.0) - peak


# V of steady-state voltage headroom kept free for the current loop when loads are capped: with
# fixed 2 V the Table 1 drive loses lock once the margin at V_h = 4 V falls below about 1 V.
HEADROOM_V = 2.0


def load_limit_table(
    pars: SimPars, max_rpm: float, vh_max: float, headroom_v: float = HEADROOM_V
) -> tuple[np.ndarray, np.ndarray]:
    """(rpm grid, largest load in [0, T_n] with voltage_margin >= headroom_v at V_h = vh_max)
    on 51 speeds 0..max_rpm (N·m, on a 1 % of T_n grid, rounded down)."""
    rpm = np.linspace(0.0, max_rpm, 51)
    loads = np.linspace(0.0, pars.motor.T_n, 101)
    ok = voltage_margin(pars, rpm[:, None], loads[None, :], vh_max) >= headroom_v
    top = np.where(ok.any(axis=1), np.where(ok, loads[None, :], 0.0).max(axis=1), 0.0)
    return rpm, top
