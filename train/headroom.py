"""How much an adaptive carrier amplitude can gain at most on a drive, before any training.

On the evaluation suite (sim/scenarios.py), with the training cost J (reward.py, the
configuration's reward) and the same noise seeds for every policy:

- **J(V_h) for constants** on a grid (``HeadroomOptions.grid``, 0.5-4 V in 0.25 V steps): each
  constant is the golden controller's policy fixed; J per scenario is the mean over the seeds.
- **The per-scenario oracle**: the best constant of each scenario (an amplitude law that knew the
  operating point and the cost exactly, restricted to constants per scenario).
- **The per-window oracle**: the best constant of each window of each scenario (the scored span
  cut at the breakpoints of its speed and load profiles, sim/scenarios.py windows: a steady
  scenario is one window, a step or a ramp's end starts a new one), the scenario's J the
  step-weighted mean of its windows' J, each from that constant's own run. It is what a law of
  the operating point could gain on the dynamic scenarios too; it leaves out the transient of
  a change of V_h at a window's edge (a few ms of the HFI demodulation against windows of
  50-500 ms), so it is an estimate, not a run.
- **The best single constant**: the grid value with the least mean J over the scenarios.
- **A tuned schedule**: the controller's heuristic law V_h = V_a + V_i min(|i_q|/I_n, 1)
  − V_w min(|ω̂|/ω_n, 1) (clipped to [vh_min, vh_max]; V_i, V_w of either sign), its three
  parameters fitted by Nelder-Mead (scipy) to the mean J over ``fit_episodes`` episodes drawn
  from the *training* distribution (train/training_set.py, common random numbers), then
  evaluated on the evaluation suite like every other policy.

The means run over the nominal scenarios (steady and dynamic: the set Table 2's mean cost J
averages; the robustness twins are left out). headroom = (J_best constant − J_oracle) /
J_best constant: the most a law of the operating point can gain over the simplest answer
(``window_headroom``: the same with the per-window oracle).

**Selection and scoring on disjoint noise seeds.** The best constant and the oracle are a
minimum over the grid; picked and scored on the same seeds, each minimum also picks the noise
that happened to favour a constant, and its J is biased low (by the order of the seed-to-seed
noise, which is of the order of the headroom). So all three are *selected* on
``HeadroomOptions.select_seeds`` and *scored* on ``HeadroomOptions.seeds`` (disjoint; the
schedule is fitted on the training distribution with ``fit_seed``, also disjoint from the
scoring seeds). Every row is compared with the best constant by a paired 95 % interval over
the nominal scenarios × scoring seeds (train/paired.py), and each oracle also with the tuned
schedule (``oracles_vs_schedule``: does a constant per scenario or window beat it?). The old in-sample numbers (both
picked on the scoring seeds) stay in the result as ``same_seeds``: their difference from the
disjoint ones is the selection bias. Few selection seeds pick noisily (an honestly scored but
worse best constant, a larger headroom): pick on as many seeds as are scored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.train import reward as rw
from pirlhfi.train.baselines import Policy
from pirlhfi.train.evaluate import NOMINAL_GROUPS, run_policy
from pirlhfi.train.paired import paired
from pirlhfi.train.training_set import training_set

__all__ = ["HeadroomOptions", "constant_costs", "fit_schedule", "headroom", "markdown"]
__all__ += ["oracle_cells", "select", "window_oracle"]

GRID = tuple(float(v) for v in np.arange(0.5, 4.0 + 1e-9, 0.25))


@dataclass(frozen=True)
class HeadroomOptions:
    """What the headroom analysis runs (see the module docstring)."""

    grid: tuple[float, ...] = GRID  # constant amplitudes, V
    seeds: tuple[int, ...] = (0, 1)  # noise seeds every row is scored on
    select_seeds: tuple[int, ...] = (2, 3)  # the best constant and oracle are picked on these
    quick: bool = False  # the quick scenario subset instead of the full suite
    fit_episodes: int = 64  # training-distribution episodes the schedule is fitted on
    fit_seed: int = 12345  # their seed (profiles and sensor noise)
    fit_maxfev: int = 150  # Nelder-Mead cost evaluations
    policies: tuple[str, ...] = field(default=("vesc",))  # also evaluated: built-in laws

    def __post_init__(self) -> None:
        if len(self.grid) < 2 or any(not (math.isfinite(v) and v > 0) for v in self.grid):
            raise ParameterError(f"headroom: grid needs >= 2 positive amplitudes, got {self.grid}")
        if not self.seeds or not self.select_seeds:
            raise ParameterError("headroom: need at least one seed and one selection seed")
        if set(self.seeds) & {*self.select_seeds, self.fit_seed}:
            raise ParameterError(
                f"headroom: scoring seeds {self.seeds} must be disjoint from the selection seeds "
                f"{self.select_seeds} and the fit seed {self.fit_seed}"
            )
        if self.fit_episodes < 1 or self.fit_maxfev < 1:
            raise ParameterError("headroom: fit_episodes and fit_maxfev must be >= 1")


ORACLES = ("per-scenario oracle", "per-window oracle")
"""The rows that are constants picked per scenario or per window on the selection seeds."""


def _nominal(sset: scenarios.ScenarioSet) -> np.ndarray:
    return np.array([s.group in NOMINAL_GROUPS for s in sset.scenarios])


def _runs(policy: Policy, sset, pars, seeds, rp) -> list[list[dict]]:
    return [run_policy(policy, sset, pars, s, rp, progress=False).rows for s in seeds]


def _cells(runs: list[list[dict]], key: str) -> np.ndarray:
    """rows[key] per scenario and seed, (S, K)."""
    return np.array([[row[key] for row in rows] for rows in runs]).T


def _window_cells(runs: list[list[dict]]) -> list[np.ndarray]:
    """Per scenario, window_J per seed and window (K, W_s); a window without steps as 0."""
    n_s = len(runs[0])
    return [
        np.array([[0.0 if j is None else j for j in rows[k]["window_J"]] for rows in runs])
        for k in range(n_s)
    ]


def constant_costs(
    pars: SimPars, ctrl: CtrlPars, rp: rw.RewardPars, sset, grid, seeds, progress: bool = True
) -> dict[str, np.ndarray]:
    """Per grid value and scenario (G, S), means over the seeds: mean_cost_J, its terms
    (cost_theta, cost_torque, cost_loss), rms_pos_err_deg and lock_losses (summed); and
    ``J_cells``, mean_cost_J per grid value, scenario and seed (G, S, K); ``window_cells``, per
    scenario the window_J per grid value, seed and window (G, K, W_s), and ``window_steps``,
    per scenario the steps of each window (W_s,)."""
    from tqdm import tqdm

    keys = ("mean_cost_J", "cost_theta", "cost_torque", "cost_loss", "rms_pos_err_deg")
    out = {k: [] for k in (*keys, "lock_losses", "J_cells")}
    windows = []
    for v in tqdm(grid, desc="constants", unit="V_h", disable=not progress):
        p = Policy(f"fixed {v:g} V", ctrl.with_changes(policy="fixed", vh_fixed=v))
        runs = _runs(p, sset, pars, seeds, rp)
        for k in keys:
            out[k].append(_cells(runs, k).mean(axis=1))
        out["lock_losses"].append(_cells(runs, "lock_losses").sum(axis=1))
        out["J_cells"].append(_cells(runs, "mean_cost_J"))
        windows.append(_window_cells(runs))
        steps = [np.array(row["window_steps"]) for row in runs[0]]
    res = {k: np.array(v) for k, v in out.items()}
    res["window_cells"] = [np.array([w[k] for w in windows]) for k in range(len(steps))]
    res["window_steps"] = steps
    return res


def select(J: np.ndarray, nominal: np.ndarray) -> tuple[int, np.ndarray]:
    """From J (G, S) on the selection seeds: the best constant's grid index (least mean over
    the nominal scenarios) and each scenario's best grid index (S,)."""
    return int(np.argmin(J[:, nominal].mean(axis=1))), np.argmin(J, axis=0)


