"""The ISR (fw_ctrl_step) on an emulated Cortex-M4 in lock-step with the golden model.

``scenario_inputs`` records the controller inputs of a scenario run by the golden controller on
the plant (sim/scenario_run.py), ``motors_inputs`` those of chosen motors of a vector run (one
cfg each), ``episode_inputs`` those of the latency episode.
``measure_tick`` runs every tick of such inputs on the ARM build (verify/pil_ctrl.py), compares
the duties and every state byte with the golden model after every tick, and costs each traced
tick with the cycle model: worst case over all ticks, the slow-task ticks and the others.
``lockstep_arm`` replays inputs untraced beside the golden model (with a scenario's estimate
upset at its tick); ``field_bytes`` masks the padding out of a state's bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pirlhfi.sim import loop, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp, status
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.verify.cycles import BANDS, CycleModel
from pirlhfi.verify.lockstep import golden_run
from pirlhfi.verify.pil import OPT_VARIANTS, read_elf
from pirlhfi.verify.pil_ctrl import ArmCtrl, ctrl_image

__all__ = ["episode_inputs", "field_bytes", "lockstep_arm", "measure_tick", "motors_inputs"]
__all__ += ["scenario_inputs"]


def episode_inputs(
    n_ticks: int, seed: int, ctrl_pars: CtrlPars | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """A closed-loop episode of the golden controller on the plant (default SimPars,
    ctrl_pars or the default CtrlPars: start-up pulses, lock-loss detector and handover on;
    no actor in the loop): speed ramp 0 -> 250 rpm over the first half (into the handover
    band), 5 N·m load from 30 %. Returns (cfg record, ctrl_in_t of every tick, T_s in s)."""
    pars = SimPars()
    T = n_ticks * pars.timing.T_s
    sc = scenarios.Scenario("episode", "custom", f"ramp:0:{T / 2!r}:0:250", f"step:{0.3 * T!r}:0:5")
    cfg, ins = scenario_inputs(pars, ctrl_pars or CtrlPars(), sc, T, seed)
    return cfg, ins, pars.timing.T_s


def scenario_inputs(
    pars: SimPars,
    ctrl_pars: CtrlPars,
    sc: scenarios.Scenario,
    duration: float,
    seed: int = 0,
    model: mlp.MlpModel | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The controller inputs of a scenario run by the golden controller (with the actor
    ``model``, if any) on the plant for duration s, through sim/scenario_run.py (profiles,
    plant factors, start angle, estimate upset): (cfg record, ctrl_in_t of every tick). A
    replay (lockstep_arm) applies the upset before the same tick (scenario_run.upset_tick)."""
    cfgs = build_cfgs(ctrl_pars, pars, 1)
    return cfgs, motors_inputs(pars, cfgs, [sc], duration, seed, [0], model)[:, 0]


def motors_inputs(
    pars: SimPars,
    cfgs: np.ndarray,
    chosen: list[scenarios.Scenario],
    duration: float,
    seed: int,
    motors: list[int],
    model: mlp.MlpModel | None = None,
) -> np.ndarray:
    """The controller inputs of some motors of a vector run: len(chosen) golden controllers
    (one cfgs record each, e.g. tuned for per-motor model errors; the actor ``model``, if any),
    motor k running chosen[k] (sim/scenario_run.py) for duration s; ctrl_in_t (n_ticks,
    len(motors)) of the motors listed (their noise is the one of their place in this run)."""
    golden = loop.GoldenController(cfgs, model)
    run = ScenarioRun(pars, golden, chosen, duration, seed)
    ins = np.zeros((run.n_ticks, len(motors)), dtype=ctrl.ctrl_in_t)
    for k in range(run.n_ticks):
        run.advance(1, record=False)
        ins[k] = golden.ins[motors]
    return ins


def field_bytes(dtype: np.dtype) -> np.ndarray:
    """bool [itemsize]: the bytes of a (nested) structured dtype that belong to a field, not
    to padding (padding holds no value: the golden model leaves it undefined)."""
    mask = np.zeros(dtype.itemsize, dtype=bool)
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        base = sub.base
        for k in range(int(np.prod(sub.shape, dtype=np.int64))):
            start = offset + k * base.itemsize
            if base.names:
                mask[start : start + base.itemsize] |= field_bytes(base)
            else:
                mask[start : start + base.itemsize] = True
    return mask


