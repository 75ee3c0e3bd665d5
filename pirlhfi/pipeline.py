"""The main job: train -> export -> evaluate -> SIL -> latency budget -> firmware bundle ->
report (``STAGES``), in one folder.

Each stage writes into its own sub-folder of OUT and finishes by writing ``done.json`` there
(atomically, last): a rerun reuses every stage whose ``done.json`` exists and was made with the
same configuration, and redoes the rest (``force`` redoes everything). A killed training run is
resumed from its checkpoint.

The check stages (export: the C-vs-float bound on the sampled input box; sil: lock-step C vs
golden; latency: emulated Cortex-M4 vs host and golden, the ISR tick within its period, the
actor within ``pipeline.budget_us`` when one is asked for) list what failed in their summary's
``failures``. A stage with failures writes ``failed.json`` instead of ``done.json``: it is
reported (log, report.md, ``failures``) and redone on the next run, never reused as done.

OUT/config.toml            the effective configuration
OUT/train/<algo>_s<seed>/  one DDPG run each (pirlhfi train's folder layout)
OUT/export/<algo>_s<seed>/ every trained actor exported: actor.onnx, the generated C,
                           manifest.json (pirlhfi export), calibrated on its own states
OUT/evaluate/              Table 2 (Markdown + CSV), per-scenario CSV, figures, results.json:
                           the baselines, every exported integer actor (as deployed) and its
                           float actor beside it
OUT/sil/                   the first PIRL run's export in the loop: lock-step
                           against the golden model, closed-loop metrics, host latency (sil.json)
OUT/latency/               Cortex-M4 cycles of the actor and the ISR tick vs the budget, the
                           whole ISR with the deployed actor vs the control period
                           (latency.json, latency.md); skipped, and said so, without
                           arm-none-eabi-gcc
OUT/firmware/bundle/       the first PIRL run's export as the firmware folder for a DSP
                           project (verify/bundle.py; its README quotes the latency cycles)
OUT/report.md              everything above in one page
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from pirlhfi import config as config_mod
from pirlhfi.sim.atomic import write_atomic, write_bytes_atomic, write_text_atomic
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.provenance import write_result_json

STAGES: tuple[str, ...] = ("train", "export", "evaluate", "sil", "latency", "firmware", "report")


def _log(msg: str) -> None:
    print(f"[pipeline] {msg}", flush=True)


def _done(folder: Path, cfg_hash: str) -> dict | None:
    """The stage's done.json if it was made with this configuration, else None."""
    marker = folder / "done.json"
    if not marker.is_file():
        return None
    try:
        done = json.loads(marker.read_text(encoding="utf-8"))
    except ValueError:
        return None
    return done if done.get("config") == cfg_hash else None


def _finish(folder: Path, cfg_hash: str, summary: dict) -> dict:
    """Write done.json (no failures) or failed.json (the stage's ``failures``), removing the
    other one; returns what was written."""
    done = {"config": cfg_hash, **summary}
    name, other = (
        ("failed.json", "done.json") if summary.get("failures") else ("done.json", "failed.json")
    )
    (folder / other).unlink(missing_ok=True)
    return write_result_json(folder / name, done, "pipeline", indent=1)


def failures(done: dict[str, dict]) -> list[str]:
    """Every failed check of a pipeline result (``run``'s return), as ``stage: what``."""
    return [f"{stage}: {f}" for stage, d in done.items() for f in d.get("failures", [])]


def run_names(cfg: config_mod.RunConfig) -> list[tuple[str, int]]:
    """The (algo, seed) pairs the train stage runs."""
    return [(a, s) for a in cfg.pipeline.algos for s in cfg.pipeline.seeds]


def _train_one(cfg: config_mod.RunConfig, algo: str, seed: int, out: str) -> dict:
    """One training run (in a worker process); resumes a killed run from its checkpoint."""
    from pirlhfi.train import checkpoint, ddpg

    resume = checkpoint.exists(Path(out) / "checkpoint")
    return ddpg.train(
        cfg.ddpg(algo, seed), lambda n: cfg.make_env(algo, n), out, resume=resume,
        progress=False, env_meta=cfg.env_meta(algo), validate=cfg.validator(algo),
    )  # fmt: skip


