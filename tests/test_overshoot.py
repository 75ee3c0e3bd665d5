"""Speed overshoot after a load step (issue 23): the physical floor of train/overshoot_floor.py
against an independent continuous-time computation and against the closed loop, and the speed
PI's gain in the back-EMF mode (CtrlPars.speed_gain_emf, ctrl.speed_error): its law, C equal
to the golden model, and in closed loop on Table 1 (with d-axis saturation, 500 rpm, in the
back-EMF region) a smaller overshoot after an overhauling step and a held load reversal."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import integrate, optimize

from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, build_cfgs
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl, handover
from pirlhfi.sim.fw_ref.formats import speed_lsb
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.sim.scenarios import Scenario
from pirlhfi.train import campaign_gen, overshoot_floor
from pirlhfi.verify.c_controller import CController, build_ctrl
from pirlhfi.verify.lockstep import Lockstep

PARS = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
RPM = 60.0 / (2.0 * math.pi)
SPEED = "ramp:0:0.4:0:500"
STEP = Scenario("500rpm_0to-0.8Tn", "x", SPEED, "step:1.0:0:-8")  # overhauling from 1.0 s
REVERSE = Scenario("500rpm_+0.8to-0.8Tn", "x", SPEED, "ramp:0.05:0.15:0:8,step:1.0:8:-8")


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _continuous_rise(pars: SimPars, cp: CtrlPars, t_from: float, t_to: float) -> float:
    """The floor's rise in continuous time (rpm): the torque command jumps from t_from to
    -T_max at t = 0 and reaches the motor through a lag of tau_f = T_s / -ln(1 - 2^-shift), a
    pure delay of one tick and a lag of 1 / (2 pi cur_bw); the speed rises until the torque
    meets t_to (closed form of two cascaded lags, integrated by quad)."""
    m, T_s = pars.motor, pars.timing.T_s
    t_max = cp.i_max_pu * m.T_n
    tf = -T_s / math.log(1.0 - 2.0**-cp.iq_filt_shift)
    tc = 1.0 / (2.0 * math.pi * cp.cur_bw_hz)
    d = T_s * pars.inverter.delay_periods

    def torque(t: float) -> float:
        if t <= d:
            return t_from
        u = t - d
        frac = 1.0 - (tf * math.exp(-u / tf) - tc * math.exp(-u / tc)) / (tf - tc)
        return t_from + (-t_max - t_from) * frac

    t_star = optimize.brentq(lambda t: torque(t) - t_to, d, d + 0.1)
    rise, _ = integrate.quad(lambda t: (torque(t) - t_to) / m.J, 0.0, t_star)
    return rise * RPM


def test_floor_matches_the_continuous_chain():
    """rise_rpm (per tick) is within 10 % of the same chain in continuous time for an
    overhauling step from 0 and from +0.8 T_n to -0.8 T_n; it grows with the step, with the
    slow task's delay, is 0 for a braking step and inf beyond the torque of i_max."""
    cp = CtrlPars()
    T_n = PARS.motor.T_n
    for t_from in (0.0, 0.8 * T_n):
        got = overshoot_floor.rise_rpm(PARS, cp, t_from, -0.8 * T_n)
        want = _continuous_rise(PARS, cp, t_from, -0.8 * T_n)
        assert abs(got - want) <= 0.1 * want, (t_from, got, want)
    small = overshoot_floor.rise_rpm(PARS, cp, 0.0, -0.4 * T_n)
    big = overshoot_floor.rise_rpm(PARS, cp, 0.0, -0.8 * T_n)
    late = overshoot_floor.rise_rpm(PARS, cp, 0.0, -0.8 * T_n, delay_ticks=9)
    assert 0.0 < small < big < late
    assert overshoot_floor.rise_rpm(PARS, cp, 0.0, 0.5 * T_n) == 0.0
    assert overshoot_floor.rise_rpm(PARS, cp, 0.0, -1.3 * T_n) == math.inf


