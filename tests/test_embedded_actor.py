"""The embedded actor inside the golden controller (policy actor), its export defaults and the
Runner's public partial reset and state snapshot."""

from __future__ import annotations

import json
import math
import shutil
from fractions import Fraction

import numpy as np
import pytest
import torch
from contracts import contract

from pirlhfi.export import export_run, quantize
from pirlhfi.sim import loop
from pirlhfi.sim.actor_contract import CONTRACT_KEY, contract_dict
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp, vh_law
from pirlhfi.sim.fw_ref.formats import OBS_LSB, Q_V
from pirlhfi.sim.loop import Runner
from pirlhfi.sim.metrics import position_error
from pirlhfi.sim.params import SimPars
from pirlhfi.train import actor_io, baselines
from pirlhfi.train.env import OBS_MEAN, OBS_SCALE
from pirlhfi.train.networks import Actor

PARS = SimPars()
N_SLOW = PARS.timing.n_slow
# motors: (rpm, load per unit of T_n)
POINTS = np.array([[100.0, 0.5], [300.0, 0.0], [30.0, 0.3]])
STEPS = 300  # 0.3 s of 1 ms actions
VH0 = [1.0, 3.5, 2.0]  # V, initial carrier amplitude per motor


def _actor(n_obs: int) -> Actor:
    """A seeded actor whose ΔV_h depends on the state: random layers, the output scaled so
    tanh stays mostly unsaturated; with V_h as input, two hidden units carry ±(V_h − 2.25 V)
    to the output, so V_h is held mid-range instead of running into a clip."""
    torch.manual_seed(11 + n_obs)
    a = Actor(contract(n_obs, 0.25, (64, 64), OBS_MEAN[:n_obs], OBS_SCALE[:n_obs]))
    l1, l2, out = a.net[0], a.net[2], a.net[4]
    with torch.no_grad():
        out.weight.mul_(0.5)
        out.bias.zero_()
        if n_obs == 6:
            for unit, sign in ((0, 1.0), (1, -1.0)):
                l1.weight[unit] = 0.0
                l1.weight[unit, 5] = sign
                l1.bias[unit] = 0.0
                l2.weight[unit] = 0.0
                l2.weight[unit, unit] = 1.0
                l2.bias[unit] = 0.0
                out.weight[0, unit] = -2.0 * sign
    return a.eval()


def _profiles():
    t = np.arange(STEPS * N_SLOW)[:, None] * PARS.timing.T_s
    w = POINTS[:, 0] * np.clip(t / 0.05, 0, 1)
    load = POINTS[:, 1] * PARS.motor.T_n * np.clip((t - 0.05) / 0.05, 0, 1)
    return w, load


def _float_loop(actor: Actor):
    """The float actor driving the controller's external input (as the env and actor:RUN do);
    returns (trace, observations SI per step)."""
    w, load = _profiles()
    r = Runner(PARS, loop.golden(PARS, CtrlPars(policy="external"), len(POINTS)), 3)
    r.reset(vh0=VH0)
    parts, seen = [], []
    for k in range(STEPS):
        x = baselines.obs_si(r.observation(), actor.n_obs)
        seen.append(x.astype(np.float64))
        with torch.no_grad():
            dvh = actor(torch.from_numpy(x)).numpy()[:, 0].astype(np.float64)
        sl = slice(k * N_SLOW, (k + 1) * N_SLOW)
        parts.append(r.advance(N_SLOW, w[sl], load[sl], dvh))
    return loop.concat(parts), seen


def _embedded_loop(model: mlp.MlpModel, out_lsb: float):
    """The integer actor inside the controller; returns (trace, obs_vec and actor_out after
    every block's slow task)."""
    w, load = _profiles()
    cp = CtrlPars(policy="actor", actor_out_lsb=out_lsb)
    r = Runner(PARS, loop.golden(PARS, cp, len(POINTS), model), 3)
    r.reset(vh0=VH0)
    parts, obs, out = [], [], []
    for k in range(STEPS):
        sl = slice(k * N_SLOW, (k + 1) * N_SLOW)
        parts.append(r.advance(N_SLOW, w[sl], load[sl], 0.0))
        obs.append(r.controller.states["obs_vec"].copy())
        out.append(r.controller.states["actor_out"][:, 0].copy())
    trace = loop.concat(parts)
    return trace, np.array(obs), np.array(out)


