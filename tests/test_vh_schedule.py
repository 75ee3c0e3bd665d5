"""The command mode "schedule" (sim/fw_ref/vh_law.py CMD_SCHEDULE): the actor's output is a
correction to the tuned schedule's target. The golden block against the SI schedule; the C
equal to the golden model (blocks, fuzzed controller, the embedded actor in the closed loop);
the zero-output actor IS the heuristic policy, tick for tick; the contract carries the
schedule (round trip, older versions, refusals, students); the trainer starts at the schedule
and keeps an actor whose validation score is never above the schedule's."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
import torch
from test_fw_c_lockstep import fuzz_inputs
from toy_env import make_toy_env

from pirlhfi import config
from pirlhfi.export import export_run, quantize
from pirlhfi.export.sizing import distil
from pirlhfi.sim import scenarios
from pirlhfi.sim.actor_contract import (
    SCHEDULE_KEYS,
    ActorContract,
    contract_dict,
    read_contract,
)
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, paper_setup
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.sim.fw_ref import status, vh_law
from pirlhfi.sim.fw_ref.formats import OBS_LSB, Q_V, speed_lsb
from pirlhfi.sim.params import SimPars
from pirlhfi.train.actor_io import load_actor, save_actor
from pirlhfi.train.baselines import Policy, actor_policy
from pirlhfi.train.ddpg import DDPGConfig, Learner, train
from pirlhfi.train.env import OBS_MEAN, OBS_SCALE, EnvConfig, HfiAmplitudeVecEnv
from pirlhfi.train.evaluate import run_policy
from pirlhfi.train.networks import Actor
from pirlhfi.verify import c_controller as cc
from pirlhfi.verify import lockstep, sil

PARS = SimPars()  # table1
TUNED = {"heur_va": 1.8532, "heur_vi": -0.1559, "heur_vw": -0.0607}  # headroom quick fit
SCHED = CtrlPars(vh_command="schedule", **TUNED)
# corners 3.9, 4.5, 0.3, 0.9 V: above vh_max 4 V at (I_n, 0), below vh_min 0.5 V at (0, w_n)
OUTSIDE = SCHED.with_changes(heur_va=3.9, heur_vi=0.6, heur_vw=3.6)
VQ = 2**Q_V


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return cc.build_ctrl(cbuild_dir)


def _vh_cfg(cp: CtrlPars):
    return build_cfg(cp, PARS, 1)[0]["vh"].copy()


def _state(cfg):
    s = np.zeros(1, dtype=vh_law.vh_state_t)[0]
    assert vh_law.init(s, cfg) == status.OK
    return s


def _contract(cp: CtrlPars = SCHED, hidden=(64, 64)) -> ActorContract:
    half = 0.5 * (cp.vh_max - cp.vh_min)
    return ActorContract.make(cp, 6, half, OBS_MEAN, OBS_SCALE, hidden)


# ---- the block -------------------------------------------------------------------------------


def test_schedule_target_is_the_si_schedule():
    """schedule_target (Q10 V) equals clip(V_a + V_i min(|i_q|/I_n, 1) − V_w min(|w|/w_n, 1),
    vh_min, vh_max) computed in SI from CtrlPars, within the Q10 rounding (2 LSB), over ±2 I_n
    and ±2 w_n, for the tuned schedule and for one that leaves the range above and below."""
    m = PARS.motor
    for cp in (SCHED, OUTSIDE):
        cfg = _vh_cfg(cp)
        w_n = cp.w_rated_rpm * 2 * math.pi / 60 * m.n_p  # rad/s electrical
        rng = np.random.default_rng(1)
        for _ in range(2000):
            i_q = rng.uniform(-2, 2) * m.i_n
            w = rng.uniform(-2, 2) * w_n
            want = cp.heur_va + cp.heur_vi * min(abs(i_q) / m.i_n, 1.0)
            want = min(max(want - cp.heur_vw * min(abs(w) / w_n, 1.0), cp.vh_min), cp.vh_max)
            got = vh_law.schedule_target(
                cfg, round(i_q * VQ), round(w / speed_lsb(PARS.timing.T_s))
            )
            assert abs(got / VQ - want) <= 2 / VQ, (cp.heur_va, i_q, w)


def test_c_schedule_target_equals_the_golden_one_inside_and_at_the_clip(mod):
    """fw_vh_law_schedule_target equals the golden schedule_target on 5,000 random (i_q, w)
    over ±3 I_n and ±3 w_n for a schedule that leaves [vh_min, vh_max] on both sides, and both
    clips are reached."""
    rec = _vh_cfg(OUTSIDE)
    arr = np.array([rec], dtype=rec.dtype)
    pc = mod.ffi.from_buffer("fw_vh_cfg_t *", arr)
    rng = np.random.default_rng(5)
    i_n, w_n = PARS.motor.i_n * VQ, 2**40 / int(rec["k_w"])  # k_w = 2^40 / w_n (BAPT)
    got = set()
    for _ in range(5000):
        i_q, w = int(rng.uniform(-3, 3) * i_n), int(rng.uniform(-3, 3) * w_n)
        g = int(vh_law.schedule_target(arr[0], i_q, w))
        assert mod.lib.fw_vh_law_schedule_target(pc, i_q, w) == g, (i_q, w)
        got.add(g)
    assert {int(rec["vh_min"]), int(rec["vh_max"])} <= got


def test_schedule_command_slews_the_correction_and_follows_the_schedule_at_once():
    """Mode schedule: V_h − schedule_target (the correction in use) moves toward cmd by at most
    vh_slew per slow task, reaches it and holds, while the operating point jumps every slow task
    (the schedule part follows it at once); a zero command is the heuristic's dV_h from any V_h
    and operating point, at the default slew."""
    cfg = _vh_cfg(SCHED.with_changes(policy="external"))
    assert cfg["cmd_slew"] < round(0.5 * VQ)  # the slew binds on the 0.8 V step below
    s = _state(cfg)
    rng = np.random.default_rng(3)
    cmd, corr = round(0.8 * VQ), []
    for _ in range(12):
        i_q, w = round(rng.uniform(0, 40) * VQ), int(rng.integers(0, 40_000))
        vh_law.step(s, cfg, vh_law.target_dvh(s, cfg, i_q, w, cmd), 0)
        corr.append(int(s["vh"]) - int(vh_law.schedule_target(cfg, i_q, w)))
    assert np.all(np.abs(np.diff([0, *corr])) <= cfg["cmd_slew"])
    assert corr[-1] == corr[-5] == cmd and corr[0] != cmd  # slewed there, then it holds
    heur = _vh_cfg(SCHED.with_changes(policy="heuristic"))
    s = _state(cfg)
    for _ in range(500):
        s["vh"] = int(rng.integers(cfg["vh_min"], cfg["vh_max"] + 1))
        i_q, w = (int(v) for v in rng.integers(-(1 << 17), 1 << 17, 2))
        assert vh_law.target_dvh(s, cfg, i_q, w, 0) == vh_law.target_dvh(s, heur, i_q, w, 0)


def test_init_refuses_an_unknown_mode_and_a_schedule_without_slew(mod):
    """Golden and C init: command mode 3 and mode schedule with cmd_slew 0 are ERR_VH."""
    for field, value in (("cmd_mode", 3), ("cmd_slew", 0)):
        rec = _vh_cfg(SCHED.with_changes(policy="external"))
        rec[field] = value
        arr = np.array([rec], dtype=rec.dtype)
        c = np.zeros(1, dtype=vh_law.vh_state_t)
        ps = mod.ffi.from_buffer("fw_vh_state_t *", c, True)
        pc = mod.ffi.from_buffer("fw_vh_cfg_t *", arr)
        assert mod.lib.fw_vh_law_init(ps, pc) == vh_law.init(c[0].copy(), arr[0]) == status.ERR_VH


# ---- C against the golden model ----------------------------------------------------------------


@pytest.mark.parametrize("kind", ("random", "stuck", "slew"))
def test_c_controller_schedule_command_identical(mod, kind):
    """Policy external in mode schedule through fuzzed ADC codes and commands: the C equals
    the golden model in every state and output field after every tick."""
    cfg = build_cfg(SCHED.with_changes(policy="external"), PARS, 1)
    res = lockstep.lockstep_inputs(mod, cfg, fuzz_inputs(kind, 3000, seed=13))
    assert res.status_golden == res.status_c == status.OK
    assert res.mismatch is None, str(res.mismatch)


@pytest.fixture(scope="module")
def schedule_export(tmp_path_factory):
    """A small random schedule actor (its contract: SCHED), exported."""
    torch.manual_seed(5)
    actor = Actor(_contract(hidden=(16, 16)))
    run_dir = tmp_path_factory.mktemp("run")
    export_run.save_actor(actor, run_dir)
    out = tmp_path_factory.mktemp("exp") / "export"
    opts = quantize.QuantOptions(out_lsb=2.0**-12)
    export_run.export(run_dir, out, in_lsb=list(OBS_LSB), opts=opts)
    return cc.load_export(out)


def test_embedded_schedule_actor_lockstep_in_closed_loop(cbuild_dir, schedule_export):
    """The exported schedule actor inside the C ISR (policy actor, its contract's command and
    schedule) equals the golden controller tick for tick on quick scenarios, and its V_h is
    neither the schedule's nor constant (the comparison is not vacuous)."""
    amod = cc.build_ctrl(cbuild_dir, actor=schedule_export)
    assert schedule_export.contract == _contract(hidden=(16, 16))
    cp = schedule_export.contract.ctrl(paper_setup(CtrlPars()))
    cp = cp.with_changes(policy="actor", actor_out_lsb=schedule_export.out_lsb)
    assert cp.vh_command == "schedule" and cp.heur_va == TUNED["heur_va"]
    for sc in scenarios.quick(PARS).scenarios[:2]:
        res = sil.run_scenario(amod, PARS, cp, sc, 0.15, actor=schedule_export)
        assert res.mismatch is None, (sc.name, str(res.mismatch))
        heur = sil.run_scenario(amod, PARS, cp.with_changes(policy="heuristic"), sc, 0.15,
                                lockstep=False)  # fmt: skip
        assert not np.array_equal(res.trace["V_h"], heur.trace["V_h"])
        assert np.ptp(res.trace["V_h"]) > 0.05


