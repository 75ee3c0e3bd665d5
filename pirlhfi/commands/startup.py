"""`pirlhfi startup [--preset P ...] --out DIR`: start-up from any angle, lock loss and
back-EMF handover on each plant.

Runs the ``start`` and ``range`` scenario sets (sim/scenarios.py) with the golden controller
of each preset (a plant preset name: that plant with the default controller, whose start-up,
lock recovery and handover are on; a pipeline preset or TOML file: as it is configured) (train/startup_eval.py) and writes DIR/startup.md, start.csv, range.csv,
bands.csv, fig_start.png (train/startup_report.py) and DIR/results.json. Polarity detection
needs the magnet's saturation of the d axis, which the plant presets leave out (Table 1 is a
linear machine, where no method can tell N from S at standstill): ``--d-saturation`` adds
MotorPars.d_saturation with that L_ratio to a plant that has none ("off" keeps the plant).
The default presets are the four plants of Table 1's rating class and hub48, a second salient
motor (a hub motor, L_q / L_d 2.3) without d-axis saturation of its own. Without saturation
(``--d-saturation off``) half the starts lock at theta + pi and the lock-loss detector
settles the polarity once the back-EMF check can act: on hub48 (weak magnet: lock_v_pol's
1.5 V is 171 rpm) at 318-376 rpm at no load and 383-398 rpm under half load (its first action
57 ms after t = 0, after the 50 ms hold-off, the rotor having run up to 650 rpm backward),
not before 100 rpm.
``--sil``: every scenario also runs with the C controller in lock-step with the golden model
(DIR/sil.json); ``--pil``: the controller inputs of every scenario (recorded from the golden
closed loop) through fw_ctrl_step on the emulated Cortex-M4, compared with the golden model
after every tick (DIR/pil.json). Exit 1 on a mismatch.
"""

from __future__ import annotations

import argparse