@pytest.fixture(scope="module", params=[6, 5])
def exported(request, tmp_path_factory):
    """(actor, Quantized, export folder) of an actor calibrated on its own float closed loop."""
    n_obs = request.param
    actor = _actor(n_obs)
    tmp = tmp_path_factory.mktemp(f"emb{n_obs}")
    actor_io.save_actor(actor, tmp / "run")
    trace, seen = _float_loop(actor)
    calib = np.concatenate(seen)
    np.save(tmp / "calib.npy", calib)
    export_run.export(tmp / "run", tmp / "exp", calib=tmp / "calib.npy")
    lsb = export_run.default_in_lsb(actor)
    q = quantize.quantize(actor, lsb, calib)
    return actor, q, tmp, trace


def test_export_defaults_are_the_controller_formats(exported):
    actor, q, tmp, _ = exported
    model, out_lsb, _ = actor_io.load_model(tmp / "exp")
    assert out_lsb == 2.0**-Q_V
    assert q.in_lsb == list(OBS_LSB[: actor.n_obs])
    for name, value in model._asdict().items():  # the file holds the model quantize builds
        assert np.array_equal(value, getattr(q.model, name)), name


def test_embedded_dvh_is_the_float_actor_within_the_quantizer_bound(exported):
    actor, q, tmp, _ = exported
    model, out_lsb, _ = actor_io.load_model(tmp / "exp")
    _, obs, out = _embedded_loop(model, out_lsb)
    x = obs[:, :, : actor.n_obs].reshape(-1, actor.n_obs)
    x = np.clip(x, q.model.in_lo, q.model.in_hi)  # what the actor sees: clamped to its range
    with torch.no_grad():
        x_si = (x * np.array(OBS_LSB[: actor.n_obs])).astype(np.float32)  # exact: 2^-q LSBs
        ref = actor(torch.from_numpy(x_si)).numpy()[:, 0].astype(np.float64)
    fixed = out.reshape(-1) * out_lsb
    bound = quantize.error_bound(q)
    assert np.max(np.abs(fixed - ref)) <= bound + 1e-6
    assert np.unique(out).size >= 10  # the actor really acts (not a constant)


def test_embedded_closed_loop_matches_the_float_actor_closed_loop(exported):
    actor, _, tmp, float_trace = exported
    if actor.n_obs == 5:
        # without V_h as input the amplitude is an open integrator of the actor's output: the
        # per-step quantization error adds up (0.13 V after 0.3 s in this scenario)
        pytest.skip("closed-loop comparison needs the V_h-observing (paper+vh) actor")
    model, out_lsb, _ = actor_io.load_model(tmp / "exp")
    emb, _, _ = _embedded_loop(model, out_lsb)
    settle = 1000  # ticks: 0.1 s
    for tr in (float_trace, emb):
        assert not np.any(np.isnan(tr["V_h"]))
    vh_f, vh_e = float_trace["V_h"][settle:], emb["V_h"][settle:]
    assert np.all(np.abs(vh_f.mean(axis=0) - vh_e.mean(axis=0)) < 0.1)
    assert np.max(np.ptp(emb["V_h"], axis=0)) > 0.5  # V_h moves under the actor
    err_f = position_error(float_trace["theta_e"], float_trace["theta_e_hat"])[settle:]
    err_e = position_error(emb["theta_e"], emb["theta_e_hat"])[settle:]
    rms_f = np.degrees(np.sqrt(np.mean(err_f**2, axis=0)))
    rms_e = np.degrees(np.sqrt(np.mean(err_e**2, axis=0)))
    assert np.all(np.abs(rms_e - rms_f) <= 0.15 * rms_f + 0.2)


