"""Sweeps: a grid of training runs (preset × variant × algorithm × seed), each a normal training
run plus its export and evaluation, executed as Ray tasks or one after another in-process, then
aggregated into one table and figure.

The spec (a TOML file, ``load_spec``)::

    [sweep]
    presets = ["table1", "saturated"]        # preset names or TOML paths (config.load)
    algos = ["pirl", "rl"]
    seeds = [0, 1, 2, 3, 4]
    overrides = {train = {episodes = 800}}   # laid over every run's configuration
    [[sweep.variant]]                         # optional (ablations); default one "base"
    name = "paper-obs"
    overrides = {env = {obs = "paper"}}       # laid over the sweep's overrides
    [evaluate]
    seeds = 2          # noise seeds of the evaluation suite
    quick = false      # the quick subset instead of the full suite
    embedded = true    # also export the actor and evaluate the integer one in the controller
    headroom = true    # per preset: best constant, per-scenario oracle, tuned schedule, VESC
    fixed = [2.0]      # constant V_h baselines per preset
    headroom_points = 15, headroom_fit_episodes = 64, headroom_fit_evals = 150

The output folder::

    DIR/sweep.toml                               the normalized spec (a rerun must match it)
    DIR/configs/<preset>/<variant>.toml          the effective configuration of each
    DIR/runs/<preset>/<variant>/<algo>_s<seed>/  the training run (pirlhfi train's layout),
                                                 export/, eval/ (run_suite's files), run.json
    DIR/baselines/<preset>/                      eval/ (fixed, heuristic, VESC-style),
                                                 headroom.json/.md, fig_headroom.png, run.json
    DIR/tables/<preset>/table2.md/.csv           Table 2 with every actor of the preset
    DIR/summary.md/.csv/.json, summary.png       mean ± std over seeds per group, the baselines

A task (one run, or one preset's baselines) writes its ``run.json`` last: status ``ok`` or
``failed`` (with the error). A rerun skips the tasks whose run.json says ok and resumes the
rest (training from its checkpoint); a failed task is counted and reported, never fatal to the
sweep. Baselines use each preset's configuration with the sweep's overrides but no variant's.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import re
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pirlhfi import config as config_mod
from pirlhfi.sim import presets
from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.sim.errors import ParameterError, ToolMissingError, check_keys
from pirlhfi.toml_writer import toml_value
from pirlhfi.train.reward import ALGOS

__all__ = ["EvalSpec", "SweepSpec", "Variant", "load_spec", "parse_spec", "run"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
METRICS = ("mean_cost_J", "rms_pos_err_deg", "torque_ripple_pct", "added_loss_w", "lock_losses")


@dataclass(frozen=True)
class Variant:
    """An ablation: a name (its folder) and a config tree laid over the sweep's overrides."""

    name: str = "base"
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class EvalSpec:
    """What each run's evaluation and each preset's baselines run."""

    seeds: int = 2  # noise seeds 0..seeds-1
    quick: bool = False  # the quick scenario subset
    embedded: bool = True  # export the actor and evaluate the integer one too
    headroom: bool = True  # train.headroom per preset
    fixed: tuple[float, ...] = (2.0,)  # constant V_h baselines, V
    headroom_points: int = 15  # constants from vh_min to vh_max of each preset (0.25 V steps
    # over Table 1's 0.5-4 V, 0.129 V over the IPM preset's 0.2-2 V), plus the fixed baselines
    headroom_fit_episodes: int = 64  # training-distribution episodes of the schedule fit
    headroom_fit_evals: int = 150  # its Nelder-Mead evaluations


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring); preset paths are absolute."""

    presets: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    overrides: dict = field(default_factory=dict)
    variants: tuple[Variant, ...] = (Variant(),)
    evaluate: EvalSpec = EvalSpec()

    def label(self, preset: str) -> str:
        """The folder name of a preset: its name, or its file's stem."""
        return Path(preset).stem if preset.endswith(".toml") else preset

    def config(self, preset: str, variant: str | None) -> config_mod.RunConfig:
        """The run configuration of a preset under the sweep's overrides and a variant's (None:
        the sweep's only, the baselines')."""
        tree = self.overrides
        if variant is not None:
            v = next(v for v in self.variants if v.name == variant)
            tree = presets.merge(tree, v.overrides)
        return config_mod.load(preset, tree)

    def runs(self) -> list[tuple[str, str, str, int]]:
        """Every (preset, variant, algo, seed) of the grid, in order."""
        return [
            (p, v.name, a, s)
            for p in self.presets
            for v in self.variants
            for a in self.algos
            for s in self.seeds
        ]

    def toml(self) -> str:
        """The normalized spec as TOML (what DIR/sweep.toml holds)."""
        lines = ["[sweep]"]
        lines.append(f"presets = {toml_value(list(self.presets))}")
        lines.append(f"algos = {toml_value(list(self.algos))}")
        lines.append(f"seeds = {toml_value(list(self.seeds))}")
        lines.append(f"overrides = {toml_value(self.overrides)}")
        for v in self.variants:
            lines += ["", "[[sweep.variant]]", f"name = {toml_value(v.name)}"]
            lines.append(f"overrides = {toml_value(v.overrides)}")
        lines += ["", "[evaluate]"]
        for f in dataclasses.fields(EvalSpec):
            lines.append(f"{f.name} = {toml_value(getattr(self.evaluate, f.name))}")
        return "\n".join(lines) + "\n"


