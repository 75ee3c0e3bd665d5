"""The start-up / lock-loss / handover report: tables (Markdown, CSV) and a figure of
train/startup_eval.py results for one or more plants.

Files (atomically) in the output folder: ``startup.md`` (per plant: the start angle -> time
to lock and backward rotation table at no load and half load, the range scenarios, the RMS
error per speed band), ``start.csv``, ``range.csv``, ``bands.csv`` (every row, with the plant
name), ``fig_start.png`` (time to lock and backward rotation over the start angle).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.train.startup_eval import LOCK_TOL_DEG

__all__ = ["markdown", "write"]


def _f(v, digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _by_load(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(r["load"], []).append(r)
    return out


def markdown(results: dict[str, dict], meta: dict) -> str:
    """The report text of {plant name: startup_eval.evaluate result}."""
    lines = [
        "# Start-up, lock loss and back-EMF handover",
        "",
        f"Golden controller on the plant named in each section ({meta.get('what', '')}); "
        f"seed {meta.get('seed', 0)}. Time to lock: from t = 0 until the position error stays "
        f"within ±{LOCK_TOL_DEG:g}° e to the end; backward: the largest rotation against the "
        "commanded (forward) direction, ° e; polarity: the estimate within 90° e of the rotor "
        "when the start-up pulses end. Half load is on the shaft from t = 0.",
        "",
    ]
    for plant, res in results.items():
        start = res["start"]
        loads = _by_load(start)
        ok = sum(r["polarity_ok"] for r in start)
        lines += [f"## {plant}", ""]
        lines.append(
            f"Polarity right in {ok}/{len(start)} starts; pulses end after "
            f"{max(r['detect_ms'] for r in start):.1f} ms; time to lock at most "
            f"{_f(_max(r['time_to_lock_ms'] for r in start))} ms; backward rotation at most "
            f"{max(r['wrong_way_deg'] for r in start):.1f}° e; lock-loss events "
            f"{sum(r['lock_events'] for r in start)}."
        )
        lines.append("")
        head = "| start angle (° e) |"
        rule = "|---|"
        for load in loads:
            head += f" load {load} N·m: polarity | time to lock (ms) | backward (° e) |"
            rule += "---|---|---|"
        lines += [head, rule]
        for rows in zip(*loads.values(), strict=True):
            line = f"| {rows[0]['theta0_deg']:g} |"
            for r in rows:
                line += f" {_f(r['polarity_ok'])} | {_f(r['time_to_lock_ms'])} |"
                line += f" {_f(r['wrong_way_deg'])} |"
            lines.append(line)
        lines += [
            "",
            "| scenario | true lock losses | detected | undetected | V_h in EMF mode (max, V) "
            "| EMF share | top rpm | RMS error (° e) | detection (ms) | recovery (ms) "
            "| fault trip (s) | top rpm after the trip |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in res["range"]:
            lines.append(
                f"| {r['scenario']} | {r['true_lock_losses']} | {r['detected']} | "
                f"{r['undetected']} | {_f(r['vh_emf_max_v'], 2)} | {_f(r['emf_share'], 2)} | "
                f"{_f(r['top_rpm'], 0)} | {_f(r['rms_err_deg'], 2)} | "
                f"{_f(r.get('detect_ms'))} | {_f(r.get('recovery_ms'))} | {_trip(r)} | "
                f"{_f(r.get('top_rpm_in_fault'), 0)} |"
            )
        lines += ["", "| speed band (rpm) | RMS error (° e) | samples |", "|---|---|---|"]
        for b in res["bands"]:
            lines.append(
                f"| {b['rpm_lo']:g}-{b['rpm_hi']:g} | {_f(b['rms_err_deg'], 2)} | {b['samples']} |"
            )
        lines.append("")
    return "\n".join(lines)


def _trip(r: dict) -> str:
    """The range row's fault trip: its name and time, or –."""
    if r.get("t_fault_s") is None:
        return "–"
    return f"{r['fault_name']} at {r['t_fault_s']:.3f}"


def _max(values):
    v = [x for x in values if x is not None]
    return max(v) if v else None


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    keys = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def _figure(results: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for plant, res in results.items():
        for load, rows in _by_load(res["start"]).items():
            a = [r["theta0_deg"] for r in rows]
            ttl = [np.nan if r["time_to_lock_ms"] is None else r["time_to_lock_ms"] for r in rows]
            ls = "-" if float(rows[0]["load"].split(":")[-1]) == 0 else "--"
            ax[0].plot(a, ttl, ls, marker=".", label=f"{plant}, {load} N·m")
            ax[1].plot(a, [r["wrong_way_deg"] for r in rows], ls, marker=".")
    ax[0].set(xlabel="start angle (° e)", ylabel="time to lock (ms)")
    ax[1].set(xlabel="start angle (° e)", ylabel="backward rotation (° e)")
    for a in ax:
        a.grid(alpha=0.3)
        a.set_xticks(range(0, 360, 45))
    ax[0].legend(fontsize=7)
    fig.tight_layout()

    def save(tmp: Path) -> None:
        fig.savefig(tmp, format="png", dpi=120)

    write_atomic(path, save)
    plt.close(fig)


def write(out: str | Path, results: dict[str, dict], meta: dict) -> list[str]:
    """Write the report files of {plant name: startup_eval.evaluate result}; their names."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "startup.md", markdown(results, meta))
    for name in ("start", "range", "bands"):
        rows = [{"plant": p, **r} for p, res in results.items() for r in res[name]]
        write_text_atomic(out / f"{name}.csv", _csv(rows))
    _figure(results, out / "fig_start.png")
    return ["startup.md", "start.csv", "range.csv", "bands.csv", "fig_start.png"]
