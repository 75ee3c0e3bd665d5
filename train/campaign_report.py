"""The fault campaign's report files from its per-case rows (train/campaign.py case_row):
summary.md and summary.csv (counts and worst values per preset), fig_campaign.png (per case:
the top speed over the runaway bound, the RMS angle error, lock-loss and fault markers),
worst.md (the WORST worst cases, each with the command that replays it), and a replayed case's
figure (``replay_figure``).

Worst first (``severity``): a runaway, then undetected lock losses, then unrecovered ones,
then a load that drives the rotor above the bound in the safe state, then a fault stop, then
the top speed over the bound, then the RMS error.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from pirlhfi.sim import metrics
from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.train.campaign import RUNAWAY_FACTOR, RUNAWAY_RPM

__all__ = ["WORST", "replay_figure", "severity", "summary", "worst", "write"]

WORST = 20
OUTCOMES = ("ok", "recovered", "fault stop", "fault stop, load drives", "unresolved", "runaway")


def _bound(r: dict) -> float:
    return RUNAWAY_FACTOR * r["peak_rpm"] + RUNAWAY_RPM


def severity(r: dict) -> tuple:
    """Sort key of a case row, larger is worse (see the module docstring)."""
    in_fault = r["top_rpm_in_fault"] is not None and r["top_rpm_in_fault"] > _bound(r)
    return (
        int(r["runaway"]), r["undetected"], r["unrecovered"], int(in_fault),
        int(r["fault"] != 0), r["top_rpm"] / _bound(r), r["rms_err_deg"],
    )  # fmt: skip


def worst(rows: list[dict], k: int = WORST) -> list[dict]:
    """The k worst rows, worst first."""
    return sorted(rows, key=severity, reverse=True)[:k]


def summary(rows_by_preset: dict[str, list[dict]]) -> list[dict]:
    """One row per preset: counts of outcomes, lock losses, faults and the worst values."""
    out = []
    for preset, rows in rows_by_preset.items():
        rms = np.array([r["rms_err_deg"] for r in rows])
        over = np.array([r["overshoot_pct"] for r in rows])
        s = {"preset": preset, "cases": len(rows)}
        s |= {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES}
        quiet = [r for r in rows if r["runaway"] and r["true_lock_losses"] == 0]
        s["runaway without lock loss"] = len(quiet)
        s["runaway unavoidable (floor above the bound)"] = sum(
            r["runaway"] and r["unavoidable"] for r in rows
        )
        s["max_above_bound_ms without lock loss"] = max(
            (r["above_bound_ms"] for r in quiet), default=0.0
        )
        s["true_lock_losses"] = sum(r["true_lock_losses"] for r in rows)
        s["cases_with_loss"] = sum(r["true_lock_losses"] > 0 for r in rows)
        s["detected_events"] = sum(r["detected"] for r in rows)
        s["undetected"] = sum(r["undetected"] for r in rows)
        s["unrecovered"] = sum(r["unrecovered"] for r in rows)
        for name in sorted({r["fault_name"] for r in rows if r["fault"]}):
            s[f"fault: {name}"] = sum(r["fault_name"] == name for r in rows)
        s["max_overshoot_rpm"] = max(r["overshoot_rpm"] for r in rows)
        s["max_overshoot_pct"] = float(over.max())
        s["median_overshoot_pct"] = float(np.median(over))
        s["max_above_bound_ms"] = max(r["above_bound_ms"] for r in rows)
        s["max_time_in_fault_s"] = max(r["time_in_fault_s"] for r in rows)
        s["max_top_rpm_in_fault"] = max((r["top_rpm_in_fault"] or 0.0) for r in rows)
        s["median_rms_err_deg"] = float(np.median(rms))
        s["max_rms_err_deg"] = float(rms.max())
        w = worst(rows, 1)[0]
        s["worst_index"] = w["index"]
        out.append(s)
    return out


def _f(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def _table(rows: list[dict]) -> str:
    """The summary rows as a Markdown table, one column per preset, one line per key."""
    keys = list(dict.fromkeys(k for r in rows for k in r if k != "preset"))
    lines = ["| | " + " | ".join(r["preset"] for r in rows) + " |", "|---|" + "---|" * len(rows)]
    lines += ["| " + k + " | " + " | ".join(_f(r.get(k, 0)) for r in rows) + " |" for k in keys]
    return "\n".join(lines)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    keys = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n", restval=0)
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def replay_command(r: dict, out: str) -> str:
    """The command that replays case r of the campaign in folder out."""
    return f"pirlhfi campaign --out {out} --replay {r['preset']}:{r['index']}"


def _worst_md(rows: list[dict], out_name: str, sil: dict | None) -> str:
    lines = [
        f"# The {WORST} worst cases", "",
        "Worst first: runaway, undetected, unrecovered lock losses, the load driving the rotor "
        "above the bound in the safe state, fault stop, top speed over the bound "
        f"{RUNAWAY_FACTOR} × peak + {RUNAWAY_RPM:g} rpm, RMS error. Losses: true / detector "
        "events / undetected / unrecovered. SIL: the case's chunk in C lock-step (`--sil`).", "",
        "| # | case | outcome | fault | peak rpm | top rpm | above bound ms | top rpm in fault "
        "| losses | RMS ° e | SIL | replay |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for i, r in enumerate(worst(rows), 1):
        name = f"{r['preset']}:{r['index']}"
        loss = f"{r['true_lock_losses']}/{r['detected']}/{r['undetected']}/{r['unrecovered']}"
        s = "" if sil is None or name not in sil else sil[name]
        lines.append(
            f"| {i} | {name} | {r['outcome']} | {r['fault_name']} | {r['peak_rpm']:.0f} | "
            f"{r['top_rpm']:.0f} | {r['above_bound_ms']:.1f} | {_f(r['top_rpm_in_fault'])} | "
            f"{loss} | {r['rms_err_deg']:.1f} "
            f"| {s} | `{replay_command(r, out_name)}` |"
        )
    return "\n".join(lines) + "\n"


def _save(fig, path: Path) -> None:
    def save(tmp: Path) -> None:
        fig.savefig(tmp, format="png", dpi=110)

    write_atomic(path, save)


def _figure(rows_by_preset: dict[str, list[dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    x0 = 0
    for preset, rows in rows_by_preset.items():
        x = x0 + np.arange(len(rows))
        ratio = np.array([r["top_rpm"] / _bound(r) for r in rows])
        rms = np.array([r["rms_err_deg"] for r in rows])
        (line,) = ax[0].plot(x, ratio, ".", label=preset)
        ax[1].plot(x, rms, ".", color=line.get_color())
        loss = np.array([r["true_lock_losses"] > 0 for r in rows])
        trip = np.array([r["fault"] != 0 for r in rows])
        in_fault = np.array([(r["top_rpm_in_fault"] or 0.0) / _bound(r) for r in rows])
        ax[1].plot(x[loss], rms[loss], "x", color="k", ms=5)
        ax[0].plot(x[trip], in_fault[trip], "v", mfc="none", color="r", ms=6)
        x0 += len(rows)
    ax[0].axhline(1.0, color="r", lw=0.8)
    ax[0].set(ylabel=f"top speed / ({RUNAWAY_FACTOR} peak + {RUNAWAY_RPM:g} rpm)", yscale="log",
              title="dots: in control (up to a trip); triangles: after a fault trip")  # fmt: skip
    ax[1].set(xlabel="case (presets in order)", ylabel="RMS angle error (° e)", yscale="log")
    ax[0].plot([], [], "v", mfc="none", color="r", label="in the safe state after a trip")
    ax[1].plot([], [], "x", color="k", label="true lock loss")
    ax[0].legend(fontsize=7, ncol=3)
    ax[1].legend(fontsize=7)
    _finish(fig, ax, path)


def _finish(fig, ax, path: Path) -> None:
    """Grid every axis, lay the figure out, write it to path (PNG) and close it."""
    import matplotlib.pyplot as plt

    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def replay_figure(tr: dict, row: dict, n_p: int, path: Path) -> None:
    """Speed and reference, angle error, load and mode of one replayed case ({key: (K,)})."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = tr["t"]
    rpm = 60.0 / (2.0 * math.pi)
    err = np.degrees(metrics.position_error(tr["theta_e"], tr["theta_e_hat"]))
    fig, ax = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(t, tr["w_m"] * rpm, label="speed")
    ax[0].plot(t, tr["w_ref"] / n_p * rpm, "--", label="reference")
    ax[0].axhline(_bound(row), color="r", lw=0.8)
    ax[0].axhline(-_bound(row), color="r", lw=0.8)
    ax[0].set(ylabel="rpm", title=f"{row['preset']}:{row['index']}: {row['outcome']}")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, err)
    ax[1].set(ylabel="angle error (° e)")
    ax[2].plot(t, tr["T_L"])
    ax[2].set(ylabel="load (N·m)")
    ax[3].plot(t, tr["mode"], label="mode")
    ax[3].plot(t, tr["fault"], label="fault code")
    ax[3].plot(t, tr["lock_events"], label="lock events")
    ax[3].set(xlabel="t (s)")
    ax[3].legend(fontsize=7)
    _finish(fig, ax, path)