DEFAULT_PRESETS = ("table1", "lowR", "saturated", "ipm48", "hub48")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi startup`."""
    parser.add_argument("--preset", action="append", default=None,
                        help="preset name or TOML file (repeatable; default: "
                        + ", ".join(DEFAULT_PRESETS) + ")")  # fmt: skip
    parser.add_argument("--d-saturation", default="0.75",
                        help="L_ratio of the d-axis saturation added to a plant without one, "
                        "or 'off' (default 0.75, DSaturationPars)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument("--sil", action="store_true", help="also the C firmware in lock-step")
    parser.add_argument("--pil", action="store_true",
                        help="also the Cortex-M4 build (emulated) on every scenario's inputs")  # fmt: skip
    parser.add_argument("--build-dir", default=None, help="cache folder of the C builds")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def plants() -> list[str]:
    """The plant preset names (sim/presets/)."""
    from pirlhfi.sim import presets

    return presets.names()


def plant(pars, d_saturation: str):
    """The plant pars with the d-axis saturation of --d-saturation added when it has none."""
    from dataclasses import replace

    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.params import DSaturationPars

    if d_saturation == "off" or pars.motor.d_saturation is not None:
        return pars
    try:
        ratio = float(d_saturation)
    except ValueError:
        raise ParameterError(
            f"--d-saturation: a number in (0, 1) or 'off', got {d_saturation!r}"
        ) from None
    motor = replace(pars.motor, d_saturation=DSaturationPars(L_ratio=ratio))
    return pars.with_changes(motor=motor)


def sil_check(mod, pars, ctrl, seed: int) -> dict:
    """Every scenario of both sets with the C controller in lock-step: {scenario: first
    mismatch as a string, or None}."""
    from pirlhfi.sim import scenarios
    from pirlhfi.verify import sil

    out = {}
    for sset in (scenarios.start(pars, ctrl), scenarios.speed_range(pars, ctrl)):
        for sc in sset.scenarios:
            r = sil.run_scenario(mod, pars, ctrl, sc, sset.duration, seed, record=False)
            out[sc.name] = None if r.mismatch is None else str(r.mismatch)
    return out


def pil_check(pars, ctrl, seed: int, build_dir) -> dict:
    """Every scenario's recorded inputs through the emulated Cortex-M4 build: {scenario:
    lockstep_arm result}."""
    from pathlib import Path

    from pirlhfi.sim import scenarios
    from pirlhfi.sim.scenario_run import upset_tick
    from pirlhfi.verify.pil_isr import lockstep_arm, scenario_inputs

    out = {}
    for sset in (scenarios.start(pars, ctrl), scenarios.speed_range(pars, ctrl)):
        for sc in sset.scenarios:
            cfg, ins = scenario_inputs(pars, ctrl, sc, sset.duration, seed)
            up = None if sc.upset is None else (upset_tick(pars, sc), sc.upset[1])
            out[sc.name] = lockstep_arm(cfg, ins, Path(build_dir or "build/pil"), upset=up)
    return out


def run(args: argparse.Namespace) -> int:
    """Evaluate every preset, write the report; print the Markdown."""
    from dataclasses import asdict
    from pathlib import Path

    from pirlhfi import config
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.train import startup_eval, startup_report

    names = args.preset or list(DEFAULT_PRESETS)
    out = Path(args.out)
    results, meta, sil, pil = {}, {"seed": args.seed, "presets": {}}, {}, {}
    mod = None
    if args.sil:
        from pirlhfi.verify.c_controller import build_ctrl

        mod = build_ctrl(args.build_dir)
    for name in names:
        # a plant preset's name means that plant with the default (drive) controller, also
        # where a pipeline preset of the same name (saturated) pins the paper's setup
        cfg = (
            config.load("table1", {"pipeline": {"plant": name}})
            if name in plants()
            else (config.load(name))
        )
        pars = plant(cfg.pars, args.d_saturation)
        results[name] = startup_eval.evaluate(
            pars, cfg.ctrl, args.seed, progress=not args.no_progress
        )
        meta["presets"][name] = {"plant": asdict(pars), "ctrl": asdict(cfg.ctrl)}
        if mod is not None:
            sil[name] = sil_check(mod, pars, cfg.ctrl, args.seed)
        if args.pil:
            pil[name] = pil_check(pars, cfg.ctrl, args.seed, args.build_dir)
    ds = args.d_saturation
    meta["what"] = "plant presets as named" + (
        "" if ds == "off" else f", with d-axis saturation L_ratio {ds} where they have none"
    )
    files = startup_report.write(out, results, meta)
    write_result_json(out / "results.json", {"meta": meta, **results}, "training", indent=1)
    bad = 0
    if mod is not None:
        bad = sum(m is not None for p in sil.values() for m in p.values())
        n = sum(len(p) for p in sil.values())
        summary = {"scenarios": n, "mismatches": bad, "per_preset": sil}
        write_result_json(out / "sil.json", summary, "firmware", indent=1)
        files.append("sil.json")
        print(f"SIL lock-step: {n - bad}/{n} scenarios identical every tick")
    if args.pil:
        n = sum(len(p) for p in pil.values())
        bad_pil = sum(r["mismatches"] > 0 for p in pil.values() for r in p.values())
        ticks = sum(r["ticks"] for p in pil.values() for r in p.values())
        summary = {"scenarios": n, "ticks": ticks, "mismatching_scenarios": bad_pil}
        write_result_json(out / "pil.json", {**summary, "per_preset": pil}, "firmware", indent=1)
        files.append("pil.json")
        print(f"PIL (emulated Cortex-M4): {n - bad_pil}/{n} scenarios, {ticks} ticks identical")
        bad += bad_pil
    print((out / "startup.md").read_text(encoding="utf-8"))
    print("wrote " + ", ".join([*files, "results.json"]) + f" in {out}")
    return 1 if bad else 0
