"""`pirlhfi pil EXPORT_OR_RUN... --out DIR`: the whole ISR with the actor on the emulated
Cortex-M4, in lock-step with the host C and the golden model (verify/pil_isr_actor.py).

For every actor (an export folder, or a run folder exported here into DIR/export_<k>) and every
chosen scenario (``--scenario`` repeatable, ``quick`` (default) or ``all``): the controller inputs
of the golden closed loop over ``--duration`` s (default: the scenario set's), every tick through
the host C and through each ``--variant`` build on ARM, duties and every state byte compared
with the golden model after every tick; the first ``--traced-ticks`` of each scenario are costed
by the cycle model, then ``--worst-ticks`` fuzzed-ADC / forced-saturation ticks per build.
Writes DIR/pil_isr.json and DIR/coverage.md (branch coverage of fw_ctrl_step and its callees).
Exit 1 if any tick differs.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of `pirlhfi pil`."""
    parser.add_argument("sources", nargs="+", help="export or run folders (actors)")
    parser.add_argument("--scenario", action="append", default=None,
                        help="scenario name (repeatable), 'quick' or 'all' (default: quick)")  # fmt: skip
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated s per scenario (default: the scenario set's)")  # fmt: skip
    parser.add_argument("--variant", action="append", default=None,
                        help="ARM build: O2, O3, O3-unroll, dsp-<same> (default dsp-O3-unroll, O2)")  # fmt: skip
    parser.add_argument("--traced-ticks", type=int, default=300, help="ticks costed per scenario")
    parser.add_argument("--worst-ticks", type=int, default=2000, help="worst-case ticks per build")
    parser.add_argument("--preset", default="table1",
                        help="preset name or TOML file: plant, controller, scenarios (as `pirlhfi sil`)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--build-dir", default="build/pil", help="cache folder of the C builds")
    parser.add_argument("--out", required=True, help="output directory")


def run(args: argparse.Namespace) -> int:
    """Run the PIL suite, write pil_isr.json and coverage.md; exit 1 on any mismatch."""
    import os
    from pathlib import Path

    from pirlhfi.commands.sil import exported_actor, scenario_setup
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.verify.pil_isr_actor import run_suite

    if args.traced_ticks < 1 or args.worst_ticks < 1:
        raise ParameterError("--traced-ticks and --worst-ticks must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    actors = {}
    for k, src in enumerate(args.sources):
        exp = exported_actor(src, out / f"export_{k}")
        actors[f"{Path(src).name}"] = exp
    cfg, chosen = scenario_setup(args.preset, args.scenario)
    duration = args.duration or chosen.duration
    variants = tuple(args.variant or ("dsp-O3-unroll", "O2"))
    res, cov = run_suite(actors, list(chosen.scenarios), duration, variants, Path(args.build_dir),
                         args.traced_ticks, args.worst_ticks, args.seed, cfg.pars, cfg.ctrl)  # fmt: skip
    res["preset"] = args.preset
    res["scenario_set"] = args.scenario or ["quick"]
    res["load_avg"] = list(os.getloadavg())
    write_result_json(out / "pil_isr.json", res, "firmware", sort_keys=True)
    write_text_atomic(out / "coverage.md", cov)
    for name, a in res["actors"].items():
        for v, w in a["worst_case"].items():
            m = w["max_over_all_traced"]
            print(f"{name} {v}: max {m['cycles']['central']:,} cycles central (slow tick), "
                  f"{m['cycles_fast_tick']['central']:,} without the slow task")  # fmt: skip
    print(f"bit-exact on every tick: {res['bit_exact']}  ({out / 'pil_isr.json'})")
    return 0 if res["bit_exact"] else 1
