"""The sweep's statistics: every task's run.json read back into one summary: per preset ×
variant × algorithm × policy the mean ± std over the training seeds of each metric and of the
cost relative to the preset's baselines, the baselines themselves, each run's deployed export
(tasks.py's export summary), the failed or missing tasks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pirlhfi.sweep.layout import baseline_folder, read_json, run_folder
from pirlhfi.sweep.spec import SweepSpec

__all__ = ["METRICS", "summarize"]

METRICS = ("mean_cost_J", "rms_pos_err_deg", "torque_ripple_pct", "added_loss_w", "lock_losses")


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
    constant, tuned schedule, per-scenario and per-window oracle (headroom)."""
    if not rec or rec.get("status") != "ok":
        return {}
    row = {name: s["mean_cost_J"][0] for name, s in rec["eval"].items()}
    hr = rec.get("headroom")
    if hr:
        row["best constant"] = hr["best_constant_J"]
        row["best constant V"] = hr["best_constant_V"]
        row["tuned schedule"] = hr["laws_J"].get("tuned schedule")
        row["per-scenario oracle"] = hr["oracle_J"]
        row["per-window oracle"] = hr.get("window_oracle_J")
    return row


def summarize(spec: SweepSpec, out: str | Path) -> dict:
    """Read every run.json of the sweep: summary.json's dict without the tables (the report
    adds them) and last_run (runner.run adds it)."""
    out = Path(out)
    groups, baselines, failed, exports = [], {}, [], []
    for p in spec.presets:
        rec = read_json(baseline_folder(out, spec, p) / "run.json")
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
                    rec = read_json(run_folder(out, spec, p, v.name, a, s) / "run.json")
                    if rec and rec.get("status") == "ok":
                        recs[s] = rec
                    else:
                        err = (rec or {}).get("error", "not run")
                        failed.append({"task": f"{spec.label(p)}/{v.name}/{a}_s{s}", "error": err})
                for sd, r in recs.items():
                    if "export" in r:
                        run = {"preset": spec.label(p), "variant": v.name, "algo": a, "seed": sd}
                        exports.append(run | r["export"])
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
                    for m in ("episodes", "wall_s", "schedule_beaten_wall_s"):
                        g[f"train_{m}"] = _ms([recs[s]["train"].get(m) for s in per])
                    g["schedule_beaten"] = sum(
                        recs[s]["train"].get("schedule_beaten_wall_s") is not None for s in per
                    )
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
    return {
        "spec": spec.toml(),
        "groups": groups,
        "baselines": baselines,
        "exports": exports,
        "failed": failed,
    }
