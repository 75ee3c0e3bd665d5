"""The sweep's report from its summary (aggregate.summarize): summary.md, summary.csv,
summary.png (mean cost J ± std per group beside the baselines) and each preset's Table 2
(tables/<preset>/, with paired.md/.csv: every policy, and the mean over the training seeds of
each kind, against fixed 2 V, the headroom's best constant and the tuned schedule (policy
heuristic), paired over the nominal scenarios × noise seeds with 95 % intervals).
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.sweep.aggregate import METRICS
from pirlhfi.sweep.layout import baseline_folder, read_json, run_folder
from pirlhfi.sweep.spec import SweepSpec

__all__ = ["write_report"]


def write_report(spec: SweepSpec, out: Path, summary: dict) -> None:
    """Write each preset's Table 2 (its folder or why not into summary["tables"]), then
    summary.md, summary.csv and summary.png."""
    tables = {}
    for p in spec.presets:
        try:
            tables[spec.label(p)] = _table2(spec, out, p)
        except Exception as e:  # a report that cannot be made is said, not fatal
            tables[spec.label(p)] = f"not written: {type(e).__name__}: {e}"
    summary["tables"] = tables
    write_text_atomic(out / "summary.md", _markdown(summary))
    write_text_atomic(out / "summary.csv", _csv(summary["groups"], summary["baselines"]))
    _figure(summary, out / "summary.png")


def _table2(spec: SweepSpec, out: Path, preset: str) -> str:
    """tables/<preset>/table2.md/.csv: the report's Table 2 layout over the preset's baselines
    and every finished run's evaluated actors (from their results.json rows); paired.md/.csv:
    each, and the mean over training seeds of each kind (_pooled), against fixed 2 V, the
    headroom's best constant (its J_cells, when it was scored on the evaluation's seeds) and
    the heuristic baseline (the tuned schedule). Returns the folder, relative to out."""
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

    base = read_json(baseline_folder(out, spec, preset) / "eval" / "results.json")
    if base:
        add(base, {n: (n, PAPER_ROW["fixed"] if n == "fixed 2 V" else PAPER_ROW.get(n, ""), {})
                   for n in base["meta"]["policies"]})  # fmt: skip
    for _, v, a, s in (r for r in spec.runs() if r[0] == preset):
        folder = run_folder(out, spec, preset, v, a, s)
        rec = read_json(folder / "run.json")
        raw = read_json(folder / "eval" / "results.json")
        if not rec or rec.get("status") != "ok" or not raw:
            continue
        tag = f"{ALGO_LABEL[a]} s{s}" + (f" {v}" if len(spec.variants) > 1 else "")
        training = read_json(folder / "result.json") or {}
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
    hr = read_json(baseline_folder(out, spec, preset) / "headroom.json")
    reference, best = None, []
    if hr and "J_cells" in hr and hr["seeds"] == meta["seeds"] and hr["scenarios"] == sset.names:
        reference = f"best constant {hr['best_constant_V']:g} V"
        cells = np.array(hr["J_cells"][hr["grid_V"].index(hr["best_constant_V"])])  # (S, K)
        for seed, col in zip(hr["seeds"], cells.T, strict=True):
            best.append(PolicyResult(reference, seed, [{"mean_cost_J": j} for j in col]))
    ref_policy = [Policy(reference, cfg.ctrl)] if best else []
    pooled, pooled_policies = _pooled(results, policies, cfg.ctrl)
    every = [*results, *best, *pooled]
    every_policy = [*policies, *ref_policy, *pooled_policies]
    pairs = report.comparisons(every, every_policy, sset, reference)
    if any(p.name == "heuristic" for p in policies):  # the tuned schedule, when it ran
        pairs += [r for r in report.comparisons(every, every_policy, sset, "heuristic")
                  if r["against"] == "heuristic"]  # fmt: skip
    write_text_atomic(folder / "paired.md", report.comparisons_markdown(pairs))
    write_text_atomic(folder / "paired.csv", report.comparisons_csv(pairs))
    # the provenance of the tables beside it
    meta_json = {"meta": meta, "policies": [p.name for p in policies]}
    write_result_json(folder / "table2.json", meta_json, "pipeline")
    return str(folder.relative_to(out) / "table2.md")


def _pooled(results: list, policies: list, ctrl) -> tuple[list, list]:
    """Per policy kind with more than one training seed (e.g. "PIRL s0 embedded" ..
    "PIRL s4 embedded"): a row "PIRL embedded, mean of N seeds" whose J per cell (scenario ×
    noise seed) is the mean over the training seeds, so the paired comparison of the mean over
    seeds is one more row of paired.md."""
    from pirlhfi.train.baselines import Policy
    from pirlhfi.train.evaluate import PolicyResult

    kinds: dict[str, set[str]] = {}
    for p in policies:
        m = re.fullmatch(r"(.+) s\d+( .+)?", p.name)
        if m:
            kinds.setdefault(m[1] + (m[2] or ""), set()).add(p.name)
    out, out_policies = [], []
    for kind, names in kinds.items():
        if len(names) < 2:
            continue
        label = f"{kind}, mean of {len(names)} seeds"
        by_seed: dict[int, list] = {}
        for r in results:
            if r.policy in names:
                by_seed.setdefault(r.seed, []).append(r.rows)
        for seed, runs in sorted(by_seed.items()):
            if len(runs) != len(names):
                continue  # a noise seed some run lacks: not pooled
            rows = [{"mean_cost_J": float(np.mean([rr[k]["mean_cost_J"] for rr in runs]))}
                    for k in range(len(runs[0]))]  # fmt: skip
            out.append(PolicyResult(label, seed, rows))
        out_policies.append(Policy(label, ctrl))
    return out, out_policies


def _f(ms, digits: int = 3) -> str:
    mean, std = ms
    if mean is None:
        return "–"
    return f"{mean:.{digits}f}" + (f" ± {std:.{digits}f}" if std else "")


BASELINE_COLUMNS = ("fixed 2 V", "vesc", "heuristic", "best constant", "tuned schedule",
                    "per-scenario oracle", "per-window oracle")  # fmt: skip


def _markdown(s: dict) -> str:
    lines = ["# Sweep summary", ""]
    lines += ["Per preset × variant × algorithm × policy (the float actor, the exported integer "
              "actor): mean ± std over the training seeds of each run's evaluation (means over "
              "its noise seeds, the nominal scenarios; torque ripple: the loaded steady ones). "
              "J / best constant: the learner's yardstick (≤ 1.01: within 1 % of the best "
              "constant V_h); headroom captured: (J_best const − J) / (J_best const − J_oracle). "
              "Below the schedule after: the training wall time of the first validation scoring "
              "below the episode-0 one (a schedule-correcting actor's start: the schedule), over "
              "the seeds that reached it (k/n).",
              ""]  # fmt: skip
    lines += [
        "| preset | variant | algo | policy | seeds ok | mean cost J | J / best const | headroom "
        "captured | RMS pos. err (°e) | torque ripple (%) | added loss (W) | lock losses | "
        "episodes | train wall (s) | below the schedule after (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in s["groups"]:
        ok = f"{len(g['seeds_ok'])}/{len(g['seeds_ok']) + g['n_failed']}"
        lines.append(
            f"| {g['preset']} | {g['variant']} | {g['algo']} | {g['policy']} | {ok} "
            f"| {_f(g['mean_cost_J'])} | {_f(g['J_over_best_constant'])} "
            f"| {_f(g['headroom_captured'], 2)} | {_f(g['rms_pos_err_deg'], 2)} "
            f"| {_f(g['torque_ripple_pct'], 1)} | {_f(g['added_loss_w'])} "
            f"| {_f(g['lock_losses'], 1)} | {_f(g['train_episodes'], 0)} | {_f(g['train_wall_s'], 0)} "
            f"| {_f(g['train_schedule_beaten_wall_s'], 0)} ({g['schedule_beaten']}/{len(g['seeds_ok'])}) |"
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
    lines += _exports_table(s["exports"])
    lines += ["", "## Table 2 per preset", ""]
    lines += [f"- {p}: {t}" for p, t in s["tables"].items()]
    if s["failed"]:
        lines += ["", f"## Failed or missing tasks ({len(s['failed'])})", ""]
        lines += [f"- {f['task']}: {f['error']}" for f in s["failed"]]
    lines += ["", "![summary](summary.png)", ""]
    return "\n".join(lines)


def _exports_table(exports: list[dict]) -> list[str]:
    """The deployed export of every run: size, cycles, the sizing's J against its teacher's,
    the proven C-vs-float bound against the largest measured error, the whole ISR."""
    if not exports:
        return []

    def num(v, fmt: str) -> str:
        return "–" if v is None else format(v, fmt)

    lines = ["", "## Deployed exports (the embedded rows' integer actors)", ""]
    lines += [
        "Per run: the exported actor's hidden sizes; its cycles on the emulated Cortex-M4 "
        "(sizing band) and µs at the sizing's clock; the sizing's closed-loop J of the chosen "
        "student and of its 64-64 teacher (the sizing's cells, export/sizing.py); the proven "
        "|C − float| bound over the declared input box and the largest error measured on its "
        "box samples and by the worst-case search (manifest.json fixed_vs_float); the worst "
        "tick of the whole ISR with the actor (export/latency.py isr_with_actor) against the "
        "control period, and whether it was bit-exact with the golden model on every tick.",
        "",
        "| preset | run | hidden | cycles | µs | sizing J | teacher J | bound (mV) | measured "
        "max (mV) | bound / max | whole ISR (cycles, % of period) | bit-exact |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in exports:
        isr = e.get("isr") or {}
        if "worst_cycles" in isr:
            isr_cell = f"{isr['worst_cycles']:,} ({isr['share_of_period']:.0%})"
            exact = "yes" if isr["bit_exact"] else "NO"
        else:
            isr_cell, exact = isr.get("skipped", "–"), "–"
        ratio = e["bound_over_measured"]
        lines.append(
            f"| {e['preset']} | {e['variant']}/{e['algo']}_s{e['seed']} "
            f"| {'-'.join(str(h) for h in e['hidden'])} | {num(e.get('cycles'), ',')} "
            f"| {num(e.get('us'), '.1f')} | {num(e.get('sizing_J'), '.4f')} "
            f"| {num(e.get('teacher_J'), '.4f')} | {e['bound_exact_V'] * 1e3:.2f} "
            f"| {e['measured_max_V'] * 1e3:.2f} | {num(ratio, '.1f')} | {isr_cell} | {exact} |"
        )
    return lines


def _csv(groups: list[dict], baselines: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    stats = (
        *METRICS,
        "J_over_best_constant",
        "headroom_captured",
        "train_episodes",
        "train_wall_s",
        "train_schedule_beaten_wall_s",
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
    styles = (("k", "--"), ("r", ":"), ("m", ":"), ("k", "-"), ("C1", "-."), ("g", "--"),
              ("g", ":"))  # fmt: skip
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