def _list(d: dict, key: str, where: str, kind: type | tuple[type, ...], required: bool = True):
    if key not in d:
        if required:
            raise ParameterError(f"{where}.{key}: required")
        return None
    v = d[key]
    ok = (
        isinstance(v, list)
        and v
        and all(isinstance(x, kind) and not isinstance(x, bool) for x in v)
    )
    if not ok or len(set(v)) != len(v):
        raise ParameterError(f"{where}.{key}: a non-empty list of distinct values, got {v!r}")
    return v


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _table(v: Any, where: str) -> dict:
    if not isinstance(v, dict):
        raise ParameterError(f"{where}: a table of config sections, got {v!r}")
    return v


def parse_spec(tree: dict, base: Path | None = None) -> SweepSpec:
    """Validate a spec tree (errors name the key); TOML paths among the presets are resolved
    against ``base`` (the spec file's folder). Every (preset, variant) configuration is loaded
    here, so a bad override fails before anything runs."""
    check_keys(tree, ("sweep", "evaluate"), "spec")
    sw = _table(tree.get("sweep"), "[sweep]") if "sweep" in tree else {}
    check_keys(sw, ("presets", "algos", "seeds", "overrides", "variant"), "sweep")
    raw_presets = _list(sw, "presets", "sweep", str)
    algos = _list(sw, "algos", "sweep", str)
    if any(a not in ALGOS for a in algos):
        raise ParameterError(f"sweep.algos: each of {list(ALGOS)}, got {algos!r}")
    seeds = _list(sw, "seeds", "sweep", int)
    if any(s < 0 for s in seeds):
        raise ParameterError(f"sweep.seeds: integers >= 0, got {seeds!r}")
    overrides = _table(sw.get("overrides", {}), "sweep.overrides")
    variants = []
    raw_variants = sw.get("variant", [{"name": "base"}])
    if not isinstance(raw_variants, list) or not raw_variants:
        raise ParameterError("sweep.variant: a list of tables ([[sweep.variant]])")
    for i, v in enumerate(raw_variants):
        where = f"sweep.variant[{i}]"
        check_keys(_table(v, where), ("name", "overrides"), where)
        name = v.get("name")
        if not isinstance(name, str) or not _NAME.match(name):
            raise ParameterError(f"{where}.name: a folder name ([A-Za-z0-9._-]), got {name!r}")
        variants.append(Variant(name, _table(v.get("overrides", {}), f"{where}.overrides")))
    if len({v.name for v in variants}) != len(variants):
        raise ParameterError(
            f"sweep.variant: names must be distinct, got {[v.name for v in variants]}"
        )
    ev = _table(tree.get("evaluate", {}), "[evaluate]")
    check_keys(ev, tuple(f.name for f in dataclasses.fields(EvalSpec)), "evaluate")
    kw: dict[str, Any] = {}
    for name, v in ev.items():
        default, where = getattr(EvalSpec(), name), f"evaluate.{name}"
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise ParameterError(f"{where}: true or false, got {v!r}")
        elif isinstance(default, tuple):
            v = tuple(float(x) for x in _list(ev, name, "evaluate", (int, float)))
        elif isinstance(default, float):
            if not (_number(v) and 0 < v < math.inf):
                raise ParameterError(f"{where}: a number > 0, got {v!r}")
            v = float(v)
        elif not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ParameterError(f"{where}: an integer >= 1, got {v!r}")
        kw[name] = v
    resolved = []
    for p in raw_presets:
        if p.endswith(".toml"):
            path = Path(p) if Path(p).is_absolute() or base is None else base / p
            p = str(path.resolve())
        resolved.append(p)
    spec = SweepSpec(
        tuple(resolved), tuple(algos), tuple(seeds), overrides, tuple(variants), EvalSpec(**kw)
    )
    labels = [spec.label(p) for p in spec.presets]
    bad = [x for x in labels if not _NAME.match(x)]
    if bad or len(set(labels)) != len(labels):
        raise ParameterError(
            f"sweep.presets: folder names must be distinct and plain, got {labels}"
        )
    for p in spec.presets:
        for v in [None, *(v.name for v in spec.variants)]:
            what = f"sweep.presets {spec.label(p)!r}" + (f", variant {v!r}" if v else "")
            try:
                cfg = spec.config(p, v)
            except ParameterError as e:
                raise ParameterError(f"{what}: {e}", hint=e.hint) from e
            bad_v = [x for x in spec.evaluate.fixed if not cfg.ctrl.vh_min <= x <= cfg.ctrl.vh_max]
            if bad_v:
                raise ParameterError(
                    f"evaluate.fixed: {bad_v} outside [{cfg.ctrl.vh_min}, {cfg.ctrl.vh_max}] V "
                    f"of {what}"
                )
    return spec


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file."""
    path = Path(path)
    try:
        return parse_spec(presets.read_toml(path), path.parent)
    except ParameterError as e:
        if str(path) in str(e):
            raise
        raise ParameterError(f"{path}: {e}", hint=e.hint) from e


# --- the tasks (plain functions of picklable arguments, run in a Ray worker or in-process) ---


def run_folder(out: str | Path, spec: SweepSpec, preset: str, variant: str, algo: str, seed: int):
    """DIR/runs/<preset>/<variant>/<algo>_s<seed>."""
    return Path(out) / "runs" / spec.label(preset) / variant / f"{algo}_s{seed}"


def baseline_folder(out: str | Path, spec: SweepSpec, preset: str) -> Path:
    """DIR/baselines/<preset>."""
    return Path(out) / "baselines" / spec.label(preset)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _train_summary(r: dict) -> dict:
    keep = ("episodes", "env_steps", "updates", "converged_at_episode", "converged_wall_s")
    keep += ("final_reward_mean", "stopped_on_plateau", "best_validation", "wall_s")
    return {k: r.get(k) for k in keep}


def _run_body(spec: SweepSpec, preset: str, variant: str, algo: str, seed: int, out: Path):
    from pirlhfi.export.policies import make_policy
    from pirlhfi.pipeline import export_trained
    from pirlhfi.train import checkpoint, ddpg
    from pirlhfi.train.suite import run_suite

    cfg = spec.config(preset, variant)
    train = _read_json(out / "result.json")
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
    raw = _read_json(out / "eval" / "results.json")
    if raw is None:
        e = spec.evaluate
        policies = [make_policy(s, cfg.ctrl) for s in specs.values()]
        meta = {"preset": spec.label(preset), "variant": variant, "specs": list(specs.values())}
        raw = run_suite(
            policies, cfg.pars, quick=e.quick, seeds=list(range(e.seeds)), out=out / "eval",
            ctrl=cfg.ctrl, meta=meta, progress=False, rp=cfg.env.reward,
        )  # fmt: skip
    names = raw["meta"]["policies"]
    return {
        "train": _train_summary(train),
        "eval": {kind: raw["summary"][name] for kind, name in zip(specs, names, strict=True)},
        "policies": dict(zip(specs, names, strict=True)),
    }


def _baselines_body(spec: SweepSpec, preset: str, out: Path) -> dict:
    from pirlhfi.export.policies import make_policy
    from pirlhfi.train import headroom
    from pirlhfi.train.suite import run_suite

    cfg = spec.config(preset, None)
    e = spec.evaluate
    specs = [f"fixed:{v:g}" for v in e.fixed] + ["heuristic", "vesc"]
    raw = _read_json(out / "eval" / "results.json")
    if raw is None:
        raw = run_suite(
            [make_policy(s, cfg.ctrl) for s in specs], cfg.pars, quick=e.quick,
            seeds=list(range(e.seeds)), out=out / "eval", ctrl=cfg.ctrl,
            meta={"preset": spec.label(preset), "specs": specs}, progress=False,
            rp=cfg.env.reward,
        )  # fmt: skip
    body: dict[str, Any] = {"eval": raw["summary"], "specs": specs}
    if e.headroom:
        hr = _read_json(out / "headroom.json")
        if hr is None:
            lo, hi = cfg.ctrl.vh_min, cfg.ctrl.vh_max
            # the points over the range plus the fixed baselines (checked to lie inside it), so
            # the headroom table and the baselines share those constants
            grid = np.unique(np.round([*np.linspace(lo, hi, e.headroom_points), *e.fixed], 6))
            opts = headroom.HeadroomOptions(
                grid=tuple(float(v) for v in grid), seeds=tuple(range(e.seeds)),
                quick=e.quick, fit_episodes=e.headroom_fit_episodes,
                fit_maxfev=e.headroom_fit_evals,
            )  # fmt: skip
            hr = headroom.headroom(cfg.pars, cfg.ctrl, cfg.env, opts, False)
            hr["preset"] = spec.label(preset)
            title = f"preset {spec.label(preset)}"
            write_text_atomic(out / "headroom.md", headroom.markdown(hr, title))
            headroom.figure(hr, out / "fig_headroom.png", title)
            write_text_atomic(out / "headroom.json", json.dumps(hr, indent=1) + "\n")
        keep = ("best_constant_V", "best_constant_J", "oracle_J", "headroom", "laws_J")
        body["headroom"] = {k: hr[k] for k in (*keep, "fixed_2V_J")}
    return body


def _task(kind: str, spec: SweepSpec, key: tuple, folder: str) -> dict:
    """One task; never raises (but on an interrupt): its outcome is run.json."""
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
    return _write_record(out, rec)


def _write_record(out: Path, rec: dict) -> dict:
    try:
        write_text_atomic(out / "run.json", json.dumps(rec, indent=1) + "\n")
    except OSError as e:
        rec = {**rec, "status": "failed", "error": f"run.json not written: {e}"}
    return rec


def run_task(spec: SweepSpec, preset: str, variant: str, algo: str, seed: int, folder: str):
    """One run: training (resumed from its checkpoint), export, evaluation; writes run.json."""
    return _task("run", spec, (preset, variant, algo, seed), folder)


def baseline_task(spec: SweepSpec, preset: str, folder: str) -> dict:
    """One preset's baselines: the fixed, heuristic and VESC-style evaluation, the headroom."""
    return _task("baselines", spec, (preset,), folder)


