"""The HFI-amplitude environment (train/env.py): gymnasium API, seeding, resume, observation
source, reward wiring, lock loss and autoreset."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import pirlhfi.train  # noqa: F401  (registers the environment)
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.sim.machine import HEADROOM_V, load_limit_table
from pirlhfi.sim.metrics import position_error
from pirlhfi.train import checkpoint, reward
from pirlhfi.train.env import EnvConfig, HfiAmplitudeVecEnv

ENV_ID = "pirlhfi/HfiAmplitude-v0"


def _rollout(env, n: int, seed_actions: int = 0):
    rng = np.random.default_rng(seed_actions)
    out = []
    for _ in range(n):
        a = rng.uniform(-env.dv_max, env.dv_max, (env.num_envs, 1))
        obs, r, te, tr, info = env.step(a)
        out.append((obs.copy(), r.copy(), te.copy(), tr.copy(), info["V_h"].copy()))
    return out


def _same(a, b) -> bool:
    return all(
        all(np.array_equal(x, y) for x, y in zip(s, t, strict=True))
        for s, t in zip(a, b, strict=True)
    )


def test_check_env_passes_on_the_single_env():
    env = gym.make(ENV_ID).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the action is in volts (±1.75 V target offset), as the embedded actor's output format
        warnings.filterwarnings("ignore", ".*For Box action spaces, we recommend", UserWarning)
        check_env(env, skip_render_check=True)


def test_make_vec_and_the_trainer_contract():
    env = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(env, HfiAmplitudeVecEnv) and env.num_envs == 3
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert env.single_observation_space.shape == (6,)
    assert env.single_observation_space.dtype == np.float32
    assert env.single_action_space.shape == (1,)
    assert env.single_action_space.high[0] == pytest.approx(env.dv_max)
    assert env.obs_mean.shape == env.obs_scale.shape == (6,) and np.all(env.obs_scale > 0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 6) and obs.dtype == np.float32 and info["V_h"].shape == (3,)
    paper = HfiAmplitudeVecEnv(2, EnvConfig(obs="paper"))
    assert paper.single_observation_space.shape == (5,)


def test_seeding_reproduces_and_reset_after_it_too():
    runs = []
    for _ in range(2):
        env = HfiAmplitudeVecEnv(2)
        obs0, _ = env.reset(seed=7)
        first = _rollout(env, 15)
        obs1, _ = env.reset()
        second = _rollout(env, 15, seed_actions=1)
        runs.append((obs0, first, obs1, second))
    (a0, a1, a2, a3), (b0, b1, b2, b3) = runs
    assert np.array_equal(a0, b0) and np.array_equal(a2, b2)
    assert _same(a1, b1) and _same(a3, b3)
    other = HfiAmplitudeVecEnv(2)
    other.reset(seed=8)
    assert not _same(a1, _rollout(other, 15))


def test_get_state_set_state_resumes_exactly_through_a_checkpoint(tmp_path):
    cfg = EnvConfig(n_steps=12)  # autoresets inside the compared stretch
    env = HfiAmplitudeVecEnv(3, cfg)
    env.reset(seed=3)
    _rollout(env, 8)
    checkpoint.save(tmp_path, {"env": env.get_state()}, "t")
    expected = _rollout(env, 20, seed_actions=5)
    fresh = HfiAmplitudeVecEnv(3, cfg)
    fresh.reset(seed=99)  # a different history, overwritten by set_state
    fresh.set_state(checkpoint.load(tmp_path)["env"])
    assert _same(expected, _rollout(fresh, 20, seed_actions=5))


def test_observation_is_what_the_controller_forms():
    """The obs returned after a step is the int16 vector the controller's next 1 ms task stores
    (what the embedded actor sees), times the documented LSBs."""
    env = HfiAmplitudeVecEnv(2)
    env.reset(seed=1)
    _rollout(env, 30)
    obs, *_ = env.step(np.zeros((2, 1)))
    env.step(np.zeros((2, 1)))  # its first tick runs the 1 ms task that stores obs_vec
    stored = env._runner.controller.states["obs_vec"].astype(np.float64) * np.array(OBS_LSB)
    np.testing.assert_array_equal(obs, stored.astype(np.float32))


def test_action_is_clipped_quantized_and_applied():
    # lock_deg near 180 °: no lock-loss reset may hide the bound at 0.5 V
    delta = paper_setup(CtrlPars(vh_command="delta"))  # the paper's ΔV_h command, no pulses
    env = HfiAmplitudeVecEnv(2, EnvConfig(vh0_min=2.0, vh0_max=2.0, lock_deg=179.0), None, delta)
    _, info = env.reset(seed=0)
    assert np.all(info["V_h"] == 2.0)
    _, _, _, _, info = env.step(np.array([[10.0], [-0.1]]))
    np.testing.assert_allclose(info["V_h"], [2.25, 1.9], atol=0.5 / 1024)
    for _ in range(20):
        _, _, te, tr, info = env.step(np.array([[10.0], [-10.0]]))
        assert not (te.any() or tr.any())
    np.testing.assert_allclose(info["V_h"], [4.0, 0.5])  # the controller's bounds
    with pytest.raises(ParameterError, match="finite"):
        env.step(np.array([[np.nan], [0.0]]))


def test_truncation_autoresets_in_the_same_step():
    env = HfiAmplitudeVecEnv(2, EnvConfig(n_steps=5))
    env.reset(seed=2)
    for k in range(5):
        obs, _, te, tr, info = env.step(np.zeros((2, 1)))
        assert tr.all() == (k == 4) and not te.any()
    assert info["_final_obs"].all()
    # the new episode's first observation: a fresh controller (no block sums yet) and its V_h
    assert np.all(obs[:, :5] == 0) and np.all(info["final_obs"][:, 1:3] != 0)
    assert np.all((obs[:, 5] >= 0.5) & (obs[:, 5] <= 4.0))


def test_lock_loss_terminates_with_the_penalty():
    env = HfiAmplitudeVecEnv(2, EnvConfig(lock_deg=0.5, theta0_deg=10.0))
    env.reset(seed=4)
    _, r, te, tr, info = env.step(np.zeros((2, 1)))
    assert te.all() and not tr.any() and info["lock_lost"].all()
    assert np.all(r == np.float32(reward.lock_penalty(env.config.reward, reward.GAMMA)))
    assert info["_final_obs"].all()


def test_reward_terms_by_hand_on_a_recorded_step(monkeypatch):
    """Mode "all" (the first design) by hand; mode "carrier" in test_carrier_reward_terms."""
    env = HfiAmplitudeVecEnv(2, EnvConfig(reward=reward.RewardPars(hf="all")))
    env.reset(seed=5)
    seen = []
    advance = env._runner.advance

    def recording(*args, **kwargs):
        rec = advance(*args, **kwargs)
        seen.append({k: v.copy() for k, v in rec.items()})
        return rec

    monkeypatch.setattr(env._runner, "advance", recording)
    for _ in range(40):
        _, r, _, _, info = env.step(np.full((2, 1), 0.01))
    tr = {k: np.concatenate([b[k] for b in seen[-4:]]) for k in seen[-1]}  # last 40 ticks
    T_s, m = env.pars.timing.T_s, env.pars.motor
    last = slice(30, 40)
    err = position_error(tr["theta_e"][last], tr["theta_e_hat"][last])
    np.testing.assert_allclose(info["theta_err_sq"], np.mean(err**2, axis=0), rtol=1e-12)
    # HF part by the causal rule, written out sample by sample for motor 0
    M = 25
    x = tr["T_e"][:, 0]
    hf = []
    for n in range(30, 40):
        mean_n, mean_p = x[n - M + 1 : n + 1].mean(), x[n - M : n].mean()
        hf.append(x[n] - mean_n - 12 * (mean_n - mean_p))
    assert info["dT_hf"][0] == pytest.approx(np.ptp(hf), rel=1e-9)
    # residual: interval [t_j, t_j+1) for j = 29..38, the voltage commanded at tick j - 1
    rd = []
    for j in range(29, 39):
        i0, i1 = tr["i_d_meas"][j, 1], tr["i_d_meas"][j + 1, 1]
        q0, q1 = tr["i_q_meas"][j, 1], tr["i_q_meas"][j + 1, 1]
        w = tr["w_e_hat"][j, 1]
        rd.append(
            tr["v_d"][j - 1, 1]
            - m.R_s * (i0 + i1) / 2
            - m.L_d * (i1 - i0) / T_s
            + w * m.L_q * (q0 + q1) / 2
        )
    assert info["r_d"][1] == pytest.approx(np.mean(rd), rel=1e-9, abs=1e-12)
    J = (
        env.config.reward.w1 * info["theta_err_sq"]
        + env.config.reward.w2 * info["dT_hf"] ** 2
        + env.config.reward.w3 * info["P_loss"]
    )
    np.testing.assert_allclose(info["J"], J, rtol=1e-12)
    lam = env.config.reward.lam
    expect = np.clip(-J - lam * (info["r_d"] ** 2 + info["r_q"] ** 2), env.config.reward.r_min, 0)
    np.testing.assert_allclose(r, np.where(info["lock_lost"], r, expect).astype(np.float32))


def test_carrier_reward_terms_equal_the_analytic_carrier_loss():
    """Mode "carrier", constant V_h per motor: the step's carrier copper loss equals the
    analytic 1.5 R_s |I_h|²/2 of the carrier through the d-axis R-L load (the exact response of
    the sampled, zero-order-held sine: |(1 − a)/R / (z − a)|, a = e^{−R T_s / L_d}, z = e^{jω_h
    T_s}) within 5 % on average over steps 100-299 (a load or speed step inside the 10 ms
    window leaks into the estimate); P_loss = copper + iron, iron the larger at 1.2 kHz."""
    env = HfiAmplitudeVecEnv(4)
    env.reset(seed=5)
    p_cu = []
    for k in range(299):
        _, _, _, _, info = env.step(np.zeros((4, 1)))
        if k >= 99:
            p_cu.append(info["P_cu"])
    m, t = env.pars.motor, env.pars.timing
    a = math.exp(-m.R_s * t.T_s / m.L_d)
    z = complex(math.cos(2 * math.pi * t.f_h * t.T_s), math.sin(2 * math.pi * t.f_h * t.T_s))
    gain = abs((1 - a) / m.R_s / (z - a))  # A per V of carrier
    expect = 1.5 * m.R_s * (gain * info["V_h"]) ** 2 / 2
    np.testing.assert_allclose(np.mean(p_cu, axis=0), expect, rtol=0.05)
    np.testing.assert_allclose(info["P_loss"], info["P_cu"] + info["P_fe"], rtol=1e-12)
    assert np.all(info["P_fe"] > info["P_cu"])


def test_randomization_stays_within_its_bounds():
    cfg = EnvConfig(rand_R=0.15, rand_L=0.1, rand_noise=1.0)
    env = HfiAmplitudeVecEnv(64, cfg)
    env.reset(seed=0)
    p, m = env._runner.plant, env.pars.motor
    assert np.all(np.abs(p.R_s / m.R_s - 1) <= 0.15) and np.ptp(p.R_s) > 0.1 * m.R_s
    assert np.all(np.abs(p.L_d / m.L_d - 1) <= 0.1) and np.all(np.abs(p.L_q / m.L_q - 1) <= 0.1)
    assert np.all(p.L_d < p.L_q)


def test_load_limit_respects_the_voltage_limit():
    from pirlhfi.sim.machine import voltage_margin
    from pirlhfi.sim.params import SimPars

    pars = SimPars()
    rpm, top = load_limit_table(pars, 500.0, 4.0)
    assert np.all(voltage_margin(pars, rpm, top, 4.0) >= HEADROOM_V)
    above = np.minimum(top + 0.1 * pars.motor.T_n, pars.motor.T_n)
    assert np.all(voltage_margin(pars, rpm[top < 9], above[top < 9], 4.0) < HEADROOM_V)
    assert top[0] == pars.motor.T_n and np.all(np.diff(top) <= 0) and top[-1] < pars.motor.T_n


def test_bad_config_is_rejected():
    with pytest.raises(ParameterError, match="obs"):
        EnvConfig(obs="full")
    with pytest.raises(ParameterError, match="dv_max"):
        EnvConfig(dv_max=0.0)
    with pytest.raises(ParameterError, match="num_envs"):
        HfiAmplitudeVecEnv(0)
    assert math.isfinite(reward.lock_penalty(EnvConfig().reward, 0.99))
    with pytest.raises(ParameterError, match="vh0"):
        HfiAmplitudeVecEnv(1, EnvConfig(vh0_min=0.2))  # below the controller's V_h floor


def test_a_restart_leaves_the_other_motors_alone():
    """Without sensor noise (whose stream a restart advances by one sample), restarting motor 0
    mid-episode changes nothing for motor 1."""
    from dataclasses import replace

    from pirlhfi.sim.params import SimPars

    base = SimPars()
    pars = base.with_changes(sensors=replace(base.sensors, sigma_i=0.0))
    runs = []
    for restart in (False, True):
        env = HfiAmplitudeVecEnv(2, pars=pars)
        env.reset(seed=6)
        _rollout(env, 10)
        if restart:
            env._restart(np.array([True, False]))
        runs.append([(s[0][1], s[1][1], s[4][1]) for s in _rollout(env, 20, seed_actions=2)])
    assert _same(runs[0], runs[1])
