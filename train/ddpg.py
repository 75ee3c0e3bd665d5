"""DDPG for the HFI amplitude (paper 3.4.1, Algorithm 1), CleanRL-style: config, seeding, loop.

Environment contract (the HFI env and tests/toy_env.py follow it). ``make_env(num_envs)``
returns a gymnasium 1.x ``VectorEnv`` with

- ``single_observation_space`` Box(n_obs,) float32 in SI units, ``single_action_space``
  Box(-dv_max, dv_max, (1,)) in volts (ΔV_h per 1 ms step);
- attributes ``obs_mean``, ``obs_scale`` (numpy (n_obs,)) and ``dv_max`` (V): the Actor's
  normalization and output bound; ``ctrl_pars`` (sim CtrlPars): the controller tuning the
  action drives, whose command settings (vh_command: what the action means) go with
  the bound and the normalization into the actor's contract (``env_contract``);
- ``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``: an ended episode restarts in the
  same step; ``infos["final_obs"][i]`` (where ``infos["_final_obs"][i]``) is its true last obs;
- ``infos["V_h"]`` (N,) the amplitude in V after the step; rewards (N,) per env;
- ``reset(seed=s)`` makes the run reproducible; ``get_state()`` returns, as JSON-able values
  and numpy arrays, everything the env needs to continue exactly (its RNG state *and* the
  in-progress episodes: a checkpoint falls mid-episode for some envs), ``set_state(state)``
  restores it.

``algo`` names the run (PIRL or standard RL); the caller builds ``make_env`` with that
algorithm's reward (reward.for_algo: λ of the reward config for PIRL, 0 for standard RL);
nothing else differs between the two.

Schedules (``progress`` = finished episodes / episode budget, in [0, 1]):
exploration σ = noise_start + (noise_end − noise_start)·progress (V, Gaussian, action clipped to
±dv_max); learning rates linear from lr to lr·lr_final_ratio. Before ``learning_starts``
transitions the actions are uniform in ±dv_max and no update runs; after it,
``updates_per_transition`` updates per collected transition (1 = the paper; N per vector step).
Options beside the paper's DDPG (DDPGConfig): TD3, CAPS smoothness terms in the actor loss,
the first ``skip_steps`` transitions of each episode kept out of the replay, reward scale,
periodic validation keeping the best actor.

A "schedule" actor (the contract's command: a correction to the tuned schedule) starts at
exactly zero output (its last layer zero: the first policy IS the schedule), and with
validation on, the initial actor is scored too (at episode 0, before any update), so the kept
actor's validation J is never above the schedule's; result.json's ``schedule_beaten_wall_s``
is the training wall time (s) of the first validation below that episode-0 score (None: never,
or no episode-0 validation).

Convergence (Algorithm 1, "average episode reward changes < 0.5 % over 100 episodes"): after
each finished episode, once ≥ 2·W exist (W = convergence_window = 100),
``|mean(R[-W:]) − mean(R[-2W:-W])| < convergence_tol · |mean(R[-2W:-W])|`` with tol 0.005.
The first episode where it holds and the wall time then are recorded; training goes on to the
budget unless ``stop_at_convergence``. The loop ends after the vector step in which the budget
is reached, so up to num_envs − 1 episodes more may be logged.

Output folder: ``actor.safetensors`` + ``actor.json`` (the exporter's input), ``train_log.csv``
(one row per episode, flushed per row), ``checkpoint/`` (see checkpoint.py), ``result.json``.
A checkpoint (every ``checkpoint_every`` episodes and at the end) holds the four networks, both
optimizers, the replay buffer, torch's global and the trainer's generator states, the env's
``get_state()``, the current observations and per-env episode accumulators, the counters and
the reward history: ``resume`` continues bit-identically; log rows written after the
checkpoint are dropped and written again.
"""

from __future__ import annotations

import copy
import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from tqdm import tqdm

from pirlhfi.sim.actor_contract import ActorContract
from pirlhfi.sim.atomic import write_text_atomic
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.train import checkpoint
from pirlhfi.train.actor_io import save_actor
from pirlhfi.train.ddpg_config import DDPGConfig
from pirlhfi.train.networks import Actor, Critic, zero_output
from pirlhfi.train.replay import ReplayBuffer

LOG_COLUMNS = (
    "episode",
    "env_steps",
    "updates",
    "wall_s",
    "reward",
    "mean_V_h",
    "noise_sigma",
    "actor_lr",
    "critic_lr",
    "critic_loss",
    "actor_loss",
)