# --- executors ---


def _ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def _execute(tasks, address, num_cpus, on_done) -> str:
    """Run the tasks [(function, args, folder, name)], calling on_done(task, record) as each
    finishes; Ray when available (or an address is given), else in-process. Returns what ran
    them."""
    use_ray = address != "none" and (address is not None or _ray_available())
    local = address in (None, "local")
    if not use_ray:
        for t in tasks:
            on_done(t, t[0](*t[1]))
        return "in-process"
    try:
        import ray
    except ImportError as e:
        raise ToolMissingError(
            f"--address {address}: Ray is not installed", hint="pip install -e '.[ray]'"
        ) from e
    import logging

    init = {"num_cpus": num_cpus} if local else {"address": address}
    # Worker output is not forwarded: a task's outcome and error text are in its run.json.
    try:
        ray.init(**init, include_dashboard=False, logging_level=logging.WARNING,
                 log_to_driver=False)  # fmt: skip
    except Exception as e:  # no cluster at the address, a local Ray that cannot start
        raise ParameterError(
            f"--address {address or 'local'}: Ray did not start: {e}",
            hint="check the address (ray status), or pass --address none to run in-process",
        ) from e
    try:
        remote = {fn: ray.remote(num_cpus=1)(fn) for fn in {t[0] for t in tasks}}
        refs = {remote[t[0]].remote(*t[1]): t for t in tasks}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            t = refs[done[0]]
            try:
                rec = ray.get(done[0])
            except Exception as e:  # the worker died (a crash, out of memory): record it here
                rec = _write_record(
                    Path(t[2]), {"status": "failed", "error": f"{type(e).__name__}: {e}"}
                )
            on_done(t, rec)
        cpus = int(ray.cluster_resources().get("CPU", 0))
        where = f"Ray {'local' if local else address} ({cpus} CPUs)"
    finally:
        ray.shutdown()
    return where


