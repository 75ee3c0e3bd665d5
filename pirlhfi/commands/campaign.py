"""`pirlhfi campaign [--preset P ...] -n N --out DIR`: a seeded random fault campaign.

N random cases per preset (train/campaign_gen.py: speed knots inside and outside the handover
band with reversals, 1-3 load steps of either sign up to 0.8 T_n, a random start angle, the
controller's model errors R_s ±30 %, L_d and L_q ±20 %, ψ_f ±10 %, noise ×1-3, a DC-link sag
to 85 %; ``--without model,noise,sag`` draws the same cases without some of these, an
ablation) run as vectors of motors with the golden controller of each drive preset (a plant
preset: that plant with the default drive controller, start-up, lock recovery, handover on;
the d-axis saturation of --d-saturation added as `pirlhfi startup` does) and its fault
supervisor on (``--no-fault``: off; ``--ctrl NAME=VALUE``: a CtrlPars field set on every
preset's controller, the same cases with another tuning, e.g. speed_gain_emf=2); scored per
case (train/campaign.py) and reported in DIR: campaign.json (every case's row, stamped),
summary.md / summary.csv, fig_campaign.png and worst.md (the 20 worst, each with the command that replays it: ``--replay PRESET:INDEX``
re-runs that case as the campaign in DIR ran it and writes DIR/replay/PRESET_INDEX/: the trace
files of `pirlhfi simulate` and fig.png). Resumable: DIR/chunks/ holds each finished chunk of
64 cases, a rerun skips them; a DIR made with other arguments is refused.

``--sil K``: the chunks holding the K worst cases run again with the C controller in lock-step
with the golden one on the host (every motor of those chunks, every tick: DIR/sil.json);
``--pil K``: the K worst cases' controller inputs (recorded from the golden run of their chunk)
through fw_ctrl_step on the emulated Cortex-M4, compared with the golden model after every tick
(DIR/pil.json). Exit 1 on a mismatch. No Ray: one chunk is a few seconds on one core.
"""

from __future__ import annotations

import argparse

DEFAULT_PRESETS = ("table1", "lowR", "saturated", "ipm48", "hub48")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `pirlhfi campaign`."""
    parser.add_argument("--preset", action="append", default=None,
                        help="preset name or TOML file (repeatable; default: "
                        + ", ".join(DEFAULT_PRESETS) + ")")  # fmt: skip
    parser.add_argument("-n", type=int, default=100, help="cases per preset (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument("--no-fault", action="store_true", help="fault supervisor off")
    parser.add_argument("--without", default="", metavar="SOURCES",
                        help="the same cases without some error sources: a comma list of "
                        "model, noise, sag (an ablation)")  # fmt: skip
    parser.add_argument("--ctrl", action="append", default=[], metavar="NAME=VALUE",
                        help="a controller tuning field (CtrlPars) for every preset, e.g. "
                        "speed_gain_emf=2 (repeatable): the same cases with another tuning")  # fmt: skip
    parser.add_argument("--d-saturation", default="0.75",
                        help="L_ratio of the d-axis saturation added to a plant without one, "
                        "or 'off' (default 0.75, as pirlhfi startup)")  # fmt: skip
    parser.add_argument("--sil", type=int, default=0, metavar="K",
                        help="the K worst cases' chunks in C lock-step on the host")  # fmt: skip
    parser.add_argument("--pil", type=int, default=0, metavar="K",
                        help="the K worst cases on the emulated Cortex-M4")  # fmt: skip
    parser.add_argument("--replay", default=None, metavar="PRESET:INDEX",
                        help="re-run one case of the campaign in --out; write its trace")  # fmt: skip
    parser.add_argument("--build-dir", default=None, help="cache folder of the C builds")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def ctrl_overrides(items: list[str]) -> dict:
    """--ctrl NAME=VALUE items as {name: value}, each value parsed as the type of the field's
    default (true/false, an integer, a number or a string); an unknown name or a value of
    another type is a ParameterError."""
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.errors import ParameterError

    base = CtrlPars()
    out: dict = {}
    for item in items:
        name, eq, text = item.partition("=")
        if not eq or not hasattr(base, name):
            raise ParameterError(f"campaign --ctrl: NAME=VALUE with NAME a CtrlPars field, got "
                                 f"{item!r}")  # fmt: skip
        kind = type(getattr(base, name))
        try:
            if kind is bool:
                if text not in ("true", "false"):
                    raise ValueError(text)
                out[name] = text == "true"
            else:
                out[name] = kind(text)
        except ValueError:
            raise ParameterError(f"campaign --ctrl {name}: needs a {kind.__name__}, got "
                                 f"{text!r}") from None  # fmt: skip
    return out


def drives(names: list[str], fault: bool, d_saturation: str, ctrl: dict | None = None) -> dict:
    """{preset: (plant pars, controller tuning)} as the module docstring says; ctrl: tuning
    fields set on every preset's controller (ctrl_overrides)."""
    from dataclasses import replace

    from pirlhfi import config
    from pirlhfi.commands.startup import plant, plants

    out = {}
    for name in names:
        cfg = (
            config.load("table1", {"pipeline": {"plant": name}})
            if name in plants()
            else config.load(name)
        )
        out[name] = (plant(cfg.pars, d_saturation), replace(cfg.ctrl, fault=fault, **(ctrl or {})))
    return out


