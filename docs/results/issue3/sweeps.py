"""Issue 3 acceptance sweeps of the golden controller; writes the tables and the figure here.

    python docs/results/issue3/sweeps.py [--out DIR] [--seeds N]

1. lock_sweep.{md,csv}: fixed V_h = 2 V, default noisy sensors, presets table1 and lowR,
   speeds {0, 10, 50, 100, 250, 400, 500} rpm x loads {0, 0.5, 1.0} T_n, load as a step (at
   0.3 s) or a ramp (0.3-0.5 s) after a 0.1 s speed ramp; plus speed-reference steps.
   Lock: |theta_err| < 45 °e from 0.15 s to the end; RMS error and torque ripple (eq. 12,
   T_floor = 0.1 T_n) over the steady window 0.6-0.9 s.
2. vh_sweep.{md,csv,png}: V_h = 0.5 ... 4 V at 100 rpm, 0.5 T_n, 4 seeds, window 0.4-1.2 s.
3. robustness.md: R_s +15 % in the plant (the controller keeps the nominal R_s), noise
   std x2, and the quantization cost (noise-free sensors, 12- and 16-bit ADC).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pirlhfi.sim import closed_loop, machine, metrics, presets, profiles
from pirlhfi.sim.atomic import write_bytes_atomic, write_text_atomic
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.params import SimPars

SPEEDS = (0, 10, 50, 100, 250, 400, 500)
LOADS_PU = (0.0, 0.5, 1.0)


def _run_batch(pars, cfgs, speed_rpm, load_nm, duration, seed, overrides=None):
    """Run n motors with per-motor (K, n) speed/load arrays and per-motor cfgs."""
    n = speed_rpm.shape[1]
    r = closed_loop.Runner(pars, CtrlPars(), n, seed, overrides)
    r.cfgs = cfgs
    r.reset(theta_e=0.3)
    K = speed_rpm.shape[0]
    parts = []
    for k0 in range(0, K, 1000):
        k1 = min(K, k0 + 1000)
        parts.append(closed_loop.flatten(r.advance(k1 - k0, speed_rpm[k0:k1], load_nm[k0:k1])))
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}


def _window(x, T_s, t0, t1):
    return x[round(t0 / T_s) : round(t1 / T_s)]


def _table(rows, cols):
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f"{v:.2f}" if isinstance(v, float) else str(v))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def _csv(rows, cols) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def lock_sweep(out: Path, seed: int) -> list[dict]:
    """Fixed 2 V over the operating grid, load steps and ramps, both presets."""
    rows = []
    duration = 0.9
    for preset in tqdm(("table1", "lowR"), desc="lock sweep"):
        pars = SimPars.from_dict(presets.load(preset))
        T_s, T_n = pars.timing.T_s, pars.motor.T_n
        t = np.arange(round(duration / T_s)) * T_s
        points = [(s, lp) for s in SPEEDS for lp in LOADS_PU]
        for kind in ("step", "ramp"):
            sp = np.stack([profiles.ramp(0.0, 0.1, 0.0, s).at(t) for s, _ in points], axis=1)
            if kind == "step":
                ld = [profiles.step(0.3, 0.0, lp * T_n).at(t) for _, lp in points]
            else:
                ld = [profiles.ramp(0.3, 0.5, 0.0, lp * T_n).at(t) for _, lp in points]
            ld = np.stack(ld, axis=1)
            cfgs = build_cfg(CtrlPars(), pars, len(points))
            tr = _run_batch(pars, cfgs, sp, ld, duration, seed)
            rows += _lock_rows(tr, pars, preset, kind, points)
        # speed-reference steps at 0.5 T_n: 0 -> 100 -> 250 -> 500 -> 0 rpm and 0 -> 500
        seqs = {
            "speed steps 0-100-250-500-0": "step:0.1:0:100,step:0.3:100:250,step:0.5:250:500,"
            "step:0.7:500:0",
            "speed step 0-500": "step:0.1:0:500",
        }
        sp = np.stack([profiles.parse(s).at(t) for s in seqs.values()], axis=1)
        ld = np.full(sp.shape, 0.5 * T_n)
        tr = _run_batch(pars, build_cfg(CtrlPars(), pars, len(seqs)), sp, ld, duration, seed)
        err = metrics.position_error(tr["theta_e"], tr["theta_e_hat"])
        for j, name in enumerate(seqs):
            e = np.degrees(_window(err[:, j], T_s, 0.15, duration))
            rows.append(
                {
                    "preset": preset, "profile": name, "rpm": "-", "load_pu": 0.5,
                    "v_margin_V": "-", "lock": "held" if np.max(np.abs(e)) < 45 else "LOST",
                    "lock_losses": metrics.lock_losses(np.radians(e))[0],
                    "max_err_deg": float(np.max(np.abs(e))),
                    "rms_err_deg": float(np.sqrt(np.mean(e**2))),
                    "torque_ripple_pct": "-", "speed_rpm": "-",
                }
            )  # fmt: skip
    cols = ["preset", "profile", "rpm", "load_pu", "v_margin_V", "lock", "lock_losses"]
    cols += ["max_err_deg", "rms_err_deg", "torque_ripple_pct", "speed_rpm"]
    write_text_atomic(out / "lock_sweep.csv", _csv(rows, cols))
    held = sum(r["lock"] == "held" for r in rows)
    text = [
        "# Lock sweep, fixed V_h = 2 V, default sensors (issue 3)",
        "",
        f"Generated by `python docs/results/issue3/sweeps.py` (seed {seed}). Speed ramps 0 -> rpm "
        "over 0-0.1 s; the load steps at 0.3 s or ramps over 0.3-0.5 s. lock: |theta_err| < 45 °e "
        "over 0.15-0.9 s; max_err over that span; rms_err and torque ripple (eq. 12, T_floor "
        "0.1 T_n) over the steady window 0.6-0.9 s. v_margin_V: steady-state headroom of the "
        "linear SVPWM limit with the 2 V carrier (sim/machine.py voltage_margin); negative = the "
        "48 V bus cannot hold the point. speed_rpm: mean speed reached in the steady window; "
        "under table1 at T_n above ~210 rpm the current loop runs into the voltage limit (a "
        "circle of V_dc/sqrt3 - V_h, so the carrier always fits): the drive slows to ~210 rpm "
        "and keeps the lock. Torque ripple at zero load is relative to T_floor = 1 N·m; it is "
        "set by the sensor noise through the observer and speed loop, not by the carrier (see "
        "vh_sweep.md, carrier_torque_pp_nm).",
        "",
        f"Lock held in {held} of {len(rows)} runs.",
        "",
        _table(rows, cols),
        "",
    ]
    write_text_atomic(out / "lock_sweep.md", "\n".join(text))
    return rows


def _lock_rows(tr, pars, preset, kind, points):
    T_s, T_n = pars.timing.T_s, pars.motor.T_n
    err = metrics.position_error(tr["theta_e"], tr["theta_e_hat"])
    rows = []
    for j, (s, lp) in enumerate(points):
        e = np.degrees(_window(err[:, j], T_s, 0.15, 0.9))
        es = np.degrees(_window(err[:, j], T_s, 0.6, 0.9))
        te = _window(tr["T_e"][:, j], T_s, 0.6, 0.9)
        wm = _window(tr["w_m"][:, j], T_s, 0.6, 0.9)
        rows.append(
            {
                "preset": preset, "profile": f"load {kind}", "rpm": s, "load_pu": lp,
                "v_margin_V": float(machine.voltage_margin(pars, s, lp * T_n)),
                "lock": "held" if np.max(np.abs(e)) < 45 else "LOST",
                "lock_losses": metrics.lock_losses(np.radians(e))[0],
                "max_err_deg": float(np.max(np.abs(e))),
                "rms_err_deg": float(np.sqrt(np.mean(es**2))),
                "torque_ripple_pct": metrics.torque_ripple_pct(te, 0.1 * T_n),
                "speed_rpm": float(np.mean(wm) * 60 / (2 * math.pi)),
            }
        )  # fmt: skip
    return rows


def _steady_runs(pars, cps, seeds, duration=1.2, overrides=None, rpm=100.0, load_pu=0.5):
    """Each CtrlPars in cps on len(seeds) motors (one seed stream each): speed ramp to rpm over
    0-0.05 s, load ramp to load_pu T_n over 0.1-0.2 s."""
    T_s = pars.timing.T_s
    n = len(cps) * len(seeds)
    t = np.arange(round(duration / T_s)) * T_s
    sp = np.repeat(profiles.ramp(0.0, 0.05, 0.0, rpm).at(t)[:, None], n, axis=1)
    ld = np.repeat(profiles.ramp(0.1, 0.2, 0.0, load_pu * pars.motor.T_n).at(t)[:, None], n, axis=1)
    cfgs = np.concatenate([build_cfg(cp, pars, len(seeds)) for cp in cps])
    return _run_batch(pars, cfgs, sp, ld, duration, seeds[0], overrides)


def vh_sweep(out: Path, n_seeds: int) -> list[dict]:
    """RMS error, torque ripple and HF loss against a fixed V_h at 100 rpm, 0.5 T_n."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pars = SimPars()
    T_s, f_h, T_n = pars.timing.T_s, pars.timing.f_h, pars.motor.T_n
    vhs = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
    seeds = list(range(n_seeds))
    tr = _steady_runs(pars, [CtrlPars(vh_fixed=v) for v in vhs], seeds)
    rows = []
    for i, v in enumerate(tqdm(vhs, desc="V_h sweep")):
        cols = slice(i * n_seeds, (i + 1) * n_seeds)
        w = {k: _window(tr[k][:, cols], T_s, 0.4, 1.2) for k in ("theta_e", "theta_e_hat")}
        w |= {k: _window(tr[k][:, cols], T_s, 0.4, 1.2) for k in ("T_e", "i_d", "i_q")}
        rms = metrics.rms_position_error_deg(w["theta_e"], w["theta_e_hat"])
        err = metrics.position_error(w["theta_e"], w["theta_e_hat"])
        held = int(np.sum(np.max(np.abs(err), axis=0) < math.radians(45)))
        ripple = metrics.torque_ripple_pct(w["T_e"], 0.1 * T_n)
        loss = metrics.hf_loss_w(w["i_d"], w["i_q"], pars.motor.R_s, T_s, f_h)
        hf_pp = metrics.hf_torque_ripple(w["T_e"], T_s, f_h)
        t = np.arange(w["T_e"].shape[0])[:, None] * T_s
        coherent = 2 * np.abs(np.mean(w["T_e"] * np.exp(-2j * np.pi * f_h * t), axis=0))
        rows.append(
            {
                "V_h_V": v,
                "lock_held": f"{held}/{n_seeds}",
                "rms_err_deg": float(np.mean(rms)), "rms_err_std": float(np.std(rms)),
                "torque_ripple_pct": float(np.mean(ripple)),
                "hf_torque_pp_nm": float(np.mean(hf_pp)),
                "carrier_torque_pp_nm": float(np.mean(2 * coherent)),
                "hf_loss_w": float(np.mean(loss)),
            }
        )  # fmt: skip
    cols = ["V_h_V", "lock_held", "rms_err_deg", "rms_err_std", "torque_ripple_pct"]
    cols += ["hf_torque_pp_nm", "carrier_torque_pp_nm", "hf_loss_w"]
    write_text_atomic(out / "vh_sweep.csv", _csv(rows, cols))
    text = [
        "# V_h sweep at 100 rpm, 0.5 T_n (issue 3)",
        "",
        f"Fixed V_h, default sensors, {n_seeds} seeds (mean; rms_err_std = spread over seeds), "
        "window 0.4-1.2 s. torque_ripple_pct: eq. (12) with T_floor 0.1 T_n; hf_torque_pp_nm: "
        "peak-to-peak of the carrier-band torque (noise included); carrier_torque_pp_nm: twice the "
        "amplitude of the torque component at exactly f_h (lock-in over the window: the part "
        "the carrier itself causes, sensor-noise torque averages out); hf_loss_w: 1.5 R_s mean(i_dh^2 + i_qh^2) of "
        "the true currents' carrier band (sim/metrics.py).",
        "",
        _table(rows, cols),
        "",
        "![V_h sweep](vh_sweep.png)",
        "",
    ]
    write_text_atomic(out / "vh_sweep.md", "\n".join(text))
    fig, ax = plt.subplots(1, 4, figsize=(14, 3.2))
    x = [r["V_h_V"] for r in rows]
    ax[0].errorbar(x, [r["rms_err_deg"] for r in rows], [r["rms_err_std"] for r in rows])
    ax[0].set(xlabel="V_h (V)", ylabel="RMS position error (°e)")
    ax[1].plot(x, [r["torque_ripple_pct"] for r in rows], "o-")
    ax[1].set(xlabel="V_h (V)", ylabel="torque ripple eq. (12) (%)")
    ax[2].plot(x, [r["carrier_torque_pp_nm"] for r in rows], "o-")
    ax[2].set(xlabel="V_h (V)", ylabel="carrier torque ripple p-p (N·m)")
    ax[3].plot(x, [r["hf_loss_w"] for r in rows], "o-")
    ax[3].set(xlabel="V_h (V)", ylabel="added HF loss (W)")
    for a in ax:
        a.grid(True, alpha=0.3)
    for a in (ax[0], ax[1], ax[3]):
        a.set_yscale("log")
    lost = [r["V_h_V"] for r in rows if r["lock_held"] != f"{n_seeds}/{n_seeds}"]
    if lost:
        for a in ax:
            a.axvspan(min(x) - 0.1, max(lost) + 0.25, color="red", alpha=0.08)
        ax[0].text(min(x), ax[0].get_ylim()[1] * 0.5, "lock lost\n(some seeds)", fontsize=8)
    fig.suptitle("Fixed V_h at 100 rpm, 0.5 T_n: the trade-off the agent learns")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, metadata={"Software": None})
    plt.close(fig)
    write_bytes_atomic(out / "vh_sweep.png", buf.getvalue())
    return rows


