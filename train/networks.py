"""Actor and critic of the DDPG agent (paper 3.4.1: two hidden layers of 64, ReLU).

The actor maps an observation in SI units to an amplitude command in volts: a step ΔV_h
(``command`` "delta", the paper's action), the target V_h as an offset from the V_h range's
centre ("target"; the controller approaches it at its slew rate: sim/fw_ref/vh_law.py) or a
correction to the tuned schedule's target ("schedule"; ``zero_output`` makes an actor whose
first policy is the schedule itself). Normalization
(``(obs - obs_mean) / obs_scale``) and the output scale ``dv_max * tanh(·)`` live inside the
module as buffers, so the exported ONNX graph and the generated C see the same numbers; all of
it comes from the actor's contract (sim/actor_contract.py), which the actor carries.
"""

from __future__ import annotations

import torch
from torch import nn

from pirlhfi.sim.actor_contract import ActorContract


def _mlp(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """obs (…, n_obs) in SI units -> the amplitude command (…, 1) in volts, bounded by
    ±contract.action_bound; the contract (sim/actor_contract.py) says what the command means
    (``command``: "delta", "target" or "schedule") and how the observation is normalized."""

    def __init__(self, contract: ActorContract) -> None:
        super().__init__()
        self.contract = contract
        self.command = contract.command
        self.n_obs = contract.n_obs
        self.hidden = contract.hidden
        self.register_buffer("obs_mean", torch.tensor(contract.obs_mean, dtype=torch.float32))
        self.register_buffer("obs_scale", torch.tensor(contract.obs_scale, dtype=torch.float32))
        self.register_buffer("dv_max", torch.tensor(contract.action_bound, dtype=torch.float32))
        self.net = _mlp(self.n_obs, self.hidden, 1)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """Observation in SI units -> the network's input (dimensionless, order one)."""
        return (obs - self.obs_mean) / self.obs_scale

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The command in volts."""
        return self.dv_max * torch.tanh(self.net(self.normalize(obs)))


def zero_output(actor: Actor) -> None:
    """Set the actor's last layer (weights and bias) to zero: its output is exactly 0 V for
    every observation (a schedule actor's start: no correction, the schedule itself)."""
    last = actor.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()


class Critic(nn.Module):
    """Q(obs, action): obs in SI units, action ΔV_h in volts -> scalar value (…, 1)."""

    def __init__(self, actor: Actor, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        self.register_buffer("obs_mean", actor.obs_mean.clone())
        self.register_buffer("obs_scale", actor.obs_scale.clone())
        self.register_buffer("dv_max", actor.dv_max.clone())
        self.net = _mlp(actor.n_obs + 1, tuple(int(h) for h in hidden), 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q value of taking ``action`` (V) in ``obs``."""
        x = torch.cat([(obs - self.obs_mean) / self.obs_scale, action / self.dv_max], dim=-1)
        return self.net(x)