def _replay(args: argparse.Namespace) -> int:
    """--replay: one case of the campaign in --out, its files in out/replay/."""
    import json
    from dataclasses import asdict
    from pathlib import Path

    from pirlhfi.sim import trace
    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.train import campaign, campaign_report
    from pirlhfi.train.campaign_gen import DURATION_S

    out = Path(args.out)
    path = out / "args.json"
    if not path.is_file():
        raise ParameterError(f"campaign --replay: {path} not found (run the campaign first)")
    a = json.loads(path.read_text(encoding="utf-8"))["args"]
    preset, _, idx = args.replay.rpartition(":")
    if preset not in a["presets"] or not idx.isdigit():
        raise ParameterError(
            f"campaign --replay: PRESET:INDEX with PRESET one of {a['presets']}, got "
            f"{args.replay!r}"
        )
    pars, cp = drives([preset], a["fault"], a["d_saturation"], a.get("ctrl"))[preset]
    index = int(idx)
    without = tuple(a["without"])
    tr = campaign.replay(pars, cp, preset, a["n"], index, a["seed"], without)
    k, j = divmod(index, campaign.CHUNK)
    c = campaign.chunk_cases(pars, cp, preset, a["n"], k, without)[j]
    row = campaign.case_row(tr, c, pars.timing.T_s)
    folder = out / "replay" / f"{preset}_{index}"
    meta = {"pars": pars, "seed": a["seed"], "duration_s": DURATION_S, "case": row}
    meta |= {"controller": asdict(cp), "campaign_args": a}
    trace.write_run(folder, tr, meta, pars, 0.0, kind="training")
    campaign_report.replay_figure(tr, row, pars.motor.n_p, folder / "fig.png")
    print(json.dumps(row, indent=1))
    print(f"wrote {folder}")
    return 0


