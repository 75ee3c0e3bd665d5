"""`pirlhfi simulate` end to end: files written, readable, metrics consistent with the trace."""

from __future__ import annotations

import json

import numpy as np

from pirlhfi import cli
from pirlhfi.sim import metrics, provenance, trace
from pirlhfi.sim.params import SimPars


def test_simulate_writes_trace_and_metrics(tmp_path):
    out = tmp_path / "run"
    argv = ["simulate", "--controller", "fixed", "--vh", "2.0", "--speed-rpm"]
    argv += ["ramp:0:0.05:0:100", "--load", "5", "--duration", "0.25", "--out", str(out)]
    assert cli.main(argv) == 0
    arrays, meta = trace.read_trace(out / "trace.npz")
    assert meta["controller"]["policy"] == "fixed" and meta["seed"] == 0
    summary = json.loads((out / "metrics.json").read_text())
    k = round(0.1 / 1e-4)
    rms = metrics.rms_position_error_deg(arrays["theta_e"][k:], arrays["theta_e_hat"][k:])
    assert abs(summary["rms_pos_err_deg"] - rms) < 1e-9
    assert summary["lock_losses"] == 0
    # the applied carrier: the law's 2 V times (1 - the handover weight)
    assert abs(summary["vh_mean"] - float(np.mean(arrays["V_h"][k:]))) < 1e-12
    with np.load(out / "ctrl_trace.npz", allow_pickle=False) as z:
        assert z["w_e_hat"].shape == arrays["theta_e"].shape
        assert np.all(z["V_h_policy"] == 2.0)
        applied = 2.0 * (1.0 - z["blend"][k:])
        assert np.allclose(arrays["V_h"][k:], applied, atol=2.0**-10)
    assert SimPars().motor.R_s == meta["pars"]["motor"]["R_s"]
    # the metrics say which code made them and how to remake them
    prov = summary["provenance"]
    assert prov["kind"] == "sim" and prov["command"][:2] == ["pirlhfi", "simulate"]
    assert prov["command"][-1] == str(out)  # outside the checkout: the path as given
    assert prov["sources"]["sha256"] == provenance.source_hash(["sim"], provenance.checkout_root())


def test_simulate_bad_profile_is_exit_code_2(tmp_path, capsys):
    argv = ["simulate", "--speed-rpm", "zigzag:1", "--out", str(tmp_path / "x")]
    assert cli.main(argv) == 2
    assert "zigzag" in capsys.readouterr().err
