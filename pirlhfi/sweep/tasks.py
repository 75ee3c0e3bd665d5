"""The tasks of a sweep, plain functions of picklable arguments run in a Ray worker or
in-process: one run (training resumed from its checkpoint, export, evaluation) or one preset's
baselines (the fixed, heuristic and VESC-style evaluation, the headroom). A task writes its
``run.json`` last: status ``ok`` or ``failed`` (with the error); it never raises but on an
interrupt, so a failed task is counted and reported, never fatal to the sweep.
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from pirlhfi.sim.atomic import write_text_atomic
from pirlhfi.sim.provenance import set_command, write_result_json
from pirlhfi.sweep.layout import read_json
from pirlhfi.sweep.spec import SweepSpec

__all__ = ["baseline_task", "run_task", "write_record"]


def _train_summary(r: dict) -> dict:
    keep = ("episodes", "env_steps", "updates", "converged_at_episode", "converged_wall_s")
    keep += ("final_reward_mean", "stopped_on_plateau", "best_validation", "wall_s")
    keep += ("schedule_beaten_wall_s",)
    return {k: r.get(k) for k in keep}


def _export_summary(export: Path, cfg, isr: bool) -> dict:
    """What a run deploys, from its export's manifest: the hidden sizes; the sizing's cycles,
    µs and closed-loop J against its teacher's (a sized export); the proven C-vs-float bound
    (V) against the largest error measured (box samples and worst-case search); with ``isr``
    (a sized export, arm-none-eabi-gcc installed), the whole ISR with the actor on the emulated
    Cortex-M4 at the sizing's build and clock (export/latency.py isr_with_actor, written to
    isr.json)."""
    import shutil

    from pirlhfi.export.export_run import bound_over_measured, measured_max
    from pirlhfi.export.latency import isr_with_actor
    from pirlhfi.export.sizing import chosen_and_teacher

    man = read_json(export / "manifest.json")
    f = man["fixed_vs_float"]
    out: dict[str, Any] = {
        "hidden": [ly["n_out"] for ly in man["layers"][:-1]],
        "bound_exact_V": f["bound_exact_V"],
        "measured_max_V": measured_max(man),
        "bound_over_measured": bound_over_measured(man),
    }
    sz = man.get("sizing")
    if sz:
        chosen, teacher = chosen_and_teacher(sz["table"])
        out |= {"cycles": chosen["cycles"][sz["band"]], "us": chosen["us"]}
        out |= {"budget_us": sz["budget_us"], "clock_mhz": sz["clock_mhz"]}
        out |= {"sizing_J": chosen.get("mean_cost_J"), "teacher_J": teacher.get("mean_cost_J")}
    if not isr:
        return out
    if not sz:
        return out | {"isr": {"skipped": "the export is not sized (no build or clock to run)"}}
    if shutil.which("arm-none-eabi-gcc") is None:
        return out | {"isr": {"skipped": "arm-none-eabi-gcc not installed"}}
    m = read_json(export / "isr.json")
    if m is None:
        m = isr_with_actor(
            export, cfg.pars, cfg.ctrl, sz["variant"], sz["clock_mhz"], sz["band"],
            export.parent / "build_isr", progress=False,
        )  # fmt: skip
        write_result_json(export / "isr.json", m, "latency", indent=1)
    keep = ("worst_cycles", "budget_cycles", "share_of_period", "fits", "bit_exact", "scenario")
    return out | {"isr": {k: m[k] for k in keep}}


def _run_body(spec: SweepSpec, preset: str, variant: str, algo: str, seed: int, out: Path):
    from pirlhfi.export.policies import make_policy
    from pirlhfi.pipeline import export_trained
    from pirlhfi.train import checkpoint, ddpg
    from pirlhfi.train.suite import run_suite

    cfg = spec.config(preset, variant)
    train = read_json(out / "result.json")
    if train is None:
        train = ddpg.train(
            cfg.ddpg(algo, seed), lambda n: cfg.make_env(algo, n), out,
            resume=checkpoint.exists(out / "checkpoint"), progress=False,
            env_meta=cfg.env_meta(algo), validate=cfg.validator(algo),
        )  # fmt: skip
    specs = {"actor": f"actor:{out}"}
    if spec.evaluate.embedded:
        if not (out / "export" / "manifest.json").is_file():
            export_trained(cfg, out, out / "export", out / "calib_states.npy", seed)
        specs["embedded"] = f"embedded:{out / 'export'}"
    raw = read_json(out / "eval" / "results.json")
    if raw is None:
        e = spec.evaluate
        policies = [make_policy(s, cfg.ctrl) for s in specs.values()]
        meta = {"preset": spec.label(preset), "variant": variant, "specs": list(specs.values())}
        raw = run_suite(
            policies, cfg.pars, quick=e.quick, seeds=list(range(e.seeds)), out=out / "eval",
            ctrl=cfg.ctrl, meta=meta, progress=False, rp=cfg.env.reward,
        )  # fmt: skip
    names = raw["meta"]["policies"]
    body = {
        "train": _train_summary(train),
        "eval": {kind: raw["summary"][name] for kind, name in zip(specs, names, strict=True)},
        "policies": dict(zip(specs, names, strict=True)),
    }
    if spec.evaluate.embedded:
        body["export"] = _export_summary(out / "export", cfg, spec.evaluate.isr)
    return body


def _baselines_body(spec: SweepSpec, preset: str, out: Path) -> dict:
    from pirlhfi.export.policies import make_policy
    from pirlhfi.train import headroom
    from pirlhfi.train.suite import run_suite

    cfg = spec.config(preset, None)
    e = spec.evaluate
    specs = [f"fixed:{v:g}" for v in e.fixed] + ["heuristic", "vesc"]
    raw = read_json(out / "eval" / "results.json")
    if raw is None:
        raw = run_suite(
            [make_policy(s, cfg.ctrl) for s in specs], cfg.pars, quick=e.quick,
            seeds=list(range(e.seeds)), out=out / "eval", ctrl=cfg.ctrl,
            meta={"preset": spec.label(preset), "specs": specs}, progress=False,
            rp=cfg.env.reward,
        )  # fmt: skip
    body: dict[str, Any] = {"eval": raw["summary"], "specs": specs}
    if e.headroom:
        hr = read_json(out / "headroom.json")
        if hr is None:
            lo, hi = cfg.ctrl.vh_min, cfg.ctrl.vh_max
            # the points over the range plus the fixed baselines (checked to lie inside it), so
            # the headroom table and the baselines share those constants
            grid = np.unique(np.round([*np.linspace(lo, hi, e.headroom_points), *e.fixed], 6))
            opts = headroom.HeadroomOptions(
                grid=tuple(float(v) for v in grid), seeds=tuple(range(e.seeds)),
                select_seeds=tuple(range(e.seeds, 2 * e.seeds)),
                quick=e.quick, fit_episodes=e.headroom_fit_episodes,
                fit_maxfev=e.headroom_fit_evals,
            )  # fmt: skip
            hr = headroom.headroom(cfg.pars, cfg.ctrl, cfg.env, opts, False)
            hr["preset"] = spec.label(preset)
            title = f"preset {spec.label(preset)}"
            write_text_atomic(out / "headroom.md", headroom.markdown(hr, title))
            headroom.figure(hr, out / "fig_headroom.png", title)
            write_result_json(out / "headroom.json", hr, "training", indent=1)
        keep = ("best_constant_V", "best_constant_J", "oracle_J", "headroom", "laws_J")
        keep += ("window_oracle_J", "window_headroom")
        body["headroom"] = {k: hr[k] for k in (*keep, "fixed_2V_J")}
    return body


def _task(kind: str, spec: SweepSpec, key: tuple, folder: str, argv: list[str]) -> dict:
    """One task; never raises (but on an interrupt): its outcome is run.json. argv: the sweep's
    command line, recorded in the task's result files (a Ray worker has its own)."""
    set_command(argv)
    t0 = time.perf_counter()
    out = Path(folder)
    rec: dict[str, Any] = {"kind": kind, "key": list(key)}
    try:
        out.mkdir(parents=True, exist_ok=True)
        if kind == "run":
            body = _run_body(spec, *key, out)
        else:
            body = _baselines_body(spec, *key, out)
        rec |= {"status": "ok", **body}
    except Exception as e:
        rec |= {"status": "failed", "error": f"{type(e).__name__}: {e}"}
        rec["traceback"] = traceback.format_exc()
    rec["wall_s"] = time.perf_counter() - t0
    return write_record(out, rec)


def write_record(out: Path, rec: dict) -> dict:
    """Write a task's record as out/run.json; when it cannot be written, the record says so
    (failed)."""
    try:
        write_result_json(out / "run.json", rec, "pipeline", indent=1)
    except OSError as e:
        rec = {**rec, "status": "failed", "error": f"run.json not written: {e}"}
    return rec


def run_task(
    spec: SweepSpec, preset: str, variant: str, algo: str, seed: int, folder: str, argv: list[str]
):
    """One run: training (resumed from its checkpoint), export, evaluation; writes run.json."""
    return _task("run", spec, (preset, variant, algo, seed), folder, argv)


def baseline_task(spec: SweepSpec, preset: str, folder: str, argv: list[str]) -> dict:
    """One preset's baselines: the fixed, heuristic and VESC-style evaluation, the headroom."""
    return _task("baselines", spec, (preset,), folder, argv)
