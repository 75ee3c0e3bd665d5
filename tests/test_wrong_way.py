"""The WRONG_WAY trip (fault.py): the drive running against its reference in the back-EMF
region trips, where OVERSPEED (magnitudes) does not; the C supervisor equals the golden one;
no false trip on the range and start sets."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg, build_cfgs
from pirlhfi.sim.fw_ref import fault
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.sim.scenarios import Scenario
from pirlhfi.verify.c_controller import CController, build_ctrl
from pirlhfi.verify.lockstep import Lockstep

PARS = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
RPM = 60.0 / (2.0 * math.pi)
# 700 rpm with a 4 N·m load (below the safe state's drag peak, 4.7 N·m, so the safe state
# holds the rotor), the controller's R_s 25 % above the plant's
CASE = Scenario("700rpm_4Nm", "x", "ramp:0.1:0.6:0:700", "ramp:0.05:0.15:0:4")
R_FACTOR = 1.25
DURATION = 1.5


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _cfgs(cps: list[CtrlPars]) -> np.ndarray:
    """The controllers' cfgs from the nominal model with R_s x R_FACTOR (the plant keeps R_s)."""
    model = PARS.with_changes(motor=replace(PARS.motor, R_s=PARS.motor.R_s * R_FACTOR))
    return np.concatenate([build_cfgs(cp, model, 1) for cp in cps])


def test_supervisor_counts_the_wrong_side_only():
    """fault.step: ŵ beyond w_wrong against ω*'s sign trips WRONG_WAY on the n_over-th slow
    task, not before; the same ŵ with ω* of its own sign, ω* = 0 (OVERSPEED's case), or |ŵ|
    at w_wrong never counts as WRONG_WAY."""
    c = build_cfg(CtrlPars(), PARS, 1)[0]["fault"]
    w = int(c["w_wrong"])
    n = int(c["n_over"])
    for w_hat, w_ref, trips in (
        (-w - 1, w, True),
        (w + 1, -w, True),
        (-w, w, False),
        (-w - 1, -w, False),
        (-w - 1, 0, False),
    ):
        s = np.zeros(1, dtype=fault.fault_state_t)
        fault.init(s[0], c)
        codes = [int(fault.step(s[0], c, w_hat, w_ref, 0, 0, 0, 0)) for _ in range(n + 5)]
        if trips:
            first = next(k for k, x in enumerate(codes) if x != fault.NONE)
            assert first == n - 1 and codes[first] == fault.WRONG_WAY, (w_hat, w_ref, codes)
        else:
            assert fault.WRONG_WAY not in codes and s[0]["n_wrong"] == 0, (w_hat, w_ref)


