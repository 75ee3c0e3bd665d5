"""Replay buffer: rows stay together, the ring keeps the newest, state round-trips, bad input fails."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.train.replay import FIELDS, ReplayBuffer


def _transitions(ids: np.ndarray) -> tuple[np.ndarray, ...]:
    """Transitions whose every field encodes its id, so a mixed-up row is visible."""
    ids = ids.astype(np.float64)
    obs = np.stack([ids, ids + 0.5, -ids], 1)
    action = (ids / 1000.0)[:, None]
    reward = -ids
    next_obs = obs + 1.0
    terminated = (ids % 3 == 0).astype(np.float64)
    return obs, action, reward, next_obs, terminated


def _ids_of(b: dict[str, torch.Tensor]) -> np.ndarray:
    ids = b["obs"][:, 0].numpy()
    np.testing.assert_allclose(b["obs"][:, 1].numpy(), ids + 0.5)
    np.testing.assert_allclose(b["obs"][:, 2].numpy(), -ids)
    np.testing.assert_allclose(b["action"][:, 0].numpy(), ids / 1000.0, rtol=1e-6)
    np.testing.assert_allclose(b["reward"][:, 0].numpy(), -ids)
    np.testing.assert_allclose(b["next_obs"].numpy(), b["obs"].numpy() + 1.0)
    np.testing.assert_array_equal(b["terminated"][:, 0].numpy(), (ids % 3 == 0).astype(np.float32))
    return ids.astype(np.int64)


def test_sampled_rows_are_whole_transitions_from_the_filled_part() -> None:
    rb = ReplayBuffer(100, 3, 1)
    rb.add(*_transitions(np.arange(10)))
    idx, b = rb.new_batch(500)
    rb.sample_into(idx, b, torch.Generator().manual_seed(1))
    ids = _ids_of(b)
    assert set(ids.tolist()) == set(range(10))  # 500 draws from 10 rows: each one, none beyond


def test_ring_keeps_the_newest_capacity_rows() -> None:
    rb = ReplayBuffer(10, 3, 1)
    rb.add(*_transitions(np.arange(7)))
    rb.add(*_transitions(np.arange(7, 14)))
    assert rb.size == 10 and rb.pos == 4
    assert sorted(rb.obs[:, 0].to(torch.int64).tolist()) == list(range(4, 14))


def test_state_round_trip_gives_the_same_future_samples() -> None:
    rb = ReplayBuffer(50, 3, 1)
    rb.add(*_transitions(np.arange(30)))
    fresh = ReplayBuffer(50, 3, 1)
    fresh.load_state_dict(rb.state_dict())
    assert (fresh.size, fresh.pos) == (rb.size, rb.pos)
    for name in FIELDS:
        assert torch.equal(getattr(fresh, name)[:30], getattr(rb, name)[:30])
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    (i1, b1), (i2, b2) = rb.new_batch(64), fresh.new_batch(64)
    rb.sample_into(i1, b1, g1)
    fresh.sample_into(i2, b2, g2)
    assert all(torch.equal(b1[k], b2[k]) for k in FIELDS)


def test_bad_input_is_refused() -> None:
    rb = ReplayBuffer(10, 3, 1)
    obs, action, reward, next_obs, terminated = _transitions(np.arange(4))
    bad = obs.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ParameterError, match="obs"):
        rb.add(bad, action, reward, next_obs, terminated)
    with pytest.raises(ParameterError, match="columns"):
        rb.add(obs[:, :2], action, reward, next_obs, terminated)
    with pytest.raises(ParameterError):
        ReplayBuffer(0, 3, 1)
    state = rb.state_dict()
    state["size"] = 11
    with pytest.raises(ModelFileError):
        ReplayBuffer(10, 3, 1).load_state_dict(state)
    assert rb.size == 0  # nothing was half-added