def oracle_cells(J_cells: np.ndarray, oracle_g: np.ndarray) -> np.ndarray:
    """The oracle's J per scenario and seed (S, K): scenario k's cells of constant oracle_g[k]
    in J_cells (G, S, K)."""
    return J_cells[oracle_g, np.arange(J_cells.shape[1])]


def window_oracle(
    sel: list[np.ndarray], score: list[np.ndarray], steps: list[np.ndarray]
) -> tuple[np.ndarray, list[list[int]]]:
    """The per-window oracle from constant_costs' window_cells on the selection seeds (``sel``)
    and on the scoring seeds (``score``), per scenario (G, K, W_s), and window_steps: each
    window's best grid index on the selection seeds, and per scenario and scoring seed the
    step-weighted mean over the windows of that constant's window J, (S, K)."""
    cells, picks = [], []
    for js, jc, n in zip(sel, score, steps, strict=True):
        g = np.argmin(js.mean(axis=1), axis=0)  # (W,)
        per_window = jc[g, :, np.arange(len(g))]  # (W, K)
        cells.append((n[:, None] * per_window).sum(axis=0) / n.sum())
        picks.append(g.tolist())
    return np.array(cells), picks


def _schedule(ctrl: CtrlPars, x) -> CtrlPars:
    va = float(np.clip(x[0], ctrl.vh_min, ctrl.vh_max))
    vi, vw = (float(np.clip(v, -16.0, 16.0)) for v in x[1:])
    return ctrl.with_changes(policy="heuristic", heur_va=va, heur_vi=vi, heur_vw=vw)


