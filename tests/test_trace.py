"""Trace files: round trip, sidecar content, atomic write, bad input and corrupt files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.trace import TRACE_KEYS, read_trace, write_trace

ISSUE_KEYS = (
    "t i_d i_q i_d_meas i_q_meas v_d v_q v_alpha v_beta V_h w_e w_m theta_e theta_e_hat T_e T_L"
)


def filled(K: int, N: int) -> dict:
    """Random trace arrays of K ticks: (K,) per key for one motor, (K, N) for N."""
    rng = np.random.default_rng(0)
    shape = (K,) if N == 1 else (K, N)
    arrays = {key: rng.normal(size=shape) for key in TRACE_KEYS if key != "t"}
    return {"t": np.arange(K) * 1e-4, **arrays}


def test_keys_are_the_issue_keys():
    assert list(TRACE_KEYS) == ISSUE_KEYS.split()


@pytest.mark.parametrize("N", [1, 3])
def test_round_trip(tmp_path, N):
    rec = filled(50, N)
    pars = SimPars()
    npz = write_trace(
        tmp_path / "run" / "trace",
        rec,
        {"pars": pars, "seed": 4, "controller": "fixed 2 V"},
    )
    assert npz.name == "trace.npz" and (tmp_path / "run" / "trace.json").is_file()
    arrays, meta = read_trace(tmp_path / "run" / "trace.npz")
    for k, a in rec.items():
        assert np.array_equal(arrays[k], a)
    assert arrays["i_d"].shape == ((50,) if N == 1 else (50, N))
    assert meta["seed"] == 4 and meta["controller"] == "fixed 2 V"
    assert meta["pars"]["motor"]["R_s"] == pars.motor.R_s
    assert meta["units"]["T_e"] == "N·m" and meta["units"]["theta_e"] == "rad"
    assert (meta["n_ticks"], meta["n_motors"]) == (50, N)
    assert not list((tmp_path / "run").glob("*.tmp"))


def test_write_rejects_bad_arrays_and_meta(tmp_path):
    arrays = filled(5, 1)
    meta = {"pars": SimPars(), "seed": 0, "controller": "x"}
    with pytest.raises(ParameterError, match="missing"):
        write_trace(tmp_path / "a", {k: v for k, v in arrays.items() if k != "V_h"}, meta)
    with pytest.raises(ParameterError, match="shape"):
        write_trace(tmp_path / "a", arrays | {"V_h": np.zeros(4)}, meta)
    with pytest.raises(ParameterError, match="meta needs"):
        write_trace(tmp_path / "a", arrays, {"seed": 0})
    with pytest.raises(ParameterError, match="JSON"):
        write_trace(tmp_path / "a", arrays, meta | {"extra": object()})
    assert not list(tmp_path.iterdir())


def test_read_rejects_missing_and_corrupt(tmp_path):
    with pytest.raises(ModelFileError, match="does not exist"):
        read_trace(tmp_path / "none")
    meta = {"pars": SimPars(), "seed": 0, "controller": "x"}
    write_trace(tmp_path / "a", filled(5, 2), meta)
    (tmp_path / "a.npz").write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="cannot read"):
        read_trace(tmp_path / "a")
    write_trace(tmp_path / "b", filled(5, 2), meta)
    side = json.loads((tmp_path / "b.json").read_text())
    (tmp_path / "b.json").write_text(json.dumps(side | {"n_ticks": 6}))
    with pytest.raises(ModelFileError, match="sidecar says"):
        read_trace(tmp_path / "b.json")
    (tmp_path / "b.json").write_text("{")
    with pytest.raises(ModelFileError, match="JSON"):
        read_trace(tmp_path / "b")
