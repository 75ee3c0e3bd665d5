"""`pirlhfi train --algo pirl|rl --seed S --out runs/NAME`: DDPG on the HFI-amplitude env.

Writes OUT/actor.safetensors + actor.json (the exporter's input), train_log.csv, checkpoint/
and result.json; ``--resume`` continues a run that was killed, exactly (same options needed).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the training options (defaults: the paper's, see pirlhfi.train.ddpg)."""
    parser.add_argument("--algo", choices=("pirl", "rl"), default="pirl", help="λ = 0.1 or 0")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=4000, help="episode budget")
    parser.add_argument("--out", required=True, help="run folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--preset", default="table1", help="plant preset name or TOML file")
    parser.add_argument("--obs", choices=("paper", "paper+vh"), default="paper+vh")
    parser.add_argument("--num-envs", type=int, default=16, help="motors stepped together")
    parser.add_argument("--updates-per-transition", type=float, default=1.0)
    parser.add_argument("--learning-starts", type=int, default=10_000, help="warm-up transitions")
    parser.add_argument("--checkpoint-every", type=int, default=100, help="episodes")
    parser.add_argument(
        "--stop-at-convergence", action="store_true", help="end when Algorithm 1's rule fires"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Train and print result.json's main numbers."""
    from pirlhfi.sim import presets
    from pirlhfi.sim.params import SimPars
    from pirlhfi.train import env
    from pirlhfi.train.ddpg import DDPGConfig, train

    pars = SimPars.from_dict(presets.load(args.preset))
    env_cfg = env.EnvConfig(obs=args.obs)
    cfg = DDPGConfig(
        algo=args.algo,
        seed=args.seed,
        episodes=args.episodes,
        num_envs=args.num_envs,
        updates_per_transition=args.updates_per_transition,
        learning_starts=args.learning_starts,
        checkpoint_every=args.checkpoint_every,
        stop_at_convergence=args.stop_at_convergence,
    )

    def make_env(num_envs: int, lam: float):
        return env.make_env(num_envs, lam, config=env_cfg, pars=pars)

    meta = {"preset": args.preset, "obs": args.obs}
    result = train(
        cfg, make_env, args.out, resume=args.resume, progress=not args.quiet, env_meta=meta
    )
    print(
        f"{result['episodes']} episodes in {result['wall_s']:.1f} s; converged at episode "
        f"{result['converged_at_episode']} ({result['converged_wall_s']} s); mean reward of the "
        f"last episodes {result['final_reward_mean']:.4g}; written to {args.out}"
    )
    return 0
