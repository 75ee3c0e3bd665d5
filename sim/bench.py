"""Speed of the simulator: the plant (``plant``) and the closed loop with the golden controller
(``closed_loop``), in motor-steps per second, with where the time goes.

Timing (``_race``): every figure is the fastest of many short timed runs (about 2 ms each, for
``seconds`` s per figure), by the wall clock and by the thread's CPU clock, with
``os.getloadavg()`` beside it: the machine is shared, and the fastest run is the one the other
processes disturbed least. Figures that are compared (batch sizes, substep counts, the parts of
a split) take turns run by run, so they see the same load. The headline is one core: the
serial kernels run in the calling thread (numba's thread count set to 1; pinning the process,
``taskset -c 1``, keeps it on one core); the ``parallel`` figures run the fused loop's tiles
on numba's threads, on every core.

``plant``: the plant built, warmed up, then stepped with fixed duties and load (the per-step
work does not depend on the values) at N = 1 ... 1024, and at N = 1024 for 1-4 RK4 substeps
beside the largest current error against scipy's solve_ivp (DOP853, rtol = atol = 1e-12) over
60 ticks at 500 and 3000 rpm, half load, 2 V carrier (``plant_error``). The split: the noise
(three normals per motor-step, ``noise.draw``), the RK4 cost per substep (the slope over
substep counts), the rest of a step. Targets: >= 20 M motor-steps/s at N = 1024 and >= 200 k/s
at N = 1.

``closed_loop``: Runner.advance with record=False (the fused path, sim/fused.py) at N = 1, 64
and 1024, fixed V_h = 2 V at 100 rpm and 0.5 T_n, blocks of max(10, 20000 / N) ticks, after a
warm-up; also with record=True in 10-tick blocks (the environment's use), and ``parallel``.
The split at N = 1024: the plant alone (Plant.step), the controller alone (ctrl.step_all on
ADC codes recorded from the loop) and the rest (the fused loop's glue and the per-block
Python). Target: >= 10 M motor-steps/s at N = 1024.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import replace

import numba
import numpy as np
from scipy.integrate import solve_ivp

from pirlhfi.sim import loop, machine, noise
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.fw_ref.formats import speed_lsb
from pirlhfi.sim.inverter import svpwm_duties
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

__all__ = ["closed_loop", "plant", "plant_error"]

PLANT_SIZES = (1, 16, 64, 256, 1024)
PLANT_TARGETS = {1: 200e3, 1024: 20e6}  # motor-steps/s
LOOP_SIZES = (1, 64, 1024)
LOOP_TARGET_1024 = 10e6  # motor-steps/s
SUBSTEPS = (1, 2, 3, 4)
RUN_S = 0.002  # s per timed run: short, so some runs escape the other processes


def _race(cases: dict[str, tuple[Callable[[], None], int]], seconds: float) -> dict:
    """For every case (name -> (run, motor-steps one call of run does)): the motor-steps/s of
    its fastest timed call, by the wall and the CPU clock, and the load average. The cases take
    turns, call by call, for about ``seconds`` s per case (at least 5 calls each), so they see
    the same load and their ratios hold."""
    best = {name: [math.inf, math.inf, 0] for name in cases}
    t_end = time.perf_counter() + seconds * len(cases)
    while min(b[2] for b in best.values()) < 5 or time.perf_counter() < t_end:
        for name, (run, _) in cases.items():
            w0, c0 = time.perf_counter(), time.thread_time()
            run()
            c1, w1 = time.thread_time(), time.perf_counter()
            b = best[name]
            b[0], b[1], b[2] = min(b[0], w1 - w0), min(b[1], c1 - c0), b[2] + 1
    load = list(os.getloadavg())
    return {
        name: {
            "motor_steps_per_s": steps / best[name][0],
            "cpu_motor_steps_per_s": steps / max(best[name][1], 1e-9),
            "timed_runs": best[name][2],
            "loadavg": load,
        }
        for name, (_, steps) in cases.items()
    }


def _repeats(per_call_s: float) -> int:
    """Calls per timed run so that one run lasts about RUN_S."""
    return max(1, int(RUN_S / max(per_call_s, 1e-7)))


def _plant_case(pars: SimPars, n: int) -> tuple[Callable[[], None], int]:
    """Plant.step of n motors with fixed duties and load, after a warm-up."""
    p = Plant(pars, n, seed=0)
    duty = np.tile([0.55, 0.48, 0.47], (n, 1))
    load = np.full(n, 1.0)
    for _ in range(300):  # warm-up; crosses an exact angle recomputation
        p.step(duty, load)
    t0 = time.perf_counter()
    p.step(duty, load)
    reps = _repeats(time.perf_counter() - t0)

    def run() -> None:
        for _ in range(reps):
            p.step(duty, load)

    return run, reps * n


def _noise_case(n: int) -> tuple[Callable[[], None], int]:
    """Three normals per motor-step: noise.draw over n motors, one sample each."""
    motors = np.arange(n, dtype=np.uint64)
    samples = np.zeros(n, dtype=np.uint64)
    out = np.empty((3, n))
    k0, k1 = (np.uint64(w) for w in noise.key(0))
    noise.draw(k0, k1, motors, samples, out)
    t0 = time.perf_counter()
    noise.draw(k0, k1, motors, samples, out)
    reps = _repeats(time.perf_counter() - t0)

    def run() -> None:
        for _ in range(reps):
            noise.draw(k0, k1, motors, samples, out)

    return run, reps * n


def plant_error(pars: SimPars, rpm: float, load: float, n_ticks: int = 60) -> float:
    """Largest |i_d|, |i_q| difference (A) over n_ticks between the noise-free plant and scipy's
    solve_ivp of the dq + mechanical equations (exact rotor angle at every instant) under the
    same held stationary-frame voltages: i_d = 0 steady state at rpm and ``load`` x T_n plus
    a 2 V d-axis carrier."""
    pars = replace(pars, sensors=replace(pars.sensors, sigma_i=0.0, sigma_w=0.0))
    m, T_s, f_h = pars.motor, pars.timing.T_s, pars.timing.f_h
    w_m, T_L = rpm * 2 * math.pi / 60, load * m.T_n
    i_q0 = (T_L + m.B * w_m) / (1.5 * m.n_p * m.psi_f)
    v_d0, v_q = machine.steady_state_voltage(pars, rpm, T_L)
    p = Plant(pars, 1, seed=0)
    p.reset(i_q=i_q0, w_m=w_m)
    x = np.array([0.0, i_q0, w_m, 0.0])
    err = 0.0
    for k in range(n_ticks):
        v_d = v_d0 + 2.0 * math.sin(2 * math.pi * f_h * k * T_s)
        th = m.n_p * w_m * (k + 0.5) * T_s
        v_al = v_d * math.cos(th) - v_q * math.sin(th)
        v_be = v_d * math.sin(th) + v_q * math.cos(th)
        p.step(svpwm_duties(v_al, v_be, pars.inverter.V_dc).reshape(1, 3), T_L)
        va, vb = float(p.v_alpha[0]), float(p.v_beta[0])

        def f(_t, y, va=va, vb=vb):
            i_d, i_q, w, th_m = y
            psi_d, psi_q = (float(a) for a in machine.flux(pars, i_d, i_q))
            c, s = math.cos(m.n_p * th_m), math.sin(m.n_p * th_m)
            L = _inductance(pars, i_d, i_q)
            w_e = m.n_p * w
            v_d, v_q = va * c + vb * s, vb * c - va * s
            dpsi = [v_d - m.R_s * i_d + w_e * psi_q, v_q - m.R_s * i_q - w_e * psi_d]
            did, diq = np.linalg.solve(L, dpsi)
            T_e = 1.5 * m.n_p * (psi_d * i_q - psi_q * i_d)
            return [did, diq, (T_e - T_L - m.B * w) / m.J, w]

        x = solve_ivp(f, (0.0, T_s), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        err = max(err, abs(p.i_d[0] - x[0]), abs(p.i_q[0] - x[1]))
    return err


def _inductance(pars: SimPars, i_d: float, i_q: float) -> np.ndarray:
    """Incremental inductance matrix dpsi/di (H) of machine.flux by central differences."""
    e = 1e-4
    cols = []
    for di, dq in ((e, 0.0), (0.0, e)):
        hi = machine.flux(pars, i_d + di, i_q + dq)
        lo = machine.flux(pars, i_d - di, i_q - dq)
        cols.append([(float(a) - float(b)) / (2 * e) for a, b in zip(hi, lo, strict=True)])
    return np.array(cols).T


def plant(pars: SimPars, seconds: float = 1.0, preset: str = "", accuracy: bool = True) -> dict:
    """Plant motor-steps/s per batch size and per substep count, the accuracy per substep count
    and the split at N = 1024 (the JSON-able result; ``meets_targets`` says whether every
    target was reached)."""
    numba.set_num_threads(1)
    t0 = time.perf_counter()
    Plant(pars, 1, seed=0).step(np.full((1, 3), 0.5), 0.0)
    t_first = time.perf_counter() - t0
    rates = _race({str(n): _plant_case(pars, n) for n in PLANT_SIZES}, seconds)
    cases = {"noise": _noise_case(1024)}
    for s in SUBSTEPS:
        cases[str(s)] = _plant_case(replace(pars, timing=replace(pars.timing, n_substeps=s)), 1024)
    by_sub = _race(cases, seconds)
    noise_ns = 1e9 / by_sub.pop("noise")["motor_steps_per_s"]
    if accuracy:
        for s in SUBSTEPS:
            p = replace(pars, timing=replace(pars.timing, n_substeps=s))
            by_sub[str(s)]["max_current_error_A"] = {
                f"{rpm:g}rpm": plant_error(p, rpm, 0.5) for rpm in (500.0, 3000.0)
            }
    ns = {s: 1e9 / by_sub[str(s)]["motor_steps_per_s"] for s in SUBSTEPS}
    per_sub = (ns[SUBSTEPS[-1]] - ns[SUBSTEPS[0]]) / (SUBSTEPS[-1] - SUBSTEPS[0])
    n_sub = pars.timing.n_substeps
    total = 1e9 / rates["1024"]["motor_steps_per_s"]
    checks = {
        str(n): {
            "target": target,
            "measured": rates[str(n)]["motor_steps_per_s"],
            "ratio": rates[str(n)]["motor_steps_per_s"] / target,
            "loadavg": rates[str(n)]["loadavg"],
        }
        for n, target in PLANT_TARGETS.items()
    }
    return {
        "bench": "sim",
        "preset": preset,
        "n_substeps": n_sub,
        "threads": 1,
        "first_call_s": t_first,
        "by_n": rates,
        "n1024_by_substeps": by_sub,
        "split_ns_per_motor_step_n1024": {
            "total": total,
            "noise": noise_ns,
            "rk4_per_substep": per_sub,
            "rk4": per_sub * n_sub,
            "rest": total - noise_ns - per_sub * n_sub,
        },
        "targets": checks,
        "meets_targets": all(c["ratio"] >= 1.0 for c in checks.values()),
    }


def _loop_case(
    pars: SimPars, cp: CtrlPars, n: int, record: bool, parallel: bool
) -> tuple[Callable[[], None], int]:
    """Runner.advance of n golden motors (100 rpm, 0.5 T_n), after a warm-up: blocks of
    max(10, 20000 / n) ticks, or of 10 ticks recorded (the environment's use)."""
    r = loop.Runner(pars, loop.golden(pars, cp, n), seed=0, parallel=parallel)
    r.reset()
    r.advance(200, 100.0, 5.0, record=False)  # warm-up
    block = 10 if record else max(10, int(20000 / n))
    t0 = time.perf_counter()
    r.advance(block, 100.0, 5.0, record=record)
    reps = _repeats(time.perf_counter() - t0)

    def run() -> None:
        for _ in range(reps):
            r.advance(block, 100.0, 5.0, record=record)

    return run, reps * block * n


def _ctrl_case(pars: SimPars, cp: CtrlPars, n: int) -> tuple[Callable[[], None], int]:
    """ctrl.step_all of n golden motors over 100 ticks of inputs recorded from the closed loop
    (ADC codes, 100 rpm reference), from the state the loop had at their first tick."""
    r = loop.Runner(pars, loop.golden(pars, cp, n), seed=0)
    r.reset()
    r.advance(200, 100.0, 5.0, record=False)
    c = r.controller
    ticks = 100
    ins = np.zeros((ticks, n), dtype=ctrl.ctrl_in_t)
    ins["w_ref"] = round(100.0 * pars.motor.n_p * 2 * math.pi / 60 / speed_lsb(pars.timing.T_s))
    states0 = c.states.copy()
    for i in range(ticks):
        ins["adc"][i] = r.plant.measurement.adc
        ins["adc_vdc"][i] = r.plant.measurement.adc_vdc
        r.advance(1, 100.0, 5.0, record=False)
    outs = np.zeros(n, dtype=ctrl.ctrl_out_t)

    def run() -> None:
        c.states[:] = states0
        for i in range(ticks):
            ctrl.step_all(c.states, c.cfgs, c.actor, ins[i], outs)

    return run, ticks * n


def closed_loop(pars: SimPars, cp: CtrlPars, seconds: float = 1.0, preset: str = "") -> dict:
    """Closed-loop motor-steps/s of the controller tuning cp per batch size (fast path,
    recorded, parallel) and the split at N = 1024 into plant, controller and the rest;
    ``setup`` says whether cp is the paper's setup (CtrlPars.paper_setup: what the RL
    environment runs) or the drive's (start-up, lock-loss recovery, back-EMF handover)."""
    numba.set_num_threads(1)
    t0 = time.perf_counter()
    r = loop.Runner(pars, loop.golden(pars, cp), seed=0)
    r.reset()
    r.advance(1, 0.0, 0.0)
    t_first = time.perf_counter() - t0
    n = LOOP_SIZES[-1]
    rates = _race({str(k): _loop_case(pars, cp, k, False, False) for k in LOOP_SIZES}, seconds)
    recorded = _race(
        {str(k): _loop_case(pars, cp, k, True, False) for k in LOOP_SIZES[1:]}, seconds
    )
    split = _race(
        {
            "total": _loop_case(pars, cp, n, False, False),
            "plant": _plant_case(pars, n),
            "controller": _ctrl_case(pars, cp, n),
        },
        seconds,
    )
    threads = numba.config.NUMBA_NUM_THREADS
    numba.set_num_threads(threads)
    par = _race({str(k): _loop_case(pars, cp, k, False, True) for k in LOOP_SIZES[1:]}, seconds)
    numba.set_num_threads(1)
    ns = {k: 1e9 / v["motor_steps_per_s"] for k, v in split.items()}
    measured = rates[str(n)]["motor_steps_per_s"]
    return {
        "bench": "closed-loop",
        "preset": preset,
        "setup": "paper" if cp == paper_setup(cp) else "drive",
        "n_substeps": pars.timing.n_substeps,
        "first_call_s": t_first,
        "threads": 1,
        "by_n": rates,
        "recorded_10_tick_blocks_by_n": recorded,
        "parallel_threads": threads,
        "parallel_by_n": par,
        "split_ns_per_motor_step_n1024": {
            **ns,
            "rest": ns["total"] - ns["plant"] - ns["controller"],
            "loadavg": split["total"]["loadavg"],
        },
        "target_1024": {
            "target": LOOP_TARGET_1024,
            "measured": measured,
            "ratio": measured / LOOP_TARGET_1024,
            "loadavg": rates[str(n)]["loadavg"],
        },
        "meets_targets": measured >= LOOP_TARGET_1024,
    }
