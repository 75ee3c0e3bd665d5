"""Where numba caches the compiled kernels: one folder per version of the sources that compile.

numba's on-disk cache (``cache=True``) checks only the file that defines a kernel: a kernel that
inlines functions of other files (``sim/fused.py`` runs the plant and ``sim/fw_ref/ctrl.py``'s
controller; ``verify/lockstep.py`` the controller) is taken from the cache after a change to any
of them as long as its argument types are the same, and then runs the old code without a word.
Seen: an edit of ``ctrl.speed_error`` that kept every record type gave the previous edit's
campaign numbers to every digit (and once, after a ``git pull`` that changed a record type, a
training worker died with a TypingError in that shared folder). So the package points numba at
``<base>/<key>``, ``key`` a hash of every ``.py`` file of ``pirlhfi.sim`` and
``pirlhfi.verify`` (names and contents): any change of those sources gets a fresh folder, and
going back to a commit finds its folder again. ``base``: ``PIRLHFI_NUMBA_CACHE`` if set, else
``~/.cache/pirlhfi/numba``. Old folders are not removed (a few MB each)."""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

COMPILED_PACKAGES = ("pirlhfi.sim", "pirlhfi.verify")


def source_key(roots: list[Path]) -> str:
    """16 hex digits of a SHA-256 over every ``.py`` file below ROOTS: its path relative to its
    root and its bytes, in sorted order."""
    h = hashlib.sha256()
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0")
            h.update(path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def package_roots() -> list[Path]:
    """The folders of COMPILED_PACKAGES (found without importing them)."""
    roots = []
    for name in COMPILED_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ImportError(f"{name}: not found, so numba's cache folder cannot be keyed")
        roots.append(Path(next(iter(spec.submodule_search_locations))))
    return roots


def cache_dir() -> Path:
    """The numba cache folder of the installed sources."""
    base = os.environ.get("PIRLHFI_NUMBA_CACHE")
    base_dir = Path(base) if base else Path.home() / ".cache" / "pirlhfi" / "numba"
    return base_dir / source_key(package_roots())