def test_embedded_policy_runs_from_an_export_or_a_run(exported):
    actor, _, tmp, _ = exported
    from pirlhfi.export import policies

    from_export = baselines.train_policy(f"embedded:{tmp / 'exp'}")
    from_run = policies.make_policy(f"embedded:{tmp / 'run'}")
    assert from_export.ctrl.policy == from_run.ctrl.policy == "actor"
    assert from_export.act is None and from_export.model is not None
    assert int(from_run.model.sizes[0]) == actor.n_obs
    with pytest.raises(ModelFileError, match="neither"):
        policies.make_policy(f"embedded:{tmp}")
    with pytest.raises(ModelFileError, match="holds no"):
        baselines.train_policy(f"embedded:{tmp / 'run'}")  # the train layer does not quantize


def test_a_run_holding_its_export_is_refused_and_exports_are_named_by_their_run(exported, tmp_path):
    """embedded:RUN must not quantize the float actor anew when RUN/export holds the actor the
    run deploys (a sweep's layout); two RUN/export folders get two names."""
    _, _, tmp, _ = exported
    from pirlhfi.export import policies

    names = []
    for run in ("pirl_s0", "pirl_s1"):
        shutil.copytree(tmp / "run", tmp_path / run)
        shutil.copytree(tmp / "exp", tmp_path / run / "export")
        with pytest.raises(ModelFileError, match="holds its export"):
            policies.make_policy(f"embedded:{tmp_path / run}")
        names.append(policies.make_policy(f"embedded:{tmp_path / run / 'export'}").name)
    assert names[0] != names[1] and all(
        f"{r}/export" in n for r, n in zip(("pirl_s0", "pirl_s1"), names, strict=True)
    )


def test_actor_output_lsb_is_converted_by_an_exact_shift():
    cfg = np.zeros(1, dtype=vh_law.vh_cfg_t)
    rng = np.random.default_rng(0)
    for shift in (0, 1, 2, 7, 20):
        cfg["actor_shift"] = shift
        for y in rng.integers(-(2**31), 2**31, 200):
            exact = Fraction(int(y), 2**shift)
            assert vh_law.actor_cmd(cfg[0], int(y)) == math.floor(exact + Fraction(1, 2))
    assert CtrlPars(actor_out_lsb=2.0**-12).actor_out_lsb == 2.0**-12
    for bad in (1e-3, 2.0**-9, 2.0**-31, 0.0, float("nan")):
        with pytest.raises(ParameterError, match="actor_out_lsb"):
            CtrlPars(actor_out_lsb=bad)


def test_policy_actor_needs_a_fitting_model(exported):
    _, q, _, _ = exported
    r = Runner(PARS, loop.golden(PARS, CtrlPars(policy="actor"), 1), 0)
    with pytest.raises(ParameterError, match="status 8"):
        r.reset()
    wide = Actor(contract(6, 0.25, (ctrl.MLP_MAX_WIDTH + 2,), OBS_MEAN, OBS_SCALE))
    states = OBS_MEAN + OBS_SCALE * np.random.default_rng(0).standard_normal((500, 6))
    qw = quantize.quantize(wide, np.array(OBS_LSB), states)
    assert not ctrl.actor_ok(qw.model) and ctrl.actor_ok(q.model)
    assert not ctrl.actor_ok(mlp.EMPTY)
    Runner(
        PARS, loop.golden(PARS, CtrlPars(policy="fixed"), 1, qw.model), 0
    ).reset()  # ignored: not actor


def test_corrupt_integer_model_is_a_clear_error(exported, tmp_path):
    a, q, _, _ = exported
    good = actor_io.model_bytes(q.model, 2.0**-10, a.contract)
    (tmp_path / actor_io.MODEL_FILE).write_bytes(good[:-7])
    with pytest.raises(ModelFileError, match="not a readable"):
        actor_io.load_model(tmp_path)
    broken = q.model._replace(w_off=q.model.w_off + 1)
    (tmp_path / actor_io.MODEL_FILE).write_bytes(actor_io.model_bytes(broken, 2.0**-10, a.contract))
    with pytest.raises(ModelFileError, match="w_off"):
        actor_io.load_model(tmp_path)


