"""Unit properties of the golden controller's blocks (sim/fw_ref), each against an independent
computation: exact arithmetic, float filters, analytic transfer functions."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, carrier_transfer
from pirlhfi.sim.fw_ref import (
    bpf,
    carrier,
    ctrl,
    demod,
    mlp,
    observer,
    pi,
    qmath,
    status,
    svpwm,
    transforms,
    vh_law,
)
from pirlhfi.sim.fw_ref.formats import DUTY_ONE, Q_V
from pirlhfi.sim.params import SimPars

U32 = st.integers(0, (1 << 32) - 1)


@settings(max_examples=300, deadline=None)
@given(U32)
def test_sin_cos_table_within_2_lsb_of_exact(a):
    exact = 32767.0 * math.sin(2 * math.pi * a / 2**32)
    assert abs(qmath.sin_q15(a) - exact) <= 2.0
    exact_c = 32767.0 * math.cos(2 * math.pi * a / 2**32)
    assert abs(qmath.cos_q15(a) - exact_c) <= 2.0


def test_sin_table_is_the_documented_formula_and_periodic():
    t = qmath.sin_table()
    k = np.arange(qmath.SIN_TABLE_LEN)
    ref = [math.floor(32767 * math.sin(2 * math.pi * i / qmath.SIN_TABLE_LEN) + 0.5) for i in k]
    assert t.dtype == np.int32 and t.shape == (qmath.SIN_TABLE_LEN + 1,)
    assert np.array_equal(t[:-1], ref) and t[-1] == t[0]


@settings(max_examples=300, deadline=None)
@given(st.integers(-(2**62), 2**62), st.integers(-(2**31), 2**31).filter(lambda b: b != 0))
def test_div_trunc_is_c_division(a, b):
    q = Fraction(a, b)
    expected = math.floor(q) if q >= 0 else math.ceil(q)
    assert qmath.div_trunc(a, b) == expected


def _pi_cfg(kp, ki, lo, hi):
    c = np.zeros(1, dtype=pi.pi_cfg_t)[0]
    c["kp"], c["ki"], c["kp_shift"], c["ki_shift"] = kp, ki, 12, 16
    c["out_min"], c["out_max"] = lo, hi
    return c


def test_pi_matches_float_pi_inside_limits():
    c = _pi_cfg(kp=3 * 4096, ki=int(0.25 * 65536), lo=-(10**6), hi=10**6)
    s = np.zeros(1, dtype=pi.pi_state_t)[0]
    assert pi.init(s, c) == status.OK
    rng = np.random.default_rng(0)
    integ = 0.0
    for err in rng.integers(-1000, 1000, 200):
        out = pi.step(s, c, int(err))
        assert abs(out - (3.0 * err + integ)) <= 1.0  # integrator state before this error
        integ += 0.25 * err


def test_pi_anti_windup_recovers_at_once():
    """A long saturating error must not wind the integrator beyond the output range: when the
    error reverses, the output leaves the limit within a few calls."""
    c = _pi_cfg(kp=4096, ki=65536, lo=-500, hi=500)
    s = np.zeros(1, dtype=pi.pi_state_t)[0]
    pi.init(s, c)
    for _ in range(10_000):
        assert pi.step(s, c, 1000) <= 500
    assert s["integ"] <= 500 << 16
    outs = [pi.step(s, c, -100) for _ in range(5)]
    assert outs[0] < 500 and outs[-1] < outs[0]


def test_pi_init_rejects_bad_cfg():
    s = np.zeros(1, dtype=pi.pi_state_t)[0]
    assert pi.init(s, _pi_cfg(1, 1, 5, -5)) == status.ERR_PI


def _run_bpf(q, x):
    cfg = np.zeros(1, dtype=bpf.bpf_cfg_t)[0]
    cfg["b0"], cfg["a1"], cfg["a2"] = bpf.coefficients(1200.0, q, 1e-4)
    s = np.zeros(1, dtype=bpf.bpf_state_t)[0]
    assert bpf.init(s, cfg) == status.OK
    return np.array([bpf.step(s, cfg, int(v)) for v in x])


@pytest.mark.parametrize("q", [1.0, 2.0])
def test_bpf_unity_zero_phase_at_carrier_and_blocks_dc(q):
    k = np.arange(4000)
    amp = 2000.0  # Q10 A, about 2 A
    x = np.floor(amp * np.sin(2 * np.pi * 1200e-4 * k) + 0.5) + 3000  # carrier + DC offset
    y = _run_bpf(q, x)[2000:]
    kk = k[2000:]
    i_part = 2 * np.mean(y * np.sin(2 * np.pi * 0.12 * kk))
    q_part = 2 * np.mean(y * np.cos(2 * np.pi * 0.12 * kk))
    assert abs(i_part / amp - 1) < 0.01  # unity gain
    assert abs(math.atan2(q_part, i_part)) < math.radians(1.0)  # zero phase
    assert abs(np.mean(y)) < 2.0  # DC offset removed


def test_bpf_matches_float_biquad():
    rng = np.random.default_rng(1)
    x = rng.integers(-5000, 5000, 500)
    y = _run_bpf(2.0, x)
    b0, a1, a2 = (v / 2**28 for v in bpf.coefficients(1200.0, 2.0, 1e-4))
    yf = np.zeros(len(x))
    for k in range(len(x)):
        x2 = x[k - 2] if k >= 2 else 0
        y1 = yf[k - 1] if k >= 1 else 0
        y2 = yf[k - 2] if k >= 2 else 0
        yf[k] = b0 * (x[k] - x2) - a1 * y1 - a2 * y2
    assert np.max(np.abs(y - yf)) <= 1.0


def test_carrier_accumulator_exact_and_frequency_error_tiny():
    cfg = np.zeros(1, dtype=carrier.carrier_cfg_t)[0]
    cfg["inc"] = carrier.increment(1200.0, 1e-4)
    s = np.zeros(1, dtype=carrier.carrier_state_t)[0]
    assert carrier.init(s, cfg) == status.OK
    for _ in range(12345):
        carrier.step(s, cfg)
    assert int(s["phase"]) == (12345 * int(cfg["inc"])) % (1 << 32)
    assert abs(carrier.frequency_error_hz(1200.0, 1e-4)) < 1e-5
    cfg["inc"] = 1 << 31  # Nyquist
    assert carrier.init(s, cfg) == status.ERR_CARRIER


@settings(max_examples=200, deadline=None)
@given(st.integers(-60000, 60000), st.integers(-60000, 60000), U32)
def test_park_inverse_park_round_trip(al, be, angle):
    d, q = transforms.park(al, be, angle)
    al2, be2 = transforms.inv_park(d, q, angle)
    tol = 3 + 1e-4 * math.hypot(al, be)  # table error 2 LSB of Q15 on both terms
    assert abs(al2 - al) <= tol and abs(be2 - be) <= tol
    assert abs(math.hypot(d, q) - math.hypot(al, be)) <= tol


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 2 * math.pi), st.floats(0, 50000))
def test_clarke_of_balanced_three_phase(phi, amp):
    a, b, c = (math.floor(amp * math.cos(phi - k * 2 * math.pi / 3) + 0.5) for k in range(3))
    al, be = transforms.clarke(a, b, c)
    tol = 2 + 5e-5 * amp  # input rounding, output rounding, Q15 constants (3e-5 relative)
    assert abs(al - amp * math.cos(phi)) <= tol and abs(be - amp * math.sin(phi)) <= tol


def _svpwm_cfg(v_dc=48.0):
    c = np.zeros(1, dtype=svpwm.svpwm_cfg_t)[0]
    c["v_dc"] = int(v_dc * 2**Q_V)
    c["k_duty"] = math.floor(2**21 / v_dc + 0.5)
    return c


def _applied_alpha_beta(duty, v_dc=48.0):
    """Independent float model of the inverter: pole voltages minus common mode, Clarke."""
    v = np.asarray(duty, dtype=float) / DUTY_ONE * v_dc
    v -= v.mean()
    return (2 * v[0] - v[1] - v[2]) / 3, (v[1] - v[2]) / math.sqrt(3)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 2 * math.pi), st.floats(0, 1.5))
def test_svpwm_reproduces_voltage_inside_and_clips_to_hexagon(phi, m):
    v_dc = 48.0
    mag = m * v_dc / math.sqrt(3)  # 1.0 = the inscribed circle of the hexagon
    va, vb = mag * math.cos(phi), mag * math.sin(phi)
    duty = np.zeros(3, dtype=np.uint16)
    svpwm.step(_svpwm_cfg(v_dc), int(va * 1024), int(vb * 1024), duty)
    assert np.all(duty <= DUTY_ONE)
    al, be = _applied_alpha_beta(duty, v_dc)
    if m <= 1.0:
        assert math.hypot(al - va, be - vb) < 0.01
    else:
        # outside the circle: same direction, never more than asked, span of duties is full
        # when outside the hexagon
        assert abs(math.remainder(math.atan2(be, al) - phi, 2 * math.pi)) < 0.01 or mag < 0.01
        assert math.hypot(al, be) <= mag + 0.01
        # the hexagon's vertex radius is 2/3 V_dc
        assert math.hypot(al, be) <= 2 * v_dc / 3 + 0.01


def test_demod_output_independent_of_vh():
    """The same angle error seen at two carrier amplitudes gives the same normalized error."""
    pars = SimPars()
    cfg = build_cfg(CtrlPars(), pars)[0]
    h = abs(carrier_transfer(pars))
    err = 0.2  # rad
    results = []
    for v_h in (1.0, 3.0):
        s = np.zeros(1, dtype=demod.demod_state_t)[0]
        assert demod.init(s, cfg["demod"]) == status.OK
        demod.set_vh(s, cfg["demod"], int(v_h * 1024))
        amp = v_h * h * 0.5 * math.sin(2 * err) * 1024  # Q10 A
        ph = 0
        inc = carrier.increment(1200.0, 1e-4)
        off = int(cfg["demod"]["phase_off"])
        es = []
        for _ in range(3000):
            x = amp * math.sin(2 * math.pi * (ph + off) / 2**32)
            es.append(demod.step(s, cfg["demod"], math.floor(x + 0.5), ph))
            ph = (ph + inc) % (1 << 32)
        results.append(np.mean(es[1000:]) / 2**15)
    target = 0.5 * math.sin(2 * err)
    assert all(abs(r / target - 1) < 0.03 for r in results)


def test_observer_tracks_constant_speed_and_load():
    """Closed loop of the observer alone with an exact angle error: the estimate converges to
    a rotor turning at constant speed (no steady error of a type-2 loop)."""
    cfg = build_cfg(CtrlPars(), SimPars())[0]["obs"]
    s = np.zeros(1, dtype=observer.observer_state_t)[0]
    assert observer.init(s, cfg) == status.OK
    w_true = 200.0  # rad/s electrical
    T_s = 1e-4
    theta = 0.3
    for _ in range(5000):
        th_hat = int(s["theta"]) * 2 * math.pi / 2**32
        e = 0.5 * math.sin(2 * (theta - th_hat))
        observer.step(s, cfg, math.floor(e * 2**15 + 0.5), 0)
        theta += w_true * T_s
    th_hat = int(s["theta"]) * 2 * math.pi / 2**32
    assert abs(math.remainder(theta - th_hat, 2 * math.pi)) < math.radians(0.2)
    w_hat = int(s["w"]) * 2 * math.pi / (2**32 * T_s)
    assert abs(w_hat - w_true) < 0.5


def test_vh_law_clips_and_policies():
    pars = SimPars()
    for name in ("fixed", "heuristic", "vesc", "external"):
        cfg = build_cfg(CtrlPars(policy=name), pars)[0]["vh"]
        s = np.zeros(1, dtype=vh_law.vh_state_t)[0]
        assert vh_law.init(s, cfg) == status.OK
        for dvh in (10**6, -(10**6)):
            v = vh_law.step(s, cfg, dvh, 0)
            assert cfg["vh_min"] <= v <= cfg["vh_max"]
    cfg = build_cfg(CtrlPars(policy="vesc"), pars)[0]["vh"]
    s = np.zeros(1, dtype=vh_law.vh_state_t)[0]
    vh_law.init(s, cfg)
    targets = []
    for i_q in (0, 20, 40, 55.6, 80):
        targets.append(vh_law.target_dvh(s, cfg, int(i_q * 1024), 0, 0) + int(s["vh"]))
    assert targets == sorted(targets)  # monotonic in |i_q|
    assert abs(targets[0] / 1024 - 1.5) < 0.01 and abs(targets[-1] / 1024 - 3.0) < 0.01


def test_target_command_approaches_its_target_at_the_slew_rate():
    """Mode target: V_h moves toward centre + command by at most vh_slew per slow task and
    then stays; the mode needs a positive slew."""
    cp = CtrlPars(policy="external", vh_command="target", vh_slew=0.25)
    cfg = build_cfg(cp, SimPars())[0]["vh"]
    s = np.zeros(1, dtype=vh_law.vh_state_t)[0]
    assert vh_law.init(s, cfg) == status.OK and cfg["cmd_center"] == round(2.25 * 1024)
    cmd = round(-1.25 * 1024)  # target 1.0 V
    seen = [int(s["vh"])]
    for _ in range(8):
        seen.append(int(vh_law.step(s, cfg, vh_law.target_dvh(s, cfg, 0, 0, cmd), 0)))
    steps = -np.diff(seen)
    assert np.all(steps <= round(0.25 * 1024)) and seen[-1] == round(1.0 * 1024)
    assert seen[4] == seen[-1]  # 2 V -> 1 V in four slow tasks, then it holds
    cfg["cmd_slew"] = 0
    assert vh_law.init(s, cfg) == status.ERR_VH


def test_ctrl_init_status_names_the_bad_block():
    pars = SimPars()
    cfgs = build_cfg(CtrlPars(), pars, 1)
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    assert ctrl.init(s[0], cfgs[0], mlp.EMPTY) == 0
    bad = cfgs.copy()
    bad[0]["demod"]["lpf_shift"] = 0
    assert ctrl.init(s[0], bad[0], mlp.EMPTY) == 4
    bad = cfgs.copy()
    bad[0]["n_slow"] = 0
    assert ctrl.init(s[0], bad[0], mlp.EMPTY) == 7
    bad = cfgs.copy()
    bad[0]["vh"]["policy"] = 9
    assert ctrl.init(s[0], bad[0], mlp.EMPTY) == 6


def test_record_layouts_are_c_aligned():
    """Every struct is naturally aligned (align=True): each field's offset is a multiple of
    its own alignment, the size a multiple of the largest — what a C compiler lays out."""
    for dt in (ctrl.ctrl_cfg_t, ctrl.ctrl_state_t, ctrl.ctrl_in_t, ctrl.ctrl_out_t):
        assert dt.isalignedstruct
        for name in dt.names:
            sub, off = dt.fields[name][:2]
            assert off % sub.alignment == 0, (dt, name)
        assert dt.itemsize % dt.alignment == 0


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**62 - 1))
def test_isqrt_is_floor_sqrt(x):
    r = qmath.isqrt(x)
    assert r == math.isqrt(x)


def test_isqrt_next_to_squares():
    """At and beside perfect squares, where the double sqrt is closest to rounding across an
    integer: k², k² − 1 and k² + 2k (the largest x with floor(sqrt(x)) = k), up to 2^62."""
    ks = np.unique(np.concatenate([np.arange(1, 5000), 2**31 - np.arange(1, 5000)]))
    ks = np.concatenate([ks, np.random.default_rng(0).integers(1, 2**31 - 1, 20000)])
    for k in ks.tolist():
        for x, want in ((k * k, k), (k * k - 1, k - 1), (k * k + 2 * k, k)):
            if x < 2**62:
                assert qmath.isqrt(x) == want, x
