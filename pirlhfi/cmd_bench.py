"""`pirlhfi bench WHICH`: benchmarks that print JSON and can write it to a file.

Each bench module provides ``add_arguments(parser)`` and ``run(args) -> dict``; the result is
printed as JSON and, with ``--out FILE``, written there atomically.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

# name -> (module, one-line help)
BENCHES: dict[str, tuple[str, str]] = {
    "sim": ("pirlhfi.sim.bench", "plant + inverter + sensors motor-steps per second"),
    "closed-loop": ("pirlhfi.sim.bench_closed_loop", "plant + golden controller motor-steps/s"),
    "latency": ("pirlhfi.export.bench_latency", "actor + ISR tick cycles on emulated Cortex-M4"),
    "train": ("pirlhfi.train.bench_train", "DDPG ms/update and time to reward, ours vs SB3"),
    "env": ("pirlhfi.train.bench_env", "environment transitions (1 ms actions) per second"),
    "sil": ("pirlhfi.export.bench_sil", "SIL closed loop (plant + C ctrl) x real time, C latency"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register one sub-subcommand per benchmark."""
    sub = parser.add_subparsers(dest="bench", required=True, metavar="WHICH")
    for name, (module, help_text) in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--out", default=None, help="also write the JSON result to this file")
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_bench=mod.run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen benchmark, print its JSON; exit 1 if it reports ``"pass": false`` (a
    failed check: a latency budget, a bit-exactness comparison). Speed targets are reported
    as ``meets_targets`` and do not change the exit code."""
    from pirlhfi.sim.atomic import write_text_atomic

    result = args._bench(args)
    text = json.dumps(result, indent=2, sort_keys=True)
    print(text)
    if args.out:
        write_text_atomic(args.out, text + "\n")
    sys.stdout.flush()
    return 1 if result.get("pass") is False else 0
