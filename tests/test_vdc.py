"""The DC-link measurement (fw_ref/ctrl.py vdc_sample, vdc_update; CtrlPars.vdc_sensor): the
plant's DC-link ADC, the closed loop on a sagged link (the EMF-mode angle error with the sensor
on and off), bit-identity with it off or at an exact nominal reading, the paper setup without
it, the clamp and the VDC_LOW trip, config refusals. C == golden: tests/test_fw_c_lockstep.py
(its fuzz drives adc_vdc; test_vdc_low_trip_identical)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi import config
from pirlhfi.sim import loop, sensors
from pirlhfi.sim.ctrl_pars import PAPER_OFF, VDC_MIN_PU, CtrlPars, build_cfg, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl, fault, status
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

TABLE1 = config.load("table1")
SAG = 0.85  # the campaign's lowest link (V_dc_factor 0.85..1)


def _sag_run(on: bool, rpm: float, sag: float = SAG):
    """table1 (controller model exact, nominal noise) ramped to rpm in 0.2 s, half load from
    50 ms, on a link at sag x nominal, the handover band of the speed alone (emf_r_err 0: the
    default keeps half load in HFI at these speeds): the trace."""
    pars, cp = TABLE1.pars, TABLE1.ctrl.with_changes(vdc_sensor=on, emf_r_err=0.0)
    load = f"step:0.05:0:{0.5 * pars.motor.T_n}"
    v_dc = sag * pars.inverter.V_dc
    tr, _ = loop.run(pars, cp, f"ramp:0:0.2:0:{rpm}", load, 0.6,
                     plant_overrides={"V_dc": v_dc}, theta_e0=0.3)  # fmt: skip
    return tr


def _emf_rms_deg(tr, mode: int) -> float:
    """RMS angle error (°e) over the ticks in mode (BLEND or EMF) from 0.3 s (the ramp and
    the load step done)."""
    err = np.angle(np.exp(1j * (tr["theta_e_hat"][:, 0] - tr["theta_e"][:, 0])))
    sel = (tr["mode"][:, 0] == mode) & (tr["t"] >= 0.3)
    assert sel.sum() > 2000  # the drive is in that mode there
    return math.degrees(math.sqrt(np.mean(err[sel] ** 2)))


def _lost(tr, mode: int) -> bool:
    """The estimate is lost: the supervisor tripped (mode FAULT), or the RMS angle error in
    mode from 0.3 s is above 15 °e."""
    return bool((tr["mode"][:, 0] == ctrl.FAULT).any()) or _emf_rms_deg(tr, mode) > 15.0


@pytest.mark.parametrize(("rpm", "mode"), [(260.0, ctrl.BLEND), (500.0, ctrl.EMF)])
def test_sagged_link_keeps_the_emf_angle_with_the_sensor_only(rpm, mode):
    """On an 85 % link the back-EMF observer, fed the commanded voltage, integrates 15 % too
    much without the measurement: at 260 rpm, in the handover band, the angle error reaches
    43 °e and the supervisor trips LOCK_UNRECOVERED at 0.38 s; at 500 rpm, above the band,
    35 °e RMS. With the measurement the command is applied as commanded and the error stays
    at the nominal link's (measured 0.69 and 0.13 °e; nominal 0.55 and 0.12)."""
    on = _emf_rms_deg(_sag_run(True, rpm), mode)
    nominal = _emf_rms_deg(_sag_run(True, rpm, 1.0), mode)
    assert on < 5.0 and on < 1.5 * nominal
    assert _lost(_sag_run(False, rpm), mode)


def _exact_pars() -> SimPars:
    """table1 with a noise-free DC-link sensor: the nominal link reads code 2^(bits-1)."""
    p = TABLE1.pars
    return replace(p, sensors=replace(p.sensors, sigma_vdc=0.0))


def _trace(pars, cp, **kw):
    tr, _ = loop.run(pars, cp, "ramp:0:0.15:0:450", "step:0.05:0:4", 0.25, n=2, seed=1, **kw)
    return tr


def test_exact_nominal_reading_is_bit_identical_to_the_sensor_off():
    """A noise-free nominal link gives V_meas = V_nom exactly, so k_vdc = r_vdc = 1 and every
    recorded quantity is bit for bit the controller's without the measurement."""
    pars = _exact_pars()
    on = _trace(pars, TABLE1.ctrl.with_changes(vdc_sensor=True))
    off = _trace(pars, TABLE1.ctrl.with_changes(vdc_sensor=False))
    for key in on:
        np.testing.assert_array_equal(on[key], off[key], err_msg=key)


def test_sensor_off_ignores_the_link_reading():
    """vdc_sensor False: the trace does not depend on what the DC-link ADC reads (noise of
    0 or 2 V, a sagged link's code)."""
    cp = TABLE1.ctrl.with_changes(vdc_sensor=False)
    p = TABLE1.pars
    loud = replace(p, sensors=replace(p.sensors, sigma_vdc=2.0))
    a, b = _trace(_exact_pars(), cp), _trace(loud, cp)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_paper_setup_has_no_link_measurement():
    """The paper's setup (and so every pipeline preset, tests/test_startup.py) keeps the
    nominal V_dc: the paper's numbers stay bit for bit with the link sensor's noise."""
    assert "vdc_sensor" in PAPER_OFF
    assert paper_setup(CtrlPars()).vdc_sensor is False
    assert build_cfg(paper_setup(CtrlPars()), SimPars())[0]["vdc_on"] == 0
    assert CtrlPars().vdc_sensor is True