def _log_rows(path: Path) -> int:
    try:
        with open(path, encoding="utf-8") as f:
            return max(sum(1 for _ in f) - 1, 0)
    except FileNotFoundError:
        return 0


def stage_train(cfg: config_mod.RunConfig, out: Path, progress: bool) -> dict:
    """Every (algo, seed) run, in parallel worker processes; progress from their CSV logs."""
    from tqdm import tqdm

    runs = run_names(cfg)
    folders = {(a, s): out / f"{a}_s{s}" for a, s in runs}
    todo = [(a, s) for a, s in runs if not (folders[(a, s)] / "result.json").is_file()]
    per_run = cfg.train.episodes
    results: dict[str, dict] = {}
    if todo:
        workers = min(cfg.pipeline.workers, len(todo))
        total = per_run * len(runs)
        with (
            ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool,
            tqdm(total=total, desc="train", unit="ep", disable=not progress) as bar,
        ):
            futures = {
                pool.submit(_train_one, cfg, a, s, str(folders[(a, s)])): (a, s) for a, s in todo
            }
            while True:
                finished = sum(f.done() for f in futures)
                bar.n = sum(_log_rows(f / "train_log.csv") for f in folders.values())
                bar.refresh()
                if finished == len(futures):
                    break
                time.sleep(1.0)
            for f in futures:
                f.result()  # re-raise a worker's error here
    for a, s in runs:
        results[f"{a}_s{s}"] = json.loads((folders[(a, s)] / "result.json").read_text())
    return {"runs": results}


def primary_run(cfg: config_mod.RunConfig) -> str:
    """The run whose export goes through SIL and the latency budget: the first PIRL run (else
    the first run)."""
    algo, seed = next(((a, s) for a, s in run_names(cfg) if a == "pirl"), run_names(cfg)[0])
    return f"{algo}_s{seed}"


def export_trained(
    cfg: config_mod.RunConfig,
    run_dir: Path,
    out_dir: Path,
    calib: Path,
    seed: int,
    progress: bool = False,
) -> tuple[dict, int]:
    """A trained run's actor -> ONNX + C in out_dir, calibrated on states it meets in the
    training env (cfg.pipeline.calib_episodes of its own episodes, seed 1000 + seed, saved to
    calib, which must lie outside out_dir: the export replaces that folder whole). With
    cfg.pipeline.budget_us, the exported actor is the trained one when it fits the budget at
    cfg.pipeline.clock_mhz, else a student distilled on those states that fits
    (export/sizing.py export_sized; its contract is the teacher's). Returns the manifest and the number of calibration states."""  # fmt: skip
    from pirlhfi.export import export_run, sizing
    from pirlhfi.train.actor_io import load_actor
    from pirlhfi.train.calibration import record_states, rollout

    actor, _ = load_actor(run_dir)
    states = record_states(
        actor, cfg.make_env("rl", 16), cfg.pipeline.calib_episodes, cfg.env.n_steps, 1000 + seed
    )

    def save(p: Path) -> None:
        with open(p, "wb") as f:
            np.save(f, states, allow_pickle=False)

    write_atomic(calib, save)
    p = cfg.pipeline
    if p.budget_us is not None:
        roll = rollout(lambda: cfg.make_env("rl", 16), p.calib_episodes, cfg.env.n_steps,
                       2000 + seed)  # fmt: skip
        man = sizing.export_sized(
            run_dir, out_dir, states, p.budget_us, p.clock_mhz, pars=cfg.pars, preset=p.plant,
            ctrl=cfg.ctrl, rollout=roll, dagger_rounds=sizing.DAGGER_ROUNDS, progress=progress,
        )  # fmt: skip
        return man, states.shape[0]
    return export_run.export(run_dir, out_dir, calib=calib, progress=progress), states.shape[0]


