"""Issue 5, item 5: PIRL vs standard RL, the observation ablation, Fig. 4, Table 2, the claims.

Usage (from the repository root, in the project's venv):

    python docs/results/issue5/run_experiment.py train      # every training run (resumable)
    python docs/results/issue5/run_experiment.py evaluate   # baselines + every actor, full suite
    python docs/results/issue5/run_experiment.py probe      # reward terms vs V_h, actor rollouts
    python docs/results/issue5/run_experiment.py bench      # pirlhfi bench train / latency runs
    python docs/results/issue5/run_experiment.py report     # figures + CSVs of this folder
    python docs/results/issue5/run_experiment.py all        # all of them in order

Training output goes to runs/issue5/<name>/ (git-ignored; checkpoints live there), the
evaluation to runs/issue5/evaluate/; only small CSVs and PNGs are written into this folder.
Every run is seeded (DDPGConfig.seed = the environment's reset seed), so the same machine
reproduces the same weights; wall times depend on the machine's load, which is recorded
(os.getloadavg) before and after each run in runs/issue5/<name>/load.json.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RUNS = Path("runs/issue5")
PRESET = "table1"
MAIN_SEEDS = (0, 1, 2, 3, 4)
ABLATION_SEEDS = (0, 1, 2)
WORKERS = 2  # one run per core


@dataclass(frozen=True)
class RunSpec:
    """One training run: algorithm, seed, observation mode, updates per transition."""

    algo: str
    seed: int
    obs: str = "paper+vh"
    upt: float = 1.0
    stop: bool = True  # stop when Algorithm 1's rule fires (else train to the budget)
    episodes: int = 4000  # budget

    @property
    def name(self) -> str:
        """Folder name under runs/issue5/."""
        tag = "" if self.obs == "paper+vh" else "_obs5"
        tag += "" if self.upt == 1.0 else f"_upt{self.upt:g}"
        tag += "" if self.stop else f"_full{self.episodes}"
        return f"{self.algo}{tag}_s{self.seed}"


def run_specs() -> list[RunSpec]:
    """Every training run, in the order they are started: the main comparison first (PIRL and
    RL interleaved per seed), then the 5-entry observation ablation, then PIRL at 0.25 updates
    per transition (the speed lever of the benchmark section), then PIRL and RL trained past
    the rule to a 2000-episode budget (what longer training changes; exploration and learning
    rates anneal over that budget)."""
    specs = [RunSpec(a, s) for s in MAIN_SEEDS for a in ("pirl", "rl")]
    specs += [RunSpec(a, s, obs="paper") for s in ABLATION_SEEDS for a in ("pirl", "rl")]
    specs += [RunSpec("pirl", s, upt=0.25) for s in (0, 1)]
    specs += [RunSpec(a, s, stop=False, episodes=2000) for s in (0, 1, 2) for a in ("pirl", "rl")]
    return specs


def train_one(spec: RunSpec) -> dict:
    """One run to the paper's budget (4000 episodes) or Algorithm 1's convergence rule, in a
    worker process; resumes a killed run from its checkpoint."""
    from pirlhfi.sim import presets
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.params import SimPars
    from pirlhfi.train import checkpoint, env
    from pirlhfi.train.ddpg import DDPGConfig, train

    out = RUNS / spec.name
    if (out / "result.json").is_file():
        return json.loads((out / "result.json").read_text())
    pars = SimPars.from_dict(presets.load(PRESET))
    env_cfg = env.EnvConfig(obs=spec.obs)
    cfg = DDPGConfig(
        algo=spec.algo,
        seed=spec.seed,
        episodes=spec.episodes,
        updates_per_transition=spec.upt,
        stop_at_convergence=spec.stop,
    )

    def make_env(num_envs: int, lam: float):
        return env.make_env(num_envs, lam, config=env_cfg, pars=pars)

    load_before = os.getloadavg()
    t0 = time.time()
    resume = checkpoint.exists(out / "checkpoint")
    meta = {"preset": PRESET, "obs": spec.obs}
    result = train(cfg, make_env, out, resume=resume, progress=False, env_meta=meta)
    load = {
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
        "cpu_count": os.cpu_count(),
        "started_unix": t0,
        "process_wall_s": time.time() - t0,
    }
    write_text_atomic(out / "load.json", json.dumps(load, indent=1) + "\n")
    return result


def stage_train(names: list[str] | None = None) -> None:
    """Every run of run_specs() (or those named), WORKERS at a time."""
    specs = [s for s in run_specs() if names is None or s.name in names]
    RUNS.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(WORKERS, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(train_one, s): s for s in specs}
        for f in as_completed(futures):
            r = f.result()
            print(
                f"[train] {futures[f].name}: {r['episodes']} episodes, converged at "
                f"{r['converged_at_episode']} ({r['converged_wall_s']} s), wall {r['wall_s']:.0f} s",
                flush=True,
            )


def is_main(spec: RunSpec) -> bool:
    """Part of the main PIRL vs RL comparison (default observation, 1 update/transition,
    stopped by the rule)."""
    return spec.obs == "paper+vh" and spec.upt == 1.0 and spec.stop


def group_of(spec: RunSpec) -> str:
    """Label of the seeds' group a run is aggregated in."""
    label = {"pirl": "PIRL", "rl": "standard RL"}[spec.algo]
    label += " (obs + V_h)" if spec.obs == "paper+vh" else " (paper obs, no V_h)"
    label += "" if spec.upt == 1.0 else f", {spec.upt:g} upd/transition"
    return label + ("" if spec.stop else f", full {spec.episodes}-episode budget")


