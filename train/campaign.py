"""The fault campaign's runner: the generated cases (train/campaign_gen.py) of each preset as
vectors of motors with the golden controller, scored per case, chunk by chunk, resumable.

``run_chunk``: CHUNK-sized groups of cases as one closed loop (sim/scenario_run.py: motor k
runs case k; motor k's controller is tuned for case k's model, campaign_gen.model_pars, the
plant keeps the preset's values but the case's noise and DC link). The sensor noise of a motor
depends on (seed, its place in the chunk), so a case is replayed exactly by re-running its chunk
(``replay``).

Per case (``case_row``), the scores of `pirlhfi startup` (train/startup_eval.range_row, its one
definition of a true lock loss: |θ_err| from < 20° to > 45° e after 0.05 s; detected: the
controller's lock-loss events; undetected: a true loss without a detector event or a fault trip
within 0.2 s) over the trace up to the fault trip, if any (in the safe state the observers are
stopped: no lock to lose), and over the whole trace:
- ``top_rpm``: the largest |speed| while the controller is in control (up to the trip, if
  any); ``overshoot_rpm`` / ``overshoot_pct``: top_rpm over the reference's peak;
  ``runaway``: top_rpm > RUNAWAY_FACTOR × peak + RUNAWAY_RPM (the bound), ``above_bound_ms``
  how long the speed was above it; ``floor_rpm``: the physical floor of top_rpm after the
  load steps (train/overshoot_floor.py: the fastest answer any speed controller of this loop
  could give), ``unavoidable``: floor_rpm above the bound (a runaway no controller avoids); ``top_rpm_in_fault``: the largest |speed| in the safe
  state (None: no trip), where the zero vector brakes with the short-circuit drag only and a
  larger overhauling load spins the rotor up (fault.py: that needs a holding brake);
- ``fault``: the trip's code (fw_ref/fault.py, 0: none), ``t_fault_s``, ``time_in_fault_s``;
- ``unrecovered``: true losses after which the error never returns below 20° e (before the
  trip, if any);
- ``outcome``: "runaway", else "fault stop" (a trip, the supervisor's clean stop, the speed
  in the safe state within the bound) or "fault stop, load drives" (above it: the load, not
  the drive, turns the rotor), else "unresolved" (a loss neither recovered nor stopped), else
  "recovered" (losses, all recovered), else "ok".

``run``: every chunk of every preset; each chunk's rows written atomically to
DIR/chunks/<preset>_<k>.json (stamped: a chunk made at another commit says so), chunks already
there skipped; DIR/args.json holds the arguments and a DIR made with others is refused
(ParameterError).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pirlhfi.sim import loop, metrics
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.sim.scenario_run import ScenarioRun
from pirlhfi.train import startup_eval
from pirlhfi.train.campaign_gen import DURATION_S, Case, case, model_pars

__all__ = ["CHUNK", "KEYS", "case_row", "cfgs", "check_args", "chunk_cases", "replay", "run"]
__all__ += ["run_chunk"]

CHUNK = 64  # cases per closed loop (and per chunk file)
RUNAWAY_FACTOR = 1.2
RUNAWAY_RPM = 100.0
BLOCK = 1000  # ticks per advance
KEYS = ("theta_e", "theta_e_hat", "w_e", "w_m", "w_ref", "mode", "lock_events", "fault", "V_h")
KEYS += ("T_L",)


def cfgs(pars: SimPars, cp: CtrlPars, cases: list[Case]) -> np.ndarray:
    """The ctrl_cfg_t records of the cases' controllers: tuning cp, each for its case's
    model (campaign_gen.model_pars)."""
    return np.concatenate([build_cfgs(cp, model_pars(pars, c), 1) for c in cases])


def chunk_cases(
    pars: SimPars, cp: CtrlPars, preset: str, n: int, k: int, without: tuple[str, ...] = ()
) -> list[Case]:
    """The cases of chunk k of a campaign of n cases on preset (without: campaign_gen.case)."""
    idx = range(k * CHUNK, min(n, (k + 1) * CHUNK))
    return [case(pars, cp, preset, i, without) for i in idx]


def run_chunk(
    pars: SimPars, cp: CtrlPars, cases: list[Case], seed: int, motor: int | None = None
) -> dict:
    """The cases as one closed loop of golden controllers for DURATION_S: the trace {key:
    (K, n)} of KEYS, or with ``motor`` every recorded key of that motor only ({key: (K,)})."""
    ctl = loop.GoldenController(cfgs(pars, cp, cases))
    run = ScenarioRun(pars, ctl, [c.scenario for c in cases], DURATION_S, seed)
    parts = []
    while run.remaining:
        tr = run.advance(min(BLOCK, run.remaining))
        if motor is None:
            parts.append({k: tr[k] for k in KEYS})
        else:
            parts.append({k: v if v.ndim == 1 else v[:, motor] for k, v in tr.items()})
    return loop.concat(parts)


def chunk_rows(pars: SimPars, cp: CtrlPars, cases: list[Case], seed: int) -> list[dict]:
    """The rows (``case_row``) of the cases run as one chunk (``run_chunk``), in their order."""
    tr = run_chunk(pars, cp, cases, seed)
    T_s = pars.timing.T_s
    return [case_row({key: v[:, j] for key, v in tr.items()}, c, T_s) for j, c in enumerate(cases)]


def case_row(tr: dict, c: Case, T_s: float) -> dict:
    """The scores of one case's trace ({key: (K,)}; see the module docstring)."""
    code = tr["fault"]
    cut, kf = startup_eval.until_trip(tr)
    row = startup_eval.range_row(tr, c.scenario, T_s)
    err = metrics.position_error(cut["theta_e"], cut["theta_e_hat"])
    k0 = metrics.settle_index(T_s, startup_eval.LOSS_FROM_S)
    tol = math.radians(startup_eval.LOCK_TOL_DEG)
    back = np.flatnonzero(np.abs(err) < tol)
    entries = startup_eval.lock_loss_entries(err, k0)
    unrecovered = 0 if kf is not None else int(sum(not np.any(back > e) for e in entries))
    rpm = np.abs(tr["w_m"]) * 60.0 / (2.0 * math.pi)
    K = len(code)
    kc = K if kf is None else kf  # the ticks the controller was in control
    top = row["top_rpm"]
    top_fault = row["top_rpm_in_fault"]
    peak = c.peak_rpm
    bound = RUNAWAY_FACTOR * peak + RUNAWAY_RPM
    runaway = top > bound
    if runaway:
        outcome = "runaway"
    elif kf is not None:
        outcome = "fault stop" if top_fault <= bound else "fault stop, load drives"
    elif unrecovered:
        outcome = "unresolved"
    else:
        outcome = "recovered" if row["true_lock_losses"] else "ok"
    sc = c.scenario
    return {
        "preset": c.preset,
        "index": c.index,
        "speed": sc.speed,
        "load": sc.load,
        "theta0_deg": sc.theta0_deg,
        "noise_factor": sc.noise_factor,
        "V_dc_factor": sc.V_dc_factor,
        **{f"model_{k}": v for k, v in c.model.items()},
        "peak_rpm": peak,
        "top_rpm": top,
        "overshoot_rpm": top - peak,
        "overshoot_pct": 100.0 * (top - peak) / peak,
        "runaway": bool(runaway),
        "above_bound_ms": 1e3 * T_s * int(np.count_nonzero(rpm[:kc] > bound)),
        "floor_rpm": c.floor_rpm,
        "unavoidable": bool(c.floor_rpm > bound),
        "top_rpm_in_fault": top_fault,
        "true_lock_losses": row["true_lock_losses"],
        "detected": row["detected"],
        "undetected": row["undetected"],
        "unrecovered": unrecovered,
        "fault": 0 if kf is None else int(code[kf]),
        "fault_name": row["fault_name"],
        "t_fault_s": row["t_fault_s"],
        "time_in_fault_s": 0.0 if kf is None else (K - kf) * T_s,
        "rms_err_deg": row["rms_err_deg"],
        "outcome": outcome,
    }