# ---- the zero correction is the schedule ------------------------------------------------------


def test_zero_initialized_schedule_actor_is_the_heuristic_policy_tick_for_tick():
    """The trainer's initial schedule actor outputs exactly 0 V; driving the controller (as a
    float actor on the external input, and quantized as the embedded actor) it gives the
    heuristic policy's closed loop with the same parameters: the same V_h on every tick and
    the same cost J (the slew set wide, so only the schedule moves V_h)."""
    base = paper_setup(SCHED.with_changes(vh_slew=16.0))
    torch.manual_seed(0)
    learner = Learner(DDPGConfig(), _contract(base))
    obs = torch.as_tensor(OBS_MEAN + OBS_SCALE * np.random.default_rng(0).standard_normal((500, 6)))
    assert torch.count_nonzero(learner.actor(obs.float())) == 0
    q = quantize.quantize(learner.actor.eval(), np.array(OBS_LSB), obs.numpy())
    ctrl_actor = learner.actor.contract.ctrl(base)
    ctrl_actor = ctrl_actor.with_changes(policy="actor", actor_out_lsb=q.opts.out_lsb)
    sset = scenarios.quick(PARS)
    sset = scenarios.ScenarioSet(sset.scenarios[:3], 0.25, 0.1)
    keys = ("V_h",)
    heur = run_policy(Policy("heuristic", base.with_changes(policy="heuristic")), sset, PARS, 0,
                      progress=False, trace_keys=keys)  # fmt: skip
    runs = [
        run_policy(actor_policy(learner.actor, base, "zero float"), sset, PARS, 0,
                   progress=False, trace_keys=keys),
        run_policy(Policy("zero embedded", ctrl_actor, model=q.model), sset, PARS, 0,
                   progress=False, trace_keys=keys),
    ]  # fmt: skip
    for r in runs:
        for name, tr in heur.traces.items():
            assert np.array_equal(r.traces[name]["V_h"], tr["V_h"]), (r.name, name)
        assert [x["mean_cost_J"] for x in r.rows] == [x["mean_cost_J"] for x in heur.rows]
    spans = [np.ptp(tr["V_h"][len(tr["V_h"]) // 2 :]) for tr in heur.traces.values()]
    assert max(spans) > 0.01  # the schedule moves V_h with the operating point
    fixed = run_policy(Policy("fixed", base), sset, PARS, 0, progress=False, trace_keys=keys)
    assert any(
        not np.array_equal(fixed.traces[n]["V_h"], tr["V_h"]) for n, tr in heur.traces.items()
    )


# ---- configuration and environment ------------------------------------------------------------


def test_schedule_leaving_the_vh_range_loads_from_toml(tmp_path):
    """A fitted schedule may leave [vh_min, vh_max] at a corner of its domain (the clip in
    schedule_target then sets V_h there): a TOML [ctrl] section with one loads in mode
    schedule."""
    good = tmp_path / "outside.toml"
    good.write_text(
        '[pipeline]\nplant = "table1"\n[ctrl]\nvh_command = "schedule"\n'
        + "".join(f"{k} = {getattr(OUTSIDE, k)}\n" for k in TUNED)
    )
    assert config.load(good).ctrl.heur_va == OUTSIDE.heur_va


def test_env_action_is_the_correction_within_dv_max():
    """The environment in mode schedule: the action bound is env.dv_max (not a target's half
    range) and the contract of its actors carries it and the schedule."""
    from pirlhfi.train.ddpg import env_contract

    env = HfiAmplitudeVecEnv(2, EnvConfig(dv_max=0.4), PARS, paper_setup(SCHED))
    assert env.command == "schedule" and env.dv_max == 0.4
    assert env.single_action_space.high[0] == np.float32(0.4)
    c = env_contract(env, (8,))
    assert (c.command, c.action_bound, c.heur_va) == ("schedule", 0.4, TUNED["heur_va"])
    assert (c.heur_vi, c.heur_vw) == (TUNED["heur_vi"], TUNED["heur_vw"])
    assert c.w_rated_rpm == SCHED.w_rated_rpm


# ---- the contract ---------------------------------------------------------------------------


def test_contract_carries_the_schedule_round_trip_and_applies_it(tmp_path):
    """Version 3 writes the schedule; it reads back equal (dict and actor files); ctrl()
    applies it for a schedule actor and leaves the base's schedule alone for the others,
    whose contracts hold none (so two target actors never differ by a heuristic setting)."""
    c = _contract()
    d = contract_dict(c)
    assert d["version"] == 3 and all(d[k] == getattr(SCHED, k) for k in SCHEDULE_KEYS)
    assert read_contract(d, "x") == c
    torch.manual_seed(1)
    save_actor(Actor(c), tmp_path)
    assert load_actor(tmp_path)[0].contract == c
    run = c.ctrl(CtrlPars(heur_va=3.0, heur_vi=0.0, heur_vw=0.0, w_rated_rpm=900.0))
    assert run.vh_command == "schedule"
    assert all(getattr(run, k) == getattr(SCHED, k) for k in SCHEDULE_KEYS)
    tgt = _contract(CtrlPars(vh_command="target", heur_va=3.0))
    assert all(getattr(tgt, k) is None for k in SCHEDULE_KEYS)
    assert tgt == _contract(CtrlPars(vh_command="target"))
    base = CtrlPars(heur_va=3.0)
    assert tgt.ctrl(base).heur_va == 3.0 and tgt.ctrl(base).vh_command == "target"


def test_older_contracts_read_without_a_schedule_and_mismatches_are_refused():
    """A version-2 contract reads as no schedule; one claiming command "schedule" is refused,
    as are a version 3 without the schedule's keys, a schedule actor without values, a
    non-schedule actor with them, and (require_same) a schedule that differs."""
    tgt = _contract(CtrlPars(vh_command="target"))
    old = contract_dict(tgt)
    old["version"] = 2
    for k in SCHEDULE_KEYS:
        old.pop(k)
    assert read_contract(old, "v2") == tgt
    with pytest.raises(ModelFileError, match="version 2 has command 'schedule'"):
        read_contract({**old, "command": "schedule"}, "v2 schedule")
    d = contract_dict(_contract())
    d.pop("heur_vi")
    with pytest.raises(ModelFileError, match=r"missing \['heur_vi'\]"):
        read_contract(d, "v3 without heur_vi")
    with pytest.raises(ModelFileError, match="schedule actor needs"):
        replace(_contract(), heur_vw=None)
    with pytest.raises(ModelFileError, match="belong to command 'schedule'"):
        replace(tgt, heur_va=1.0)
    other = _contract(SCHED.with_changes(heur_va=1.9))
    with pytest.raises(ModelFileError, match=re.escape("heur_va: 1.9 != 1.8532")):
        _contract().require_same(other, "file", ignore_hidden=True)


def test_student_of_a_schedule_teacher_keeps_command_and_schedule():
    """A distilled student (export/sizing.py distil: with_hidden) of a schedule teacher has
    its teacher's contract but the widths: the command and the schedule included."""
    torch.manual_seed(2)
    teacher = Actor(_contract(hidden=(32, 32)))
    states = OBS_MEAN + OBS_SCALE * np.random.default_rng(3).standard_normal((256, 6))
    student, _ = distil(teacher, (8,), states, steps=20)
    assert student.contract == teacher.contract.with_hidden((8,))
    assert student.contract.command == "schedule"
    assert all(getattr(student.contract, k) == getattr(SCHED, k) for k in SCHEDULE_KEYS)
    teacher.contract.require_same(student.contract, "student", ignore_hidden=True)


# ---- training -----------------------------------------------------------------------------------


def _schedule_toy_env(num_envs: int):
    """The toy task whose controller settings (what goes into the contract) are a schedule's."""
    env = make_toy_env(num_envs)
    env.ctrl_pars = paper_setup(SCHED)
    return env


def test_training_validates_the_initial_schedule_and_never_keeps_worse(tmp_path):
    """A schedule actor is validated at episode 0 with exactly zero output (the schedule);
    when no later actor scores better, the kept actor is that zero actor, so the kept score is
    never above the schedule's; a later better score replaces it."""
    probe = torch.as_tensor(np.random.default_rng(4).standard_normal((64, 5)), dtype=torch.float32)
    cfg = DDPGConfig(episodes=12, num_envs=4, learning_starts=400, buffer_size=5000,
                     batch_size=64, eval_every=4, checkpoint_every=12, hidden=(16, 16),
                     seed=1)  # fmt: skip
    for scores, best_at in (([1.0, 2.0, 3.0, 4.0], 0), ([5.0, 3.0, 4.0, 6.0], 1)):
        outputs, it = [], iter(scores)

        def validate(actor, it=it, outputs=outputs) -> float:
            outputs.append(actor(probe).detach().clone())
            return next(it)

        out = tmp_path / f"run{best_at}"
        result = train(cfg, _schedule_toy_env, out, progress=False, validate=validate)
        assert [e for e, _ in result["validations"]] == [0.0, 4.0, 8.0, 12.0]
        assert torch.count_nonzero(outputs[0]) == 0
        assert torch.count_nonzero(outputs[-1]) > 0  # it learned something
        assert result["best_validation"]["score"] == min(scores) <= scores[0]
        kept, _ = load_actor(out)
        torch.testing.assert_close(kept(probe), outputs[best_at], rtol=0, atol=0)
        assert (out / "eval_log.csv").read_text().splitlines()[1].startswith("0,0,")
