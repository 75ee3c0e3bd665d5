"""`pirlhfi bench WHICH`: benchmarks that print JSON and can write it to a file.

Each benchmark is a typed measurement function of its layer (sim/bench.py, train/bench.py,
verify/sil.py, export/latency.py); this module holds their options. The result
is printed as JSON and, with ``--out FILE``, written there atomically. Exit 1 if the result
reports ``"pass": false`` (a failed check: a latency budget, a bit-exactness comparison); speed
targets are reported as ``meets_targets`` and do not change the exit code.
"""

from __future__ import annotations

import argparse
import json
import sys

HELP = {
    "sim": "plant + inverter + sensors motor-steps per second",
    "closed-loop": "plant + golden controller motor-steps/s",
    "latency": "actor + ISR tick cycles on emulated Cortex-M4",
    "train": "DDPG ms/update and time to reward, ours vs SB3",
    "env": "environment transitions (1 ms actions) per second",
    "sil": "SIL closed loop (plant + C ctrl) x real time, C latency",
    "c2000": "ESTIMATED actor + ISR cycles on a C2000-class C28x (not measured)",
}
# benchmark -> the provenance kind of its JSON (what it depends on: pirlhfi.sim.provenance)
KINDS = {
    "sim": "sim",
    "closed-loop": "sim",
    "latency": "latency",
    "train": "training",
    "env": "training",
    "sil": "firmware",
    "c2000": "latency",
}


