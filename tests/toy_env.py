"""A tiny natively vectorized gymnasium VectorEnv that follows the trainer's environment contract.

Task: steer an amplitude ``a`` (V, kept in [0.5, 4]) onto a slowly moving target with steps
``Δa`` in [-dv_max, dv_max] per step. Observation (5,), float32:
``[a, target, target - a + noise, sin(phase), cos(phase)]``. Reward
``1 - (a - target)² - lam·0.1·a²`` (the λ term plays the part of the physics residual: an extra
amplitude cost). ``|a - target| > 1`` terminates the episode with a penalty of -10, so a
random walk loses lock within tens of steps and a tracking policy survives; otherwise the
episode is truncated after ``horizon`` steps.

The contract (see pirlhfi.train.ddpg): ``num_envs``; single spaces Box(n_obs,) and
Box(-dv_max, dv_max, (1,)); ``obs_mean``, ``obs_scale``, ``dv_max``; SAME_STEP autoreset with
``infos["final_obs"]``/``infos["_final_obs"]``; ``infos["V_h"]``; ``reset(seed=s)``;
``get_state()``/``set_state(state)`` for an exact resume.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pirlhfi.sim.ctrl_pars import CtrlPars

A_MIN, A_MAX = 0.5, 4.0  # V, amplitude bounds
LOSS_LIMIT = 1.0  # V, |a - target| beyond this terminates
LOSS_PENALTY = -10.0
START_SPREAD = 0.75  # V, initial a is the target ± up to this
TARGET_SWING = 0.3  # V, amplitude of the target's sinusoid
TARGET_PERIOD = 100  # steps
OBS_NOISE = 0.01  # V, std of the noise on the error entry


class ToyAmplitudeVecEnv(VectorEnv):
    """N independent amplitude-tracking tasks stepped as numpy arrays."""

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, lam: float = 0.0, horizon: int = 300, dv_max: float = 0.2):
        self.num_envs = num_envs
        self.lam = lam
        self.command = "delta"  # the action is a step of the amplitude
        self.ctrl_pars = CtrlPars(vh_command="delta")
        self.horizon = horizon
        self.dv_max = dv_max
        self.obs_mean = np.array([2.25, 2.25, 0.0, 0.0, 0.0], dtype=np.float32)
        self.obs_scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0], dtype=np.float32)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
        self.single_action_space = gym.spaces.Box(-dv_max, dv_max, (1,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rng = np.random.default_rng(0)
        self.a = np.zeros(num_envs)
        self.base = np.zeros(num_envs)
        self.phase0 = np.zeros(num_envs)
        self.t = np.zeros(num_envs, dtype=np.int64)

    def _start(self, mask: np.ndarray) -> None:
        k = int(mask.sum())
        self.base[mask] = self._rng.uniform(1.0, 3.5, k)
        self.phase0[mask] = self._rng.uniform(0.0, 2 * np.pi, k)
        self.t[mask] = 0
        start = self._target()[0][mask] + self._rng.uniform(-START_SPREAD, START_SPREAD, k)
        self.a[mask] = np.clip(start, A_MIN, A_MAX)

    def _target(self) -> tuple[np.ndarray, np.ndarray]:
        phase = self.phase0 + 2 * np.pi * self.t / TARGET_PERIOD
        return self.base + TARGET_SWING * np.sin(phase), phase

    def _obs(self) -> np.ndarray:
        target, phase = self._target()
        err = target - self.a + self._rng.normal(0.0, OBS_NOISE, self.num_envs)
        return np.stack([self.a, target, err, np.sin(phase), np.cos(phase)], 1).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start every episode afresh; ``seed`` reseeds the env's one numpy Generator."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._start(np.ones(self.num_envs, dtype=bool))
        return self._obs(), {"V_h": self.a.copy()}

    def step(self, actions):
        """Apply Δa (N, 1) in V; ended episodes restart in the same step (SAME_STEP)."""
        da = np.clip(
            np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -self.dv_max, self.dv_max
        )
        self.a = np.clip(self.a + da, A_MIN, A_MAX)
        self.t += 1
        target, _ = self._target()
        err = self.a - target
        reward = 1.0 - err**2 - self.lam * 0.1 * self.a**2
        terminated = np.abs(err) > LOSS_LIMIT
        reward[terminated] += LOSS_PENALTY
        truncated = (self.t >= self.horizon) & ~terminated
        obs = self._obs()
        infos = {"V_h": self.a.copy()}
        done = terminated | truncated
        if done.any():
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = done.copy()
            self._start(done)
            obs[done] = self._obs()[done]
        return obs, reward.astype(np.float32), terminated, truncated, infos

    def get_state(self) -> dict:
        """Everything needed to continue exactly: RNG state and the in-progress episodes."""
        return {
            "rng": self._rng.bit_generator.state,
            "a": self.a.copy(),
            "base": self.base.copy(),
            "phase0": self.phase0.copy(),
            "t": self.t.copy(),
        }

    def set_state(self, state: dict) -> None:
        """Restore what ``get_state`` returned."""
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = state["rng"]
        self.a = np.array(state["a"], dtype=np.float64)
        self.base = np.array(state["base"], dtype=np.float64)
        self.phase0 = np.array(state["phase0"], dtype=np.float64)
        self.t = np.array(state["t"], dtype=np.int64)


def make_toy_env(num_envs: int, lam: float = 0.0) -> ToyAmplitudeVecEnv:
    """The trainer's ``make_env(num_envs)`` hook for the toy task (lam: its amplitude cost)."""
    return ToyAmplitudeVecEnv(num_envs, lam)


def toy_validate(actor) -> float:
    """A deterministic validation score of an actor on the toy task (no random draws): the mean
    squared gap between its step and the step that closes the error, on fixed observations."""
    import torch

    err = torch.linspace(-0.9, 0.9, 19)
    obs = torch.stack([2.0 + 0 * err, 2.0 + err, err, 0 * err, 1.0 + 0 * err], dim=1)
    with torch.no_grad():
        step = actor(obs)[:, 0]
    want = err.clamp(-float(actor.dv_max), float(actor.dv_max))
    return float(torch.mean((step - want) ** 2))
