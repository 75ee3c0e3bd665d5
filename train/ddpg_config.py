"""DDPG/TD3 hyperparameters of one training run (the product's defaults; the paper's 3.4.1
setup is the paper preset); no torch import, so the run configuration (pirlhfi.config) loads
without it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pirlhfi.sim.errors import ParameterError
from pirlhfi.train import reward as rw

__all__ = ["DDPGConfig"]


@dataclass(frozen=True)
class DDPGConfig:
    """Hyperparameters of a run: the product's learner (README 'Learned amplitude': TD3, γ 0.9,
    CAPS, skipped episode starts, validation); the paper preset pins 3.4.1's DDPG; actor/critic
    lr are CleanRL's."""

    algo: str = "pirl"  # "pirl" or "rl" (reward.ALGOS): the run's label; make_env sets λ
    seed: int = 0
    episodes: int = 240  # budget, finished episodes (the paper's 4000 of 0.3 s: paper preset)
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
    learning_starts: int = 4000  # transitions of uniform actions before the first update
    updates_per_transition: float = 0.25  # (the paper: 1)
    convergence_window: int = 100  # episodes
    convergence_tol: float = 0.005  # relative change of the windowed mean reward
    stop_at_convergence: bool = False
    checkpoint_every: int = 100  # episodes
    reward_scale: float = 1.0  # rewards are multiplied by this before the critic sees them
    td3: bool = True  # TD3 (Fujimoto 2018): twin critics (the smaller target Q), target
    # policy smoothing, delayed actor and target updates; off: the paper's DDPG
    policy_delay: int = 2  # TD3: critic updates per actor and target update
    target_noise: float = 0.2  # TD3: target smoothing noise σ, fraction of the action bound
    target_noise_clip: float = 0.5  # TD3: its clip, fraction of the action bound
    smooth_t: float = 1.0  # CAPS (Mysore et al. 2021) temporal smoothness weight: the actor
    # loss adds smooth_t · mean(((π(s) − π(s′)) / a_max)²), s′ the next observation
    smooth_s: float = 1.0  # CAPS spatial smoothness weight: + smooth_s · mean(((π(s) −
    # π(s + ε)) / a_max)²), ε ~ N(0, (smooth_sigma · obs_scale)²) per entry
    smooth_sigma: float = 0.1  # the spatial perturbation σ, fraction of each entry's obs_scale
    skip_steps: int = 20  # the first skip_steps transitions of every episode stay out of the
    # replay (its start from rest looks like a standstill at no load, with other costs)
    eval_every: int = 16  # episodes between validations of the deterministic actor (0: none);
    # with it the run keeps the best validated actor (actor.safetensors; the last one in
    # actor_last.safetensors)
    stop_on_plateau: int = 0  # stop after this many validations without a better score (0: no)
    eval_set: str = "training"  # the validation set (train/validation.py):
    # "training": eval_episodes training-distribution episodes (fixed profiles); "suite": the
    # evaluation suite's nominal scenarios (the full suite's steady and dynamic ones, the J
    # the evaluation reports), at the noise seed eval_seed, apart from the evaluation's
    eval_episodes: int = 16  # validation set "training": its number of episodes
    eval_seed: int = 7777  # its seed (profiles and sensor noise), apart from the training's
    eval_noise_seeds: int = 1  # the validation's sensor-noise seeds eval_seed, eval_seed + 1,
    # ...: its J is the mean over them (one draw's noise flatters the best of many validations)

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
        if not (math.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ParameterError(f"reward_scale must be finite and > 0, got {self.reward_scale}")
        if not (isinstance(self.policy_delay, int) and self.policy_delay >= 1):
            raise ParameterError(f"policy_delay must be an integer >= 1, got {self.policy_delay}")
        for name in ("smooth_t", "smooth_s", "smooth_sigma"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} must be finite and >= 0, got {v!r}")
        if not (isinstance(self.skip_steps, int) and self.skip_steps >= 0):
            raise ParameterError(f"skip_steps must be an integer >= 0, got {self.skip_steps!r}")
        for name in ("target_noise", "target_noise_clip"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} must be finite and >= 0, got {v!r}")
        if self.eval_set not in ("training", "suite"):
            raise ParameterError(f"eval_set must be 'training' or 'suite', got {self.eval_set!r}")
        if not (isinstance(self.eval_episodes, int) and self.eval_episodes >= 1):
            raise ParameterError(f"eval_episodes must be an integer >= 1, got {self.eval_episodes}")
        if not (isinstance(self.eval_noise_seeds, int) and self.eval_noise_seeds >= 1):
            raise ParameterError(
                f"eval_noise_seeds must be an integer >= 1, got {self.eval_noise_seeds!r}"
            )
        for name in ("eval_every", "stop_on_plateau", "eval_seed"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ParameterError(f"{name} must be an integer >= 0, got {v!r}")
        if self.stop_on_plateau and not self.eval_every:
            raise ParameterError("stop_on_plateau needs eval_every > 0 (it counts validations)")
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ParameterError(
                f"hidden must be a non-empty tuple of sizes >= 1, got {self.hidden}"
            )
