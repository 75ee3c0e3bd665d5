"""`pirlhfi export RUN_OR_CHECKPOINT --out DIR`: ONNX, quantized C actor and manifest.json.

Exit 1 when a sampled input of the declared range exceeds the stated C-vs-float bound (the
files are written; manifest.json's fixed_vs_float.box_samples says by how much)."""

from __future__ import annotations

import argparse


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the export options."""
    parser.add_argument(
        "source", help="run folder (actor.safetensors + actor.json) or .safetensors"
    )
    parser.add_argument("--out", required=True, help="output folder (replaced only on success)")
    parser.add_argument("--calib", default=None, help="recorded observations [N, n_obs] (.npy, SI)")
    parser.add_argument(
        "--in-lsb",
        type=_floats,
        default=None,
        help="LSB of each int16 observation entry in SI units, comma-separated "
        "(default: the golden controller's observation LSBs, formats.OBS_LSB)",
    )
    parser.add_argument(
        "--in-lo",
        type=_floats,
        default=None,
        help="declared input minimum (SI; default the calibration minimum - 25 %% of its span)",
    )
    parser.add_argument(
        "--in-hi",
        type=_floats,
        default=None,
        help="declared input maximum (SI; default the calibration maximum + 25 %% of its span)",
    )
    parser.add_argument(
        "--out-lsb",
        type=float,
        default=None,
        help="V per output LSB (default 2^-10: the controller's V_h format, Q10 V)",
    )
    parser.add_argument(
        "--weight-scale",
        choices=("auto", "per_layer", "per_channel"),
        default="auto",
        help="power-of-two weight scales per layer or per output row (auto: smaller max error)",
    )
    parser.add_argument("--prefix", default="actor", help="C name prefix of the generated files")
    parser.add_argument("--seed", type=int, default=0, help="seed of synthetic calibration data")
    parser.add_argument(
        "--budget-us",
        type=float,
        default=None,
        help="latency budget (µs): export the actor as it is when it fits, else distil it into "
        "smaller ones and export the smallest that fits with a J within --tol of its "
        "(export/sizing.py; states from --calib, else recorded with the quick preset); "
        "exit 1 when none fits",
    )
    parser.add_argument("--clock-mhz", type=float, default=150.0, help="core clock for --budget-us")
    parser.add_argument("--tol", type=float, default=0.01,
                        help="--budget-us: a student may cost at most (1 + tol) x its teacher's J")  # fmt: skip
    parser.add_argument("--dagger-rounds", type=int, default=3,
                        help="--budget-us: DAgger rounds of each student in the training env")  # fmt: skip
    parser.add_argument(
        "--preset",
        default="quick",
        help="configuration whose training env records the --budget-us states (default quick)",
    )


def run(args: argparse.Namespace) -> int:
    """Run the export and print a one-screen summary."""
    from pirlhfi.export.export_run import export
    from pirlhfi.export.quantize import QuantOptions
    from pirlhfi.sim.errors import ParameterError

    if (args.in_lo is None) != (args.in_hi is None):
        raise ParameterError("--in-lo and --in-hi go together")
    in_range = None if args.in_lo is None else [args.in_lo, args.in_hi]
    if in_range is not None and len(args.in_lo) != len(args.in_hi):
        raise ParameterError("--in-lo and --in-hi need the same number of entries")
    opts = QuantOptions(weight_scale=args.weight_scale)
    if args.out_lsb is not None:
        opts = QuantOptions(out_lsb=args.out_lsb, weight_scale=args.weight_scale)
    if args.budget_us is not None:
        return _run_sized(args, in_range, opts)
    man = export(
        args.source,
        args.out,
        calib=args.calib,
        in_lsb=args.in_lsb,
        in_range=in_range,
        opts=opts,
        prefix=args.prefix,
        seed=args.seed,
        progress=True,
    )
    return _summary(args, man)


def _run_sized(args: argparse.Namespace, in_range, opts) -> int:
    """--budget-us: export/sizing.export_sized on recorded (or --calib) states."""
    from pirlhfi import config
    from pirlhfi.export import sizing
    from pirlhfi.export.export_run import load_calibration
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.train.actor_io import load_actor
    from pirlhfi.train.calibration import record_states, rollout

    cfg = config.load(args.preset)
    actor, _ = load_actor(args.source)
    if args.calib is None:
        envs = cfg.make_env("rl", 16)
        states = record_states(actor, envs, cfg.pipeline.calib_episodes, cfg.env.n_steps, 1000)
    else:
        states = load_calibration(args.calib, actor.n_obs)
    if args.dagger_rounds < 0:
        raise ParameterError(f"--dagger-rounds must be >= 0, got {args.dagger_rounds}")
    roll = rollout(lambda: cfg.make_env("rl", 16), cfg.pipeline.calib_episodes,
                   cfg.env.n_steps, 2000)  # fmt: skip
    man = sizing.export_sized(
        args.source, args.out, states, args.budget_us, args.clock_mhz, pars=cfg.pars,
        preset=cfg.pipeline.plant, ctrl=cfg.ctrl, rollout=roll, dagger_rounds=args.dagger_rounds,
        tol=args.tol, seed=args.seed, progress=True, in_lsb=args.in_lsb, in_range=in_range,
        opts=opts, prefix=args.prefix,
    )  # fmt: skip
    code = _summary(args, man)
    print(sizing.markdown(man["sizing"]))
    return code


def _summary(args: argparse.Namespace, man: dict) -> int:
    """Print the one-screen export summary; 1 when the box check failed (printed), else 0."""
    import sys

    from pirlhfi.export.export_run import bound_failure, measured_max

    f = man["fixed_vs_float"]
    cal, box = f["calibration"], f["box_samples"]
    print(f"wrote {args.out}: model sha256 {man['model_sha256'][:16]}")
    for line in man["formats"]:
        print(f"  {line}")
    print(
        f"  C vs float, bound {f['bound_V']:.3g} V over the input range "
        f"({man['input']['range_source']}): max {box['max_abs_error_V']:.3g} V on "
        f"{box['n_inputs']} box samples, {measured_max(man):.3g} V with the worst-case search, "
        f"{cal['max_abs_error_V']:.3g} V on calibration; "
        f"ONNX vs torch max {man['onnx']['max_abs_error_V']:.3g} V"
    )
    why = bound_failure(man)
    if why:
        print(f"error: check failed: {why}", file=sys.stderr)
    return 1 if why else 0
