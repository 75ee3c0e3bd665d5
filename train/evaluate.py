"""Run amplitude policies on the evaluation scenarios and score them (paper 3.4.3-3.4.5).

All scenarios of a set run together as the motors of one closed loop (plant + golden
controller), one run per policy and seed: motor k follows scenario k's profiles, with its R_s
and noise σ_i. Built-in policies and the embedded actor run inside the controller; a float
actor policy is asked every 1 ms for ΔV_h from the controller's observation, exactly as in
training. Same scenarios and
seeds for every policy.

Per scenario (window from settle_s to the end): sim.metrics.summarize (RMS position error
eq. 11 in °e, torque ripple eq. 12 in %, added HF loss in W, THD in %, lock losses, V_h mean and
range, ...) plus ``mean_cost_J``, the mean per-1 ms-step cost J of eq. (5) with the training
reward's weights (train/reward.py), and ``lost`` (the error ever exceeded 45° e in the window).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pirlhfi.sim import loop, scenarios
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.metrics import event_response, settle_index, summarize
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.sim.scenarios import ScenarioSet
from pirlhfi.train import reward as rw
from pirlhfi.train.baselines import Policy

# The THD needs a steady speed; at a constant reference the speed still ripples by up to ±20 %
# at 100 rpm (angle noise through the speed loop), so THD is computed where the speed spread
# (max − min) / mean over the window is below this (sim.metrics.summarize's default is 0.1).
THD_SPEED_SPREAD = 0.5
# Table 2's torque ripple averages the scenarios loaded with at least this share of T_n.
LOADED_PU = 0.25
# The nominal scenario groups: Table 2's mean cost J, the headroom and the validation average
# these (the robust groups are twins of nominal scenarios with a model or noise error).
NOMINAL_GROUPS = ("steady", "dynamic")
# Trace keys kept for the figures (scenarios marked for them, see `figure_scenarios`).
FIGURE_KEYS = ("t", "theta_e", "theta_e_hat", "T_e", "i_d", "i_q", "V_h", "w_e")


@dataclass
class PolicyResult:
    """One policy on one seed: metrics per scenario (in ScenarioSet order) and the traces of
    the figure scenarios ({scenario name: {key: 1-D array}})."""

    policy: str
    seed: int
    rows: list[dict]
    traces: dict = field(default_factory=dict)


def figure_scenarios(sset: ScenarioSet) -> list[str]:
    """Scenarios whose traces are kept: 100 rpm half load (Fig. 5), its R_s +15 % twin
    (Fig. 6), the THD point (Fig. 8)."""
    keep = [s.name for s in sset.scenarios if s.thd]
    keep += [s.name for s in sset.scenarios if s.name.startswith("100rpm_50%Tn")]
    return keep


def mean_cost(
    trace: dict,
    pars: SimPars,
    rp: rw.RewardPars,
    settle_s: float,
    windows: list[tuple[float, float]] | None = None,
) -> dict:
    """The training cost over the window's 1 ms steps (reward.step_costs, one motor's 1-D
    trace): ``mean_cost_J`` (J = w1 θ_err² + w2 ΔT_hf² + w3 P_loss per step, averaged) and the
    means of its terms (``cost_theta``, ``cost_torque``, ``cost_loss``; the carrier's copper and
    iron loss ``carrier_cu_w``, ``carrier_fe_w`` in mode "carrier"). pars: the plant's. With
    ``windows`` ([(t0, t1)] s, sim/scenarios.py windows): ``window_J``, the mean J of the steps
    that start in each, and ``window_steps``, their number (so the step-weighted mean of
    window_J is mean_cost_J)."""
    t = pars.timing
    n_hist = rw.history(rp, t.T_s, t.f_h, t.n_slow)
    n0 = max(settle_index(t.T_s, settle_s), n_hist)
    steps = (trace["T_e"].shape[0] - n0) // t.n_slow
    if steps < 1:
        raise ParameterError(
            f"evaluation window after settle_s = {settle_s} s is shorter than 1 ms"
        )
    end = n0 + steps * t.n_slow
    sig = {k: trace[k][n0 - n_hist : end, None] for k in rw.STEP_KEYS}
    c = rw.step_costs(sig, n_hist, t.n_slow, rp, pars.motor, pars.motor.R_s, t.T_s, t.f_h)
    terms = rw.combine(c["theta_err_sq"], c["dT_hf"], c["P_loss"], 0.0, 0.0, rp)
    out = {k: float(np.mean(terms[k])) for k in ("cost_theta", "cost_torque", "cost_loss")}
    out["mean_cost_J"] = float(np.mean(terms["J"]))
    out["cost_dT_nm"] = float(np.mean(c["dT_hf"]))  # the reward mode's ΔT_hf, mean per step
    if windows is not None:
        J = np.asarray(terms["J"]).reshape(steps)
        start = n0 + t.n_slow * np.arange(steps)  # tick each step starts on
        which = np.searchsorted([round(t1 / t.T_s) for _, t1 in windows[:-1]], start, "right")
        n = np.bincount(which, minlength=len(windows))
        sums = np.bincount(which, weights=J, minlength=len(windows))
        out["window_steps"] = n.tolist()
        out["window_J"] = [float(a / b) if b else None for a, b in zip(sums, n, strict=True)]
    for key, name in (("P_cu", "carrier_cu_w"), ("P_fe", "carrier_fe_w")):
        if key in c:
            out[name] = float(np.mean(c[key]))
    return out


def run_policy(
    policy: Policy,
    sset: ScenarioSet,
    pars: SimPars,
    seed: int,
    rp: rw.RewardPars | None = None,
    progress: bool = True,
    trace_keys: tuple[str, ...] = (),
) -> PolicyResult:
    """Every scenario of sset under one policy and noise seed, each from its start angle, its
    estimate upset applied on its 1 ms step (Scenario.upset); trace_keys: keys kept for every
    scenario (beside the figure scenarios' FIGURE_KEYS)."""
    rp = rp or rw.RewardPars()
    sc = sset.scenarios
    n = len(sc)
    n_slow = pars.timing.n_slow
    ctrl = loop.golden(pars, policy.ctrl, n, policy.model)
    run = ScenarioRun(pars, ctrl, sc, sset.duration, seed)
    if run.n_ticks % n_slow:
        raise ParameterError(f"evaluate: duration {sset.duration} s is not whole 1 ms steps")
    obs = np.zeros((n, 6), dtype=np.int16)
    parts = []
    it = range(run.n_ticks // n_slow)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"{policy.name} seed {seed}", unit="ms", leave=False)
    for _ in it:
        dvh = 0.0
        if policy.act is not None:
            run.runner.observation(obs)
            dvh = np.clip(policy.act(obs), -policy.dv_max, policy.dv_max)
        parts.append(run.advance(n_slow, dvh))
    trace = loop.concat(parts)
    keep = set(figure_scenarios(sset))
    rows, traces = [], {}
    for k, s in enumerate(sc):
        one = {key: (v if v.ndim == 1 else v[:, k]) for key, v in trace.items()}
        pp = scenarios.plant_pars(pars, s)
        row = {"policy": policy.name, "seed": seed, "scenario": s.name, "group": s.group}
        row |= summarize(one, pp, sset.settle_s, thd_max_speed_spread=THD_SPEED_SPREAD)
        win = scenarios.windows(s, sset.settle_s, sset.duration)
        row |= mean_cost(one, pp, rp, sset.settle_s, win)
        row["lost"] = bool(row["lock_losses"] > 0)
        if s.event_s is not None:
            T_s = pars.timing.T_s
            dev, rec = event_response(one["w_m"], one["w_ref"], pars.motor.n_p, T_s, s.event_s)
            row["event_deviation_rpm"], row["event_recovery_ms"] = dev, rec and 1e3 * rec
        rows.append(row)
        if s.name in keep or trace_keys:
            keys = set(FIGURE_KEYS if s.name in keep else ()) | set(trace_keys)
            traces[s.name] = {key: one[key].copy() for key in sorted(keys)}
    return PolicyResult(policy.name, seed, rows, traces)


def evaluate(
    policies: list[Policy],
    sset: ScenarioSet,
    pars: SimPars,
    seeds: list[int],
    rp: rw.RewardPars | None = None,
    progress: bool = True,
) -> list[PolicyResult]:
    """run_policy for every policy and seed (same scenarios and seeds for all)."""
    if not policies or not seeds:
        raise ParameterError("evaluate: need at least one policy and one seed")
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ParameterError(f"evaluate: policy names must be unique, got {names}")
    out = []
    for p in policies:
        for s in seeds:
            out.append(run_policy(p, sset, pars, s, rp, progress))
    return out


def aggregate(results: list[PolicyResult], sset: ScenarioSet, T_n: float) -> dict:
    """Per policy: per-scenario means and standard deviations over the seeds, and the averages
    Table 2 uses. Returns {policy: {"scenarios": {name: {metric: (mean, std)}},
    "summary": {...}}}. Summary (means over seeds of per-seed averages, with the spread):
    rms_pos_err_deg, hf_loss_w, mean_cost_J, cost_dT_nm and the carrier's carrier_cu_w,
    carrier_fe_w (reward mode "carrier") over the nominal scenarios (steady + dynamic);
    torque_ripple_pct over the *steady* scenarios with |mean torque| >= LOADED_PU T_n (N·m),
    where eq. (12)'s ratio to the mean torque means something (in a load step or ramp,
    T_max − T_min is the commanded change); loadstep_deviation_rpm, loadstep_recovery_ms and
    speedstep_recovery_ms: the speed response of the load-step and speed-step scenarios;
    thd_pct at the THD point; lock_losses summed over all scenarios;
    vh_mean, vh_min, vh_max over the nominal scenarios; robust_R_pct / robust_noise_pct: mean
    change of the RMS position error of each robust scenario against its twin, in %."""
    metrics = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w", "mean_cost_J", "thd_pct")
    metrics += ("lock_losses", "vh_mean", "vh_min", "vh_max")
    by_policy: dict[str, list[PolicyResult]] = {}
    for r in results:
        by_policy.setdefault(r.policy, []).append(r)
    nominal = [s.name for s in sset.scenarios if s.group in NOMINAL_GROUPS]
    thd_name = next((s.name for s in sset.scenarios if s.thd), None)
    out = {}
    for pol, runs in by_policy.items():
        per = {}
        for name in sset.names:
            vals = {m: [_row(r, name)[m] for r in runs] for m in metrics}
            per[name] = {m: _mean_std(v) for m, v in vals.items()}
        summ: dict[str, list[float]] = {}
        for r in runs:
            rows = {row["scenario"]: row for row in r.rows}
            nom = [rows[n] for n in nominal if n in rows]
            for m in ("rms_pos_err_deg", "hf_loss_w", "mean_cost_J", "cost_dT_nm"):
                summ.setdefault(m, []).append(float(np.mean([x[m] for x in nom])))
            for m in ("carrier_cu_w", "carrier_fe_w"):
                if all(m in x for x in nom):
                    summ.setdefault(m, []).append(float(np.mean([x[m] for x in nom])))
            for name, key, m in (
                ("loadstep_100rpm", "loadstep_deviation_rpm", "event_deviation_rpm"),
                ("loadstep_100rpm", "loadstep_recovery_ms", "event_recovery_ms"),
                ("step_100-400rpm", "speedstep_recovery_ms", "event_recovery_ms"),
            ):
                if name in rows and rows[name].get(m) is not None:
                    summ.setdefault(key, []).append(float(rows[name][m]))
            steady = [x for x in nom if x["group"] == "steady"]
            loaded = [x for x in steady if abs(x["torque_mean_nm"]) >= LOADED_PU * T_n]
            if loaded:
                tr = float(np.mean([x["torque_ripple_pct"] for x in loaded]))
                summ.setdefault("torque_ripple_pct", []).append(tr)
            summ.setdefault("vh_mean", []).append(float(np.mean([x["vh_mean"] for x in nom])))
            summ.setdefault("vh_min", []).append(float(np.min([x["vh_min"] for x in nom])))
            summ.setdefault("vh_max", []).append(float(np.max([x["vh_max"] for x in nom])))
            summ.setdefault("lock_losses", []).append(sum(x["lock_losses"] for x in r.rows))
            if thd_name is not None:
                summ.setdefault("thd_pct", []).append(rows[thd_name]["thd_pct"])
            for group, key in (("robust-R", "robust_R_pct"), ("robust-noise", "robust_noise_pct")):
                ch = [
                    100.0 * (rows[s.name]["rms_pos_err_deg"] / rows[s.twin]["rms_pos_err_deg"] - 1)
                    for s in sset.scenarios
                    if s.group == group and s.twin in rows
                ]
                if ch:
                    summ.setdefault(key, []).append(float(np.mean(ch)))
        out[pol] = {"scenarios": per, "summary": {m: _mean_std(v) for m, v in summ.items()}}
    return out


def _row(r: PolicyResult, name: str) -> dict:
    return next(row for row in r.rows if row["scenario"] == name)


def _mean_std(values) -> tuple:
    """(mean, std) of the finite values, (None, None) when there are none (e.g. no THD)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return (None, None)
    return (float(np.mean(v)), float(np.std(v)))