def eval_groups() -> dict[str, list[str]]:
    """Evaluation folder under runs/issue5/ -> the policies evaluated together there: the
    baselines with every main actor; the ablation and speed-lever actors; the long runs."""
    specs = run_specs()
    return {
        "evaluate": ["fixed", "heuristic", "vesc"]
        + [f"actor:{RUNS / s.name}" for s in specs if is_main(s)],
        "evaluate_extra": [f"actor:{RUNS / s.name}" for s in specs if s.stop and not is_main(s)],
        "evaluate_long": [f"actor:{RUNS / s.name}" for s in specs if not s.stop],
    }


def stage_evaluate(folders: list[str] | None = None) -> None:
    """The full evaluation suite (3 noise seeds) for each group of eval_groups() (or those
    named); a group whose results.json exists is kept."""
    from pirlhfi.sim import presets
    from pirlhfi.sim.params import SimPars
    from pirlhfi.train import evaluate

    pars = SimPars.from_dict(presets.load(PRESET))
    for folder, policies in eval_groups().items():
        if (folders and folder not in folders) or (RUNS / folder / "results.json").is_file():
            continue
        evaluate.run_suite(
            policies,
            pars,
            quick=False,
            seeds=[0, 1, 2],
            out=RUNS / folder,
            meta={"preset": PRESET},
            progress=True,
        )


PROBE_TERMS = ("reward", "J", "cost_theta", "cost_torque", "cost_loss", "cost_residual")


