"""The start-up, back-EMF, handover and lock-loss blocks of the golden model (sim/fw_ref)
against independent computations: CORDIC against math.atan2, the start-up estimate on
synthetic pulse responses, the handover weight's ramp, hysteresis and slew, the lock-loss
conditions one by one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pirlhfi.sim import ctrl_pars
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import cordic, emf, handover, lockloss, startup
from pirlhfi.sim.fw_ref.formats import speed_lsb
from pirlhfi.sim.params import SimPars

CFG = build_cfg(CtrlPars(), SimPars(), 1)
TURN = 2.0**32


def _deg(angle: int) -> float:
    return angle * 360.0 / TURN


def _wrap_deg(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


def test_cordic_matches_atan2():
    """Error below 2^-24 of a turn for inputs of magnitude 2^10 and more, any quadrant; (0, 0)
    gives 0."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(5000):
        x, y = (int(v) >> int(rng.integers(0, 21)) for v in rng.integers(-(2**31), 2**31, 2))
        if max(abs(x), abs(y)) < 1024:
            continue
        got = cordic.atan2(y, x)
        want = (math.atan2(y, x) / (2 * math.pi)) % 1.0 * TURN
        worst = max(worst, abs(((got - want + TURN / 2) % TURN) - TURN / 2))
    assert worst < 2**8  # 2^-24 of a turn
    assert cordic.atan2(0, 0) == 0
    for y, x, want in ((0, 5000, 0), (7000, 0, 1 << 30), (0, -5000, 1 << 31)):
        assert abs(((cordic.atan2(y, x) - want + (1 << 31)) % (1 << 32)) - (1 << 31)) < 2**8