def write(
    out: str | Path, rows_by_preset: dict[str, list[dict]], meta: dict, sil: dict | None = None
) -> list[str]:
    """summary.md, summary.csv, fig_campaign.png and worst.md in out (sil: {"preset:index":
    the lock-step verdict} for worst.md); their names."""
    out = Path(out)
    rows = [r for rs in rows_by_preset.values() for r in rs]
    s = summary(rows_by_preset)
    head = [
        "# Fault campaign", "",
        f"{meta['n']} cases per preset, noise seed {meta['seed']}, fault supervisor "
        f"{'on' if meta['fault'] else 'off'}; {meta['what']}.", "",
    ]  # fmt: skip
    keys = ("runaway", "undetected", "unresolved", "fault stop, load drives")
    tot = {k: sum(x[k] for x in s) for k in keys}
    checks = [
        "", "Targets (issue 23): "
        f"runaways (speed above {RUNAWAY_FACTOR} × peak + {RUNAWAY_RPM:g} rpm while the "
        f"controller is in control) {tot['runaway']} (target 0); undetected lock losses "
        f"{tot['undetected']} (target 0); lock losses neither recovered nor stopped by a fault "
        f"{tot['unresolved']} (target 0). Fault stops after which the load drove the rotor "
        f"above that bound in the safe state (a holding brake's case, fault.py): "
        f"{tot['fault stop, load drives']}.",
    ]  # fmt: skip
    text = "\n".join(head) + "\n" + _table(s) + "\n" + "\n".join(checks) + "\n"
    write_text_atomic(out / "summary.md", text)
    write_text_atomic(out / "summary.csv", _csv(s))
    write_text_atomic(out / "worst.md", _worst_md(rows, str(out), sil))
    _figure(rows_by_preset, out / "fig_campaign.png")
    return ["summary.md", "summary.csv", "worst.md", "fig_campaign.png"]
