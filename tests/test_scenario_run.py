"""The one scenario runner (sim/scenario_run.py): start angle, profiles and estimate upset as the
scenario says, and the same inputs for every client (SIL's C controller, PIL's recording)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pirlhfi.commands.sil import scenario_setup
from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenario_run import ScenarioRun, upset_tick
from pirlhfi.sim.scenarios import Scenario

PARS = SimPars()


def test_start_angle_profiles_and_plant_factors_are_the_scenarios():
    scs = [
        Scenario("a", "custom", "ramp:0:0.01:0:100", "2", theta0_deg=90.0),
        Scenario("b", "custom", "50", "0", theta0_deg=300.0, R_s_factor=1.3),
    ]
    run = ScenarioRun(PARS, loop.golden(PARS, CtrlPars(), 2), scs, 0.02, seed=1)
    tr = run.advance(run.n_ticks)
    np.testing.assert_allclose(tr["theta_e"][0], np.radians([90.0, 300.0]), atol=1e-12)
    np.testing.assert_array_equal(tr["T_L"][:, 0], 2.0)
    np.testing.assert_array_equal(tr["T_L"][:, 1], 0.0)
    assert run.runner.plant.R_s[1] == pytest.approx(1.3 * PARS.motor.R_s)
    t = np.arange(run.n_ticks) * PARS.timing.T_s
    np.testing.assert_allclose(run.w_ref[:, 0], np.minimum(t / 0.01, 1.0) * 100.0)
    with pytest.raises(ParameterError, match="leave the run"):
        run.advance(1)


def test_the_upset_turns_the_estimate_before_its_tick_and_nothing_else_differs():
    base = Scenario("u", "custom", "ramp:0:0.02:0:100", "0")
    upset = dataclasses.replace(base, upset_s=0.0123, upset_deg=90.0)
    k = upset_tick(PARS, upset)
    assert k == 120  # the 1 ms step nearest to 12.3 ms starts at tick 120
    runs = {}
    for name, sc in (("plain", base), ("upset", upset)):
        run = ScenarioRun(PARS, loop.golden(PARS, CtrlPars(), 1), [sc], 0.03)
        # blocks that straddle the upset tick: the runner must cut them there
        runs[name] = loop.concat([run.advance(37) for _ in range(8)] + [run.advance(4)])
    a, b = runs["plain"]["theta_e_hat"][:, 0], runs["upset"]["theta_e_hat"][:, 0]
    np.testing.assert_array_equal(a[:k], b[:k])
    jump = np.angle(np.exp(1j * (b[k] - a[k])))
    assert abs(jump - math.pi / 2) < 0.05  # turned by 90° e before tick k (then one tick on)


def test_pil_start_feeds_the_inputs_sil_start_runs(monkeypatch):
    """`pirlhfi pil --scenario start` and `pirlhfi sil --scenario start` take their scenarios
    from one set-up; the inputs PIL records from the golden loop are, tick for tick, the ones
    the C controller gets inside SIL (start angle and profiles included)."""
    from pirlhfi.verify import sil
    from pirlhfi.verify.c_controller import CController, build_ctrl
    from pirlhfi.verify.pil_isr import scenario_inputs

    cfg, sset = scenario_setup("table1", ["start"])
    chosen = [s for s in sset.scenarios if s.theta0_deg in (0.0, 135.0, 270.0)]
    assert len({s.theta0_deg for s in chosen}) == 3 and len({s.load for s in chosen}) == 2
    seen: list[np.ndarray] = []
    tick = CController.tick

    def recording_tick(self, adc, adc_vdc, w_ref, cmd, duty):
        tick(self, adc, adc_vdc, w_ref, cmd, duty)
        seen.append(self.ins[0].copy())

    monkeypatch.setattr(CController, "tick", recording_tick)
    mod = build_ctrl()
    duration = 0.06
    for sc in chosen:
        seen.clear()
        res = sil.run_scenario(mod, cfg.pars, cfg.ctrl, sc, duration, seed=2, record=False)
        assert res.mismatch is None
        _, ins = scenario_inputs(cfg.pars, cfg.ctrl, sc, duration, seed=2)
        assert len(seen) == len(ins) == round(duration / cfg.pars.timing.T_s)
        np.testing.assert_array_equal(np.array(seen).view(np.uint8), ins.view(np.uint8))
