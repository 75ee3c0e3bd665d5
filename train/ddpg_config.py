"""DDPG hyperparameters of one training run (paper 3.4.1 defaults); no torch import, so the run
configuration (pirlhfi.config) loads without it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pirlhfi.sim.errors import ParameterError
from pirlhfi.train import reward as rw

__all__ = ["DDPGConfig"]


@dataclass(frozen=True)
class DDPGConfig:
    """Hyperparameters of a run (paper 3.4.1 defaults; actor/critic lr are CleanRL's)."""

    algo: str = "pirl"  # "pirl" or "rl" (reward.ALGOS): the run's label; make_env sets λ
    seed: int = 0
    episodes: int = 4000  # budget, finished episodes
    num_envs: int = 16  # environments stepped together
    gamma: float = rw.GAMMA
    tau: float = 0.005  # soft target update
    batch_size: int = 128
    buffer_size: int = 1_000_000  # transitions
    hidden: tuple[int, ...] = (64, 64)
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    lr_final_ratio: float = 0.1  # lr decays linearly to lr·ratio over the budget
    noise_start: float = 0.2  # V, exploration σ at the start
    noise_end: float = 0.01  # V, exploration σ at the end of the budget
    learning_starts: int = 10_000  # transitions of uniform actions before the first update
    updates_per_transition: float = 1.0
    convergence_window: int = 100  # episodes
    convergence_tol: float = 0.005  # relative change of the windowed mean reward
    stop_at_convergence: bool = False
    checkpoint_every: int = 100  # episodes

    def __post_init__(self) -> None:
        if self.algo not in rw.ALGOS:
            raise ParameterError(f"algo must be one of {list(rw.ALGOS)}, got {self.algo!r}")
        positive_ints = ("episodes", "num_envs", "batch_size", "buffer_size", "convergence_window")
        for name in (*positive_ints, "checkpoint_every"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ParameterError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not (0 < self.gamma < 1 and 0 < self.tau <= 1 and 0 < self.lr_final_ratio <= 1):
            raise ParameterError("need 0 < gamma < 1, 0 < tau <= 1, 0 < lr_final_ratio <= 1")
        for name in ("actor_lr", "critic_lr", "noise_start", "updates_per_transition"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.noise_end) and self.noise_end >= 0):
            raise ParameterError(f"noise_end must be finite and >= 0 V, got {self.noise_end!r}")
        if not (self.batch_size <= self.learning_starts <= self.buffer_size):
            raise ParameterError(
                f"need batch_size <= learning_starts <= buffer_size, got "
                f"{self.batch_size}, {self.learning_starts}, {self.buffer_size}"
            )
        if not (0 < self.convergence_tol < 1):
            raise ParameterError(f"convergence_tol must be in (0, 1), got {self.convergence_tol}")
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ParameterError(
                f"hidden must be a non-empty tuple of sizes >= 1, got {self.hidden}"
            )