def fit_schedule(
    pars: SimPars,
    ctrl: CtrlPars,
    rp: rw.RewardPars,
    train_set,
    start_vh: float,
    seed: int,
    maxfev: int,
    progress: bool = True,
) -> dict:
    """Fit (V_a, V_i, V_w) of the heuristic law to the mean J over the training-distribution
    set (one noise seed: common random numbers), Nelder-Mead from (start_vh, 0, 0) with initial
    steps of 0.5 V. Returns the parameters (V), the fitted mean J and the evaluation count."""
    from scipy.optimize import minimize
    from tqdm import tqdm

    bar = tqdm(total=maxfev, desc="schedule fit", unit="eval", disable=not progress)

    def cost(x) -> float:
        bar.update()
        p = Policy("schedule", _schedule(ctrl, x))
        rows = run_policy(p, train_set, pars, seed, rp, progress=False).rows
        return float(np.mean([r["mean_cost_J"] for r in rows]))

    x0 = np.array([start_vh, 0.0, 0.0])
    simplex = x0 + np.vstack([np.zeros(3), 0.5 * np.eye(3)])
    opts = {"maxfev": maxfev, "initial_simplex": simplex, "xatol": 0.02, "fatol": 1e-4}
    res = minimize(cost, x0, method="Nelder-Mead", options=opts)
    bar.close()
    cp = _schedule(ctrl, res.x)
    return {
        "heur_va": cp.heur_va,
        "heur_vi": cp.heur_vi,
        "heur_vw": cp.heur_vw,
        "train_mean_cost_J": float(res.fun),
        "evaluations": int(res.nfev),
        "ctrl": cp,
    }


