"""Amplitude policies as the evaluation runs them, by name.

- ``fixed`` (the paper's baseline, V_h = 2 V) or ``fixed:V`` (any V in volts),
- ``heuristic``: the controller's monotonic map of |i_q| and |ω̂| (sim/fw_ref/vh_law.py):
  V_h = V_a + V_i min(|i_q|/I_n, 1) − V_w min(|ω̂|/ω_rated, 1), clipped to [V_h,min, V_h,max];
  with the CtrlPars defaults 1.5 V + 1.5 V at rated current − 0.5 V at 500 rpm,
- ``vesc``: the VESC-style linear load schedule V_run + (V_max − V_run) min(|i_q|/I_n, 1),
  1.5 V to 3 V by default,
- ``actor:DIR``: a trained float actor (torch) from a run folder (``actor.safetensors`` +
  ``actor.json`` as the trainer writes them): every 1 ms it maps the controller's observation
  (formats.OBS_LSB × obs int16, SI units) to ΔV_h, quantized into the controller's external
  ΔV_h input, exactly as the training environment does,
- ``embedded:DIR``: the fixed-point actor inside the golden controller (its policy actor: the
  integer MLP on the controller's own int16 observation every 1 ms, as the C firmware runs
  it). DIR is an export folder (its actor_model.safetensors); a run folder is quantized first
  by the export layer (pirlhfi.export.policies.make_policy, which resolves every spec).

The built-in ones and ``embedded`` run inside the golden controller; ``actor`` drives the
controller's external input.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.train import actor_io

BUILTIN = ("fixed", "heuristic", "vesc")


# Row of the paper's Table 2 a policy is compared with (by kind).
PAPER_ROW = {"fixed": "fixed 2 V", "heuristic": "heuristic adaptive"}
PAPER_ROW |= {"rl": "standard RL", "pirl": "PIRL"}
ALGO_LABEL = {"pirl": "PIRL", "rl": "standard RL"}


@dataclass
class Policy:
    """An amplitude policy: the controller tuning it needs and, for an external policy, the
    function obs (N, 6) int16 -> ΔV_h (N,) in V; ``act`` is None for the built-in ones.
    ``paper`` names its row in the paper's Table 2 ("" if none); ``training`` holds a trained
    actor's result.json (episodes, convergence) when its run folder has one. ``model``: the
    integer actor (mlp.MlpModel) the controller runs under policy "actor", else None."""

    name: str
    ctrl: CtrlPars
    act: object = None  # callable or None
    dv_max: float = 0.0  # V, bound of act's output (0 for built-in policies)
    paper: str = ""
    training: dict = field(default_factory=dict)
    model: object = None  # mlp.MlpModel or None


def obs_si(obs_vec: np.ndarray, n_obs: int) -> np.ndarray:
    """The controller's int16 observation (N, 6) -> the first n_obs entries in SI, float32
    ([i_d, i_q] A, ω_e rad/s, [T_e, T_L] N·m, V_h V)."""
    lsb = np.asarray(OBS_LSB[:n_obs], dtype=np.float64)
    return (obs_vec[:, :n_obs].astype(np.float64) * lsb).astype(np.float32)


def run_info(folder: Path) -> tuple[str, dict]:
    """(algo from actor.json or "", result.json of a run folder or {})."""
    meta = json.loads((folder / "actor.json").read_text(encoding="utf-8"))
    training = {}
    if (folder / "result.json").is_file():
        try:
            training = json.loads((folder / "result.json").read_text(encoding="utf-8"))
        except ValueError as e:
            raise ModelFileError(f"{folder / 'result.json'}: not valid JSON: {e}") from e
    return str(meta.get("algo", "")), training


def actor_policy(actor, base: CtrlPars, name: str, algo: str = "", training=None) -> Policy:
    """A float actor (networks.Actor) driving the controller's external input every 1 ms, on
    the controller's own observation, exactly as in training."""
    import torch

    n_obs = actor.n_obs
    if n_obs not in (5, 6):
        raise ModelFileError(f"{name}: actor takes {n_obs} inputs; the controller offers 5 or 6")

    def act(obs_vec: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.from_numpy(obs_si(obs_vec, n_obs))
            return actor(x).numpy()[:, 0].astype(np.float64)

    ctrl = actor.contract.ctrl(base).with_changes(policy="external")
    return Policy(name, ctrl, act, float(actor.dv_max), PAPER_ROW.get(algo, ""), training or {})


def _actor_policy(spec: str, base: CtrlPars) -> Policy:
    folder = Path(spec.split(":", 1)[1])
    actor, _ = actor_io.load_actor(folder)
    algo, training = run_info(folder)
    name = f"{ALGO_LABEL.get(algo, 'actor')} [{folder.name}]"
    return actor_policy(actor, base, name, algo, training)


def embedded_policy(
    ia: actor_io.IntegerActor,
    base: CtrlPars,
    folder: Path,
    algo: str = "",
    training: dict | None = None,
) -> Policy:
    """The integer actor inside the golden controller (policy "actor", its contract's command
    settings), named after its folder (a folder named ``export`` after its run: RUN/export)."""
    model = ia.model
    ctrl = ia.contract.ctrl(base).with_changes(policy="actor", actor_out_lsb=ia.out_lsb)
    label = f"{folder.parent.name}/{folder.name}" if folder.name == "export" else folder.name
    name = f"embedded {ALGO_LABEL.get(algo, 'actor')} [{label}]"
    return Policy(name, ctrl, paper=PAPER_ROW.get(algo, ""), training=training or {}, model=model)


def _embedded_policy(spec: str, base: CtrlPars) -> Policy:
    folder = Path(spec.split(":", 1)[1])
    if not (folder / actor_io.MODEL_FILE).is_file():
        raise ModelFileError(
            f"{spec}: {folder} holds no {actor_io.MODEL_FILE} (an export folder)",
            hint="a run folder is quantized by pirlhfi.export.policies.make_policy "
            "(the command line's --policy embedded:RUN does that)",
        )
    algo = ""
    if (folder / "manifest.json").is_file():
        try:
            man = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
            algo = str(man.get("source", {}).get("algo", ""))
        except ValueError as e:
            raise ModelFileError(f"{folder / 'manifest.json'}: not valid JSON: {e}") from e
    return embedded_policy(actor_io.load_model(folder), base, folder, algo)


def train_policy(spec: str, base: CtrlPars | None = None) -> Policy:
    """Policy from a spec string, every kind the train layer resolves: fixed | fixed:V |
    heuristic | vesc | actor:DIR | embedded:EXPORT_DIR (a run folder's embedded actor needs the
    quantizer: pirlhfi.export.policies.make_policy, the one entry point for every spec)."""
    base = base or CtrlPars()
    name, _, arg = spec.partition(":")
    if name == "fixed":
        try:
            v = float(arg) if arg else 2.0
        except ValueError:
            raise ParameterError(f"policy {spec!r}: 'fixed:V' needs a number of volts") from None
        if not (math.isfinite(v) and base.vh_min <= v <= base.vh_max):
            raise ParameterError(
                f"policy {spec!r}: V_h must be in [{base.vh_min}, {base.vh_max}] V, got {arg}"
            )
        label = f"fixed {v:g} V"
        paper = PAPER_ROW["fixed"] if v == 2.0 else ""
        return Policy(label, base.with_changes(policy="fixed", vh_fixed=v), paper=paper)
    if name in ("heuristic", "vesc") and not arg:
        return Policy(name, base.with_changes(policy=name), paper=PAPER_ROW.get(name, ""))
    if name == "actor" and arg:
        return _actor_policy(spec, base)
    if name == "embedded" and arg:
        return _embedded_policy(spec, base)
    raise ParameterError(
        f"unknown policy {spec!r}; use fixed, fixed:V, heuristic, vesc, actor:RUN_DIR or "
        "embedded:RUN_OR_EXPORT_DIR"
    )
