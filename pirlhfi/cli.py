"""The `pirlhfi` command line: one subcommand per module of pirlhfi/commands, imported when the
parser is built: pipeline, config, bench, train, simulate, export, evaluate, headroom, sweep,
startup, campaign, sil, pil, firmware, results (``COMMANDS``).

Exit codes: 0 success; 1 a check failed (a budget, a bit-exactness comparison); 2 bad input
(config, arguments); 3 a missing or corrupt model/checkpoint file; 4 a missing external tool;
130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module with add_arguments(parser) and run(args) -> int, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "pipeline": (
        "pirlhfi.commands.pipeline",
        "the main job: train, export, evaluate, SIL, latency budget, firmware bundle, report",
    ),
    "config": ("pirlhfi.commands.config", "show the effective configuration of a preset"),
    "bench": ("pirlhfi.commands.bench", "benchmarks; results as JSON"),
    "train": ("pirlhfi.commands.train", "DDPG (PIRL or standard RL) on the HFI env; resumable"),
    "simulate": ("pirlhfi.commands.simulate", "plant + golden controller: trace and metrics"),
    "export": ("pirlhfi.commands.export", "actor -> ONNX, quantized C and manifest.json"),
    "evaluate": (
        "pirlhfi.commands.evaluate",
        "policies on the evaluation scenarios: Table 2, figures",
    ),
    "headroom": ("pirlhfi.commands.headroom", "what an adaptive V_h can gain at most on a drive"),
    "sweep": (
        "pirlhfi.commands.sweep",
        "a grid of runs (presets × variants × algos × seeds) on Ray or in-process; resumable",
    ),
    "startup": (
        "pirlhfi.commands.startup",
        "start from any angle, lock loss, back-EMF handover: scenarios and tables",
    ),
    "campaign": (
        "pirlhfi.commands.campaign",
        "a seeded random fault campaign per drive preset: runaways, lock losses, faults",
    ),
    "sil": (
        "pirlhfi.commands.sil",
        "C firmware + plant in the loop, lock-step vs the golden model",
    ),
    "pil": (
        "pirlhfi.commands.pil",
        "the ISR with the actor on the emulated Cortex-M4, lock-step; worst case, coverage",
    ),
    "firmware": (
        "pirlhfi.commands.firmware",
        "generated C of the firmware: controller cfg, tables",
    ),
    "results": (
        "pirlhfi.commands.results",
        "committed results against the code: which are stale, and the command that remakes them",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(prog="pirlhfi", description=__doc__.splitlines()[0])
    from pirlhfi import __version__

    parser.add_argument("--version", action="version", version=f"pirlhfi {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    from pirlhfi.sim import provenance
    from pirlhfi.sim.errors import PirlhfiError

    args = build_parser().parse_args(argv)
    provenance.set_command(["pirlhfi", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args._run(args) or 0)
    except PirlhfiError as e:
        print(f"error: {e}", file=sys.stderr)
        if e.hint:
            print(f"hint: {e.hint}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        provenance.set_command(None)


if __name__ == "__main__":
    sys.exit(main())
