"""The V_h floor (sim/fw_ref/vh_law.py floor_vh, CtrlPars vh_floor_v0 / vh_floor_vi): it holds
on every slow task whatever the policy commands, in the golden model and bit for bit in the C;
in the closed loop it keeps lock where a carrier far below the cliff loses it; it is validated
and travels in the actor contract."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from contracts import contract

from pirlhfi.export import quantize
from pirlhfi.sim import scenarios
from pirlhfi.sim.actor_contract import SCHEDULE_KEYS, ActorContract, contract_dict, read_contract
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, paper_setup
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp, status, vh_law
from pirlhfi.sim.fw_ref.formats import OBS_LSB, Q_V
from pirlhfi.sim.params import SimPars
from pirlhfi.train.baselines import Policy
from pirlhfi.train.env import OBS_MEAN, OBS_SCALE
from pirlhfi.train.evaluate import run_policy
from pirlhfi.train.networks import Actor
from pirlhfi.verify import lockstep
from pirlhfi.verify.c_controller import build_ctrl

PARS = SimPars()  # table1
FLOOR = {"vh_floor_v0": 1.44, "vh_floor_vi": 0.24}  # table1's measured floor (vh_law.py)
N_TICKS = 3000


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _fuzz(kind: str, n: int, seed: int) -> np.ndarray:
    """Controller inputs: ADC codes uniform (random) or one phase stuck at full scale for a
    third of the run each (stuck: a large sustained |i_q|, the floor's top); w_ref random;
    vh_cmd random over ±4 V, a tenth of them ±2^30 LSB instead (far below the cliff or far
    above vh_max)."""
    rng = np.random.default_rng(seed)
    ins = np.zeros(n, dtype=ctrl.ctrl_in_t)
    adc = rng.integers(0, 4096, (n, 3))
    if kind == "stuck":
        for ph in range(3):
            adc[ph * n // 3 : (ph + 1) * n // 3, ph] = 4095
    ins["adc"] = adc
    ins["w_ref"] = rng.integers(-(1 << 20), 1 << 20, n)
    cmd = rng.integers(-4 << Q_V, 4 << Q_V, n)
    far = rng.random(n) < 0.1
    cmd[far] = rng.choice([-(1 << 30), 1 << 30], int(far.sum()))
    ins["vh_cmd"] = cmd
    ins["adc_vdc"] = rng.integers(1229, 3277, n)  # the DC link at 0.6..1.6 x nominal (12 bits)
    return ins


def _down_actor():
    """A quantized actor (5 inputs, ΔV_h command, bound 0.5 V) whose output bias holds tanh at
    -1: it commands V_h down by 0.5 V on every slow task."""
    torch.manual_seed(3)
    cp = CtrlPars(vh_command="delta", **FLOOR)
    a = Actor(ActorContract.make(cp, 5, 0.5, OBS_MEAN[:5], OBS_SCALE[:5], (16,)))
    with torch.no_grad():
        a.net[-1].bias.fill_(-20.0)
    states = OBS_MEAN[:5] + OBS_SCALE[:5] * np.random.default_rng(0).standard_normal((500, 5))
    return quantize.quantize(a.eval(), np.array(OBS_LSB[:5]), states).model


CASES = {  # name: (CtrlPars changes, actor or None)
    "fixed 0.5 V": ({"policy": "fixed", "vh_fixed": 0.5}, None),
    "heuristic falling": ({"policy": "heuristic", "heur_va": 0.5, "heur_vi": -0.5}, None),
    "vesc": ({"policy": "vesc", "vesc_v_run": 0.5, "vesc_v_max": 1.0}, None),
    "external delta": ({"policy": "external", "vh_command": "delta"}, None),
    "external target": ({"policy": "external", "vh_command": "target"}, None),
    "actor": ({"policy": "actor", "vh_command": "delta"}, "down"),
}


def _cfg(changes: dict, floor: bool = True) -> np.ndarray:
    cp = CtrlPars(vh_min=0.5, **changes, **(FLOOR if floor else {}))
    return build_cfg(cp, PARS, 1)


def _floor_lsb(obs_iq: np.ndarray) -> np.ndarray:
    """The floor in Q10 V from the SI law, |i_q| from the observation's block-mean i_q."""
    frac = np.minimum(np.abs(obs_iq * OBS_LSB[1]) / PARS.motor.i_n, 1.0)
    return np.floor((FLOOR["vh_floor_v0"] + FLOOR["vh_floor_vi"] * frac) * 2**Q_V + 0.5)


@pytest.mark.parametrize("kind", ("random", "stuck"))
@pytest.mark.parametrize("case", sorted(CASES))
def test_floor_holds_on_every_slow_task_under_any_command(case, kind):
    """Golden controller on fuzzed inputs (three seeds): after every tick V_h (Q10 V) is within
    1 LSB above the SI floor of the last slow task's block-mean |i_q| (the observation's), at
    most vh_max, and the floor is reached in some run (the commands push V_h onto it; in one
    run of 3,000 ticks the random targets may stay above it)."""
    changes, actor = CASES[case]
    cfg = _cfg(changes)
    model = _down_actor() if actor else mlp.EMPTY
    reached = False
    for seed in (1, 2, 3):
        st, _, hist, _ = lockstep.golden_run(cfg, _fuzz(kind, N_TICKS, seed), model)
        assert st == status.OK
        vh = hist["vh"]["vh"].astype(np.int64)
        lo = _floor_lsb(hist["obs_vec"][:, 1].astype(np.float64))
        assert np.all(vh >= lo - 1), (case, seed)
        assert np.all(vh <= cfg[0]["vh"]["vh_max"])
        reached = reached or bool(np.any(vh <= lo + 1))
    assert reached, "the commands never pushed V_h onto the floor"


def test_floor_off_is_vh_min_alone():
    """Without floor fields the lower clip is vh_min at every current: the law as before."""
    c = _cfg({"policy": "external"}, floor=False)[0]["vh"]
    assert c["floor_v0"] == c["floor_vi"] == 0
    for i_q in (0, 1, 10**4, -(10**6), 1 << 30):
        assert vh_law.floor_vh(c, i_q) == c["vh_min"]


@pytest.mark.parametrize("kind", ("random", "stuck"))
@pytest.mark.parametrize("mode", ("delta", "target"))
def test_c_floor_is_the_golden_floor_tick_for_tick(mod, mode, kind):
    """The C controller with the floor on equals the golden one in every state field after
    every tick on the fuzzed commands (so it holds the floor where the golden one does)."""
    cfg = _cfg({"policy": "external", "vh_command": mode})
    res = lockstep.lockstep_inputs(mod, cfg, _fuzz(kind, N_TICKS, 2))
    assert res.status_golden == res.status_c == status.OK
    assert res.mismatch is None, str(res.mismatch)


def test_c_floor_block_equals_golden(mod):
    """fw_vh_law_floor_vh and fw_vh_law_step with floors and currents over their whole range."""
    rng = np.random.default_rng(8)
    rec = _cfg({"policy": "external"})[0]["vh"].copy()
    arr = np.array([rec], dtype=rec.dtype)
    pc = mod.ffi.from_buffer("fw_vh_cfg_t *", arr)
    g = np.zeros(1, dtype=vh_law.vh_state_t)
    c = np.zeros(1, dtype=vh_law.vh_state_t)
    ps = mod.ffi.from_buffer("fw_vh_state_t *", c, True)
    for _ in range(2000):
        vh_max = int(rng.integers(1, 1 << 14))
        arr[0]["vh_max"] = vh_max
        arr[0]["vh_min"] = int(rng.integers(1, vh_max + 1))
        arr[0]["floor_v0"] = int(rng.integers(0, vh_max + 1))
        arr[0]["floor_vi"] = int(rng.integers(0, vh_max - arr[0]["floor_v0"] + 1))
        assert mod.lib.fw_vh_law_init(ps, pc) == vh_law.init(g[0], arr[0]) == status.OK
        i_q = int(rng.integers(-(1 << 31), 1 << 31))
        assert mod.lib.fw_vh_law_floor_vh(pc, i_q) == vh_law.floor_vh(arr[0], i_q)
        d = int(rng.integers(-(1 << 31), 1 << 31))
        assert mod.lib.fw_vh_law_step(ps, pc, d, i_q) == vh_law.step(g[0], arr[0], d, i_q)
        assert int(c[0]["vh"]) == int(g[0]["vh"]) >= vh_law.floor_vh(arr[0], i_q)


def _lost(ctrl_pars: CtrlPars, act=None) -> list[tuple[int, float]]:
    """(lock losses, RMS angle error °e) of 100 rpm at rated load and 20 rpm at half load on
    table1 (steady points of the evaluation suite), noise seed 0."""
    T_n = PARS.motor.T_n
    sc = (
        scenarios._steady("100rpm_100%", 100.0, T_n),
        scenarios._steady("20rpm_50%", 20.0, T_n / 2),
    )
    sset = scenarios.ScenarioSet(sc, *scenarios.QUICK_TIMING)
    p = Policy("p", ctrl_pars, act, 0.0 if act is None else 1e3)
    rows = run_policy(p, sset, PARS, 0, progress=False).rows
    return [(r["lock_losses"], r["rms_pos_err_deg"]) for r in rows]


@pytest.mark.parametrize("policy", ("fixed 0.5 V", "external -inf"))
def test_floor_keeps_lock_where_a_low_carrier_loses_it(policy):
    """A policy commanding V_h far below the cliff (fixed 0.5 V; an external ΔV_h of -1000 V
    every slow task) loses lock on loaded table1 points without the floor and keeps it, with a
    small error, with table1's measured floor."""
    base = paper_setup(CtrlPars(vh_min=0.5, vh_fixed=0.5, vh_command="delta"))
    act = None
    if policy == "fixed 0.5 V":
        base = base.with_changes(policy="fixed")
    else:
        base = base.with_changes(policy="external")
        act = lambda obs: np.full(len(obs), -1e3)  # noqa: E731
    off = _lost(base, act)
    on = _lost(base.with_changes(**FLOOR), act)
    assert all(n > 0 and rms > 45.0 for n, rms in off), off
    assert all(n == 0 and rms < 8.0 for n, rms in on), on


def test_floor_fields_are_validated_naming_the_field():
    for bad, name in (
        ({"vh_floor_v0": -0.1}, "vh_floor_v0"),
        ({"vh_floor_vi": -0.1}, "vh_floor_vi"),
        ({"vh_floor_v0": 3.0, "vh_floor_vi": 1.5}, "vh_floor_v0/vh_floor_vi"),
        ({"vh_floor_v0": float("nan")}, "vh_floor_v0"),
    ):
        with pytest.raises(ParameterError, match=f"ctrl.{name}"):
            CtrlPars(**bad)
    c = build_cfg(CtrlPars(**FLOOR), PARS, 1)[0]["vh"]
    assert (c["floor_v0"], c["floor_vi"]) == (round(1.44 * 1024), round(0.24 * 1024))
    c["floor_vi"] = c["vh_max"]  # v0 + vi > vh_max
    assert vh_law.init(np.zeros(1, dtype=vh_law.vh_state_t)[0], c) == status.ERR_VH


def test_floor_travels_in_the_actor_contract():
    """An actor trained under a floor carries it; its consumers run under it; a version-1
    contract (before the floor) reads as no floor, and one claiming a floor is refused."""
    c = ActorContract.make(CtrlPars(**FLOOR), 5, 0.5, np.zeros(5), np.ones(5), (8,))
    assert (c.vh_floor_v0, c.vh_floor_vi) == (1.44, 0.24)
    assert read_contract(contract_dict(c), "x") == c
    run = c.ctrl(CtrlPars())
    assert (run.vh_floor_v0, run.vh_floor_vi) == (1.44, 0.24)
    old = contract_dict(contract())
    old["version"] = 1
    for k in ("vh_floor_v0", "vh_floor_vi", *SCHEDULE_KEYS):
        old.pop(k)
    assert read_contract(old, "v1") == contract()
    with pytest.raises(ModelFileError, match="unknown"):
        read_contract({**old, "vh_floor_v0": 1.0}, "v1 with a floor")
    with pytest.raises(ModelFileError, match="vh_floor"):
        replace(c, vh_floor_vi=9.0)  # v0 + vi > vh_max
