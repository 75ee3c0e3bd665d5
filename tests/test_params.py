"""Parameters: defaults are Table 1, presets load, bad values fail with the field named."""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import pytest

from pirlhfi.sim import presets
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import MotorPars, SaturationPars, SimPars, TimingPars


def test_defaults_are_table1():
    p = SimPars()
    m = p.motor
    assert (m.R_s, m.L_d, m.L_q, m.psi_f, m.n_p, m.T_n) == (0.4, 0.6e-3, 0.9e-3, 0.03, 4, 10.0)
    assert (p.inverter.V_dc, p.timing.T_s, p.timing.f_h) == (48.0, 100e-6, 1200.0)
    assert m.saturation is None
    assert m.i_n == pytest.approx(10.0 / (1.5 * 4 * 0.03))
    assert SimPars.from_dict(presets.load("table1")) == p


def test_presets():
    assert {"table1", "lowR", "saturated"} <= set(presets.names())
    low = SimPars.from_dict(presets.load("lowR"))
    assert low.motor.R_s == 0.04
    assert replace(low.motor, R_s=0.4) == SimPars().motor
    sat = SimPars.from_dict(presets.load("saturated"))
    assert sat.motor.saturation == SaturationPars()


@pytest.mark.parametrize("name", ["R_s", "L_d", "L_q", "J", "psi_f"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_bad_motor_values_name_the_field(name, value):
    with pytest.raises(ParameterError, match=rf"motor\.{name}"):
        SimPars(motor=replace(MotorPars(), **{name: value}))


@pytest.mark.parametrize("value", [0.0, -1e-4, math.nan])
def test_bad_sample_period(value):
    with pytest.raises(ParameterError, match=r"timing\.T_s"):
        SimPars(timing=TimingPars(T_s=value))


def test_no_saliency_rejected():
    with pytest.raises(ParameterError, match="saliency"):
        SimPars(motor=replace(MotorPars(), L_q=0.6e-3))


def test_from_dict_rejects_unknown_keys_and_bad_saturation():
    # the unknown key and the allowed ones (errors.check_keys, also config's and the sweep's)
    allowed = r"; allowed \[.*'R_s'.*\]"
    with pytest.raises(ParameterError, match=r"^motor: unknown key\(s\) \['Rs'\]" + allowed):
        SimPars.from_dict({"motor": {"Rs": 0.4}})
    with pytest.raises(ParameterError, match=r"^motor.iron: unknown key\(s\) \['k'\]"):
        SimPars.from_dict({"motor": {"iron": {"k": 1.0}}})
    with pytest.raises(ParameterError, match="a_qq"):
        SimPars.from_dict({"motor": {"saturation": {"a_qq": -0.1}}})
    assert SimPars.from_dict({"motor": {"saturation": False}}).motor.saturation is None


def test_asdict_round_trip():
    """The trace sidecar stores asdict(pars); from_dict rebuilds the same parameters."""
    for name in presets.names():
        p = SimPars.from_dict(presets.load(name))
        d = asdict(p)
        if d["motor"]["saturation"] is None:
            d["motor"]["saturation"] = False
        assert SimPars.from_dict(d) == p
