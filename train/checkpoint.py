"""Atomic training checkpoints without pickle: one safetensors file plus a JSON commit marker.

``save(folder, state)`` takes a nested structure of dicts (str or int keys), lists, tuples,
tensors, numpy arrays and JSON scalars — network and optimizer state_dicts, the replay buffer,
RNG states, counters. Every tensor and array goes into ``state-<tag>.safetensors``; the
structure around them goes, as JSON, into that file's metadata. Only after that file is on disk
is ``checkpoint.json`` (``{"file", "sha256"}``) written atomically: it is the commit marker, so
a process killed at any instant leaves either the previous checkpoint or the new one, complete.
Older state files are deleted after the marker moves on.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from pirlhfi.sim.atomic import write_bytes_atomic, write_text_atomic
from pirlhfi.sim.errors import ModelFileError

MARKER = "checkpoint.json"


def _encode(obj, path: str, tensors: dict[str, torch.Tensor]):
    """JSON-able skeleton of ``obj``; tensors and arrays are moved into ``tensors`` under ``path``."""
    if isinstance(obj, torch.Tensor):
        tensors[path] = obj.detach().cpu().contiguous().clone()
        return {"$tensor": path}
    if isinstance(obj, np.ndarray):
        tensors[path] = torch.from_numpy(np.ascontiguousarray(obj).copy())
        return {"$ndarray": path}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        if all(isinstance(k, str) and not k.startswith("$") for k in obj):
            return {k: _encode(v, f"{path}/{k}", tensors) for k, v in obj.items()}
        if all(isinstance(k, int) for k in obj):
            return {"$int_keys": [[k, _encode(v, f"{path}/{k}", tensors)] for k, v in obj.items()]}
        raise TypeError(f"checkpoint: dict at {path!r} mixes key types or uses '$' keys")
    if isinstance(obj, tuple):
        return {"$tuple": [_encode(v, f"{path}/{i}", tensors) for i, v in enumerate(obj)]}
    if isinstance(obj, list):
        return [_encode(v, f"{path}/{i}", tensors) for i, v in enumerate(obj)]
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"checkpoint: cannot store {type(obj).__name__} at {path!r}")


def _decode(obj, tensors: dict[str, torch.Tensor]):
    """Inverse of ``_encode``."""
    if isinstance(obj, dict):
        if "$tensor" in obj:
            return tensors[obj["$tensor"]]
        if "$ndarray" in obj:
            return tensors[obj["$ndarray"]].numpy()
        if "$int_keys" in obj:
            return {int(k): _decode(v, tensors) for k, v in obj["$int_keys"]}
        if "$tuple" in obj:
            return tuple(_decode(v, tensors) for v in obj["$tuple"])
        return {k: _decode(v, tensors) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v, tensors) for v in obj]
    return obj


def save(folder: str | Path, state: dict, tag: str) -> Path:
    """Write ``state`` as checkpoint ``tag`` (e.g. the episode count) into ``folder``; returns its file."""
    folder = Path(folder)
    tensors: dict[str, torch.Tensor] = {}
    skeleton = _encode(state, "", tensors)
    data = st_save(tensors, metadata={"skeleton": json.dumps(skeleton)})
    name = f"state-{tag}.safetensors"
    write_bytes_atomic(folder / name, data)
    marker = {"file": name, "sha256": hashlib.sha256(data).hexdigest()}
    write_text_atomic(folder / MARKER, json.dumps(marker, indent=2) + "\n")
    for old in folder.glob("state-*.safetensors"):
        if old.name != name:
            old.unlink()
    return folder / name


def exists(folder: str | Path) -> bool:
    """True if ``folder`` holds a committed checkpoint."""
    return (Path(folder) / MARKER).is_file()


def load(folder: str | Path) -> dict:
    """The state of the committed checkpoint in ``folder``; ModelFileError if missing or corrupt."""
    folder = Path(folder)
    try:
        marker = json.loads((folder / MARKER).read_text(encoding="utf-8"))
        data = (folder / marker["file"]).read_bytes()
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ModelFileError(
            f"checkpoint in {folder} is missing or unreadable: {e}",
            hint="start a fresh run without --resume, or into another --out",
        ) from e
    if hashlib.sha256(data).hexdigest() != marker.get("sha256"):
        raise ModelFileError(f"checkpoint {folder / marker['file']} does not match its sha256")
    try:
        tensors = st_load(data)
        header_len = int.from_bytes(data[:8], "little")  # safetensors: u64 length, JSON header
        header = json.loads(data[8 : 8 + header_len])
        skeleton = json.loads(header["__metadata__"]["skeleton"])
    except (SafetensorError, ValueError, KeyError, TypeError) as e:
        raise ModelFileError(f"checkpoint {folder / marker['file']} is corrupt: {e}") from e
    return _decode(skeleton, tensors)
