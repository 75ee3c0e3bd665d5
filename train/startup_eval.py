"""The start-up, lock-loss and handover evaluation: the ``start`` and ``range`` scenario sets
(sim/scenarios.py) on one plant with the golden controller (train/evaluate.py run_policy:
every scenario a motor of one closed loop), scored per scenario from the traces.

Per start: polarity right (the estimate is within 90° e of the rotor when the start-up pulses
end), the pulses' duration, the time to lock (the error stays within LOCK_TOL_DEG to the end),
the largest rotation backward (the commanded direction is forward), the lock-loss events the
controller counted. Per range scenario: true lock losses (``lock_loss_entries``: from in lock, |θ_err| <
LOCK_TOL_DEG, to out of lock, |θ_err| > 45° e, after LOSS_FROM_S; an error that swings
around 45° during one loss counts once), detected ones (the controller's events), undetected
ones (no event, nor a fault trip when the trace records ``fault``, within DETECT_WINDOW_S
of the entry), the largest applied V_h in the EMF mode, the top speed, and the
RMS error per speed band (SPEED_BANDS_RPM); for the provoked lock loss the time to detection
and to recovery (back within LOCK_TOL_DEG to the end).

A fault trip (sim/fw_ref/fault.py) ends the controller's part of a trace: in the safe state the
observers are stopped, so there is no lock to lose. The range scores (and the speed bands) run
over the trace up to the first trip (``until_trip``); a range row names the trip (``fault_name``,
``t_fault_s``) and the top speed after it (``top_rpm_in_fault``: the load, not the drive, turns
the rotor then; ``top_rpm`` is the top speed before it). train/campaign.py scores its cases the same way.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from pirlhfi.sim import metrics, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.fw_ref import ctrl as fw_ctrl
from pirlhfi.sim.fw_ref import fault
from pirlhfi.sim.params import SimPars
from pirlhfi.train.baselines import Policy
from pirlhfi.train.evaluate import run_policy

__all__ = ["LOCK_TOL_DEG", "SPEED_BANDS_RPM", "evaluate", "lock_loss_entries", "range_row"]
__all__ += ["start_row", "until_trip"]

LOCK_TOL_DEG = 20.0  # ° e: locked once the error stays within this
LOSS_FROM_S = 0.05  # s: true lock losses count from here (the start is scored apart)
DETECT_WINDOW_S = 0.2  # s: a true lock loss is detected when an event follows within this
SPEED_BANDS_RPM = (0.0, 50.0, 150.0, 250.0, 400.0, 700.0, 1200.0, 2100.0)
KEYS = ("theta_e", "theta_e_hat", "w_e", "mode", "lock_events", "V_h", "w_m", "blend", "fault")


def _err(tr: dict) -> np.ndarray:
    return metrics.position_error(tr["theta_e"], tr["theta_e_hat"])


def start_row(tr: dict, T_s: float) -> dict:
    """The start metrics of one trace (see the module docstring)."""
    err = _err(tr)
    running = np.flatnonzero(tr["mode"] != fw_ctrl.DETECT)
    # the trace holds the estimate each tick used: the start-up's own is used from the tick
    # after the one that completed the pulses
    k = min(int(running[0]) + 1, len(err) - 1) if running.size else len(err) - 1
    ttl = metrics.time_to_lock(err, T_s, LOCK_TOL_DEG)
    return {
        "polarity_ok": bool(abs(err[k]) < math.pi / 2),
        "detect_ms": 1e3 * k * T_s,
        "err_at_detect_deg": math.degrees(err[k]),
        "time_to_lock_ms": None if ttl is None else 1e3 * ttl,
        "wrong_way_deg": metrics.wrong_way_deg(tr["theta_e"], 1.0),
        "lock_events": int(tr["lock_events"][-1]),
        "final_err_deg": math.degrees(err[-1]),
    }


def lock_loss_entries(err: np.ndarray, k0: int) -> np.ndarray:
    """Ticks (from k0) where the error (rad) goes from in lock (|err| < LOCK_TOL_DEG) to out
    of lock (|err| > 45° e), the state before k0 taken as in lock: a hysteresis, so one loss
    whose error swings around 45° counts once."""
    a = np.abs(err)
    out: list[int] = []
    locked = True
    for k in range(k0, len(a)):
        if locked and a[k] > math.radians(45.0):
            out.append(k)
            locked = False
        elif not locked and a[k] < math.radians(LOCK_TOL_DEG):
            locked = True
    return np.array(out, dtype=np.int64)


def until_trip(tr: dict) -> tuple[dict, int | None]:
    """The trace {key: (K,)} up to and including the first tick with a fault code, and that
    tick (None, the whole trace: no trip, or no ``fault`` in the trace)."""
    trips = np.flatnonzero(tr["fault"] != 0) if "fault" in tr else np.array([], dtype=np.int64)
    if not trips.size:
        return tr, None
    kf = int(trips[0])
    return {k: v[: kf + 1] for k, v in tr.items()}, kf


def _rpm(w_m: np.ndarray) -> np.ndarray:
    return np.abs(w_m) * 60.0 / (2.0 * math.pi)


def range_row(tr: dict, sc: scenarios.Scenario, T_s: float) -> dict:
    """The range metrics of one trace (see the module docstring), scored up to the first
    fault trip."""
    full = tr
    tr, kf = until_trip(full)
    err = _err(tr)
    k0 = metrics.settle_index(T_s, LOSS_FROM_S)
    entries = lock_loss_entries(err, k0)
    events = np.flatnonzero(np.diff(tr["lock_events"]) > 0) + 1
    win = round(DETECT_WINDOW_S / T_s)
    acts = events
    if "fault" in tr:  # a fault trip is an action on the loss too
        acts = np.union1d(events, np.flatnonzero(np.diff(tr["fault"], prepend=0) != 0))
    undetected = sum(not np.any((acts >= e - win) & (acts <= e + win)) for e in entries)
    emf = tr["mode"] == fw_ctrl.EMF
    k_top = len(full["w_m"]) if kf is None else max(kf, 1)  # a trip on tick 0 keeps tick 0
    row = {
        "true_lock_losses": int(entries.size),
        "detected": int(tr["lock_events"][-1]),
        "undetected": int(undetected),
        "vh_emf_max_v": float(tr["V_h"][emf].max()) if emf.any() else None,
        "emf_share": float(np.mean(emf)),
        "top_rpm": float(np.max(_rpm(full["w_m"][:k_top]))),
        "rms_err_deg": float(np.degrees(np.sqrt(np.mean(err[k0:] ** 2)))),
        "fault_name": fault.NAMES[0 if kf is None else int(full["fault"][kf])],
        "t_fault_s": None if kf is None else kf * T_s,
        "top_rpm_in_fault": None if kf is None else float(np.max(_rpm(full["w_m"][kf:]))),
    }
    if sc.upset_s is not None:
        k_up = metrics.settle_index(T_s, sc.upset_s)
        after = events[events >= k_up]
        row["detect_ms"] = None if after.size == 0 else 1e3 * float(after[0] - k_up) * T_s
        rec = metrics.time_to_lock(err, T_s, LOCK_TOL_DEG, sc.upset_s)
        row["recovery_ms"] = None if rec is None else 1e3 * rec
        row["peak_err_deg"] = float(np.degrees(np.max(np.abs(err[k_up:]))))
    return row


def _bands(traces: list[dict], n_p: int) -> list[dict]:
    """RMS error per speed band over the given traces (from LOSS_FROM_S up to a trip)."""
    edges = np.array(SPEED_BANDS_RPM) * n_p * 2.0 * math.pi / 60.0
    errs = np.concatenate([_err(tr) for tr in traces])
    w = np.concatenate([tr["w_e"] for tr in traces])
    rows = []
    bands = metrics.band_rms_deg(errs, w, edges)
    for (lo, hi), (rms, n) in zip(itertools.pairwise(SPEED_BANDS_RPM), bands, strict=True):
        rows.append({"rpm_lo": lo, "rpm_hi": hi, "rms_err_deg": rms, "samples": n})
    return rows


def evaluate(pars: SimPars, ctrl: CtrlPars, seed: int = 0, progress: bool = True) -> dict:
    """Both sets on the plant pars with the golden controller tuned by ctrl: {"start": rows,
    "range": rows, "bands": rows (the no-load and the loaded ramp)}; each row also names its
    scenario, group, start angle and load."""
    T_s = pars.timing.T_s
    policy = Policy("drive", ctrl)
    out: dict = {}
    for name, sset in (
        ("start", scenarios.start(pars, ctrl)),
        ("range", scenarios.speed_range(pars, ctrl)),
    ):
        res = run_policy(policy, sset, pars, seed, progress=progress, trace_keys=KEYS)
        rows = []
        for sc in sset.scenarios:
            tr = {
                k: v[: len(res.traces[sc.name]["theta_e"])] for k, v in res.traces[sc.name].items()
            }
            row = {"scenario": sc.name, "group": sc.group, "theta0_deg": sc.theta0_deg}
            row["load"] = sc.load
            row |= start_row(tr, T_s) if name == "start" else range_row(tr, sc, T_s)
            rows.append(row)
        out[name] = rows
        if name == "range":
            ramps = [
                until_trip(res.traces[s.name])[0]
                for s in sset.scenarios
                if s.name.startswith("ramp_")
            ]
            out["bands"] = _bands(
                [
                    {k: v[metrics.settle_index(T_s, LOSS_FROM_S) :] for k, v in t.items()}
                    for t in ramps
                ],
                pars.motor.n_p,
            )
    return out
