"""`pirlhfi pipeline [--preset quick|paper|saturated|ipm48|FILE.toml] [--out DIR]`: the main job.

Train -> export -> evaluate -> SIL -> latency budget -> firmware bundle -> report in DIR (see
pirlhfi.pipeline); each stage reuses its finished output when rerun, ``--force`` redoes them
all. Exit 1 when a check failed (each printed as ``error: check failed: STAGE: what``); a failed
stage is redone on the next run, not reused.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi pipeline`."""
    parser.add_argument(
        "--preset",
        default="quick",
        help="quick | paper | saturated | ipm48 | FILE.toml (config.load)",
    )
    parser.add_argument("--out", default="runs/pipeline", help="run folder (default runs/pipeline)")
    parser.add_argument("--episodes", type=int, help="override train.episodes")
    parser.add_argument("--seeds", type=int, nargs="+", help="override pipeline.seeds")
    parser.add_argument("--budget-us", type=float,
                        help="override pipeline.budget_us: export the trained actor when it fits "
                        "this many µs at pipeline.clock_mhz, else the smallest distilled one that "
                        "fits with a J within 1 %% of its (export/sizing.py)")  # fmt: skip
    parser.add_argument("--force", action="store_true", help="redo every stage")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def overrides(args: argparse.Namespace) -> dict:
    """The command-line flags as a config tree laid over the preset."""
    tree: dict = {}
    if args.episodes is not None:
        tree.setdefault("train", {})["episodes"] = args.episodes
    if args.seeds is not None:
        tree.setdefault("pipeline", {})["seeds"] = args.seeds
    if args.budget_us is not None:
        tree.setdefault("pipeline", {})["budget_us"] = args.budget_us
    return tree


def run(args: argparse.Namespace) -> int:
    """Run the pipeline; prints where the report is and every failed check (exit 1)."""
    import sys

    from pirlhfi import pipeline

    done = pipeline.run(
        args.preset, args.out, overrides(args), force=args.force, progress=not args.no_progress
    )
    bad = pipeline.failures(done)
    for f in bad:
        print(f"error: check failed: {f}", file=sys.stderr)
    return 1 if bad else 0
