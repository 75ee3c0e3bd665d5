"""`pirlhfi config show [--preset P]`: print the effective configuration as TOML."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi config`."""
    sub = parser.add_subparsers(dest="config_cmd", required=True, metavar="ACTION")
    show = sub.add_parser("show", help="print the effective configuration")
    show.add_argument(
        "--preset", default="quick", help="pipeline or plant preset, or FILE.toml (default quick)"
    )


def run(args: argparse.Namespace) -> int:
    """Print the configuration every command would run with."""
    from pirlhfi import config

    print(config.show(config.load(args.preset)), end="")
    return 0
