"""The fault reaction (sim/fw_ref/fault.py, firmware_c fw_fault.c): each trip of the
supervisor, the latched safe state in the closed loop, the restart, no trip on the nominal
scenarios, and the C identical to the golden model through a trip."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, build_cfgs, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl, fault, mlp, status
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.verify import lockstep
from pirlhfi.verify.c_controller import build_ctrl

DSAT = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
RPM = 60.0 / (2.0 * math.pi)
CFG = build_cfg(CtrlPars(), SimPars())[0]["fault"]


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _state():
    s = np.zeros(1, dtype=fault.fault_state_t)[0]
    assert fault.init(s, CFG) == status.OK
    return s


def _steps(s, n, **kw):
    a = dict(w_hat=0, w_ref=0, events=0, e_hfi=0, e_emf=0, weight=0) | kw
    return [fault.step(s, CFG, *a.values()) for _ in range(n)]


@pytest.mark.parametrize(
    "kw",
    [
        dict(w_hat=-(CFG["w_max"] + 1), w_ref=-(CFG["w_max"] + 1)),  # above the absolute limit
        dict(w_hat=-(CFG["w_excess"] + 101), w_ref=100),  # well above the reference
    ],
)
def test_overspeed_trips_after_its_count_and_latches(kw):
    s = _state()
    codes = _steps(s, CFG["n_over"], **kw)
    assert codes[:-1] == [fault.NONE] * (CFG["n_over"] - 1) and codes[-1] == fault.OVERSPEED
    assert s["code"] == fault.OVERSPEED
    s = _state()  # one slow task inside the limit restarts the count
    _steps(s, CFG["n_over"] - 1, **kw)
    _steps(s, 1)
    assert _steps(s, CFG["n_over"] - 1, **kw)[-1] == fault.NONE and s["code"] == fault.NONE


def test_lock_unrecovered_counts_actions_within_the_gap():
    s = _state()
    gap = CFG["lock_gap"]
    for ev in range(1, CFG["n_lock"]):
        assert _steps(s, gap, events=ev)[0] == fault.NONE  # the next action at the gap's end
    assert _steps(s, 1, events=CFG["n_lock"]) == [fault.LOCK_UNRECOVERED]
    s = _state()  # actions further apart: never
    for ev in range(1, 3 * CFG["n_lock"]):
        assert set(_steps(s, gap + 2, events=ev)) == {fault.NONE}


def test_disagreement_counts_only_while_both_estimates_are_meaningful():
    s = _state()
    d = 2 * CFG["dis_trip"]  # e_EMF of 2 dis_trip at weight 1/2: d = dis_trip ... plus e_HFI
    kw = dict(e_hfi=-d // 2, e_emf=d, weight=fault.ONE // 2)
    codes = _steps(s, CFG["n_dis"], **kw)
    assert codes[-1] == fault.DISAGREE and set(codes[:-1]) == {fault.NONE}
    for weight in (0, fault.ONE):  # HFI alone (the EMF observer pinned) or EMF alone
        s = _state()
        assert set(_steps(s, 3 * CFG["n_dis"], **(kw | dict(weight=weight)))) == {fault.NONE}


def test_restart_needs_a_fault_and_the_rotor_at_rest():
    s = _state()
    for _ in range(CFG["n_rest"]):
        fault.rest(s, CFG, 0, 0)
    assert not fault.restart_ok(s, CFG)  # no fault
    _steps(s, CFG["n_over"], w_hat=CFG["w_max"] + 1)
    assert not fault.restart_ok(s, CFG)
    for _ in range(CFG["n_rest"] - 1):
        fault.rest(s, CFG, CFG["i_rest"] - 1, 0)
    fault.rest(s, CFG, CFG["i_rest"], 0)  # at the threshold: not at rest, the count restarts
    assert s["n_rest"] == 0
    for _ in range(CFG["n_rest"]):
        fault.rest(s, CFG, 0, CFG["i_rest"] - 1)
    assert fault.restart_ok(s, CFG)


def test_c_block_identical(mod):
    ffi, lib = mod.ffi, mod.lib
    pc = ffi.new("fw_fault_cfg_t *")
    ffi.memmove(pc, CFG.tobytes(), ffi.sizeof("fw_fault_cfg_t"))
    g = _state()
    ps = ffi.new("fw_fault_state_t *")
    assert lib.fw_fault_init(ps, pc) == status.OK
    rng = np.random.default_rng(3)
    seen = set()
    events = 0
    for k in range(20000):
        if k % 60 == 0:  # inputs held for 60 slow tasks, so the counts can fill
            w = int(rng.integers(-2 * CFG["w_max"], 2 * CFG["w_max"]))
            args = [w, int(rng.integers(-CFG["w_max"], CFG["w_max"])), events]
            args += [int(x) for x in rng.integers(-32768, 32768, 2)]
            args += [int(rng.choice([0, 100, fault.ONE // 2, fault.ONE]))]
        if rng.random() < 0.01:
            events += 1
            args[2] = events
        code = fault.step(g, CFG, *args)
        assert lib.fw_fault_step(ps, pc, *args) == code
        seen.add(int(code))
        i = [int(x) for x in rng.integers(-2 * CFG["i_rest"], 2 * CFG["i_rest"], 2)]
        fault.rest(g, CFG, *i)
        lib.fw_fault_rest(ps, pc, *i)
        assert lib.fw_fault_restart_ok(ps, pc) == int(fault.restart_ok(g, CFG))
        assert bytes(ffi.buffer(ps)) == g.tobytes()
        if code != fault.NONE:
            assert fault.init(g, CFG) == lib.fw_fault_init(ps, pc) == status.OK
    assert seen == {fault.NONE, fault.OVERSPEED, fault.LOCK_UNRECOVERED, fault.DISAGREE,
                    fault.WRONG_WAY}  # fmt: skip


def test_cfg_fields_validated_and_disabled_cfg_accepted():
    with pytest.raises(ParameterError, match="fault_excess_pu"):
        CtrlPars(fault_excess_pu=2.0)
    with pytest.raises(ParameterError, match="fault_lock_n"):
        CtrlPars(fault_lock_n=0)
    with pytest.raises(ParameterError, match="fault_rest_ms"):
        CtrlPars(fault_rest_ms=0.0)
    bad = build_cfg(CtrlPars(), SimPars())
    bad[0]["fault"]["n_over"] = 0
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    assert ctrl.init(s[0], bad[0], mlp.EMPTY) == status.ERR_FAULT
    bad[0]["fault"]["enabled"] = 0  # a disabled supervisor's limits are not used
    assert ctrl.init(s[0], bad[0], mlp.EMPTY) == status.OK


def _upset_run(cp: CtrlPars, loads, upsets_s, t_end: float, pars=DSAT, w_rpm=50.0):
    """len(loads) motors at w_rpm under loads (N·m); the estimate turned by 180° at each of
    upsets_s; the trace and the runner."""
    n = len(loads)
    r = loop.Runner(pars, loop.GoldenController(build_cfgs(cp, pars, n)), 0)
    r.reset()
    parts, k = [], 0
    for t in [*upsets_s, t_end]:
        k1 = round(t / pars.timing.T_s)
        parts.append(r.advance(k1 - k, w_rpm, np.asarray(loads, float)))
        if t != t_end:
            loop.upset_estimate(r.controller, np.ones(n, bool), math.pi)
        k = k1
    return loop.concat(parts), r


RUNAWAY_LOADS = (1.0, 2.0, 3.0)  # N·m; seed 0: motor 2 runs away after the upset


def test_runaway_ends_in_the_safe_state():
    """The paper's controller (no lock recovery, no handover) with its estimate turned by 180°
    at 50 rpm: on seed 0 the motor with 3 N·m runs away backwards (the speed loop's torque
    acts the wrong way). With the fault reaction it trips WRONG_WAY (backwards against the
    +50 rpm reference: before OVERSPEED's |ŵ| > |ω*| + excess would), the zero vector is applied
    from then on (every duty 50 %), and the short circuit brakes it to the speed where its drag
    holds the 3 N·m load; without it the drive keeps driving it to the voltage limit."""
    cp = paper_setup(CtrlPars())
    on, r_on = _upset_run(cp.with_changes(fault=True), RUNAWAY_LOADS, [0.5], 2.0)
    off, _ = _upset_run(cp, RUNAWAY_LOADS, [0.5], 2.0)
    w_on, w_off = np.abs(on["w_m"][:, 2]) * RPM, np.abs(off["w_m"][:, 2]) * RPM
    assert w_off[-5000:].min() > 2000.0  # a runaway to the voltage limit without the reaction
    code = on["fault"][:, 2]
    k = int(np.argmax(code != 0))
    assert code[k] == fault.WRONG_WAY and np.all(code[k:] == fault.WRONG_WAY)
    assert np.all(on["mode"][k:, 2] == ctrl.FAULT)
    assert np.all(on["v_alpha_cmd"][k:, 2] == 0.0) and np.all(on["v_beta_cmd"][k:, 2] == 0.0)
    assert w_on[k:].max() < w_on[k] + 100.0  # no further acceleration after the trip
    assert w_on[-5000:].max() < 800.0  # braked, held by the short-circuit drag
    i = np.hypot(on["i_d"][k:, 2], on["i_q"][k:, 2])
    assert i.max() < 1.2 * DSAT.motor.i_n
    assert np.all(on["fault"][:, :2] == 0)  # the two that recovered by themselves: no trip
    assert not ctrl.restart(r_on.controller.states[2], r_on.controller.cfgs[2], mlp.EMPTY)


def test_lock_loss_not_recovered_trips_and_restart_works():
    """Default drive controller, 50 rpm, 2 N·m, the estimate turned by 180° three times, 0.1 s
    apart: the detector re-aligns after each (3 actions within 0.5 s), the supervisor trips
    LOCK_UNRECOVERED; without the reaction the drive just runs on. After the trip the load is
    taken off: the short circuit brakes the rotor to rest, the restart is refused until the
    rotor has been at rest for fault_rest_ms, then re-initializes the controller, which starts
    with the pulses again and follows its reference."""
    upsets = [0.4, 0.5, 0.6]
    tr, r = _upset_run(CtrlPars(), [2.0], upsets, 0.8)
    off, _ = _upset_run(CtrlPars(fault=False), [2.0], upsets, 0.8)
    assert off["lock_events"][-1, 0] >= 3 and np.all(off["fault"] == 0)
    assert tr["fault"][-1, 0] == fault.LOCK_UNRECOVERED and tr["mode"][-1, 0] == ctrl.FAULT
    c = r.controller
    assert not ctrl.restart(c.states[0], c.cfgs[0], mlp.EMPTY)  # turning: refused
    rest = r.advance(3000, 0.0, 0.0)
    assert np.all(rest["mode"] == ctrl.FAULT)
    assert abs(rest["w_m"][-1, 0]) * RPM < 5.0
    assert ctrl.restart(c.states[0], c.cfgs[0], mlp.EMPTY)
    assert c.states[0]["mode"] == ctrl.DETECT and c.states[0]["fault"]["code"] == fault.NONE
    run = r.advance(5000, 50.0, 2.0)
    assert np.all(run["fault"] == 0)
    assert abs(np.mean(run["w_m"][-2000:, 0]) * RPM - 50.0) < 10.0


def test_disagreement_trips_before_the_lock_is_lost():
    """A drive without the lock-loss recovery (lock_recovery off: the DISAGREE trip is then the
    guard of the handover band, here with fault_dis_ms = 20 ms) whose cfg was generated for a
    dead time 6x the bridge's (3 µs on Table 1's 0.5 µs bridge: the EMF observer subtracts
    about 1 V too much along each phase current), ramped to 220 rpm (the lower end of the
    band) under 3 N·m, on two motors, the supervisor on and off. Off, the EMF angle pulls the
    estimate away from the rotor: the angle is lost (error > 90° e; 3x, the first choice,
    no longer loses it since the back-EMF observer's gain cap). On, the HFI/EMF disagreement
    trips DISAGREE while the estimate is still within 45° of the rotor, and the zero vector
    holds from then on: the 3 N·m load, below the short-circuit drag's peak, turns the
    shorted rotor only to where the drag holds it, at a current below I_n."""
    pars = SimPars()
    wrong = replace(pars, inverter=replace(pars.inverter, t_dead=6.0 * pars.inverter.t_dead))
    cp = CtrlPars(lock_recovery=False, fault_dis_ms=20.0, emf_r_err=0.0)  # the EMF band at 3 N·m
    cfgs = build_cfgs([cp, cp.with_changes(fault=False)], wrong, 2)
    r = loop.Runner(pars, loop.GoldenController(cfgs), 0)
    r.reset()
    n1, n2 = round(0.6 / pars.timing.T_s), round(1.4 / pars.timing.T_s)
    t = np.arange(n1) * pars.timing.T_s
    ramp = np.clip((t - 0.1) / 0.4, 0.0, 1.0) * 220.0  # rpm: 0 until 0.1 s, 220 from 0.5 s
    up = r.advance(n1, np.repeat(ramp[:, None], 2, 1), 3.0)
    tr = loop.concat([up, r.advance(n2, 220.0, 3.0)])
    err = np.degrees(np.abs(np.angle(np.exp(1j * (tr["theta_e_hat"] - tr["theta_e"])))))
    w = tr["w_m"] * RPM
    assert np.all(tr["fault"][:, 1] == 0)  # off: the angle is lost
    assert err[n1:, 1].max() > 90.0
    code = tr["fault"][:, 0]
    k = int(np.argmax(code != 0))
    assert code[k] == fault.DISAGREE and np.all(code[k:] == fault.DISAGREE)
    assert err[:k, 0].max() < 45.0  # tripped before the estimate left the rotor
    assert np.all(tr["mode"][k:, 0] == ctrl.FAULT)
    assert np.all(tr["v_alpha_cmd"][k:, 0] == 0.0) and np.all(tr["v_beta_cmd"][k:, 0] == 0.0)
    assert np.abs(w[k:, 0]).max() < 800.0  # held by the drag
    assert np.hypot(tr["i_d"][k:, 0], tr["i_q"][k:, 0]).max() < pars.motor.i_n


@pytest.mark.parametrize("pars", [SimPars(), DSAT], ids=["linear", "dsat"])
def test_no_trip_on_the_nominal_scenarios(pars):
    """The quick set and the range set with the default drive controller: no trip, except
    where the true speed really ran away (the range set's load step in the handover band has
    a lock loss that is not recovered on some noise streams: there a trip is right)."""
    for name in ("quick", "range"):
        ss = scenarios.select(pars, [name])
        run = ScenarioRun(pars, loop.golden(pars, CtrlPars(), len(ss.scenarios)), ss.scenarios,
                          ss.duration)  # fmt: skip
        tr = run.drive()
        for k, sc in enumerate(ss.scenarios):
            code = tr["fault"][:, k]
            if code.max() == 0:
                continue
            t = int(np.argmax(code != 0))
            excess = np.abs(tr["w_m"][:t, k]) * RPM - np.abs(run.w_ref[:t, k])
            assert sc.name.startswith("loadstep") and excess.max() > 500.0, sc.name


def test_lockstep_through_a_trip(mod):
    """Golden and C identical every tick of fuzzed inputs with a supervisor that trips within
    a few slow tasks (OVERSPEED on the fuzzed speed estimate), then in the safe state."""
    cfg = build_cfg(CtrlPars(fault_over_ms=2.0), SimPars())
    rng = np.random.default_rng(5)
    ins = np.zeros(4000, dtype=ctrl.ctrl_in_t)
    ins["adc"] = rng.integers(0, 4096, (4000, 3))
    ins["adc_vdc"] = 1 << (SimPars().sensors.adc_bits - 1)  # the nominal link (48 V)
    res = lockstep.lockstep_inputs(mod, cfg, ins)
    assert res.mismatch is None, str(res.mismatch)
    _, _, states, outs = lockstep.golden_run(cfg, ins)
    assert outs["fault"][-1] == fault.OVERSPEED and states["mode"][-1] == ctrl.FAULT
    assert set(np.unique(states["mode"])) >= {ctrl.HFI, ctrl.FAULT}
