"""Running a sweep: every task not finished before (its run.json not ok), as Ray tasks (a local
Ray, or a cluster by address) or one after another in-process, progress printed as each
finishes; a rerun skips the tasks whose run.json says ok and resumes the rest (training from its
checkpoint). Then the aggregation and the report.
"""

from __future__ import annotations

import time
from pathlib import Path

from pirlhfi.sim import provenance
from pirlhfi.sim.errors import ParameterError, ToolMissingError
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.sweep.aggregate import summarize
from pirlhfi.sweep.layout import baseline_folder, check_folder, read_json, run_folder
from pirlhfi.sweep.report import write_report
from pirlhfi.sweep.spec import SweepSpec
from pirlhfi.sweep.tasks import baseline_task, run_task, write_record

__all__ = ["run"]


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
                rec = write_record(
                    Path(t[2]), {"status": "failed", "error": f"{type(e).__name__}: {e}"}
                )
            on_done(t, rec)
        cpus = int(ray.cluster_resources().get("CPU", 0))
        where = f"Ray {'local' if local else address} ({cpus} CPUs)"
    finally:
        ray.shutdown()
    return where


def run(
    spec: SweepSpec,
    out: str | Path,
    address: str | None = None,
    num_cpus: int | None = None,
    progress: bool = True,
) -> dict:
    """Run the sweep into ``out`` (its layout: sweep/layout.py) and aggregate it. address: None
    (a local Ray with num_cpus if Ray is installed, else in-process), "local" (a local Ray),
    "none" (in-process), "auto" or HOST:PORT (an existing Ray cluster). Returns summary.json's
    dict."""
    from tqdm import tqdm

    out = Path(out)
    check_folder(out, spec)
    argv = provenance.command()  # the sweep's command line, for the tasks' result files
    tasks = []
    for p in spec.presets:
        folder = baseline_folder(out, spec, p)
        tasks.append(
            (baseline_task, (spec, p, str(folder), argv), str(folder), f"{spec.label(p)} baselines")
        )
    for p, v, a, s in spec.runs():
        folder = run_folder(out, spec, p, v, a, s)
        tasks.append((run_task, (spec, p, v, a, s, str(folder), argv), str(folder),
                      f"{spec.label(p)}/{v}/{a}_s{s}"))  # fmt: skip
    todo = [t for t in tasks if (read_json(Path(t[2]) / "run.json") or {}).get("status") != "ok"]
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
    summary = summarize(spec, out)
    write_report(spec, out, summary)
    summary["last_run"] = {"executor": executor, "wall_s": time.perf_counter() - t0, **counts}
    write_result_json(out / "summary.json", summary, "pipeline", indent=1)
    print(f"[sweep] {counts['ok']} ok, {counts['failed']} failed, {counts['reused']} reused "
          f"({executor}); summary: {out / 'summary.md'}", flush=True)  # fmt: skip
    return summary