def residual_vs_vh(seed: int = 100, motors: int = 256) -> dict:
    """What the physics residual depends on: 256 motors of the training distribution, each at its
    initial V_h (uniform 0.5-4 V) held constant (ΔV_h = 0) for one episode (300 steps, λ = 0.1).
    Returns "bins": per 0.5 V bin of V_h the mean of every reward term per step (lock-loss steps
    left out), and "corr": the correlation over all steps of the residual term with V_h and
    with θ_err² (rad²)."""
    from pirlhfi.train import env

    envs = env.make_env(motors, 0.1, config=env.EnvConfig(obs="paper+vh"))
    envs.reset(seed=seed)
    keys = (*PROBE_TERMS, "V_h", "theta_err_sq", "lock_lost")
    samples: dict[str, list] = {k: [] for k in keys}
    zero = np.zeros((motors, 1), dtype=np.float32)
    for _ in range(envs.config.n_steps):
        _, _, _, _, info = envs.step(zero)
        for k in samples:
            samples[k].append(np.asarray(info[k], dtype=np.float64))
    envs.close()
    arr = {k: np.concatenate(v) for k, v in samples.items()}
    kept = ~arr["lock_lost"].astype(bool)
    edges = np.arange(0.5, 4.01, 0.5)
    rows = []
    for lo, hi in itertools.pairwise(edges):
        sel = (arr["V_h"] >= lo) & (arr["V_h"] < hi + (1e-9 if hi == edges[-1] else 0.0)) & kept
        row = {"vh_lo": float(lo), "vh_hi": float(hi), "steps": int(sel.sum())}
        row |= {k: float(np.mean(arr[k][sel])) if sel.any() else None for k in PROBE_TERMS}
        rows.append(row)
    res = arr["cost_residual"][kept]
    corr = {k: float(np.corrcoef(arr[k][kept], res)[0, 1]) for k in ("V_h", "theta_err_sq", "J")}
    return {"bins": rows, "corr": corr}


