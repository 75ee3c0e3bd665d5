"""`pirlhfi bench closed-loop`: plant + golden controller motor-steps per second on one core.

The fast path of closed_loop (Runner.advance with record=False) at N = 1 and 1024 (plus the
sizes in between), fixed V_h = 2 V at 100 rpm and 0.5 T_n, after a warm-up; numba runs single
threaded. Also reported: the controller alone (ctrl.step_all on recorded ADC codes) at N =
1024. Target of issue 3: >= 10 M motor-steps/s closed loop at N = 1024.
"""

from __future__ import annotations

import argparse
import time

SIZES = (1, 64, 1024)
TARGET_1024 = 10e6  # motor-steps/s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--seconds per measurement, --preset."""
    parser.add_argument("--seconds", type=float, default=1.0, help="time per batch size (s)")
    parser.add_argument("--preset", default="table1", help="parameter preset (default table1)")


def _rate(pars, n: int, seconds: float) -> float:
    from pirlhfi.sim.closed_loop import Runner
    from pirlhfi.sim.ctrl_pars import CtrlPars

    r = Runner(pars, CtrlPars(), n, seed=0)
    r.reset()
    r.advance(200, 100.0, 5.0, record=False)  # warm-up
    block = max(10, int(20000 / n))
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        r.advance(block, 100.0, 5.0, record=False)
        k += block
    return k * n / (time.perf_counter() - t0)


def _ctrl_rate(pars, n: int, seconds: float) -> float:
    import numpy as np

    from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
    from pirlhfi.sim.fw_ref import ctrl, mlp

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


def run(args: argparse.Namespace) -> dict:
    """Measure and return the JSON-able result; ``meets_targets`` says whether the target was reached."""
    t0 = time.perf_counter()
    from pirlhfi.sim import closed_loop, presets
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.params import SimPars

    t_import = time.perf_counter() - t0
    pars = SimPars.from_dict(presets.load(args.preset))
    t0 = time.perf_counter()
    r = closed_loop.Runner(pars, CtrlPars(), 1, seed=0)
    r.reset()
    r.advance(1, 0.0, 0.0)
    t_first = time.perf_counter() - t0
    rates = {str(n): _rate(pars, n, args.seconds) for n in SIZES}
    r1024 = rates[str(SIZES[-1])]
    return {
        "bench": "closed-loop",
        "preset": args.preset,
        "import_s": t_import,
        "first_call_s": t_first,
        "motor_steps_per_s": rates,
        "ctrl_only_motor_steps_per_s_1024": _ctrl_rate(pars, 1024, args.seconds),
        "target_1024": TARGET_1024,
        "ratio_1024": r1024 / TARGET_1024,
        "meets_targets": r1024 >= TARGET_1024,
    }
