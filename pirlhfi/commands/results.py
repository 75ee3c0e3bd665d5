"""`pirlhfi results check [DIR]`: the committed results against the code (pirlhfi.results_check);
exit 1 when a result is stale or unstamped and not in DIR/stale.toml, or the list is wrong."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``results check``."""
    sub = parser.add_subparsers(dest="results", required=True, metavar="WHAT")
    p = sub.add_parser(
        "check",
        help="fail when a result's recorded source hash no longer matches the tree",
        description=(
            "Every result file under DIR: fresh (its provenance's source hash is the tree's), "
            "stale or unstamped; stale and unstamped ones must be listed in DIR/stale.toml "
            "with the reason and the command that remakes them."
        ),
    )
    p.add_argument("dir", nargs="?", default="docs/results", help="results folder (docs/results)")


def run(args: argparse.Namespace) -> int:
    """Print the list and the failures; 0 when nothing fails, else 1."""
    from pathlib import Path

    from pirlhfi import results_check

    top = Path(args.dir)
    rep = results_check.check(top)
    print(results_check.render(rep, top))
    return 0 if rep.ok else 1
