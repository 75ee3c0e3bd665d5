"""The closed loop (sim/loop.py): plant + golden controller. Short runs (0.2-0.5 s simulated)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, metrics, trace
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.sim.params import SimPars

PARS = SimPars()


def _err_deg(tr, settle_s=0.05):
    k = int(settle_s / PARS.timing.T_s)
    return np.degrees(metrics.position_error(tr["theta_e"][k:], tr["theta_e_hat"][k:]))


@pytest.mark.parametrize(
    "speed,load",
    [
        ("ramp:0:0.05:0:100", "5"),  # the calibration point, 0.5 T_n
        ("0", "step:0.1:0:10"),  # standstill, T_n step
        ("ramp:0:0.1:0:500", "step:0.2:0:5"),  # top speed, 0.5 T_n step
    ],
)
def test_lock_held_fixed_2v(speed, load):
    tr, _ = loop.run(PARS, CtrlPars(), speed, load, 0.35, n=2, seed=11, theta_e0=0.3)
    err = _err_deg(tr)
    assert np.max(np.abs(err)) < 45.0  # lock held for both motors after 50 ms
    assert np.all(np.sqrt(np.mean(err**2, axis=0)) < 8.0)


def test_speed_and_torque_follow_the_reference():
    """At 250 rpm with 0.5 T_n the drive reaches the speed and carries the load."""
    tr, _ = loop.run(PARS, CtrlPars(), "ramp:0:0.05:0:250", "5", 0.4, seed=2)
    k = int(0.25 / PARS.timing.T_s)
    rpm = tr["w_m"][k:, 0].mean() * 60 / (2 * math.pi)
    assert abs(rpm - 250) < 10
    assert abs(tr["T_e"][k:, 0].mean() - 5.0) < 0.3


def test_noise_free_error_is_the_quantization_floor():
    """Quantization cost: with noise-free sensors the fixed-point loop's RMS error is a small
    fraction of the error with the default sensor noise."""
    quiet = PARS.with_changes(sensors=replace(PARS.sensors, sigma_i=0.0))
    res = {}
    for name, pars in (("quiet", quiet), ("noisy", PARS)):
        tr, _ = loop.run(pars, CtrlPars(), "ramp:0:0.05:0:100", "5", 0.3, seed=4)
        res[name] = float(np.sqrt(np.mean(_err_deg(tr, 0.1) ** 2)))
    assert res["quiet"] < 0.6 * res["noisy"]
    assert res["quiet"] < 2.0


def test_current_pi_does_not_cancel_the_injection():
    """The notch keeps the carrier out of the PI: the HF d current in closed loop has the
    open-loop amplitude V_h |H_d| of the carrier through the R-L load (within 10 %)."""
    tr, _ = loop.run(PARS, CtrlPars(), "0", "0", 0.2, seed=1)
    i_dh = metrics.hf_components(tr["i_d"][1000:, 0], PARS.timing.T_s, PARS.timing.f_h)
    amp = math.sqrt(2.0) * np.std(i_dh)
    m = PARS.motor
    w_h = 2 * math.pi * PARS.timing.f_h
    expected = 2.0 / math.hypot(m.R_s, w_h * m.L_d)
    assert abs(amp / expected - 1) < 0.1


def test_same_seed_same_run_and_blocks_equal_one_run():
    """Deterministic, and the Runner keeps state between calls: 30 blocks of 10 ticks give
    exactly the ticks of one 300-tick call."""
    outs = []
    for blocks in (False, True):
        r = loop.Runner(PARS, loop.golden(PARS, CtrlPars(), n=3), seed=7)
        r.reset(theta_e=[0.1, -0.2, 0.3])
        if blocks:
            parts = [r.advance(10, 100.0, 2.0) for _ in range(30)]
            tr = loop.concat(parts)
        else:
            tr = r.advance(300, 100.0, 2.0)
        outs.append(tr)
    for key in [*trace.TRACE_KEYS, *trace.CTRL_KEYS]:
        assert np.array_equal(outs[0][key], outs[1][key]), key


class PerTick:
    """A GoldenController seen only through the Controller interface: the Runner steps it tick
    by tick (Controller.tick, Plant.step) instead of fusing it (sim/fused.py)."""

    def __init__(self, golden: loop.GoldenController) -> None:
        self.golden, self.n = golden, golden.n
        self.cfgs, self.states = golden.cfgs, golden.states

    def init(self, mask):
        return self.golden.init(mask)

    def tick(self, adc, adc_vdc, w_ref, cmd, duty):
        self.golden.tick(adc, adc_vdc, w_ref, cmd, duty)

    def load_states(self, raw):
        self.golden.load_states(raw)


def _mixed_run(controller, parallel=False) -> tuple[list, dict]:
    """70 motors (two tiles) with their own angle, speed and load, external amplitude
    commands, a restart of some motors midway, recorded and unrecorded blocks."""
    n = 70
    r = loop.Runner(PARS, controller, seed=5, parallel=parallel)
    r.reset(theta_e=np.linspace(-0.6, 0.6, n))
    w = np.linspace(-200.0, 500.0, n)
    out = [r.advance(150, w, 4.0, vh_cmd=np.linspace(-0.2, 0.2, n))]
    r.advance(57, 100.0, np.linspace(0.0, 9.0, n), record=False)
    r.reset(theta_e=0.3, vh0=1.5, mask=np.arange(n) % 3 == 0)
    out.append(r.advance(93, w[::-1], 2.0, vh_cmd=0.05))
    return out, r.get_state()


def test_fused_loop_equals_tick_by_tick_loop():
    """The golden controller fused with the plant (one numba call per block, tile by tile, on
    one or several threads) gives the same traces and final states, bit for bit, as the same
    controller stepped tick by tick through the Controller interface."""
    cp = CtrlPars(policy="external")
    ref, ref_state = _mixed_run(PerTick(loop.golden(PARS, cp, 70)))
    for parallel in (False, True):
        got, state = _mixed_run(loop.golden(PARS, cp, 70), parallel)
        for a, b in zip(ref, got, strict=True):
            assert set(a) == set(b)
            for key in a:
                assert np.array_equal(a[key], b[key]), key
        for key, v in ref_state["plant"].items():
            assert np.array_equal(v, state["plant"][key]), key
        for key, v in ref_state["ctrl"].items():
            assert np.array_equal(v, state["ctrl"][key]), key


def test_runner_blocks_for_an_environment_external_policy():
    """Policy 'external': each slow task adds vh_cmd; the observation's V_h entry equals the
    V_h in use, and the other entries agree with the recorded per-tick signals."""
    ext = CtrlPars(policy="external", vh_command="delta")
    r = loop.Runner(PARS, loop.golden(PARS, ext, n=4), seed=3)
    r.reset()
    step_q10 = math.floor(0.1 * 1024 + 0.5) / 1024  # the action in V_h format
    for _ in range(10):
        b = r.advance(10, w_ref_rpm=50.0, T_L=1.0, vh_cmd=0.1)
    obs = r.observation()
    assert b["V_h"].shape == (10, 4) and obs.shape == (4, 6) and obs.dtype == np.int16
    # V_h starts at 2.0 and rises by one action at each slow task (the first tick of a block)
    assert np.allclose(b["V_h"], 2.0 + 10 * step_q10)
    for _ in range(15):
        b = r.advance(10, w_ref_rpm=50.0, T_L=1.0, vh_cmd=0.1)
    obs = r.observation()
    assert np.allclose(b["V_h"], 4.0)  # clipped at V_h,max
    assert np.allclose(obs[:, 5] * OBS_LSB[5], b["V_h"][-1], atol=1e-3)
    # obs i_q and w_e are block means of what the controller measured/estimated
    tr_iq = b["i_q_meas"].mean(axis=0)
    assert np.all(np.abs(obs[:, 1] * OBS_LSB[1] - tr_iq) < 0.3)
    # (the slow task sums w_hat before each tick's observer update, the record after it)
    w_blk = b["w_e_hat"].mean(axis=0)
    assert np.all(np.abs(obs[:, 2] * OBS_LSB[2] - w_blk) < 0.1 * np.abs(w_blk) + 1.0)
    r2 = loop.Runner(PARS, loop.golden(PARS, ext), seed=3)
    r2.reset()
    b = r2.advance(10, vh_cmd=-5.0)
    # clipped at V_h,min (the law's V_h: the start-up pulses run without a carrier)
    assert np.allclose(b["V_h_policy"][1:], 0.5, atol=1e-3)


def test_recorded_keys_are_the_trace_keys():
    """One closed-loop block records exactly the trace file's keys and the controller keys."""
    r = loop.Runner(PARS, loop.golden(PARS), seed=0)
    r.reset()
    assert set(r.advance(3)) == set(trace.TRACE_KEYS) | set(trace.CTRL_KEYS)


