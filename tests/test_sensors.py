"""Sensors: ADC quantizer, IIR response, noise statistics and the noise streams' indices."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import noise, sensors
from pirlhfi.sim.params import SensorPars, SimPars
from pirlhfi.sim.plant import Plant


def test_adc_code_against_integer_definition():
    """Codes equal the nearest integer to i / LSB (ties up) + mid-scale, clipped, for the
    default 12-bit ±100 A converter; the inverse recovers i within LSB / 2."""
    pars = SimPars()
    lsb = sensors.adc_lsb(pars)
    assert lsb == pytest.approx(200.0 / 4096)
    rng = np.random.default_rng(0)
    for i in rng.uniform(-99.0, 99.0, 2000):
        code = sensors.adc_code(i, lsb, 2048.0, 4095.0)
        n = int(np.floor(i / lsb))
        nearest = n + 1 if (i / lsb - n) >= 0.5 else n
        assert code == nearest + 2048
        assert abs(sensors.adc_to_current(pars, code) - i) <= lsb / 2 + 1e-12
    assert sensors.adc_code(1e3, lsb, 2048.0, 4095.0) == 4095
    assert sensors.adc_code(-1e3, lsb, 2048.0, 4095.0) == 0
    assert sensors.adc_code(0.5 * lsb, lsb, 2048.0, 4095.0) == 2049  # tie rounds up


def quiet_pars(**sensor_changes) -> SimPars:
    base = SimPars()
    sens = replace(base.sensors, **sensor_changes)
    return replace(base, sensors=sens, inverter=replace(base.inverter, t_dead=0.0))


def test_iir_step_response():
    """Filtered current after a step of the true current follows 1 − (1 − a)^k."""
    pars = quiet_pars(sigma_i=0.0, sigma_w=0.0, f_iir=500.0, adc_bits=16)
    a = sensors.iir_coeff(pars)
    assert a == pytest.approx(1 - math.exp(-2 * math.pi * 500.0 * 1e-4))
    lsb = sensors.adc_lsb(pars)
    # huge inductances hold the current; the filter starts settled at 0 A, then i_d steps
    plant = Plant(replace(pars, motor=replace(pars.motor, L_d=1e3, L_q=2e3)), 1, 0)
    plant.reset(i_d=0.0)
    plant.i_d[:] = 20.0  # θ = 0, so i_a = 20 A
    for k in range(1, 8):
        meas = plant.step(np.full((1, 3), 0.5), 0.0)
        expected = 20.0 * (1 - (1 - a) ** k)
        assert abs(sensors.adc_to_current(pars, meas.adc[0, 0]) - expected) <= lsb / 2 + 1e-3


def test_noise_statistics():
    """At standstill with zero current, the ADC-decoded αβ noise has std sigma_i · (filter
    gain sqrt(a / (2 − a))) per axis and zero mean; measured speed noise has std sigma_w."""
    sig, sig_w = 2.0, 0.5
    pars = quiet_pars(sigma_i=sig, sigma_w=sig_w, adc_bits=16)
    a = sensors.iir_coeff(pars)
    n, K = 64, 400
    plant = Plant(pars, n, 11)
    plant.reset()
    ia, w = [], []
    for _ in range(K):
        m = plant.step(np.full((n, 3), 0.5), 0.0)
        cur = sensors.adc_to_current(pars, m.adc)
        ia.append(cur[:, 0].copy())
        w.append(m.w_m_meas.copy())
        assert np.all(np.abs(cur.sum(axis=1)) <= 3 * sensors.adc_lsb(pars))  # a + b + c = 0
    ia, w = np.array(ia)[50:], np.array(w)
    gain = math.sqrt(a / (2 - a))
    assert abs(ia.std() / (sig * gain) - 1) < 0.05
    assert abs(ia.mean()) < 0.05 * sig
    assert abs((w - plant.w_m).std() / sig_w - 1) < 0.05


def test_noise_is_the_counter_stream_of_seed_motor_and_sample():
    """The speed noise of motor k at the plant's j-th sample is sigma_w times the third normal
    of noise.normals(seed, k, j): the constructor's reset draws sample 0, each step the next;
    a reset with a new seed starts again at 0."""
    sig_w = 0.5
    pars = quiet_pars(sigma_w=sig_w)
    plant = Plant(pars, 5, 7)
    got = [plant.measurement.w_m_meas - plant.w_m]
    for _ in range(3):
        plant.step(np.full((5, 3), 0.5), 0.0)
        got.append(plant.measurement.w_m_meas - plant.w_m)
    motors, samples = np.meshgrid(np.arange(5), np.arange(4))
    want = sig_w * noise.normals(7, motors, samples)[:, 2].reshape(4, 5)
    assert np.allclose(np.array(got), want, rtol=0, atol=1e-12)
    plant.reset(seed=8)
    first = plant.measurement.w_m_meas - plant.w_m
    assert np.allclose(first, sig_w * noise.normals(8, np.arange(5), 0)[:, 2], atol=1e-12)


def test_sensor_pars_validation():
    from pirlhfi.sim.errors import ParameterError

    with pytest.raises(ParameterError, match="adc_bits"):
        SimPars(sensors=SensorPars(adc_bits=20))
    with pytest.raises(ParameterError, match="sigma_i"):
        SimPars(sensors=SensorPars(sigma_i=-1.0))
