"""`pirlhfi evaluate --policy P [--policy Q ...] --out DIR`: the evaluation suite and Table 2.

Policies: fixed (2 V), fixed:V, heuristic, vesc, actor:RUN_DIR (a trained float actor),
embedded:RUN_OR_EXPORT_DIR (the integer actor inside the controller). Every policy runs the
same seeded scenarios (sim/scenarios.py; ``--quick`` for the short subset) on the plant and
controller tuning of --preset; DIR receives table2.md/.csv, scenarios.csv, results.json and the
figures (train/report.py), paired.md/.csv: each policy against fixed 2 V and the --reference
with 95 % intervals (train/paired.py).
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
    parser.add_argument("--preset", default="table1", help="preset name or TOML file")
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds 0..N-1 (default 3)")
    parser.add_argument("--quick", action="store_true", help="the 5-scenario short subset")
    parser.add_argument("--reference", default=None,
                        help="one of the --policy specs every policy is also compared with "
                        "(paired.md; fixed 2 V always when it runs)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Evaluate, write the report; prints the Markdown table."""
    from pathlib import Path

    from pirlhfi import config
    from pirlhfi.export.policies import make_policy
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.train.suite import run_suite

    if args.seeds < 1:
        raise ParameterError(f"--seeds: must be >= 1, got {args.seeds}")
    cfg = config.load(args.preset)
    if args.reference is not None and args.reference not in args.policy:
        raise ParameterError(f"--reference: must be one of the --policy specs {args.policy}")
    policies = [make_policy(spec, cfg.ctrl) for spec in args.policy]
    reference = args.reference and policies[args.policy.index(args.reference)].name
    out = Path(args.out)
    raw = run_suite(
        policies, cfg.pars, quick=args.quick, seeds=list(range(args.seeds)), out=out,
        ctrl=cfg.ctrl, meta={"preset": args.preset, "specs": args.policy},
        progress=not args.no_progress, reference=reference,
    )  # fmt: skip
    print((out / "table2.md").read_text(encoding="utf-8"))
    print("wrote " + ", ".join(raw["files"]) + f" in {out}")
    return 0
