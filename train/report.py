"""Evaluation report: Table 2 of the paper beside ours (Markdown + CSV) and Figs. 5-8 (PNG).

Files written into the output folder (atomically):
- ``table2.md``: Table 2's layout (RMS position error °e, torque ripple %, added loss W,
  episodes, convergence s) with the paper's value beside ours, labelled; a second table with
  THD at 100 rpm and nominal torque, lock losses, V_h mean [min, max], mean cost J and the
  robustness change of the position error (R_s +15 %, noise ×2); the per-scenario RMS errors.
  Ours are means over the evaluation seeds, "± std" when there are several.
- ``table2.csv``, ``scenarios.csv`` (every policy × scenario × metric, mean and std).
- ``paired.md``, ``paired.csv``: each policy's mean cost J against fixed 2 V and against the
  chosen reference, paired over the nominal scenarios × seeds with its 95 % interval and the
  seeds a half-width of 0.5 % of J would need (train/paired.py).
- ``fig5_position_100rpm.png`` (true and estimated angle, and the error, at 100 rpm half load),
  ``fig6_torque_Rs15.png`` (torque at 100 rpm half load with R_s +15 %),
  ``fig7_improvement.png`` (change of error, ripple, loss against fixed 2 V, in %),
  ``fig8_spectrum.png`` (phase-current spectrum at the THD point).
Figures use the first seed's traces.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.sim.metrics import RAD2DEG, phase_current_a, position_error, settle_index, spectrum
from pirlhfi.sim.scenarios import ScenarioSet
from pirlhfi.train.evaluate import LOADED_PU, NOMINAL_GROUPS, PolicyResult
from pirlhfi.train.paired import paired

# The paper's Table 2 (RMS °e, ripple %, loss W, episodes, convergence s) and text claims.
PAPER_TABLE2 = {
    "fixed 2 V": (2.9, 6.5, 8.4, None, None),
    "heuristic adaptive": (2.1, 4.8, 7.5, None, None),
    "standard RL": (1.4, 3.0, 6.9, 4800, 2300),
    "PIRL": (0.95, 2.3, 6.1, 2600, 1400),
}
PAPER_THD = {"fixed 2 V": "7", "standard RL": "5", "PIRL": "3.8 (≤ 4 at nominal torque)"}
PAPER_ROBUST = {"fixed 2 V": "+40", "standard RL": "+20", "PIRL": "< +5"}
PAPER_VH = {"standard RL": "0.5-3.5", "PIRL": "1.2-2.8"}
SCENARIO_METRICS = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w", "thd_pct")
SCENARIO_METRICS += ("lock_losses", "vh_mean", "vh_min", "vh_max", "mean_cost_J")


def _fmt(ms, digits: int = 2) -> str:
    mean, std = ms
    if mean is None:
        return "–"
    s = f"{mean:.{digits}f}"
    return s + (f" ± {std:.{digits}f}" if std else "")


def _paper(v) -> str:
    return "–" if v is None else f"{v:g}"


def _training(policy) -> tuple[str, str]:
    t = policy.training
    ep, wall = t.get("converged_at_episode"), t.get("converged_wall_s")
    if not t:
        return "–", "–"
    return ("not converged" if ep is None else str(ep)), ("–" if wall is None else f"{wall:.0f}")


def added_loss(summary: dict) -> tuple:
    """(mean, std) of the added loss: the carrier's copper + iron where measured (reward mode
    carrier), else the HF copper loss of all HF current."""
    cu, fe = summary.get("carrier_cu_w"), summary.get("carrier_fe_w")
    if cu is None or fe is None or cu[0] is None:
        return summary["hf_loss_w"]
    return (cu[0] + fe[0], math.hypot(cu[1] or 0.0, fe[1] or 0.0))


def table2_markdown(agg: dict, policies: list, sset: ScenarioSet, meta: dict) -> str:
    """The Markdown report text (see the module docstring)."""
    lines = ["# Evaluation: Table 2 (ours beside the paper's)", ""]
    lines += [
        f"Preset `{meta['preset']}`, seeds {meta['seeds']}, {len(sset.scenarios)} scenarios, "
        f"{sset.duration:g} s each, metrics from {sset.settle_s:g} s. Ours: mean over the "
        f"steady and dynamic scenarios (torque ripple: the steady ones loaded with >= "
        f"{LOADED_PU:g} T_n), ± std over seeds; added loss: the carrier's copper + iron loss "
        "(the HF copper loss of all HF current where the reward counts all of it); paper: "
        "Table 2 / text.",
        "",
        "| controller | RMS pos. error (°e) ours | paper | torque ripple (%) ours | paper "
        "| added loss (W) ours | paper | episodes ours | paper | convergence (s) ours | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in policies:
        s = agg[p.name]["summary"]
        pap = PAPER_TABLE2.get(p.paper, (None,) * 5)
        ep, wall = _training(p)
        lines.append(
            f"| {p.name} | {_fmt(s['rms_pos_err_deg'])} | {_paper(pap[0])} "
            f"| {_fmt(s.get('torque_ripple_pct', (None, None)), 1)} | {_paper(pap[1])} "
            f"| {_fmt(added_loss(s), 3)} | {_paper(pap[2])} | {ep} | {_paper(pap[3])} "
            f"| {wall} | {_paper(pap[4])} |"
        )
    lines += [
        "",
        "| controller | THD at 100 rpm, T_n (%) ours | paper | lock losses | V_h mean [min, max] "
        "(V) | paper V_h range | mean cost J | Δ pos. error R_s +15 % (%) | Δ noise ×2 (%) "
        "| paper Δ (R_s +15 % and noise ×2) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in policies:
        s = agg[p.name]["summary"]
        vh = f"{_fmt(s['vh_mean'])} [{_fmt((s['vh_min'][0], 0))}, {_fmt((s['vh_max'][0], 0))}]"
        lines.append(
            f"| {p.name} | {_fmt(s.get('thd_pct', (None, None)), 1)} "
            f"| {PAPER_THD.get(p.paper, '–')} | {_fmt(s['lock_losses'], 0)} | {vh} "
            f"| {PAPER_VH.get(p.paper, '–')} | {_fmt(s['mean_cost_J'])} "
            f"| {_fmt(s.get('robust_R_pct', (None, None)), 0)} "
            f"| {_fmt(s.get('robust_noise_pct', (None, None)), 0)} "
            f"| {PAPER_ROBUST.get(p.paper, '–')} |"
        )
    lines += [
        "",
        "| controller | carrier copper (W) | carrier iron (W) | ΔT_hf per step (N·m) "
        "| load step: speed dip (rpm) | recovery (ms) | speed step: recovery (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in policies:
        s = agg[p.name]["summary"]
        none = (None, None)
        lines.append(
            f"| {p.name} | {_fmt(s.get('carrier_cu_w', none), 3)} "
            f"| {_fmt(s.get('carrier_fe_w', none), 3)} | {_fmt(s['cost_dT_nm'], 4)} "
            f"| {_fmt(s.get('loadstep_deviation_rpm', none), 1)} "
            f"| {_fmt(s.get('loadstep_recovery_ms', none), 0)} "
            f"| {_fmt(s.get('speedstep_recovery_ms', none), 0)} |"
        )
    lines += ["", "## RMS position error per scenario (°e)", ""]
    lines.append("| scenario | group | " + " | ".join(p.name for p in policies) + " |")
    lines.append("|---|---|" + "---|" * len(policies))
    for sc in sset.scenarios:
        cells = [_fmt(agg[p.name]["scenarios"][sc.name]["rms_pos_err_deg"]) for p in policies]
        lines.append(f"| {sc.name} | {sc.group} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Definitions: RMS position error eq. (11) over the window; torque ripple eq. (12) "
        "(T_max − T_min)/max(|T_avg|, 0.1 T_n) on steady windows; carrier copper and iron loss: "
        "the carrier-attributable HF (sim/hf.py: synchronous demodulation with the carrier's "
        "phase) through R_s and the laminations' Bertotti loss; ΔT_hf: the reward's HF torque "
        "ripple per 1 ms step; speed dip and recovery: the largest |reference − speed| after "
        "the step and the time until the speed stays within 5 rpm; THD of the phase "
        "current over whole electrical periods (THD+N); lock losses: entries into "
        "|θ_err| > 45° e; mean cost J: eq. (5) per 1 ms step with the training weights; "
        "Δ: change of the RMS position error against the nominal twin scenario. "
        "Paper values are the paper's own, on its (unpublished) drive and controller.",
        "",
    ]
    return "\n".join(lines)


def _csv_text(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def table2_csv(agg: dict, policies: list) -> str:
    """table2.csv: per policy our summary (mean, std) and the paper's values."""
    keys = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w", "thd_pct", "lock_losses")
    keys += ("vh_mean", "vh_min", "vh_max", "mean_cost_J", "robust_R_pct", "robust_noise_pct")
    header = ["policy", "paper_row"]
    for k in keys:
        header += [k, f"{k}_std"]
    header += ["paper_rms_pos_err_deg", "paper_torque_ripple_pct", "paper_hf_loss_w"]
    header += ["episodes", "paper_episodes", "convergence_s", "paper_convergence_s"]
    rows = []
    for p in policies:
        s = agg[p.name]["summary"]
        row = [p.name, p.paper]
        for k in keys:
            row += list(s.get(k, (None, None)))
        pap = PAPER_TABLE2.get(p.paper, (None,) * 5)
        t = p.training
        row += [pap[0], pap[1], pap[2], t.get("converged_at_episode"), pap[3]]
        row += [t.get("converged_wall_s"), pap[4]]
        rows.append(["" if v is None else v for v in row])
    return _csv_text(header, rows)


