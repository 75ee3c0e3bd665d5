"""`pirlhfi evaluate --policy P [--policy Q ...] --out DIR`: the evaluation suite and Table 2.

Policies: fixed (2 V), fixed:V, heuristic, vesc, actor:RUN_DIR (a trained actor folder). Every
policy runs the same seeded scenarios (train/scenarios.py; ``--quick`` for the short subset);
DIR receives table2.md/.csv, scenarios.csv, results.json and the figures (train/report.py).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi evaluate`."""
    parser.add_argument(
        "--policy",
        action="append",
        required=True,
        help="fixed | fixed:V | heuristic | vesc | actor:RUN_DIR | embedded:RUN_OR_EXPORT_DIR "
        "(repeat for several)",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--preset", default="table1", help="plant preset name or TOML file")
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds 0..N-1 (default 3)")
    parser.add_argument("--quick", action="store_true", help="the 5-scenario short subset")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Evaluate, write the report; prints the Markdown table."""
    from pathlib import Path

    from pirlhfi.sim import presets
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.params import SimPars
    from pirlhfi.train import evaluate

    if args.seeds < 1:
        raise ParameterError(f"--seeds: must be >= 1, got {args.seeds}")
    pars = SimPars.from_dict(presets.load(args.preset))
    out = Path(args.out)
    raw = evaluate.run_suite(
        args.policy,
        pars,
        quick=args.quick,
        seeds=list(range(args.seeds)),
        out=out,
        meta={"preset": args.preset},
        progress=not args.no_progress,
    )
    print((out / "table2.md").read_text(encoding="utf-8"))
    print("wrote " + ", ".join(raw["files"]) + f" in {out}")
    return 0
