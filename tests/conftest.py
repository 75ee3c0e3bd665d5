"""Shared fixtures: a cache folder for C builds, and small actors with realistic observations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from contracts import contract

# Paper observation [i_d (A), i_q (A), ω_e (rad/s), T_e (N·m), T_L (N·m)] (+ V_h (V)).
OBS_MEAN = np.array([0.0, 10.0, 100.0, 2.0, 2.0, 2.0])
OBS_SCALE = np.array([5.0, 20.0, 200.0, 5.0, 5.0, 1.0])
IN_LSB = np.array([100 / 32768, 100 / 32768, 4000 / 32768, 40 / 32768, 40 / 32768, 8 / 32768])


@pytest.fixture(scope="session")
def cbuild_dir(request: pytest.FixtureRequest) -> Path:
    """Folder for cffi builds, kept across runs (builds are keyed on a hash of their inputs)."""
    return Path(request.config.cache.mkdir("cbuild"))


def _rollouts(n: int, n_obs: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] * 1e-3
    f = rng.uniform(0.5, 20.0, size=(3, n_obs))
    ph = rng.uniform(0, 2 * np.pi, size=(3, n_obs))
    amp = rng.uniform(0.2, 1.0, size=(3, n_obs))
    u = sum(amp[k] * np.sin(2 * np.pi * f[k] * t + ph[k]) for k in range(3))
    u = u + 0.02 * np.cumsum(rng.standard_normal((n, n_obs)), axis=0) / np.sqrt(n / 1000)
    return OBS_MEAN[:n_obs] + OBS_SCALE[:n_obs] * u


@pytest.fixture(scope="session")
def rollouts():
    """Factory: rollouts(n, n_obs, seed) -> n observations (SI) along smooth synthetic
    trajectories (slow sinusoids plus a random walk, 1 ms steps), the stand-in for recorded
    closed-loop states."""
    return _rollouts


@pytest.fixture(scope="session")
def in_lsb():
    """Factory: in_lsb(n_obs) -> the int16 observation LSBs (SI) used by the tests."""
    return lambda n_obs: IN_LSB[:n_obs].copy()


@pytest.fixture(scope="session")
def make_actor():
    """Factory: make_actor(n_obs, hidden, seed) -> a seeded, randomly initialized Actor."""
    import torch

    from pirlhfi.train.networks import Actor

    def make(n_obs: int = 5, hidden: tuple[int, ...] = (64, 64), seed: int = 0) -> Actor:
        torch.manual_seed(seed)
        c = contract(n_obs, 0.5, hidden, OBS_MEAN[:n_obs], OBS_SCALE[:n_obs])
        return Actor(c).eval()

    return make