def stage_export(cfg: config_mod.RunConfig, out: Path, train_dir: Path, progress: bool) -> dict:
    """Every trained actor -> ONNX + C in OUT/export/<run>/ (export_trained); a failure for
    every export whose box samples or searched inputs exceed its stated bound."""
    from pirlhfi.export.export_run import bound_failure

    result = {}
    for algo, seed in run_names(cfg):
        name = f"{algo}_s{seed}"
        run_dir = train_dir / name
        calib = out / f"{name}_calib_states.npy"
        man, n = export_trained(cfg, run_dir, out / name, calib, seed, progress)
        result[name] = {"source": str(run_dir), "calib_states": int(n), "manifest": man}
    bad = [f"{k}: {why}" for k, r in result.items() if (why := bound_failure(r["manifest"]))]
    return {"runs": result, "primary": primary_run(cfg), "failures": bad}


def stage_evaluate(cfg: config_mod.RunConfig, out: Path, root: Path, progress: bool) -> dict:
    """The baselines and every trained actor as deployed (the exported integer actor inside the
    controller, ``embedded:``) and as trained (the float actor, ``actor:``) on the evaluation
    scenarios (Table 2)."""
    from pirlhfi.export.policies import make_policy
    from pirlhfi.train.suite import run_suite

    specs = ["fixed", "heuristic", "vesc"]
    for a, s in run_names(cfg):
        specs += [
            f"embedded:{root / 'export' / f'{a}_s{s}'}",
            f"actor:{root / 'train' / f'{a}_s{s}'}",
        ]
    raw = run_suite(
        [make_policy(s, cfg.ctrl) for s in specs],
        cfg.pars,
        quick=cfg.pipeline.eval_quick,
        seeds=list(range(cfg.pipeline.eval_seeds)),
        out=out,
        ctrl=cfg.ctrl,
        meta={"preset": cfg.pipeline.plant, "specs": specs},
        progress=progress,
    )
    return {"summary": raw["summary"], "policies": specs}


def stage_sil(cfg: config_mod.RunConfig, out: Path, root: Path, progress: bool) -> dict:
    """The C firmware with the exported actor in the loop on the (quick) scenarios, lock-step
    against the golden model (verify/sil.py)."""
    from pirlhfi.sim import scenarios
    from pirlhfi.verify import sil
    from pirlhfi.verify.c_controller import build_ctrl, load_export

    actor = load_export(root / "export" / primary_run(cfg))
    sset = scenarios.select(cfg.pars, ["quick" if cfg.pipeline.sil_quick else "all"], cfg.ctrl)
    cp = actor.ctrl(cfg.ctrl)
    summary = sil.run_scenarios(
        build_ctrl(actor=actor), cfg.pars, cp, list(sset.scenarios), sset.duration,
        sset.settle_s, out, actor=actor, meta={"preset": cfg.pipeline.plant},
        progress=progress,
    )  # fmt: skip
    mismatches = {k: v["mismatch"] for k, v in summary["scenarios"].items() if v["mismatch"]}
    bad = [f"lock-step mismatch C vs golden in scenario {k}: {_mismatch_text(m)}"
           for k, m in mismatches.items()]  # fmt: skip
    return {"bit_exact": not mismatches, "mismatches": mismatches, "sil": summary, "failures": bad}


def _mismatch_text(m: dict) -> str:
    return f"tick {m['tick']}, {m['field']} golden {m['golden']} != C {m['c']}"


