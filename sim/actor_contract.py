"""The actor contract: everything a consumer of an actor needs to run it as it was trained.

One frozen record, written into and read from every actor file by the two functions here
(``contract_dict`` / ``read_contract``): the float actor's ``actor.json`` (train/actor_io.py),
the integer actor's safetensors metadata and the export's ``manifest.json``. Every consumer (the
evaluation's policies, the C controller of SIL/PIL, the bundle, the distilled students) takes
the controller settings from it (``ctrl``); no reader falls back to a default.

Fields:
- ``command``: what the output commands (CtrlPars.vh_command): "delta" (ΔV_h per 1 ms slow
  task, the paper's eq. 9), "target" (V_h's target as an offset from the centre of
  [vh_min, vh_max], approached at most ``vh_slew`` per slow task; sim/fw_ref/vh_law.py) or
  "schedule" (a correction to the schedule's target, approached the same way);
- ``heur_va``, ``heur_vi``, ``heur_vw`` (V), ``w_rated_rpm`` (rpm, mechanical): the schedule
  V_a + V_i min(|i_q|/I_n, 1) − V_w min(|w|/w_n, 1) a "schedule" actor corrects (CtrlPars;
  the tuned one from train/headroom.py fit_schedule); None for the other commands (version 3;
  versions 1-2, written before the schedule mode, have none and no "schedule" command);
- ``vh_floor_v0``, ``vh_floor_vi``: V, the controller's floor V_h >= vh_floor_v0 + vh_floor_vi
  min(|i_q|/I_n, 1) (CtrlPars, vh_law.py): the actor learned under that clip, so it runs under
  it (0 and 0: no floor; a version-1 contract, written before the floor existed, has none);
- ``action_bound``: V, the output is within ±action_bound (the Actor's dv_max: tanh scale);
- ``vh_min``, ``vh_max``: V, the amplitude range the controller clips to (and whose centre a
  target command is relative to); ``vh_slew``: V per slow task, the target command's rate;
- ``n_obs``: 5 or 6, the observation is the first n_obs entries of formats.OBS_NAMES
  (i_d, i_q A; ω_e rad/s; T_e, T_L N·m; V_h V); ``obs_lsb``: SI units per LSB of each int16
  entry (formats.OBS_LSB[:n_obs], the controller's observation formats);
- ``obs_mean``, ``obs_scale``: SI, the normalization (obs − mean) / scale inside the actor;
- ``hidden``: the hidden layer widths (ReLU), e.g. (64, 64).

A distilled student is its teacher's contract with other ``hidden`` (``with_hidden``); a
loader given an expected contract refuses a file whose contract differs (``require_same``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace

from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.sim.fw_ref.formats import OBS_LSB, OBS_NAMES
from pirlhfi.sim.fw_ref.vh_law import COMMAND_NAMES

__all__ = ["CONTRACT_KEY", "ActorContract", "contract_dict", "read_contract"]

CONTRACT_KEY = "actor_contract"  # the key of the contract in every actor file and manifest
CONTRACT_VERSION = 3  # 3: with the schedule; 2 (the V_h floor) and 1 (no floor) are still read
FLOOR_KEYS = ("vh_floor_v0", "vh_floor_vi")  # the fields version 2 added
SCHEDULE_KEYS = ("heur_va", "heur_vi", "heur_vw", "w_rated_rpm")  # the fields version 3 added


@dataclass(frozen=True)
class ActorContract:
    """What an actor means and how it is fed (SI units; see the module docstring)."""

    command: str
    action_bound: float  # V
    vh_min: float  # V
    vh_max: float  # V
    vh_slew: float  # V per slow task
    vh_floor_v0: float  # V
    vh_floor_vi: float  # V at rated |i_q|
    heur_va: float | None  # V, the schedule at zero current and speed ("schedule" only)
    heur_vi: float | None  # V, added at rated |i_q|
    heur_vw: float | None  # V, removed at rated speed
    w_rated_rpm: float | None  # rpm (mechanical), the schedule's rated speed
    n_obs: int
    obs_lsb: tuple[float, ...]  # SI per LSB
    obs_mean: tuple[float, ...]  # SI
    obs_scale: tuple[float, ...]  # SI
    hidden: tuple[int, ...]

    def __post_init__(self) -> None:
        def bad(what: str) -> ModelFileError:
            return ModelFileError(f"actor contract: {what}")

        if self.command not in COMMAND_NAMES:
            raise bad(f"command {self.command!r} is not one of {sorted(COMMAND_NAMES)}")
        if not (math.isfinite(self.action_bound) and self.action_bound > 0):
            raise bad(f"action_bound must be a finite V > 0, got {self.action_bound!r}")
        if not (0 < self.vh_min < self.vh_max and math.isfinite(self.vh_max)):
            raise bad(f"need 0 < vh_min < vh_max, got {self.vh_min!r}, {self.vh_max!r}")
        if not (math.isfinite(self.vh_slew) and self.vh_slew > 0):
            raise bad(f"vh_slew must be a finite V > 0, got {self.vh_slew!r}")
        if not 0 <= self.vh_floor_v0 <= self.vh_floor_v0 + self.vh_floor_vi <= self.vh_max:
            raise bad(
                f"need 0 <= vh_floor_v0, 0 <= vh_floor_vi, vh_floor_v0 + vh_floor_vi <= vh_max, "
                f"got {self.vh_floor_v0!r}, {self.vh_floor_vi!r}"
            )
        sched = [getattr(self, k) for k in SCHEDULE_KEYS]
        if self.command == "schedule":
            if not all(v is not None and math.isfinite(v) for v in sched):
                raise bad(f"a schedule actor needs finite {', '.join(SCHEDULE_KEYS)}, got {sched}")
            if not self.w_rated_rpm > 0:
                raise bad(f"w_rated_rpm must be > 0, got {self.w_rated_rpm!r}")
        elif any(v is not None for v in sched):
            raise bad(f"{', '.join(SCHEDULE_KEYS)} belong to command 'schedule' only, got {sched}")
        if self.n_obs not in (5, 6):
            raise bad(f"n_obs is {self.n_obs}; the controller offers 5 or 6 entries")
        for name in ("obs_lsb", "obs_mean", "obs_scale"):
            v = getattr(self, name)
            if len(v) != self.n_obs or not all(math.isfinite(x) for x in v):
                raise bad(f"{name} must be {self.n_obs} finite numbers, got {v!r}")
        if not all(s > 0 for s in self.obs_scale):
            raise bad(f"obs_scale must be > 0 everywhere, got {self.obs_scale!r}")
        want = tuple(OBS_LSB[: self.n_obs])
        if not all(
            math.isclose(a, b, rel_tol=1e-12) for a, b in zip(self.obs_lsb, want, strict=True)
        ):
            raise bad(
                f"obs_lsb {self.obs_lsb} are not the controller's observation formats {want} "
                f"({', '.join(OBS_NAMES[: self.n_obs])})"
            )
        if not self.hidden or not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise bad(f"hidden must be one or more positive widths, got {self.hidden!r}")

    @classmethod
    def make(
        cls,
        ctrl: CtrlPars,
        n_obs: int,
        action_bound: float,
        obs_mean,
        obs_scale,
        hidden: tuple[int, ...],
    ) -> ActorContract:
        """The contract of an actor trained against the controller tuning ``ctrl``."""
        sched = {k: float(getattr(ctrl, k)) for k in SCHEDULE_KEYS}
        if ctrl.vh_command != "schedule":
            sched = dict.fromkeys(SCHEDULE_KEYS)
        return cls(
            command=ctrl.vh_command,
            action_bound=float(action_bound),
            vh_min=float(ctrl.vh_min),
            vh_max=float(ctrl.vh_max),
            vh_slew=float(ctrl.vh_slew),
            vh_floor_v0=float(ctrl.vh_floor_v0),
            vh_floor_vi=float(ctrl.vh_floor_vi),
            **sched,
            n_obs=int(n_obs),
            obs_lsb=tuple(float(v) for v in OBS_LSB[:n_obs]),
            obs_mean=tuple(float(v) for v in obs_mean),
            obs_scale=tuple(float(v) for v in obs_scale),
            hidden=tuple(int(h) for h in hidden),
        )

    def with_hidden(self, hidden: tuple[int, ...]) -> ActorContract:
        """The same contract with other hidden widths (a distilled student's)."""
        return replace(self, hidden=tuple(int(h) for h in hidden))

    def ctrl(self, base: CtrlPars) -> CtrlPars:
        """The controller tuning ``base`` with this actor's command settings (command, V_h
        range, slew, floor and, for a schedule actor, the schedule): what every consumer runs
        the actor under."""
        sched = {k: getattr(self, k) for k in SCHEDULE_KEYS} if self.command == "schedule" else {}
        return base.with_changes(
            vh_command=self.command,
            vh_min=self.vh_min,
            vh_max=self.vh_max,
            vh_slew=self.vh_slew,
            vh_floor_v0=self.vh_floor_v0,
            vh_floor_vi=self.vh_floor_vi,
            **sched,
        )

    def require_same(self, other: ActorContract, what: str, *, ignore_hidden: bool) -> None:
        """ModelFileError naming every field where ``other`` (read from ``what``) differs."""
        diff = [
            f"{f.name}: {getattr(other, f.name)!r} != {getattr(self, f.name)!r}"
            for f in fields(self)
            if not (ignore_hidden and f.name == "hidden")
            and getattr(self, f.name) != getattr(other, f.name)
        ]
        if diff:
            raise ModelFileError(
                f"{what}: actor contract differs from the expected one: " + "; ".join(diff)
            )


def contract_dict(c: ActorContract) -> dict:
    """The contract as a JSON-able dict (tuples as lists, with its format version)."""
    d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(c).items()}
    return {"version": CONTRACT_VERSION, **d}


