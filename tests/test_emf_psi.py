"""The ψ_f the back-EMF observer adapts (CtrlPars.emf_psi_adapt, sim/fw_ref/emf.py "The ψ_f it
uses"): on the ideal machine at light load a model ψ_f 8 % high is learned back to the motor's
(measured within 0.2 %) and the angle offset it caused shrinks (3.8 -> 0.14° e); nothing moves
while the observer is pinned, above the current threshold or with the adaptation off; the clamp
holds. In closed loop, on the fault campaign's first 128 cases of table1, lowR and saturated (all
error sources, seed 0, the same cases both ways), the adaptation cuts the cases with a true lock
loss by at least a tenth (measured 39 -> 26), the undetected lock losses do not rise (4 -> 3), at
most 5 % more runaways (110 -> 112); lowR:270, which slips a whole turn every 0.21 s without it,
unseen, holds with it. (Those numbers predate the start-up's L_q measurement, CtrlPars.su_lq.)"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from campaign_rows import count, first_rows, total

from pirlhfi.commands import campaign as campaign_cmd
from pirlhfi.sim import presets
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.fw_ref import emf
from pirlhfi.train import campaign

RPM = 300.0  # lowR inside its handover band (2.5-4 V of back-EMF: 199-318 rpm)
SECONDS = 0.6


def _open_loop(psi_model: float, i_share: float, free: int, err: float = 0.2, adapt=True):
    """The EMF observer on the ideal lowR machine at RPM with i_q = i_share I_n along the true
    q axis, exact voltages (no dead time, no delay); its model's ψ_f is psi_model times the
    motor's. Returns (the adapted psi, Q30 Wb; the largest |angle error| (° e) over the last
    0.1 s; the cfg)."""
    pars = presets.plant("lowR")
    m, T_s = pars.motor, pars.timing.T_s
    model = pars.with_changes(motor=replace(m, psi_f=m.psi_f * psi_model))
    cp = CtrlPars(emf_l_err=0.0, emf_psi_adapt=adapt, emf_psi_err=err)
    c = build_cfg(cp, model, 1)[0]["emf"].copy()
    c["v_dt"] = 0
    c["delay"] = 0
    s = np.zeros(1, dtype=emf.emf_state_t)[0]
    assert emf.init(s, c) == 0
    w_e = RPM * m.n_p * 2 * math.pi / 60
    i_q = i_share * m.i_n
    th = 0.0
    cur = 1j * i_q
    emf.pin(s, 0, round(i_q * 1024), 0, round(w_e * T_s * 2**32 / (2 * math.pi)))
    psi = (m.psi_f + 1j * m.L_q * i_q) * np.exp(1j * th)
    n = round(SECONDS / T_s)
    worst = 0.0
    for k in range(n):
        th_new = th + w_e * T_s
        cur_new = 1j * i_q * np.exp(1j * th_new)
        psi_new = (m.psi_f + 1j * m.L_q * i_q) * np.exp(1j * th_new)
        v = (psi_new - psi) / T_s + m.R_s * 0.5 * (cur_new + cur)
        emf.command(s, round(v.real * 1024), round(v.imag * 1024))
        emf.step(s, c, round(cur_new.real * 1024), round(cur_new.imag * 1024), 0, free)
        th, cur, psi = th_new, cur_new, psi_new
        e = int(s["theta"]) * 2 * math.pi / 2**32 - th
        if k >= n - round(0.1 / T_s):
            worst = max(worst, abs(math.degrees(math.remainder(e, 2 * math.pi))))
    return int(s["psi"]), worst, c


def test_a_wrong_psi_is_learned_back_at_light_load():
    """Model ψ_f +8 %, 0.1 I_n: psi within 1 % of the motor's; the angle error at most half
    of what the model's ψ_f leaves."""
    psi, err_on, _ = _open_loop(1.08, 0.1, free=1)
    _, err_off, _ = _open_loop(1.08, 0.1, free=1, adapt=False)
    ratio = psi / 2**30 / presets.plant("lowR").motor.psi_f
    assert abs(ratio - 1.0) < 0.01, ratio
    assert err_on <= 0.5 * err_off, (err_on, err_off)


@pytest.mark.parametrize("i_share, free, adapt", [(0.1, 0, True), (0.5, 1, True), (0.1, 1, False)])
def test_psi_stays_while_pinned_loaded_or_off(i_share, free, adapt):
    """Pinned (free 0), |i| above i_psi (0.5 I_n > 0.25 of 1.2 I_n) or off: psi is the
    model's ψ_f to the bit."""
    psi, _, c = _open_loop(1.08, i_share, free=free, adapt=adapt)
    assert psi == int(c["psi_f"])


def test_the_clamp_holds():
    """A model ψ_f 30 % high with emf_psi_err 0.2: psi stops at psi_lo = ψ_f / 1.2 exactly."""
    psi, _, c = _open_loop(1.3, 0.1, free=1)
    assert psi == int(c["psi_lo"])


def test_adapting_psi_cuts_lock_losses_on_the_campaign():
    presets_ = ["table1", "lowR", "saturated"]
    on = first_rows(presets_, 2 * campaign.CHUNK, emf_psi_adapt=True)
    off = first_rows(presets_, 2 * campaign.CHUNK, emf_psi_adapt=False)
    loss_on, loss_off = count(on, "true_lock_losses"), count(off, "true_lock_losses")
    assert loss_on <= 0.9 * loss_off, (loss_on, loss_off)
    assert total(on, "undetected") <= total(off, "undetected")
    assert count(on, "runaway") <= 1.05 * count(off, "runaway")


def test_lowR_270_holds_with_the_adaptation():
    """The case of the module docstring (chunk 4 of lowR): lock losses without the adaptation
    (measured: 3, detected, then a fault stop; before the start-up's L_q measurement 6, 5 of
    them undetected), none with it."""
    pars, cp = campaign_cmd.drives(["lowR"], True, "0.75")["lowR"]
    k, j = divmod(270, campaign.CHUNK)
    rows = []
    for adapt in (False, True):
        cpa = replace(cp, emf_psi_adapt=adapt)
        cases = campaign.chunk_cases(pars, cpa, "lowR", 500, k)
        tr = campaign.run_chunk(pars, cpa, cases, 0, motor=j)
        rows.append(campaign.case_row(tr, cases[j], pars.timing.T_s))
    assert rows[0]["true_lock_losses"] >= 2 and rows[1]["true_lock_losses"] == 0, rows
