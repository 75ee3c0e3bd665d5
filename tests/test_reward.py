"""The PIRL reward terms (train/reward.py) against independent computations."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.metrics import carrier_ma_length
from pirlhfi.sim.params import MotorPars
from pirlhfi.train import reward

T_S, F_H = 100e-6, 1200.0
M = carrier_ma_length(T_S, F_H)
INC = 2 * math.pi * round(F_H * T_S * 2**32) / 2**32  # the controller's phase step, rad


def test_theta_err_wraps_across_zero():
    th = np.array([[0.1], [0.2]])
    th_hat = np.array([[2 * math.pi - 0.05], [0.1]])  # errors 0.15 and 0.1 rad
    rp = reward.RewardPars(hf="all")
    n_hist = reward.history(rp, T_S, F_H, 2)
    sig = {k: np.zeros((n_hist + 2, 1)) for k in reward.STEP_KEYS}
    sig["theta_e"][n_hist:], sig["theta_e_hat"][n_hist:] = th, th_hat
    got = reward.step_costs(sig, n_hist, 2, rp, MotorPars(), 0.4, T_S, F_H)["theta_err_sq"]
    assert got[0, 0] == pytest.approx((0.15**2 + 0.1**2) / 2)


def _signals(n: int, amp_t: float, amp_i: float) -> dict:
    """A carrier on T_e (over a 1 N·m/ms ramp) and i_d, i_q at 20 A, the carrier phase."""
    ph = (np.arange(n) * INC)[:, None]
    carrier = np.sin(ph + 0.3)
    return {
        "theta_e": np.zeros((n, 1)),
        "theta_e_hat": np.zeros((n, 1)),
        "T_e": 5.0 + 1e3 * np.arange(n)[:, None] * T_S + amp_t * carrier,
        "i_d": amp_i * carrier,
        "i_q": np.full((n, 1), 20.0),
        "carrier_phase": ph,
    }


def test_step_costs_by_hand_in_both_modes():
    """Mode all: ΔT_hf = peak-to-peak of the step's carrier torque, P = 1.5 R ms(i_dh) over
    the step. Mode carrier: ΔT_hf = 2 × the torque carrier's amplitude (the pattern's
    peak-to-peak), copper 1.5 R A²/2, and iron from the Bertotti sum (sim/hf.py)."""
    amp_t, amp_i, R, n_slow = 0.05, 0.44, 0.4, 10
    motor = MotorPars()
    for mode in ("all", "carrier"):
        rp = reward.RewardPars(hf=mode)
        n_hist = reward.history(rp, T_S, F_H, n_slow)
        sig = _signals(n_hist + 3 * n_slow, amp_t, amp_i)
        c = reward.step_costs(sig, n_hist, n_slow, rp, motor, R, T_S, F_H)
        if mode == "all":
            step = sig["T_e"][-n_slow:, 0] - sig["T_e"][-n_slow:, 0].mean()
            carrier_t = amp_t * np.sin(sig["carrier_phase"][-n_slow:, 0] + 0.3)
            assert c["dT_hf"][-1, 0] == pytest.approx(np.ptp(carrier_t), rel=1e-6)
            assert np.ptp(step) > np.ptp(carrier_t)  # the ramp is not counted
            ms = np.mean(sig["i_d"][-n_slow:, 0] ** 2)
            assert c["P_loss"][-1, 0] == pytest.approx(1.5 * R * ms, rel=1e-6)
        else:
            tail = amp_t * np.sin(sig["carrier_phase"][-M:, 0] + 0.3)  # the sampled pattern
            assert np.allclose(c["dT_hf"], np.ptp(tail), rtol=1e-5)
            assert np.allclose(c["P_cu"], 1.5 * R * amp_i**2 / 2, rtol=1e-5)
            f, B = F_H, motor.iron.B_at_psi_f * motor.L_d * amp_i / motor.psi_f
            fe = motor.iron
            p = fe.k_h * f * B**fe.alpha + fe.k_e * (f * B) ** 2 + fe.k_ex * (f * B) ** 1.5
            assert np.allclose(c["P_fe"], fe.mass * p, rtol=1e-4)
            assert np.allclose(c["P_loss"], c["P_cu"] + c["P_fe"])


def test_step_costs_need_their_history_and_whole_steps():
    rp = reward.RewardPars()
    n_hist = reward.history(rp, T_S, F_H, 10)
    assert n_hist == M + rp.window - 10
    sig = _signals(n_hist + 20, 0.05, 0.44)
    with pytest.raises(ParameterError, match="history"):
        reward.step_costs(sig, n_hist - 1, 10, rp, MotorPars(), 0.4, T_S, F_H)
    with pytest.raises(ParameterError, match="whole steps"):
        reward.step_costs(sig, n_hist, 15, rp, MotorPars(), 0.4, T_S, F_H)
    with pytest.raises(ParameterError, match="multiple of the carrier pattern"):
        reward.history(reward.RewardPars(window=90), T_S, F_H, 10)


def _simulate(motor: MotorPars, v_d, v_q, w_e, i0=(1.0, 20.0)):
    """Currents of the dq voltage equations (true frame) under zero-order-held voltages, by an
    independent high-accuracy solver; returns i_d, i_q at t_0 … t_K."""
    m = motor
    d, q = [i0[0]], [i0[1]]
    for vd, vq in zip(v_d, v_q, strict=True):

        def f(_t, x, vd=vd, vq=vq):
            i_d, i_q = x
            return [
                (vd - m.R_s * i_d + w_e * m.L_q * i_q) / m.L_d,
                (vq - m.R_s * i_q - w_e * (m.L_d * i_d + m.psi_f)) / m.L_q,
            ]

        sol = solve_ivp(f, (0, T_S), [d[-1], q[-1]], rtol=1e-12, atol=1e-12, method="DOP853")
        d.append(sol.y[0, -1])
        q.append(sol.y[1, -1])
    return np.array(d), np.array(q)


@pytest.fixture(scope="module")
def recorded():
    """10 intervals at 400 rpm (w_e = 167.6 rad/s) with a 2 V d-axis carrier on the voltages."""
    motor = MotorPars()
    w_e = 400 * 2 * math.pi / 60 * motor.n_p
    k = np.arange(10)
    v_d = -2.0 + 2.0 * np.sin(2 * math.pi * F_H * T_S * k)
    v_q = np.full(10, 14.0)
    i_d, i_q = _simulate(motor, v_d, v_q, w_e)
    return motor, w_e, v_d, v_q, i_d, i_q


def _res(motor, w_e, v_d, v_q, i_d, i_q):
    r_d, r_q = reward.voltage_residuals(
        i_d[:, None], i_q[:, None], v_d[:, None], v_q[:, None], np.full((10, 1), w_e), motor, T_S
    )
    return math.hypot(r_d[0], r_q[0])


def test_residual_is_zero_for_exactly_modelled_signals(recorded):
    i_d = recorded[4]
    # Trapezoid truncation only: O(T_s^2) against volts of applied voltage.
    assert _res(*recorded) < 5e-3
    assert np.ptp(i_d) > 0.3  # the carrier current is really there


@pytest.mark.parametrize("field", ["R_s", "L_d", "L_q", "psi_f"])
def test_residual_grows_with_parameter_mismatch(recorded, field):
    motor = recorded[0]
    sizes = [_res(replace(motor, **{field: getattr(motor, field) * (1 + e)}), *recorded[1:])
             for e in (0.0, 0.1, 0.2, 0.4)]  # fmt: skip
    assert all(a < b for a, b in itertools.pairwise(sizes)), sizes
    assert sizes[1] > 3 * sizes[0]


def test_residual_grows_with_frame_error(recorded):
    """Currents and voltages seen in a frame rotated by delta (an angle error)."""
    motor, w_e, v_d, v_q, i_d, i_q = recorded

    def rot(x, y, a):
        return x * math.cos(a) + y * math.sin(a), y * math.cos(a) - x * math.sin(a)

    sizes = []
    for delta in (0.0, 0.05, 0.1, 0.2):
        d, q = rot(i_d, i_q, delta)
        vd, vq = rot(v_d, v_q, delta)
        sizes.append(_res(motor, w_e, vd, vq, d, q))
    assert all(a < b for a, b in itertools.pairwise(sizes)), sizes


def test_residual_shape_errors():
    z = np.zeros((10, 2))
    with pytest.raises(ParameterError, match="K\\+1"):
        reward.voltage_residuals(z, z, z, z, z, MotorPars(), T_S)


def test_combine_and_clip():
    rp = reward.RewardPars()
    one = np.array([1e-3, 1.0])
    out = reward.combine(one, np.array([0.1, 0.1]), np.array([0.1, 0.1]), one, one, rp)
    hand = -(rp.w1 * 1e-3 + rp.w2 * 0.01 + rp.w3 * 0.1) - rp.lam * 2e-6
    assert out["reward"][0] == pytest.approx(hand)
    assert out["reward"][1] == rp.r_min  # w1 * 1 rad² is far below the clip
    std = reward.combine(one, np.array([0.1, 0.1]), np.array([0.1, 0.1]), one, one,
                         replace(rp, lam=0.0))  # fmt: skip
    assert np.all(std["cost_residual"] == 0) and np.all(std["J"] == out["J"])


def test_lock_penalty_is_never_better_than_staying():
    rp = reward.RewardPars()
    for gamma in (0.9, reward.GAMMA):
        worst_stay = sum(rp.r_min * gamma**k for k in range(100_000))
        assert reward.lock_penalty(rp, gamma) <= worst_stay + 1e-6


def test_reward_pars_validation():
    with pytest.raises(ParameterError, match="w2"):
        reward.RewardPars(w2=-1.0)
    with pytest.raises(ParameterError, match="discount"):
        reward.lock_penalty(reward.RewardPars(), 1.0)
    with pytest.raises(ParameterError, match="algo"):
        reward.for_algo(reward.RewardPars(), "ppo")
    rp = reward.RewardPars(lam=0.3)
    assert reward.for_algo(rp, "pirl") == rp
    assert reward.for_algo(rp, "rl") == replace(rp, lam=0.0)
