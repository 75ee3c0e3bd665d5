"""Software in the loop: the closed loop of sim/loop.py with the C controller in it.

``sil_controller`` makes the C controller (c_controller.CController), wrapped in a
lockstep.Lockstep with the golden model unless ``lockstep=False``; ``run_scenario`` drives it
through sim/scenario_run.py (the very loop of the golden runs and the evaluation, the same trace
keys), ``run_vector`` many scenarios as one vector of motors with their own cfgs (the fault
campaign), ``run`` through an ad-hoc scenario of a speed and a load profile;
``run_scenarios`` is `pirlhfi sil`: every chosen evaluation scenario, its files (the files of
`pirlhfi simulate`) and sil.json.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from pirlhfi.sim import loop, scenarios, trace
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.verify.c_controller import CController, ExportedActor
from pirlhfi.verify.lockstep import Lockstep, Mismatch

__all__ = ["SilResult", "first_mismatch", "latency_stats", "run", "run_scenario", "run_scenarios"]
__all__ += ["run_vector", "sil_controller", "speed"]


def latency_stats(ns: np.ndarray) -> dict:
    """median, p99 and max of durations given in ns, as µs; n = count."""
    ns = np.asarray(ns, dtype=np.float64)
    if ns.size == 0:
        return {"n": 0}
    return {
        "n": int(ns.size),
        "median_us": float(np.median(ns)) * 1e-3,
        "p99_us": float(np.percentile(ns, 99)) * 1e-3,
        "max_us": float(ns.max()) * 1e-3,
    }


def sil_controller(
    mod: ModuleType,
    pars: SimPars,
    ctrl_pars: CtrlPars | list[CtrlPars] | None,
    n: int = 1,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
) -> CController | Lockstep:
    """The C controller of n motors tuned by ctrl_pars for the nominal drive pars (mod from
    c_controller.build_ctrl with the same actor), checked against the golden model on every
    tick when lockstep."""
    cfgs = build_cfgs(ctrl_pars or CtrlPars(), pars, n)
    c = CController(mod, cfgs, actor)
    return Lockstep(c, loop.GoldenController(cfgs, c.model)) if lockstep else c


def _c_part(controller: CController | Lockstep) -> CController:
    return controller.primary if isinstance(controller, Lockstep) else controller


def first_mismatch(controller: CController | Lockstep) -> Mismatch | None:
    """The first lock-step mismatch, or the C's own first inconsistency (a timed actor call
    that disagrees with the stored output), whichever came first; None when neither."""
    c = _c_part(controller)
    found = [controller.mismatch] if isinstance(controller, Lockstep) else []
    if c.actor_mismatch is not None:
        tick, stored, timed = c.actor_mismatch
        found.append(Mismatch(tick, "timed actor call vs state.actor_out[0]", stored, timed))
    found = [m for m in found if m is not None]
    return min(found, key=lambda m: m.tick) if found else None


@dataclass
class SilResult:
    """One SIL scenario: trace (loop.run's keys, 't' (K,), others (K, 1)) or None, the
    first lock-step mismatch (None: identical), C-timed latencies (latency_stats of every
    tick, of the slow-task ticks, of the extra actor calls), the wall-clock speed (simulated s
    per s, the whole loop: plant, C, lock-step, recording; the first run in a process includes
    numba's compilation of the lock-step loop) and the tick count."""

    trace: dict | None
    mismatch: Mismatch | None
    latency_tick: dict
    latency_slow: dict
    latency_actor: dict
    realtime_factor: float
    n_ticks: int


def run_scenario(
    mod: ModuleType,
    pars: SimPars,
    ctrl_pars: CtrlPars | None,
    scenario: scenarios.Scenario,
    duration: float,
    seed: int = 0,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
    record: bool = True,
    progress: bool = False,
) -> SilResult:
    """One scenario (sim/scenarios.Scenario: profiles, plant factors, start angle, estimate
    upset) in SIL for duration s, driven by sim/scenario_run.py as every scenario is."""
    controller = sil_controller(mod, pars, ctrl_pars, 1, actor, lockstep)
    t0 = time.perf_counter()
    run = ScenarioRun(pars, controller, [scenario], duration, seed)
    tr = run.drive(record, progress, "SIL")
    mismatch = first_mismatch(controller)
    wall = time.perf_counter() - t0
    c = _c_part(controller)
    K = run.n_ticks
    return SilResult(
        tr,
        mismatch,
        latency_stats(c.tick_ns),
        latency_stats(c.slow_ns),
        latency_stats(c.actor_ns),
        K * pars.timing.T_s / wall,
        K,
    )


def run_vector(
    mod: ModuleType,
    pars: SimPars,
    cfgs: np.ndarray,
    chosen: list[scenarios.Scenario],
    duration: float,
    seed: int = 0,
) -> tuple[Mismatch | None, int]:
    """len(chosen) motors as one closed loop with C controllers in lock-step with the golden
    model, motor k running chosen[k] with the cfg record cfgs[k] (e.g. tuned for its own model
    errors) for duration s (sim/scenario_run.py, untraced): (first mismatch over all motors or
    None, ticks run)."""
    controller = Lockstep(CController(mod, cfgs), loop.GoldenController(cfgs))
    run = ScenarioRun(pars, controller, chosen, duration, seed)
    run.drive(record=False)
    return first_mismatch(controller), run.n_ticks


def run(
    mod: ModuleType,
    pars: SimPars,
    ctrl_pars: CtrlPars | None,
    speed: str | float,
    load: str | float,
    duration: float,
    seed: int = 0,
    record: bool = True,
    theta_e0: float = 0.0,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
    progress: bool = False,
) -> SilResult:
    """One motor in SIL with a speed reference (rpm) and load (N·m) profile (sim/profiles.py
    strings or numbers) from the electrical angle theta_e0 (rad): ``run_scenario`` of that
    ad-hoc scenario."""
    sc = scenarios.Scenario(
        "sil", "custom", str(speed), str(load), theta0_deg=math.degrees(theta_e0)
    )
    return run_scenario(mod, pars, ctrl_pars, sc, duration, seed, actor, lockstep, record, progress)


def run_scenarios(
    mod: ModuleType,
    pars: SimPars,
    ctrl_pars: CtrlPars,
    chosen: list[scenarios.Scenario],
    duration: float,
    settle_s: float,
    out: str | Path,
    *,
    seed: int = 0,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
    meta: dict | None = None,
    progress: bool = True,
) -> dict:
    """Every chosen scenario in SIL: per scenario OUT/<name>/ (trace.npz + trace.json,
    ctrl_trace.npz, metrics.json: trace.write_run) and OUT/sil.json with, per scenario, the
    first mismatch (tick, field, both values) or none, the C-timed host latency per tick, per
    slow-task tick and per actor call (median, p99, max in µs) and the speed (simulated s per
    wall s). Returns sil.json's dict; its "mismatches" counts the scenarios that differ."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**(meta or {}), "policy": ctrl_pars.policy, "seed": seed}
    summary |= {"duration_s": duration, "lockstep": lockstep, "scenarios": {}}
    if actor is not None:
        summary["actor"] = str(actor.folder)
    bad = 0
    for sc in chosen:
        res = run_scenario(mod, pars, ctrl_pars, sc, duration, seed, actor, lockstep,
                           progress=progress)  # fmt: skip
        plant = scenarios.plant_pars(pars, sc)
        one = {k: (v if k == "t" else v[:, 0]) for k, v in res.trace.items()}
        run_meta = {"pars": plant, "seed": seed, "duration_s": duration, **(meta or {})}
        run_meta |= {"controller": {"kind": "C firmware (SIL)", **asdict(ctrl_pars)}}
        run_meta |= {"speed_rpm": sc.speed, "load_nm": sc.load, "scenario": sc.name}
        settle = min(settle_s, 0.5 * duration)
        trace.write_run(out / sc.name, one, run_meta, plant, settle, kind="firmware")
        mm = res.mismatch
        bad += mm is not None
        summary["scenarios"][sc.name] = {
            "mismatch": None if mm is None else mm._asdict(),
            "latency_tick": res.latency_tick,
            "latency_slow_tick": res.latency_slow,
            "latency_actor_call": res.latency_actor,
            "realtime_factor": res.realtime_factor,
            "n_ticks": res.n_ticks,
        }
    summary["mismatches"] = bad
    return write_result_json(out / "sil.json", summary, "firmware", sort_keys=True)


TARGET_REALTIME = 20.0  # simulated s per wall s of the plain SIL loop (plant + C)


def speed(
    mod: ModuleType,
    pars: SimPars,
    duration: float = 2.0,
    speed_rpm: float = 100.0,
    load_nm: float = 2.0,
    repeats: int = 3,
) -> dict:
    """The SIL loop (plant + C controller, one motor) in simulated seconds per wall-clock
    second, and the C-timed host latency of fw_ctrl_step: three loops, each after a short
    warm-up (no compilation timed) and run ``repeats`` times (the best reported: the machine is
    shared): ``sil`` (plant + C only, the figure the TARGET_REALTIME target is about),
    ``sil+lockstep`` (the golden model checked on every tick) and ``sil+record`` (the full
    trace recorded, as `pirlhfi sil` writes it). ``pass`` is false on a C/golden mismatch."""
    loops = {"sil": (False, False), "sil+lockstep": (True, False), "sil+record": (False, True)}
    out: dict = {"duration_s": duration, "speed_rpm": speed_rpm, "load_nm": load_nm}
    for name, (lock, rec) in loops.items():
        run(mod, pars, None, speed_rpm, load_nm, 0.05, lockstep=lock, record=rec)
        runs = [
            run(mod, pars, None, speed_rpm, load_nm, duration, lockstep=lock, record=rec)
            for _ in range(repeats)
        ]
        best = max(runs, key=lambda r: r.realtime_factor)
        out[name] = {
            "realtime_factor": best.realtime_factor,
            "realtime_factor_runs": [r.realtime_factor for r in runs],
            "mismatch": any(r.mismatch is not None for r in runs),
        }
        if name == "sil":
            out["latency_tick_us"] = best.latency_tick
            out["latency_slow_tick_us"] = best.latency_slow
    out["target_realtime_factor"] = TARGET_REALTIME
    out["meets_targets"] = out["sil"]["realtime_factor"] >= TARGET_REALTIME
    out["pass"] = not out["sil+lockstep"]["mismatch"]
    return out