class Learner:
    """Actor, critic, their targets and Adam optimizers; ``update`` is one DDPG gradient step.

    Tuned for small nets on one CPU thread: fused Adam, the actor's gradient by
    ``autograd.grad`` w.r.t. its own parameters only (the critic's ``.grad`` is left alone, no
    freezing), one ``torch._foreach_lerp_`` for both soft target updates.
    """

    def __init__(self, cfg: DDPGConfig, contract: ActorContract):
        self.cfg = cfg
        if contract.hidden != tuple(cfg.hidden):
            raise ParameterError(f"contract hidden {contract.hidden} != ddpg.hidden {cfg.hidden}")
        self.actor = Actor(contract)
        if contract.command == "schedule":  # start as the schedule: no correction
            zero_output(self.actor)
        self.critic = Critic(self.actor, cfg.hidden)
        self.critics = [self.critic] + ([Critic(self.actor, cfg.hidden)] if cfg.td3 else [])
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_targets = [copy.deepcopy(c) for c in self.critics]
        self.actor_params = list(self.actor.parameters())
        self.critic_params = [p for c in self.critics for p in c.parameters()]
        self.target_params = [*self.actor_target.parameters()]
        self.target_params += [p for c in self.critic_targets for p in c.parameters()]
        self.online_params = [*self.actor_params, *self.critic_params]
        self.dv_max = float(contract.action_bound)
        self.obs_scale = self.actor.obs_scale.clone()
        self.n_updates = 0
        for p in self.target_params:
            p.requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor_params, lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic_params, lr=cfg.critic_lr, fused=True)

    def set_lr(self, actor_lr: float, critic_lr: float) -> None:
        """Set both optimizers' learning rates."""
        for group in self.actor_opt.param_groups:
            group["lr"] = actor_lr
        for group in self.critic_opt.param_groups:
            group["lr"] = critic_lr

    def update(
        self, b: dict[str, torch.Tensor], gen: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """One critic step on batch ``b`` and (DDPG: every time; TD3: every policy_delay-th)
        one actor step and soft target update; the critic loss and the actor loss (None when
        the actor did not step). gen draws TD3's target smoothing noise."""
        cfg = self.cfg
        with torch.no_grad():
            a_next = self.actor_target(b["next_obs"])
            if cfg.td3 and cfg.target_noise > 0:
                eps = torch.randn(a_next.shape, generator=gen) * (cfg.target_noise * self.dv_max)
                clip = cfg.target_noise_clip * self.dv_max
                a_next = (a_next + eps.clamp(-clip, clip)).clamp(-self.dv_max, self.dv_max)
            q_next = self.critic_targets[0](b["next_obs"], a_next)
            for c in self.critic_targets[1:]:  # TD3: the smaller of the twin estimates
                q_next = torch.minimum(q_next, c(b["next_obs"], a_next))
            target = b["reward"] + cfg.gamma * (1.0 - b["terminated"]) * q_next
        critic_loss = sum(
            torch.nn.functional.mse_loss(c(b["obs"], b["action"]), target) for c in self.critics
        )
        critic_grads = torch.autograd.grad(critic_loss, self.critic_params)
        for p, g in zip(self.critic_params, critic_grads, strict=True):
            p.grad = g
        self.critic_opt.step()
        self.n_updates += 1
        if cfg.td3 and self.n_updates % cfg.policy_delay:
            return critic_loss.detach(), None
        # The actor's loss differentiates through the critic; grad() w.r.t. the actor's
        # parameters only leaves the critic's .grad untouched.
        a = self.actor(b["obs"])
        actor_loss = -self.critic(b["obs"], a).mean()
        if cfg.smooth_t > 0:  # CAPS temporal: the action changes little from step to step
            d = (a - self.actor(b["next_obs"])) / self.dv_max
            actor_loss = actor_loss + cfg.smooth_t * d.square().mean()
        if cfg.smooth_s > 0:  # CAPS spatial: nearby states get nearby actions
            eps = torch.randn(b["obs"].shape, generator=gen) * (cfg.smooth_sigma * self.obs_scale)
            d = (a - self.actor(b["obs"] + eps)) / self.dv_max
            actor_loss = actor_loss + cfg.smooth_s * d.square().mean()
        actor_grads = torch.autograd.grad(actor_loss, self.actor_params)
        for p, g in zip(self.actor_params, actor_grads, strict=True):
            p.grad = g
        self.actor_opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(self.target_params, self.online_params, cfg.tau)
        return critic_loss.detach(), actor_loss.detach()

    def state_dict(self) -> dict:
        """Networks and optimizers, for a checkpoint."""
        state = {
            "actor": self.actor.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "n_updates": self.n_updates,
        }
        for k, (c, t) in enumerate(zip(self.critics, self.critic_targets, strict=True)):
            suffix = "" if k == 0 else str(k + 1)
            state[f"critic{suffix}"] = c.state_dict()
            state[f"critic{suffix}_target"] = t.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore what ``state_dict`` returned."""
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        for k, (c, t) in enumerate(zip(self.critics, self.critic_targets, strict=True)):
            suffix = "" if k == 0 else str(k + 1)
            c.load_state_dict(state[f"critic{suffix}"])
            t.load_state_dict(state[f"critic{suffix}_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.n_updates = int(state["n_updates"])


def converged(rewards: list[float], window: int, tol: float) -> bool:
    """Algorithm 1's rule on the episode rewards so far (see the module docstring)."""
    if len(rewards) < 2 * window:
        return False
    recent = float(np.mean(rewards[-window:]))
    before = float(np.mean(rewards[-2 * window : -window]))
    return abs(recent - before) < tol * abs(before)


def env_contract(envs, hidden: tuple[int, ...]) -> ActorContract:
    """The contract of an actor of ``hidden`` widths acting on ``envs`` (its controller tuning,
    observation size, action bound and normalization)."""
    n_obs = envs.single_observation_space.shape[0]
    return ActorContract.make(
        envs.ctrl_pars, n_obs, float(envs.dv_max), envs.obs_mean, envs.obs_scale, hidden
    )


def numerics() -> dict:
    """The CPU code paths a run's numbers came from (result.json ``numerics``): torch's CPU
    kernels, MKL's branch (``MKL_CBWR``) and the CPU numba compiles for; the package versions
    and the CPU's flags are in the provenance record."""
    import llvmlite.binding
    import numba

    return {
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "mkl_cbwr": os.environ.get("MKL_CBWR"),
        "numba_cpu": numba.config.CPU_NAME or f"host ({llvmlite.binding.get_host_cpu_name()})",
    }


def _check_env(envs) -> None:
    missing = [
        a
        for a in ("obs_mean", "obs_scale", "dv_max", "ctrl_pars", "get_state", "set_state")
        if not hasattr(envs, a)
    ]
    if missing:
        raise ParameterError(f"environment lacks {missing} required by the trainer's contract")
    if envs.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
        raise ParameterError("environment must use AutoresetMode.SAME_STEP autoreset")
    if envs.single_action_space.shape != (1,):
        raise ParameterError(f"action space must be (1,), got {envs.single_action_space.shape}")


EVAL_COLUMNS = ("episode", "env_steps", "wall_s", "score", "best_score")


def _trim_evals(path: Path, n: int) -> None:
    """Keep the header and the first n validation rows (rows after the checkpoint go)."""
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True) if path.exists() else []
    if len(lines) < 1 + n:
        raise ModelFileError(f"{path} has {max(len(lines) - 1, 0)} rows, checkpoint needs {n}")
    write_text_atomic(path, "".join(lines[: 1 + n]))


