"""The training distribution as a scenario set: the episodes the environment draws, as fixed
scenarios (sim/scenarios.py) a schedule is fitted on (train/headroom.py) and the trainer
validates on (train/validation.py)."""

from __future__ import annotations

import numpy as np

from pirlhfi.sim import profiles
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.machine import load_limit_table
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenarios import Scenario, ScenarioSet
from pirlhfi.train.env import START_MODES

__all__ = ["TRAIN_SETTLE_S", "training_set"]

TRAIN_SETTLE_S = 0.05  # s: training-distribution episodes are scored from here


def training_set(pars: SimPars, ctrl: CtrlPars, env, n: int, seed: int) -> ScenarioSet:
    """n episodes of the training distribution of env (an env.EnvConfig) as scenarios (group
    "train"): the speed and load profiles the environment draws (sim/profiles.py
    random_episode: its top speed, episode length and start; loads capped as the env caps them
    for the V_h ceiling of ctrl), seeded, nominal plant; scored from 50 ms on. The set a
    schedule is fitted on (train/headroom.py) and the trainer validates on
    (train/validation.py)."""
    T_s = pars.timing.T_s
    duration = env.n_steps * pars.timing.n_slow * T_s
    max_rpm, ramp_in = env.max_rpm, START_MODES[env.start]
    t = np.arange(round(duration / T_s)) * T_s
    grid, top = load_limit_table(pars, max_rpm, ctrl.vh_max)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        speed, load = profiles.random_episode(rng, t, max_rpm, grid, top, ramp_in, env.events)
        out.append(Scenario(f"train{k}", "train", speed.spec(), load.spec()))
    return ScenarioSet(tuple(out), duration, TRAIN_SETTLE_S)
