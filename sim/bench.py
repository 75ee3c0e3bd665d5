"""Speed of the simulator on one core: the plant (``plant``) and the closed loop with the
golden controller (``closed_loop``), in motor-steps per second.

``plant``: for each batch size N the plant is built, warmed up, then stepped for about
``seconds`` s with fixed duties and load (the per-step work does not depend on the values).
numba runs single-threaded (no parallel loops). The import of the numba modules and the first
call (compile, or load from numba's cache) are timed separately. Targets: >= 20 M motor-steps/s
at N = 1024 and >= 200 k/s at N = 1. The RK4 substep count trades speed for accuracy, so
N = 1024 is also measured at 1, 2 and 4 substeps.

``closed_loop``: the fast path of the loop (Runner.advance with record=False) at N = 1, 64 and
1024, fixed V_h = 2 V at 100 rpm and 0.5 T_n, after a warm-up. Also reported: the controller
alone (ctrl.step_all on recorded ADC codes) at N = 1024. Target: >= 10 M motor-steps/s at
N = 1024.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

__all__ = ["closed_loop", "plant"]

PLANT_SIZES = (1, 16, 64, 256, 1024)
PLANT_TARGETS = {1: 200e3, 1024: 20e6}  # motor-steps/s
LOOP_SIZES = (1, 64, 1024)
LOOP_TARGET_1024 = 10e6  # motor-steps/s


def _plant_rate(pars: SimPars, n: int, seconds: float) -> float:
    plant = Plant(pars, n, seed=0)
    duty = np.tile([0.55, 0.48, 0.47], (n, 1))
    load = np.full(n, 1.0)
    for _ in range(300):  # warm-up; crosses a noise refill
        plant.step(duty, load)
    k, t0 = 0, time.perf_counter()
    batch = max(1, int(20000 / n))
    while time.perf_counter() - t0 < seconds:
        for _ in range(batch):
            plant.step(duty, load)
        k += batch
    return k * n / (time.perf_counter() - t0)


def plant(pars: SimPars, seconds: float = 1.0, preset: str = "") -> dict:
    """Plant motor-steps/s per batch size (the JSON-able result; ``meets_targets`` says whether
    every target was reached)."""
    t0 = time.perf_counter()
    Plant(pars, 1, seed=0).step(np.full((1, 3), 0.5), 0.0)
    t_first = time.perf_counter() - t0
    rates = {str(n): _plant_rate(pars, n, seconds) for n in PLANT_SIZES}
    by_substeps = {}
    for s in (1, 2, 4):
        p = replace(pars, timing=replace(pars.timing, n_substeps=s))
        by_substeps[str(s)] = _plant_rate(p, 1024, seconds / 2)
    checks = {
        str(n): {"target": target, "measured": rates[str(n)], "ratio": rates[str(n)] / target}
        for n, target in PLANT_TARGETS.items()
    }
    return {
        "bench": "sim",
        "preset": preset,
        "n_substeps": pars.timing.n_substeps,
        "threads": 1,
        "first_call_s": t_first,
        "motor_steps_per_s": rates,
        "motor_steps_per_s_n1024_by_substeps": by_substeps,
        "targets": checks,
        "meets_targets": all(c["ratio"] >= 1.0 for c in checks.values()),
    }


def _loop_rate(pars: SimPars, n: int, seconds: float) -> float:
    r = loop.Runner(pars, loop.golden(pars, CtrlPars(), n), seed=0)
    r.reset()
    r.advance(200, 100.0, 5.0, record=False)  # warm-up
    block = max(10, int(20000 / n))
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        r.advance(block, 100.0, 5.0, record=False)
        k += block
    return k * n / (time.perf_counter() - t0)


def _ctrl_rate(pars: SimPars, n: int, seconds: float) -> float:
    cfgs = build_cfg(CtrlPars(), pars, n)
    states = np.zeros(n, dtype=ctrl.ctrl_state_t)
    status = np.zeros(n, dtype=np.int32)
    ctrl.init_all(states, cfgs, mlp.EMPTY, status)
    inps = np.zeros(n, dtype=ctrl.ctrl_in_t)
    inps["adc"] = np.random.default_rng(0).integers(2000, 2100, (n, 3))
    outs = np.zeros(n, dtype=ctrl.ctrl_out_t)
    ctrl.step_all(states, cfgs, mlp.EMPTY, inps, outs)
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            ctrl.step_all(states, cfgs, mlp.EMPTY, inps, outs)
        k += 100
    return k * n / (time.perf_counter() - t0)


def closed_loop(pars: SimPars, seconds: float = 1.0, preset: str = "") -> dict:
    """Closed-loop motor-steps/s per batch size and the controller alone at N = 1024."""
    t0 = time.perf_counter()
    r = loop.Runner(pars, loop.golden(pars, CtrlPars()), seed=0)
    r.reset()
    r.advance(1, 0.0, 0.0)
    t_first = time.perf_counter() - t0
    rates = {str(n): _loop_rate(pars, n, seconds) for n in LOOP_SIZES}
    r1024 = rates[str(LOOP_SIZES[-1])]
    return {
        "bench": "closed-loop",
        "preset": preset,
        "first_call_s": t_first,
        "motor_steps_per_s": rates,
        "ctrl_only_motor_steps_per_s_1024": _ctrl_rate(pars, 1024, seconds),
        "target_1024": LOOP_TARGET_1024,
        "ratio_1024": r1024 / LOOP_TARGET_1024,
        "meets_targets": r1024 >= LOOP_TARGET_1024,
    }