def headroom(pars: SimPars, ctrl: CtrlPars, env, o: HeadroomOptions, progress: bool = True) -> dict:
    """The analysis of the module docstring on the drive pars, the controller tuning ctrl and
    the training distribution and reward of env (an env.EnvConfig): a JSON-able result (every
    number; per-scenario arrays in scenario order, per grid value in grid order)."""
    from pirlhfi.train.baselines import train_policy

    rp = env.reward
    sset = scenarios.quick(pars, ctrl) if o.quick else scenarios.full(pars, ctrl)
    nom = _nominal(sset)
    grid = np.array(o.grid)
    c = constant_costs(pars, ctrl, rp, sset, grid, o.seeds, progress)
    J, cells = c["mean_cost_J"], c["J_cells"]  # (G, S), (G, S, K) on the scoring seeds
    c_sel = constant_costs(pars, ctrl, rp, sset, grid, o.select_seeds, progress)
    J_sel = c_sel["mean_cost_J"]
    mean_J = J[:, nom].mean(axis=1)
    g_best, oracle_g = select(J_sel, nom)
    J_oracle_s = oracle_cells(cells, oracle_g).mean(axis=1)
    w_cells, w_picks = window_oracle(c_sel["window_cells"], c["window_cells"], c["window_steps"])
    J_window_s = w_cells.mean(axis=1)
    train_set = training_set(pars, ctrl, env, o.fit_episodes, o.fit_seed)
    fit = fit_schedule(pars, ctrl, rp, train_set, float(grid[g_best]), o.fit_seed,
                       o.fit_maxfev, progress)  # fmt: skip
    laws = {"tuned schedule": Policy("tuned schedule", fit.pop("ctrl"))}
    laws |= {name: train_policy(name, ctrl) for name in o.policies}
    law_cells = {}
    for name, p in laws.items():
        law_cells[name] = _cells(_runs(p, sset, pars, o.seeds, rp), "mean_cost_J")
    J_best = float(mean_J[g_best])
    rows = {"per-scenario oracle": oracle_cells(cells, oracle_g), "per-window oracle": w_cells}
    rows |= law_cells
    g2 = np.flatnonzero(grid == 2.0)
    if g2.size:
        rows["fixed 2 V"] = cells[g2[0]]
    vs_best = {k: paired(v[nom], cells[g_best][nom]) for k, v in rows.items()}
    sched_cells = law_cells["tuned schedule"][nom]
    vs_schedule = {k: paired(rows[k][nom], sched_cells) for k in ORACLES}
    g_in, oracle_in = select(J, nom)  # picked on the scoring seeds themselves: biased low
    J_oracle_in = float(np.min(J, axis=0)[nom].mean())
    return {
        "scenarios": sset.names,
        "nominal": nom.tolist(),
        "groups": [s.group for s in sset.scenarios],
        "seeds": list(o.seeds),
        "select_seeds": list(o.select_seeds),
        "grid_V": grid.tolist(),
        "reward": {"hf": rp.hf, "w1": rp.w1, "w2": rp.w2, "w3": rp.w3},
        "J": J.tolist(),
        "J_cells": cells.tolist(),
        "J_select": J_sel.tolist(),
        "terms": {k: c[k].tolist() for k in ("cost_theta", "cost_torque", "cost_loss")},
        "rms_pos_err_deg": c["rms_pos_err_deg"].tolist(),
        "lock_losses": c["lock_losses"].tolist(),
        "mean_J_per_constant": mean_J.tolist(),
        "best_constant_V": float(grid[g_best]),
        "best_constant_J": J_best,
        "oracle_V": grid[oracle_g].tolist(),
        "oracle_J_per_scenario": J_oracle_s.tolist(),
        "oracle_J": float(J_oracle_s[nom].mean()),
        "headroom": (J_best - float(J_oracle_s[nom].mean())) / J_best,
        "window_steps": [n.tolist() for n in c["window_steps"]],
        "window_oracle_V": [grid[g].tolist() for g in w_picks],
        "window_oracle_J_per_scenario": J_window_s.tolist(),
        "window_oracle_J": float(J_window_s[nom].mean()),
        "window_headroom": (J_best - float(J_window_s[nom].mean())) / J_best,
        "same_seeds": {
            "best_constant_V": float(grid[g_in]),
            "best_constant_J": float(mean_J[g_in]),
            "oracle_V": grid[oracle_in].tolist(),
            "oracle_J": J_oracle_in,
            "headroom": (float(mean_J[g_in]) - J_oracle_in) / float(mean_J[g_in]),
        },
        "vs_best_constant": vs_best,
        "oracles_vs_schedule": vs_schedule,
        "schedule": fit,
        "laws_J_per_scenario": {k: v.mean(axis=1).tolist() for k, v in law_cells.items()},
        "laws_J_cells": {k: v.tolist() for k, v in law_cells.items()},
        "laws_J": {k: float(np.mean(v[nom])) for k, v in law_cells.items()},
        "fixed_2V_J": float(mean_J[g2[0]]) if g2.size else None,
        "fit_episodes": o.fit_episodes,
        "fit_seed": o.fit_seed,
        "quick": o.quick,
    }


