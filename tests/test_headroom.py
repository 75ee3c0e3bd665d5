"""The headroom analysis (train/headroom.py) and `pirlhfi headroom`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pirlhfi.cli import main
from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.train import headroom
from pirlhfi.train.baselines import Policy
from pirlhfi.train.env import EnvConfig
from pirlhfi.train.evaluate import run_policy
from pirlhfi.train.training_set import training_set

PARS, CTRL = SimPars(), CtrlPars()


@pytest.fixture(scope="module")
def result():
    o = headroom.HeadroomOptions(
        grid=(1.0, 2.0, 3.0),
        seeds=(0, 1),
        select_seeds=(2,),
        quick=True,
        fit_episodes=2,
        fit_maxfev=6,
        policies=(),
    )
    return headroom.headroom(PARS, CTRL, EnvConfig(n_steps=100), o, progress=False)


def test_best_constant_and_oracle_are_picked_on_the_selection_seeds_and_scored_on_others(result):
    J = np.array(result["J"])  # (grid, scenario), scoring seeds
    J_sel = np.array(result["J_select"])  # selection seeds
    cells = np.array(result["J_cells"])  # (grid, scenario, scoring seed)
    nom = np.array(result["nominal"])
    assert result["seeds"] == [0, 1] and result["select_seeds"] == [2]
    np.testing.assert_allclose(cells.mean(axis=2), J, rtol=1e-12)
    g = int(np.argmin(J_sel[:, nom].mean(axis=1)))
    assert result["best_constant_V"] == result["grid_V"][g]
    assert result["best_constant_J"] == pytest.approx(J[g, nom].mean())
    pick = [result["grid_V"].index(v) for v in result["oracle_V"]]
    assert pick == list(np.argmin(J_sel, axis=0))
    assert pick != list(np.argmin(J, axis=0))  # the seeds disagree somewhere: a real check
    oracle = J[pick, np.arange(J.shape[1])]
    np.testing.assert_allclose(result["oracle_J_per_scenario"], oracle, rtol=1e-12)
    assert result["oracle_J"] == pytest.approx(oracle[nom].mean())
    hr = (result["best_constant_J"] - result["oracle_J"]) / result["best_constant_J"]
    assert result["headroom"] == pytest.approx(hr)
    assert result["fixed_2V_J"] == pytest.approx(J[1, nom].mean())
    # in-sample, each scenario's minimum on the scoring seeds: never above the honest oracle
    ss = result["same_seeds"]
    assert ss["oracle_J"] == pytest.approx(J.min(axis=0)[nom].mean())
    assert ss["oracle_J"] <= result["oracle_J"] + 1e-12
    assert ss["best_constant_J"] == pytest.approx(J[:, nom].mean(axis=1).min())


def test_per_window_oracle_is_the_per_scenario_one_where_a_scenario_is_one_window(result):
    """The quick subset's scenarios are steady (one window each): the per-window oracle picks
    what the per-scenario one picks and scores the same."""
    assert all(len(n) == 1 for n in result["window_steps"])
    assert [v[0] for v in result["window_oracle_V"]] == result["oracle_V"]
    np.testing.assert_allclose(
        result["window_oracle_J_per_scenario"], result["oracle_J_per_scenario"], rtol=1e-12
    )
    assert "per-window oracle" in result["vs_best_constant"]


def test_window_oracle_against_brute_force():
    """Each window's constant is the selection seeds' best among every combination of
    per-window constants (enumerated); the score is that combination's step-weighted mean on
    the scoring seeds."""
    import itertools

    rng = np.random.default_rng(3)
    steps = [np.array([50, 300, 150]), np.array([500])]
    sel = [rng.uniform(1, 5, (4, 2, len(n))) for n in steps]  # (G, K_sel, W)
    score = [rng.uniform(1, 5, (4, 3, len(n))) for n in steps]  # (G, K, W)
    cells, picks = headroom.window_oracle(sel, score, steps)
    assert cells.shape == (2, 3)
    for k, n in enumerate(steps):
        W = len(n)

        def mean_J(combo, J, n=n, W=W):
            return sum(n[w] * J[combo[w], :, w] for w in range(W)) / n.sum()

        best = min(itertools.product(range(4), repeat=W), key=lambda c: mean_J(c, sel[k]).mean())
        assert picks[k] == list(best)
        np.testing.assert_allclose(cells[k], mean_J(best, score[k]), rtol=1e-12)


def test_rows_carry_paired_intervals_against_the_best_constant(result):
    vs = result["vs_best_constant"]
    assert set(vs) == {"per-scenario oracle", "per-window oracle", "tuned schedule", "fixed 2 V"}
    for name, j in [("per-scenario oracle", result["oracle_J"]), ("fixed 2 V",
                    result["fixed_2V_J"]), ("per-window oracle", result["window_oracle_J"]),
                    *result["laws_J"].items()]:  # fmt: skip
        p = vs[name]
        assert p["n_seeds"] == 2 and p["n_scenarios"] == sum(result["nominal"])
        assert p["mean_b"] == pytest.approx(result["best_constant_J"])
        assert p["ratio"] == pytest.approx(j / result["best_constant_J"] - 1)
        assert p["ci_ratio"][0] <= p["ratio"] <= p["ci_ratio"][1]
    md = headroom.markdown(result, "tiny")
    assert "| 95 % interval | half-width | seeds for ±0.5 % |" in md
    lo, hi = (100 * x for x in vs["per-scenario oracle"]["ci_ratio"])
    assert f"[{lo:+.2f}, {hi:+.2f}] %" in md and "selection bias" in md


def test_oracles_are_paired_with_the_tuned_schedule(result):
    """Each oracle against the tuned schedule: the means are the rows' own means, the ratio is
    their quotient, and the per-cell differences match an independent paired computation."""
    vs = result["oracles_vs_schedule"]
    assert set(vs) == {"per-scenario oracle", "per-window oracle"}
    nom = np.array(result["nominal"])
    sched = np.array(result["laws_J_cells"]["tuned schedule"])[nom]
    for name, j in [("per-scenario oracle", result["oracle_J"]),
                    ("per-window oracle", result["window_oracle_J"])]:  # fmt: skip
        p = vs[name]
        assert p["mean_a"] == pytest.approx(j)
        assert p["mean_b"] == pytest.approx(sched.mean())
        assert p["ratio"] == pytest.approx(j / sched.mean() - 1)
        assert p["ci_ratio"][0] <= p["ratio"] <= p["ci_ratio"][1]
    md = headroom.markdown(result, "tiny")
    lo, hi = (100 * x for x in vs["per-window oracle"]["ci_ratio"])
    assert "| vs tuned schedule |" in md and f"[{lo:+.2f}, {hi:+.2f}] %" in md


def test_constant_costs_equal_independent_fixed_policy_runs(result):
    """J of the 3 V column (seed 0) against a run of the fixed policy, and against the heuristic law
    with V_i = V_w = 0 and V_a = 3 V (the same amplitude by another controller path)."""
    sset = scenarios.quick(PARS, CTRL)
    rp = EnvConfig().reward
    fixed = Policy("fixed 3", CTRL.with_changes(policy="fixed", vh_fixed=3.0))
    flat = Policy("flat", CTRL.with_changes(policy="heuristic", heur_va=3.0, heur_vi=0.0,
                                             heur_vw=0.0))  # fmt: skip
    for p in (fixed, flat):
        rows = run_policy(p, sset, PARS, 0, rp, progress=False).rows
        seed0 = np.array(result["J_cells"])[2, :, 0]
        np.testing.assert_allclose([r["mean_cost_J"] for r in rows], seed0, rtol=1e-12)


def test_schedule_fit_does_not_lose_to_its_start_on_the_fit_set(result):
    """Nelder-Mead starts at (best constant, 0, 0): the fitted law's training-set cost is at
    most that of the best constant on the same episodes and noise."""
    train = training_set(PARS, CTRL, EnvConfig(n_steps=100), 2, 12345)
    p = Policy("c", CTRL.with_changes(policy="fixed", vh_fixed=result["best_constant_V"]))
    rows = run_policy(p, train, PARS, 12345, EnvConfig().reward, progress=False).rows
    start = float(np.mean([r["mean_cost_J"] for r in rows]))
    assert result["schedule"]["train_mean_cost_J"] <= start + 1e-12
    assert result["schedule"]["evaluations"] <= 6 + 1  # maxfev, the last simplex step included


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"grid": (1.0,)}, "grid"), ({"grid": (1.0, float("nan"))}, "grid"), ({"seeds": ()}, "seed"),
     ({"fit_episodes": 0}, "fit_episodes"), ({"select_seeds": ()}, "selection seed"),
     ({"seeds": (0, 1), "select_seeds": (1, 2)}, "disjoint"), ({"fit_seed": 0}, "disjoint")],
)  # fmt: skip
def test_bad_options_are_named(kw, match):
    with pytest.raises(ParameterError, match=match):
        headroom.HeadroomOptions(**kw)


def test_command_writes_json_markdown_and_figure(tmp_path, capsys):
    toml = tmp_path / "short.toml"
    toml.write_text("[env]\nn_steps = 100\n")
    args = ["headroom", "--preset", str(toml), "--out", str(tmp_path / "hr"), "--quick"]
    args += ["--seeds", "1", "--step", "1.75", "--fit-episodes", "1", "--fit-evals", "4"]
    assert main([*args, "--no-progress"]) == 0
    r = json.loads((tmp_path / "hr" / "headroom.json").read_text())
    assert r["grid_V"] == [0.5, 2.25, 4.0]  # vh_min .. vh_max of the preset's controller
    assert r["seeds"] == [0] and r["select_seeds"] == [1]
    md = (tmp_path / "hr" / "headroom.md").read_text()
    assert f"{100 * r['headroom']:.1f} %" in md and "Headroom" in capsys.readouterr().out
    assert (tmp_path / "hr" / "fig_headroom.png").stat().st_size > 10_000
    assert main(["headroom", "--out", str(tmp_path / "x"), "--step", "0"]) != 0
    assert "--step" in capsys.readouterr().err
