"""`pirlhfi sweep SPEC.toml --out DIR [--address auto|HOST:PORT|local|none] [--num-cpus N]`: a grid of
training runs (presets × variants × algorithms × seeds), each trained, exported and evaluated,
as Ray tasks (a local Ray by default when Ray is installed, an existing cluster by address) or
one after another in-process; then one summary over the sweep (pirlhfi.sweep).

A rerun into the same folder reuses finished runs and resumes the others from their
checkpoints; a folder made with another spec is refused. Exit code 1 when a run failed (the
others still finish and the summary is written).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi sweep`."""
    parser.add_argument("spec", help="sweep spec (TOML: [sweep], [evaluate])")
    parser.add_argument("--out", required=True, help="sweep folder")
    parser.add_argument(
        "--address",
        default=None,
        help="auto | HOST:PORT: an existing Ray cluster; local: a local Ray; none: in-process, "
        "one run after another (default: local if Ray is installed, else none)",
    )
    parser.add_argument("--num-cpus", type=int, default=None,
                        help="CPUs of the local Ray (default: all)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the sweep; 1 when a task failed."""
    from pirlhfi import sweep
    from pirlhfi.sim.errors import ParameterError

    if args.num_cpus is not None and args.num_cpus < 1:
        raise ParameterError(f"--num-cpus: must be >= 1, got {args.num_cpus}")
    if args.num_cpus is not None and args.address not in (None, "local"):
        raise ParameterError("--num-cpus: only for the local Ray (no --address)")
    spec = sweep.load_spec(args.spec)
    summary = sweep.run(spec, args.out, args.address, args.num_cpus, progress=not args.no_progress)
    return 1 if summary["failed"] else 0
