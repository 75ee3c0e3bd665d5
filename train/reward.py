"""The PIRL reward of one 1 ms action step: cost J of eq. (5) and the physics residual of eq. (8).

Pure numpy on per-tick arrays shaped (ticks, N) (time along axis 0, one column per motor), SI
units throughout (rad, N·m, A, V, rad/s, Ω, H, Wb, s).

    J = w1 θ_err² + w2 ΔT_hf² + w3 P_loss                 (eq. 5)
    r = clip(−J − λ (r̄_d² + r̄_q²), r_min, 0)              (eq. 8, λ = 0.1; λ = 0: standard RL)

- θ_err² (rad²): mean over the step's ticks of the squared wrapped error θ_e − θ̂_e (true angle
  from the plant; the reward is a simulation-side training signal).
- ΔT_hf (N·m): peak-to-peak over the step of the HF part of the true torque T_e.
- P_loss (W): added HF copper loss 1.5 R_s mean(i_dh² + i_qh²) over the step, true currents and
  the plant's (true) R_s.
- The HF part is taken by a *causal* carrier-nulling filter (`carrier_hf`), because the centred
  moving average of sim/metrics.py needs 12 samples after the window: with m(n) the trailing
  mean of the last M samples (M = metrics.carrier_ma_length, 25 at the defaults: three carrier
  periods), x_hf(n) = x(n) − m(n) − (M − 1)/2 · (m(n) − m(n − 1)). It removes the carrier and its
  harmonics exactly (m is blind to them) and an affine trend exactly (m lags a ramp by (M − 1)/2
  samples; m(n) − m(n − 1) is its slope), so a speed or load ramp is not counted as HF. It needs
  M samples of history before the step.
- r̄_d, r̄_q (V): the stator-voltage equations (eq. 8) as the controller can evaluate them —
  measured, filtered currents and commanded voltages in the estimated frame, the estimated
  speed ω̂_e, nominal parameters — per control interval [t_k, t_{k+1}) by the trapezoid rule
  (R i and ω terms at the interval mean, di/dt = (i_{k+1} − i_k)/T_s), then averaged over the
  step's intervals. The average telescopes the derivative (its noise falls by the number of
  ticks) and leaves the bias a model mismatch or an angle error causes. The caller aligns each
  interval with the voltage applied over it (the command of the tick before: one period of
  computation delay).
- The clip at r_min bounds the per-step reward from below, so the lock-loss penalty
  r_min / (1 − γ) is never better than staying in the episode (see `lock_penalty`).

Weights (`RewardPars` defaults) make each term's mean 1 at V_h = 2 V on the Table 1 drive over
the training distribution; the measurement is in the `train.env` docstring. Measured there, the
residual term λ(r̄_d² + r̄_q²) is ~0.08 at V_h = 2 V, against J ≈ 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.metrics import carrier_ma_length, position_error
from pirlhfi.sim.params import MotorPars

ALGOS = ("pirl", "rl")  # PIRL (λ of RewardPars) and standard RL (λ = 0), nothing else differs
GAMMA = 0.99  # the paper's discount (3.4.1): DDPGConfig.gamma's default, the lock penalty's


@dataclass(frozen=True)
class RewardPars:
    """Weights and bounds of the reward (eqs. 5 and 8)."""

    w1: float = 300.0  # 1/rad²: 1 / 3.4e-3 rad², the mean θ_err² at V_h = 2 V (3.3 °e RMS)
    w2: float = 140.0  # 1/(N·m)²: 1 / 7.2e-3 (N·m)², the mean ΔT_hf² at V_h = 2 V
    w3: float = 3.6  # 1/W: 1 / 0.28 W, the mean P_loss at V_h = 2 V
    lam: float = 0.1  # 1/V²: physics-residual weight λ (0.1 PIRL, 0 standard RL)
    r_min: float = -20.0  # lower clip of the per-step reward

    def __post_init__(self) -> None:
        for name in ("w1", "w2", "w3", "lam"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"reward.{name}: must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.r_min) and self.r_min < 0):
            raise ParameterError(f"reward.r_min: must be finite and < 0, got {self.r_min!r}")


def for_algo(rp: RewardPars, algo: str) -> RewardPars:
    """The reward of an algorithm: PIRL keeps λ = rp.lam, standard RL is the same with λ = 0."""
    if algo not in ALGOS:
        raise ParameterError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    return rp if algo == "pirl" else replace(rp, lam=0.0)


def lock_penalty(rp: RewardPars, gamma: float) -> float:
    """Reward of a step that ends the episode by lock loss: r_min / (1 − γ), γ the discount.

    Staying in lock can at worst earn r_min every step, whose discounted sum is r_min / (1 − γ):
    terminating is therefore never better than any in-lock continuation.
    """
    if not 0 <= gamma < 1:
        raise ParameterError(f"lock penalty: the discount must be in [0, 1), got {gamma!r}")
    return rp.r_min / (1.0 - gamma)


def _finite(x, name: str, ndim: int = 2) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != ndim:
        raise ParameterError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: contains NaN or inf")
    return a


def hf_history(T_s: float, f_h: float) -> int:
    """History M (samples) `carrier_hf` needs before the step (25 at 100 µs, 1.2 kHz)."""
    return carrier_ma_length(T_s, f_h)


def carrier_hf(x, M: int) -> np.ndarray:
    """Causal HF part of x (M + K, N) for its last K samples, (K, N): see the module docstring.

    Exact nulling of any signal of period dividing M samples plus an affine trend.
    """
    a = _finite(x, "x")
    k = a.shape[0] - M
    if M < 2 or k < 1:
        raise ParameterError(
            f"x: needs M = {M} >= 2 samples of history and >= 1 more, got {a.shape}"
        )
    cs = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    m = (cs[M:] - cs[:-M]) / M  # trailing means ending at samples M-1 .. M+K-1
    return a[M:] - m[1:] - 0.5 * (M - 1) * (m[1:] - m[:-1])


def theta_err_sq(theta_e, theta_e_hat) -> np.ndarray:
    """Mean over the ticks of the squared wrapped position error (rad²), (N,)."""
    err = position_error(_finite(theta_e, "theta_e"), _finite(theta_e_hat, "theta_e_hat"))
    return np.mean(err**2, axis=0)


def hf_torque_pp(T_e, M: int) -> np.ndarray:
    """ΔT_hf: peak-to-peak (N·m) of carrier_hf(T_e) over the step, (N,); T_e is (M + K, N)."""
    t_hf = carrier_hf(T_e, M)
    return np.max(t_hf, axis=0) - np.min(t_hf, axis=0)


def hf_loss(i_d, i_q, R_s, M: int) -> np.ndarray:
    """P_loss: 1.5 R_s mean(i_dh² + i_qh²) in W over the step, (N,); i_d, i_q (M + K, N) true
    rotor-frame currents, R_s (N,) or scalar in Ω."""
    d = carrier_hf(i_d, M)
    q = carrier_hf(i_q, M)
    return 1.5 * np.asarray(R_s, dtype=np.float64) * np.mean(d**2 + q**2, axis=0)


def voltage_residuals(i_d, i_q, v_d, v_q, w_e, motor: MotorPars, T_s: float):
    """Step-mean residuals (r̄_d, r̄_q) of eq. (8) in V, each (N,).

    i_d, i_q: (K + 1, N) currents (A) sampled at t_0 … t_K; v_d, v_q: (K, N) voltages (V)
    applied over [t_k, t_{k+1}); w_e: (K, N) electrical speed (rad/s) over the same intervals.
    Nominal R_s, L_d, L_q, ψ_f from ``motor``. Per interval, with ī the interval mean:
    r_d = v_d − R_s ī_d − L_d Δi_d/T_s + ω_e L_q ī_q,
    r_q = v_q − R_s ī_q − L_q Δi_q/T_s − ω_e (L_d ī_d + ψ_f).
    """
    d, q = _finite(i_d, "i_d"), _finite(i_q, "i_q")
    vd, vq, w = _finite(v_d, "v_d"), _finite(v_q, "v_q"), _finite(w_e, "w_e")
    k = vd.shape[0]
    if d.shape != q.shape or d.shape[0] != k + 1 or vd.shape != vq.shape or vd.shape != w.shape:
        raise ParameterError(
            f"residuals: need i_d, i_q (K+1, N) and v_d, v_q, w_e (K, N); got {d.shape}, "
            f"{q.shape}, {vd.shape}, {vq.shape}, {w.shape}"
        )
    if d.shape[1:] != vd.shape[1:]:
        raise ParameterError(f"residuals: motor counts differ, {d.shape} vs {vd.shape}")
    d_mid, q_mid = 0.5 * (d[1:] + d[:-1]), 0.5 * (q[1:] + q[:-1])
    m = motor
    r_d = vd - m.R_s * d_mid - m.L_d * np.diff(d, axis=0) / T_s + w * m.L_q * q_mid
    r_q = vq - m.R_s * q_mid - m.L_q * np.diff(q, axis=0) / T_s - w * (m.L_d * d_mid + m.psi_f)
    return np.mean(r_d, axis=0), np.mean(r_q, axis=0)


def combine(theta2, dT_hf, P_loss, r_d, r_q, rp: RewardPars) -> dict[str, np.ndarray]:
    """The reward and every term of it, each (N,): keys reward, J, cost_theta, cost_torque,
    cost_loss, cost_residual (λ(r̄_d² + r̄_q²)), theta_err_sq (rad²), dT_hf (N·m), P_loss (W),
    r_d, r_q (V)."""
    c_th = rp.w1 * theta2
    c_tq = rp.w2 * dT_hf**2
    c_ls = rp.w3 * P_loss
    c_res = rp.lam * (r_d**2 + r_q**2)
    J = c_th + c_tq + c_ls
    return {
        "reward": np.clip(-J - c_res, rp.r_min, 0.0),
        "J": J,
        "cost_theta": c_th,
        "cost_torque": c_tq,
        "cost_loss": c_ls,
        "cost_residual": c_res,
        "theta_err_sq": theta2,
        "dT_hf": dT_hf,
        "P_loss": P_loss,
        "r_d": r_d,
        "r_q": r_q,
    }