def read_contract(d, where: str) -> ActorContract:
    """The contract from a dict (or its JSON text) as ``contract_dict`` writes it;
    ModelFileError naming ``where`` and the missing or unknown keys if it is not one (files
    written before the contract existed have none: export or train them again)."""
    if d is None:
        raise ModelFileError(
            f"{where}: no {CONTRACT_KEY} (written before the actor contract existed)",
            hint="train or export the actor again with this version of pirlhfi",
        )
    if isinstance(d, str):
        try:
            d = json.loads(d)
        except ValueError as e:
            raise ModelFileError(f"{where}: {CONTRACT_KEY} is not valid JSON: {e}") from e
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: {CONTRACT_KEY} must be a mapping, got {type(d).__name__}")
    d = dict(d)
    version = d.pop("version", None)
    if version not in (1, 2, CONTRACT_VERSION):
        raise ModelFileError(f"{where}: {CONTRACT_KEY} version is not 1, 2 or {CONTRACT_VERSION}")
    names = {f.name for f in fields(ActorContract)}
    if version < 3:
        names -= set(SCHEDULE_KEYS)
    if version == 1:
        names -= set(FLOOR_KEYS)
    missing, unknown = sorted(names - set(d)), sorted(set(d) - names)
    if missing or unknown:
        raise ModelFileError(f"{where}: {CONTRACT_KEY} missing {missing}, unknown {unknown}")
    if version < 3 and d["command"] == "schedule":
        raise ModelFileError(
            f"{where}: {CONTRACT_KEY} version {version} has command 'schedule', which only "
            f"version 3 (with the schedule's parameters) can have"
        )
    if version < 3:  # written before the schedule mode: no schedule
        d |= dict.fromkeys(SCHEDULE_KEYS)
    if version == 1:  # written before the V_h floor: the actor was trained without one
        d |= dict.fromkeys(FLOOR_KEYS, 0.0)

    def opt(v):
        return None if v is None else float(v)

    try:
        return ActorContract(
            command=str(d["command"]),
            action_bound=float(d["action_bound"]),
            vh_min=float(d["vh_min"]),
            vh_max=float(d["vh_max"]),
            vh_slew=float(d["vh_slew"]),
            vh_floor_v0=float(d["vh_floor_v0"]),
            vh_floor_vi=float(d["vh_floor_vi"]),
            **{k: opt(d[k]) for k in SCHEDULE_KEYS},
            n_obs=int(d["n_obs"]),
            obs_lsb=tuple(float(v) for v in d["obs_lsb"]),
            obs_mean=tuple(float(v) for v in d["obs_mean"]),
            obs_scale=tuple(float(v) for v in d["obs_scale"]),
            hidden=tuple(int(h) for h in d["hidden"]),
        )
    except (TypeError, ValueError) as e:
        raise ModelFileError(f"{where}: {CONTRACT_KEY} has a value of the wrong type: {e}") from e