def scenarios_csv(agg: dict, policies: list, sset: ScenarioSet) -> str:
    """scenarios.csv: every policy × scenario × metric (mean, std over seeds)."""
    header = ["policy", "scenario", "group"]
    for k in SCENARIO_METRICS:
        header += [k, f"{k}_std"]
    rows = []
    for p in policies:
        for sc in sset.scenarios:
            m = agg[p.name]["scenarios"][sc.name]
            row = [p.name, sc.name, sc.group]
            for k in SCENARIO_METRICS:
                row += list(m[k])
            rows.append(["" if v is None else v for v in row])
    return _csv_text(header, rows)


def comparisons(
    results: list[PolicyResult], policies: list, sset: ScenarioSet, reference: str | None
) -> list[dict]:
    """Each policy's mean cost J against fixed 2 V (the policy of that paper row, if run) and
    against the policy named reference (None: fixed 2 V only, or the first policy without
    it): train/paired.py's dict over the nominal scenarios × seeds, with "policy" and
    "against" (policy names)."""
    nominal = [k for k, s in enumerate(sset.scenarios) if s.group in NOMINAL_GROUPS]
    cells = {}
    for r in sorted(results, key=lambda r: r.seed):
        cells.setdefault(r.policy, []).append([r.rows[k]["mean_cost_J"] for k in nominal])
    base = next((p.name for p in policies if p.paper == "fixed 2 V"), None)
    refs = list(dict.fromkeys(n for n in (base, reference) if n is not None))
    refs = refs or [policies[0].name]
    out = []
    for ref in refs:
        for p in policies:
            if p.name != ref:
                c = paired(np.transpose(cells[p.name]), np.transpose(cells[ref]))
                out.append({"policy": p.name, "against": ref, **c})
    return out


