"""`pirlhfi headroom [--preset P] --out DIR`: how much an adaptive V_h can gain at most on a drive.

J(V_h) of constants on the evaluation suite, the per-scenario oracle, the best single constant,
a tuned schedule of |i_q| and speed fitted on the training distribution (train/headroom.py), on
the plant, controller tuning and reward of --preset; the best constant and the oracle picked on
the --select-seeds, every row scored on the --seeds, with paired 95 % intervals. Writes
DIR/headroom.json (every number), DIR/headroom.md (the tables) and DIR/fig_headroom.png
(J(V_h) per operating point).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi headroom`."""
    parser.add_argument("--preset", default="table1", help="preset name or TOML file")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seeds", type=int, default=2,
                        help="noise seeds 0..N-1 every row is scored on (default 2)")  # fmt: skip
    parser.add_argument("--select-seeds", type=int, default=None,
                        help="noise seeds N..N+M-1 the best constant and oracle are picked on "
                        "(default M = N)")  # fmt: skip
    parser.add_argument("--step", type=float, default=0.25, help="V_h grid step, V (0.25)")
    parser.add_argument("--quick", action="store_true", help="the 5-scenario quick subset")
    parser.add_argument("--fit-episodes", type=int, default=64,
                        help="training-distribution episodes of the schedule fit (64)")  # fmt: skip
    parser.add_argument("--fit-evals", type=int, default=150, help="Nelder-Mead evaluations")
    parser.add_argument("--title", default=None, help="title of the table and figure")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Run the analysis, write the files, print the summary table."""
    from pathlib import Path

    import numpy as np

    from pirlhfi import config
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.train import headroom

    cfg = config.load(args.preset)
    span = cfg.ctrl.vh_max - cfg.ctrl.vh_min
    if not 0 < args.step <= span:
        raise ParameterError(f"--step: must be in (0, {span:g}] V (the V_h range), got {args.step}")
    grid = np.arange(cfg.ctrl.vh_min, cfg.ctrl.vh_max + 1e-9, args.step)
    n_select = args.seeds if args.select_seeds is None else args.select_seeds
    opts = headroom.HeadroomOptions(
        grid=tuple(float(round(v, 6)) for v in grid),
        seeds=tuple(range(args.seeds)),
        select_seeds=tuple(range(args.seeds, args.seeds + n_select)),
        quick=args.quick,
        fit_episodes=args.fit_episodes,
        fit_maxfev=args.fit_evals,
    )
    result = headroom.headroom(cfg.pars, cfg.ctrl, cfg.env, opts, progress=not args.no_progress)
    result["preset"] = args.preset
    title = args.title or f"preset {args.preset}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_result_json(out / "headroom.json", result, "training", indent=1)
    text = headroom.markdown(result, title)
    write_text_atomic(out / "headroom.md", text)
    headroom.figure(result, out / "fig_headroom.png", title)
    print(text.split("\n\n| scenario")[0])
    return 0