def test_plant_link_code_mean_and_noise():
    """The DC-link code: mean V_dc / LSB (a sagged link too), std sigma_vdc / LSB (plus the
    quantizer's 1/12 LSB^2), independent of the current noise."""
    pars = SimPars()
    lsb = sensors.vdc_lsb(pars)
    assert lsb == pytest.approx(2 * pars.inverter.V_dc / 2**pars.sensors.adc_bits)
    v = np.array([48.0, 0.85 * 48.0])
    pl = Plant(pars, 2, 3, V_dc=v)
    codes = np.array([pl.step(np.full((2, 3), 0.5), 0.0).adc_vdc.copy() for _ in range(4000)])
    assert np.allclose(codes.mean(0) * lsb, v, atol=3 * pars.sensors.sigma_vdc / math.sqrt(4000))
    want = math.sqrt(pars.sensors.sigma_vdc**2 + lsb**2 / 12)
    assert np.allclose(codes.std(0) * lsb, want, rtol=0.1)
    assert np.allclose(sensors.vdc_to_volts(pars, codes.mean(0)), v, atol=0.01)


def _golden(cp: CtrlPars, code: int, ticks: int):
    """The golden controller of cp (table1) on constant inputs: zero current, w_ref 0, the
    DC-link code `code`; (state, out) after `ticks` ticks."""
    cfg = build_cfg(cp, TABLE1.pars)
    s = np.zeros(1, ctrl.ctrl_state_t)
    assert ctrl.init(s[0], cfg[0], ctrl.mlp.EMPTY) == status.OK
    inp = np.zeros(1, ctrl.ctrl_in_t)
    inp["adc"] = cfg[0]["adc_offset"]
    inp["adc_vdc"] = code
    out = np.zeros(1, ctrl.ctrl_out_t)
    for _ in range(ticks):
        ctrl.step(s[0], cfg[0], ctrl.mlp.EMPTY, inp[0], out[0])
    return s[0], out[0]


def test_factors_follow_the_reading_and_the_clamp():
    """k_vdc = V_nom / V_meas (Q16) and the link's voltage limit and dead-time voltage, V_meas /
    V_nom times the cfg's (Q10 V), from the filtered reading (from
    the first tick: its sample seeds the low-pass, so the start-up pulses all get the link's
    factor), V_meas clamped to [0.5, 1.5] x nominal; a zero reading trips VDC_LOW with the
    supervisor on and only clamps with it off."""
    cp = TABLE1.ctrl.with_changes(startup=False)
    cfg = build_cfg(cp, TABLE1.pars)[0]
    nominal = 2 ** (TABLE1.pars.sensors.adc_bits - 1)
    for frac in (0.85, 1.2):
        s, _ = _golden(cp, round(frac * nominal), 200)
        assert s["k_vdc"] / 2**16 == pytest.approx(1 / frac, rel=2e-3)
        assert s["v_lim_link"] / cfg["v_lim"] == pytest.approx(frac, rel=2e-3)
        assert s["v_dt_link"] / cfg["emf"]["v_dt"] == pytest.approx(frac, rel=2e-2)
    s, _ = _golden(TABLE1.ctrl, round(SAG * nominal), 1)  # start-up pulses from the first tick
    assert s["mode"] == ctrl.DETECT and s["k_vdc"] / 2**16 == pytest.approx(1 / SAG, rel=2e-3)
    s, _ = _golden(cp, 2 * nominal, 200)  # 2 x nominal: clamped to 1.5
    assert s["v_lim_link"] / cfg["v_lim"] == pytest.approx(1.5, rel=1e-4)
    s, out = _golden(cp.with_changes(fault=False), 0, 200)
    assert s["k_vdc"] / 2**16 == pytest.approx(1 / VDC_MIN_PU, rel=1e-4) and out["fault"] == 0
    s, out = _golden(cp, 0, 200)
    assert s["mode"] == ctrl.FAULT and out["fault"] == fault.VDC_LOW
    assert list(out["duty"]) == [16384] * 3  # the zero vector
    assert fault.NAMES[fault.VDC_LOW] == "dc link low"


def test_config_refusals():
    """A non-bool switch and a negative link noise are refused by name; an out-of-range cfg
    field fails init with ERR_CTRL (the C gives the same: test_fw_c_lockstep BAD_CFG)."""
    with pytest.raises(ParameterError, match="vdc_sensor"):
        CtrlPars(vdc_sensor=1)
    with pytest.raises(ParameterError, match="sigma_vdc"):
        SimPars(sensors=replace(SimPars().sensors, sigma_vdc=-0.1))
    for field, bad in (("vdc_shift", 16), ("vdc_gain", -1), ("vdc_max", 0), ("vdc_on", -1)):
        cfg = build_cfg(CtrlPars(), SimPars())
        cfg[0][field] = bad
        s = np.zeros(1, ctrl.ctrl_state_t)
        assert ctrl.init(s[0], cfg[0], ctrl.mlp.EMPTY) == status.ERR_CTRL, field
    cfg = build_cfg(CtrlPars(vdc_sensor=False), SimPars())
    cfg[0]["vdc_gain"] = 0  # off: the measurement's fields are not read
    assert ctrl.init(np.zeros(1, ctrl.ctrl_state_t)[0], cfg[0], ctrl.mlp.EMPTY) == status.OK