def test_the_count_holds_on_the_wrong_side_and_restarts_on_the_reference_side():
    """fault.step with ŵ wandering about −w_wrong (ω* > 0): beyond, within, beyond, ... on the
    wrong side of zero trips WRONG_WAY once n_over slow tasks beyond have accumulated (a count
    that restarted at w_wrong never would: no run beyond is n_over long); the same wandering
    with a visit to the reference's side of zero between the runs never trips."""
    c = build_cfg(CtrlPars(), PARS, 1)[0]["fault"]
    w, n = int(c["w_wrong"]), int(c["n_over"])
    run = n // 3  # each excursion beyond w_wrong shorter than n_over
    for back, trips in ((-w // 2, True), (w // 2, False)):
        s = np.zeros(1, dtype=fault.fault_state_t)
        fault.init(s[0], c)
        seq = ([-w - 10] * run + [back] * run) * 6
        codes = [int(fault.step(s[0], c, x, w, 0, 0, 0, 0)) for x in seq]
        assert (fault.WRONG_WAY in codes) == trips, (back, codes)
        if trips:  # the n_over-th slow task beyond: the fourth excursion's last
            first = codes.index(fault.WRONG_WAY)
            assert sum(1 for x in seq[: first + 1] if x < -w) == n


def test_c_supervisor_equals_golden(mod):
    """fw_fault_step returns the same code and leaves the same state on random inputs around
    the thresholds (every trip's condition taken often)."""
    rng = np.random.default_rng(11)
    cfg = build_cfg(CtrlPars(), PARS, 1)
    c = cfg[0]["fault"].copy()
    c["n_over"] = 3
    c["n_dis"] = 3
    cc = np.array([c])
    pc = mod.ffi.from_buffer("fw_fault_cfg_t *", cc)
    s = np.zeros(1, dtype=fault.fault_state_t)
    g = s.copy()
    ps = mod.ffi.from_buffer("fw_fault_state_t *", s)
    fault.init(g[0], cc[0])
    mod.lib.fw_fault_init(ps, pc)
    w = int(c["w_wrong"])
    for _ in range(5000):
        w_hat = int(rng.integers(-3 * w, 3 * w))
        w_ref = int(rng.integers(-2 * w, 2 * w)) * int(rng.integers(0, 2))
        ev = int(rng.integers(0, 3))
        e_h, e_e = (int(x) for x in rng.integers(-20000, 20000, 2))
        b = int(rng.integers(0, 1 << 15))
        got = mod.lib.fw_fault_step(ps, pc, w_hat, w_ref, ev, e_h, e_e, b)
        assert got == fault.step(g[0], cc[0], w_hat, w_ref, ev, e_h, e_e, b)
        assert s.tobytes() == g.tobytes()
        if got != fault.NONE:
            fault.init(g[0], cc[0])
            mod.lib.fw_fault_init(ps, pc)


def test_wrong_way_in_the_emf_region_trips_and_does_not_run_away():
    """R_s model +25 %, 700 rpm, 4 N·m, the handover band of the speed alone (emf_r_err 0; the
    default keeps this load in HFI): without WRONG_WAY (w_wrong out of reach) the drive
    turns backwards below -400 rpm to the end with no trip; with it, WRONG_WAY trips within
    0.2 s of ŵ first passing -w_wrong, and the safe state holds |ω| below 1,500 rpm."""
    emf = CtrlPars(emf_r_err=0.0)  # the band of the speed alone: the EMF observer under load
    cfgs = _cfgs([emf, emf])
    cfgs[0]["fault"]["w_wrong"] = np.iinfo(np.int32).max  # the supervisor as before the fix
    run = ScenarioRun(PARS, loop.GoldenController(cfgs), [CASE, CASE], DURATION, 0)
    tr = run.drive()
    w_m = tr["w_m"] * RPM
    f = tr["fault"]
    assert f[:, 0].max() == 0
    assert w_m[-1000:, 0].max() < -400.0, w_m[-1000:, 0].max()
    assert f[-1, 1] == fault.WRONG_WAY
    w_hat = tr["w_e_hat"][:, 1]
    lsb = 2.0 * math.pi / 2.0**32 / PARS.timing.T_s  # rad/s (electrical) per BAPT
    passed = np.flatnonzero(w_hat < -cfgs[1]["fault"]["w_wrong"] * lsb)
    tripped = np.flatnonzero(f[:, 1] != 0)
    assert passed.size and tripped.size
    assert (tripped[0] - passed[0]) * PARS.timing.T_s < 0.2
    assert np.abs(w_m[:, 1]).max() < 1500.0


def test_wrong_way_trip_in_lockstep(mod):
    """The same case in C, every tick equal to the golden model through the trip."""
    cfgs = _cfgs([CtrlPars(emf_r_err=0.0)])
    c = Lockstep(CController(mod, cfgs), loop.GoldenController(cfgs))
    run = ScenarioRun(PARS, c, [CASE], 0.6, 0)
    tr = run.drive()
    assert c.mismatch is None, str(c.mismatch)
    assert tr["fault"][-1, 0] == fault.WRONG_WAY


def test_no_false_trip_on_the_range_and_start_sets():
    """The drive setup on Table 1 with d-axis saturation: no trip in any start or range run."""
    cp = CtrlPars()
    for sset in (scenarios.start(PARS, cp), scenarios.speed_range(PARS, cp)):
        sc = sset.scenarios
        run = ScenarioRun(PARS, loop.golden(PARS, cp, len(sc)), sc, sset.duration, 0)
        tr = run.drive()
        tripped = tr["fault"].max(axis=0)
        assert tripped.max() == 0, [s.name for s, x in zip(sc, tripped, strict=True) if x]
