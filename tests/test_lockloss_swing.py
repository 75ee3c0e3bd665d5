"""Issue 23: the range set's provoked lock loss (the estimate turned by 180° at 50 rpm, half
load, sim/scenarios.py) must not swing the speed: the golden model on Table 1 stays within
1.1 × the reference's peak + 50 rpm, through the detector's ROLLBACK (fw_ref/lockloss.py,
ctrl.py _rollback); without it (roll_age 0: the old RESEED) the load runs the rotor back to
hundreds of rpm; the C twin is identical to the golden model on every tick of the event."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, metrics, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.fw_ref import lockloss
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenario_run import ScenarioRun

DSAT = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
SC = next(s for s in scenarios.speed_range(DSAT).scenarios if s.upset_s is not None)
REF_PEAK_RPM = 50.0  # the scenario's speed reference (ramp:0.1:0.2:0:50)
BOUND_RPM = 1.1 * REF_PEAK_RPM + 50.0  # the issue's bound
DURATION = SC.upset_s + 0.3  # s: the event and its recovery


def _rpm(tr, k: int) -> np.ndarray:
    return tr["w_m"][:, k] * 60.0 / (2.0 * math.pi)


@pytest.fixture(scope="module")
def runs():
    """Motor 0: the default controller; motor 1: the same with roll_age 0 (no ROLLBACK). Both
    with the handover band of the speed alone (emf_r_err 0, as when ROLLBACK was built): the
    band rising with the load keeps the EMF observer out of the event on its own."""
    gc = loop.golden(DSAT, CtrlPars(emf_r_err=0.0), 2)
    gc.cfgs[1]["lock"]["roll_age"] = 0
    run = ScenarioRun(DSAT, gc, [SC, SC], DURATION)
    return run.drive(), gc.states


def test_provoked_lock_loss_stays_within_the_issue_bound(runs):
    """After the upset the speed stays within 1.1 × 50 + 50 rpm (both directions), the
    detector acts once, by ROLLBACK, and the error is back within 20° e to the end within
    50 ms."""
    tr, states = runs
    after = tr["t"] >= SC.upset_s - 0.1
    assert np.max(np.abs(_rpm(tr, 0)[after])) <= BOUND_RPM
    assert states[0]["lock"]["events"] == 1 and states[0]["lock"]["last"] == lockloss.ROLLBACK
    err = metrics.position_error(tr["theta_e"][:, 0], tr["theta_e_hat"][:, 0])
    rec = metrics.time_to_lock(err, DSAT.timing.T_s, 20.0, SC.upset_s)
    assert rec is not None and rec < 0.05


def test_rollback_angle_is_within_the_physics_bound(runs):
    """The angle ROLLBACK carries forward is off the rotor's by less than ½ n_p α t², α =
    (T_max + T_L) / J (the current limit's torque and the half load, both against the
    motion), t the snapshot's age at the action (the n_trip slow tasks of the count and the
    block before them)."""
    tr, _ = runs
    m = DSAT.motor
    k = int(np.flatnonzero(np.diff(tr["lock_events"][:, 0]) > 0)[0]) + 2  # first tick after
    err = metrics.position_error(tr["theta_e"][:, 0], tr["theta_e_hat"][:, 0])[k]
    cp = CtrlPars()
    alpha = (cp.i_max_pu * m.T_n + 0.5 * m.T_n) / m.J
    t = (cp.lock_ms + 1.0) * 1e-3
    assert abs(err) < 0.5 * m.n_p * alpha * t**2 < math.pi / 2


def test_without_rollback_the_load_swings_the_speed(runs):
    """roll_age 0 (the detector's old action, RESEED from the EMF observer released with the
    observer's run-away speed): the speed loop brakes on a wrong ŵ with its integrator at
    zero, and the half load runs the rotor back by more than 4x the bound."""
    tr, states = runs
    assert states[1]["lock"]["last"] == lockloss.RESEED
    after = tr["t"] >= SC.upset_s
    assert np.max(np.abs(_rpm(tr, 1)[after])) > 4.0 * BOUND_RPM


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    from pirlhfi.verify.c_controller import build_ctrl

    return build_ctrl(cbuild_dir)


def test_c_rollback_lockstep(mod):
    """The C controller in the loop through the upset, the rollback and the recovery, the
    golden model checked against it every tick; the C took the ROLLBACK too."""
    from pirlhfi.verify import sil

    controller = sil.sil_controller(mod, DSAT, CtrlPars(), 1)
    run = ScenarioRun(DSAT, controller, [SC], SC.upset_s + 0.1)
    run.drive(record=False)
    assert sil.first_mismatch(controller) is None
    lock = controller.states[0]["lock"]
    assert lock["events"] == 1 and lock["last"] == lockloss.ROLLBACK