def stage_latency(cfg: config_mod.RunConfig, out: Path, root: Path, progress: bool) -> dict:
    """Cycles of the exported actor and of the ISR tick on an emulated Cortex-M4 against the
    budget (export/latency.py), and the whole ISR with the deployed actor (its fastest exact
    build) over the first quick scenario against the control period: latency.json and
    latency.md."""
    from pirlhfi.export import latency

    if shutil.which("arm-none-eabi-gcc") is None:
        _log("latency: arm-none-eabi-gcc is not installed; the Cortex-M4 budget is skipped")
        return {"skipped": "arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi)"}
    p = cfg.pipeline
    budget = {} if p.budget_us is None else {"budget_us": p.budget_us}
    opts = latency.LatencyOptions(
        export=root / "export" / primary_run(cfg), clock_mhz=p.clock_mhz, **budget
    )
    result = latency.measure(opts, progress)
    actor = result["measurements"]["actor"]
    result["isr_actor"] = latency.isr_with_actor(
        opts.export, cfg.pars, cfg.ctrl, actor["best_variant"], p.clock_mhz, opts.band,
        opts.build_dir, progress,
    )  # fmt: skip
    md = (
        latency.markdown(result)
        + "\n"
        + latency.isr_with_actor_markdown(result["isr_actor"], p.clock_mhz)
    )
    write_result_json(out / "latency.json", result, "latency", sort_keys=True)
    write_text_atomic(out / "latency.md", md)
    bad = latency_failures(result, budget_asked=p.budget_us is not None)
    return {"pass": not bad, "budget_asked": p.budget_us is not None, "latency": result,
            "failures": bad}  # fmt: skip


def stage_firmware(cfg: config_mod.RunConfig, out: Path, root: Path, progress: bool) -> dict:
    """The export SIL and the latency budget used, as a firmware bundle (verify/bundle.py) in
    OUT/firmware/bundle/: the plant's cfg with the pipeline's tuning, the actor, the latency
    stage's cycles when it ran."""
    from pirlhfi.verify import bundle
    from pirlhfi.verify.c_controller import load_export

    actor = load_export(root / "export" / primary_run(cfg))
    lat = root / "latency" / "latency.json"
    meta = bundle.write(
        out / "bundle", cfg.pars, actor.ctrl(cfg.ctrl), cfg.pipeline.plant, actor,
        lat if lat.is_file() else None,
    )  # fmt: skip
    sizes = meta["object_sizes"]
    flash = (
        None
        if sizes is None
        else sum(v["flash"] for k, v in sizes.items() if k != bundle.PORT_OBJECT)
    )
    return {"files": len(meta["files_sha256"]), "library_flash_bytes": flash, "bundle": meta}


def latency_failures(result: dict, budget_asked: bool) -> list[str]:
    """What failed in a latency bench result: any measurement not bit-exact, the ISR tick or
    the whole ISR with the deployed actor (``isr_actor``, when measured) beyond the period, and
    (when a budget was asked for) the actor beyond it."""
    bad = []
    isr = result.get("isr_actor")
    for key, m in [*result["measurements"].items(), *([("isr_actor", isr)] if isr else [])]:
        if not m["bit_exact"]:
            bad.append(f"{m['label']}: emulated Cortex-M4 output differs from host C / golden")
        if (key != "actor" or budget_asked) and not m["fits"]:
            bad.append(
                f"{m['label']}: {m['worst_cycles']:,} cycles ({m['best_variant']}) exceed the "
                f"budget {m['budget_cycles']:,.0f} cycles ({m['budget_us']:g} µs)"
            )
    return bad


