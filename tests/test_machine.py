"""Machine: flux map and incremental inductances, saliency under load, voltage margin."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import machine, presets
from pirlhfi.sim.params import DSaturationPars, SaturationPars, SimPars

SAT = SimPars(motor=replace(SimPars().motor, saturation=SaturationPars()))


def numeric_inductance(pars, i_d, i_q, e=1e-4):
    """∂psi/∂i by central differences of machine.flux."""
    pd1, pq1 = machine.flux(pars, i_d + e, i_q)
    pd0, pq0 = machine.flux(pars, i_d - e, i_q)
    qd1, qq1 = machine.flux(pars, i_d, i_q + e)
    qd0, qq0 = machine.flux(pars, i_d, i_q - e)
    return (
        (pd1 - pd0) / (2 * e),
        (qd1 - qd0) / (2 * e),
        (pq1 - pq0) / (2 * e),
        (qq1 - qq0) / (2 * e),
    )


def test_incremental_inductance_is_the_flux_gradient_and_symmetric():
    m, s = SAT.motor, SAT.motor.saturation
    rng = np.random.default_rng(0)
    for i_d, i_q in rng.uniform(-80, 80, (200, 2)):
        L_dd, L_dq, L_qq = machine.inductance_sat(i_d, i_q, m.L_d, m.L_q, s.a_qq, s.a_qd)
        n_dd, n_dq, n_qd, n_qq = numeric_inductance(SAT, i_d, i_q)
        assert n_dq == pytest.approx(n_qd, rel=1e-6, abs=1e-12)  # reciprocity of the map
        for got, want in ((L_dd, n_dd), (L_dq, n_dq), (L_qq, n_qq)):
            assert got == pytest.approx(want, rel=1e-6, abs=1e-12)
        # the scalar numba flux and the array flux agree
        pd, pq = machine.flux_sat(i_d, i_q, m.psi_f, m.L_d, m.L_q, s.a_qq, s.a_qd)
        assert (pd, pq) == pytest.approx(tuple(float(x) for x in machine.flux(SAT, i_d, i_q)))


def test_linear_limit():
    """With zero saturation coefficients the saturated functions are the linear machine."""
    m = SimPars().motor
    for i_d, i_q in [(0.0, 0.0), (-20.0, 40.0), (10.0, -55.0)]:
        assert machine.inductance_sat(i_d, i_q, m.L_d, m.L_q, 0.0, 0.0) == (m.L_d, 0.0, m.L_q)
        args = (i_d, i_q, 100.0, 1.0, 2.0, 0.3, m.R_s, m.L_d, m.L_q, m.psi_f, 4.0, m.J, m.B)
        assert machine.deriv_sat(*args, 0.0, 0.0) == pytest.approx(machine.deriv_linear(*args))
        T = machine.torque_linear(i_d, i_q, m.psi_f, m.L_d, m.L_q, 4.0)
        assert T == pytest.approx(1.5 * 4 * (m.psi_f * i_q + (m.L_d - m.L_q) * i_d * i_q))


def test_saliency_falls_with_load_but_stays_positive():
    """Incremental L_qq / L_dd falls monotonically with |i_q| and stays > 1 up to rated current
    (HFI keeps working at T_n with the default coefficients)."""
    m, s = SAT.motor, SAT.motor.saturation
    i_q = np.linspace(0, m.i_n, 50)
    ratio = []
    for iq in i_q:
        L_dd, _L_dq, L_qq = machine.inductance_sat(0.0, iq, m.L_d, m.L_q, s.a_qq, s.a_qd)
        ratio.append(L_qq / L_dd)
    ratio = np.array(ratio)
    assert ratio[0] == pytest.approx(m.L_q / m.L_d)
    assert np.all(np.diff(ratio) < 0)
    assert 1.1 < ratio[-1] < 0.9 * ratio[0]
    sym = [machine.inductance_sat(0.0, -iq, m.L_d, m.L_q, s.a_qq, s.a_qd) for iq in i_q]
    assert np.allclose([x[2] / x[0] for x in sym], ratio)


def test_steady_state_torque_at_id_zero():
    """i_q = T / (1.5 n_p psi_f) holds for both flux maps at i_d = 0."""
    for pars in (SimPars(), SAT):
        T = machine.torque(pars, 0.0, np.array([0.0, 10.0, 55.6]))
        assert np.allclose(T, 1.5 * pars.motor.n_p * pars.motor.psi_f * np.array([0, 10, 55.6]))


def test_voltage_margin():
    """At standstill without load the margin is V_dc/√3 − V_h; it shrinks with speed and load;
    Table 1 runs out at 500 rpm and rated torque, lowR does not."""
    t1 = SimPars()
    low = SimPars.from_dict(presets.load("lowR"))
    assert machine.voltage_margin(t1, 0.0, 0.0) == pytest.approx(48 / math.sqrt(3) - 2.0)
    rpm = np.array([0, 10, 50, 100, 250, 400, 500], float)
    for pars in (t1, low):
        for T in (0.0, 5.0, 10.0):
            mg = machine.voltage_margin(pars, rpm, T)
            assert np.all(np.diff(mg) < 0)
        assert np.all(
            machine.voltage_margin(pars, rpm, 10.0) < machine.voltage_margin(pars, rpm, 5.0)
        )
    assert machine.voltage_margin(t1, 500.0, 10.0) < 0
    assert machine.voltage_margin(low, 500.0, 10.0) > 0
    # hand calculation, Table 1, 500 rpm, T_n: i_q = (10 + B w) / 0.18, v_q = R i_q + w_e psi_f
    w = 500 * 2 * math.pi / 60
    i_q = (10 + 1e-3 * w) / 0.18
    v = math.hypot(4 * w * 0.9e-3 * i_q + 2.0, 0.4 * i_q + 4 * w * 0.03)
    assert machine.voltage_margin(t1, 500.0, 10.0) == pytest.approx(48 / math.sqrt(3) - v)


DSAT = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
BOTH = SimPars(
    motor=replace(SimPars().motor, saturation=SaturationPars(), d_saturation=DSaturationPars())
)


def test_d_saturation_keeps_psi_f_and_L_d_at_zero_and_is_asymmetric():
    """The Fröhlich curve of the magnet's d flux: psi_d(0) = psi_f, ∂psi_d/∂i_d(0) = L_d
    (central differences of machine.flux), L_dd(+I_n) = L_ratio L_d, and the incremental
    inductance falls monotonically over i_d above −i_f (where the magnetizing current turns
    negative and the other saturation side begins; −44 A here), N side below S side."""
    m = DSAT.motor
    assert float(machine.flux(DSAT, 0.0, 0.0)[0]) == pytest.approx(m.psi_f, rel=1e-12)
    n_dd = numeric_inductance(DSAT, 0.0, 0.0, e=1e-3)[0]
    assert n_dd == pytest.approx(m.L_d, rel=1e-6)
    n_dd = numeric_inductance(DSAT, m.i_n, 0.0, e=1e-3)[0]
    assert n_dd == pytest.approx(m.d_saturation.L_ratio * m.L_d, rel=1e-6)
    i_d = np.linspace(-40.0, 40.0, 81)
    L = np.array([numeric_inductance(DSAT, x, 0.0, e=1e-3)[0] for x in i_d])
    assert np.all(np.diff(L) < 0)
    assert np.all(L[i_d > 0] < L[i_d < 0][::-1])


@pytest.mark.parametrize("pars", [DSAT, BOTH], ids=["d-sat", "d+q-sat"])
def test_d_saturation_inductance_is_the_flux_gradient(pars):
    """inductance_sat with the d-axis saturation = central differences of machine.flux, and the
    scalar numba flux = the array flux, on random currents (both branches of the curve)."""
    m = pars.motor
    a_qq, a_qd = (0.0, 0.0) if m.saturation is None else (m.saturation.a_qq, m.saturation.a_qd)
    i_t = machine.d_sat_current(pars)
    rng = np.random.default_rng(1)
    for i_d, i_q in rng.uniform(-80, 80, (200, 2)):
        L_dd, L_dq, L_qq = machine.inductance_sat(i_d, i_q, m.L_d, m.L_q, a_qq, a_qd, i_t, m.psi_f)
        n_dd, n_dq, n_qd, n_qq = numeric_inductance(pars, i_d, i_q)
        assert n_dq == pytest.approx(n_qd, rel=1e-6, abs=1e-12)
        for got, want in ((L_dd, n_dd), (L_dq, n_dq), (L_qq, n_qq)):
            assert got == pytest.approx(want, rel=1e-5, abs=1e-11)
        pd, pq = machine.flux_sat(i_d, i_q, m.psi_f, m.L_d, m.L_q, a_qq, a_qd, i_t)
        assert (pd, pq) == pytest.approx(tuple(float(x) for x in machine.flux(pars, i_d, i_q)))