def _trim_log(path: Path, episodes: int) -> None:
    """Keep the header and the first ``episodes`` rows (rows written after the checkpoint go)."""
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True) if path.exists() else []
    if len(lines) < 1 + episodes:
        raise ModelFileError(
            f"{path} has {max(len(lines) - 1, 0)} rows, checkpoint needs {episodes}"
        )
    write_text_atomic(path, "".join(lines[: 1 + episodes]))


def schedule_beaten_wall_s(eval_log: Path) -> float | None:
    """The wall time (s, eval_log.csv's wall_s) of the first validation scoring below the
    episode-0 one (a "schedule" actor's start: the schedule itself); None when the log has no
    episode-0 row or no later row below it."""
    if not eval_log.is_file():
        return None
    with eval_log.open(encoding="utf-8") as f:
        rows = list(csv.reader(f))[1:]
    if not rows or float(rows[0][0]) != 0:
        return None
    start = float(rows[0][3])
    return next((float(r[2]) for r in rows[1:] if float(r[3]) < start), None)


def train(
    cfg: DDPGConfig,
    make_env: Callable[[int], object],
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    env_meta: dict | None = None,
    validate: Callable[[Actor], float] | None = None,
) -> dict:
    """Train per ``cfg`` on ``make_env(cfg.num_envs)``, writing everything into ``out``.

    validate (needed when cfg.eval_every > 0): the validation score of a deterministic actor,
    lower is better (e.g. the mean cost J on a fixed set of training-distribution episodes);
    it must not draw from torch's global generator. Every eval_every episodes the actor is
    scored (eval_log.csv; a "schedule" actor also at episode 0, the schedule itself); the best
    scored actor is the run's actor.safetensors (the last one
    actor_last.safetensors), and with stop_on_plateau the run ends after that many
    validations without a better score.

    With ``resume`` a committed checkpoint in ``out/checkpoint`` is continued exactly (same
    config and ``env_meta`` required); without it, ``out`` must not already hold one.
    ``env_meta`` (JSON-able, e.g. the preset and observation mode behind ``make_env``) is stored
    with the run and in result.json. Returns result.json's dict.
    Sets torch to one thread for the process. On the CPU the same seed gives bit-identical
    weights (tests/test_ddpg.py checks it; no deterministic-algorithms flag is needed), and on
    any x86-64 machine with AVX2 and FMA under the settings pirlhfi's import makes
    (pirlhfi/__init__.py, tests/test_reproducible.py); result.json's ``numerics`` records them.
    """
    out = Path(out)
    ckpt_dir = out / "checkpoint"
    log_path = out / "train_log.csv"
    if checkpoint.exists(ckpt_dir) and not resume:
        raise ParameterError(
            f"{out} already holds a training run", hint="pass --resume, or choose another --out"
        )
    torch.set_num_threads(1)  # 64-wide layers: one thread is fastest, and runs go one per core

    # Seeding: one block. Network initialisation draws from torch's global generator; every
    # later draw of the trainer (warm-up actions, exploration noise, batch indices) from `gen`;
    # the env from its own generator, seeded by reset. Python's `random` and numpy's global
    # generator are not used. All three states go into the checkpoint.
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    envs = make_env(cfg.num_envs)
    _check_env(envs)
    obs, _ = envs.reset(seed=cfg.seed)
    n, n_obs = cfg.num_envs, envs.single_observation_space.shape[0]
    dv_max = float(envs.dv_max)

    learner = Learner(cfg, env_contract(envs, cfg.hidden))
    rb = ReplayBuffer(cfg.buffer_size, n_obs, 1)
    idx, batch = rb.new_batch(cfg.batch_size)

    # Loop state (everything below goes into the checkpoint).
    episodes = env_steps = updates = 0
    wall_before = 0.0  # s, spent in earlier processes of a resumed run
    converged_at: int | None = None
    converged_wall: float | None = None
    rewards: list[float] = []
    ep_return = np.zeros(n)
    ep_vh_sum = np.zeros(n)
    ep_len = np.zeros(n, dtype=np.int64)
    loss_sum = torch.zeros(2)  # critic, actor losses summed since the last logged episode
    loss_count = torch.zeros(2)  # how many of each were summed
    evals: list[list[float]] = []  # [episode, score] of every validation
    best_score, best_actor, since_best = math.inf, None, 0
    if cfg.eval_every and validate is None:
        raise ParameterError("eval_every > 0 needs a validate function")

    if resume and checkpoint.exists(ckpt_dir):
        state = checkpoint.load(ckpt_dir)
        try:
            saved_cfg = DDPGConfig(**state["config"])
        except TypeError as e:
            raise ModelFileError(f"checkpoint in {ckpt_dir} holds an unknown config: {e}") from e
        if saved_cfg != cfg:
            diff = [
                f.name for f in fields(cfg) if getattr(cfg, f.name) != getattr(saved_cfg, f.name)
            ]
            raise ParameterError(f"--resume with a different config than the checkpoint: {diff}")
        if state["env_meta"] != (env_meta or {}):
            raise ParameterError(
                f"--resume with a different environment: {env_meta} vs {state['env_meta']}"
            )
        learner.load_state_dict(state["learner"])
        rb.load_state_dict(state["replay"])
        torch.set_rng_state(state["rng"]["torch"])
        gen.set_state(state["rng"]["trainer"])
        envs.set_state(state["env"])
        loop = state["loop"]
        episodes, env_steps, updates = loop["episodes"], loop["env_steps"], loop["updates"]
        wall_before = loop["wall_s"]
        converged_at, converged_wall = loop["converged_at_episode"], loop["converged_wall_s"]
        rewards = [float(r) for r in loop["rewards"]]
        obs, ep_return = loop["obs"], loop["ep_return"]
        ep_vh_sum, ep_len = loop["ep_vh_sum"], loop["ep_len"]
        loss_sum, loss_count = loop["loss_sum"], loop["loss_count"]
        evals = [[float(e), float(s)] for e, s in loop["evals"]]
        best_score, since_best = float(loop["best_score"]), int(loop["since_best"])
        best_actor = state["best_actor"]
        _trim_log(log_path, episodes)
        if cfg.eval_every:
            _trim_evals(out / "eval_log.csv", len(evals))
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(log_path, ",".join(LOG_COLUMNS) + "\n")
        if cfg.eval_every:
            write_text_atomic(out / "eval_log.csv", ",".join(EVAL_COLUMNS) + "\n")

    def save_checkpoint(wall_s: float) -> None:
        checkpoint.save(
            ckpt_dir,
            {
                "config": asdict(cfg),
                "env_meta": env_meta or {},
                "learner": learner.state_dict(),
                "replay": rb.state_dict(),
                "rng": {
                    "torch": torch.get_rng_state(),
                    "trainer": gen.get_state(),
                },
                "env": envs.get_state(),
                "best_actor": best_actor,
                "loop": {
                    "episodes": episodes,
                    "env_steps": env_steps,
                    "updates": updates,
                    "wall_s": wall_s,
                    "converged_at_episode": converged_at,
                    "converged_wall_s": converged_wall,
                    "rewards": np.array(rewards, dtype=np.float64),
                    "obs": obs,
                    "ep_return": ep_return,
                    "ep_vh_sum": ep_vh_sum,
                    "ep_len": ep_len,
                    "loss_sum": loss_sum,
                    "loss_count": loss_count,
                    "evals": np.array(evals, dtype=np.float64).reshape(-1, 2),
                    "best_score": best_score,
                    "since_best": since_best,
                },
            },
            tag=f"{episodes:07d}",
        )

    def validate_now(wall_s: float) -> tuple[float, dict | None]:
        """Score the actor now (a row of eval_log.csv); the best score and actor so far."""
        with torch.no_grad():
            score = float(validate(learner.actor))
        evals.append([float(episodes), score])
        best, kept = best_score, best_actor
        if score < best:
            best, kept = score, {k: v.clone() for k, v in learner.actor.state_dict().items()}
        with open(out / "eval_log.csv", "a", encoding="utf-8") as f:
            f.write(f"{episodes},{env_steps},{wall_s:.3f},{score:.6g},{best:.6g}\n")
        return best, kept

    t0 = time.perf_counter()
    if cfg.eval_every and episodes == 0 and not evals and learner.actor.command == "schedule":
        best_score, best_actor = validate_now(0.0)
    bar = tqdm(total=cfg.episodes, initial=episodes, disable=not progress, unit="ep", desc=cfg.algo)
    with open(log_path, "a", newline="", encoding="utf-8") as log_file:
        log = csv.writer(log_file)
        plateau = bool(cfg.stop_on_plateau) and since_best >= cfg.stop_on_plateau
        while (
            episodes < cfg.episodes
            and not plateau
            and not (cfg.stop_at_convergence and converged_at is not None)
        ):
            frac = episodes / cfg.episodes
            sigma = cfg.noise_start + (cfg.noise_end - cfg.noise_start) * frac
            lr_scale = 1.0 + (cfg.lr_final_ratio - 1.0) * frac
            actor_lr, critic_lr = cfg.actor_lr * lr_scale, cfg.critic_lr * lr_scale
            learner.set_lr(actor_lr, critic_lr)

            # Act.
            with torch.no_grad():
                if env_steps < cfg.learning_starts:
                    action = (torch.rand((n, 1), generator=gen) * 2.0 - 1.0) * dv_max
                else:
                    action = learner.actor(torch.as_tensor(obs, dtype=torch.float32))
                    action += sigma * torch.randn((n, 1), generator=gen)
                    action.clamp_(-dv_max, dv_max)
            action_np = action.numpy()
            next_obs, reward, terminated, truncated, infos = envs.step(action_np)

            # Store: an ended episode's transition ends in its true last obs.
            done = np.logical_or(terminated, truncated)
            real_next = np.array(next_obs, dtype=np.float32, copy=True)
            if done.any():
                real_next[done] = np.stack(infos["final_obs"][done])
            keep = ep_len >= cfg.skip_steps  # this step's index in its episode
            if keep.all():
                rb.add(obs, action_np, reward * cfg.reward_scale, real_next, terminated)
            elif keep.any():
                rb.add(obs[keep], action_np[keep], reward[keep] * cfg.reward_scale,
                       real_next[keep], terminated[keep])  # fmt: skip
            obs = next_obs
            env_steps += n

            # Learn.
            due = math.floor(max(0, env_steps - cfg.learning_starts) * cfg.updates_per_transition)
            if due > updates and rb.size == 0:
                raise ParameterError(
                    f"train.skip_steps = {cfg.skip_steps}: no transition reached the replay by "
                    f"{env_steps} env steps (episodes shorter than skip_steps?)"
                )
            while updates < due:
                rb.sample_into(idx, batch, gen)
                critic_loss, actor_loss = learner.update(batch, gen)
                loss_sum[0] += critic_loss
                loss_count[0] += 1
                if actor_loss is not None:
                    loss_sum[1] += actor_loss
                    loss_count[1] += 1
                updates += 1

            # Book-keep finished episodes.
            ep_return += reward
            ep_vh_sum += infos["V_h"]
            ep_len += 1
            if not done.any():
                continue
            wall_s = wall_before + time.perf_counter() - t0
            losses = (loss_sum / loss_count).tolist()  # NaN where none were summed
            before = episodes
            for i in np.flatnonzero(done):
                episodes += 1
                rewards.append(float(ep_return[i]))
                mean_vh = float(ep_vh_sum[i] / ep_len[i])
                log.writerow(
                    [episodes, env_steps, updates, f"{wall_s:.3f}", f"{ep_return[i]:.6g}",
                     f"{mean_vh:.6g}", f"{sigma:.6g}", f"{actor_lr:.6g}", f"{critic_lr:.6g}",
                     f"{losses[0]:.6g}", f"{losses[1]:.6g}"]
                )  # fmt: skip
                if converged_at is None and converged(
                    rewards, cfg.convergence_window, cfg.convergence_tol
                ):
                    converged_at, converged_wall = episodes, wall_s
                ep_return[i] = ep_vh_sum[i] = ep_len[i] = 0
            log_file.flush()
            loss_sum.zero_()
            loss_count.zero_()
            if cfg.eval_every and episodes // cfg.eval_every > before // cfg.eval_every:
                before_best = best_score
                best_score, best_actor = validate_now(wall_s)
                since_best = 0 if best_score < before_best else since_best + 1
                plateau = bool(cfg.stop_on_plateau) and since_best >= cfg.stop_on_plateau
            bar.update(episodes - before)
            bar.set_postfix(reward=f"{rewards[-1]:.3g}", V_h=f"{mean_vh:.2f}")
            if episodes // cfg.checkpoint_every > before // cfg.checkpoint_every:
                save_checkpoint(wall_s)
    bar.close()

    wall_s = wall_before + time.perf_counter() - t0
    save_checkpoint(wall_s)
    meta = {"algo": cfg.algo, "seed": cfg.seed}
    if cfg.eval_every:
        save_actor(learner.actor, out, meta, name="actor_last")
        if best_actor is not None:
            learner.actor.load_state_dict(best_actor)
        meta["validation_score"] = best_score if best_actor is not None else None
    save_actor(learner.actor, out, meta)
    window = rewards[-cfg.convergence_window :]
    result = {
        "algo": cfg.algo,
        "seed": cfg.seed,
        "episodes": episodes,
        "env_steps": env_steps,
        "updates": updates,
        "converged_at_episode": converged_at,
        "converged_wall_s": converged_wall,
        "final_reward_mean": float(np.mean(window)) if window else None,
        "stopped_on_plateau": bool(plateau),
        "validations": evals,
        "schedule_beaten_wall_s": schedule_beaten_wall_s(out / "eval_log.csv"),
        "best_validation": None
        if best_actor is None
        else {"score": best_score, "episode": evals[int(np.argmin([e[1] for e in evals]))][0]},
        "wall_s": wall_s,
        "config": asdict(cfg),
        "env": env_meta or {},
        "numerics": numerics(),
    }
    return write_result_json(out / "result.json", result, "training")
