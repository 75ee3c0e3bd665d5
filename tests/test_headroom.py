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
        grid=(1.0, 2.0, 3.0), seeds=(0,), quick=True, fit_episodes=2, fit_maxfev=6, policies=()
    )
    return headroom.headroom(PARS, CTRL, EnvConfig(n_steps=100), o, progress=False)


def test_oracle_best_constant_and_headroom_are_consistent(result):
    J = np.array(result["J"])  # (grid, scenario)
    nom = np.array(result["nominal"])
    means = J[:, nom].mean(axis=1)
    assert result["best_constant_J"] == pytest.approx(means.min())
    assert result["best_constant_V"] == result["grid_V"][int(np.argmin(means))]
    # the oracle picks each scenario's own best constant, so it cannot lose to any one constant
    assert result["oracle_J"] <= result["best_constant_J"] + 1e-12
    for k, v in enumerate(result["oracle_V"]):
        assert J[result["grid_V"].index(v), k] == J[:, k].min()
    hr = (result["best_constant_J"] - result["oracle_J"]) / result["best_constant_J"]
    assert result["headroom"] == pytest.approx(hr) and 0 <= hr < 1
    assert result["fixed_2V_J"] == pytest.approx(means[1])


def test_constant_costs_equal_independent_fixed_policy_runs(result):
    """J of the 3 V column against a run of the fixed policy, and against the heuristic law
    with V_i = V_w = 0 and V_a = 3 V (the same amplitude by another controller path)."""
    sset = scenarios.quick(PARS, CTRL)
    rp = EnvConfig().reward
    fixed = Policy("fixed 3", CTRL.with_changes(policy="fixed", vh_fixed=3.0))
    flat = Policy("flat", CTRL.with_changes(policy="heuristic", heur_va=3.0, heur_vi=0.0,
                                             heur_vw=0.0))  # fmt: skip
    for p in (fixed, flat):
        rows = run_policy(p, sset, PARS, 0, rp, progress=False).rows
        np.testing.assert_allclose([r["mean_cost_J"] for r in rows], result["J"][2], rtol=1e-12)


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
     ({"fit_episodes": 0}, "fit_episodes")],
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
    md = (tmp_path / "hr" / "headroom.md").read_text()
    assert f"{100 * r['headroom']:.1f} %" in md and "Headroom" in capsys.readouterr().out
    assert (tmp_path / "hr" / "fig_headroom.png").stat().st_size > 10_000
    assert main(["headroom", "--out", str(tmp_path / "x"), "--step", "0"]) != 0
    assert "--step" in capsys.readouterr().err