def measure_tick(
    cfg: np.ndarray, ins: np.ndarray, opt_name: str, wait_states: int, build_dir: Path
) -> dict:
    """fw_ctrl_step on ARM over the episode, every tick traced and compared with the golden
    model (lockstep.golden_run: the duties and every state field after every tick).
    Worst cycles over all ticks, over the slow-task ticks and over the others, and the
    central-band cycles per function of the worst tick of the last two groups."""
    st, init_state, hist, outs = golden_run(cfg, ins)
    if st != status.OK:
        raise ParameterError(
            f"the golden ctrl.init rejects the episode's cfg: status {st} ({status.name(st)})"
        )
    image = ctrl_image(build_dir, OPT_VARIANTS[opt_name])
    arm = ArmCtrl.load(image.elf, cfg, wait_states=wait_states)  # no actor (NULL)
    model = CycleModel(arm.pil.read_code, wait_states=wait_states)
    functions = read_elf(image.elf).symbols
    n_state = ctrl.ctrl_state_t.itemsize
    status_arm = arm.init()
    if status_arm != status.OK:
        raise ModelFileError(
            f"fw_ctrl_init on ARM returned {status_arm} ({status.name(status_arm)}), golden "
            f"{status.OK}"
        )
    in_state = field_bytes(ctrl.ctrl_state_t)
    arm_init = arm.state_bytes()[in_state]
    same_init = np.array_equal(arm_init, np.frombuffer(init_state.tobytes(), np.uint8)[in_state])
    mismatches, first = (0, None) if same_init else (1, -1)
    hist_bytes = hist.view(np.uint8).reshape(len(ins), n_state)[:, in_state]
    worst = {g: dict.fromkeys(BANDS, 0) for g in ("all", "slow", "fast")}
    worst_trace = {}  # group -> trace of its worst tick, central band
    slow_before = np.concatenate([[init_state["slow_count"]], hist["slow_count"][:-1]]) == 0
    for k in range(len(ins)):
        tr = arm.step(ins[k : k + 1], trace=True, flash_reads=wait_states > 0)
        ok = np.array_equal(arm.state_bytes()[in_state], hist_bytes[k])
        ok = ok and np.array_equal(arm.duty(), outs[k]["duty"])
        if not ok:
            mismatches += 1
            first = k if first is None else first
        est = model.estimate(tr.block_addrs, tr.block_sizes, tr.return_addr, tr.flash_reads)
        for group in ("all", "slow" if slow_before[k] else "fast"):
            if group not in worst_trace or est.cycles["central"] > worst[group]["central"]:
                worst_trace[group] = tr
            for band in BANDS:
                worst[group][band] = max(worst[group][band], est.cycles[band])
    # self cycles per function (central band; inlined code counts in its caller) of the worst
    # tick without and with the slow task (CycleModel.by_function)
    profile = {}
    for g in ("fast", "slow"):
        tr = worst_trace.get(g)
        if tr is not None:
            profile[f"functions_{g}_tick"] = model.by_function(
                tr.block_addrs, tr.block_sizes, tr.return_addr, functions
            )
    objects = {k.split("_", 1)[1]: v for k, v in image.sizes.items() if k.endswith(".o")}
    ctrl_objs = [v for k, v in objects.items() if k != "startup_pil.o"]
    return {
        "cflags": " ".join(OPT_VARIANTS[opt_name]),
        "cycles": worst["all"],
        "cycles_slow_tick": worst["slow"],
        "cycles_fast_tick": worst["fast"],
        **profile,
        "mismatches_vs_golden": mismatches,
        "first_mismatch_tick": first,
        "flash_bytes": sum(o["flash"] for o in ctrl_objs),
        "ram_bytes": sum(o["ram"] for o in ctrl_objs),
        "objects": objects,
    }


def lockstep_arm(
    cfg: np.ndarray,
    ins: np.ndarray,
    build_dir: Path,
    opt_name: str = "O2",
    upset: tuple[int, float] | None = None,
) -> dict:
    """fw_ctrl_step on the emulated Cortex-M4 over the inputs ins (ctrl_in_t, e.g. recorded
    from a closed loop), untraced, beside the golden ctrl.step on the same inputs; the duties
    and every state byte compared after every tick. upset (tick, angle in rad): both angle
    estimates turned before that tick, as loop.upset_estimate did in the recorded run.
    Returns {"ticks", "mismatches", "first_mismatch_tick" (None: identical), "status",
    "events" (the golden model's lock-loss events at the end)}."""
    cfg = np.ascontiguousarray(np.atleast_1d(cfg), dtype=ctrl.ctrl_cfg_t)[:1]
    ins = np.ascontiguousarray(ins, dtype=ctrl.ctrl_in_t)
    arm = ArmCtrl.load(ctrl_image(build_dir, OPT_VARIANTS[opt_name]).elf, cfg)
    status_arm = arm.init()
    sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
    og = np.zeros(1, dtype=ctrl.ctrl_out_t)
    st = int(ctrl.init(sg[0], cfg[0], mlp.EMPTY))
    res = {"ticks": len(ins), "mismatches": 0, "first_mismatch_tick": None, "status": status_arm}
    in_state = field_bytes(ctrl.ctrl_state_t)

    def same() -> bool:
        return np.array_equal(arm.state_bytes()[in_state], sg.view(np.uint8)[in_state])

    if status_arm != st or not same():
        res["mismatches"], res["first_mismatch_tick"] = 1, -1
        return res
    k_up = -1 if upset is None else upset[0]
    for k in range(len(ins)):
        if k == k_up:
            loop.upset_estimate(_Both(arm, sg), np.ones(1, dtype=bool), upset[1])
        arm.step(ins[k : k + 1])
        ctrl.step(sg[0], cfg[0], mlp.EMPTY, ins[k], og[0])
        if not (same() and np.array_equal(arm.duty(), og[0]["duty"])):
            res["mismatches"] += 1
            if res["first_mismatch_tick"] is None:
                res["first_mismatch_tick"] = k
    res["events"] = int(sg[0]["lock"]["events"])
    return res


class _Both:
    """The golden state and the ARM state as one loop controller for loop.upset_estimate:
    states read from the golden, load_states writes both."""

    def __init__(self, arm: ArmCtrl, golden: np.ndarray) -> None:
        self.arm, self.states = arm, golden

    def load_states(self, raw: np.ndarray) -> None:
        self.states.view(np.uint8)[:] = raw
        self.arm.pil.write(self.arm.state, raw)
