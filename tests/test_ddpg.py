"""DDPG trainer on the toy env: the update against a plain reference, the convergence rule,
the output folder, learning, same-seed determinism and an exact resume after SIGKILL."""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from contracts import contract
from toy_env import A_MAX, A_MIN, make_toy_env, toy_validate

from pirlhfi.sim.errors import ParameterError
from pirlhfi.train import checkpoint
from pirlhfi.train.ddpg import (
    LOG_COLUMNS,
    DDPGConfig,
    Learner,
    converged,
    schedule_beaten_wall_s,
    train,
)

MEAN = np.array([1.0, -2.0, 0.0, 0.0, 0.0])  # normalization of the hand-made learners
SCALE = np.array([2.0, 1.0, 0.5, 1.0, 1.0])

# 4 envs; random warm-up episodes lose lock within tens of steps, learnt ones last 300 steps.
SHORT = DDPGConfig(  # the paper's DDPG (no TD3, CAPS, skip or validation), 1 update/transition
    td3=False,
    eval_every=0,
    smooth_t=0.0,
    smooth_s=0.0,
    skip_steps=0,
    updates_per_transition=1.0,
    episodes=20,
    num_envs=4,
    learning_starts=600,
    buffer_size=20_000,
    checkpoint_every=5,
    seed=3,
)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "train_log.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("short") / "run"
    train(SHORT, make_toy_env, out, progress=False)
    return out


def test_config_refuses_bad_values() -> None:
    with pytest.raises(ParameterError, match="algo"):
        DDPGConfig(algo="ppo")
    with pytest.raises(ParameterError, match="learning_starts"):
        DDPGConfig(learning_starts=10)
    with pytest.raises(ParameterError, match="updates_per_transition"):
        DDPGConfig(updates_per_transition=float("nan"))


def test_convergence_rule_against_its_definition() -> None:
    base = [-100.0] * 100
    assert converged(base + [-100.4] * 100, 100, 0.005)  # 0.4 % change
    assert not converged(base + [-100.6] * 100, 100, 0.005)  # 0.6 % change
    assert not converged([-100.0] * 199, 100, 0.005)  # fewer than 2 windows
    noisy = list(np.random.default_rng(0).normal(-50, 5, 300))
    expect = abs(np.mean(noisy[-100:]) - np.mean(noisy[-200:-100])) < 0.005 * abs(
        np.mean(noisy[-200:-100])
    )
    assert converged(noisy, 100, 0.005) == expect


def _reference_update(nets: dict, opts: dict, b: dict, gamma: float, tau: float) -> None:
    """Textbook DDPG step (zero_grad/backward, Polyak loop), written apart from Learner."""
    actor, critic, actor_t, critic_t = nets["a"], nets["c"], nets["at"], nets["ct"]
    with torch.no_grad():
        y = b["reward"] + gamma * (1 - b["terminated"]) * critic_t(
            b["next_obs"], actor_t(b["next_obs"])
        )
    opts["c"].zero_grad()
    ((critic(b["obs"], b["action"]) - y) ** 2).mean().backward()
    opts["c"].step()
    opts["a"].zero_grad()
    (-critic(b["obs"], actor(b["obs"])).mean()).backward()
    opts["a"].step()
    with torch.no_grad():
        for net, tgt in ((actor, actor_t), (critic, critic_t)):
            for p, pt in zip(net.parameters(), tgt.parameters(), strict=True):
                pt.copy_(tau * p + (1 - tau) * pt)