# --- the sweep ---


def _check_folder(out: Path, spec: SweepSpec) -> None:
    """Refuse a folder made with another spec (or other effective configurations); record
    this one's."""
    texts = {out / "sweep.toml": spec.toml()}
    for p in spec.presets:
        for v in spec.variants:
            cfg = spec.config(p, v.name)
            texts[out / "configs" / spec.label(p) / f"{v.name}.toml"] = config_mod.show(cfg)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError(f"output folder {out} is not writable: {e.strerror}",
                             hint="choose another --out") from e  # fmt: skip
    for path, text in texts.items():
        if path.is_file() and path.read_text(encoding="utf-8") != text:
            what = "spec" if path.name == "sweep.toml" else f"configuration ({path})"
            raise ParameterError(
                f"{out} holds a sweep made with another {what}",
                hint=f"choose another --out, or delete the folder to redo it (compare {path} "
                "with the new one)",
            )
    for path, text in texts.items():
        write_text_atomic(path, text)


def run(
    spec: SweepSpec,
    out: str | Path,
    address: str | None = None,
    num_cpus: int | None = None,
    progress: bool = True,
) -> dict:
    """Run the sweep into ``out`` (see the module docstring) and aggregate it. address: None
    (a local Ray with num_cpus if Ray is installed, else in-process), "local" (a local Ray),
    "none" (in-process), "auto" or HOST:PORT (an existing Ray cluster). Returns summary.json's
    dict."""
    from tqdm import tqdm

    out = Path(out)
    _check_folder(out, spec)
    tasks = []
    for p in spec.presets:
        folder = baseline_folder(out, spec, p)
        tasks.append(
            (baseline_task, (spec, p, str(folder)), str(folder), f"{spec.label(p)} baselines")
        )
    for p, v, a, s in spec.runs():
        folder = run_folder(out, spec, p, v, a, s)
        tasks.append((run_task, (spec, p, v, a, s, str(folder)), str(folder),
                      f"{spec.label(p)}/{v}/{a}_s{s}"))  # fmt: skip
    todo = [t for t in tasks if (_read_json(Path(t[2]) / "run.json") or {}).get("status") != "ok"]
    counts = {"ok": 0, "failed": 0, "reused": len(tasks) - len(todo)}
    bar = tqdm(total=len(tasks), initial=counts["reused"], desc="sweep", unit="task",
               disable=not progress)  # fmt: skip

    def on_done(t, rec: dict) -> None:
        status = rec.get("status", "failed")
        counts["ok" if status == "ok" else "failed"] += 1
        line = f"[sweep] {status:6s} {t[3]} ({rec.get('wall_s', 0.0):.0f} s)"
        if status == "ok" and "eval" in rec and "actor" in rec["eval"]:
            line += f": J {rec['eval']['actor']['mean_cost_J'][0]:.4g}"
        elif status != "ok":
            line += f": {rec.get('error', '?')}"
        bar.update()
        bar.set_postfix(failed=counts["failed"])
        if progress:
            tqdm.write(line)
        else:
            print(line, flush=True)

    t0 = time.perf_counter()
    print(f"[sweep] {len(tasks)} tasks, {counts['reused']} finished before, {len(todo)} to run",
          flush=True)  # fmt: skip
    try:
        executor = _execute(todo, address, num_cpus, on_done) if todo else "nothing to run"
    finally:
        bar.close()
    summary = aggregate(spec, out)
    summary["last_run"] = {"executor": executor, "wall_s": time.perf_counter() - t0, **counts}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    print(f"[sweep] {counts['ok']} ok, {counts['failed']} failed, {counts['reused']} reused "
          f"({executor}); summary: {out / 'summary.md'}", flush=True)  # fmt: skip
    return summary


