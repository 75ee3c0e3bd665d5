"""`pirlhfi sil [RUN_OR_EXPORT_DIR] --out DIR`: the C controller in the loop with the plant.

Every chosen evaluation scenario (sim/scenarios.py; ``--scenario NAME`` repeatable, or one
set: ``quick``, ``all``, ``start``, ``range``) runs the Python plant with the C firmware (firmware_c, built through
cffi) and, unless ``--no-lockstep``, the golden model on the same inputs every tick, all output
and state fields compared (verify/sil.py). Writes per scenario DIR/<scenario>/ (the
files of `pirlhfi simulate`) and DIR/sil.json. Exit 1 if any scenario mismatches.

RUN_OR_EXPORT_DIR: an export folder (`pirlhfi export`, exported with the firmware's
observation LSBs) or a run folder (actor.safetensors; exported here into DIR/export with
them); it selects the policy "actor". Without it: --policy fixed | heuristic | vesc.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of `pirlhfi sil`."""
    parser.add_argument("source", nargs="?", default=None, help="export or run folder (actor)")
    parser.add_argument("--scenario", action="append", default=None,
                        help="scenario name (repeatable), or one set: 'quick' (default), 'all', "
                        "'start', 'range'")  # fmt: skip
    parser.add_argument("--policy", choices=("fixed", "heuristic", "vesc"), default="fixed",
                        help="amplitude policy when no actor folder is given")  # fmt: skip
    parser.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated s per scenario (default: the scenario set's)")  # fmt: skip
    parser.add_argument("--preset", default="table1", help="preset name or TOML file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-lockstep", action="store_true", help="skip the golden comparison")
    parser.add_argument("--build-dir", default=None, help="cache folder of the C builds")
    parser.add_argument("--out", required=True, help="output directory")


def exported_actor(source, out):
    """The ExportedActor of an export folder, or of a run folder exported into out/export."""
    from pathlib import Path

    from pirlhfi.export import export_run
    from pirlhfi.sim.errors import ModelFileError
    from pirlhfi.sim.fw_ref.formats import OBS_LSB
    from pirlhfi.verify.c_controller import load_export

    src = Path(source)
    if (src / "manifest.json").is_file():
        return load_export(src)
    if not (src / "actor.safetensors").is_file():
        raise ModelFileError(f"{src}: neither an export folder (manifest.json) nor a run folder")
    n_obs = export_run.load_actor(src)[0].n_obs
    dest = Path(out) / "export"
    export_run.export(src, dest, in_lsb=list(OBS_LSB[:n_obs]), progress=True)
    return load_export(dest)


def scenario_setup(preset: str, names: list[str] | None):
    """What `pirlhfi sil` and `pirlhfi pil` run their scenarios with: (the run configuration of
    the preset, the chosen scenario set: scenarios.select with the preset's plant and
    controller)."""
    from pirlhfi import config
    from pirlhfi.sim import scenarios

    cfg = config.load(preset)
    return cfg, scenarios.select(cfg.pars, names, cfg.ctrl)


def run(args: argparse.Namespace) -> int:
    """Run the scenarios in SIL, write traces, metrics and sil.json; print the summary."""
    import json

    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.verify import sil
    from pirlhfi.verify.c_controller import build_ctrl

    cfg, sset = scenario_setup(args.preset, args.scenario)
    duration = sset.duration if args.duration is None else args.duration
    if not (duration > sset.settle_s or args.duration is not None):
        raise ParameterError(f"--duration ({duration} s) must be longer than {sset.settle_s} s")
    actor = None if args.source is None else exported_actor(args.source, args.out)
    if actor is None:
        cp = cfg.ctrl.with_changes(policy=args.policy, vh_fixed=args.vh)
    else:
        cp = actor.ctrl(cfg.ctrl.with_changes(vh_fixed=args.vh))
    mod = build_ctrl(args.build_dir, actor=actor)
    summary = sil.run_scenarios(
        mod, cfg.pars, cp, list(sset.scenarios), duration, sset.settle_s, args.out,
        seed=args.seed, actor=actor, lockstep=not args.no_lockstep,
        meta={"preset": args.preset},
    )  # fmt: skip
    print(json.dumps(summary, indent=2, sort_keys=True))
    return 1 if summary["mismatches"] else 0
