"""`pirlhfi simulate`: plant + golden fixed-point controller for one scenario.

Writes DIR/trace.npz + DIR/trace.json (sim/trace.py format, one motor), DIR/ctrl_trace.npz
(controller-internal signals: w_e_hat, w_ref, T_e_hat, T_L_hat, i_q_ref, err_demod,
v_alpha_cmd, v_beta_cmd; SI units) and DIR/metrics.json (sim/metrics.py summarize).
Speed and load SPEC strings use the sim/profiles.py syntax: ``30`` constant, ``step:0.1:0:8``,
``ramp:0.05:0.25:0:10``, sequences joined by ``,``.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from dataclasses import asdict
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of `pirlhfi simulate`."""
    parser.add_argument("--controller", choices=("fixed", "heuristic", "vesc"), default="fixed")
    parser.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    parser.add_argument("--speed-rpm", default="100", help="speed reference SPEC (mech. rpm)")
    parser.add_argument("--load", default="0", help="load torque SPEC (N·m)")
    parser.add_argument("--duration", type=float, default=0.5, help="simulated time in s")
    parser.add_argument("--preset", default="table1", help="parameter preset name or TOML path")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--theta0-deg", type=float, default=0.0, help="initial rotor angle, °e")
    parser.add_argument("--settle", type=float, default=0.1, help="metrics skip this many s")
    parser.add_argument("--out", required=True, help="output directory")


def run(args: argparse.Namespace) -> int:
    """Run the scenario, write trace, controller trace and metrics; print the metrics."""
    import numpy as np

    from pirlhfi.sim import closed_loop, metrics, presets, profiles, trace
    from pirlhfi.sim.atomic import write_bytes_atomic, write_text_atomic
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.params import SimPars

    pars = SimPars.from_dict(presets.load(args.preset))
    if not args.settle < args.duration:
        raise ParameterError(f"--settle ({args.settle} s) must be shorter than --duration")
    cp = CtrlPars(policy=args.controller, vh_fixed=args.vh)
    speed = profiles.parse(args.speed_rpm)
    load = profiles.parse(args.load)
    tr, _ = closed_loop.run(
        pars, cp, speed, load, args.duration, n=1, seed=args.seed,
        theta_e0=math.radians(args.theta0_deg), progress=True,
    )  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    one = {k: (v if k == "t" else v[:, 0]) for k, v in tr.items()}
    meta = {
        "pars": pars,
        "seed": args.seed,
        "controller": {"kind": "golden fixed-point", **asdict(cp)},
        "speed_rpm": speed.spec(),
        "load_nm": load.spec(),
        "duration_s": args.duration,
        "preset": args.preset,
        "theta0_deg": args.theta0_deg,
    }
    trace.write_trace(out / "trace.npz", {k: one[k] for k in trace.TRACE_KEYS}, meta)
    extra = {k: one[k] for k in one if k not in trace.TRACE_KEYS}
    buf = io.BytesIO()
    np.savez(buf, **extra)
    write_bytes_atomic(out / "ctrl_trace.npz", buf.getvalue())
    summary = metrics.summarize(one, pars, args.settle)
    text = json.dumps(summary, indent=2, sort_keys=True)
    write_text_atomic(out / "metrics.json", text + "\n")
    print(text)
    return 0
