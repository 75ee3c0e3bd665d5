"""Plant presets shipped with the package (TOML files in sim/presets/: table1, lowR, noisy,
saturated, ipm48, hub48).

A plant preset holds the plant sections of ``SimPars`` only (``motor``, ``inverter``,
``sensors``, ``timing``); ``load`` reads one by name, ``plant`` builds its SimPars, ``merge``
lays overrides over a base, section by section, and ``read_toml`` parses any TOML file with
errors that name it. Run configurations (pipeline presets, TOML files with [env], [train], ...)
are pirlhfi.config's.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars

__all__ = ["load", "merge", "names", "plant", "read_toml"]


def names() -> list[str]:
    """The names of the shipped plant presets."""
    folder = resources.files("pirlhfi.sim") / "presets"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def read_toml(path: str | Path, text: str | None = None) -> dict[str, Any]:
    """Parse the TOML file at path (or the given text, named path in errors)."""
    path = Path(path)
    if text is None:
        if not path.is_file():
            raise ParameterError(f"config file {path} does not exist")
        text = path.read_text(encoding="utf-8")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{path}: not valid TOML: {e}") from e


def load(name: str) -> dict[str, Any]:
    """The section tree of a shipped plant preset; only plant sections are allowed in it."""
    res = resources.files("pirlhfi.sim") / "presets" / f"{name}.toml"
    if not res.is_file():
        raise ParameterError(f"unknown plant preset {name!r}; known: {', '.join(names())}")
    tree = read_toml(Path(str(res)), res.read_text(encoding="utf-8"))
    other = sorted(set(tree) - set(SimPars.SECTIONS))
    if other:
        raise ParameterError(f"plant preset {name}: only plant sections allowed, got {other}")
    return tree


def plant(name: str) -> SimPars:
    """The SimPars of a shipped plant preset."""
    return SimPars.from_dict(load(name))


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Recursively lay ``override`` over ``base`` (neither is modified)."""
    out = dict(base)
    for k, v in override.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