def test_integer_model_of_the_old_bias_format_is_refused(exported, tmp_path):
    """A file without the folded-rounding bias marker (written before the change) would run
    half an output LSB off on every neuron: it is refused, naming the marker."""
    from safetensors.numpy import load, save

    a, q, _, _ = exported
    good = actor_io.model_bytes(q.model, 2.0**-10, a.contract)
    tensors = load(good)
    del tensors[actor_io.BIAS_ROUNDING]
    meta = {CONTRACT_KEY: json.dumps(contract_dict(a.contract))}
    (tmp_path / actor_io.MODEL_FILE).write_bytes(save(tensors, metadata=meta))
    with pytest.raises(ModelFileError, match="no bias_rounding marker"):
        actor_io.load_model(tmp_path)
    (tmp_path / actor_io.MODEL_FILE).write_bytes(good)
    assert actor_io.load_model(tmp_path).contract == a.contract


def test_integer_model_keeps_its_contract_and_refuses_a_file_without_one(exported, tmp_path):
    """The contract written into the model file is read back field for field; a file without
    one (written before the contract existed) is refused: no reader defaults the command."""
    from safetensors.numpy import load, save

    a, q, _, _ = exported
    target = a.contract.__class__(**{**a.contract.__dict__, "command": "target"})
    (tmp_path / actor_io.MODEL_FILE).write_bytes(actor_io.model_bytes(q.model, 2.0**-10, target))
    assert actor_io.load_model(tmp_path).contract == target
    tensors = load(actor_io.model_bytes(q.model, 2.0**-10, a.contract))
    (tmp_path / actor_io.MODEL_FILE).write_bytes(save(tensors, metadata={"command": "delta"}))
    with pytest.raises(ModelFileError, match="no actor_contract"):
        actor_io.load_model(tmp_path)


# ---- Runner: partial reset, per-motor initial V_h, state snapshot ------------------------------


def _advance(r: Runner, ticks: int):
    w = np.array([50.0, 200.0, 120.0])[: r.n]
    load = np.array([0.5, 0.0, 1.0])[: r.n]
    return r.advance(ticks, w, load, 0.0)


def test_partial_reset_leaves_the_other_motors_untouched():
    a = Runner(PARS, loop.golden(PARS, CtrlPars(policy="heuristic"), 3), 5)
    b = Runner(PARS, loop.golden(PARS, CtrlPars(policy="heuristic"), 3), 5)
    for r in (a, b):
        r.reset(theta_e=[0.1, -0.2, 0.3])
        _advance(r, 400)
    mask = np.array([False, True, False])
    b.reset(theta_e=0.05, vh0=[9.0, 3.0, 9.0], mask=mask)
    assert b.controller.states["vh"]["vh"][1] == 3 * 2**Q_V and b.plant.w_m[1] == 0.0
    assert b.plant.w_m[0] != 0.0 and b.k == a.k
    ta, tb = _advance(a, 600), _advance(b, 600)
    for key in ("theta_e", "theta_e_hat", "V_h", "i_q_meas", "T_e"):
        assert np.array_equal(ta[key][:, ~mask], tb[key][:, ~mask]), key
    assert not np.array_equal(ta["theta_e"][:, 1], tb["theta_e"][:, 1])
    assert np.max(np.abs(position_error(tb["theta_e"][:, 1], tb["theta_e_hat"][:, 1]))) < 0.5


def test_runner_state_round_trip_continues_exactly():
    a = Runner(PARS, loop.golden(PARS, CtrlPars(policy="vesc"), 2), 9)
    a.reset(theta_e=[0.2, -0.1], vh0=[1.0, 3.5])
    _advance(a, 250)
    snap = a.get_state()
    ta = _advance(a, 300)
    b = Runner(PARS, loop.golden(PARS, CtrlPars(policy="vesc"), 2), 1)
    b.reset()
    _advance(b, 37)
    b.set_state(snap)
    tb = _advance(b, 300)
    for key in ta:
        assert np.array_equal(ta[key], tb[key]), key
    with pytest.raises(ParameterError, match="set_state"):
        Runner(PARS, loop.golden(PARS, CtrlPars(), 3), 0).set_state(snap)
