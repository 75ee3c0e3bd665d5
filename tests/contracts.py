"""Test helper: actor contracts (sim/actor_contract.py) for hand-made actors."""

from __future__ import annotations

import numpy as np

from pirlhfi.sim.actor_contract import ActorContract
from pirlhfi.sim.ctrl_pars import CtrlPars


def contract(
    n_obs: int = 5,
    dv_max: float = 0.5,
    hidden: tuple[int, ...] = (64, 64),
    mean=None,
    scale=None,
    command: str = "delta",
) -> ActorContract:
    """A contract for an actor of n_obs inputs (normalization mean 0, scale 1 by default)."""
    mean = np.zeros(n_obs) if mean is None else np.asarray(mean, dtype=np.float32)
    scale = np.ones(n_obs) if scale is None else np.asarray(scale, dtype=np.float32)
    ctrl = CtrlPars(vh_command=command)
    return ActorContract.make(ctrl, n_obs, dv_max, mean, scale, hidden)
