"""Checkpoints: exact round trip of nested state, commit marker semantics, corruption detected."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
import torch

from pirlhfi.sim.errors import ModelFileError
from pirlhfi.train import checkpoint


def _assert_same(a, b) -> None:
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    else:
        assert a == b


def test_nested_state_round_trips_exactly(tmp_path) -> None:
    rng = np.random.default_rng(3)
    state = {
        "python_rng": random.Random(7).getstate(),  # tuple of ints and None
        "numpy_rng": rng.bit_generator.state,  # dict with ints beyond 64 bits
        "legacy": np.random.RandomState(1).get_state(),  # tuple with a uint32 array
        "torch_rng": torch.Generator().manual_seed(9).get_state(),  # uint8 tensor
        "int_keys": {0: {"step": torch.tensor(3.0)}, 5: torch.arange(4)},
        "arrays": [np.arange(6, dtype=np.int64).reshape(2, 3), np.zeros(0, dtype=np.float32)],
        "scalars": {"a": 1, "b": 2.5, "c": None, "d": True, "e": "pirl", "f": (64, 64)},
        "empty_tensor": torch.empty((0, 5)),
    }
    checkpoint.save(tmp_path, state, tag="1")
    _assert_same(checkpoint.load(tmp_path), state)


def test_optimizer_state_resumes_identically(tmp_path) -> None:
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, fused=True)
    x = torch.randn(16, 3)
    for _ in range(3):
        opt.zero_grad()
        net(x).square().mean().backward()
        opt.step()
    checkpoint.save(tmp_path, {"net": net.state_dict(), "opt": opt.state_dict()}, tag="3")
    state = checkpoint.load(tmp_path)
    net2 = torch.nn.Linear(3, 2)
    opt2 = torch.optim.Adam(net2.parameters(), lr=1e-2, fused=True)
    net2.load_state_dict(state["net"])
    opt2.load_state_dict(state["opt"])
    for n, o in ((net, opt), (net2, opt2)):
        o.zero_grad()
        n(x).square().mean().backward()
        o.step()
    assert all(torch.equal(p, q) for p, q in zip(net.parameters(), net2.parameters(), strict=True))


def test_marker_names_the_latest_and_old_files_go(tmp_path) -> None:
    checkpoint.save(tmp_path, {"n": 1}, tag="1")
    checkpoint.save(tmp_path, {"n": 2}, tag="2")
    assert [p.name for p in tmp_path.glob("state-*")] == ["state-2.safetensors"]
    # A write killed before its marker moved on leaves a file nobody points to: ignored.
    (tmp_path / "state-3.safetensors").write_bytes(b"half a file")
    assert checkpoint.load(tmp_path) == {"n": 2}


def test_missing_or_corrupt_checkpoint_is_a_model_file_error(tmp_path) -> None:
    assert not checkpoint.exists(tmp_path)
    with pytest.raises(ModelFileError):
        checkpoint.load(tmp_path)
    path = checkpoint.save(tmp_path, {"w": torch.ones(8)}, tag="1")
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="sha256"):
        checkpoint.load(tmp_path)
    (tmp_path / checkpoint.MARKER).write_text(json.dumps({"file": "nope.safetensors"}))
    with pytest.raises(ModelFileError, match="missing"):
        checkpoint.load(tmp_path)


def test_unsupported_values_are_refused(tmp_path) -> None:
    with pytest.raises(TypeError, match="set"):
        checkpoint.save(tmp_path, {"x": {1, 2}}, tag="1")
    assert not checkpoint.exists(tmp_path)
