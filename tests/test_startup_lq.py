"""The L_q the start-up pulses measure (sim/fw_ref/startup.py "L_q", CtrlPars.su_lq): on every
drive preset, with the campaign's d-axis saturation, from 6 start angles (one closed loop), with
the model's L_q 20 % low, exact and 20 % high, lq_gain is the motor's L_q over the model's,
moved towards 1 by the dead band as startup._dead_band does, within 4 % at rest and 8 % with
half the rated torque hanging on the shaft (measured: at most 3.1 % and 7.0 %), and exactly 1
for an exact model at rest; after the start-up the back-EMF observer's L_q lies, within the
same bounds, in the band ctrl_pars.emf_l_q gives an exact model (the motor's L_q / 1.1 .. the
motor's; the model's own is up to 20 % outside it). In closed loop, on the fault campaign's
first 128 cases of ipm48 and hub48 (all error sources, seed 0, the same cases both ways), the
measured L_q cuts the cases with a true lock loss to at most 0.6 times (measured 22 -> 6), with
no more undetected lock losses (0 -> 0) and at most 5 % more runaways (21 -> 18)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from campaign_rows import count, first_rows, total

from pirlhfi.commands import campaign as campaign_cmd
from pirlhfi.sim import loop, presets
from pirlhfi.sim.ctrl_pars import build_cfg
from pirlhfi.sim.fw_ref import startup

PRESETS = ["table1", "lowR", "saturated", "ipm48", "hub48"]
ANGLES = np.radians([7.0, 67.0, 127.0, 187.0, 247.0, 307.0])


def _start(preset: str, lq_model: float, load_pu: float):
    """The golden controllers' states after the start-up pulses (30 ms) on the preset's plant
    with the campaign's d-axis saturation, the model's L_q lq_model times the motor's, one
    motor per start angle of ANGLES (one closed loop), load_pu T_n on the shaft."""
    pars, cp = campaign_cmd.drives([preset], True, "0.75")[preset]
    m = pars.motor
    model = pars.with_changes(motor=replace(m, L_q=m.L_q * lq_model))
    n = len(ANGLES)
    ctl = loop.GoldenController(build_cfg(cp, model, n))
    _, runner = loop.run(pars, ctl, 0.0, load_pu * m.T_n, 0.03, n=n, theta_e0=ANGLES, record=False)
    return runner.controller.states


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("lq_model", [0.8, 1.0, 1.2])
@pytest.mark.parametrize("load_pu, tol", [(0.0, 0.04), (0.5, 0.08)])
def test_the_pulses_measure_the_motors_lq(preset, lq_model, load_pu, tol):
    states = _start(preset, lq_model, load_pu)
    assert (states["mode"] != 0).all()  # every start-up finished
    ratio = states["su"]["lq_gain"] / 2**16
    # the motor's L_q over the model's, 1 / lq_model, moved towards 1 by the dead band
    t = 2.0**-startup.LQ_TOL_SHIFT
    want = 1.0 / lq_model
    want = want / (1 + t) if want > 1 + t else want * (1 + t) if want < 1 / (1 + t) else 1.0
    err = ratio / want - 1.0
    assert np.abs(err).max() <= tol, err
    if lq_model == 1.0 and load_pu == 0.0:
        assert (ratio == 1.0).all(), ratio  # inside the dead band
    # the observer's L_q in the band ctrl_pars.emf_l_q puts an exact model's in: between the
    # motor's / (1 + emf_l_err) and the motor's (the margin between), within tol
    lq = states["emf"]["k_lq"] / 2**28 / presets.plant(preset).motor.L_q
    assert (lq >= 1.0 / 1.1 - tol).all() and (lq <= 1.0 + tol).all(), lq


def test_without_the_measurement_the_models_lq_stays():
    """su_lq off: aq_ref 0, lq_gain 1, and the observer's L_q the cfg's, to the bit."""
    pars, cp = campaign_cmd.drives(["ipm48"], True, "0.75")["ipm48"]
    cfgs = build_cfg(replace(cp, su_lq=False), pars, 1)
    assert cfgs[0]["su"]["aq_ref"] == 0
    _, runner = loop.run(pars, loop.GoldenController(cfgs), 0.0, 0.0, 0.03, record=False)
    s = runner.controller.states[0]
    assert s["su"]["lq_gain"] == 2**16
    assert s["emf"]["k_lq"] == cfgs[0]["emf"]["k_lq"]


def test_the_measured_lq_cuts_lock_losses_on_the_campaign():
    presets_ = ["ipm48", "hub48"]
    on = first_rows(presets_, 128, su_lq=True)
    off = first_rows(presets_, 128, su_lq=False)
    loss_on, loss_off = count(on, "true_lock_losses"), count(off, "true_lock_losses")
    assert loss_on <= 0.6 * loss_off, (loss_on, loss_off)
    assert total(on, "undetected") <= total(off, "undetected")
    assert count(on, "runaway") <= 1.05 * count(off, "runaway")