def actor_rollout(spec: RunSpec, seed: int = 1000, motors: int = 16, episodes: int = 4) -> dict:
    """A trained actor (no exploration noise) in the training environment with λ = 0.1 for
    every algorithm, so the residual it leaves is measured the same way: mean V_h, its 5-95 %
    range, the mean per-step reward terms, lock losses."""
    import torch

    from pirlhfi.train import actor_io, env

    actor, _ = actor_io.load_actor(RUNS / spec.name)
    envs = env.make_env(motors, 0.1, config=env.EnvConfig(obs=spec.obs))
    obs, _ = envs.reset(seed=seed)
    vh, terms, locks = [], {k: [] for k in PROBE_TERMS}, 0
    with torch.no_grad():
        for _ in range(episodes * envs.config.n_steps):
            act = actor(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()
            obs, _, _, _, info = envs.step(act)
            vh.append(info["V_h"].copy())
            locks += int(np.sum(info["lock_lost"]))
            for k in PROBE_TERMS:
                terms[k].append(np.asarray(info[k], dtype=np.float64))
    envs.close()
    v = np.concatenate(vh)
    row = {"run": spec.name, "group": group_of(spec), "algo": spec.algo, "seed": spec.seed}
    row |= {"vh_mean": float(v.mean()), "vh_p5": float(np.percentile(v, 5))}
    row |= {"vh_p95": float(np.percentile(v, 95)), "lock_losses": locks}
    row |= {k: float(np.mean(np.concatenate(terms[k]))) for k in PROBE_TERMS}
    return row


def residual_cost(motors: int = 16, steps: int = 300, seed: int = 7) -> dict:
    """Time of the physics residual (reward.voltage_residuals on one 1 ms step of 10 ticks ×
    16 motors) against one env step, both in ms, medians of ``steps`` calls; the share of the
    training wall time per vector step comes from the main PIRL runs' result.json."""
    from pirlhfi.sim.params import MotorPars
    from pirlhfi.train import env
    from pirlhfi.train import reward as rw

    envs = env.make_env(motors, 0.1)
    envs.reset(seed=seed)
    zero = np.zeros((motors, 1), dtype=np.float32)
    t_env = []
    for _ in range(steps):
        t0 = time.perf_counter()
        envs.step(zero)
        t_env.append(time.perf_counter() - t0)
    envs.close()
    rng = np.random.default_rng(seed)
    i = rng.normal(size=(11, motors))
    v, w = rng.normal(size=(10, motors)), rng.normal(size=(10, motors))
    t_res = []
    for _ in range(steps):
        t0 = time.perf_counter()
        rw.voltage_residuals(i, i, v, v, w, MotorPars(), 1e-4)
        t_res.append(time.perf_counter() - t0)
    return {
        "env_step_ms": 1e3 * float(np.median(t_env)),
        "residual_ms": 1e3 * float(np.median(t_res)),
    }


def stage_probe() -> None:
    """residual_vs_vh and every trained actor's rollout, as JSON in runs/issue5/probe.json."""
    from tqdm import tqdm

    from pirlhfi.sim.atomic import write_text_atomic

    specs = [s for s in run_specs() if (RUNS / s.name / "actor.safetensors").is_file()]
    out = {"residual_vs_vh": residual_vs_vh(), "residual_cost": residual_cost()}
    out["rollouts"] = [actor_rollout(s) for s in tqdm(specs, desc="rollouts")]
    write_text_atomic(RUNS / "probe.json", json.dumps(out, indent=1) + "\n")


# The benchmark runs quoted in README.md: `pirlhfi bench ...` arguments -> JSON in this folder.
TRAIN_BENCH = [
    "train", "--env-factory", "pirlhfi.train.env:make_env", "--num-envs", "16",
    "--learning-starts", "10000", "--window", "50", "--episodes", "400", "--reward", "-1000",
]  # fmt: skip
BENCHES = {
    "bench_train_r1100_w20.json": [*TRAIN_BENCH, "--reward", "-1100", "--window", "20"],
    "bench_train_r1000.json": TRAIN_BENCH,
    "bench_train_r1000_upt025.json": [*TRAIN_BENCH, "--updates-per-transition", "0.25"],
    "bench_latency_150mhz.json": ["latency", "--clock-mhz", "150"],
}


def stage_bench() -> None:
    """Run each benchmark of BENCHES once (one after the other) and keep its JSON here, with
    the load average before it ran. The latency bench reports "pass": false (its 18 µs budget
    is missed), so exit codes are not checked."""
    from pirlhfi.cli import main as cli_main
    from pirlhfi.sim.atomic import write_text_atomic

    for name, argv in BENCHES.items():
        load = os.getloadavg()
        cli_main(["bench", *argv, "--out", str(RUNS / name)])
        result = json.loads((RUNS / name).read_text())
        result["loadavg_before"] = load
        write_text_atomic(HERE / name, json.dumps(result, indent=1) + "\n")


# ---- report: everything below reads runs/issue5/ and writes into this folder ----------------


def _read_log(name: str) -> dict[str, np.ndarray]:
    with open(RUNS / name / "train_log.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("episode", "reward", "mean_V_h")}


def _write_csv(path: Path, rows: list[dict]) -> None:
    from pirlhfi.sim.atomic import write_atomic

    def save(p: Path) -> None:
        with open(p, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            for r in rows:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})

    write_atomic(path, save)


def _ms(values) -> str:
    """'mean ± std' (std over the values, ddof 0) of the finite values, '–' if none."""
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return "–"
    mean = _sig(v.mean(), 3)
    return f"{mean} ± {_sig(v.std(), 2)}" if v.size > 1 else mean


def _sig(x: float, digits: int) -> str:
    """x to ``digits`` significant digits, never in exponent notation."""
    return np.format_float_positional(x, precision=digits, fractional=False, trim="-")


def _md_table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return [*out, ""]


def training_rows(specs: list[RunSpec]) -> list[dict]:
    """Per finished run: episodes and wall time at convergence, final reward and V_h (mean over
    the last 100 episodes, and the reward's standard deviation there), the machine load."""
    rows = []
    for s in specs:
        res = json.loads((RUNS / s.name / "result.json").read_text())
        load_path = RUNS / s.name / "load.json"
        load = json.loads(load_path.read_text()) if load_path.is_file() else {}
        log = _read_log(s.name)
        rows.append(
            {
                "run": s.name,
                "group": group_of(s),
                "algo": s.algo,
                "obs": s.obs,
                "updates_per_transition": s.upt,
                "seed": s.seed,
                "episodes": res["episodes"],
                "converged_at_episode": res["converged_at_episode"],
                "converged_wall_s": res["converged_wall_s"],
                "wall_s": res["wall_s"],
                "final_reward_mean": float(np.mean(log["reward"][-100:])),
                "final_reward_std": float(np.std(log["reward"][-100:])),
                "final_vh_mean": float(np.mean(log["mean_V_h"][-100:])),
                "loadavg1_before": load.get("loadavg_before", [None])[0],
                "loadavg1_after": load.get("loadavg_after", [None])[0],
            }
        )
    return rows


def _smooth(x: np.ndarray, k: int = 20) -> np.ndarray:
    """Trailing mean over the last k episodes (fewer at the start)."""
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - k, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def _band(ax, logs: list[dict], key: str, label: str, color: str) -> None:
    """Mean over the runs still going at each episode, min-max band, each run's end marked."""
    n = max(len(log[key]) for log in logs)
    curves = np.full((len(logs), n), np.nan)
    for i, log in enumerate(logs):
        curves[i, : len(log[key])] = _smooth(log[key])
    ep = np.arange(1, n + 1)
    ax.plot(ep, np.nanmean(curves, axis=0), color=color, lw=1.5, label=label)
    ax.fill_between(ep, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0), color=color,
                    alpha=0.2, lw=0)  # fmt: skip
    for log in logs:
        ax.axvline(len(log[key]), color=color, lw=0.6, ls=":")


