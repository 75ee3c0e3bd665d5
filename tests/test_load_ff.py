"""The speed loop's load feed-forward (CtrlPars.tl_ff, ctrl.tl_feedforward): its low-pass is
the first-order IIR it claims to be, C equals the golden model, and in closed loop it cuts the
overshoot of an overhauling load step and holds a full load reversal that runs away without it
(Table 1 drive setup with d-axis saturation, 500 rpm, in the back-EMF region)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, build_cfgs
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.sim.scenarios import Scenario
from pirlhfi.verify.c_controller import CController, build_ctrl
from pirlhfi.verify.lockstep import Lockstep

PARS = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
RPM = 60.0 / (2.0 * math.pi)
SPEED = "ramp:0:0.4:0:500"
STEP = Scenario("500rpm_0to-0.8Tn", "x", SPEED, "step:1.0:0:-8")  # overhauling from 1.0 s
REVERSE = Scenario("500rpm_+0.8to-0.8Tn", "x", SPEED, "ramp:0.05:0.15:0:8,step:1.0:8:-8")
DURATION = 1.4


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def test_low_pass_is_a_first_order_iir():
    """After a step of T_L_hat the feed-forward follows 1 - (1 - 2^-shift)^n of T_L_hat / K_t
    (float), within the rounding of its Q10 N·m value and of the Q10 A result; shift 0 passes T_L_hat / K_t through at once; off (tl_ff false)
    it adds nothing."""
    k_t = 1.5 * PARS.motor.n_p * PARS.motor.psi_f
    tl = 7.5  # N·m
    for shift in (0, 2, 4):
        cfg = build_cfg(CtrlPars(tl_ff=True, tl_ff_shift=shift), PARS, 1)[0]
        s = np.zeros(1, dtype=ctrl.ctrl_state_t)
        s[0]["obs"]["tl"] = round(tl * 1024)
        for n in range(1, 40):
            got = int(ctrl.tl_feedforward(s[0], cfg)) / 1024.0  # A
            want = tl / k_t * (1.0 - (1.0 - 2.0**-shift) ** n)
            tol = (0.5 / k_t + 1.0) / 1024.0  # the low-pass rounded to Q10 N·m, then to Q10 A
            assert abs(got - want) <= tol, (shift, n, got, want)
    off = build_cfg(CtrlPars(), PARS, 1)[0]  # the default: off
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    s[0]["obs"]["tl"] = 5000
    assert all(ctrl.tl_feedforward(s[0], off) == 0 for _ in range(10))


def test_c_feedforward_equals_golden(mod):
    """fw_ctrl_tl_feedforward returns the same and leaves the same state on random T_L_hat."""
    rng = np.random.default_rng(3)
    cfg = build_cfg(CtrlPars(tl_ff=True, tl_ff_shift=3), PARS, 1)
    pc = mod.ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    g = s.copy()
    ps = mod.ffi.from_buffer("fw_ctrl_state_t *", s)
    lim = int(cfg[0]["obs"]["tl_max"])
    for _ in range(2000):
        s[0]["obs"]["tl"] = g[0]["obs"]["tl"] = int(rng.integers(-lim, lim + 1))
        assert mod.lib.fw_ctrl_tl_feedforward(ps, pc) == ctrl.tl_feedforward(g[0], cfg[0])
        assert s.tobytes() == g.tobytes()


def _peaks(cps: list[CtrlPars], scs: list[Scenario], seed: int = 0) -> tuple[list, list]:
    run = ScenarioRun(PARS, loop.golden(PARS, cps, len(scs)), scs, DURATION, seed)
    tr = run.drive()
    return list(tr["w_m"].max(axis=0) * RPM), list(tr["fault"].max(axis=0))


def test_feedforward_cuts_the_overshoot_of_an_overhauling_step():
    """With the back-EMF mode's speed gain at 1 (CtrlPars.speed_gain_emf; the feed-forward's
    own effect) and the handover band of the speed alone (emf_r_err 0): 500 rpm, 0 -> -0.8 T_n at 1 s (the load now drives the rotor): the overshoot
    above the reference is at least 1.15x smaller with the feed-forward; +0.8 -> -0.8 T_n:
    without it the drive runs away (far above 3x the reference, or a trip), with it the speed
    stays below 2000 rpm without a trip."""
    off = CtrlPars(speed_gain_emf=1.0, emf_r_err=0.0)  # the EMF mode under this load
    on = off.with_changes(tl_ff=True)
    peak, fault = _peaks([off, on, off, on], [STEP, STEP, REVERSE, REVERSE])
    assert fault[0] == 0 and fault[1] == 0
    assert peak[1] - 500.0 < (peak[0] - 500.0) / 1.15, peak
    assert peak[2] > 1500.0 or fault[2] != 0, (peak, fault)
    assert peak[3] < 2000.0 and fault[3] == 0, (peak, fault)


def test_closed_loop_c_in_lockstep_with_the_feedforward(mod):
    """The C controller with the feed-forward on drives the overhauling step (0.1 s after
    it) with every tick's state and duties equal to the golden model's."""
    cfgs = build_cfgs(CtrlPars(tl_ff=True), PARS, 1)
    assert cfgs[0]["k_tl_iq"] > 0 and cfgs[0]["tl_ff_shift"] > 0
    c = Lockstep(CController(mod, cfgs), loop.GoldenController(cfgs))
    sc = Scenario("step", "x", "ramp:0:0.1:0:500", "step:0.15:0:-8")
    ScenarioRun(PARS, c, [sc], 0.25, 0).drive(record=False)
    assert c.mismatch is None, str(c.mismatch)
