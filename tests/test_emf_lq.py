"""The L_q the back-EMF observer uses (sim/fw_ref/emf.py, "The L_q it uses"): with the current
along the observer's own angle, an L_q 10-20 % above hub48's loses the angle at rated current,
one 20 % below it holds it with an offset, and ctrl_pars.emf_l_q keeps a model 10 % too high
within a margin of the motor's."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import presets
from pirlhfi.sim.ctrl_pars import EMF_L_MARGIN, CtrlPars, build_cfg, emf_l_q
from pirlhfi.sim.fw_ref import emf

RPM = 600.0  # hub48 in the back-EMF region (the band's top is 4 V, 455 rpm)
SECONDS = 0.3
SCORED_S = 0.2  # the last part of the run the error is scored over


def _closed_emf_error_deg(model_factor: float, l_err: float) -> float:
    """The largest angle error (° e) over the last SCORED_S of the EMF observer on the ideal
    hub48 machine at RPM with its rated current along the *estimated* q axis (the current
    loop's frame, one tick late),
    fed the exact voltage of every period (no dead time, no delay); its model's L_q is
    model_factor times the motor's, with CtrlPars.emf_l_err = l_err."""
    pars = presets.plant("hub48")
    m, T_s = pars.motor, pars.timing.T_s
    model = pars.with_changes(motor=replace(m, L_q=m.L_q * model_factor))
    c = build_cfg(CtrlPars(emf_l_err=l_err), model, 1)[0]["emf"].copy()
    c["v_dt"] = 0
    c["delay"] = 0
    s = np.zeros(1, dtype=emf.emf_state_t)[0]
    assert emf.init(s, c) == 0
    w_e = RPM * m.n_p * 2 * math.pi / 60
    i_q = m.i_n

    def flux(th: float, cur: complex) -> complex:
        r = cur * np.exp(-1j * th)  # rotor frame
        return (m.psi_f + m.L_d * r.real + 1j * m.L_q * r.imag) * np.exp(1j * th)

    th, cur = 0.0, 1j * i_q
    emf.pin(s, round(cur.real * 1024), round(cur.imag * 1024), 0,
            round(w_e * T_s * 2**32 / (2 * math.pi)))  # fmt: skip
    psi = flux(th, cur)
    n = round(SECONDS / T_s)
    worst = 0.0
    for k in range(n):
        th_hat = int(s["theta"]) * 2 * math.pi / 2**32
        th_new, cur_new = th + w_e * T_s, 1j * i_q * np.exp(1j * th_hat)
        psi_new = flux(th_new, cur_new)
        v = (psi_new - psi) / T_s + m.R_s * 0.5 * (cur_new + cur)
        emf.command(s, round(v.real * 1024), round(v.imag * 1024))
        emf.step(s, c, round(cur_new.real * 1024), round(cur_new.imag * 1024), 0, 1)
        th, cur, psi = th_new, cur_new, psi_new
        err = math.degrees(math.remainder(int(s["theta"]) * 2 * math.pi / 2**32 - th, 2 * math.pi))
        if k >= n - round(SCORED_S / T_s):
            worst = max(worst, abs(err))
    return worst


def test_the_bound_separates_the_presets_as_the_docstring_says():
    """ψ_f² / (4 (L_q − L_d) i_n²) relative to L_q: 13 % on hub48, below the 20 % a model may
    be off, and 27 % on Table 1."""
    for name, lo, hi in (("hub48", 0.12, 0.14), ("table1", 0.26, 0.28)):
        m = presets.plant(name).motor
        bound = m.psi_f**2 / (4 * (m.L_q - m.L_d) * m.i_n**2) / m.L_q
        assert lo < bound < hi, (name, bound)


@pytest.mark.parametrize("factor", [1.1, 1.2])
def test_an_l_q_too_high_loses_the_angle(factor):
    """A model 10 or 20 % high used as it is (emf_l_err 0): the angle runs off."""
    assert _closed_emf_error_deg(factor, 0.0) > 90.0


def test_an_l_q_too_low_holds_the_angle_with_an_offset():
    """A model 20 % low: the angle holds, off by about the first-order |ΔL| i_q / ψ_f (20° e)
    or more (the magnitude correction adds to it), never near a loss."""
    assert 15.0 < _closed_emf_error_deg(0.8, 0.0) < 45.0


def test_emf_l_err_keeps_a_model_10_percent_high_below_the_bound():
    """A model 10 % high with the default emf_l_err 0.1: the observer's L_q is above the
    motor's by EMF_L_MARGIN of the no-equilibrium error at i_max only, and the angle holds,
    where the model's own L_q (emf_l_err 0) loses it."""
    m = presets.plant("hub48").motor
    cp = CtrlPars()
    assert cp.emf_l_err == 0.1
    model = presets.plant("hub48").with_changes(motor=replace(m, L_q=1.1 * m.L_q))
    i_max = cp.i_max_pu * m.i_n
    bound = m.psi_f**2 / (4 * (1.1 * m.L_q - m.L_d) * i_max**2)  # of the model, as the cfg
    assert emf_l_q(cp, model) - m.L_q == pytest.approx(EMF_L_MARGIN * bound, rel=1e-9)
    assert _closed_emf_error_deg(1.1, cp.emf_l_err) < 15.0


def test_a_motor_with_l_d_above_l_q_keeps_the_model_l_q():
    """L_q < L_d: no equilibrium is lost, the observer takes the model's L_q."""
    pars = presets.plant("hub48")
    flat = pars.with_changes(motor=replace(pars.motor, L_d=1.1 * pars.motor.L_q))  # L_d > L_q
    assert emf_l_q(CtrlPars(), flat) == flat.motor.L_q