# --- aggregation ---


def _metrics(summary: dict) -> dict[str, float | None]:
    """The sweep's metrics of one evaluated policy (means over the noise seeds)."""
    from pirlhfi.train.report import added_loss

    def first(key: str) -> float | None:
        v = summary.get(key)
        return None if v is None else v[0]

    out = {k: first(k) for k in METRICS if k != "added_loss_w"}
    out["added_loss_w"] = added_loss(summary)[0]
    return out


def _ms(values: list) -> tuple[float | None, float | None]:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return (float(np.mean(v)), float(np.std(v))) if v else (None, None)


def _baselines_row(rec: dict | None) -> dict:
    """Mean J of the preset's baselines: fixed V, heuristic, VESC-style (evaluation) and best
    constant, tuned schedule, per-scenario oracle (headroom)."""
    if not rec or rec.get("status") != "ok":
        return {}
    row = {name: s["mean_cost_J"][0] for name, s in rec["eval"].items()}
    hr = rec.get("headroom")
    if hr:
        row["best constant"] = hr["best_constant_J"]
        row["best constant V"] = hr["best_constant_V"]
        row["tuned schedule"] = hr["laws_J"].get("tuned schedule")
        row["per-scenario oracle"] = hr["oracle_J"]
    return row


def aggregate(spec: SweepSpec, out: str | Path) -> dict:
    """Read every run.json of the sweep and write summary.md/.csv/.json, summary.png and each
    preset's Table 2 (tables/<preset>/). Returns summary.json's dict (run() adds last_run and
    writes it)."""
    out = Path(out)
    groups, baselines, failed = [], {}, []
    for p in spec.presets:
        rec = _read_json(baseline_folder(out, spec, p) / "run.json")
        baselines[spec.label(p)] = _baselines_row(rec)
        if rec and rec.get("status") != "ok":
            failed.append({"task": f"{spec.label(p)} baselines", "error": rec.get("error")})
    for p in spec.presets:
        base = baselines[spec.label(p)]
        jb, jo = base.get("best constant"), base.get("per-scenario oracle")
        for v in spec.variants:
            for a in spec.algos:
                recs = {}
                for s in spec.seeds:
                    rec = _read_json(run_folder(out, spec, p, v.name, a, s) / "run.json")
                    if rec and rec.get("status") == "ok":
                        recs[s] = rec
                    else:
                        err = (rec or {}).get("error", "not run")
                        failed.append({"task": f"{spec.label(p)}/{v.name}/{a}_s{s}", "error": err})
                kinds = sorted(
                    {k for r in recs.values() for k in r["eval"]}, key=["actor", "embedded"].index
                )
                for kind in kinds:
                    per = {
                        s: _metrics(r["eval"][kind]) for s, r in recs.items() if kind in r["eval"]
                    }
                    g: dict[str, Any] = {"preset": spec.label(p), "variant": v.name, "algo": a}
                    g |= {
                        "policy": kind,
                        "seeds_ok": sorted(per),
                        "n_failed": len(spec.seeds) - len(per),
                    }
                    for m in METRICS:
                        g[m] = _ms([x[m] for x in per.values()])
                    for m in ("episodes", "wall_s"):
                        g[f"train_{m}"] = _ms([recs[s]["train"][m] for s in per])
                    js = [x["mean_cost_J"] for x in per.values()]
                    g["J_over_best_constant"] = _ms([j / jb for j in js]) if jb else (None, None)
                    captured = (
                        [(jb - j) / (jb - jo) for j in js]
                        if jb and jo is not None and jb > jo
                        else []
                    )
                    g["headroom_captured"] = _ms(captured)
                    g["per_seed"] = {str(s): x for s, x in per.items()}
                    groups.append(g)
    summary = {"spec": spec.toml(), "groups": groups, "baselines": baselines, "failed": failed}
    tables = {}
    for p in spec.presets:
        try:
            tables[spec.label(p)] = _table2(spec, out, p)
        except Exception as e:  # a report that cannot be made is said, not fatal
            tables[spec.label(p)] = f"not written: {type(e).__name__}: {e}"
    summary["tables"] = tables
    write_text_atomic(out / "summary.md", _markdown(summary))
    write_text_atomic(out / "summary.csv", _csv(groups, baselines))
    _figure(summary, out / "summary.png")
    return summary


