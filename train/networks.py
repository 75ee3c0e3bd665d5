"""Actor and critic of the DDPG agent (paper 3.4.1: two hidden layers of 64, ReLU).

The actor maps an observation in SI units to an amplitude command in volts: a step ΔV_h
(``command`` "delta", the paper's action) or the target V_h as an offset from the V_h range's
centre ("target"; the controller approaches it at its slew rate: sim/fw_ref/vh_law.py). Normalization
(``(obs - obs_mean) / obs_scale``) and the output scale ``dv_max * tanh(·)`` live inside the
module as buffers, so the exported ONNX graph and the generated C see the same numbers.
"""

from __future__ import annotations

import torch
from torch import nn


def _mlp(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """obs (…, n_obs) in SI units -> the amplitude command (…, 1) in volts, bounded by ±dv_max;
    ``command`` ("delta" or "target") says what the controller does with it."""

    def __init__(
        self,
        obs_mean: torch.Tensor,
        obs_scale: torch.Tensor,
        dv_max: float,
        hidden: tuple[int, ...] = (64, 64),
        command: str = "delta",
    ) -> None:
        super().__init__()
        if obs_mean.shape != obs_scale.shape or obs_mean.ndim != 1:
            raise ValueError("obs_mean and obs_scale must be 1-D tensors of the same length")
        if not bool(torch.all(obs_scale > 0)):
            raise ValueError("obs_scale must be > 0 everywhere")
        if not dv_max > 0:
            raise ValueError(f"dv_max must be > 0 V, got {dv_max}")
        if command not in ("delta", "target"):
            raise ValueError(f"command must be 'delta' or 'target', got {command!r}")
        self.command = command
        self.n_obs = int(obs_mean.numel())
        self.hidden = tuple(int(h) for h in hidden)
        self.register_buffer("obs_mean", obs_mean.to(torch.float32).clone())
        self.register_buffer("obs_scale", obs_scale.to(torch.float32).clone())
        self.register_buffer("dv_max", torch.tensor(float(dv_max), dtype=torch.float32))
        self.net = _mlp(self.n_obs, self.hidden, 1)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """Observation in SI units -> the network's input (dimensionless, order one)."""
        return (obs - self.obs_mean) / self.obs_scale

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The command in volts."""
        return self.dv_max * torch.tanh(self.net(self.normalize(obs)))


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
