"""The handover band rises with the load (sim/fw_ref/handover.py k_iw, CtrlPars.emf_r_err):
on the case that turned the drive backwards in the back-EMF region (tests/test_wrong_way.py:
the controller's R_s 25 % high, 700 rpm, 4 N·m), the default controller keeps the HF carrier
steering under this load, holds the speed and the angle, and needs no trip; with the band of
the speed alone the same case leaves the carrier and loses the angle."""

from __future__ import annotations

import math

import numpy as np
from test_wrong_way import CASE, DURATION, PARS, _cfgs

from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.scenario_run import ScenarioRun

RPM = 60.0 / (2.0 * math.pi)


def test_the_band_rising_with_the_load_keeps_the_angle_where_the_speed_band_loses_it():
    cfgs = _cfgs([CtrlPars(), CtrlPars(emf_r_err=0.0)])
    tr = ScenarioRun(PARS, loop.GoldenController(cfgs), [CASE, CASE], DURATION, 0).drive()
    err = np.degrees(np.abs(np.angle(np.exp(1j * (tr["theta_e_hat"] - tr["theta_e"])))))
    late = slice(round(0.3 / PARS.timing.T_s), None)
    w_m = tr["w_m"][late] * RPM
    assert tr["fault"][:, 0].max() == 0 and tr["blend"][late, 0].max() == 0
    assert err[late, 0].max() < 30.0, err[late, 0].max()
    assert np.abs(w_m[-1000:, 0] - 700.0).max() < 50.0
    assert tr["blend"][late, 1].max() > 0 and err[late, 1].max() > 90.0