def figures(specs: list[RunSpec]) -> None:
    """fig4_reward.png (main runs), fig_ablation_obs.png, fig_long_runs.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pirlhfi.sim.atomic import write_atomic

    def save(fig, name: str) -> None:
        write_atomic(HERE / name, lambda p: fig.savefig(p, format="png", dpi=100))
        plt.close(fig)

    colors = {"pirl": "tab:blue", "rl": "tab:red"}
    main = [s for s in specs if is_main(s)]
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for algo, label in (("pirl", "PIRL (λ = 0.1)"), ("rl", "standard RL (λ = 0)")):
        logs = [_read_log(s.name) for s in main if s.algo == algo]
        _band(ax[0], logs, "reward", f"{label}, {len(logs)} seeds", colors[algo])
        _band(ax[1], logs, "mean_V_h", label, colors[algo])
    ax[0].set(ylabel="episode reward (20-ep. mean)",
              title="Fig. 4: training reward, mean and min-max over seeds")  # fmt: skip
    ax[1].set(xlabel="episode", ylabel="mean V_h per episode (V)")
    ax[0].legend(fontsize=8)
    fig.text(0.01, 0.005, "Each run stops where Algorithm 1's rule fired (dotted lines); the "
             "mean is over the runs still going. PIRL's reward includes its residual penalty.",
             fontsize=7)  # fmt: skip
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    save(fig, "fig4_reward.png")

    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for j, algo in enumerate(("pirl", "rl")):
        for obs, color in (("paper+vh", "tab:green"), ("paper", "tab:purple")):
            sel = [s for s in specs if s.algo == algo and s.obs == obs and s.upt == 1.0 and s.stop]
            sel = [s for s in sel if s.seed in ABLATION_SEEDS]
            if sel:
                logs = [_read_log(s.name) for s in sel]
                _band(ax[j], logs, "reward", f"obs {obs}, {len(sel)} seeds", color)
        ax[j].set(title={"pirl": "PIRL", "rl": "standard RL"}[algo], xlabel="episode")
        ax[j].legend(fontsize=8)
    ax[0].set(ylabel="episode reward (20-ep. mean)")
    fig.tight_layout()
    save(fig, "fig_ablation_obs.png")

    long = [s for s in specs if not s.stop]
    if long:
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for s in long:
            log = _read_log(s.name)
            style = {"color": colors[s.algo], "ls": "-" if s.seed == 0 else "--", "lw": 1}
            label = f"{s.algo} seed {s.seed}"
            ax[0].plot(log["episode"], _smooth(log["reward"], 50), label=label, **style)
            ax[1].plot(log["episode"], _smooth(log["mean_V_h"], 50), **style)
        title = "Trained to the 2000-episode budget (rule not used)"
        ax[0].set(ylabel="episode reward (50-ep. mean)", title=title)
        ax[1].set(xlabel="episode", ylabel="mean V_h (V)")
        ax[0].legend(fontsize=8)
        fig.tight_layout()
        save(fig, "fig_long_runs.png")


EVAL_KEYS = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w", "thd_pct", "lock_losses")
EVAL_KEYS += ("vh_mean", "vh_min", "vh_max", "mean_cost_J", "robust_R_pct", "robust_noise_pct")


def eval_rows(specs: list[RunSpec]) -> list[dict]:
    """Every evaluated policy's summary (means over the 3 noise seeds), one row each."""
    by_name = {s.name: s for s in specs}
    rows = []
    for folder in eval_groups():
        path = RUNS / folder / "results.json"
        if not path.is_file():
            continue
        summary = json.loads(path.read_text())["summary"]
        for name, summ in summary.items():
            run = name.split("[", 1)[1].rstrip("]") if "[" in name else ""
            spec = by_name.get(run)
            row = {"policy": name, "run": run, "group": group_of(spec) if spec else name}
            row |= {k: summ.get(k, [None])[0] for k in EVAL_KEYS}
            rows.append(row)
    return rows