def _interval(p: dict) -> str:
    """Table cells of a paired comparison (train/paired.py): the difference in %, its 95 %
    interval, the half-width, the seeds a ±0.5 % half-width needs."""
    if p["ci_ratio"] is None:
        return f"{100 * p['ratio']:+.1f} % | – (one seed) | – | – |"
    lo, hi = (100 * x for x in p["ci_ratio"])
    need = "> 100,000" if p["seeds_needed"] is None else str(p["seeds_needed"])
    return (f"{100 * p['ratio']:+.2f} % | [{lo:+.2f}, {hi:+.2f}] % "
            f"| {100 * p['half_width_ratio']:.2f} % | {need} |")  # fmt: skip


def markdown(r: dict, title: str) -> str:
    """The result as Markdown: the summary table with the paired intervals against the best
    constant, the in-sample (same-seed) numbers beside, and J per scenario."""
    jb = r["best_constant_J"]
    s = r["schedule"]
    vs = r["vs_best_constant"]
    names = {
        "per-scenario oracle": "per-scenario oracle (best constant of each scenario)",
        "per-window oracle": "per-window oracle (best constant of each window of each scenario)",
        "tuned schedule": (
            f"tuned schedule (V_a {s['heur_va']:.2f} V, V_i {s['heur_vi']:+.2f} V, "
            f"V_w {s['heur_vw']:+.2f} V; {s['evaluations']} fit evaluations)"
        ),
        "fixed 2 V": "fixed 2 V (the paper's baseline)",
    }
    nom = sum(r["nominal"])
    subset = "the quick subset" if r["quick"] else "the full suite"
    lines = [
        f"# Headroom: {title}",
        "",
        f"Cost: reward mode `{r['reward']['hf']}` (w1 {r['reward']['w1']:g}, w2 "
        f"{r['reward']['w2']:g}, w3 {r['reward']['w3']:g}); means over the {nom} nominal "
        f"scenarios (steady + dynamic) of {subset}. The best constant and the oracle are "
        f"picked on noise seeds {r['select_seeds']}, every row is scored on seeds {r['seeds']}. "
        f"Differences from the best constant are paired over the {nom} scenarios × "
        f"{len(r['seeds'])} seeds, with their 95 % interval (train/paired.py, stratified by "
        "scenario) and the seeds a half-width of 0.5 % of J would need at the observed variance.",
        "",
        "| policy | mean J | vs best constant | 95 % interval | half-width | seeds for ±0.5 % |",
        "|---|---|---|---|---|---|",
        f"| {names['per-scenario oracle']} | {r['oracle_J']:.4f} | "
        f"{_interval(vs['per-scenario oracle'])}",
        f"| {names['per-window oracle']} | {r['window_oracle_J']:.4f} | "
        f"{_interval(vs['per-window oracle'])}",
        f"| best constant ({r['best_constant_V']:g} V) | {jb:.4f} | – | – | – | – |",
    ]
    for name, j in r["laws_J"].items():
        lines.append(f"| {names.get(name, name)} | {j:.4f} | {_interval(vs[name])}")
    if r["fixed_2V_J"] is not None:
        row = f"| {names['fixed 2 V']} | {r['fixed_2V_J']:.4f} | {_interval(vs['fixed 2 V'])}"
        lines.append(row)
    lines += [
        "",
        "Each oracle against the tuned schedule, paired over the same cells (negative: the "
        "oracle's J is lower):",
        "",
        "| oracle | mean J | vs tuned schedule | 95 % interval | half-width | seeds for ±0.5 % |",
        "|---|---|---|---|---|---|",
    ]
    for name, p in r["oracles_vs_schedule"].items():
        lines.append(f"| {name} | {p['mean_a']:.4f} | {_interval(p)}")
    ss = r["same_seeds"]
    bias = (ss["oracle_J"] - r["oracle_J"]) / jb
    lines += [
        "",
        f"**Headroom** (best constant − oracle) / best constant: **{100 * r['headroom']:.1f} %** "
        f"per scenario, **{100 * r['window_headroom']:.1f} %** per window (the windows: the "
        "scored span cut at the breakpoints of the scenario's speed and load profiles).",
        "",
        f"Picked on the scoring seeds themselves (in-sample): best constant "
        f"{ss['best_constant_V']:g} V, J {ss['best_constant_J']:.4f}; oracle J "
        f"{ss['oracle_J']:.4f}; headroom {100 * ss['headroom']:.1f} %. The oracle's selection "
        f"bias, (in-sample − disjoint) / best constant: {100 * bias:+.2f} %.",
        "",
        "| scenario | group | oracle V_h (V) | J oracle | per-window oracle V_h (V) | "
        "J per-window oracle | J best constant | J tuned schedule |",
        "|---|---|---|---|---|---|---|---|",
    ]
    g = r["grid_V"].index(r["best_constant_V"])
    sched = r["laws_J_per_scenario"]["tuned schedule"]
    for k, name in enumerate(r["scenarios"]):
        lines.append(
            f"| {name} | {r['groups'][k]} | {r['oracle_V'][k]:g} | "
            f"{r['oracle_J_per_scenario'][k]:.3f} | "
            f"{', '.join(f'{v:g}' for v in r['window_oracle_V'][k])} | "
            f"{r['window_oracle_J_per_scenario'][k]:.3f} | {r['J'][g][k]:.3f} | {sched[k]:.3f} |"
        )
    return "\n".join([*lines, ""])


