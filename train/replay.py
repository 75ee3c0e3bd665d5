"""Preallocated replay buffer of DDPG transitions, float32 torch tensors on the CPU.

A transition is (obs, action, reward, next_obs, terminated): obs and next_obs in the
environment's SI units, the action in volts, ``terminated`` as 1.0/0.0 (the target
bootstraps unless the episode terminated; a truncated episode still bootstraps, so its
``next_obs`` must be the true last observation, not the first of the next episode).
The buffer is a ring: once full, the oldest rows are overwritten.
"""

from __future__ import annotations

import numpy as np
import torch

from pirlhfi.sim.errors import ModelFileError, ParameterError

FIELDS = ("obs", "action", "reward", "next_obs", "terminated")


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions with ``n_obs``-dim observations and ``n_act``-dim actions."""

    def __init__(self, capacity: int, n_obs: int, n_act: int) -> None:
        if capacity < 1 or n_obs < 1 or n_act < 1:
            raise ParameterError(
                f"replay capacity, n_obs and n_act must be >= 1, got {capacity}, {n_obs}, {n_act}"
            )
        self.capacity = int(capacity)
        self.obs = torch.empty((capacity, n_obs), dtype=torch.float32)
        self.action = torch.empty((capacity, n_act), dtype=torch.float32)
        self.reward = torch.empty((capacity, 1), dtype=torch.float32)
        self.next_obs = torch.empty((capacity, n_obs), dtype=torch.float32)
        self.terminated = torch.empty((capacity, 1), dtype=torch.float32)
        self.pos = 0  # next row to write
        self.size = 0  # rows holding data

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Append a batch of N transitions: obs/next_obs (N, n_obs), action (N, n_act), reward and terminated (N,)."""
        n = len(obs)
        rows = {
            "obs": np.asarray(obs, dtype=np.float32).reshape(n, -1),
            "action": np.asarray(action, dtype=np.float32).reshape(n, -1),
            "reward": np.asarray(reward, dtype=np.float32).reshape(n, 1),
            "next_obs": np.asarray(next_obs, dtype=np.float32).reshape(n, -1),
            "terminated": np.asarray(terminated, dtype=np.float32).reshape(n, 1),
        }
        for name, value in rows.items():
            if value.shape[1] != getattr(self, name).shape[1]:
                raise ParameterError(
                    f"replay field {name!r} expects {getattr(self, name).shape[1]} columns, "
                    f"got {value.shape[1]}"
                )
            if not np.all(np.isfinite(value)):
                raise ParameterError(f"replay field {name!r} holds NaN or inf")
        if n > self.capacity:
            raise ParameterError(f"cannot add {n} transitions to a buffer of {self.capacity}")
        first = min(n, self.capacity - self.pos)  # rows before the ring wraps
        for name, value in rows.items():
            dst = getattr(self, name)
            dst[self.pos : self.pos + first] = torch.from_numpy(value[:first])
            dst[: n - first] = torch.from_numpy(value[first:])
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample_into(
        self, idx: torch.Tensor, out: dict[str, torch.Tensor], gen: torch.Generator
    ) -> None:
        """Draw ``len(idx)`` rows uniformly with replacement into the preallocated ``out`` tensors.

        ``idx`` (int64) and ``out`` (one tensor per field, ``len(idx)`` rows) are reused between
        calls so an update allocates nothing for its batch.
        """
        torch.randint(0, self.size, idx.shape, generator=gen, out=idx)
        for name in FIELDS:
            torch.index_select(getattr(self, name), 0, idx, out=out[name])

    def new_batch(self, batch_size: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Preallocated (index tensor, batch tensors) for ``sample_into``."""
        idx = torch.empty(batch_size, dtype=torch.int64)
        out = {name: torch.empty((batch_size, getattr(self, name).shape[1])) for name in FIELDS}
        return idx, out

    def state_dict(self) -> dict:
        """The filled rows and the ring position, for a checkpoint."""
        state: dict = {name: getattr(self, name)[: self.size].clone() for name in FIELDS}
        state["pos"] = self.pos
        state["size"] = self.size
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore what ``state_dict`` returned (into a buffer of the same capacity and widths)."""
        size, pos = int(state["size"]), int(state["pos"])
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity):
            raise ModelFileError(
                f"replay state size={size}, pos={pos} does not fit capacity {self.capacity}"
            )
        for name in FIELDS:
            src = state[name]
            dst = getattr(self, name)
            if tuple(src.shape) != (size, dst.shape[1]):
                raise ModelFileError(
                    f"replay field {name!r} has shape {tuple(src.shape)}, expected {(size, dst.shape[1])}"
                )
            dst[:size] = src
        self.size, self.pos = size, pos
