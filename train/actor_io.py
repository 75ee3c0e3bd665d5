"""Actor files without pickle: the float actor of a run folder and the integer actor of an export.

Float actor (what the trainer writes), a run folder ``runs/NAME/`` holding
- ``actor.safetensors``: ``Actor.state_dict()`` as float32 tensors: ``obs_mean`` [n_obs],
  ``obs_scale`` [n_obs], ``dv_max`` [] (V), ``net.0.weight`` [h1, n_obs], ``net.0.bias`` [h1],
  ``net.2.weight``, ``net.2.bias``, …, the last Linear with 1 output;
- ``actor.json``: ``{"actor_contract": {...}, ...}``: the actor's contract
  (sim/actor_contract.py: command, action bound, V_h range, observation layout, LSBs and
  normalization, hidden widths) plus what the trainer adds (algo, seed).
A ``.safetensors`` file may be given directly; its JSON is the sibling with the same stem.

Integer actor (what the export writes beside the generated C): ``actor_model.safetensors``, the
arrays of sim/fw_ref/mlp.MlpModel under their field names (scalars as int64 [1]) plus
``out_lsb`` (float64 [1], V per output LSB), loaded back into the model the golden controller
runs. Its metadata holds the actor contract (JSON under ``actor_contract``); the tensor ``bias_rounding`` (int64 [1], 1) marks
the bias format: the rounding term folded into the bias (sim/fw_ref/mlp.py rounding_bias). A
file without it (written before that format) is refused.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pirlhfi.sim.actor_contract import CONTRACT_KEY, ActorContract, contract_dict, read_contract
from pirlhfi.sim.atomic import write_bytes_atomic, write_text_atomic
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.sim.fw_ref import mlp, status

MODEL_FILE = "actor_model.safetensors"
BIAS_ROUNDING = "bias_rounding"  # tensor marking b = bias + 2^(shift-1) (mlp.rounding_bias)
_SCALARS = ("tanh_frac_bits", "out_mul", "out_shift", "out_max")


def _paths(source: str | Path) -> tuple[Path, Path]:
    p = Path(source)
    if not p.exists():
        raise ModelFileError(f"checkpoint {p} does not exist")
    if p.is_dir():
        return p / "actor.safetensors", p / "actor.json"
    if p.suffix == ".safetensors":
        return p, p.with_suffix(".json")
    raise ModelFileError(f"{p}: expected a run folder or a .safetensors file")


def load_actor(source: str | Path):
    """Load an Actor from a run folder or a .safetensors file; returns (actor, sha256 of file).

    Raises ModelFileError for a missing, corrupt, NaN/inf or wrongly shaped checkpoint.
    """
    import torch
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from pirlhfi.train.networks import Actor

    st, js = _paths(source)
    for f in (st, js):
        if not f.is_file():
            raise ModelFileError(f"checkpoint file {f} does not exist")
    try:
        meta = json.loads(js.read_text(encoding="utf-8"))
    except ValueError as e:
        raise ModelFileError(f"{js}: not valid JSON: {e}") from e
    if not isinstance(meta, dict):
        raise ModelFileError(f"{js}: expected a JSON object")
    contract = read_contract(meta.get(CONTRACT_KEY), str(js))
    n_obs, hidden = contract.n_obs, list(contract.hidden)
    raw = st.read_bytes()
    try:
        tensors = load_file(str(st))
    except (SafetensorError, OSError, ValueError) as e:
        raise ModelFileError(f"{st} is not a readable safetensors file: {e}") from e
    for k, t in sorted(tensors.items()):
        if not bool(torch.all(torch.isfinite(t))):
            raise ModelFileError(f"{st}: tensor {k} has NaN or infinite values")
    for k in ("obs_mean", "obs_scale", "dv_max"):
        if k not in tensors:
            raise ModelFileError(f"{st}: tensor {k} is missing")
    if tensors["obs_mean"].shape != (n_obs,):
        raise ModelFileError(
            f"{st}: obs_mean has shape {tuple(tensors['obs_mean'].shape)}, actor.json says "
            f"n_obs = {n_obs}"
        )
    actor = Actor(contract)
    for k in ("obs_mean", "obs_scale", "dv_max"):
        if not torch.equal(tensors[k], getattr(actor, k)):
            raise ModelFileError(f"{st}: tensor {k} differs from the contract in {js.name}")
    try:
        actor.load_state_dict(tensors, strict=True)
    except (ValueError, RuntimeError) as e:
        raise ModelFileError(f"{st} does not match actor.json (hidden {hidden}): {e}") from e
    return actor.eval(), hashlib.sha256(raw).hexdigest()


def actor_meta(source: str | Path) -> dict:
    """The actor.json of a run folder or .safetensors file (the contract and what the trainer
    added: algo, seed)."""
    js = _paths(source)[1]
    try:
        return json.loads(js.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ModelFileError(f"{js}: not a readable actor description: {e}") from e


def save_actor(actor, run_dir: str | Path, meta: dict | None = None, name: str = "actor") -> None:
    """Write ``<name>.safetensors`` + ``<name>.json`` into run_dir (the format load_actor reads;
    name "actor" is the run's actor): the tensors (normalization included) and the actor's
    contract, plus the JSON-able ``meta`` entries (the trainer adds algo and seed)."""
    from safetensors.torch import save

    run_dir = Path(run_dir)
    state = {k: v.detach().contiguous() for k, v in actor.state_dict().items()}
    write_bytes_atomic(run_dir / f"{name}.safetensors", save(state))
    info = {CONTRACT_KEY: contract_dict(actor.contract)}
    info |= {k: v for k, v in (meta or {}).items() if k != CONTRACT_KEY}
    write_text_atomic(run_dir / f"{name}.json", json.dumps(info, indent=2) + "\n")


class IntegerActor(NamedTuple):
    """An exported integer actor: the model, V per output LSB, and its contract (what the
    output commands, the observation it takes: sim/actor_contract.py)."""

    model: mlp.MlpModel
    out_lsb: float
    contract: ActorContract


def model_bytes(model: mlp.MlpModel, out_lsb: float, contract: ActorContract) -> bytes:
    """The integer actor as safetensors bytes (deterministic for the same model and contract);
    the contract goes into the file's metadata as sorted JSON."""
    from safetensors.numpy import save

    tensors = {}
    for name, value in model._asdict().items():
        arr = np.array([value], dtype=np.int64) if name in _SCALARS else value
        tensors[name] = np.ascontiguousarray(arr)
    tensors["out_lsb"] = np.array([out_lsb], dtype=np.float64)
    tensors[BIAS_ROUNDING] = np.array([1], dtype=np.int64)
    return save(
        tensors, metadata={CONTRACT_KEY: json.dumps(contract_dict(contract), sort_keys=True)}
    )


def load_model(path: str | Path) -> IntegerActor:
    """The integer actor of an export folder or its actor_model.safetensors;
    ModelFileError if missing, unreadable, not the dtypes of mlp.MlpModel, or rejected by
    mlp.validate (the message names the status and the field of the failing check)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    p = Path(path)
    f = p / MODEL_FILE if p.is_dir() else p
    if not f.is_file():
        raise ModelFileError(f"integer actor {f} does not exist (export the run first)")
    try:
        t = load_file(str(f))
    except (SafetensorError, OSError, ValueError) as e:
        raise ModelFileError(f"{f} is not a readable safetensors file: {e}") from e
    fields = {}
    for name, ref in mlp.EMPTY._asdict().items():
        if name not in t:
            raise ModelFileError(f"{f}: array {name} is missing")
        a = t[name]
        if name in _SCALARS:
            if a.shape != (1,) or a.dtype != np.int64:
                raise ModelFileError(f"{f}: {name} must be int64 [1], got {a.dtype} {a.shape}")
            fields[name] = int(a[0])
        elif a.dtype != ref.dtype or a.ndim != 1:
            raise ModelFileError(f"{f}: {name} must be 1-D {ref.dtype}, got {a.dtype} {a.shape}")
        else:
            fields[name] = np.ascontiguousarray(a)
    folded = t.get(BIAS_ROUNDING)
    if folded is None or folded.shape != (1,) or int(folded[0]) != 1:
        raise ModelFileError(
            f"{f}: no {BIAS_ROUNDING} marker: written before the rounding term was folded into "
            "the bias (its outputs would be off by half an LSB per neuron)",
            hint="export the run again (pirlhfi export)",
        )
    lsb = t.get("out_lsb")
    if lsb is None or lsb.shape != (1,) or not (np.isfinite(lsb[0]) and lsb[0] > 0):
        raise ModelFileError(f"{f}: out_lsb must be one finite float > 0")
    model = mlp.MlpModel(**fields)
    # the model's own scratch need: only the model is checked here (mlp.step indexes its arrays
    # without bounds checks, so a model that fails validate must not get through)
    need = mlp.scratch_len(model.sizes) if model.sizes.size else 0
    st, where = (int(v) for v in mlp.validate_where(model, need))
    if st != status.OK:
        raise ModelFileError(
            f"{f}: invalid integer model: mlp.validate status {st} ({status.name(st)}), "
            f"check on {mlp.FIELDS[where]}"
        )
    return IntegerActor(model, float(lsb[0]), _contract(f))


def _contract(f: Path) -> ActorContract:
    """The actor contract in a model file's metadata."""
    from safetensors import safe_open

    with safe_open(str(f), framework="np") as h:
        text = (h.metadata() or {}).get(CONTRACT_KEY)
    return read_contract(text, str(f))