def _by_chunk(rows: list[dict]) -> dict[tuple[str, int], list[int]]:
    """{(preset, chunk): [indices]} of rows."""
    from pirlhfi.train.campaign import CHUNK

    out: dict[tuple[str, int], list[int]] = {}
    for r in rows:
        out.setdefault((r["preset"], r["index"] // CHUNK), []).append(r["index"])
    return out


def sil_check(mod, dr: dict, worst: list[dict], n: int, seed: int, without: tuple) -> dict:
    """The chunks of the worst rows in C lock-step: {"chunks": [...], "verdict": {"P:I":
    text} for every case of those chunks}."""
    from pirlhfi.train import campaign
    from pirlhfi.train.campaign_gen import DURATION_S
    from pirlhfi.verify import sil

    chunks, verdict = [], {}
    for (preset, k), idx in _by_chunk(worst).items():
        pars, cp = dr[preset]
        cases = campaign.chunk_cases(pars, cp, preset, n, k, without)
        cfgs = campaign.cfgs(pars, cp, cases)
        mm, ticks = sil.run_vector(mod, pars, cfgs, [c.scenario for c in cases], DURATION_S, seed)
        text = f"identical on all {ticks} ticks" if mm is None else f"mismatch at {mm}"
        chunks.append({"preset": preset, "chunk": k, "motors": len(cases), "ticks": ticks,
                       "mismatch": None if mm is None else mm._asdict(), "worst": idx})  # fmt: skip
        for c in cases:
            verdict[f"{preset}:{c.index}"] = text
    return {"chunks": chunks, "verdict": verdict}


def pil_check(dr: dict, worst: list[dict], n: int, seed: int, without: tuple, build_dir) -> dict:
    """The worst rows' recorded inputs on the emulated Cortex-M4: {"P:I": lockstep_arm
    result}."""
    from pathlib import Path

    from pirlhfi.train import campaign
    from pirlhfi.train.campaign_gen import DURATION_S
    from pirlhfi.verify.pil_isr import lockstep_arm, motors_inputs

    out = {}
    for (preset, k), idx in _by_chunk(worst).items():
        pars, cp = dr[preset]
        cases = campaign.chunk_cases(pars, cp, preset, n, k, without)
        cfgs = campaign.cfgs(pars, cp, cases)
        motors = [i % campaign.CHUNK for i in idx]
        ins = motors_inputs(pars, cfgs, [c.scenario for c in cases], DURATION_S, seed, motors)
        for j, (i, m) in enumerate(zip(idx, motors, strict=True)):
            res = lockstep_arm(cfgs[m : m + 1], ins[:, j], Path(build_dir or "build/pil"))
            out[f"{preset}:{i}"] = res
    return out


def run(args: argparse.Namespace) -> int:
    """The campaign (or --replay), its report; print summary.md."""
    import time
    from dataclasses import asdict
    from pathlib import Path

    from pirlhfi.sim.errors import ParameterError
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.train import campaign, campaign_report
    from pirlhfi.train.campaign_gen import ABLATIONS

    if args.replay is not None:
        return _replay(args)
    for name in ("sil", "pil"):
        if getattr(args, name) < 0:
            raise ParameterError(f"campaign --{name}: K must be >= 0")
    names = args.preset or list(DEFAULT_PRESETS)
    out = Path(args.out)
    fault = not args.no_fault
    ctrl = ctrl_overrides(args.ctrl)
    dr = drives(names, fault, args.d_saturation, ctrl)
    without = tuple(w for w in args.without.split(",") if w)
    if not set(without) <= set(ABLATIONS):
        raise ParameterError(f"campaign --without: a comma list of {', '.join(ABLATIONS)}, "
                             f"got {args.without!r}")  # fmt: skip
    key = {"presets": names, "n": args.n, "seed": args.seed, "fault": fault}
    key["without"] = list(without)
    key |= {"d_saturation": args.d_saturation, "chunk": campaign.CHUNK}
    if ctrl:  # (absent without --ctrl: the arguments of a campaign made before the option)
        key["ctrl"] = ctrl
    t0 = time.perf_counter()
    rows = campaign.run(out, dr, args.n, args.seed, key, not args.no_progress, without)
    wall = time.perf_counter() - t0
    ds = args.d_saturation
    meta = {**key, "wall_s_this_run": wall}
    meta["what"] = "plant presets as named" + (
        "" if ds == "off" else f", with d-axis saturation L_ratio {ds} where they have none"
    )
    if without:
        meta["what"] += "; the cases drawn without " + ", ".join(without) + " errors"
    if ctrl:
        meta["what"] += "; controller tuning " + ", ".join(f"{k} = {v}" for k, v in ctrl.items())
    meta["drives"] = {p: {"plant": asdict(pa), "ctrl": asdict(cp)} for p, (pa, cp) in dr.items()}
    every = [r for rs in rows.values() for r in rs]
    bad = 0
    sil = None
    files = []
    if args.sil:
        from pirlhfi.verify.c_controller import build_ctrl

        res = sil_check(build_ctrl(args.build_dir), dr, campaign_report.worst(every, args.sil),
                        args.n, args.seed, without)  # fmt: skip
        sil = res["verdict"]
        n_bad = sum(c["mismatch"] is not None for c in res["chunks"])
        bad += n_bad
        write_result_json(out / "sil.json", {"k": args.sil, **res}, "firmware", indent=1)
        files.append("sil.json")
        motors = sum(c["motors"] for c in res["chunks"])
        print(f"SIL lock-step: {len(res['chunks']) - n_bad}/{len(res['chunks'])} chunks "
              f"({motors} cases, the {args.sil} worst among them) identical every tick")  # fmt: skip
    if args.pil:
        pil = pil_check(dr, campaign_report.worst(every, args.pil), args.n, args.seed, without,
                        args.build_dir)  # fmt: skip
        n_bad = sum(r["mismatches"] > 0 for r in pil.values())
        ticks = sum(r["ticks"] for r in pil.values())
        bad += n_bad
        summary = {"k": args.pil, "cases": len(pil), "ticks": ticks, "mismatching": n_bad}
        write_result_json(out / "pil.json", {**summary, "per_case": pil}, "firmware", indent=1)
        files.append("pil.json")
        print(f"PIL (emulated Cortex-M4): {len(pil) - n_bad}/{len(pil)} cases, {ticks} ticks "
              "identical")  # fmt: skip
    files += campaign_report.write(out, rows, meta, sil)
    body = {"meta": meta, "summary": campaign_report.summary(rows), "cases": every}
    write_result_json(out / "campaign.json", body, "training", indent=1)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print("wrote " + ", ".join([*files, "campaign.json"]) + f" in {out}")
    return 1 if bad else 0
