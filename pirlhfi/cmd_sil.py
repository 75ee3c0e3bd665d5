"""`pirlhfi sil [RUN_OR_EXPORT_DIR] --out DIR`: the C controller in the loop with the plant.

Every chosen evaluation scenario (train/scenarios.py; ``--scenario NAME`` repeatable, or
``quick`` / ``all``) runs the Python plant with the C firmware (firmware_c, built through
cffi) and, unless ``--no-lockstep``, the golden model on the same inputs every tick, all output
and state fields compared. Writes per scenario DIR/<scenario>/trace.npz + trace.json,
ctrl_trace.npz and metrics.json (the files of `pirlhfi simulate`), and DIR/sil.json: per
scenario the first mismatch (tick, field, both values) or none, the C-timed host latency per
tick, per slow-task tick and per actor call (median, p99, max in µs) and the speed (simulated
s per wall s). Exit 1 if any scenario mismatches.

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
                        help="scenario name (repeatable), 'quick' or 'all' (default: quick)")  # fmt: skip
    parser.add_argument("--policy", choices=("fixed", "heuristic", "vesc"), default="fixed",
                        help="amplitude policy when no actor folder is given")  # fmt: skip
    parser.add_argument("--vh", type=float, default=2.0, help="V_h in V (fixed; initial otherwise)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated s per scenario (default: the scenario set's)")  # fmt: skip
    parser.add_argument("--preset", default="table1", help="parameter preset name or TOML path")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-lockstep", action="store_true", help="skip the golden comparison")
    parser.add_argument("--build-dir", default=None, help="cache folder of the C builds")
    parser.add_argument("--out", required=True, help="output directory")


def _scenarios(names, pars):
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.train import scenarios

    full = scenarios.full(pars)
    if not names or names == ["quick"]:
        q = scenarios.quick(pars)
        return list(q.scenarios), q.duration, q.settle_s
    if names == ["all"]:
        return list(full.scenarios), full.duration, full.settle_s
    by_name = {s.name: s for s in full.scenarios + scenarios.quick(pars).scenarios}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ParameterError(
            f"unknown scenario(s) {unknown}", hint="names: quick, all, " + ", ".join(by_name)
        )
    return [by_name[n] for n in names], full.duration, full.settle_s


def _actor(source, out):
    """The ExportedActor of an export folder, or of a run folder exported into out/export."""
    from pathlib import Path

    from pirlhfi.export import export_run, sil
    from pirlhfi.sim.errors import ModelFileError
    from pirlhfi.sim.fw_ref.formats import OBS_LSB

    src = Path(source)
    if (src / "manifest.json").is_file():
        return sil.load_export(src)
    if not (src / "actor.safetensors").is_file():
        raise ModelFileError(f"{src}: neither an export folder (manifest.json) nor a run folder")
    n_obs = export_run.load_actor(src)[0].n_obs
    dest = out / "export"
    export_run.export(src, dest, in_lsb=list(OBS_LSB[:n_obs]), progress=True)
    return sil.load_export(dest)


def run(args: argparse.Namespace) -> int:
    """Run the scenarios in SIL, write traces, metrics and sil.json; print the summary."""
    import json
    from dataclasses import asdict
    from pathlib import Path

    from pirlhfi.export import sil
    from pirlhfi.sim import metrics, presets, trace
    from pirlhfi.sim.atomic import write_bytes_atomic, write_text_atomic
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.params import SimPars

    pars = SimPars.from_dict(presets.load(args.preset))
    chosen, duration, settle = _scenarios(args.scenario, pars)
    if args.duration is not None:
        duration = args.duration
    if not (duration > settle or args.duration is not None):
        raise ParameterError(f"--duration ({duration} s) must be longer than {settle} s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    actor = None if args.source is None else _actor(args.source, out)
    if actor is None:
        cp = CtrlPars(policy=args.policy, vh_fixed=args.vh)
    else:
        cp = CtrlPars(policy="actor", vh_fixed=args.vh, actor_out_lsb=actor.out_lsb)
    mod = sil.build_ctrl(args.build_dir, actor=actor)
    summary = {"policy": cp.policy, "preset": args.preset, "seed": args.seed}
    summary |= {"duration_s": duration, "lockstep": not args.no_lockstep, "scenarios": {}}
    if actor is not None:
        summary["actor"] = str(actor.folder)
    failed = False
    for sc in chosen:
        res = sil.run_scenario(
            mod, pars, cp, sc, duration, args.seed, actor, not args.no_lockstep, progress=True
        )
        _, plant_pars = sil.scenario_overrides(pars, sc)
        one = {k: (v if k == "t" else v[:, 0]) for k, v in res.trace.items()}
        d = out / sc.name
        d.mkdir(parents=True, exist_ok=True)
        meta = {"pars": plant_pars, "seed": args.seed, "duration_s": duration}
        meta |= {"controller": {"kind": "C firmware (SIL)", **asdict(cp)}, "preset": args.preset}
        meta |= {"speed_rpm": sc.speed, "load_nm": sc.load, "scenario": sc.name}
        trace.write_trace(d / "trace.npz", {k: one[k] for k in trace.TRACE_KEYS}, meta)
        import io

        import numpy as np

        buf = io.BytesIO()
        np.savez(buf, **{k: one[k] for k in one if k not in trace.TRACE_KEYS})
        write_bytes_atomic(d / "ctrl_trace.npz", buf.getvalue())
        m = metrics.summarize(one, plant_pars, min(settle, 0.5 * duration))
        write_text_atomic(d / "metrics.json", json.dumps(m, indent=2, sort_keys=True) + "\n")
        mm = res.mismatch
        failed |= mm is not None
        summary["scenarios"][sc.name] = {
            "mismatch": None if mm is None else mm._asdict(),
            "latency_tick": res.latency_tick,
            "latency_slow_tick": res.latency_slow,
            "latency_actor_call": res.latency_actor,
            "realtime_factor": res.realtime_factor,
            "n_ticks": res.n_ticks,
        }
    text = json.dumps(summary, indent=2, sort_keys=True)
    write_text_atomic(out / "sil.json", text + "\n")
    print(text)
    return 1 if failed else 0
