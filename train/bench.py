"""Speed of the learning side: environment transitions per second (``env``) and our DDPG against
stable-baselines3 DDPG (optional) on the same env (``trainer``).

``env``: for N = 16 and 64 motors the vector environment is reset, warmed up over an episode
boundary (so autoreset is inside the warm-up too) and stepped for about ``seconds`` s with
random actions. Everything in a step counts: ten controller + plant ticks, the reward, the
observation, autoresets. The first reset + step (compile or cache load) is timed separately.
Target: >= 20 k transitions/s at N = 64.

``trainer``:

Measures (1) ms per DDPG update (64-64, batch 128, one critic + one actor step + soft update,
batch sampling included), ours and SB3's, each the median of ``repeats`` blocks of
``updates`` updates on a replay filled by the env; (2) wall time until the mean reward of the
last ``window`` episodes reaches ``reward``, each trainer run with the same
hyperparameters on ``make_env(num_envs)`` from ``env_factory``, and the ratios. (2)
depends on how fast each happens to learn as well as on speed: one seed, read it with care.

Same for both: 64-64 ReLU nets, γ, τ, batch, buffer, warm-up of uniform actions, one update
per collected transition, Gaussian exploration. SB3 differs where its API does: one learning
rate for actor and critic, constant (ours 1e-4 / 1e-3 decaying to a tenth; SB3 gets the
critic's 1e-3), a constant exploration σ (the middle of our 0.2 -> 0.01 V schedule). SB3 sees
the observations normalized by the env's obs_mean/obs_scale, as our Actor and Critic do inside.
"""

from __future__ import annotations

import importlib
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ParameterError

__all__ = ["TrainBenchOptions", "env", "trainer"]

# The paper's DDPG, what Stable-Baselines3's DDPG implements (no TD3, CAPS, skip, validation).
PLAIN_DDPG = {"td3": False, "eval_every": 0, "smooth_t": 0.0, "smooth_s": 0.0, "skip_steps": 0}


@dataclass(frozen=True)
class TrainBenchOptions:
    """What ``trainer`` measures (see the module docstring)."""

    env_factory: str  # MODULE:FUNC giving make_env(num_envs) -> VectorEnv (the trainer's contract)
    num_envs: int = 4
    updates: int = 1000  # updates per timing block
    fill: int = 20_000  # replay rows for the timing
    repeats: int = 5  # timing blocks (median reported)
    reward: float | None = None  # target mean episode reward (None: no time-to-reward runs)
    window: int = 20  # episodes in the reward mean
    episodes: int = 200  # episode budget of each run
    learning_starts: int = 600
    seed: int = 0
    updates_per_transition: float = 1.0  # ours only, in the time-to-reward run (SB3 stays at 1)
    sb3: bool = True  # also measure stable-baselines3 (when installed)

    def __post_init__(self) -> None:
        if self.fill < 128 or self.updates < 1 or self.repeats < 1 or self.window < 1:
            raise ParameterError("need fill >= 128 (one batch), updates, repeats, window >= 1")


SIZES = (16, 64)
TARGET = {64: 20e3}  # transitions/s


def _env_rate(n: int, seconds: float) -> float:
    from pirlhfi.train.env import EnvConfig, HfiAmplitudeVecEnv

    env = HfiAmplitudeVecEnv(n, EnvConfig(n_steps=100))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-env.dv_max, env.dv_max, (256, n, 1))
    for k in range(120):  # crosses an autoreset
        env.step(actions[k % 256])
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(50):
            env.step(actions[k % 256])
            k += 1
    return k * n / (time.perf_counter() - t0)


def env(seconds: float = 2.0) -> dict:
    """Environment transitions/s (JSON-able; ``meets_targets`` says whether the target was
    reached)."""
    from pirlhfi.train.env import HfiAmplitudeVecEnv

    t0 = time.perf_counter()
    e = HfiAmplitudeVecEnv(1)
    e.reset(seed=0)
    e.step(np.zeros((1, 1)))
    t_first = time.perf_counter() - t0
    rates = {str(n): _env_rate(n, seconds) for n in SIZES}
    checks = {
        str(n): {"target": t, "measured": rates[str(n)], "ratio": rates[str(n)] / t}
        for n, t in TARGET.items()
    }
    return {
        "bench": "env",
        "threads": 1,
        "first_call_s": t_first,
        "transitions_per_s": rates,
        "targets": checks,
        "meets_targets": all(c["ratio"] >= 1.0 for c in checks.values()),
    }


def _factory(spec: str):
    module, _, func = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as e:
        raise ParameterError(f"env factory {spec!r} cannot be imported: {e}") from e


