"""The quantizer's calibration set: observations the trained actor meets in the training env."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["record_states", "rollout"]


def record_states(actor, envs, episodes: int, n_steps: int, seed: int) -> np.ndarray:
    """Observations (SI, float64 [M, n_obs]) of ``episodes`` × ``n_steps`` steps of the vector
    env ``envs`` (reset with seed) driven by the actor (deterministic, no exploration noise)."""
    obs, _ = envs.reset(seed=seed)
    states = []
    with torch.no_grad():
        for _ in range(episodes * n_steps):
            states.append(obs.astype(np.float64))
            act = actor(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()
            obs, *_ = envs.step(act)
    envs.close()
    return np.concatenate(states, axis=0)


def rollout(make_env, episodes: int, n_steps: int, seed: int):
    """actor -> record_states of a fresh ``make_env()`` driven by it: the states an actor visits
    in closed loop (the DAgger rollout of export/sizing.py)."""
    return lambda actor: record_states(actor, make_env(), episodes, n_steps, seed)