def test_bad_inputs_raise_clear_errors():
    r = loop.Runner(PARS, loop.golden(PARS, CtrlPars(), n=2))
    with pytest.raises(ParameterError, match="reset"):
        r.advance(10)
    with pytest.raises(ParameterError, match="theta_e"):
        r.reset(theta_e=np.nan)
    r.reset()
    with pytest.raises(ParameterError, match="T_L"):
        r.advance(10, T_L=np.zeros(3))
    with pytest.raises(ParameterError, match="finite"):
        r.advance(10, w_ref_rpm=np.nan)
    with pytest.raises(ParameterError, match="policy"):
        CtrlPars(policy="magic")
    with pytest.raises(ParameterError, match="vh_fixed"):
        CtrlPars(vh_fixed=9.0)


def test_load_adaptive_policies_raise_vh_with_load_and_hold_lock():
    """heuristic and VESC-style laws (one motor each, per-motor CtrlPars): V_h within the
    clip bounds, larger at T_n than at no load, lock held through a T_n ramp."""
    cps = [CtrlPars(policy="heuristic"), CtrlPars(policy="vesc")]
    r = loop.Runner(PARS, loop.golden(PARS, cps, n=2), seed=5)
    r.reset(theta_e=0.2)
    light = r.advance(1500, 100.0, 0.0)
    ramp = np.linspace(0, 10, 1500)[:, None].repeat(2, axis=1)
    r.advance(1500, 100.0, ramp)
    full = r.advance(1500, 100.0, 10.0)
    assert np.all(full["V_h"] >= 0.5) and np.all(full["V_h"] <= 4.0)
    assert np.all(full["V_h"][-1] > light["V_h"][-1] + 0.5)
    err = metrics.position_error(full["theta_e"], full["theta_e_hat"])
    assert np.max(np.abs(err)) < math.radians(45)


def test_vh_trade_off_error_falls_loss_rises():
    """At 100 rpm, 0.5 T_n: 4 V gives a smaller RMS error and a larger added HF loss than 2 V
    (two motors with their own noise streams each)."""
    cps = [CtrlPars(vh_fixed=2.0)] * 2 + [CtrlPars(vh_fixed=4.0)] * 2
    r = loop.Runner(PARS, loop.golden(PARS, cps, n=4), seed=8)
    r.reset()
    ramp = np.linspace(0, 5, 1000)[:, None].repeat(4, axis=1)
    r.advance(1000, 100.0, ramp, record=False)
    tr = r.advance(3000, 100.0, 5.0)
    rms = metrics.rms_position_error_deg(tr["theta_e"], tr["theta_e_hat"])
    m, t = PARS.motor, PARS.timing
    loss = metrics.hf_loss_w(tr["i_d"], tr["i_q"], m.R_s, t.T_s, t.f_h)
    assert max(rms[2:]) < min(rms[:2])
    assert min(loss[2:]) > 1.5 * max(loss[:2])
