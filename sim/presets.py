"""Named configurations shipped with the package (TOML files in sim/presets/).

A preset is a nested dict of sections (``motor``, ``inverter``, ``sensors``, ``timing`` for the
plant; later layers add their own). ``load`` reads one by name or path, ``merge`` lays
overrides over a base, section by section.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pirlhfi.sim.errors import ParameterError


def names() -> list[str]:
    """The names of the shipped presets."""
    folder = resources.files("pirlhfi.sim") / "presets"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def load(name_or_path: str | Path) -> dict[str, Any]:
    """Parse a shipped preset by name, or any TOML file by path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ParameterError(f"config file {path} does not exist")
        text = path.read_text()
    else:
        res = resources.files("pirlhfi.sim") / "presets" / f"{name_or_path}.toml"
        if not res.is_file():
            raise ParameterError(f"unknown preset {name_or_path!r}; known: {', '.join(names())}")
        text = res.read_text()
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{name_or_path}: not valid TOML: {e}") from e


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Recursively lay ``override`` over ``base`` (neither is modified)."""
    out = dict(base)
    for k, v in override.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
