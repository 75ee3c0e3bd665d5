"""TOML text of configuration values, the one writer of ``config.show`` (every effective
configuration) and the sweep's normalized spec (DIR/sweep.toml); tomllib reads both back.
Strings are TOML basic strings with the quote, the backslash and the control characters
escaped; tables are inline with their keys sorted."""

from __future__ import annotations

import re
from typing import Any

from pirlhfi.sim.errors import ParameterError

__all__ = ["toml_key", "toml_string", "toml_value"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}  # fmt: skip


def toml_string(s: str) -> str:
    """A TOML basic string: quote and backslash escaped, control characters (U+0000-U+001F,
    U+007F) as their short escape or \\uXXXX."""
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(k: str) -> str:
    """A key: bare when it can be (A-Za-z0-9_-), else quoted."""
    return k if _BARE_KEY.fullmatch(k) else toml_string(k)


def toml_value(v: Any) -> str:
    """A TOML value: a bool, string, int, float (inf and nan as TOML writes them), list or
    tuple (an array) or dict (an inline table, keys sorted); ParameterError for anything
    else."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, int):
        return repr(v)
    if isinstance(v, float):
        return repr(float(v))  # a numpy float64 too
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v[k])}" for k in sorted(v)) + "}"
    raise ParameterError(f"cannot write {v!r} as TOML")