def welch_lines(train: list[dict], ev: list[dict]) -> list[str]:
    """PIRL vs standard RL (main runs): means and Welch's t-test p over the training seeds."""
    from scipy import stats

    pirl, rl = "PIRL (obs + V_h)", "standard RL (obs + V_h)"
    checks = [(train, k) for k in ("converged_at_episode", "converged_wall_s")]
    checks += [(train, k) for k in ("final_reward_mean", "final_reward_std", "final_vh_mean")]
    checks += [(ev, k) for k in EVAL_KEYS if k not in ("lock_losses", "vh_max")]
    rows = []
    for table, k in checks:
        a = np.array([r[k] for r in table if r["group"] == pirl and r[k] is not None], float)
        b = np.array([r[k] for r in table if r["group"] == rl and r[k] is not None], float)
        if a.size < 2 or b.size < 2:
            continue
        p = stats.ttest_ind(a, b, equal_var=False).pvalue
        rows.append([k, _ms(a), _ms(b), f"{p:.2f}"])
    head = ["## PIRL vs standard RL (main runs): Welch's t-test over the training seeds", ""]
    return head + _md_table(["quantity", "PIRL", "standard RL", "p"], rows)


def ablation_lines(specs: list[RunSpec], train: list[dict], ev: list[dict]) -> list[str]:
    """Observation with and without V_h, on the ablation seeds only (same seeds both ways)."""
    keys = ("rms_pos_err_deg", "torque_ripple_pct", "hf_loss_w", "vh_mean", "lock_losses")
    keys += ("mean_cost_J",)
    rows = []
    for algo in ("pirl", "rl"):
        for obs in ("paper+vh", "paper"):
            names = {
                s.name
                for s in specs
                if s.algo == algo and s.obs == obs and s.upt == 1.0 and s.stop
                and s.seed in ABLATION_SEEDS
            }  # fmt: skip
            tr = [r for r in train if r["run"] in names]
            er = [r for r in ev if r["run"] in names]
            rows.append(
                [f"{algo} obs {obs}", len(tr), _ms([r["converged_at_episode"] for r in tr])]
                + [_ms([r[k] for r in er]) for k in keys]
            )
    head = [f"## Ablation: observation with and without V_h (seeds {list(ABLATION_SEEDS)})", ""]
    return head + _md_table(["runs", "n", "episodes at convergence", *keys], rows)