def figure(r: dict, path: Path, title: str) -> None:
    """J(V_h) per steady scenario (one panel per load level, a curve per speed, the optimum
    marked) and the mean over the nominal scenarios with the best constant marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid, J = np.array(r["grid_V"]), np.array(r["J"])
    steady = [k for k, g in enumerate(r["groups"]) if g == "steady"]
    bands = {"no load": (0, 1), "half load": (1, 60), "near rated load": (60, 101)}

    def band(name: str) -> str:
        pct = int(name.split("_")[1].removesuffix("%Tn"))
        return next(b for b, (lo, hi) in bands.items() if lo <= pct < hi)

    fig, axes = plt.subplots(1, len(bands) + 1, figsize=(4.2 * (len(bands) + 1), 3.6))
    for ax, b in zip(axes, bands, strict=False):
        ks = [k for k in steady if band(r["scenarios"][k]) == b]
        for k in ks:
            (line,) = ax.plot(grid, J[:, k], label=r["scenarios"][k].replace("_", " "))
            j = int(np.argmin(J[:, k]))
            ax.plot(grid[j], J[j, k], "o", color=line.get_color())
        if ks:
            lo = float(np.min(J[:, ks]))
            ax.set_ylim(0.8 * lo, 2.5 * lo + 0.5)
            ax.legend(fontsize=6)
        ax.set_title(f"steady, {b} (dot: each one's optimum)")
        ax.set_xlabel("V_h (V)")
        ax.set_ylabel("mean cost J")
    ax = axes[-1]
    mean = np.array(r["mean_J_per_constant"])
    ax.plot(grid, mean, "k-", label="constant")
    ax.axhline(r["oracle_J"], color="g", ls="--", label="per-scenario oracle")
    for name, j in r["laws_J"].items():
        ax.axhline(j, ls=":", label=name, color="tab:orange" if "schedule" in name else "tab:red")
    ax.plot(r["best_constant_V"], r["best_constant_J"], "ko")
    ax.set_ylim(0.8 * r["oracle_J"], 2.0 * r["best_constant_J"])
    ax.set_title(f"mean over nominal scenarios ({100 * r['headroom']:.1f} % headroom)")
    ax.set_xlabel("V_h (V)")
    ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