def test_update_matches_a_textbook_ddpg_step() -> None:
    cfg = DDPGConfig(td3=False, smooth_t=0.0, smooth_s=0.0)
    torch.manual_seed(0)
    learner = Learner(cfg, contract(5, 0.3, cfg.hidden, MEAN, SCALE))
    nets = {
        "a": copy.deepcopy(learner.actor),
        "c": copy.deepcopy(learner.critic),
        "at": copy.deepcopy(learner.actor_target),
        "ct": copy.deepcopy(learner.critic_targets[0]),
    }
    opts = {
        "a": torch.optim.Adam(nets["a"].parameters(), lr=cfg.actor_lr),
        "c": torch.optim.Adam(nets["c"].parameters(), lr=cfg.critic_lr),
    }
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        b = {
            "obs": torch.randn(128, 5, generator=g),
            "action": 0.3 * torch.rand(128, 1, generator=g) - 0.15,
            "reward": torch.randn(128, 1, generator=g),
            "next_obs": torch.randn(128, 5, generator=g),
            "terminated": (torch.rand(128, 1, generator=g) < 0.1).float(),
        }
        learner.update(b, g)
        _reference_update(nets, opts, b, cfg.gamma, cfg.tau)
    for mine, ref in (
        (learner.actor, nets["a"]),
        (learner.critic, nets["c"]),
        (learner.actor_target, nets["at"]),
        (learner.critic_targets[0], nets["ct"]),
    ):
        for p, q in zip(mine.parameters(), ref.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


def _reference_td3(nets: dict, opts: dict, b: dict, cfg, k: int, noise: torch.Tensor) -> None:
    """Textbook TD3 step (Fujimoto et al. 2018), written apart from Learner: the smaller twin
    target with smoothed target actions, both critics on it, the actor and the targets every
    policy_delay-th step."""
    dv = 0.3
    with torch.no_grad():
        clip = cfg.target_noise_clip * dv
        a2 = (nets["at"](b["next_obs"]) + noise.clamp(-clip, clip)).clamp(-dv, dv)
        q = torch.minimum(nets["ct"](b["next_obs"], a2), nets["ct2"](b["next_obs"], a2))
        y = b["reward"] + cfg.gamma * (1 - b["terminated"]) * q
    opts["c"].zero_grad()
    loss = sum(((nets[c](b["obs"], b["action"]) - y) ** 2).mean() for c in ("c", "c2"))
    loss.backward()
    opts["c"].step()
    if k % cfg.policy_delay:
        return
    opts["a"].zero_grad()
    (-nets["c"](b["obs"], nets["a"](b["obs"])).mean()).backward()
    opts["a"].step()
    with torch.no_grad():
        for net, tgt in (("a", "at"), ("c", "ct"), ("c2", "ct2")):
            for p, pt in zip(nets[net].parameters(), nets[tgt].parameters(), strict=True):
                pt.copy_(cfg.tau * p + (1 - cfg.tau) * pt)


def test_td3_update_matches_a_textbook_td3_step() -> None:
    cfg = DDPGConfig(td3=True, smooth_t=0.0, smooth_s=0.0)
    torch.manual_seed(0)
    learner = Learner(cfg, contract(5, 0.3, cfg.hidden, MEAN, SCALE))
    assert len(learner.critics) == 2
    names = {"a": learner.actor, "c": learner.critics[0], "c2": learner.critics[1]}
    names |= {"at": learner.actor_target, "ct": learner.critic_targets[0]}
    names |= {"ct2": learner.critic_targets[1]}
    nets = {k: copy.deepcopy(v) for k, v in names.items()}
    opts = {
        "a": torch.optim.Adam(nets["a"].parameters(), lr=cfg.actor_lr),
        "c": torch.optim.Adam(
            [*nets["c"].parameters(), *nets["c2"].parameters()], lr=cfg.critic_lr
        ),
    }
    g = torch.Generator().manual_seed(1)
    for k in range(1, 13):
        b = {
            "obs": torch.randn(128, 5, generator=g),
            "action": 0.3 * torch.rand(128, 1, generator=g) - 0.15,
            "reward": torch.randn(128, 1, generator=g),
            "next_obs": torch.randn(128, 5, generator=g),
            "terminated": (torch.rand(128, 1, generator=g) < 0.1).float(),
        }
        state = g.get_state()
        noise = torch.randn(128, 1, generator=g) * (cfg.target_noise * 0.3)
        g.set_state(state)  # the learner draws the same smoothing noise
        _, actor_loss = learner.update(b, g)
        assert (actor_loss is None) == bool(k % cfg.policy_delay)
        _reference_td3(nets, opts, b, cfg, k, noise)
    for name, net in names.items():
        for p, q in zip(net.parameters(), nets[name].parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)


def test_caps_terms_match_their_definition() -> None:
    """The actor step with CAPS (Mysore et al. 2021) equals an Adam step on −Q + smooth_t ·
    mean(((π(s) − π(s′)) / a_max)²) + smooth_s · mean(((π(s) − π(s + ε)) / a_max)²), ε the
    generator's N(0, 1) draws times smooth_sigma · obs_scale, written apart from Learner."""
    cfg = DDPGConfig(td3=False, smooth_t=0.7, smooth_s=1.3, smooth_sigma=0.2)
    scale = SCALE
    torch.manual_seed(0)
    learner = Learner(cfg, contract(5, 0.3, cfg.hidden, MEAN, SCALE))
    a_ref, c_ref = copy.deepcopy(learner.actor), copy.deepcopy(learner.critic)
    ct_ref, at_ref = copy.deepcopy(learner.critic_targets[0]), copy.deepcopy(learner.actor_target)
    opt_a = torch.optim.Adam(a_ref.parameters(), lr=cfg.actor_lr)
    opt_c = torch.optim.Adam(c_ref.parameters(), lr=cfg.critic_lr)
    g = torch.Generator().manual_seed(1)
    for _ in range(5):
        b = {
            "obs": torch.randn(64, 5, generator=g),
            "action": 0.3 * torch.rand(64, 1, generator=g) - 0.15,
            "reward": torch.randn(64, 1, generator=g),
            "next_obs": torch.randn(64, 5, generator=g),
            "terminated": torch.zeros(64, 1),
        }
        state = g.get_state()
        eps = torch.randn(64, 5, generator=g) * torch.as_tensor(0.2 * scale, dtype=torch.float32)
        g.set_state(state)  # the learner draws the same perturbation
        learner.update(b, g)
        with torch.no_grad():
            y = b["reward"] + cfg.gamma * ct_ref(b["next_obs"], at_ref(b["next_obs"]))
        opt_c.zero_grad()
        ((c_ref(b["obs"], b["action"]) - y) ** 2).mean().backward()
        opt_c.step()
        opt_a.zero_grad()
        a = a_ref(b["obs"])
        loss = -c_ref(b["obs"], a).mean()
        loss = loss + 0.7 * (((a - a_ref(b["next_obs"])) / 0.3) ** 2).mean()
        loss = loss + 1.3 * (((a - a_ref(b["obs"] + eps)) / 0.3) ** 2).mean()
        loss.backward()
        opt_a.step()
        with torch.no_grad():
            for net, tgt in ((a_ref, at_ref), (c_ref, ct_ref)):
                for p, pt in zip(net.parameters(), tgt.parameters(), strict=True):
                    pt.copy_(cfg.tau * p + (1 - cfg.tau) * pt)
    for p, q in zip(learner.actor.parameters(), a_ref.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


def test_skip_steps_keeps_episode_starts_out_of_the_replay(monkeypatch, tmp_path) -> None:
    """With skip_steps = k the replay gets the transitions at step index >= k of their
    episode, all of them: the toy env is made to show its step index in the observation."""
    from toy_env import ToyAmplitudeVecEnv

    from pirlhfi.train import replay

    class Indexed(ToyAmplitudeVecEnv):
        def _obs(self):
            obs = super()._obs()
            obs[:, 3] = self.t  # the step index within the episode
            return obs

    seen = []
    real_add = replay.ReplayBuffer.add

    def spy(self, obs, action, reward, next_obs, terminated):
        seen.append(np.asarray(obs)[:, 3].copy())
        return real_add(self, obs, action, reward, next_obs, terminated)

    monkeypatch.setattr(replay.ReplayBuffer, "add", spy)
    cfg = DDPGConfig(episodes=4, num_envs=2, learning_starts=200, buffer_size=5000,
                     checkpoint_every=50, skip_steps=7, seed=1, eval_every=0)  # fmt: skip
    train(cfg, lambda n: Indexed(n, horizon=40), tmp_path / "run", progress=False)
    idx = np.concatenate(seen)
    assert idx.min() == 7 and set(range(7, 40)) <= set(idx.astype(int).tolist())
    with pytest.raises(ParameterError, match="skip_steps"):
        DDPGConfig(skip_steps=-1)


def test_validation_keeps_the_best_actor_and_stops_on_a_plateau(tmp_path) -> None:
    """eval_every with a scripted score: the run keeps the actor of the best score, logs every
    validation, and stops after stop_on_plateau validations without a better one."""
    from pirlhfi.train.actor_io import load_actor

    scores = iter([5.0, 3.0, 4.0, 4.5, 3.5, 9.0, 9.0])
    seen = []

    def validate(actor) -> float:
        seen.append({k: v.clone() for k, v in actor.state_dict().items()})
        return next(scores)

    cfg = replace(SHORT, episodes=400, eval_every=4, stop_on_plateau=3, checkpoint_every=400)
    result = train(cfg, make_toy_env, tmp_path / "run", progress=False, validate=validate)
    assert result["stopped_on_plateau"] and [s for _, s in result["validations"]] == [
        5.0, 3.0, 4.0, 4.5, 3.5,
    ]  # fmt: skip
    assert result["best_validation"]["score"] == 3.0
    best, _ = load_actor(tmp_path / "run")
    last, _ = load_actor(tmp_path / "run" / "actor_last.safetensors")
    for k, v in best.state_dict().items():
        torch.testing.assert_close(v, seen[1][k])
    assert any(not torch.equal(v, last.state_dict()[k]) for k, v in best.state_dict().items())
    rows = (tmp_path / "run" / "eval_log.csv").read_text().splitlines()
    assert len(rows) == 1 + 5 and rows[0].startswith("episode,")


def test_output_folder_and_log(short_run: Path) -> None:
    result = json.loads((short_run / "result.json").read_text())
    meta = json.loads((short_run / "actor.json").read_text())
    rows = _rows(short_run)
    assert result["episodes"] >= SHORT.episodes and len(rows) == result["episodes"]
    assert tuple(rows[0]) == LOG_COLUMNS
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    assert result["updates"] == result["env_steps"] - SHORT.learning_starts
    sigmas = [float(r["noise_sigma"]) for r in rows]
    assert sigmas == sorted(sigmas, reverse=True) and SHORT.noise_end <= sigmas[-1] < 0.2
    assert (
        meta["actor_contract"]["n_obs"] == 5
        and meta["actor_contract"]["hidden"] == [64, 64]
        and meta["algo"] == "pirl"
    )
    assert checkpoint.exists(short_run / "checkpoint")


def test_replay_ends_ended_episodes_in_their_true_last_obs(short_run: Path) -> None:
    rb = checkpoint.load(short_run / "checkpoint")["replay"]
    a, da, a_next = rb["obs"][:, 0], rb["action"][:, 0], rb["next_obs"][:, 0]
    # Toy obs[0] is the amplitude: next = clip(a + Δa) on every row, episode end or not.
    torch.testing.assert_close(a_next, (a + da).clamp(A_MIN, A_MAX), atol=1e-5, rtol=0)
    assert 0 < int(rb["terminated"].sum()) < rb["size"]  # terminations happened, and are marked


def test_training_beats_the_random_warm_up(short_run: Path) -> None:
    rows = _rows(short_run)
    warm_up = [float(r["reward"]) for r in rows if int(r["updates"]) == 0]
    last = [float(r["reward"]) for r in rows[-4:]]
    assert len(warm_up) >= 4 and min(last) > max(warm_up)


def test_same_seed_same_weights_other_seed_other_weights(short_run: Path, tmp_path) -> None:
    train(SHORT, make_toy_env, tmp_path / "again", progress=False)
    assert _sha(tmp_path / "again" / "actor.safetensors") == _sha(short_run / "actor.safetensors")
    other = replace(SHORT, seed=4, episodes=4)
    train(other, make_toy_env, tmp_path / "other", progress=False)
    short4 = replace(SHORT, episodes=4)
    train(short4, make_toy_env, tmp_path / "four", progress=False)
    assert _sha(tmp_path / "other" / "actor.safetensors") != _sha(
        tmp_path / "four" / "actor.safetensors"
    )


def test_algo_sets_the_env_lambda_and_nothing_else() -> None:
    """The run configuration gives PIRL the reward's λ and standard RL λ = 0; every other
    setting of the two environments is the same."""
    from pirlhfi import config

    cfg = config.load("quick", {"env": {"reward": {"lam": 0.3}}})
    pirl, rl = cfg.make_env("pirl", 1), cfg.make_env("rl", 1)
    assert pirl.config.reward.lam == 0.3 and rl.config.reward.lam == 0.0
    assert replace(pirl.config, reward=rl.config.reward) == rl.config
    assert pirl.ctrl_pars == rl.ctrl_pars and pirl.pars == rl.pars


def test_existing_run_needs_resume_and_same_config(short_run: Path) -> None:
    with pytest.raises(ParameterError, match="already holds"):
        train(SHORT, make_toy_env, short_run, progress=False)
    with pytest.raises(ParameterError, match="gamma"):
        train(replace(SHORT, gamma=0.98), make_toy_env, short_run, resume=True, progress=False)


_CHILD = """
import sys
sys.path.insert(0, {tests!r})
from dataclasses import replace
from toy_env import make_toy_env, toy_validate
from pirlhfi.train.ddpg import DDPGConfig, train
cfg = DDPGConfig(**{cfg!r})
train(replace(cfg, hidden=tuple(cfg.hidden)), make_toy_env, {out!r}, resume={resume},
      progress=False, validate=toy_validate if cfg.eval_every else None)
"""


def _child(out: Path, resume: bool, cfg: DDPGConfig = SHORT) -> subprocess.Popen:
    fields = dict(cfg.__dict__)
    code = _CHILD.format(tests=str(Path(__file__).parent), cfg=fields, out=str(out), resume=resume)
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    return subprocess.Popen([sys.executable, "-c", code], env=env)


SHORT_TD3 = replace(SHORT, td3=True, eval_every=3, reward_scale=0.5)


@pytest.mark.parametrize("cfg", [SHORT, SHORT_TD3], ids=["ddpg", "td3+validation"])
def test_resume_after_sigkill_ends_with_identical_weights(cfg, short_run: Path, tmp_path) -> None:
    if cfg is SHORT:
        reference = short_run
    else:
        reference = tmp_path / "reference"
        train(cfg, make_toy_env, reference, progress=False, validate=toy_validate)
    out = tmp_path / "killed"
    proc = _child(out, resume=False, cfg=cfg)
    marker = out / "checkpoint" / checkpoint.MARKER
    deadline = time.monotonic() + 120
    # Kill once a checkpoint with learning in it (episode >= 15 of 20) is committed.
    while time.monotonic() < deadline and proc.poll() is None:
        if marker.exists() and int(json.loads(marker.read_text())["file"][6:13]) >= 15:
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "result.json").exists()
    at_kill = int(json.loads(marker.read_text())["file"][6:13])
    rows_at_kill = _rows(out)[:at_kill]
    assert _child(out, resume=True, cfg=cfg).wait() == 0
    assert _rows(out)[:at_kill] == rows_at_kill  # continued from the checkpoint, not restarted
    assert _sha(out / "actor.safetensors") == _sha(reference / "actor.safetensors")
    strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(out)]
    assert strip == [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(reference)]
    if cfg.eval_every:
        a, b = (json.loads((d / "result.json").read_text()) for d in (out, reference))
        assert a["validations"] == b["validations"] and len(a["validations"]) >= 5


