"""`pirlhfi firmware cfg|bundle|sin-table`: generated C of the firmware.

``cfg`` writes a C file with the controller cfg (``const fw_ctrl_cfg_t NAME``) of the plant and
controller tuning of --preset, with the amplitude policy of --policy/--vh (and, for policy
actor, the export's output LSB); ``bundle`` writes the self-contained folder for a DSP project
(verify/bundle.py): sources, the generated cfg of --preset, the actor of an export folder (or
the --policy without one), the port template, Makefile, CMake fragment and README (with the
cycles of a --latency bench JSON); ``sin-table`` rewrites firmware_c/include/fw_sin_table.h
from the golden model's table.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi firmware`."""
    sub = parser.add_subparsers(dest="firmware_cmd", required=True, metavar="WHAT")
    cfg = sub.add_parser("cfg", help="the controller cfg of a preset as a C file")
    cfg.add_argument("--preset", default="table1", help="preset name or TOML file")
    cfg.add_argument(
        "--policy", default="fixed", help="fixed | heuristic | vesc | external | actor"
    )
    cfg.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    cfg.add_argument("--actor-out-lsb", type=float, default=None,
                     help="V per actor output LSB (policy actor; default the export's)")  # fmt: skip
    cfg.add_argument("--name", default="ctrl_cfg", help="C name of the const cfg")
    cfg.add_argument("--out", required=True, help="the C file to write")
    bun = sub.add_parser("bundle", help="one self-contained firmware folder for a DSP project")
    bun.add_argument("export", nargs="?", default=None,
                     help="export folder (pirlhfi export) of the embedded actor")  # fmt: skip
    bun.add_argument("--preset", default="table1", help="preset name or TOML file")
    bun.add_argument("--policy", choices=("fixed", "heuristic", "vesc"), default="fixed",
                     help="amplitude policy without an export folder")  # fmt: skip
    bun.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    bun.add_argument("--latency", default=None,
                     help="a `pirlhfi bench latency` JSON whose cycles the README quotes")  # fmt: skip
    bun.add_argument("--out", required=True, help="the bundle folder (replaced only on success)")
    tab = sub.add_parser("sin-table", help="rewrite firmware_c/include/fw_sin_table.h")
    tab.add_argument("--out", default=None, help="another path (default: the package's header)")


def run(args: argparse.Namespace) -> int:
    """Write the file atomically; print its path."""
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.verify.firmware import firmware_dir

    if args.firmware_cmd == "sin-table":
        from pirlhfi.verify import sin_table

        out = args.out or firmware_dir() / "include" / "fw_sin_table.h"
        write_text_atomic(out, sin_table.render())
        print(out)
        return 0
    from pirlhfi import config
    from pirlhfi.verify import cfg_codegen

    cfg = config.load(args.preset)
    if args.firmware_cmd == "bundle":
        return _bundle(args, cfg)
    change = {"policy": args.policy, "vh_fixed": args.vh}
    if args.actor_out_lsb is not None:
        change["actor_out_lsb"] = args.actor_out_lsb
    cp = cfg.ctrl.with_changes(**change)
    what = f"preset {args.preset}, policy {cp.policy}, V_h {cp.vh_fixed} V, "
    what += f"actor LSB {cp.actor_out_lsb} V"
    write_text_atomic(args.out, cfg_codegen.cfg_source(cfg.pars, cp, args.name, what))
    print(args.out)
    return 0


def _bundle(args: argparse.Namespace, cfg) -> int:
    """Write the bundle folder; print its path and flash/RAM total."""
    from pirlhfi.verify import bundle
    from pirlhfi.verify.c_controller import load_export

    actor = None if args.export is None else load_export(args.export)
    base = cfg.ctrl.with_changes(vh_fixed=args.vh)
    cp = base.with_changes(policy=args.policy) if actor is None else actor.ctrl(base)
    meta = bundle.write(args.out, cfg.pars, cp, args.preset, actor, args.latency)
    print(f"wrote {args.out}: {len(meta['files_sha256'])} files, policy {cp.policy}")
    return 0
