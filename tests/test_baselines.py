"""Amplitude policies (train/baselines.py): specs, bounds in closed loop, the float actor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.loop import Runner
from pirlhfi.sim.params import SimPars
from pirlhfi.train import baselines

PARS = SimPars()
CP = CtrlPars()
# (rpm, load in per unit of T_n) per motor: light/slow, loaded, fast/light
POINTS = np.array([[20.0, 0.0], [100.0, 0.9], [500.0, 0.0]])


def _run(policy: baselines.Policy, seconds: float = 0.4) -> dict:
    """The three POINTS as three motors, speed ramped up over 0.1 s, load over 0.1-0.15 s."""
    n_slow = PARS.timing.n_slow
    steps = round(seconds / (PARS.timing.T_s * n_slow))
    t = np.arange(steps * n_slow)[:, None] * PARS.timing.T_s
    w = POINTS[:, 0] * np.clip(t / 0.1, 0, 1)
    load = POINTS[:, 1] * PARS.motor.T_n * np.clip((t - 0.1) / 0.05, 0, 1)
    r = Runner(PARS, loop.golden(PARS, policy.ctrl, len(POINTS)), 0)
    r.reset()
    obs = np.zeros((len(POINTS), 6), dtype=np.int16)
    parts = []
    for k in range(steps):
        dvh = 0.0
        if policy.act is not None:
            r.observation(obs)
            dvh = policy.act(obs)
            assert np.all(np.abs(dvh) <= policy.dv_max + 1e-6)
        sl = slice(k * n_slow, (k + 1) * n_slow)
        parts.append(r.advance(n_slow, w[sl], load[sl], dvh))
    return loop.concat(parts)


def test_specs():
    p = baselines.train_policy("fixed")
    assert p.ctrl.policy == "fixed" and p.ctrl.vh_fixed == 2.0 and p.paper == "fixed 2 V"
    q = baselines.train_policy("fixed:1.5")
    assert q.ctrl.vh_fixed == 1.5 and q.paper == ""
    assert baselines.train_policy("heuristic").paper == "heuristic adaptive"
    assert baselines.train_policy("vesc").ctrl.policy == "vesc"
    for bad in ("fixed:9", "fixed:x", "nope", "vesc:2", "actor:"):
        with pytest.raises(ParameterError):
            baselines.train_policy(bad)
    with pytest.raises(ModelFileError, match="does not exist"):
        baselines.train_policy("actor:/nonexistent/run")


@pytest.mark.parametrize("spec", ["fixed", "heuristic", "vesc"])
def test_builtin_policies_stay_within_their_bounds(spec):
    tr = _run(baselines.train_policy(spec))
    v = tr["V_h_policy"][1500:]  # the policy's V_h (the carrier fades in the EMF region)
    assert np.all((v >= CP.vh_min) & (v <= CP.vh_max))
    if spec == "fixed":
        assert np.all(tr["V_h_policy"] == 2.0)
    elif spec == "vesc":
        # V_run at no load, rising with |i_q| towards V_max at rated current
        assert np.all((v >= CP.vesc_v_run) & (v <= CP.vesc_v_max))
        frac = np.abs(tr["i_q"][1500:]).mean(axis=0) / PARS.motor.i_n
        law = CP.vesc_v_run + (CP.vesc_v_max - CP.vesc_v_run) * np.minimum(frac, 1.0)
        np.testing.assert_allclose(v.mean(axis=0), law, atol=0.1)
    else:
        mean = v.mean(axis=0)
        assert mean[1] > mean[0] > mean[2]  # more under load, less at speed


def _save_actor(actor, folder, algo="pirl"):
    from pirlhfi.train.actor_io import save_actor

    folder.mkdir(parents=True, exist_ok=True)
    save_actor(actor, folder, {"algo": algo})


def test_float_actor_policy_is_bounded_and_drives_the_external_input(tmp_path, make_actor):
    actor = make_actor(n_obs=6, seed=3)
    _save_actor(actor, tmp_path / "run")
    (tmp_path / "run" / "result.json").write_text(
        json.dumps({"converged_at_episode": 120, "converged_wall_s": 33.0})
    )
    p = baselines.train_policy(f"actor:{tmp_path / 'run'}")
    assert p.ctrl.policy == "external" and p.paper == "PIRL" and p.name == "PIRL [run]"
    assert p.training["converged_at_episode"] == 120 and p.dv_max == pytest.approx(0.5)
    tr = _run(p, seconds=0.2)
    v = tr["V_h_policy"]
    assert np.all((v >= CP.vh_min) & (v <= CP.vh_max))
    step = np.abs(np.diff(v, axis=0))
    assert step.max() <= p.dv_max + 1.0 / 1024 + 1e-12
    # V_h changes only in the 1 ms task (every 10th tick)
    changed = np.flatnonzero(step.max(axis=1) > 0) + 1
    assert changed.size > 0 and np.all(changed % PARS.timing.n_slow == 0)


def test_corrupt_actor_is_a_clear_error(tmp_path, make_actor):
    _save_actor(make_actor(n_obs=5), tmp_path / "run")
    (tmp_path / "run" / "actor.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ModelFileError, match="not a readable"):
        baselines.train_policy(f"actor:{tmp_path / 'run'}")


def test_obs_si_uses_the_documented_lsbs():
    from pirlhfi.sim.fw_ref.formats import OBS_LSB

    raw = np.array([[256, -512, 64, 1024, 2048, 8192]], dtype=np.int16)
    got = baselines.obs_si(raw, 6)[0]
    np.testing.assert_allclose(got, raw[0] * np.array(OBS_LSB))
    assert got[5] == 2.0 and got[0] == 1.0  # 8192 × 2^-12 V, 256 × 2^-8 A
