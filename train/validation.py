"""The trainer's validation score: the mean cost J of a deterministic actor on a fixed set of
training-distribution episodes (train/training_set.py, its own seed), the evaluation's
closed loop (evaluate.run_policy) with the actor driving the controller's external input."""

from __future__ import annotations

import numpy as np

from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.params import SimPars
from pirlhfi.train.baselines import actor_policy
from pirlhfi.train.evaluate import run_policy
from pirlhfi.train.training_set import training_set

__all__ = ["Validator"]


class Validator:
    """``Validator(pars, ctrl, env, n, seed)(actor) -> mean J``: n episodes drawn (seed) as
    the training environment of env (an env.EnvConfig, its reward) draws them; the same
    episodes and sensor noise at every call (lower is better)."""

    def __init__(self, pars: SimPars, ctrl: CtrlPars, env, n: int, seed: int) -> None:
        self.pars, self.ctrl, self.rp, self.seed = pars, ctrl, env.reward, seed
        self.sset = training_set(pars, ctrl, env, n, seed)

    def __call__(self, actor) -> float:
        """The actor's mean J over the validation episodes."""
        p = actor_policy(actor, self.ctrl, "validation")
        rows = run_policy(p, self.sset, self.pars, self.seed, self.rp, progress=False).rows
        return float(np.mean([r["mean_cost_J"] for r in rows]))