def robustness(out: Path, n_seeds: int) -> list[dict]:
    """R_s +15 %, noise x2, and the quantization floor, at 100 rpm, 0.5 T_n, 2 V."""
    from dataclasses import replace

    base = SimPars()
    seeds = list(range(n_seeds))
    sig = base.sensors.sigma_i
    cases = {
        "nominal": (base, None),
        "R_s +15 % (plant)": (base, {"R_s": 1.15 * base.motor.R_s}),
        "noise std x2": (base, {"sigma_i": 2 * sig}),
        "R_s +15 % and noise x2": (base, {"R_s": 1.15 * base.motor.R_s, "sigma_i": 2 * sig}),
        "noise-free sensors, 12-bit ADC": (base, {"sigma_i": 0.0}),
        "noise-free sensors, 16-bit ADC": (
            base.with_changes(sensors=replace(base.sensors, adc_bits=16)),
            {"sigma_i": 0.0},
        ),
    }
    rows = []
    for name, (pars, ov) in tqdm(cases.items(), desc="robustness"):
        tr = _steady_runs(pars, [CtrlPars()], seeds, overrides=ov)
        T_s = pars.timing.T_s
        rms = metrics.rms_position_error_deg(
            _window(tr["theta_e"], T_s, 0.4, 1.2), _window(tr["theta_e_hat"], T_s, 0.4, 1.2)
        )
        rows.append({"case": name, "rms_err_deg": float(np.mean(rms)), "std": float(np.std(rms))})
    ref = rows[0]["rms_err_deg"]
    for r in rows:
        r["change_pct"] = 100.0 * (r["rms_err_deg"] / ref - 1.0)
    cols = ["case", "rms_err_deg", "std", "change_pct"]
    text = [
        "# Robustness and quantization cost, fixed V_h = 2 V, 100 rpm, 0.5 T_n (issue 3)",
        "",
        f"{n_seeds} seeds, window 0.4-1.2 s; the controller always uses the nominal Table 1 "
        "parameters. The noise-free rows are the floor of the fixed-point controller plus ADC "
        "quantization (12 bit: LSB 48.8 mA; 16 bit: 3.1 mA).",
        "",
        _table(rows, cols),
        "",
    ]
    write_text_atomic(out / "robustness.md", "\n".join(text))
    write_text_atomic(out / "robustness.csv", _csv(rows, cols))
    return rows


def main(argv=None) -> int:
    """Run all three sweeps and print their tables' paths."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(Path(__file__).parent))
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--only", choices=("lock", "vh", "robust"), default=None)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.only in (None, "lock"):
        lock_sweep(out, seed=0)
    if a.only in (None, "vh"):
        vh_sweep(out, a.seeds)
    if a.only in (None, "robust"):
        robustness(out, a.seeds)
    print(f"tables written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