def deployed_section(done: dict, primary: str) -> list[str]:
    """The report's sized-actor summary (only when the export was sized to a budget): the
    deployed student's closed-loop J as the sizing measured it (the integer actor in the golden
    controller, on the sizing's scenarios) against its teacher's, or, when the trained actor
    fit the budget, that it was deployed as trained; then, on the evaluation above (its
    scenarios and noise seeds for every policy), the deployed actor's J against its float
    teacher's and the fixed 2 V baseline's; and the sizing table."""
    sizing = done["export"]["runs"][primary]["manifest"].get("sizing")
    if sizing is None:
        return []
    from pirlhfi.export.sizing import chosen_and_teacher

    rows = sizing["table"]
    chosen, teacher = chosen_and_teacher(rows)
    summary = done["evaluate"]["summary"]
    fixed = summary["fixed 2 V"]["mean_cost_J"][0]
    mine = {k: v["mean_cost_J"][0] for k, v in summary.items() if k.endswith(f"[{primary}]")}
    j_dep = next((v for k, v in mine.items() if k.startswith("embedded")), None)
    j_float = next((v for k, v in mine.items() if not k.startswith("embedded")), None)
    name = "-".join(map(str, chosen["hidden"]))
    j = chosen.get("mean_cost_J")
    lines = [f"### Deployed actor: {name}, sized for {sizing['budget_us']:g} µs at "
             f"{sizing['clock_mhz']:g} MHz", ""]  # fmt: skip
    if j_dep is None:
        in_eval = ""
    else:
        vs_float = (
            ""
            if j_float is None or chosen.get("as_trained")
            else f" against its float teacher's {j_float:.4f} ({j_dep / j_float - 1:+.2%}) and"
        )
        in_eval = (
            f" On the evaluation above (the same scenarios and noise seeds for every policy) "
            f"the deployed actor's J is {j_dep:.4f}{vs_float} against the fixed 2 V baseline's "
            f"{fixed:.4f} ({'below' if j_dep <= fixed else 'ABOVE'} it)."
        )
    if chosen.get("as_trained"):
        cost = "" if j is None else f"; closed-loop J {j:.4f} (J: {sizing['evaluation']})"
        lines += [
            f"The trained {name} actor fits the budget: deployed as trained, no students "
            f"distilled. {chosen['cycles']['central']:,} cycles {sizing['band']} "
            f"({chosen['us']:.1f} µs){cost}.{in_eval}",
            "",
        ]
    elif j is None:
        lines += [f"Chosen by cycles alone ({chosen['cycles']['central']:,} cycles): no cost "
                  f"was measured.{in_eval}", ""]  # fmt: skip
    else:
        ratio = j / teacher["mean_cost_J"]
        lines += [
            f"{name}: {chosen['cycles']['central']:,} cycles {sizing['band']} "
            f"({chosen['us']:.1f} µs); closed-loop J {j:.4f} against its "
            f"{'-'.join(map(str, teacher['hidden']))} teacher's "
            f"{teacher['mean_cost_J']:.4f} ({ratio - 1:+.2%}; tolerance {sizing['tol']:.0%}); "
            f"J: {sizing['evaluation']}.{in_eval}",
            "",
        ]
    what = "Sizing" if chosen.get("as_trained") else "Candidates"
    lines += [f"{what}: [sizing.md](export/{primary}/sizing.md).", ""]
    return lines


