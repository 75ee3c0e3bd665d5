"""Every C block (firmware_c/src/fw_<block>.c) equals its Python twin (sim/fw_ref/<block>.py)
call by call on random inputs, including the paths a closed loop rarely takes (saturation,
over-modulation, clamped integrators, V_h clipping)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.fw_ref import (
    bpf,
    carrier,
    cordic,
    ctrl,
    demod,
    emf,
    handover,
    lockloss,
    mlp,
    observer,
    pi,
    sqdemod,
    startup,
    status,
    svpwm,
    transforms,
    vh_law,
)
from pirlhfi.sim.params import SimPars
from pirlhfi.verify.c_controller import build_ctrl
from pirlhfi.verify.lockstep import first_difference

N = 3000
CFG = build_cfg(CtrlPars(policy="heuristic"), SimPars(), 1)


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _pair(mod, dtype, cname):
    """A golden record and a C pointer to a second, equal record (and that record)."""
    g = np.zeros(1, dtype=dtype)
    c = np.zeros(1, dtype=dtype)
    return g, c, mod.ffi.from_buffer(f"{cname} *", c, True)


def _cfg(mod, rec, cname):
    arr = np.array([rec], dtype=rec.dtype)
    return arr, mod.ffi.from_buffer(f"{cname} *", arr)


def _same(g, c):
    assert first_difference(g[0], c[0], "state") is None


def test_pi(mod):
    rng = np.random.default_rng(0)
    for name in ("id_pi", "w_pi"):
        cfg, pc = _cfg(mod, CFG[0][name], "fw_pi_cfg_t")
        g, c, ps = _pair(mod, pi.pi_state_t, "fw_pi_state_t")
        assert mod.lib.fw_pi_init(ps, pc) == pi.init(g[0], cfg[0])
        for _ in range(N):
            err = int(rng.integers(-(1 << 34), 1 << 34)) >> int(rng.integers(0, 30))
            lo = int(rng.integers(-(1 << 20), 0))
            hi = lo + int(rng.integers(0, 1 << 21))
            assert mod.lib.fw_pi_step_lim(ps, pc, err, lo, hi) == pi.step_lim(
                g[0], cfg[0], err, lo, hi
            )
            _same(g, c)


def test_bpf_and_carrier(mod):
    rng = np.random.default_rng(1)
    cfg, pc = _cfg(mod, CFG[0]["bpf_h"], "fw_bpf_cfg_t")
    g, c, ps = _pair(mod, bpf.bpf_state_t, "fw_bpf_state_t")
    assert mod.lib.fw_bpf_init(ps, pc) == bpf.init(g[0], cfg[0]) == status.OK
    for _ in range(N):
        x = int(rng.integers(-(1 << 22), 1 << 22))
        assert mod.lib.fw_bpf_step(ps, pc, x) == bpf.step(g[0], cfg[0], x)
        _same(g, c)
    ccfg, pcc = _cfg(mod, CFG[0]["carrier"], "fw_carrier_cfg_t")
    g, c, ps = _pair(mod, carrier.carrier_state_t, "fw_carrier_state_t")
    assert mod.lib.fw_carrier_init(ps, pcc) == carrier.init(g[0], ccfg[0])
    for _ in range(N):
        assert mod.lib.fw_carrier_step(ps, pcc) == carrier.step(g[0], ccfg[0])
    _same(g, c)


def test_demod_and_observer(mod):
    rng = np.random.default_rng(2)
    cfg, pc = _cfg(mod, CFG[0]["demod"], "fw_demod_cfg_t")
    g, c, ps = _pair(mod, demod.demod_state_t, "fw_demod_state_t")
    assert mod.lib.fw_demod_init(ps, pc) == demod.init(g[0], cfg[0])
    ocfg, poc = _cfg(mod, CFG[0]["obs"], "fw_observer_cfg_t")
    go, co, pso = _pair(mod, observer.observer_state_t, "fw_observer_state_t")
    assert mod.lib.fw_observer_init(pso, poc) == observer.init(go[0], ocfg[0])
    for k in range(N):
        if k % 10 == 0:
            vh = int(rng.integers(-5, 5000))
            mod.lib.fw_demod_set_vh(ps, pc, vh)
            demod.set_vh(g[0], cfg[0], vh)
        x, ph = int(rng.integers(-(1 << 22), 1 << 22)), int(rng.integers(0, 1 << 32))
        e = mod.lib.fw_demod_step(ps, pc, x, ph)
        assert e == demod.step(g[0], cfg[0], x, ph)
        _same(g, c)
        te = int(rng.integers(-(1 << 16), 1 << 16))
        mod.lib.fw_observer_step(pso, poc, e, te)
        observer.step(go[0], ocfg[0], e, te)
        _same(go, co)


def test_transforms_and_svpwm_with_overmodulation(mod):
    rng = np.random.default_rng(3)
    ffi = mod.ffi
    a, b = ffi.new("int32_t *"), ffi.new("int32_t *")
    cfg, pc = _cfg(mod, CFG[0]["svpwm"], "fw_svpwm_cfg_t")
    duty = ffi.new("uint16_t[3]")
    want = np.zeros(3, dtype=np.uint16)
    v_dc = int(cfg[0]["v_dc"])
    scaled = 0
    for _ in range(N):
        x, y, z = (int(v) for v in rng.integers(-(1 << 24), 1 << 24, 3))
        ang = int(rng.integers(0, 1 << 32))
        mod.lib.fw_transforms_clarke(x, y, z, a, b)
        assert (a[0], b[0]) == transforms.clarke(x, y, z)
        mod.lib.fw_transforms_park(x, y, ang, a, b)
        assert (a[0], b[0]) == transforms.park(x, y, ang)
        mod.lib.fw_transforms_inv_park(x, y, ang, a, b)
        assert (a[0], b[0]) == transforms.inv_park(x, y, ang)
        v_al, v_be = (x >> 6, y >> 6) if z > 0 else (x >> 9, y >> 9)  # inside and outside
        mod.lib.fw_svpwm_step(pc, v_al, v_be, duty)
        svpwm.step(cfg[0], v_al, v_be, want)
        assert list(duty) == want.tolist()
        scaled += int(np.hypot(v_al, v_be) > v_dc)
    assert scaled > N // 4  # the over-modulation (scale-back) path ran often


def test_svpwm_int32_path_edges(mod):
    """fw_svpwm_step's int32 path (|v_alpha|, |v_beta| <= 2^28) and its int64 path agree with
    the golden svpwm.step at and around the edge of the proven range, with and without the
    hexagon scale-back (V_dc of the cfg and a raised one)."""
    cfg, pc = _cfg(mod, CFG[0]["svpwm"], "fw_svpwm_cfg_t")
    big = cfg.copy()
    big["v_dc"], big["k_duty"] = (1 << 30) - 1, 1
    _, pbig = _cfg(mod, big[0], "fw_svpwm_cfg_t")
    duty = mod.ffi.new("uint16_t[3]")
    want = np.zeros(3, dtype=np.uint16)
    edge = 1 << 28
    vals = [0, 1, -1, 4097, -4097]
    vals += [s * (edge + d) for s in (1, -1) for d in (-1, 0, 1)]
    vals += [(1 << 31) - 1, -(1 << 31)]
    for (v_al, v_be), (c, p) in itertools.product(
        itertools.product(vals, repeat=2), ((cfg, pc), (big, pbig))
    ):
        mod.lib.fw_svpwm_step(p, v_al, v_be, duty)
        svpwm.step(c[0], v_al, v_be, want)
        assert list(duty) == want.tolist(), (v_al, v_be, int(c[0]["v_dc"]))


@pytest.mark.parametrize("cmd_mode", (vh_law.CMD_DELTA, vh_law.CMD_TARGET, vh_law.CMD_SCHEDULE))
def test_vh_law_every_policy(mod, cmd_mode):
    rng = np.random.default_rng(4)
    for policy in range(5):
        rec = CFG[0]["vh"].copy()
        rec["policy"] = policy
        rec["actor_shift"] = 2
        rec["cmd_mode"], rec["cmd_slew"] = cmd_mode, 300
        cfg, pc = _cfg(mod, rec, "fw_vh_cfg_t")
        g, c, ps = _pair(mod, vh_law.vh_state_t, "fw_vh_state_t")
        assert mod.lib.fw_vh_law_init(ps, pc) == vh_law.init(g[0], cfg[0]) == status.OK
        for _ in range(N // 5):
            iq, w = (int(v) for v in rng.integers(-(1 << 20), 1 << 20, 2))
            ext = int(rng.integers(-3000, 3000))
            d = mod.lib.fw_vh_law_target_dvh(ps, pc, iq, w, ext)
            assert d == vh_law.target_dvh(g[0], cfg[0], iq, w, ext)
            y = int(rng.integers(-(1 << 14), 1 << 14))
            assert mod.lib.fw_vh_law_actor_cmd(pc, y) == vh_law.actor_cmd(cfg[0], y)
            cmd = int(rng.integers(-3000, 3000))
            assert mod.lib.fw_vh_law_command_dvh(ps, pc, cmd, iq, w) == vh_law.command_dvh(
                g[0], cfg[0], cmd, iq, w
            )
            assert mod.lib.fw_vh_law_schedule_target(pc, iq, w) == vh_law.schedule_target(
                cfg[0], iq, w
            )
            assert mod.lib.fw_vh_law_step(ps, pc, d, iq) == vh_law.step(g[0], cfg[0], d, iq)
            _same(g, c)


def test_torque_estimate_and_observation(mod):
    rng = np.random.default_rng(5)
    pc = mod.ffi.from_buffer("fw_ctrl_cfg_t *", CFG)
    s = np.zeros(1, dtype=ctrl.ctrl_state_t)
    ps = mod.ffi.from_buffer("fw_ctrl_state_t *", s)
    got = mod.ffi.new("int16_t[6]")
    want = np.zeros(6, dtype=np.int16)
    for _ in range(N):
        i_d, i_q = (int(v) for v in rng.integers(-(1 << 22), 1 << 22, 2))
        assert mod.lib.fw_ctrl_torque_estimate(pc, i_d, i_q) == ctrl.torque_estimate(
            CFG[0], i_d, i_q
        )
        for f in ("acc_id", "acc_iq", "acc_w", "acc_te"):
            s[0][f] = int(rng.integers(-(1 << 30), 1 << 30))
        s[0]["obs"]["tl"] = int(rng.integers(-(1 << 20), 1 << 20))
        s[0]["vh"]["vh"] = int(rng.integers(1, 16000))
        mod.lib.fw_ctrl_form_obs(ps, pc, got)
        ctrl.form_obs(s[0], CFG[0], want)
        assert list(got) == want.tolist()


# ---- init statuses: every block's C init and Python init agree on valid and invalid cfgs ------

_ONE = 1 << bpf.Q_COEF
# (ctrl_cfg_t field, Python block, C block name, C cfg type, invalid variants of that cfg)
INIT_CASES = [
    (
        "id_pi",
        pi,
        "pi",
        "fw_pi_cfg_t",
        [{"kp_shift": -1}, {"kp_shift": 32}, {"ki_shift": -1}, {"ki_shift": 32}],
    ),
    ("w_pi", pi, "pi", "fw_pi_cfg_t", [{"out_min": 1, "out_max": 0}]),
    ("bpf", bpf, "bpf", "fw_bpf_cfg_t", [{"a2": _ONE}, {"a2": -_ONE}, {"a1": _ONE, "a2": 0}]),
    ("bpf_h", bpf, "bpf", "fw_bpf_cfg_t", [{"a1": -_ONE - 5, "a2": -5}]),
    ("carrier", carrier, "carrier", "fw_carrier_cfg_t", [{"inc": 0}, {"inc": 1 << 31}]),
    (
        "demod",
        demod,
        "demod",
        "fw_demod_cfg_t",
        [{"lpf_shift": 0}, {"lpf_shift": 16}, {"k_norm": 0}],
    ),
    (
        "obs",
        observer,
        "observer",
        "fw_observer_cfg_t",
        [{"k_theta": -1}, {"k_w": -1}, {"k_acc": -1}, {"k_tl": -1}, {"w_max": 0}, {"tl_max": 0}],
    ),
    (
        "vh",
        vh_law,
        "vh_law",
        "fw_vh_cfg_t",
        [
            {"policy": -1},
            {"policy": vh_law.ACTOR + 1},
            {"actor_shift": -1},
            {"actor_shift": vh_law.ACTOR_SHIFT_MAX + 1},
            {"vh_min": 0},
            {"vh_max": int(CFG[0]["vh"]["vh_min"]) - 1},
            {"k_i": -1},
            {"k_w": -1},
            {"floor_v0": -1},
            {"floor_vi": -1},
            {"floor_v0": int(CFG[0]["vh"]["vh_max"]), "floor_vi": 1},
        ],
    ),
]
INIT_CASES += [
    (
        "su",
        startup,
        "startup",
        "fw_startup_cfg_t",
        [{"v_pulse": 0}, {"n_on": 0}, {"n_gap": 0}, {"n_sweeps": 0}, {"delay": 2}, {"thr": -1}],
    ),
    (
        "emf",
        emf,
        "emf",
        "fw_emf_cfg_t",
        [
            {"psi_f": 0},
            {"k_ts": 0},
            {"k_g": (1 << 24) + 1},
            {"x_max": 1},
            {"w_max": 0},
            {"k_gw": -1},
        ],
    ),
    (
        "lock",
        lockloss,
        "lockloss",
        "fw_lockloss_cfg_t",
        [{"enabled": 2}, {"tl_trip": 0}, {"n_trip": 0}, {"emf_trip": 0}, {"v_pol": 0}],
    ),
]
_STATE = {pi: "pi_state_t", bpf: "bpf_state_t", carrier: "carrier_state_t"}
_STATE |= {demod: "demod_state_t", observer: "observer_state_t", vh_law: "vh_state_t"}
_STATE |= {startup: "startup_state_t", emf: "emf_state_t", lockloss: "lockloss_state_t"}
_CODE = {pi: "ERR_PI", bpf: "ERR_BPF", carrier: "ERR_CARRIER", demod: "ERR_DEMOD"}
_CODE |= {observer: "ERR_OBSERVER", vh_law: "ERR_VH", startup: "ERR_STARTUP", emf: "ERR_EMF"}
_CODE |= {lockloss: "ERR_LOCK"}


def _variant(rec, changes: dict):
    """A copy of the cfg record with the given fields replaced."""
    out = rec.copy()
    for k, v in changes.items():
        out[k] = v
    return out


@pytest.mark.parametrize("case", INIT_CASES, ids=[c[0] for c in INIT_CASES])
def test_block_init_status_is_the_same_in_c_and_python(mod, case):
    """Valid cfg and every invalid variant: the C init returns what the Python init returns
    (FW_OK or the block's own code, never another block's) and leaves the same state."""
    field, block, cname, ctype, bad = case
    c_init = getattr(mod.lib, f"fw_{cname}_init")
    st_name = _STATE[block]
    codes = []
    for changes in [{}, *bad]:
        cfg, pc = _cfg(mod, _variant(CFG[0][field], changes), ctype)
        g, c, ps = _pair(mod, getattr(block, st_name), f"fw_{st_name}")
        g.view(np.uint8)[:] = 0xA5  # init must overwrite every field it owns on both sides
        c.view(np.uint8)[:] = 0xA5
        st_c, st_py = c_init(ps, pc), block.init(g[0], cfg[0])
        assert st_c == st_py, (field, changes)
        _same(g, c)
        codes.append(int(st_c))
    assert codes[0] == status.OK  # the controller's own cfg is valid
    own = getattr(status, _CODE[block])
    assert set(codes[1:]) == {own} == {getattr(mod.lib, f"FW_{_CODE[block]}")}


def test_ctrl_init_reports_the_first_invalid_part_in_c_and_python(mod):
    """fw_ctrl_init and ctrl.init on cfgs broken in one or two parts: the same status and the
    same state after init; with two broken parts it is the lower code of the two (the first
    invalid part in code order)."""
    broken = [(field, changes) for field, _, _, _, bad in INIT_CASES for changes in bad[:1]]
    broken.append(("n_slow", 0))
    pairs = [(a,) for a in broken] + list(itertools.combinations(broken, 2))
    alone = {}
    for combo in pairs:
        cfg = CFG.copy()
        for field, changes in combo:
            if isinstance(changes, dict):
                cfg[field][0] = _variant(cfg[0][field], changes)
            else:
                cfg[field][0] = changes
        sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
        sc = np.zeros(1, dtype=ctrl.ctrl_state_t)
        pc = mod.ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
        st_c = mod.lib.fw_ctrl_init(
            mod.ffi.from_buffer("fw_ctrl_state_t *", sc, True), pc, mod.ffi.NULL
        )
        st_py = ctrl.init(sg[0], cfg[0], mlp.EMPTY)
        assert st_c == st_py, combo
        assert st_c != status.OK, combo
        _same(sg, sc)
        if len(combo) == 1:
            alone[combo[0][0]] = int(st_c)
        else:
            assert st_c == min(alone[field] for field, _ in combo), combo
    new = {status.ERR_STARTUP, status.ERR_EMF, status.ERR_LOCK}
    assert set(alone.values()) == set(range(status.ERR_PI, status.ERR_CTRL + 1)) | new


def test_handover_init_and_weight(mod):
    """The handover weight on random speeds, currents and old weights (ramp, play, slew, the
    band's rise with the current), and its
    init status on valid and invalid cfgs."""
    rng = np.random.default_rng(6)
    cfg, pc = _cfg(mod, CFG[0]["ho"], "fw_handover_cfg_t")
    assert mod.lib.fw_handover_init(pc) == handover.init(cfg[0]) == status.OK
    for bad in (
        {"w_lo": 0},
        {"k_ramp": 0},
        {"w_hyst": -1},
        {"slew": 0},
        {"enabled": 2},
        {"k_iw": -1},
    ):
        b, pb = _cfg(mod, _variant(CFG[0]["ho"], bad), "fw_handover_cfg_t")
        assert mod.lib.fw_handover_init(pb) == handover.init(b[0]) == status.ERR_HANDOVER
    lo = int(cfg[0]["w_lo"])
    for _ in range(N):
        w_old = int(rng.integers(0, handover.ONE + 1))
        w = int(rng.integers(-4 * lo, 4 * lo))
        i_q = int(rng.integers(-(1 << 17), 1 << 17))
        got = mod.lib.fw_handover_weight(pc, w_old, w, i_q)
        assert got == handover.weight(cfg[0], w_old, w, i_q)


def test_cordic_startup_emf_lockloss(mod):
    """CORDIC on random vectors; the start-up sequence, the EMF observer and the lock-loss
    detector on random inputs (currents, voltages, pins; signals around every threshold):
    the same returns and the same state after every call."""
    rng = np.random.default_rng(7)
    for _ in range(N):
        x, y = (int(v) >> int(rng.integers(0, 40)) for v in rng.integers(-(1 << 40), 1 << 40, 2))
        assert mod.lib.fw_cordic_atan2(y, x) == cordic.atan2(y, x)
    scfg, psc = _cfg(mod, CFG[0]["su"], "fw_startup_cfg_t")
    g, c, ps = _pair(mod, startup.startup_state_t, "fw_startup_state_t")
    assert mod.lib.fw_startup_init(ps, psc) == startup.init(g[0], scfg[0]) == status.OK
    for k in range(N):
        if k % 300 == 0:
            prior = int(rng.integers(0, 1 << 32))
            mod.lib.fw_startup_start(ps, prior)
            startup.start(g[0], prior)
        i_al, i_be = (int(v) for v in rng.integers(-(1 << 16), 1 << 16, 2))
        assert mod.lib.fw_startup_step(ps, psc, i_al, i_be) == startup.step(
            g[0], scfg[0], i_al, i_be
        )
        _same(g, c)
    ecfg, pec = _cfg(mod, CFG[0]["emf"], "fw_emf_cfg_t")
    g, c, ps = _pair(mod, emf.emf_state_t, "fw_emf_state_t")
    assert mod.lib.fw_emf_init(ps, pec) == emf.init(g[0], ecfg[0]) == status.OK
    psis = set()
    for k in range(N):
        i_al, i_be, v_al, v_be = (int(v) for v in rng.integers(-(1 << 16), 1 << 16, 4))
        if k % 2:  # light currents, where psi adapts (|i| < i_psi)
            i_al, i_be = i_al >> 3, i_be >> 3
        free = int(rng.integers(0, 2))
        if k % 97 == 0:
            th, w = int(rng.integers(0, 1 << 32)), int(rng.integers(-(1 << 24), 1 << 24))
            mod.lib.fw_emf_pin(ps, i_al, i_be, th, w)
            emf.pin(g[0], i_al, i_be, th, w)
        v_dt = int(rng.integers(0, 2 * int(ecfg[0]["v_dt"]) + 1))  # a link of 0..2 x nominal
        mod.lib.fw_emf_step(ps, pec, i_al, i_be, v_dt, free)
        emf.step(g[0], ecfg[0], i_al, i_be, v_dt, free)
        mod.lib.fw_emf_command(ps, v_al >> 1, v_be >> 1)
        emf.command(g[0], v_al >> 1, v_be >> 1)
        _same(g, c)
        psis.add(int(g[0]["psi"]))
    assert len(psis) > 10  # the adaptation ran (and its clamps: psi_lo, psi_hi reached)
    lcfg, plc = _cfg(mod, CFG[0]["lock"], "fw_lockloss_cfg_t")
    g, c, ps = _pair(mod, lockloss.lockloss_state_t, "fw_lockloss_state_t")
    assert mod.lib.fw_lockloss_init(ps, plc) == lockloss.init(g[0], lcfg[0]) == status.OK
    trips = [int(lcfg[0][f]) for f in ("e_trip", "tl_trip", "w_slow", "emf_trip", "v_pol")]
    acts = set()
    for k in range(N):
        if k % 8 == 0:  # held for 8 slow tasks, so conditions last long enough to trip
            e_abs, tl, w, diff, v_emf = (int(rng.integers(-2 * t, 2 * t)) for t in trips)
            weight = int(rng.choice([0, 5000, 20000, handover.ONE]))
            e_q = int(rng.integers(-3 * trips[4], 3 * trips[4]))
            i_q = int(rng.integers(-60000, 60000))
            trusted = int(rng.integers(0, 2))
        args = (abs(e_abs), tl, w, diff, weight, e_q, v_emf, i_q, trusted)
        a = mod.lib.fw_lockloss_step(ps, plc, *args)
        assert a == lockloss.step(g[0], lcfg[0], *args)
        acts.add(a)
        _same(g, c)
    assert acts == {
        lockloss.NONE, lockloss.FLIP, lockloss.REACQUIRE, lockloss.RESEED, lockloss.PIN,
        lockloss.ROLLBACK,
    }  # fmt: skip


def test_sqdemod_and_injection_status(mod):
    """The square-wave demodulator on random currents and amplitudes (the same error and state
    every call), its init on bad cfgs, and fw_ctrl_init's status for an unknown injection."""
    rng = np.random.default_rng(8)
    cfg0 = build_cfg(CtrlPars(injection="square"), SimPars(), 1)
    cfg, pc = _cfg(mod, cfg0[0]["sq"], "fw_sqdemod_cfg_t")
    g, c, ps = _pair(mod, sqdemod.sqdemod_state_t, "fw_sqdemod_state_t")
    assert mod.lib.fw_sqdemod_init(ps, pc) == sqdemod.init(g[0], cfg[0]) == status.OK
    for k in range(N):
        if k % 10 == 0:
            vh = int(rng.integers(-5, 5000))
            mod.lib.fw_sqdemod_set_vh(ps, pc, vh)
            sqdemod.set_vh(g[0], cfg[0], vh)
        i_q = int(rng.integers(-(1 << 20), 1 << 20))
        assert mod.lib.fw_sqdemod_step(ps, pc, i_q) == sqdemod.step(g[0], cfg[0], i_q)
        _same(g, c)
    for bad in ({"k_norm": 0}, {"pol": 0}, {"lpf_shift": 0}, {"lpf_shift": 16}):
        b, pb = _cfg(mod, _variant(cfg0[0]["sq"], bad), "fw_sqdemod_cfg_t")
        g, c, ps = _pair(mod, sqdemod.sqdemod_state_t, "fw_sqdemod_state_t")
        assert mod.lib.fw_sqdemod_init(ps, pb) == sqdemod.init(g[0], b[0]) == status.ERR_SQDEMOD
    for inj, bad_sq, want in ((2, False, status.ERR_SQDEMOD), (1, True, status.ERR_SQDEMOD),
                              (0, True, status.OK)):  # fmt: skip
        cc = cfg0.copy()
        cc[0]["injection"] = inj
        if bad_sq:
            cc[0]["sq"]["k_norm"] = 0
        sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
        sc = np.zeros(1, dtype=ctrl.ctrl_state_t)
        st_c = mod.lib.fw_ctrl_init(mod.ffi.from_buffer("fw_ctrl_state_t *", sc, True),
                                    mod.ffi.from_buffer("fw_ctrl_cfg_t *", cc), mod.ffi.NULL)  # fmt: skip
        assert st_c == ctrl.init(sg[0], cc[0], mlp.EMPTY) == want


def _startup_b2_cases(mod, rng, field: str, hi: int):
    """N cases (k, cfg, its C pointer, re2, im2) for a start-up gain: the start-up cfg with
    field 0 every 50th case, else uniform in [1, hi); B_2's components (Q10 A) uniform in
    ±2^30 shifted right by 0..30."""
    scfg, _ = _cfg(mod, CFG[0]["su"], "fw_startup_cfg_t")
    for k in range(N):
        c = scfg.copy()
        c[0][field] = 0 if k % 50 == 0 else int(rng.integers(1, hi))
        pc = mod.ffi.from_buffer("fw_startup_cfg_t *", c)
        re2, im2 = (
            int(v) >> int(rng.integers(0, 31)) for v in rng.integers(-(1 << 30), 1 << 30, 2)
        )
        yield k, c, pc, re2, im2


def test_startup_lq_gain(mod):
    """fw_startup_lq_gain against its twin and against r = aq_ref 2^16 / (m0 - 2 floor(|B_2|))
    truncated, with the dead band (32 r / 33 above 33/32, 33 r / 32 below 32/33, else 1),
    clamped to [LQ_MIN, LQ_MAX], 1 when aq_ref is 0 or m0 - 2 |B_2| <= 0 (every branch seen)."""
    rng = np.random.default_rng(11)
    seen = set()
    for k, c, pc, re2, im2 in _startup_b2_cases(mod, rng, "aq_ref", 1 << 24):
        mag = math.isqrt(re2 * re2 + im2 * im2)
        m0 = 2 * mag + (int(rng.integers(-(1 << 10), 1 << 26)) >> int(rng.integers(0, 20)))
        ref = int(c[0]["aq_ref"])
        if k % 7 == 0 and ref > 0:  # a ratio near 1: the band and its edges
            m0 = 2 * mag + ref + int(rng.integers(-(ref // 20), ref // 20 + 1))
        got = mod.lib.fw_startup_lq_gain(pc, m0, mag)
        assert got == startup.lq_gain(c[0], m0, mag)
        aq = m0 - 2 * mag
        if ref == 0 or aq <= 0:
            want = 1 << 16
        else:
            r = (ref << 16) // aq  # the dead band [32/33, 33/32], moved towards 1 outside
            want = (
                r * 32 // 33
                if 32 * r > 33 << 16
                else r * 33 // 32
                if 33 * r < 32 << 16
                else 1 << 16
            )
            want = min(max(want, startup.LQ_MIN), startup.LQ_MAX)
        assert got == want
        seen.add("one" if got == 1 << 16 and (ref == 0 or aq <= 0) else "band" if got == 1 << 16
                 else "min" if got == startup.LQ_MIN else "max" if got == startup.LQ_MAX else
                 "in")  # fmt: skip
    assert seen == {"one", "band", "min", "max", "in"}


def test_startup_hfi_gain_and_the_scaled_demodulators(mod):
    """fw_startup_hfi_gain against its twin and against r = a2_ref 2^16 / floor(|B_2|) with
    the dead band (8 r / 9 above 9/8, 9 r / 8 below 8/9, else 1) and clamped (the 1, the band
    and the clamps included: a2_ref 0, B_2 0, tiny and huge |B_2|); both demodulators'
    set_vh with a random scale in the clamp range: the same gain as the twin, and within one
    LSB of (k_norm / V_h) scale / 2^16 with the quotient truncated."""
    rng = np.random.default_rng(9)
    seen = set()
    for k, c, pc, re2, im2 in _startup_b2_cases(mod, rng, "a2_ref", 1 << 20):
        if k % 97 == 0:
            re2 = im2 = 0
        mag = math.isqrt(re2 * re2 + im2 * im2)
        got = mod.lib.fw_startup_hfi_gain(pc, mag)
        assert got == startup.hfi_gain(c[0], mag)
        a2 = int(c[0]["a2_ref"])
        if a2 == 0 or mag == 0:
            r = want = 1 << 16
        else:  # the dead band [8/9, 9/8], the ratio moved towards 1 by its width outside
            r = (a2 << 16) // mag
            want = r * 8 // 9 if 8 * r > 9 << 16 else r * 9 // 8 if 9 * r < 8 << 16 else 1 << 16
        want = min(max(want, startup.GAIN_MIN), startup.GAIN_MAX)
        assert got == want
        seen.add("band" if got == 1 << 16 and r != 1 << 16 else "one" if got == 1 << 16 else
                 "min" if got == startup.GAIN_MIN else "max" if got == startup.GAIN_MAX else
                 "in")  # fmt: skip
    assert seen == {"one", "band", "min", "max", "in"}
    sq_cfg = build_cfg(CtrlPars(injection="square"), SimPars(), 1)[0]["sq"]
    for blk, rec, cname in ((demod, CFG[0]["demod"], "fw_demod"), (sqdemod, sq_cfg, "fw_sqdemod")):
        cfg, pc = _cfg(mod, rec, f"{cname}_cfg_t")
        dtype = blk.demod_state_t if blk is demod else blk.sqdemod_state_t
        g, c, ps = _pair(mod, dtype, f"{cname}_state_t")
        assert getattr(mod.lib, f"{cname}_init")(ps, pc) == blk.init(g[0], cfg[0]) == status.OK
        assert g[0]["scale"] == 1 << 16
        for _ in range(N // 10):
            scale = int(rng.integers(startup.GAIN_MIN, startup.GAIN_MAX + 1))
            vh = int(rng.integers(-5, 5000))
            g[0]["scale"] = c[0]["scale"] = scale
            getattr(mod.lib, f"{cname}_set_vh")(ps, pc, vh)
            blk.set_vh(g[0], cfg[0], vh)
            _same(g, c)
            q = int(cfg[0]["k_norm"]) // max(vh, 1)
            assert abs(int(g[0]["gain"]) - min(q * scale / 65536, 2**31 - 1)) <= 0.5