def comparisons_markdown(rows: list[dict]) -> str:
    """paired.md: the comparisons table."""
    lines = [
        "# Paired differences of the mean cost J",
        "",
        "Each policy against the reference on the same cells (nominal scenarios × noise seeds): "
        "the mean difference (negative: the policy costs less), its 95 % interval (paired by "
        "cell, stratified by scenario: train/paired.py), the half-width as a share of the "
        "reference's J and the seeds per scenario a half-width of 0.5 % would need at the "
        "observed variance. An interval that contains 0 does not resolve the difference.",
        "",
        "| policy | against | J | J reference | difference | 95 % interval | half-width "
        "| seeds for ±0.5 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["ci_ratio"] is None:
            ci, hw, need = "– (one seed)", "–", "–"
        else:
            ci = "[{:+.2f}, {:+.2f}] %".format(*(100 * x for x in r["ci_ratio"]))
            hw = f"{100 * r['half_width_ratio']:.2f} %"
            need = "> 100,000" if r["seeds_needed"] is None else str(r["seeds_needed"])
        lines.append(
            f"| {r['policy']} | {r['against']} | {r['mean_a']:.4f} | {r['mean_b']:.4f} "
            f"| {100 * r['ratio']:+.2f} % | {ci} | {hw} | {need} |"
        )
    return "\n".join([*lines, ""])


def comparisons_csv(rows: list[dict]) -> str:
    """paired.csv: the comparisons, J in the cost's units, ratio columns as fractions."""
    header = ["policy", "against", "mean_J", "mean_J_reference", "diff", "ratio", "ci_lo"]
    header += ["ci_hi", "ci_ratio_lo", "ci_ratio_hi", "half_width_ratio", "df", "n_scenarios"]
    header += ["n_seeds", "seeds_needed", "cells_needed"]
    out = []
    for r in rows:
        ci, cr = r["ci"] or (None, None), r["ci_ratio"] or (None, None)
        row = [r["policy"], r["against"], r["mean_a"], r["mean_b"], r["diff"], r["ratio"], *ci]
        row += [*cr, r["half_width_ratio"], r["df"], r["n_scenarios"], r["n_seeds"]]
        row += [r["seeds_needed"], r["cells_needed"]]
        out.append(["" if v is None else v for v in row])
    return _csv_text(header, out)


def _save(fig, path: Path) -> None:
    write_atomic(path, lambda p: fig.savefig(p, format="png", dpi=110))


def figures(
    results: list[PolicyResult], agg: dict, policies: list, sset: ScenarioSet, pars, out: Path
) -> list[str]:
    """Figs. 5-8 from the first seed's traces; returns the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = {}
    for r in results:
        first.setdefault(r.policy, r)
    n0 = settle_index(pars.timing.T_s, sset.settle_s)
    written = []
    fig5 = next((s.name for s in sset.scenarios if s.name == "100rpm_50%Tn"), None)
    fig6 = next((s.name for s in sset.scenarios if s.name == "100rpm_50%Tn_Rs+15%"), None)
    thd = next((s.name for s in sset.scenarios if s.thd), None)
    if fig5:
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=False)
        for i, p in enumerate(policies):
            tr = first[p.name].traces[fig5]
            t = tr["t"][n0:]
            if i == 0:
                ax[0].plot(t[:500], tr["theta_e"][n0 : n0 + 500], "k", lw=2, label="true")
            ax[0].plot(t[:500], tr["theta_e_hat"][n0 : n0 + 500], lw=1, label=p.name)
            err = RAD2DEG * position_error(tr["theta_e"][n0:], tr["theta_e_hat"][n0:])
            ax[1].plot(t, err, lw=0.7, label=p.name)
        ax[0].set(ylabel="θ_e (rad)", title="Fig. 5: rotor position at 100 rpm, 0.5 T_n")
        ax[1].set(xlabel="t (s)", ylabel="θ_e − θ̂_e (°e)")
        ax[0].legend(fontsize=7)
        ax[1].legend(fontsize=7)
        fig.tight_layout()
        _save(fig, out / "fig5_position_100rpm.png")
        plt.close(fig)
        written.append("fig5_position_100rpm.png")
    if fig6:
        fig, ax = plt.subplots(figsize=(8, 4))
        for p in policies:
            tr = first[p.name].traces[fig6]
            ax.plot(tr["t"][n0:], tr["T_e"][n0:], lw=0.7, label=p.name)
        ax.set(xlabel="t (s)", ylabel="T_e (N·m)", title="Fig. 6: torque, 100 rpm, R_s +15 %")
        ax.legend(fontsize=7)
        fig.tight_layout()
        _save(fig, out / "fig6_torque_Rs15.png")
        plt.close(fig)
        written.append("fig6_torque_Rs15.png")
    written += _fig7(plt, policies, agg, out)
    if thd:
        spectra = []
        for p in policies:
            tr = first[p.name].traces[thd]
            w = tr["w_e"][n0:]
            f_e = abs(float(np.mean(w))) / (2 * math.pi)
            if f_e * len(w) * pars.timing.T_s >= 1:  # at least one electrical period
                i_a = phase_current_a(tr["i_d"][n0:], tr["i_q"][n0:], tr["theta_e"][n0:])
                spectra.append((p.name, spectrum(i_a, pars.timing.T_s, f_e)))
        if spectra:
            fig, ax = plt.subplots(figsize=(8, 4))
            for name, sp in spectra:
                ax.semilogy(sp.freq_hz, np.maximum(sp.amplitude_a, 1e-6), lw=0.7,
                            label=f"{name} (THD {sp.thd_pct:.1f} %)")  # fmt: skip
            ax.set(xlabel="f (Hz)", ylabel="|I_a| (A)", title="Fig. 8: phase current, 100 rpm, T_n")
            ax.legend(fontsize=7)
            fig.tight_layout()
            _save(fig, out / "fig8_spectrum.png")
            plt.close(fig)
            written.append("fig8_spectrum.png")
    return written


def _fig7(plt, policies, agg: dict, out: Path) -> list[str]:
    """Bars: change of RMS error, ripple and loss against fixed 2 V (mean over seeds), %."""
    base = next((p for p in policies if p.paper == "fixed 2 V"), None)
    others = [p for p in policies if p is not base]
    if base is None or not others:
        return []
    keys = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w")
    ref = agg[base.name]["summary"]
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / len(others)
    for i, p in enumerate(others):
        s = agg[p.name]["summary"]
        imp = [100.0 * (1.0 - s[k][0] / ref[k][0]) for k in keys]
        ax.bar(np.arange(3) + i * width, imp, width, label=p.name)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xticks(np.arange(3) + 0.4 - width / 2, ["RMS pos. error", "torque ripple", "HF loss"])
    ax.set(ylabel="improvement over fixed 2 V (%)", title="Fig. 7: improvement")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, out / "fig7_improvement.png")
    plt.close(fig)
    return ["fig7_improvement.png"]


def write(
    out: str | Path,
    results: list[PolicyResult],
    agg: dict,
    policies: list,
    sset: ScenarioSet,
    pars,
    meta: dict,
    pairs: list[dict],
) -> list[str]:
    """Write every report file into out (pairs: ``comparisons``); returns their names."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "table2.md", table2_markdown(agg, policies, sset, meta))
    write_text_atomic(out / "table2.csv", table2_csv(agg, policies))
    write_text_atomic(out / "scenarios.csv", scenarios_csv(agg, policies, sset))
    write_text_atomic(out / "paired.md", comparisons_markdown(pairs))
    write_text_atomic(out / "paired.csv", comparisons_csv(pairs))
    return [
        "table2.md",
        "table2.csv",
        "scenarios.csv",
        "paired.md",
        "paired.csv",
        *figures(results, agg, policies, sset, pars, out),
    ]