def scenario_lines(specs: list[RunSpec]) -> list[str]:
    """Per steady scenario: mean V_h and RMS error of the main PIRL and RL actors (mean over
    the 5 seeds of their 3-noise-seed means) beside fixed 2 V."""
    path = RUNS / "evaluate" / "scenarios.csv"
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["group"] == "steady"]
    algo_of = {s.name: s.algo for s in specs if is_main(s)}

    def kind(policy: str) -> str:
        run = policy.split("[", 1)[1].rstrip("]") if "[" in policy else ""
        return algo_of.get(run, policy)

    cells: dict[tuple[str, str, str], list[float]] = {}
    for r in rows:
        for k in ("vh_mean", "rms_pos_err_deg"):
            cells.setdefault((r["scenario"], kind(r["policy"]), k), []).append(float(r[k]))
    out = []
    for name in dict.fromkeys(r["scenario"] for r in rows):
        out.append(
            [name]
            + [f"{np.mean(cells[(name, a, 'vh_mean')]):.2f}" for a in ("pirl", "rl")]
            + [
                f"{np.mean(cells[(name, a, 'rms_pos_err_deg')]):.2f}"
                for a in ("pirl", "rl", "fixed 2 V")
            ]
        )
    head = ["## Steady scenarios: V_h and RMS error of the main actors (mean over seeds)", ""]
    cols = ["scenario", "V_h PIRL (V)", "V_h RL (V)", "err PIRL (°e)", "err RL (°e)"]
    return head + _md_table([*cols, "err fixed 2 V (°e)"], out)


