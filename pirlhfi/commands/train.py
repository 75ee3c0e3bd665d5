"""`pirlhfi train --algo pirl|rl --seed S [--episodes N] [--config FILE] --out runs/NAME`.

DDPG on the HFI-amplitude env of the configuration (plant, [ctrl], [env], [train]).

Writes OUT/actor.safetensors + actor.json (the exporter's input), train_log.csv, checkpoint/
and result.json; ``--resume`` continues a run that was killed, exactly (same options needed).
"""

from __future__ import annotations

import argparse

FLAGS = ("episodes", "num_envs", "updates_per_transition", "learning_starts", "checkpoint_every")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the training options; unset flags take the config's values (the defaults of
    pirlhfi.train.ddpg_config unless the config file's [train] says otherwise)."""
    from pirlhfi.train.ddpg_config import DDPGConfig

    d = DDPGConfig()
    parser.add_argument(
        "--algo", choices=("pirl", "rl"), default="pirl", help="λ of the reward or 0"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="run folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument(
        "--config",
        "--preset",
        dest="config",
        default="table1",
        help="preset name or TOML file (plant sections, [ctrl], [env], [train]); default table1",
    )
    parser.add_argument("--episodes", type=int, help=f"episode budget (default {d.episodes})")
    parser.add_argument("--obs", choices=("paper", "paper+vh"), help="default paper+vh")
    parser.add_argument(
        "--num-envs", type=int, help=f"motors stepped together (default {d.num_envs})"
    )
    parser.add_argument(
        "--updates-per-transition", type=float, help=f"default {d.updates_per_transition}"
    )
    parser.add_argument(
        "--learning-starts", type=int, help=f"warm-up transitions (default {d.learning_starts})"
    )
    parser.add_argument(
        "--checkpoint-every", type=int, help=f"episodes (default {d.checkpoint_every})"
    )
    parser.add_argument(
        "--stop-at-convergence", action="store_true", help="end when Algorithm 1's rule fires"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Train and print result.json's main numbers."""
    from pirlhfi import config
    from pirlhfi.train.ddpg import train

    overrides: dict = {
        "train": {k: getattr(args, k) for k in FLAGS if getattr(args, k) is not None}
    }
    if args.stop_at_convergence:
        overrides["train"]["stop_at_convergence"] = True
    if args.obs is not None:
        overrides["env"] = {"obs": args.obs}
    cfg = config.load(args.config, overrides)
    result = train(
        cfg.ddpg(args.algo, args.seed),
        lambda n: cfg.make_env(args.algo, n),
        args.out,
        resume=args.resume,
        progress=not args.quiet,
        env_meta=cfg.env_meta(args.algo),
        validate=cfg.validator(args.algo),
    )
    print(
        f"{result['episodes']} episodes in {result['wall_s']:.1f} s; converged at episode "
        f"{result['converged_at_episode']} ({result['converged_wall_s']} s); mean reward of the "
        f"last episodes {result['final_reward_mean']:.4g}; written to {args.out}"
    )
    return 0
