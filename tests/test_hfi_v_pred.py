"""The demodulator's input less the q current's step its q voltage explains (CtrlPars.hfi_v_pred,
ctrl.q_step_predicted): the step is the model's voltage equation, C equals the golden model, and
in closed loop it lowers the angle error's noise and the campaign's lock losses on the motors
with a large R_s (Table 1, saturated); off in the paper's setup."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from campaign_rows import count, first_rows

from pirlhfi.sim import loop, presets
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, paper_setup
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.sim.scenarios import Scenario
from pirlhfi.train import campaign
from pirlhfi.verify.c_controller import build_ctrl


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _random_state(rng, s) -> None:
    s["vq_drive_1"] = int(rng.integers(-30000, 30001))
    s["vq_drive_2"] = int(rng.integers(-30000, 30001))
    s["i_q_lf"] = int(rng.integers(-80000, 80001))


def test_step_is_the_models_voltage_equation():
    """(v - R_s i_q) T_s / L_q in A (the model's R_s, L_q) for the command emf.delay + 1 ago,
    within the rounding of R_s i_q to Q10 V and of the result to Q10 A; 0 when off and in the
    paper's setup."""
    pars = presets.plant("table1")
    m, T_s = pars.motor, pars.timing.T_s
    cfg = build_cfg(CtrlPars(), pars, 1)[0]
    assert cfg["emf"]["delay"] == pars.inverter.delay_periods == 1
    rng = np.random.default_rng(0)
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    for _ in range(500):
        _random_state(rng, s[0])
        v = s[0]["vq_drive_2"] / 1024.0
        want = (v - m.R_s * s[0]["i_q_lf"] / 1024.0) * T_s / m.L_q
        got = int(ctrl.q_step_predicted(s[0], cfg)) / 1024.0
        tol = (0.5 * T_s / m.L_q + 0.5 + 1e-3 * abs(want) * 1024) / 1024.0  # + k_vpred's rounding
        assert abs(got - want) <= tol, (got, want)
    for cp in (CtrlPars(hfi_v_pred=False), paper_setup(CtrlPars())):
        off = build_cfg(cp, pars, 1)[0]
        assert off["k_vpred"] == 0
        assert ctrl.q_step_predicted(s[0], off) == 0
    square = build_cfg(CtrlPars(injection="square", vh_fixed=4.0), pars, 1)[0]
    assert square["k_vpred"] == 0  # the square-wave demodulator reads i_q itself


def test_c_step_equals_golden(mod):
    """fw_ctrl_q_step_predicted returns the golden value for random states, both lags."""
    rng = np.random.default_rng(1)
    for preset in ("table1", "hub48"):
        cfg = build_cfg(CtrlPars(), presets.plant(preset), 1)
        for delay in (0, 1):
            cfg[0]["emf"]["delay"] = delay
            pc = mod.ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
            s = np.zeros(1, dtype=ctrl.ctrl_state_t)
            ps = mod.ffi.from_buffer("fw_ctrl_state_t *", s)
            for _ in range(1000):
                _random_state(rng, s[0])
                assert mod.lib.fw_ctrl_q_step_predicted(ps, pc) == ctrl.q_step_predicted(
                    s[0], cfg[0]
                )


def _rms_angle_error(pars, on: bool) -> float:
    """Mean over loads 0, ±0.5 T_n of the RMS angle error (° e) at 100 rpm, 0.45-0.8 s, with the
    current noise tripled; HFI alone (no handover, recovery or supervisor)."""
    pars = replace(pars, sensors=replace(pars.sensors, sigma_i=3.0 * pars.sensors.sigma_i))
    t_n = pars.motor.T_n
    scs = [
        Scenario(f"{x}", "x", "ramp:0:0.2:0:100", f"step:0.3:0:{x * t_n}") for x in (0, 0.5, -0.5)
    ]
    cp = CtrlPars(hfi_v_pred=on, handover=False, lock_recovery=False, fault=False)
    tr = ScenarioRun(pars, loop.golden(pars, cp, 3), scs, 0.8, 0).drive()
    err = np.angle(np.exp(1j * (tr["theta_e"] - tr["theta_e_hat"])))
    win = (tr["t"] > 0.45) & (tr["t"] < 0.8)
    return float(np.degrees(np.sqrt((err[win] ** 2).mean(axis=0))).mean())


@pytest.mark.parametrize("preset", ["table1", "saturated"])
def test_prediction_lowers_the_angle_noise(preset):
    """Measured: table1 8.56 -> 7.80° e, saturated 8.83 -> 7.83° e (the q current PI's answer
    to the measurement noise drives a q current in the band-pass's band that the prediction
    takes out); asserted: at least 5 % lower."""
    pars = presets.plant(preset)
    on, off = _rms_angle_error(pars, True), _rms_angle_error(pars, False)
    assert on <= 0.95 * off, (on, off)


def test_prediction_cuts_the_campaigns_lock_losses():
    """The campaign's first 128 cases of table1, lowR and saturated (all error sources, seed 0,
    the same cases both ways): cases with a true lock loss at most 0.8 x those without the
    prediction, runaways at most 5 % more. Measured at cad31d6 (the first 128 rows per preset
    of docs/results/campaign/campaign.json against without-vpred/campaign.json): cases with a
    loss 52 -> 28, runaways 113 -> 108."""
    presets_ = ["table1", "lowR", "saturated"]
    on = first_rows(presets_, 2 * campaign.CHUNK, hfi_v_pred=True)
    off = first_rows(presets_, 2 * campaign.CHUNK, hfi_v_pred=False)
    loss_on, loss_off = count(on, "true_lock_losses"), count(off, "true_lock_losses")
    run_on, run_off = count(on, "runaway"), count(off, "runaway")
    assert loss_on <= 0.8 * loss_off, (loss_on, loss_off)
    assert run_on <= 1.05 * run_off, (run_on, run_off)