def test_cli_trains_on_the_hfi_env_and_refuses_to_overwrite(tmp_path) -> None:
    from pirlhfi.cli import main

    argv = ["train", "--out", str(tmp_path / "cli"), "--episodes", "2", "--num-envs", "2"]
    argv += ["--learning-starts", "128", "--quiet"]
    assert main(argv) == 0
    meta = json.loads((tmp_path / "cli" / "actor.json").read_text())
    assert meta["actor_contract"]["n_obs"] == 6 and meta["algo"] == "pirl"
    assert main(argv) == 2  # the folder holds a run: needs --resume
    assert main([*argv, "--resume"]) == 0  # a finished run resumes to the same end
    assert main([*argv, "--resume", "--obs", "paper"]) == 2  # not the run's environment


def test_bench_train_measures_both_trainers_on_the_toy_env() -> None:
    import importlib.util

    from pirlhfi.train import bench

    opts = bench.TrainBenchOptions(
        "toy_env:make_toy_env", updates=20, repeats=1, fill=600, learning_starts=600,
        episodes=8, reward=-1e9, window=2,  # the reward is reached as soon as 2 episodes exist
    )  # fmt: skip
    result = bench.trainer(opts)
    assert result["ours_update_ms"] > 0
    assert result["ours_to_reward"]["episode"] == 2
    if importlib.util.find_spec("stable_baselines3") is None:  # optional dependency
        assert "not installed" in result["sb3"]
    else:
        assert result["sb3_update_ms"] > 0 and result["update_speedup"] > 0
        assert result["sb3_to_reward"]["episode"] == 2


def test_schedule_beaten_wall_s_is_the_first_validation_below_episode_0(tmp_path) -> None:
    """The wall time of the first eval_log.csv row scoring below the episode-0 row; None
    without an episode-0 row, without a row below it, or without the file."""
    log = tmp_path / "eval_log.csv"
    head = "episode,env_steps,wall_s,score,best_score\n"
    log.write_text(
        head + "0,0,0.0,3.0,3.0\n16,1,40.0,3.1,3.0\n32,2,80.5,2.9,2.9\n48,3,99,2.8,2.8\n"
    )
    assert schedule_beaten_wall_s(log) == 80.5
    log.write_text(head + "0,0,0.0,3.0,3.0\n16,1,40.0,3.0,3.0\n")  # equal is not below
    assert schedule_beaten_wall_s(log) is None
    log.write_text(head + "16,1,40.0,2.0,2.0\n")
    assert schedule_beaten_wall_s(log) is None
    assert schedule_beaten_wall_s(tmp_path / "none.csv") is None
