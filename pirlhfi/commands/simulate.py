"""`pirlhfi simulate`: plant + golden fixed-point controller for one scenario.

Writes DIR/trace.npz + DIR/trace.json (sim/trace.py format, one motor), DIR/ctrl_trace.npz
(controller-internal signals, trace.CTRL_KEYS, SI units) and DIR/metrics.json
(sim/metrics.py summarize). Speed and load SPEC strings use the sim/profiles.py syntax: ``30``
constant, ``step:0.1:0:8``, ``ramp:0.05:0.25:0:10``, sequences joined by ``,``. The plant and
the controller tuning come from --preset (pirlhfi.config); --controller and --vh set the
amplitude policy.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of `pirlhfi simulate`."""
    parser.add_argument("--controller", choices=("fixed", "heuristic", "vesc"), default="fixed")
    parser.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    parser.add_argument("--speed-rpm", default="100", help="speed reference SPEC (mech. rpm)")
    parser.add_argument("--load", default="0", help="load torque SPEC (N·m)")
    parser.add_argument("--duration", type=float, default=0.5, help="simulated time in s")
    parser.add_argument("--preset", default="table1", help="preset name or TOML file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--theta0-deg", type=float, default=0.0, help="initial rotor angle, °e")
    parser.add_argument("--settle", type=float, default=0.1, help="metrics skip this many s")
    parser.add_argument("--out", required=True, help="output directory")


def run(args: argparse.Namespace) -> int:
    """Run the scenario, write trace, controller trace and metrics; print the metrics."""
    import json
    import math
    from dataclasses import asdict

    from pirlhfi import config
    from pirlhfi.sim import loop, profiles, trace
    from pirlhfi.sim.errors import ParameterError

    cfg = config.load(args.preset)
    if not args.settle < args.duration:
        raise ParameterError(f"--settle ({args.settle} s) must be shorter than --duration")
    cp = cfg.ctrl.with_changes(policy=args.controller, vh_fixed=args.vh)
    speed, load = profiles.parse(args.speed_rpm), profiles.parse(args.load)
    tr, _ = loop.run(
        cfg.pars, cp, speed, load, args.duration, seed=args.seed,
        theta_e0=math.radians(args.theta0_deg), progress=True,
    )  # fmt: skip
    one = {k: (v if k == "t" else v[:, 0]) for k, v in tr.items()}
    meta = {
        "pars": cfg.pars,
        "seed": args.seed,
        "controller": {"kind": "golden fixed-point", **asdict(cp)},
        "speed_rpm": speed.spec(),
        "load_nm": load.spec(),
        "duration_s": args.duration,
        "preset": args.preset,
        "theta0_deg": args.theta0_deg,
    }
    summary = trace.write_run(args.out, one, meta, cfg.pars, args.settle)
    print(json.dumps(summary, indent=2, sort_keys=True))
    return 0