def _options(name: str, p: argparse.ArgumentParser) -> None:
    if name in ("sim", "closed-loop"):
        p.add_argument(
            "--seconds", type=float, default=1.0, help="time per figure (s): the fastest 2 ms run"
        )
        p.add_argument("--preset", default="table1", help="preset name or TOML file")
    elif name == "env":
        p.add_argument("--seconds", type=float, default=2.0, help="time per batch size (s)")
    elif name == "sil":
        p.add_argument("--duration", type=float, default=2.0, help="simulated s per loop")
        p.add_argument("--speed-rpm", type=float, default=100.0)
        p.add_argument("--load", type=float, default=2.0, help="N·m")
        p.add_argument("--repeats", type=int, default=3, help="runs per loop (best reported)")
        p.add_argument("--build-dir", default=None, help="cache folder of the C builds")
    elif name == "train":
        p.add_argument(
            "--env-factory",
            required=True,
            help="MODULE:FUNC giving make_env(num_envs) -> VectorEnv (the trainer's contract); "
            "e.g. toy_env:make_toy_env with tests/ on PYTHONPATH",
        )
        p.add_argument("--num-envs", type=int, default=4)
        p.add_argument("--updates", type=int, default=1000, help="updates per timing block")
        p.add_argument("--fill", type=int, default=20_000, help="replay rows for the timing")
        p.add_argument("--repeats", type=int, default=5, help="timing blocks (median reported)")
        p.add_argument("--reward", type=float, default=None, help="target mean episode reward")
        p.add_argument("--window", type=int, default=20, help="episodes in the reward mean")
        p.add_argument("--episodes", type=int, default=200, help="episode budget of each run")
        p.add_argument("--learning-starts", type=int, default=600)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument(
            "--updates-per-transition",
            type=float,
            default=1.0,
            help="ours only, for the time-to-reward run (SB3 stays at 1, the paper's setting)",
        )
        p.add_argument("--no-sb3", action="store_true", help="measure our trainer only")
    elif name == "c2000":
        p.add_argument(
            "--hidden", default="8,16,24,32,40,48,56,64", help="hidden sizes h of n_in-h-h-1"
        )
        p.add_argument("--n-in", type=int, default=6, help="actor inputs")
        p.add_argument("--clock-mhz", type=float, default=150.0, help="core clock (MHz)")
        p.add_argument("--budget-us", type=float, default=18.0, help="actor budget (µs)")
        p.add_argument(
            "--m4",
            action="append",
            default=[],
            help="a `pirlhfi bench latency` JSON whose Cortex-M4 figures go beside (repeatable)",
        )
    elif name == "latency":
        p.add_argument("--export", default=None, help="an export folder (default: random actor)")
        p.add_argument("--clock-mhz", type=float, default=150.0, help="core clock (MHz)")
        p.add_argument("--budget-us", type=float, default=18.0, help="actor budget (µs)")
        p.add_argument("--band", choices=("low", "central", "high"), default="central")
        p.add_argument(
            "--opt",
            default="O2,O3-unroll,dsp-O2,dsp-O3-unroll",
            help="comma-separated build variants: O2, O3, O3-unroll (portable C), dsp-<same> "
            "(SMLAD/SMLALD kernel, firmware_c/src/fw_mlp_dsp.c)",
        )
        p.add_argument("--wait-states", type=int, default=0, help="flash wait states W")
        p.add_argument("--n-inputs", type=int, default=10_000, help="inputs checked bit-exact")
        p.add_argument("--n-timed", type=int, default=256, help="inputs traced for cycles")
        p.add_argument("--seed", type=int, default=0, help="seed of the random actor and inputs")
        p.add_argument("--hidden", default="64,64", help="hidden sizes of the random actor")
        p.add_argument(
            "--min-weight-bits",
            type=int,
            default=None,
            help="quantizer option for the random actor: fewer bits let int32 accumulation be "
            "proven (the SMLAD path instead of SMLALD)",
        )
        p.add_argument(
            "--tick-ticks",
            type=int,
            default=1000,
            help="ticks of the closed-loop episode run through fw_ctrl_step (0: no ISR tick)",
        )
        p.add_argument(
            "--worst-ticks",
            type=int,
            default=1000,
            help="fuzzed-ADC / forced-saturation ticks through fw_ctrl_step (0: none)",
        )
        p.add_argument("--md", default=None, help="also write a Markdown table to this file")
        p.add_argument("--build-dir", default="build/pil", help="cross-build cache folder")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register one sub-subcommand per benchmark."""
    sub = parser.add_subparsers(dest="bench", required=True, metavar="WHICH")
    for name, help_text in HELP.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == "c2000":
            p.add_argument(
                "--out", default=None, help="also write c2000_estimate.json and .md to this folder"
            )
        else:
            p.add_argument("--out", default=None, help="also write the JSON result to this file")
        _options(name, p)


def _ints(text: str, what: str) -> tuple[int, ...]:
    from pirlhfi.sim.errors import ParameterError

    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"{what} must be comma-separated integers, got {text!r}") from None


def measure(args: argparse.Namespace) -> dict:
    """Run the chosen benchmark with the parsed options; its JSON-able result."""
    from pathlib import Path

    from pirlhfi import config

    if args.bench in ("sim", "closed-loop"):
        from pirlhfi.sim import bench

        cfg = config.load(args.preset)
        if args.bench == "sim":
            return bench.plant(cfg.pars, args.seconds, args.preset)
        return bench.closed_loop(cfg.pars, cfg.ctrl, args.seconds, args.preset)
    if args.bench == "env":
        from pirlhfi.train import bench

        return bench.env(args.seconds)
    if args.bench == "train":
        from pirlhfi.train import bench

        keys = ("env_factory", "num_envs", "updates", "fill", "repeats", "reward", "window")
        keys += ("episodes", "learning_starts", "seed", "updates_per_transition")
        opts = bench.TrainBenchOptions(**{k: getattr(args, k) for k in keys}, sb3=not args.no_sb3)
        return bench.trainer(opts)
    if args.bench == "c2000":
        return _c2000(args)
    if args.bench == "sil":
        from pirlhfi.sim.params import SimPars
        from pirlhfi.verify import sil
        from pirlhfi.verify.c_controller import build_ctrl

        mod = build_ctrl(args.build_dir)
        return sil.speed(mod, SimPars(), args.duration, args.speed_rpm, args.load, args.repeats)
    from pirlhfi.export import latency
    from pirlhfi.sim.atomic import write_text_atomic

    opts = latency.LatencyOptions(
        export=None if args.export is None else Path(args.export),
        clock_mhz=args.clock_mhz,
        budget_us=args.budget_us,
        band=args.band,
        variants=tuple(v.strip() for v in args.opt.split(",") if v.strip()),
        wait_states=args.wait_states,
        n_inputs=args.n_inputs,
        n_timed=args.n_timed,
        seed=args.seed,
        hidden=_ints(args.hidden, "--hidden"),
        min_weight_bits=args.min_weight_bits,
        tick_ticks=args.tick_ticks,
        worst_ticks=args.worst_ticks,
        build_dir=Path(args.build_dir),
    )
    result = latency.measure(opts)
    if args.md:
        write_text_atomic(args.md, latency.markdown(result))
    return result


def _c2000(args: argparse.Namespace) -> dict:
    """The C2000 estimate (verify/c2000.py); with --out, its JSON and Markdown in that folder."""
    from pathlib import Path

    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.verify import c2000

    latency = []
    for f in args.m4:
        try:
            latency.append(json.loads(Path(f).read_text(encoding="utf-8")))
        except (OSError, ValueError) as e:
            raise ParameterError(f"--m4 {f}: not a readable latency JSON ({e})") from e
    result = c2000.estimate(_ints(args.hidden, "--hidden"), args.n_in, args.clock_mhz,
                            args.budget_us, latency)  # fmt: skip
    result["m4_sources"] = [Path(f).name for f in args.m4]
    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ParameterError(f"--out {out}: exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        write_result_json(out / "c2000_estimate.json", result, KINDS["c2000"], sort_keys=True)
        write_text_atomic(out / "c2000_estimate.md", c2000.markdown(result))
    return result


def run(args: argparse.Namespace) -> int:
    """Run the chosen benchmark, print its JSON; exit 1 if it reports ``"pass": false``."""
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.provenance import stamped

    result = stamped(measure(args), KINDS[args.bench])
    text = json.dumps(result, indent=2, sort_keys=True)
    print(text)
    if args.out and args.bench != "c2000":  # c2000: a folder, written by _c2000
        write_text_atomic(args.out, text + "\n")
    sys.stdout.flush()
    return 1 if result.get("pass") is False else 0