def export_section(export: dict) -> list[str]:
    """The report's export summary: per run the model hash, the proven C-vs-float bound over
    the declared input range against what the box samples and the worst-case search measured
    (export_run bound_over_measured), the stated bound against onnxruntime, the calibration states, the
    per-layer formats and a link to the manifest (never the manifest inlined)."""
    from pirlhfi.export.export_run import bound_over_measured

    lines = [
        "C vs float: the bound is proven for every int16 input inside the declared input range "
        "(affine arithmetic with branch and bound, export/affine.py; inputs outside are clamped "
        "into it by the firmware) and checked on its corners, uniform samples and the end "
        "points of a worst-case search (export/worst_case.py; integer reference = C vs "
        "onnxruntime).",
        "",
        "| run | model sha256 | input range | bound vs float (V) | box samples: max vs float "
        "(V) | searched: max vs float (V) | bound / max | box samples: max vs ONNX (V) (stated "
        "bound) | calibration: states, max (V) | ONNX vs torch max (V) | manifest |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in export["runs"].items():
        m = r["manifest"]
        f = m["fixed_vs_float"]
        box, cal, found = f["box_samples"], f["calibration"], f.get("worst_case_search")
        ratio = bound_over_measured(m)
        found_cell = "-"  # manifests written before the worst-case search have none
        if found is not None:
            found_cell = f"{found['n_inputs']:,}: {found['max_abs_error_V']:.2e}"
        lines.append(
            f"| {name} | `{m['model_sha256'][:16]}` | {m['input']['range_source']} "
            f"| {f['bound_exact_V']:.2e} | {box['n_inputs']:,}: {box['max_abs_error_V']:.2e} "
            f"| {found_cell} "
            f"| {'-' if ratio is None else f'{ratio:.1f} ×'} "
            f"| {box['max_abs_error_vs_onnx_V']:.2e} ({f['bound_V']:.2e}) "
            f"| {r['calib_states']:,}: {cal['max_abs_error_V']:.2e} "
            f"| {m['onnx']['max_abs_error_V']:.1e} | [manifest](export/{name}/manifest.json) |"
        )
    lines += ["", "| run | layer | sizes | input Q | weight Q | output Q | accumulator |"]
    lines += ["|---|---|---|---|---|---|---|"]
    for name, r in export["runs"].items():
        m = r["manifest"]
        for k, (ly, p) in enumerate(zip(m["layers"], m["overflow_proof"], strict=True)):
            wq = ly["weight_q"]
            w_txt = f"Q{min(wq)}" if min(wq) == max(wq) else f"Q{min(wq)}..Q{max(wq)}"
            lines.append(
                f"| {name} | {k + 1} | {ly['n_in']} -> {ly['n_out']} | Q{ly['input_q']} "
                f"| {w_txt} | Q{ly['output_q']} ({ly['activation']}) | int{p['acc_bits']} |"
            )
    return [*lines, ""]


def _report(cfg: config_mod.RunConfig, out: Path, done: dict[str, dict], load: float) -> str:
    lines = ["# pirlhfi pipeline report", ""]
    lines += [f"Configuration: `config.toml` (plant preset `{cfg.pipeline.plant}`).", ""]
    walls = ", ".join(f"{k} {d['wall_s']:.0f}" for k, d in done.items())
    lines += [
        f"Wall time per stage (s; a reused stage shows the run that made it): {walls}; 1-min "
        f"load average {load:.1f} at the start of this run ({os.cpu_count()} cores).",
        "",
    ]
    lines += ["## Checks", ""]
    bad = failures(done)
    lines += [f"- FAILED {f}" for f in bad] or ["- every check passed"]
    budget = cfg.pipeline.budget_us
    lines += [
        "",
        "Checked: export (C vs float on the sampled input box within the stated bound), SIL "
        "(lock-step C vs golden), latency (emulated Cortex-M4 vs host C and golden, ISR tick "
        "within the control period"
        + (f", actor within {budget:g} µs)." if budget else "; no actor budget asked for)."),
        "",
    ]
    lines += [
        "## Training",
        "",
        "| run | episodes | wall (s) | converged at episode | final reward |",
    ]
    lines += ["|---|---|---|---|---|"]
    for name, r in done["train"]["runs"].items():
        conv = r.get("converged_at_episode")
        lines.append(
            f"| {name} | {r['episodes']} | {r['wall_s']:.0f} | {conv if conv is not None else '—'}"
            f" | {r['final_reward_mean']:.4g} |"
        )
    lines += ["", "## Evaluation (Table 2 layout)", ""]
    lines += [(out / "evaluate" / "table2.md").read_text(encoding="utf-8").strip(), ""]
    figs = sorted(p.name for p in (out / "evaluate").glob("*.png"))
    lines += [f"![{f}](evaluate/{f})" for f in figs] + [""]
    lines += ["## Export", ""]
    lines += export_section(done["export"])
    lines += deployed_section(done, primary_run(cfg))
    sil = done["sil"]
    lines += ["## Software in the loop (C firmware + Python plant)", ""]
    verdict = "identical on every tick, every output and state field"
    lines += [f"Lock-step C vs golden model: {verdict if sil['bit_exact'] else 'MISMATCH'}.", ""]
    lines += ["| scenario | ticks | first mismatch | × real time | tick median / p99 / max (µs) |"]
    lines += ["|---|---|---|---|---|"]
    for name, r in sil["sil"]["scenarios"].items():
        lat = r["latency_tick"]
        lines.append(
            f"| {name} | {r['n_ticks']} | {r['mismatch'] or 'none'} | {r['realtime_factor']:.1f}"
            f" | {lat['median_us']:.2f} / {lat['p99_us']:.2f} / {lat['max_us']:.1f} |"
        )
    lines += ["", "## Latency budget (Cortex-M4, emulated)", ""]
    lat = done["latency"]
    if "skipped" in lat:
        lines += [f"Skipped: {lat['skipped']}.", ""]
    else:
        lines += [(out / "latency" / "latency.md").read_text(encoding="utf-8").strip(), ""]
        if not lat["budget_asked"]:
            lines += [
                "No actor budget was asked for (`pipeline.budget_us` off): the table's "
                '"fits" and the bench\'s "pass" compare the actor with the paper\'s 18 µs '
                "and are not a pipeline check.",
                "",
            ]
    fw = done["firmware"]
    flash = fw["library_flash_bytes"]
    lines += ["## Firmware bundle", ""]
    lines += [
        f"[firmware/bundle/](firmware/bundle/README.md): {fw['files']} files, the controller "
        f"and the `{done['export']['primary']}` actor as a static library for a DSP project"
        + ("" if flash is None else f" ({flash:,} bytes of flash, arm-none-eabi-gcc -O2)")
        + "; its README has the call order, timing, formats, sizes and cycles.",
        "",
    ]
    return "\n".join(lines)


def run(
    preset_or_file: str = "quick",
    out: str | Path = "runs/pipeline",
    overrides: dict[str, Any] | None = None,
    force: bool = False,
    progress: bool = True,
) -> dict:
    """Run every stage (reusing finished ones); returns the done.json (or failed.json) of each
    stage: ``failures(result)`` lists the failed checks."""
    cfg = config_mod.load(preset_or_file, overrides)
    load = os.getloadavg()[0]
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        write_bytes_atomic(probe, b"")
        probe.unlink()
    except OSError as e:
        raise ParameterError(
            f"output folder {out} is not writable: {e.strerror}", hint="choose another --out"
        ) from e
    h = cfg.digest()
    old = out / "config.toml"
    if old.is_file() and not force and old.read_text(encoding="utf-8") != config_mod.show(cfg):
        raise ParameterError(
            f"{out} holds a pipeline run made with another configuration",
            hint="pass --force to redo it, or choose another --out",
        )
    write_text_atomic(old, config_mod.show(cfg))
    stages: dict[str, Callable[[Path], dict]] = {
        "train": lambda d: stage_train(cfg, d, progress),
        "export": lambda d: stage_export(cfg, d, out / "train", progress),
        "evaluate": lambda d: stage_evaluate(cfg, d, out, progress),
        "sil": lambda d: stage_sil(cfg, d, out, progress),
        "latency": lambda d: stage_latency(cfg, d, out, progress),
        "firmware": lambda d: stage_firmware(cfg, d, out, progress),
    }
    done: dict[str, dict] = {}
    for name, fn in stages.items():
        folder = out / name
        prev = None if force else _done(folder, h)
        if prev is not None:
            _log(f"{name}: reusing {folder}")
            done[name] = prev
            continue
        if force and folder.exists():
            shutil.rmtree(folder)
        _log(f"{name}: running")
        t0 = time.perf_counter()
        folder.mkdir(parents=True, exist_ok=True)
        summary = fn(folder)
        done[name] = _finish(folder, h, {"wall_s": time.perf_counter() - t0, **summary})
        for f in done[name].get("failures", []):
            _log(f"{name}: FAILED: {f}")
    write_text_atomic(out / "report.md", _report(cfg, out, done, load))
    # the JSON beside report.md: which stages it shows and the provenance of the run's code
    stages_state = {n: "failed" if d.get("failures") else "done" for n, d in done.items()}
    report = {"config": h, "report": "report.md", "stages": stages_state}
    write_result_json(out / "report.json", {**report, "failures": failures(done)}, "pipeline")
    _log(f"report: {out / 'report.md'}")
    return done
