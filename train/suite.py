"""The evaluation suite in one call: policies on the scenario set (train/evaluate.py), the
aggregate, the report files (train/report.py) and results.json."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.train import report
from pirlhfi.train.baselines import Policy
from pirlhfi.train.evaluate import aggregate, evaluate
from pirlhfi.train.reward import RewardPars

__all__ = ["run_suite"]


def run_suite(
    policies: list[Policy],
    pars: SimPars,
    *,
    quick: bool,
    seeds: list[int],
    out: str | Path,
    ctrl: CtrlPars | None = None,
    meta: dict | None = None,
    progress: bool = True,
    rp: RewardPars | None = None,
    reference: str | None = None,
) -> dict:
    """Evaluate the policies on the full suite (or the quick subset) with the noise seeds, and
    write the report (table2.md/.csv, scenarios.csv, paired.md/.csv, figures, results.json) into ``out``;
    ctrl: the controller tuning the scenario set is capped for (default CtrlPars()); rp: the
    reward whose weights score mean_cost_J (default RewardPars(), as in training by default);
    reference: the policy name every policy is also compared with (report.comparisons:
    paired.md/.csv, results.json "paired"; fixed 2 V always when it runs). Returns
    results.json's dict."""
    sset = scenarios.quick(pars, ctrl) if quick else scenarios.full(pars, ctrl)
    results = evaluate(policies, sset, pars, seeds, rp, progress=progress)
    agg = aggregate(results, sset, pars.motor.T_n)
    out = Path(out)
    meta = {**(meta or {}), "seeds": seeds, "quick": bool(quick), "pars": asdict(pars)}
    meta["policies"] = [p.name for p in policies]
    pairs = report.comparisons(results, policies, sset, reference)
    files = report.write(out, results, agg, policies, sset, pars, meta, pairs)
    raw = {"meta": meta, "summary": {k: v["summary"] for k, v in agg.items()}, "paired": pairs}
    raw["rows"] = [row for r in results for row in r.rows]
    raw["files"] = [*files, "results.json"]
    return write_result_json(out / "results.json", raw, "training", indent=1)