def _chunk_file(out: Path, preset: str, k: int) -> Path:
    return out / "chunks" / f"{preset}_{k:04d}.json"


def check_args(out: Path, args: dict) -> None:
    """Write out/args.json, or refuse (ParameterError) an out made with other arguments."""
    path = out / "args.json"
    if path.is_file():
        old = json.loads(path.read_text(encoding="utf-8"))["args"]
        if old != args:
            diff = sorted(k for k in set(old) | set(args) if old.get(k) != args.get(k))
            raise ParameterError(
                f"campaign: {out} was made with other arguments (differ: {', '.join(diff)})",
                hint="use another --out, or the same arguments to resume",
            )
        return
    write_result_json(path, {"args": args}, "training", indent=1)


def run(
    out: Path,
    drives: dict[str, tuple[SimPars, CtrlPars]],
    n: int,
    seed: int,
    args: dict,
    progress: bool = True,
    without: tuple[str, ...] = (),
) -> dict[str, list[dict]]:
    """Every chunk of n cases of every preset in drives (name -> (plant pars, tuning)), drawn
    without the error sources ``without`` (campaign_gen.case); the rows per preset (see the
    module docstring); args (a JSON object) identify the run."""
    if n < 1:
        raise ParameterError(f"campaign: -n must be >= 1, got {n}")
    out = Path(out)
    check_args(out, args)
    n_chunks = -(-n // CHUNK)
    todo = [(p, k) for p in drives for k in range(n_chunks)]
    if progress:
        from tqdm import tqdm

        todo = tqdm(todo, desc="campaign", unit="chunk")
    rows: dict[str, list[dict]] = {p: [] for p in drives}
    for preset, k in todo:
        path = _chunk_file(out, preset, k)
        if not path.is_file():
            pars, cp = drives[preset]
            got = chunk_rows(pars, cp, chunk_cases(pars, cp, preset, n, k, without), seed)
            write_result_json(path, {"rows": got}, "training", indent=0)
        rows[preset] += json.loads(path.read_text(encoding="utf-8"))["rows"]
    return rows


def replay(
    pars: SimPars,
    cp: CtrlPars,
    preset: str,
    n: int,
    index: int,
    seed: int,
    without: tuple[str, ...] = (),
) -> dict:
    """The trace ({key: (K,)}, every recorded key) of case ``index`` as the campaign of n cases
    ran it: its whole chunk re-run (the noise depends on the place in the chunk)."""
    if not 0 <= index < n:
        raise ParameterError(f"campaign --replay: index must be in [0, {n}), got {index}")
    k, j = divmod(index, CHUNK)
    return run_chunk(pars, cp, chunk_cases(pars, cp, preset, n, k, without), seed, motor=j)
