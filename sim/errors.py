"""The error types every layer raises for bad input; the CLI prints them as one line + hint."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class PirlhfiError(Exception):
    """A user-facing failure: bad input, a missing or corrupt file, a missing tool.

    ``hint`` says what to do about it; the CLI prints ``error: <message>`` and ``hint: <hint>``
    and exits with ``exit_code``.
    """

    exit_code = 2

    def __init__(self, message: str, hint: str = "") -> None:
        super().__init__(message)
        self.hint = hint


class ParameterError(PirlhfiError, ValueError):
    """A configuration value is missing, unknown, not finite or out of its allowed range."""


class ModelFileError(PirlhfiError):
    """A model, checkpoint or export file is missing, corrupt or of the wrong shape."""

    exit_code = 3


class ToolMissingError(PirlhfiError):
    """An external tool (a compiler, an emulator) that this step needs is not installed."""

    exit_code = 4


def finite_array(x, name: str, ndim: int) -> np.ndarray:
    """x as a float64 array of ndim dimensions with only finite entries, else ParameterError
    naming ``name`` and what is wrong."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != ndim:
        raise ParameterError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: contains NaN or inf")
    return a


def check_keys(d: dict, allowed: Iterable[str], where: str) -> None:
    """ParameterError naming the keys of ``d`` (a parsed config table) that are not in
    ``allowed``, and the allowed ones; ``where`` names the table (e.g. ``[env]``)."""
    allowed = sorted(allowed)
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {unknown}; allowed {allowed}")
