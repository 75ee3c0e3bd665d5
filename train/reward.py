"""The PIRL reward of one 1 ms action step: cost J of eq. (5) and the physics residual of eq. (8).

Pure numpy on per-tick arrays shaped (ticks, N) (time along axis 0, one column per motor), SI
units throughout (rad, N·m, A, V, rad/s, Ω, H, Wb, s).

    J = w1 θ_err² + w2 ΔT_hf² + w3 P_loss                 (eq. 5)
    r = clip(−J − λ (r̄_d² + r̄_q²), r_min, 0)              (eq. 8, λ = 0.1; λ = 0: standard RL)

- θ_err² (rad²): mean over the step's ticks of the squared wrapped error θ_e − θ̂_e (true angle
  from the plant; the reward is a simulation-side training signal).
- ΔT_hf (N·m) and P_loss (W): what the carrier costs, in one of two modes (``RewardPars.hf``):
  - ``"carrier"`` (default): the carrier-attributable part only (sim/hf.py: synchronous
    demodulation with the carrier's own phase over the ``window`` ticks ending with the step,
    harmonics 1..n_harm): ΔT_hf the peak-to-peak of the carrier torque over one carrier
    pattern, P_loss the carrier's copper loss plus its iron loss (the plant's
    MotorPars.iron); from the true currents and torque, the plant's true R_s.
  - ``"all"`` (the first design, kept for comparison): ΔT_hf the peak-to-peak over the step of
    all HF torque, P_loss the copper loss 1.5 R_s mean(i_dh² + i_qh²) of all HF current over
    the step, the HF part by the causal carrier-nulling filter (sim/hf.py ``carrier_hf``).
    Sensor noise through the current loop and loop transients count in it, and they fall with
    V_h: so this loss barely rises with V_h, whereas the carrier's own does.
  ``step_costs`` computes both for every step of a trace segment; ``history`` says how many
  ticks of history it needs before the first step.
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
the training distribution (measured by `pirlhfi headroom`'s weight calibration, recorded in
docs/results/headroom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pirlhfi.sim import hf
from pirlhfi.sim.errors import ParameterError, finite_array
from pirlhfi.sim.metrics import carrier_ma_length, position_error
from pirlhfi.sim.params import MotorPars

HF_MODES = ("carrier", "all")
# the per-tick signals step_costs reads (each with its history before the first step)
STEP_KEYS = ("theta_e", "theta_e_hat", "T_e", "i_d", "i_q", "carrier_phase")
ALGOS = ("pirl", "rl")  # PIRL (λ of RewardPars) and standard RL (λ = 0), nothing else differs
GAMMA = 0.9  # the discount: DDPGConfig.gamma's default, the lock penalty's (the paper's 0.99,
# 3.4.1, in the paper preset; measured: 0.9 learns better, README "Learned amplitude")


@dataclass(frozen=True)
class RewardPars:
    """Weights and bounds of the reward (eqs. 5 and 8)."""

    w1: float = 300.0  # 1/rad²: 1 / 3.4e-3 rad², the mean θ_err² at V_h = 2 V (3.3 °e RMS)
    w2: float = 430.0  # 1/(N·m)²: 1 / 2.3e-3 (N·m)², the mean carrier ΔT_hf² at V_h = 2 V
    # (mode "all": 140 = 1 / 7.2e-3, the mean ΔT_hf² of all HF torque)
    w3: float = 2.75  # 1/W: 1 / 0.364 W, the mean carrier P_loss at V_h = 2 V: 0.061 W copper
    # + 0.303 W iron (mode "all": 3.6 = 1 / 0.28 W, the mean copper loss of all HF current)
    lam: float = 0.1  # 1/V²: physics-residual weight λ (0.1 PIRL, 0 standard RL)
    r_min: float = -20.0  # lower clip of the per-step reward
    hf: str = "carrier"  # what ΔT_hf and P_loss count: "carrier" or "all" (module docstring)
    window: int = 100  # ticks of the carrier demodulation ("carrier"): a multiple of the
    # carrier pattern M (25 at the defaults), 10 ms: white noise leaves 6/100 of its power in it
    n_harm: int = 3  # carrier harmonics counted ("carrier"), below Nyquist at the defaults

    def __post_init__(self) -> None:
        for name in ("w1", "w2", "w3", "lam"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"reward.{name}: must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.r_min) and self.r_min < 0):
            raise ParameterError(f"reward.r_min: must be finite and < 0, got {self.r_min!r}")
        if self.hf not in HF_MODES:
            raise ParameterError(f"reward.hf: {self.hf!r} unknown; allowed {list(HF_MODES)}")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise ParameterError(f"reward.window: an integer >= 1 ticks, got {self.window!r}")
        if not (isinstance(self.n_harm, int) and 1 <= self.n_harm <= 16):
            raise ParameterError(f"reward.n_harm: an integer in 1..16, got {self.n_harm!r}")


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


def history(rp: RewardPars, T_s: float, f_h: float, n_slow: int) -> int:
    """Ticks of history ``step_costs`` needs before the first step: the carrier pattern M of
    the causal HF filter, plus (mode "carrier") the demodulation window beyond the step. Also
    checks that the window spans whole carrier patterns."""
    M = carrier_ma_length(T_s, f_h)
    if rp.hf == "all":
        return M
    if rp.window % M != 0 or rp.window < n_slow:
        raise ParameterError(
            f"reward.window: {rp.window} ticks must be a multiple of the carrier pattern "
            f"({M} ticks at T_s = {T_s} s, f_h = {f_h} Hz) and >= n_slow = {n_slow}"
        )
    return M + rp.window - n_slow


def step_costs(
    sig: dict,
    n_hist: int,
    n_slow: int,
    rp: RewardPars,
    motor: MotorPars,
    R_s,
    T_s: float,
    f_h: float,
) -> dict[str, np.ndarray]:
    """θ_err² (rad²), ΔT_hf (N·m) and P_loss (W) of every 1 ms step of a trace segment, each
    (S, N); mode "carrier" also P_cu and P_fe (W), the carrier's copper and iron loss.

    sig: per-tick arrays (n_hist + S·n_slow, N) theta_e, theta_e_hat (rad), T_e (N·m), i_d,
    i_q (true rotor-frame currents, A) and carrier_phase (rad); the first n_hist (>= history)
    ticks are history before the first step. motor: the plant's parameters (the iron-loss
    model and the inductances of the flux), R_s its (per-motor) true resistance (Ω)."""  # fmt: skip
    need = history(rp, T_s, f_h, n_slow)
    a = {k: finite_array(sig[k], k, 2) for k in ("theta_e", "theta_e_hat", "T_e", "i_d", "i_q")}
    ticks = a["T_e"].shape[0] - n_hist
    if n_hist < need or ticks < n_slow or ticks % n_slow:
        raise ParameterError(
            f"step costs: need >= {need} ticks of history and whole steps of {n_slow} ticks, "
            f"got {n_hist} + {ticks}"
        )
    S, N = ticks // n_slow, a["T_e"].shape[1]
    err = position_error(a["theta_e"][n_hist:], a["theta_e_hat"][n_hist:])
    out = {"theta_err_sq": np.mean((err**2).reshape(S, n_slow, N), axis=1)}
    M = carrier_ma_length(T_s, f_h)
    if rp.hf == "all":
        hf_part = {k: hf.carrier_hf(a[k][n_hist - M :], M) for k in ("T_e", "i_d", "i_q")}
        t = hf_part["T_e"].reshape(S, n_slow, N)
        out["dT_hf"] = np.max(t, axis=1) - np.min(t, axis=1)
        sq = (hf_part["i_d"] ** 2 + hf_part["i_q"] ** 2).reshape(S, n_slow, N)
        out["P_loss"] = 1.5 * np.asarray(R_s, dtype=np.float64) * np.mean(sq, axis=1)
        return out
    L = rp.window
    back = L - n_slow  # window ticks before the first step
    hf_part = {k: hf.carrier_hf(a[k][n_hist - back - M :], M) for k in ("T_e", "i_d", "i_q")}
    phase = finite_array(sig["carrier_phase"], "carrier_phase", 2)[n_hist - back :]
    ends = back + n_slow * np.arange(1, S + 1)
    parts = hf.harmonics_of(hf_part.values(), phase, rp.n_harm, L, ends)
    c = dict(zip(hf_part, parts, strict=True))
    tail = np.lib.stride_tricks.sliding_window_view(phase, M, axis=0)[ends - M]  # (S, N, M)
    out["dT_hf"] = hf.torque_pp(c["T_e"], np.swapaxes(tail, 1, 2))
    out["P_cu"] = hf.copper_loss(c["i_d"], c["i_q"], R_s)
    out["P_fe"] = hf.iron_loss(c["i_d"], c["i_q"], motor, f_h)
    out["P_loss"] = out["P_cu"] + out["P_fe"]
    return out


def voltage_residuals(i_d, i_q, v_d, v_q, w_e, motor: MotorPars, T_s: float):
    """Step-mean residuals (r̄_d, r̄_q) of eq. (8) in V, each (N,).

    i_d, i_q: (K + 1, N) currents (A) sampled at t_0 … t_K; v_d, v_q: (K, N) voltages (V)
    applied over [t_k, t_{k+1}); w_e: (K, N) electrical speed (rad/s) over the same intervals.
    Nominal R_s, L_d, L_q, ψ_f from ``motor``. Per interval, with ī the interval mean:
    r_d = v_d − R_s ī_d − L_d Δi_d/T_s + ω_e L_q ī_q,
    r_q = v_q − R_s ī_q − L_q Δi_q/T_s − ω_e (L_d ī_d + ψ_f).
    """
    d, q = finite_array(i_d, "i_d", 2), finite_array(i_q, "i_q", 2)
    vd, vq, w = (
        finite_array(v_d, "v_d", 2),
        finite_array(v_q, "v_q", 2),
        finite_array(w_e, "w_e", 2),
    )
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