def _median_ms(blocks: dict, updates: int, repeats: int) -> dict[str, float]:
    """Median ms/update of each ``blocks[name](n)``, timed in alternation so load hits all alike."""
    for block in blocks.values():
        block(min(updates, 100))  # warm-up: first-call allocations and dispatch caches
    times: dict[str, list[float]] = {name: [] for name in blocks}
    for _ in range(repeats):
        for name, block in blocks.items():
            t0 = time.perf_counter()
            block(updates)
            times[name].append((time.perf_counter() - t0) / updates * 1e3)
    return {name: statistics.median(t) for name, t in times.items()}


def _our_update_block(make_env, args: TrainBenchOptions):
    """Our update (batch sampling included) on a replay filled by the env: block(n) runs n."""
    import torch

    from pirlhfi.train.ddpg import DDPGConfig, Learner, env_contract
    from pirlhfi.train.replay import ReplayBuffer

    torch.set_num_threads(1)
    cfg = DDPGConfig(seed=args.seed, **PLAIN_DDPG)
    envs = make_env(args.num_envs)
    obs, _ = envs.reset(seed=args.seed)
    learner = Learner(cfg, env_contract(envs, cfg.hidden))
    rb = ReplayBuffer(args.fill, obs.shape[1], 1)
    rng = np.random.default_rng(args.seed)
    for _ in range(args.fill // args.num_envs):
        action = rng.uniform(-envs.dv_max, envs.dv_max, (args.num_envs, 1)).astype(np.float32)
        next_obs, reward, terminated, truncated, infos = envs.step(action)
        real_next = next_obs.copy()
        done = terminated | truncated
        if done.any():
            real_next[done] = np.stack(infos["final_obs"][done])
        rb.add(obs, action, reward, real_next, terminated)
        obs = next_obs
    idx, batch = rb.new_batch(cfg.batch_size)
    gen = torch.Generator().manual_seed(args.seed)

    def block(n: int) -> None:
        for _ in range(n):
            rb.sample_into(idx, batch, gen)
            learner.update(batch, gen)

    return block


def _sb3_model(make_env, args: TrainBenchOptions):
    """SB3 DDPG on our env through a VecEnv adapter, with our hyperparameters."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecEnv

    from pirlhfi.train.ddpg_config import DDPGConfig

    class Adapter(VecEnv):
        """Our SAME_STEP gymnasium VectorEnv as an SB3 VecEnv, observations normalized
        ((obs - obs_mean) / obs_scale); records finished episodes."""

        def __init__(self, envs: gym.vector.VectorEnv) -> None:
            self.envs = envs
            n_obs = envs.single_observation_space.shape
            space = gym.spaces.Box(-np.inf, np.inf, n_obs, np.float32)
            super().__init__(envs.num_envs, space, envs.single_action_space)
            self.returns: list[float] = []
            self.ends_s: list[float] = []  # perf_counter at each episode end
            self._ret = np.zeros(envs.num_envs)
            self._actions = None

        def _norm(self, obs: np.ndarray) -> np.ndarray:
            return ((obs - self.envs.obs_mean) / self.envs.obs_scale).astype(np.float32)

        def reset(self):
            obs, _ = self.envs.reset(seed=args.seed)
            self._ret[:] = 0
            return self._norm(obs)

        def step_async(self, actions) -> None:
            self._actions = actions

        def step_wait(self):
            obs, reward, terminated, truncated, infos = self.envs.step(self._actions)
            self._ret += reward
            done = terminated | truncated
            out_infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(done):
                out_infos[i] = {
                    "terminal_observation": self._norm(np.asarray(infos["final_obs"][i])),
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
                self.returns.append(float(self._ret[i]))
                self.ends_s.append(time.perf_counter())
                self._ret[i] = 0
            return self._norm(obs), reward, done, out_infos

        def close(self) -> None:
            self.envs.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.envs, attr_name)] * self.num_envs

        def set_attr(self, attr_name, value, indices=None) -> None:
            setattr(self.envs, attr_name, value)

        def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
            return [getattr(self.envs, method_name)(*method_args, **method_kwargs)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

    torch.set_num_threads(1)
    cfg = DDPGConfig(seed=args.seed, **PLAIN_DDPG)
    venv = Adapter(make_env(args.num_envs))
    # SB3 adds its noise to the action scaled to [-1, 1]: σ in volts / dv_max.
    sigma = 0.5 * (cfg.noise_start + cfg.noise_end) / float(venv.envs.dv_max)
    model = DDPG(
        "MlpPolicy",
        venv,
        learning_rate=cfg.critic_lr,
        buffer_size=cfg.buffer_size,
        learning_starts=args.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=1,
        gradient_steps=-1,  # one update per collected transition, as ours
        action_noise=NormalActionNoise(np.zeros(1), sigma * np.ones(1)),
        policy_kwargs={"net_arch": list(cfg.hidden)},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    return model, venv


def _sb3_update_block(make_env, args: TrainBenchOptions):
    """SB3's update on a replay filled by the env: block(n) runs n."""
    model, _ = _sb3_model(make_env, args)
    model.learning_starts = args.fill
    model.learn(total_timesteps=args.fill)  # fills the replay, no update yet

    def block(n: int) -> None:
        model.train(gradient_steps=n, batch_size=model.batch_size)

    return block


def _first_reaching(returns: list[float], walls: list[float], target: float, window: int):
    """(episode, wall s) when the mean of the last ``window`` returns first reaches ``target``."""
    for k in range(window, len(returns) + 1):
        if np.mean(returns[k - window : k]) >= target:
            return k, walls[k - 1]
    return None, None


def _our_time_to_reward(make_env, args: TrainBenchOptions) -> dict:
    import csv

    from pirlhfi.train.ddpg import DDPGConfig, train

    cfg = DDPGConfig(
        **PLAIN_DDPG,
        seed=args.seed,
        episodes=args.episodes,
        num_envs=args.num_envs,
        learning_starts=args.learning_starts,
        updates_per_transition=args.updates_per_transition,
        checkpoint_every=args.episodes,
    )
    with tempfile.TemporaryDirectory() as tmp:
        result = train(cfg, make_env, Path(tmp) / "run", progress=False)
        with open(Path(tmp) / "run" / "train_log.csv", newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    returns = [float(r["reward"]) for r in rows]
    walls = [float(r["wall_s"]) for r in rows]
    episode, wall = _first_reaching(returns, walls, args.reward, args.window)
    return {
        "episode": episode,
        "wall_s": wall,
        "run_wall_s": result["wall_s"],
        "run_env_steps": result["env_steps"],
    }


def _sb3_time_to_reward(make_env, args: TrainBenchOptions) -> dict:
    from stable_baselines3.common.callbacks import BaseCallback

    model, venv = _sb3_model(make_env, args)

    class StopAtBudget(BaseCallback):
        def _on_step(self) -> bool:
            if len(venv.returns) >= args.episodes:
                return False
            recent = venv.returns[-args.window :]
            return not (len(recent) == args.window and np.mean(recent) >= args.reward)

    t0 = time.perf_counter()
    model.learn(total_timesteps=10**9, callback=StopAtBudget())
    walls = [t - t0 for t in venv.ends_s]
    episode, wall = _first_reaching(venv.returns, walls, args.reward, args.window)
    run_wall = time.perf_counter() - t0
    return {
        "episode": episode,
        "wall_s": wall,
        "run_wall_s": run_wall,
        "run_env_steps": model.num_timesteps,
    }


def _ratio(slow, fast):
    return None if slow is None or fast is None or fast <= 0 else slow / fast


def trainer(args: TrainBenchOptions) -> dict:
    """The measurements as a JSON-able dict (no pass/fail budget: the targets are for the HFI env)."""
    make_env = _factory(args.env_factory)
    result: dict = {
        "env_factory": args.env_factory,
        "num_envs": args.num_envs,
        "seed": args.seed,
        "ours_updates_per_transition": args.updates_per_transition,
    }
    try:
        import stable_baselines3
    except ImportError:
        stable_baselines3 = None
    with_sb3 = args.sb3 and stable_baselines3 is not None
    blocks = {"ours": _our_update_block(make_env, args)}
    if with_sb3:
        result["sb3_version"] = stable_baselines3.__version__
        blocks["sb3"] = _sb3_update_block(make_env, args)
    else:
        result["sb3"] = (
            "skipped" if not args.sb3 else "not installed (pip install stable-baselines3)"
        )
    for name, ms in _median_ms(blocks, args.updates, args.repeats).items():
        result[f"{name}_update_ms"] = ms
    if args.reward is not None:
        result["ours_to_reward"] = _our_time_to_reward(make_env, args)
    if with_sb3:
        result["update_speedup"] = _ratio(result["sb3_update_ms"], result["ours_update_ms"])
    if with_sb3 and args.reward is not None:
        result["sb3_to_reward"] = _sb3_time_to_reward(make_env, args)
        result["to_reward_speedup"] = _ratio(
            result["sb3_to_reward"]["wall_s"], result["ours_to_reward"]["wall_s"]
        )
    return result
