"""The start-up roll-back target of issue 23 (item 4): a hanging half load on Table 1 (with
the d-axis saturation the polarity needs) may turn the rotor back by at most 30° e before the
drive holds it. Not met yet: the golden controller rolls back about 180° e (the torque first
reaches the load about 15 ms after t = 0: the pulses, the 3 ms settle, then the HF observer
and the speed loop), so the test is a strict xfail; it fails (XPASS) once a fix meets the
target, and then the marker goes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, metrics, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.params import DSaturationPars, SimPars

DSAT = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
ANGLES = np.radians([0.0, 150.0, 260.0])


@pytest.mark.xfail(strict=True, reason="issue 23 item 4: about 180° e today (not yet fixed)")
def test_half_load_start_on_table1_rolls_back_at_most_30_deg_e():
    """Half load (5 N·m) on the shaft from t = 0, the start set's speed profile; the largest
    backward rotation within the first 60 ms (today's peak comes at 45-50 ms) over three start
    angles is at most 30° e."""
    half = 0.5 * DSAT.motor.T_n
    tr, _ = loop.run(DSAT, CtrlPars(), scenarios.START_SPEED, half, 0.06, n=len(ANGLES),
                     seed=1, theta_e0=ANGLES)  # fmt: skip
    back = [metrics.wrong_way_deg(tr["theta_e"][:, k]) for k in range(len(ANGLES))]
    assert max(back) <= 30.0