def _table2(spec: SweepSpec, out: Path, preset: str) -> str:
    """tables/<preset>/table2.md/.csv: the report's Table 2 layout over the preset's baselines
    and every finished run's evaluated actors (from their results.json rows). Returns the
    folder, relative to out."""
    from pirlhfi.sim import scenarios
    from pirlhfi.train import report
    from pirlhfi.train.baselines import ALGO_LABEL, PAPER_ROW, Policy
    from pirlhfi.train.evaluate import PolicyResult
    from pirlhfi.train.evaluate import aggregate as agg_results

    cfg = spec.config(preset, None)
    sset = (
        scenarios.quick(cfg.pars, cfg.ctrl)
        if spec.evaluate.quick
        else scenarios.full(cfg.pars, cfg.ctrl)
    )
    results: list[PolicyResult] = []
    policies: list[Policy] = []

    def add(raw: dict, rename: dict[str, tuple[str, str, dict]]) -> None:
        by: dict[tuple[str, int], list[dict]] = {}
        for row in raw["rows"]:
            by.setdefault((row["policy"], row["seed"]), []).append(row)
        for (name, seed), rows in by.items():
            if name not in rename or [r["scenario"] for r in rows] != sset.names:
                continue
            label = rename[name][0]
            results.append(PolicyResult(label, seed, [{**r, "policy": label} for r in rows]))
        for label, paper, training in rename.values():
            if any(r.policy == label for r in results):
                policies.append(Policy(label, cfg.ctrl, paper=paper, training=training))

    base = _read_json(baseline_folder(out, spec, preset) / "eval" / "results.json")
    if base:
        add(base, {n: (n, PAPER_ROW["fixed"] if n == "fixed 2 V" else PAPER_ROW.get(n, ""), {})
                   for n in base["meta"]["policies"]})  # fmt: skip
    for _, v, a, s in (r for r in spec.runs() if r[0] == preset):
        folder = run_folder(out, spec, preset, v, a, s)
        rec = _read_json(folder / "run.json")
        raw = _read_json(folder / "eval" / "results.json")
        if not rec or rec.get("status") != "ok" or not raw:
            continue
        tag = f"{ALGO_LABEL[a]} s{s}" + (f" {v}" if len(spec.variants) > 1 else "")
        training = _read_json(folder / "result.json") or {}
        rename = {rec["policies"]["actor"]: (tag, PAPER_ROW[a], training)}
        if "embedded" in rec["policies"]:
            rename[rec["policies"]["embedded"]] = (f"{tag} embedded", PAPER_ROW[a], training)
        add(raw, rename)
    if not results:
        return "no evaluation finished"
    agg = agg_results(results, sset, cfg.pars.motor.T_n)
    meta = {"preset": spec.label(preset), "seeds": list(range(spec.evaluate.seeds))}
    folder = out / "tables" / spec.label(preset)
    write_text_atomic(folder / "table2.md", report.table2_markdown(agg, policies, sset, meta))
    write_text_atomic(folder / "table2.csv", report.table2_csv(agg, policies))
    return str(folder.relative_to(out) / "table2.md")