def _synthetic_run(theta_deg: float, a1: float, a2: float = 0.2, prior: int = 0) -> np.void:
    """Feed startup.step with currents whose rise along γ is A0 (1 + a1 cos(γ − θ) +
    a2 cos 2(γ − θ)) (20 A, sampled at the peak tick), the currents zero otherwise."""
    c = CFG[0]["su"]
    s = np.zeros(1, dtype=startup.startup_state_t)[0]
    startup.init(s, c)
    startup.start(s, prior)
    per = 2 * int(c["n_on"]) + int(c["n_gap"])
    th = math.radians(theta_deg)
    for t in range(int(startup.length(c))):
        j = startup.ORDER[(t // (per * 6)) % 2, (t // per) % 6]
        u = t % per
        g = 2 * math.pi * j / 6
        i_al = i_be = 0
        if u == c["n_on"] + c["delay"]:
            amp = 20.0 * (1 + a1 * math.cos(g - th) + a2 * math.cos(2 * (g - th)))
            i_al, i_be = round(1024 * amp * math.cos(g)), round(1024 * amp * math.sin(g))
        done = startup.step(s, c, i_al, i_be)
        assert done == (t == startup.length(c) - 1)
    return s


@pytest.mark.parametrize("theta_deg", [0.0, 37.0, 95.0, 181.0, 268.0, 333.0])
def test_startup_estimate_recovers_angle_and_polarity(theta_deg):
    """With a saturation asymmetry (a1 = 3 %) the angle comes back within 0.5° e and the
    result says FROM_SATURATION; the polarity metric p has the sign of the true side."""
    s = _synthetic_run(theta_deg, a1=0.03)
    assert s["result"] == startup.FROM_SATURATION
    assert abs(_wrap_deg(_deg(int(s["theta"])) - theta_deg)) < 0.5


@pytest.mark.parametrize("theta_deg", [20.0, 160.0, 200.0, 340.0])
def test_startup_without_asymmetry_keeps_the_prior_side(theta_deg):
    """No first harmonic (a linear machine): the axis is found, the side is the one nearer
    the prior, and the result says INCONCLUSIVE."""
    s = _synthetic_run(theta_deg, a1=0.0, prior=0)
    assert s["result"] == startup.INCONCLUSIVE
    got = _deg(int(s["theta"]))
    assert abs(_wrap_deg(got - theta_deg)) < 0.5 or abs(_wrap_deg(got - theta_deg - 180)) < 0.5
    assert abs(_wrap_deg(got)) <= 90.0


def test_startup_voltage_sequence():
    """Per direction: n_on ticks of +v_pulse, n_on of −v_pulse along it, then the gap's
    current control (zero volts at zero current); the six directions 60° apart."""
    c = CFG[0]["su"]
    s = np.zeros(1, dtype=startup.startup_state_t)[0]
    startup.start(s, 0)
    per = 2 * int(c["n_on"]) + int(c["n_gap"])
    v = []
    for _ in range(6 * per):
        startup.step(s, c, 0, 0)
        v.append((int(s["v"][0]), int(s["v"][1])))
    v = np.array(v, dtype=float) / 1024.0
    mag = np.hypot(v[:, 0], v[:, 1])
    u = np.arange(len(v)) % per
    assert np.allclose(mag[u < 2 * c["n_on"]], c["v_pulse"] / 1024.0, atol=2e-3)
    assert np.all(mag[u >= 2 * c["n_on"]] == 0)
    ang = np.degrees(np.arctan2(v[u == 0, 1], v[u == 0, 0])) % 360
    assert np.allclose(np.sort(ang), [0, 60, 120, 180, 240, 300], atol=0.1)


def test_startup_direction_table_is_the_sine_table():
    """DIR_CS (the constants the pulses and the estimate use) is cos_q15 / sin_q15 of each
    direction and of twice it, and each direction is j 60° (within half an LSB)."""
    from pirlhfi.sim.fw_ref.qmath import cos_q15, sin_q15

    for j, g in enumerate(startup.DIRECTIONS):
        assert abs(int(g) - j * TURN / 6) <= 0.5
        want = [cos_q15(np.uint32(g)), sin_q15(np.uint32(g))]
        want += [cos_q15(np.uint32(2 * g % (1 << 32))), sin_q15(np.uint32(2 * g % (1 << 32)))]
        assert [int(v) for v in startup.DIR_CS[j]] == [int(v) for v in want], j


def _ho(enabled=1, lo=1000, hi=3000, hyst=400, slew=1 << 15) -> np.ndarray:
    c = np.zeros(1, dtype=handover.handover_cfg_t)
    c[0]["enabled"], c[0]["w_lo"], c[0]["w_hyst"], c[0]["slew"] = enabled, lo, hyst, slew
    c[0]["k_ramp"] = round(handover.ONE / (hi - lo) * 2**16)
    return c


def test_handover_weight_ramp_and_hysteresis():
    """Rising: the ramp (0 below w_lo, one above w_hi, either sign of speed); falling: the
    ramp shifted down by w_hyst; a dither smaller than w_hyst does not move it; off: 0."""
    c = _ho()[0]
    up = [handover.weight(c, 0, w, 0) for w in (0, 999, 2000, -2000, 3000, 5000)]
    assert up == [0, 0, handover.ONE // 2, handover.ONE // 2, handover.ONE, handover.ONE]
    w = handover.ONE // 2  # reached at 2000 on the way up
    assert handover.weight(c, w, 2300, 0) == handover.ramp(c, 2300)  # up again: follows r
    assert handover.weight(c, w, 1800, 0) == w  # down within the play: stays
    assert handover.weight(c, w, 1700, 0) == w
    assert handover.weight(c, w, 1500, 0) == handover.ramp(c, 1500 + 400)  # down: r shifted
    assert handover.weight(_ho(enabled=0)[0], 12345, 9000, 0) == 0


def test_handover_band_rises_with_the_current_by_its_derived_shift():
    """The weight at (w_hat, i_q) is the weight at |w_hat| − min(k_iw |i_q|, w_rise_max)
    without current (either sign of each), 0 where the current's rise exceeds the speed; k_iw
    is ρ R_s / (ε ψ_f) (ρ = emf_r_err, ε = EMF_ANGLE_TOL_DEG) in BAPT per Q10 A and the band's
    top at most emf_v_max of back-EMF, both from the SI formulas (no rise with emf_v_max at
    emf_v_hi); a negative k_iw or w_rise_max is refused by init, emf_r_err outside [0, 1] and
    emf_v_max <= 0 by CtrlPars."""
    c = _ho()[0]
    c["k_iw"], c["w_rise_max"] = 3 << 15, 1200  # 1.5 BAPT per LSB of current, capped
    for w_old in (0, 9000, handover.ONE):
        for w_hat, i_q in ((2600, 400), (-2600, 400), (2600, -400), (5000, 1000), (900, 500)):
            rise = min(3 * abs(i_q) // 2, 1200)
            want = handover.weight(c, w_old, max(abs(w_hat) - rise, 0), 0)
            assert handover.weight(c, w_old, w_hat, i_q) == want
    assert handover.weight(c, 0, 900, 800) == 0
    assert handover.weight(c, 0, 4200, 100_000) == handover.ONE  # capped: 4200 − 1200 = w_hi
    pars, cp = SimPars(), CtrlPars()
    m, lsb = pars.motor, speed_lsb(pars.timing.T_s)
    k_si = cp.emf_r_err * m.R_s / (math.radians(ctrl_pars.EMF_ANGLE_TOL_DEG) * m.psi_f)
    want = k_si / lsb / 2**10 * 2**16
    h = CFG[0]["ho"]
    assert h["k_iw"] == pytest.approx(want, abs=0.5) and want > 1000
    top = (h["w_lo"] + handover.ONE / (h["k_ramp"] / 2**16) + h["w_rise_max"]) * lsb * m.psi_f
    assert top == pytest.approx(cp.emf_v_max, rel=1e-3)
    assert build_cfg(cp.with_changes(emf_v_max=cp.emf_v_hi), pars, 1)[0]["ho"]["w_rise_max"] == 0
    for field in ("k_iw", "w_rise_max"):
        bad = c.copy()
        bad[field] = -1
        assert handover.init(bad) != 0
    for name, bad in (("emf_r_err", -0.1), ("emf_r_err", 1.5), ("emf_v_max", 0.0)):
        with pytest.raises(ParameterError, match=name):
            CtrlPars(**{name: bad})


def test_handover_weight_slew():
    c = _ho(slew=1000)[0]
    w, seen = 0, []
    for _ in range(40):
        w_new = handover.weight(c, w, 10_000, 0)
        seen.append(w_new - w)
        w = w_new
    assert max(seen) == 1000 and w == handover.ONE


def test_handover_band_from_motor_parameters():
    """The default band is where the back-EMF ψ_f ω_e is emf_v_lo..emf_v_hi (Table 1: 2.5 V,
    4 V; ≈ 199 and 318 rpm)."""
    cp, pars = CtrlPars(), SimPars()
    h = CFG[0]["ho"]
    w_lo = h["w_lo"] * speed_lsb(pars.timing.T_s)  # rad/s electrical
    assert w_lo * pars.motor.psi_f == pytest.approx(cp.emf_v_lo, rel=1e-6)
    w_hi = w_lo + handover.ONE / (h["k_ramp"] / 2**16) * speed_lsb(pars.timing.T_s)
    assert w_hi * pars.motor.psi_f == pytest.approx(cp.emf_v_hi, rel=2e-3)


def _lock_step(s, c, n, **kw):
    args = dict(e_abs=0, tl=0, w_hat=0, emf_diff=0, weight=0, e_q=0, v_emf=0, i_q=0, trusted=0)
    args |= kw
    acts = [lockloss.step(s, c, *args.values()) for _ in range(n)]
    return acts


@pytest.mark.parametrize(
    ("kw", "action"),
    [
        (dict(tl=20 << 10), lockloss.FLIP),  # T_L_hat 20 N·m > 1.5 T_n
        (dict(v_emf=3 << 10, e_q=-(3 << 10)), lockloss.FLIP),  # back-EMF of the wrong sign
        (dict(e_abs=12000), lockloss.REACQUIRE),  # HFI lost track at standstill
        (dict(e_abs=12000, trusted=1), lockloss.ROLLBACK),  # the same, a trusted state held
        (dict(weight=5000, emf_diff=1 << 30), lockloss.PIN),  # EMF off the HF axis by 90°
        (dict(tl=20 << 10, weight=handover.ONE), lockloss.RESEED),  # in the EMF region
    ],
)
def test_lockloss_conditions(kw, action):
    """Each condition acts after n_trip consecutive slow tasks, counts one event, then waits
    n_holdoff slow tasks; healthy signals never act."""
    c = CFG[0]["lock"]
    s = np.zeros(1, dtype=lockloss.lockloss_state_t)[0]
    lockloss.init(s, c)
    n = int(c["n_trip"])
    acts = _lock_step(s, c, n + int(c["n_holdoff"]) + 1, **kw)
    assert acts[: n - 1] == [lockloss.NONE] * (n - 1) and acts[n - 1] == action
    assert set(acts[n : n + int(c["n_holdoff"])]) == {lockloss.NONE}
    assert s["events"] >= 1 and s["last"] == action
    lockloss.init(s, c)
    healthy = dict(tl=5 << 10, v_emf=3 << 10, e_q=3 << 10, e_abs=2000, weight=5000)
    assert set(_lock_step(s, c, 50, **healthy)) == {lockloss.NONE} and s["events"] == 0


def test_lockloss_polarity_margin_holds_an_r_error_under_braking():
    """Braking at rated current with R_s 15 % high lowers e_q by 0.15 R_s I_n (3.3 V on
    Table 1): at 2.5 V of back-EMF the margin keeps that from tripping POLARITY."""
    c = CFG[0]["lock"]
    s = np.zeros(1, dtype=lockloss.lockloss_state_t)[0]
    lockloss.init(s, c)
    m = SimPars().motor
    i_q = -m.i_n
    e_q = 2.5 + 0.15 * m.R_s * i_q
    acts = _lock_step(
        s, c, 20, v_emf=round(2.5 * 1024), e_q=round(e_q * 1024), i_q=round(i_q * 1024)
    )
    assert set(acts) == {lockloss.NONE}


@pytest.mark.parametrize("weight", [1, 5000, handover.ONE // 2, handover.ONE - 1])
@pytest.mark.parametrize("diff_deg", [90.0, 150.0, 179.0])
def test_lockloss_never_reseeds_from_the_emf_angle_while_the_carrier_is_on(weight, diff_deg):
    """An EMF angle that disagrees with θ̂ while the carrier is on (0 < weight < ONE) never
    replaces it, whatever the disagreement: the action is PIN (the EMF observer restarts from
    θ̂); in the EMF region (weight ONE) the same disagreement RESEEDs."""
    c = CFG[0]["lock"]
    s = np.zeros(1, dtype=lockloss.lockloss_state_t)[0]
    n = int(c["n_trip"])
    diff = round(diff_deg / 360.0 * 2**32)
    for w, action in ((weight, lockloss.PIN), (handover.ONE, lockloss.RESEED)):
        lockloss.init(s, c)
        acts = _lock_step(s, c, n, emf_diff=diff, weight=w)
        assert acts[-1] == action and s["last"] == action and s["events"] == 1


def _open_emf_error_deg(k_gw: int | None, rpm: float, i_q: float, seconds: float) -> float:
    """The final angle error (° e) of the EMF observer alone on the ideal hub48 machine turning
    at rpm with i_q (A) along its true q axis (i_d = 0), fed the exact voltage of every period
    (no dead time), started 5° e off, with the exact L_q; k_gw None: the cfg's cap, else that
    k_gw."""
    from pirlhfi.sim import presets

    pars = presets.plant("hub48")
    m, T_s = pars.motor, pars.timing.T_s
    c = build_cfg(CtrlPars(emf_l_err=0.0), pars, 1)[0]["emf"].copy()  # the exact L_q
    c["v_dt"] = 0
    if k_gw is not None:
        c["k_gw"] = k_gw
    s = np.zeros(1, dtype=emf.emf_state_t)[0]
    assert emf.init(s, c) == 0
    w_e = rpm * m.n_p * 2 * math.pi / 60
    k = np.arange(round(seconds / T_s) + 3)
    th = w_e * T_s * k
    cur = 1j * i_q * np.exp(1j * th)  # i_d = 0
    psi = (m.psi_f + 1j * m.L_q * i_q) * np.exp(1j * th)
    v = np.zeros_like(cur)
    v[1:] = np.diff(psi) / T_s + m.R_s * 0.5 * (cur[1:] + cur[:-1])  # over period k-1 -> k
    iq10 = np.round(cur * 1024)
    v10 = np.round(v * 1024)
    ang = lambda x: round(x / (2 * math.pi) * 2**32) % 2**32  # noqa: E731
    emf.pin(s, int(iq10[0].real), int(iq10[0].imag), ang(math.radians(5.0)),
            round(w_e * T_s * 2**32 / (2 * math.pi)))  # fmt: skip
    emf.command(s, int(v10[1].real), int(v10[1].imag))
    emf.command(s, int(v10[2].real), int(v10[2].imag))
    for j in range(1, len(k) - 2):
        emf.step(s, c, int(iq10[j].real), int(iq10[j].imag), int(c["v_dt"]), 1)
        emf.command(s, int(v10[j + 2].real), int(v10[j + 2].imag))
    err = int(s["theta"]) * 2 * math.pi / 2**32 - th[len(k) - 3]
    return math.degrees(math.remainder(err, 2 * math.pi))


def test_emf_gain_cap_keeps_the_open_observer_stable_under_load():
    """hub48 at 290 rpm, 45 A (motoring): the magnitude correction's loop gain γ ψ_f |L_q −
    L_d| i_q / ω_e is 2.3 at the uncapped 80 Hz, so the observer leaves a 5° e error and
    settles far off; capped (emf.gain) it converges onto the angle. The cap bounds the loop
    gain by EMF_LOOP_GAIN at the speed loop's current limit for every plant preset while
    motoring; braking (the stable sign) keeps the full gain."""
    from pirlhfi.sim import presets
    from pirlhfi.sim.ctrl_pars import EMF_LOOP_GAIN

    assert abs(_open_emf_error_deg(None, 290.0, 45.0, 0.2)) < 1.0
    assert abs(_open_emf_error_deg((1 << 31) - 1, 290.0, 45.0, 0.2)) > 10.0
    for name in presets.names():
        pars = presets.plant(name)
        m, T_s = pars.motor, pars.timing.T_s
        cp = CtrlPars()
        c = build_cfg(cp, pars, 1)[0]["emf"]
        i_max = cp.i_max_pu * m.i_n
        for w in (1 << 16, 1 << 20, 1 << 22, 1 << 24):
            w_e = w * speed_lsb(T_s)
            for sign in (1, -1):  # motoring either way
                gamma_psi2 = emf.gain(c, sign * w, sign) * 2.0**-16 / T_s * 2.0 * m.psi_f**2
                loop_gain = gamma_psi2 / m.psi_f * abs(m.L_q - m.L_d) * i_max / w_e
                assert loop_gain <= EMF_LOOP_GAIN * 1.01, (name, w)
                assert emf.gain(c, sign * w, -sign) == c["k_g"]  # braking: the full gain
            assert emf.gain(c, w, 1) == min(c["k_g"], (w * int(c["k_gw"]) + (1 << 15)) >> 16)