def stage_report() -> None:
    """Figures, CSVs and tables.md in this folder from runs/issue5/."""
    import shutil

    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.train.report import PAPER_TABLE2

    specs = [s for s in run_specs() if (RUNS / s.name / "result.json").is_file()]
    train = training_rows(specs)
    _write_csv(HERE / "training.csv", train)
    figures(specs)
    lines = ["# Issue 5 experiment: generated tables", "",
             "Made by `run_experiment.py report`; see README.md for the reading.", ""]  # fmt: skip

    lines += ["## Training runs, per group (mean ± std over seeds)", ""]
    groups = list(dict.fromkeys(r["group"] for r in train))
    rows = []
    for g in groups:
        rs = [r for r in train if r["group"] == g]
        conv = [r["converged_at_episode"] for r in rs]
        rows.append([
            g, len(rs), _ms([c if c is not None else np.nan for c in conv]),
            f"{sum(c is not None for c in conv)}/{len(rs)}",
            _ms([r["converged_wall_s"] if r["converged_wall_s"] else np.nan for r in rs]),
            _ms([r["wall_s"] for r in rs]), _ms([r["final_reward_mean"] for r in rs]),
            _ms([r["final_reward_std"] for r in rs]), _ms([r["final_vh_mean"] for r in rs]),
            _ms([r["loadavg1_before"] for r in rs]),
        ])  # fmt: skip
    lines += _md_table(
        ["group", "runs", "episodes at convergence", "converged", "wall at convergence (s)",
         "run wall (s)", "final reward (last 100 ep.)", "reward std within last 100 ep.",
         "mean V_h last 100 ep. (V)", "load avg (1 min) at start"],
        rows,
    )  # fmt: skip

    ev = eval_rows(specs)
    if ev:
        _write_csv(HERE / "evaluation.csv", ev)
        paper = {"PIRL (obs + V_h)": "PIRL", "standard RL (obs + V_h)": "standard RL"}
        lines += ["## Evaluation, full suite (3 noise seeds), per group: mean ± std over the "
                  "training seeds of each actor's mean over noise seeds", ""]  # fmt: skip
        rows = []
        for g in dict.fromkeys(r["group"] for r in ev):
            rs = [r for r in ev if r["group"] == g]
            pap = PAPER_TABLE2.get(paper.get(g, g), (None,) * 5)
            rows.append([g, len(rs)] + [_ms([r[k] for r in rs]) for k in EVAL_KEYS]
                        + ["–" if v is None else f"{v:g}" for v in pap[:3]])  # fmt: skip
        lines += _md_table(
            ["policy / group", "actors", "RMS pos. err (°e)", "torque ripple (%)",
             "added loss (W)", "THD 100 rpm T_n (%)", "lock losses", "V_h mean (V)",
             "V_h min (V)", "V_h max (V)", "mean cost J", "Δ err R_s+15 % (%)",
             "Δ err noise×2 (%)", "paper RMS", "paper ripple", "paper loss"],
            rows,
        )  # fmt: skip
        for folder in eval_groups():
            if (RUNS / folder / "table2.md").is_file():
                shutil.copyfile(RUNS / folder / "table2.md", HERE / f"table2_{folder}.md")
        for fig in sorted((RUNS / "evaluate").glob("fig*.png")):
            shutil.copyfile(fig, HERE / fig.name)

    lines += welch_lines(train, ev)
    lines += ablation_lines(specs, train, ev)
    lines += scenario_lines(specs)
    probe_path = RUNS / "probe.json"
    if probe_path.is_file():
        probe = json.loads(probe_path.read_text())
        _write_csv(HERE / "residual_vs_vh.csv", probe["residual_vs_vh"]["bins"])
        _write_csv(HERE / "rollouts.csv", probe["rollouts"])
        lines += ["## Reward terms against a held V_h (256 motors, ΔV_h = 0, λ = 0.1, "
                  "per-step means, lock-loss steps excluded)", ""]  # fmt: skip
        lines += _md_table(
            ["V_h (V)", "steps", *PROBE_TERMS],
            [[f"{r['vh_lo']:g}-{r['vh_hi']:g}", r["steps"]]
             + [f"{r[k]:.4g}" if r[k] is not None else "–" for k in PROBE_TERMS]
             for r in probe["residual_vs_vh"]["bins"]],
        )  # fmt: skip
        corr = probe["residual_vs_vh"]["corr"]
        lines += ["Correlation of the per-step residual term with: "
                  + ", ".join(f"{k} {v:+.2f}" for k, v in corr.items()), ""]  # fmt: skip
        cost = probe["residual_cost"]
        lines += [f"Residual computation: {cost['residual_ms']:.3f} ms per 1 ms step of 16 motors; "
                  f"one env step {cost['env_step_ms']:.3f} ms.", ""]  # fmt: skip
        lines += ["## Trained actors in the training environment (16 motors × 4 episodes, "
                  "no exploration, λ = 0.1 for all): mean ± std over seeds", ""]  # fmt: skip
        ro = probe["rollouts"]
        rows = []
        for g in dict.fromkeys(r["group"] for r in ro):
            rs = [r for r in ro if r["group"] == g]
            rows.append([g, len(rs), _ms([r["vh_mean"] for r in rs]),
                         f"{min(r['vh_p5'] for r in rs):.2f}-{max(r['vh_p95'] for r in rs):.2f}",
                         _ms([r["lock_losses"] for r in rs])]
                        + [_ms([r[k] for r in rs]) for k in PROBE_TERMS])  # fmt: skip
        lines += _md_table(
            ["group", "actors", "V_h mean (V)", "V_h 5-95 % (all seeds)", "lock losses",
             *(f"{k} per step" for k in PROBE_TERMS)],
            rows,
        )  # fmt: skip
    write_text_atomic(HERE / "tables.md", "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    """Command line: one stage or all."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("stage", choices=("train", "evaluate", "probe", "bench", "report", "all"))
    p.add_argument("--runs", nargs="*", help="train only these run names")
    p.add_argument("--eval", nargs="*", help="evaluate only these groups (folder names)")
    args = p.parse_args(argv)
    if args.stage in ("train", "all"):
        stage_train(args.runs)
    if args.stage in ("evaluate", "all"):
        stage_evaluate(args.eval)
    if args.stage in ("probe", "all"):
        stage_probe()
    if args.stage in ("bench", "all"):
        stage_bench()
    if args.stage in ("report", "all"):
        stage_report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