def test_floor_top_reads_the_steps_and_the_direction():
    """A step that drives a reversed rotor (load +8 N·m at -300 rpm) counts, one that brakes it
    does not (the top is then the reference's |ω*| at the step); no step: 0. A campaign case
    carries its floor, and its row calls a runaway unavoidable only above the bound."""
    cp = CtrlPars()
    speed = "pwl:0:-300:2:-300"
    got = overshoot_floor.floor_top_rpm(PARS, cp, speed, "pwl:0:0:0.5:0:0.5:8")
    assert got == pytest.approx(300.0 + overshoot_floor.rise_rpm(PARS, cp, 0.0, -8.0))
    braking = overshoot_floor.floor_top_rpm(PARS, cp, speed, "pwl:0:0:0.5:0:0.5:-8")
    assert braking == pytest.approx(300.0)
    assert overshoot_floor.floor_top_rpm(PARS, cp, speed, "ramp:0.1:0.2:0:5") == 0.0
    c = campaign_gen.case(PARS, cp, "table1", 4)
    sc = c.scenario
    assert c.floor_rpm == overshoot_floor.floor_top_rpm(PARS, cp, sc.speed, sc.load)
    assert c.floor_rpm > 0.0


def test_speed_error_gain_law():
    """On an overspeed (the error of the sign opposite to w_ref): gain 1 (the error exactly)
    at blend 0, speed_gain_emf at blend ONE within an LSB, monotonic in between; an underspeed
    or w_ref 0 keeps gain 1 at any blend; with a dead band, at blend ONE an overspeed inside it
    passes as it is and one beyond it gets the gain on its excess only; a gain outside [1, 16]
    or a dead band outside [0, 1000] rpm is refused naming the field."""
    cfg = build_cfg(CtrlPars(speed_gain_emf=3.0), PARS, 1)[0]
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)[0]
    w_ref = 50000  # BAPT, forward
    for err in (-123456, -1, 0, 7, 98765):
        s["blend"] = 0
        assert ctrl.speed_error(s, cfg, err, w_ref) == err
        assert ctrl.speed_error(s, cfg, -err, -w_ref) == -err
        s["blend"] = handover.ONE
        over = err if err < 0 else -err  # the rotor faster than w_ref
        assert abs(ctrl.speed_error(s, cfg, over, w_ref) - 3 * over) <= 1
        assert abs(ctrl.speed_error(s, cfg, -over, -w_ref) + 3 * over) <= 1
        assert ctrl.speed_error(s, cfg, -over, w_ref) == -over  # underspeed
        assert ctrl.speed_error(s, cfg, err, 0) == err  # no direction
    outs = []
    for b in range(0, handover.ONE + 1, 1024):
        s["blend"] = b
        outs.append(int(ctrl.speed_error(s, cfg, -100000, w_ref)))
    assert outs == sorted(outs, reverse=True) and outs[0] == -100000
    db_cfg = build_cfg(CtrlPars(speed_gain_emf=3.0, speed_gain_db_rpm=50.0), PARS, 1)[0]
    db = int(db_cfg["k_w_db"])
    bapt_per_rpm = 2.0 * math.pi / 60.0 * PARS.motor.n_p / speed_lsb(PARS.timing.T_s)
    assert db == pytest.approx(50.0 * bapt_per_rpm, abs=1.0)
    s["blend"] = handover.ONE
    for err in (-db, -db // 2, 0):
        assert ctrl.speed_error(s, db_cfg, err, w_ref) == err
    err = -db - 54321
    assert abs(ctrl.speed_error(s, db_cfg, err, w_ref) - (-db + 3 * (err + db))) <= 1
    for name, bad in (("speed_gain_emf", 0.5), ("speed_gain_emf", 17.0)):
        with pytest.raises(ParameterError, match=name):
            CtrlPars(**{name: bad})
    with pytest.raises(ParameterError, match="speed_gain_db_rpm"):
        CtrlPars(speed_gain_db_rpm=-1.0)


def test_speed_feedback_is_w_hat_at_blend_zero_and_the_emf_speed_at_one(mod):
    """speed_feedback: w_avg exactly at blend 0 (the paper's setup never reads the EMF speed),
    emf.w exactly at blend ONE, between them (monotonic in the weight) otherwise; C equal to
    the golden model on random speeds and weights."""
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    ps = mod.ffi.from_buffer("fw_ctrl_state_t *", s)
    rng = np.random.default_rng(8)
    for _ in range(2000):
        w_avg, w_emf = (int(v) for v in rng.integers(-(1 << 30), 1 << 30, 2))
        s[0]["emf"]["w"] = w_emf
        s[0]["blend"] = 0
        assert ctrl.speed_feedback(s[0], w_avg) == w_avg
        s[0]["blend"] = handover.ONE
        assert ctrl.speed_feedback(s[0], w_avg) == w_emf
        s[0]["blend"] = int(rng.integers(0, handover.ONE + 1))
        got = int(ctrl.speed_feedback(s[0], w_avg))
        assert min(w_avg, w_emf) <= got <= max(w_avg, w_emf)
        assert mod.lib.fw_ctrl_speed_feedback(ps, w_avg) == got


def test_c_speed_error_equals_golden(mod):
    """fw_ctrl_speed_error returns the same on random errors, references (either sign, 0),
    handover weights, gains and dead bands."""
    rng = np.random.default_rng(5)
    cfg = build_cfg(CtrlPars(speed_gain_emf=2.5, speed_gain_db_rpm=40.0), PARS, 1)
    pc = mod.ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    ps = mod.ffi.from_buffer("fw_ctrl_state_t *", s)
    for k in range(3000):
        s[0]["blend"] = int(rng.integers(0, handover.ONE + 1))
        cfg[0]["k_w_emf"] = int(rng.integers(256, ctrl.K_W_EMF_MAX + 1))
        cfg[0]["k_w_db"] = int(rng.integers(0, 1 << 24))
        err = int(rng.integers(-(1 << 32), 1 << 32))
        w_ref = 0 if k % 10 == 0 else int(rng.integers(-(1 << 31), 1 << 31))
        got = mod.lib.fw_ctrl_speed_error(ps, pc, err, w_ref)
        assert got == ctrl.speed_error(s[0], cfg[0], err, w_ref)


def _peaks(cps: list[CtrlPars], scs: list[Scenario]) -> tuple[np.ndarray, np.ndarray]:
    run = ScenarioRun(PARS, loop.golden(PARS, cps, len(scs)), scs, 1.4, 0)
    tr = run.drive()
    return tr["w_m"].max(axis=0) * RPM, tr["fault"].max(axis=0)


def test_emf_gain_cuts_the_overshoot_of_an_overhauling_step():
    """With the handover band of the speed alone (emf_r_err 0; the default keeps this load in
    HFI): 500 rpm (back-EMF mode), 0 -> -0.8 T_n at 1 s: the overshoot is above the physical
    floor with every gain, and falls with it: speed_gain_emf 2 below 500 rpm and 1.25x smaller
    than gain 1, the default (4) smaller again (measured 508, 325, 239 rpm); +0.8 -> -0.8 T_n:
    gain 1 runs away (above 1,500 rpm or a trip), gain 2 and the default hold it below 2,000
    rpm without a trip (measured 1,145 and 978 rpm)."""
    emf = CtrlPars(emf_r_err=0.0)  # the band of the speed alone: the load step in the EMF mode
    cps = [emf.with_changes(speed_gain_emf=g) for g in (1.0, 2.0, CtrlPars().speed_gain_emf)]
    assert cps[2].speed_gain_emf > 2.0
    peak, fault = _peaks(cps * 2, [STEP] * 3 + [REVERSE] * 3)
    floor = overshoot_floor.rise_rpm(PARS, cps[0], 0.0, -8.0)
    over = peak[:3] - 500.0
    assert np.all(over > floor) and np.all(fault[:3] == 0), (over, floor)
    assert over[1] < 500.0 and over[1] < over[0] / 1.25 and over[2] < over[1], over
    assert peak[3] > 1500.0 or fault[3] != 0, (peak, fault)
    assert np.all(peak[4:] < 2000.0) and np.all(fault[4:] == 0), (peak, fault)


def test_closed_loop_c_in_lockstep_with_the_emf_gain(mod):
    """The C controller with speed_gain_emf 2 (and emf_r_err 0) through an overhauling step in
    the back-EMF mode: every tick's state and duties equal the golden model's, and the handover weight
    reached ONE (the gain was in use)."""
    cfgs = build_cfgs(CtrlPars(speed_gain_emf=2.0, emf_r_err=0.0), PARS, 1)
    ref = loop.GoldenController(cfgs)
    c = Lockstep(CController(mod, cfgs), ref)
    sc = Scenario("step", "x", "ramp:0:0.1:0:500", "step:0.15:0:-8")
    ScenarioRun(PARS, c, [sc], 0.25, 0).drive(record=False)
    assert c.mismatch is None, str(c.mismatch)
    assert ref.states[0]["blend"] == handover.ONE
