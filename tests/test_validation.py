"""The trainer's validation set (train/validation.py): "suite" scores exactly the J the
evaluation reports (the mean over the full suite's nominal scenarios), on its own noise seed;
with several noise seeds it is the mean of the one-seed scores; the [train] settings reach the
trainer's validator; a bad set name or seed count is refused."""

from __future__ import annotations

import dataclasses

import pytest

from pirlhfi import config as config_mod
from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.train.baselines import actor_policy
from pirlhfi.train.ddpg_config import DDPGConfig
from pirlhfi.train.env import EnvConfig
from pirlhfi.train.evaluate import aggregate, evaluate
from pirlhfi.train.validation import Validator, suite_set


def test_suite_set_is_the_full_suites_nominal_scenarios() -> None:
    pars, ctrl = SimPars(), CtrlPars()
    full, vs = scenarios.full(pars, ctrl), suite_set(pars, ctrl)
    nominal = [s.name for s in full.scenarios if s.group in ("steady", "dynamic")]
    assert list(vs.names) == nominal and len(nominal) < len(full.names)
    assert (vs.duration, vs.settle_s) == (full.duration, full.settle_s)


def test_suite_validation_is_the_evaluations_mean_j(make_actor) -> None:
    """The validator's score of an actor equals the evaluation's summary mean_cost_J of the
    same actor on the full suite at the validator's noise seed (aggregate's own mean)."""
    pars, ctrl, env = SimPars(), CtrlPars(), EnvConfig()
    actor = make_actor(6, (8, 8), seed=3)
    v = Validator(pars, ctrl, env, 1, 7777, "suite")
    score = v(actor)
    p = actor_policy(actor, ctrl, "validation")
    full = scenarios.full(pars, ctrl)
    res = evaluate([p], full, pars, [7777], env.reward, progress=False)
    reported = aggregate(res, full, pars.motor.T_n)["validation"]["summary"]["mean_cost_J"][0]
    assert score == pytest.approx(reported, rel=1e-12)
    other = Validator(pars, ctrl, env, 1, 7778, "suite")(actor)
    assert other != score  # the noise seed is the validator's own
    both = Validator(pars, ctrl, env, 1, 7777, "suite", noise_seeds=2)(actor)
    assert both == pytest.approx((score + other) / 2, rel=1e-12)


def test_eval_set_reaches_the_validator_and_bad_names_are_refused(tmp_path) -> None:
    cfg = config_mod.load("quick", {"train": {"eval_set": "suite"}})
    assert list(cfg.validator("pirl").sset.names) == list(suite_set(cfg.pars, cfg.ctrl).names)
    cfg = config_mod.load("quick", {"train": {"eval_set": "training", "eval_episodes": 3}})
    assert len(cfg.validator("pirl").sset.names) == 3
    assert cfg.validator("pirl").seeds == (7777,)
    cfg = config_mod.load("quick", {"train": {"eval_seed": 50, "eval_noise_seeds": 3}})
    assert cfg.validator("pirl").seeds == (50, 51, 52)
    with pytest.raises(ParameterError, match="eval_set"):
        dataclasses.replace(DDPGConfig(), eval_set="test")
    with pytest.raises(ParameterError, match="eval_noise_seeds"):
        dataclasses.replace(DDPGConfig(), eval_noise_seeds=0)