def _f(ms, digits: int = 3) -> str:
    mean, std = ms
    if mean is None:
        return "–"
    return f"{mean:.{digits}f}" + (f" ± {std:.{digits}f}" if std else "")


BASELINE_COLUMNS = ("fixed 2 V", "vesc", "heuristic", "best constant", "tuned schedule",
                    "per-scenario oracle")  # fmt: skip


def _markdown(s: dict) -> str:
    lines = ["# Sweep summary", ""]
    lines += ["Per preset × variant × algorithm × policy (the float actor, the exported integer "
              "actor): mean ± std over the training seeds of each run's evaluation (means over "
              "its noise seeds, the nominal scenarios; torque ripple: the loaded steady ones). "
              "J / best constant: the learner's yardstick (≤ 1.01: within 1 % of the best "
              "constant V_h); headroom captured: (J_best const − J) / (J_best const − J_oracle).",
              ""]  # fmt: skip
    lines += [
        "| preset | variant | algo | policy | seeds ok | mean cost J | J / best const | headroom "
        "captured | RMS pos. err (°e) | torque ripple (%) | added loss (W) | lock losses | "
        "episodes | train wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in s["groups"]:
        ok = f"{len(g['seeds_ok'])}/{len(g['seeds_ok']) + g['n_failed']}"
        lines.append(
            f"| {g['preset']} | {g['variant']} | {g['algo']} | {g['policy']} | {ok} "
            f"| {_f(g['mean_cost_J'])} | {_f(g['J_over_best_constant'])} "
            f"| {_f(g['headroom_captured'], 2)} | {_f(g['rms_pos_err_deg'], 2)} "
            f"| {_f(g['torque_ripple_pct'], 1)} | {_f(g['added_loss_w'])} "
            f"| {_f(g['lock_losses'], 1)} | {_f(g['train_episodes'], 0)} | {_f(g['train_wall_s'], 0)} |"
        )
    lines += ["", "## Baselines (mean cost J, same suite and noise seeds)", ""]
    lines += ["| preset | " + " | ".join(BASELINE_COLUMNS) + " |"]
    lines += ["|---|" + "---|" * len(BASELINE_COLUMNS)]
    for preset, b in s["baselines"].items():
        cells = []
        for c in BASELINE_COLUMNS:
            v = b.get(c)
            cell = "–" if v is None else f"{v:.3f}"
            if c == "best constant" and v is not None:
                cell += f" ({b['best constant V']:g} V)"
            cells.append(cell)
        lines.append(f"| {preset} | " + " | ".join(cells) + " |")
    lines += ["", "## Table 2 per preset", ""]
    lines += [f"- {p}: {t}" for p, t in s["tables"].items()]
    if s["failed"]:
        lines += ["", f"## Failed or missing tasks ({len(s['failed'])})", ""]
        lines += [f"- {f['task']}: {f['error']}" for f in s["failed"]]
    lines += ["", "![summary](summary.png)", ""]
    return "\n".join(lines)


def _csv(groups: list[dict], baselines: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    stats = (
        *METRICS,
        "J_over_best_constant",
        "headroom_captured",
        "train_episodes",
        "train_wall_s",
    )
    header = ["preset", "variant", "algo", "policy", "seeds_ok", "n_failed"]
    header += [x for m in stats for x in (m, f"{m}_std")]
    header += [f"baseline {c}" for c in BASELINE_COLUMNS]
    w.writerow(header)
    for g in groups:
        row = [g["preset"], g["variant"], g["algo"], g["policy"], len(g["seeds_ok"]), g["n_failed"]]
        row += [x for m in stats for x in g[m]]
        row += [baselines.get(g["preset"], {}).get(c) for c in BASELINE_COLUMNS]
        w.writerow(["" if v is None else v for v in row])
    return buf.getvalue()


def _figure(s: dict, path: Path) -> None:
    """Per preset: mean cost J ± std over seeds of each group, the baselines as lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(s["baselines"])
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
    styles = (("k", "--"), ("r", ":"), ("m", ":"), ("k", "-"), ("C1", "-."), ("g", "--"))
    for ax, preset in zip(axes[0], names, strict=True):
        gs = [g for g in s["groups"] if g["preset"] == preset and g["mean_cost_J"][0] is not None]
        x = np.arange(len(gs))
        ax.bar(x, [g["mean_cost_J"][0] for g in gs], yerr=[g["mean_cost_J"][1] for g in gs],
               color=["C0" if g["algo"] == "pirl" else "C2" for g in gs], capsize=3)  # fmt: skip
        labels = [f"{g['algo']} {g['policy']}" + (f"\n{g['variant']}" if g["variant"] != "base" else "")
                  for g in gs]  # fmt: skip
        ax.set_xticks(x, labels, fontsize=7, rotation=30)
        for c, (color, ls) in zip(BASELINE_COLUMNS, styles, strict=True):
            v = s["baselines"][preset].get(c)
            if v is not None:
                ax.axhline(v, ls=ls, color=color, lw=1, label=c)
        vals = [g["mean_cost_J"][0] for g in gs] + [
            v for c in BASELINE_COLUMNS if (v := s["baselines"][preset].get(c)) is not None
        ]
        if vals:
            ax.set_ylim(0.9 * min(vals), 1.1 * max(vals))
        ax.set(title=f"preset {preset}", ylabel="mean cost J (± std over seeds)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    write_atomic(path, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)
